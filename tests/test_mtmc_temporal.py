"""Temporal association on hand-built cluster sequences (MOT ID consistency, splitting, lost, tentative)."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.hungarian import HungarianAssociator
from mtmc3d.mtmc.observations import Observations
from mtmc3d.mtmc.spatial import summarise
from mtmc3d.mtmc.temporal import ConsistencyAssociator, overlap_matrix
from mtmc3d.mtmc.tracker import make_associator

CAMS = {"A": 0, "B": 1, "C": 2, "D": 3}
DIM = 8


def appearance(i: int) -> np.ndarray:
    """Orthogonal unit embeddings: object i -> basis vector i (cosine distance 1 between objects)."""
    e = np.zeros(DIM, dtype=np.float32)
    e[i] = 1.0
    return e


def frame_of(elements: list[tuple[str, int, int, tuple[float, float], int]], with_emb: bool = True,
             classes: list[int] | None = None):
    """Observations + Clusters from ``(camera, local id, cluster, (x, y), appearance index)`` rows (``classes``:
    each row's class, default 0)."""
    if not elements:
        return Observations.empty(), summarise(Observations.empty(), np.zeros(0, dtype=np.int64), 0)
    n = len(elements)
    obs = Observations(
        camera=np.array([CAMS[e[0]] for e in elements], dtype=np.int64),
        row=np.arange(n, dtype=np.int64),
        local_id=np.array([e[1] for e in elements], dtype=np.int64),
        class_id=np.zeros(n, dtype=np.int64) if classes is None else np.asarray(classes, dtype=np.int64),
        score=np.full(n, 0.9),
        xy=np.array([e[3] for e in elements], dtype=np.float64),
        embedding=np.stack([appearance(e[4]) for e in elements]) if with_emb else None,
        has_embedding=np.full(n, with_emb))
    label = np.array([e[2] for e in elements], dtype=np.int64)
    return obs, summarise(obs, label, int(label.max()) + 1)


def run(assoc, frames, with_emb: bool = True) -> list[dict[tuple[str, int], int]]:
    """Run a sequence; per frame the output global id of each (camera, local id)."""
    out = []
    for f, elements in enumerate(frames):
        obs, cl = frame_of(elements, with_emb)
        tracks = assoc.step(f, obs, cl)
        got = {}
        for t in tracks:
            for m in t.members:
                got[(elements[m][0], elements[m][1])] = t.gid
        out.append(got)
    return out


def cfg(**kw) -> MTMCConfig:
    # keys_stay and lost_same_place off: these tests pin the paper's stages (the default's have their own tests)
    base = dict(confirm_hits=3, keys_stay=False, lost_same_place=0.0)
    base.update(kw)
    return MTMCConfig(**base)


def test_overlap_matrix_counts_shared_keys():
    assoc = ConsistencyAssociator(cfg())
    obs, cl = frame_of([("A", 1, 0, (0, 0), 0), ("B", 2, 0, (0, 0), 0), ("C", 3, 1, (5, 0), 1)])
    for _ in range(3):
        assoc.step(_, obs, cl)
    tracks = assoc.book.tracks
    obs2, _ = frame_of([("A", 1, 0, (0, 0), 0), ("C", 3, 0, (0, 0), 0), ("B", 2, 1, (5, 0), 1)])
    ov = overlap_matrix(tracks, obs2, np.array([0, 0, 1]), 2)
    assert ov.tolist() == [[1.0, 1.0], [1.0, 0.0]]
    assert overlap_matrix([], obs2, np.array([0, 0, 1]), 2).shape == (0, 2)
    assert overlap_matrix(tracks, Observations.empty(), np.zeros(0, dtype=np.int64), 0).shape == (2, 0)


@pytest.mark.parametrize("temporal", ["hungarian", "consistency", "consistency+split"])
def test_empty_frames_and_steady_objects(temporal):
    assoc = make_associator(cfg(temporal=temporal), 30.0)
    steady = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0.1, 0), 0), ("A", 2, 1, (4, 0), 1), ("B", 2, 1, (4, 0.1), 1)]
    res = run(assoc, [[]] * 2 + [steady] * 6 + [[]])
    assert res[0] == {} and res[1] == {} and res[-1] == {}
    assert res[2] == {} and res[3] == {}  # tentative for confirm_hits - 1 frames
    assert res[4] == {("A", 1): 1, ("B", 1): 1, ("A", 2): 2, ("B", 2): 2}
    assert all(r == res[4] for r in res[4:8])


def test_split_repairs_a_wrong_local_id_mapping():
    """Paper figure: track 1 held C:1 (wrongly clustered, another object); at t the right C:2 joins the cluster.

    C:2 takes global id 1 from t on, C:1 leaves the track and later gets a new id of its own.
    """
    assoc = ConsistencyAssociator(cfg(temporal="consistency+split"))
    wrong = [("A", 5, 0, (0, 0), 0), ("B", 6, 0, (0, 0), 0), ("C", 1, 0, (0.4, 0), 1)]
    right = [("A", 5, 0, (0, 0), 0), ("B", 6, 0, (0, 0), 0), ("C", 2, 0, (0.1, 0), 0), ("C", 1, 1, (0.9, 0), 1)]
    res = run(assoc, [wrong] * 5 + [right] * 6)
    assert res[4] == {("A", 5): 1, ("B", 6): 1, ("C", 1): 1}
    t = 5
    assert res[t] == {("A", 5): 1, ("B", 6): 1, ("C", 2): 1}  # split: C:2 took over, C:1 sent on
    assert all(r[("C", 2)] == 1 for r in res[t:])
    assert all(r.get(("C", 1), 0) != 1 for r in res[t:])
    assert res[t + 2][("C", 1)] == 2  # its own tentative track, confirmed after 3 frames


@pytest.mark.parametrize("temporal,wrong_gets_id", [("consistency", True), ("consistency+split", False)])
def test_split_rejects_a_false_member_whose_rival_is_more_similar(temporal, wrong_gets_id):
    """P seen by A, B, C:1; Q by C:7 and D. At t the spatial stage puts C:7 into P's cluster and C:1 apart.

    Without splitting C:7 takes P's id (a false association); with splitting C:1 (observed, P's appearance)
    beats C:7 (Q's appearance), so C:7 is sent to the later stages and never gets P's id.
    """
    assoc = ConsistencyAssociator(cfg(temporal=temporal))
    good = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0, 0), 0), ("C", 1, 0, (0, 0), 0),
            ("C", 7, 1, (0.8, 0), 1), ("D", 7, 1, (0.8, 0), 1)]
    bad = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0, 0), 0), ("C", 7, 0, (0.6, 0), 1),
           ("C", 1, 1, (0.2, 0), 0), ("D", 7, 2, (0.8, 0), 1)]
    res = run(assoc, [good] * 4 + [bad] + [good] * 3)
    p, q = res[3][("A", 1)], res[3][("D", 7)]
    assert p != q
    assert res[4][("A", 1)] == p and res[4][("D", 7)] == q
    assert (res[4].get(("C", 7)) == p) is wrong_gets_id
    # back to the right clustering: everyone has their own id again
    assert res[-1] == {("A", 1): p, ("B", 1): p, ("C", 1): p, ("C", 7): q, ("D", 7): q}


@pytest.mark.parametrize("temporal", ["consistency", "consistency+split"])
def test_keys_stay_keeps_a_merged_view_with_its_own_track(temporal):
    """The scene above without embeddings (splitting cannot compare appearance): with ``keys_stay`` (the
    default) C:7, which Q held at t-1 and which lies within Q's gate, stays Q's although the spatial stage
    put it into P's cluster."""
    assoc = ConsistencyAssociator(cfg(temporal=temporal, keys_stay=True))
    good = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0, 0), 0), ("C", 1, 0, (0, 0), 0), ("D", 7, 1, (0.8, 0), 1),
            ("C", 7, 1, (0.8, 0), 1)]
    bad = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0, 0), 0), ("C", 7, 0, (0.6, 0), 1), ("C", 1, 1, (0.2, 0), 0),
           ("D", 7, 2, (0.8, 0), 1)]
    res = run(assoc, [good] * 4 + [bad], with_emb=False)
    assert res[4][("C", 7)] == res[4][("D", 7)] == res[3][("D", 7)] != res[4][("A", 1)]
    assert MTMCConfig().keys_stay


def test_split_without_embeddings_accepts_like_consistency():
    assoc = ConsistencyAssociator(cfg(temporal="consistency+split"))
    good = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0, 0), 0), ("C", 1, 0, (0, 0), 0), ("D", 7, 1, (0.8, 0), 1)]
    bad = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0, 0), 0), ("C", 7, 0, (0.6, 0), 1), ("C", 1, 1, (0.2, 0), 0),
           ("D", 7, 2, (0.8, 0), 1)]
    res = run(assoc, [good] * 4 + [bad], with_emb=False)
    assert res[4][("C", 7)] == res[4][("A", 1)]


@pytest.mark.parametrize("temporal", ["hungarian", "consistency", "consistency+split"])
@pytest.mark.parametrize("gap,offset,regains", [
    (1, 0.5, True),     # lost one frame, back nearby
    (30, 1.5, True),    # 1 s lost: radius 1 + 1 m/s * 29/30 s ~ 1.97 m
    (30, 3.0, False),   # outside the radius -> a new track
    (200, 6.0, True),   # radius grew to ~7.6 m
])
def test_object_leaving_all_views_regains_its_id_within_radius(temporal, gap, offset, regains):
    assoc = make_associator(cfg(temporal=temporal), 30.0)
    before = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0, 0), 0), ("A", 2, 1, (10, 10), 1)]
    after = [("A", 9, 0, (offset, 0), 0), ("B", 9, 0, (offset, 0), 0), ("A", 2, 1, (10, 10), 1)]
    res = run(assoc, [before] * 5 + [[("A", 2, 0, (10, 10), 1)]] * gap + [after] * 15)
    gid = res[4][("A", 1)]
    need = assoc.book.required_hits(gap + 1)
    back = 5 + gap
    final = res[-1][("A", 9)]
    assert res[-1][("A", 2)] == res[4][("A", 2)]
    if regains:
        assert final == gid
        assert ("A", 9) not in res[back + need - 2]  # still collecting the evidence
        assert res[back + need - 1][("A", 9)] == gid
    else:
        assert final != gid


def test_required_hits_and_radius_grow_with_lost_time():
    c = cfg(reactivate_hits_base=1, reactivate_hits_growth=1.0, reactivate_hits_max=10)
    book = ConsistencyAssociator(c, fps=30.0).book
    assert [book.required_hits(n) for n in (1, 2, 31, 61, 10_000)] == [1, 1, 2, 3, 10]
    obs, _cl = frame_of([("A", 1, 0, (0, 0), 0)])
    t = book.spawn(0, obs, np.array([0]))
    assert book.lost_radius(t, 1) == pytest.approx(1.0)
    assert book.lost_radius(t, 31) == pytest.approx(2.0)
    assert book.lost_radius(t, 10_000) == pytest.approx(10.0)


@pytest.mark.parametrize("learned, expected", [(None, 2.0), (0.5, 1.5), (3.0, 2.0), (float("nan"), 2.0)])
def test_lost_radius_grows_at_most_at_the_learned_top_speed(learned, expected):
    """With ``lost_radius_top_speed`` a class whose learned top speed is below lost_radius_growth (1 m/s)
    widens its radius at that speed; a faster or unknown class at lost_radius_growth."""
    top = None if learned is None else np.full(6, learned)
    book = ConsistencyAssociator(cfg(), fps=30.0, top_speed=top).book
    obs, _cl = frame_of([("A", 1, 0, (0, 0), 0)])
    t = book.spawn(0, obs, np.array([0]))
    assert book.lost_radius(t, 31) == pytest.approx(expected)
    off = ConsistencyAssociator(cfg(lost_radius_top_speed=False), fps=30.0, top_speed=top).book
    assert off.lost_radius(off.spawn(0, obs, np.array([0])), 31) == pytest.approx(2.0)


@pytest.mark.parametrize("temporal", ["hungarian", "consistency", "consistency+split"])
@pytest.mark.parametrize("length", [1, 2])
def test_short_false_clusters_never_reach_the_output(temporal, length):
    assoc = make_associator(cfg(temporal=temporal), 30.0)
    real = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0, 0), 0)]
    ghost = [("C", 40, 1, (5, 5), 3)]
    res = run(assoc, [real] * 4 + [real + ghost] * length + [real] * 5 + [[*real, ("C", 41, 1, (5, 5), 3)]])
    assert all(("C", 40) not in r and ("C", 41) not in r for r in res)
    assert len(assoc.book.tracks) == 2  # the confirmed one + the last ghost's tentative track


@pytest.mark.parametrize("temporal", ["hungarian", "consistency", "consistency+split"])
def test_unmatched_confirmed_tracks_are_lost_and_expire(temporal):
    assoc = make_associator(cfg(temporal=temporal, max_lost_frames=5), 30.0)
    real = [("A", 1, 0, (0, 0), 0)]
    run(assoc, [real] * 4)
    from mtmc3d.mtmc.tracks import TrackState

    run(assoc, [[]])
    assert [t.state for t in assoc.book.tracks] == [TrackState.LOST]
    for f in range(5, 12):
        assoc.step(f, *frame_of([]))
    assert assoc.book.tracks == []


def test_lost_tracks_are_bounded():
    assoc = ConsistencyAssociator(cfg(confirm_hits=1, max_lost_tracks=3))
    for f in range(10):
        assoc.step(2 * f, *frame_of([("A", f, 0, (10.0 * f, 0), f % DIM)]))
        assoc.step(2 * f + 1, *frame_of([]))
    assert len(assoc.book.tracks) == 3


def test_competing_overlaps_are_resolved_optimally():
    """Track X held {A:1, B:1, C:1}, Y held {D:2, C:2}. At t the SCT of C swapped its ids and the clusters are
    {A:1, B:1, C:2} and {D:2, C:1}: greedy by overlap would still work, but X must not take both."""
    assoc = ConsistencyAssociator(cfg(temporal="consistency"))
    before = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0, 0), 0), ("C", 1, 0, (0, 0), 0),
              ("D", 2, 1, (1, 0), 1), ("C", 2, 1, (1, 0), 1)]
    swap = [("A", 1, 0, (0, 0), 0), ("B", 1, 0, (0, 0), 0), ("C", 2, 0, (0, 0), 0),
            ("D", 2, 1, (1, 0), 1), ("C", 1, 1, (1, 0), 1)]
    res = run(assoc, [before] * 4 + [swap] * 2)
    x, y = res[3][("A", 1)], res[3][("D", 2)]
    assert res[4] == {("A", 1): x, ("B", 1): x, ("C", 2): x, ("D", 2): y, ("C", 1): y}


def test_hungarian_baseline_ignores_local_ids():
    """After a local-id swap of two objects close together the baseline follows location + appearance."""
    assoc = HungarianAssociator(cfg(temporal="hungarian"))
    a = [("A", 1, 0, (0, 0), 0), ("A", 2, 1, (0.6, 0), 1)]
    b = [("A", 7, 0, (0.05, 0), 0), ("A", 8, 1, (0.65, 0), 1)]
    res = run(assoc, [a] * 4 + [b] * 2)
    assert res[5][("A", 7)] == res[3][("A", 1)] and res[5][("A", 8)] == res[3][("A", 2)]


@pytest.mark.parametrize("norm", ["fixed", "minmax"])
def test_hungarian_cost_normalisations(norm):
    from mtmc3d.mtmc.hungarian import combined_cost

    c = cfg(temporal="hungarian", hungarian_normalisation=norm, hungarian_max_cost=0.999)
    assoc = HungarianAssociator(c)
    steady = [("A", 1, 0, (0, 0), 0), ("A", 2, 1, (0.5, 0), 1), ("B", 3, 2, (8, 0), 2)]
    res = run(assoc, [steady] * 5)
    assert len(set(res[-1].values())) == 3
    _, cl = frame_of([("A", 1, 0, (0.1, 0), 0), ("A", 2, 1, (0.5, 0), 1)])
    tracks = [t for t in assoc.book.tracks if t.gid in (res[-1][("A", 1)], res[-1][("A", 2)])]
    cost = combined_cost(sorted(tracks, key=lambda t: t.gid), cl, c, max_distance=1.0)
    assert cost[0, 0] < cost[0, 1] and cost[1, 1] < cost[1, 0]
    if norm == "minmax":
        assert cost.min() == 0.0
    assert combined_cost([], cl, c, 1.0).shape == (0, 2)


@pytest.mark.parametrize("cascade,winner", [((0.0, 1.0, 10.0), "recent"), ((), "old")])
def test_lost_cascade_prefers_the_track_seen_last(cascade, winner):
    """Two lost tracks of the same look near a new cluster: the one seen a frame ago wins under the cascade."""
    assoc = ConsistencyAssociator(cfg(lost_cascade_seconds=cascade, lost_radius_max=20.0))
    old = [("A", 1, 0, (0.0, 0), 0)]
    recent = [("B", 2, 0, (4.0, 0), 0)]
    # the old fragment lives first, then is lost for 100 frames while the recent one is followed 4 m away;
    # then the recent one's local id ends and a new one starts 0.7 m from it (3.3 m from the old one, inside
    # the old track's grown radius)
    res = run(assoc, [old] * 4 + [recent] * 100 + [[("C", 3, 0, (3.3, 0), 0)]] * 6)
    g_old, g_recent = res[3][("A", 1)], res[103][("B", 2)]
    assert g_old != g_recent
    got = res[-1][("C", 3)]
    # without the cascade the equal appearance costs tie and the older track (first in the list) takes it
    assert got == (g_recent if winner == "recent" else g_old)


@pytest.mark.parametrize("gate, follows", [(2.0, True), (0.4, False)])
def test_appearance_gate_stops_following_a_single_camera_id_switch(gate, follows):
    """Camera A's local id 5 jumps to another object (other appearance) 0.5 m away: the paper's consistency
    matching keeps giving it the track's id; with the appearance gate the track does not take it."""
    assoc = ConsistencyAssociator(cfg(temporal="consistency+split", consistency_max_appearance_distance=gate))
    before = [("A", 5, 0, (0.0, 0.0), 0)]
    after = [("A", 5, 0, (0.5, 0.0), 1)]
    res = run(assoc, [before] * 5 + [after] * 3)
    assert res[4] == {("A", 5): 1}
    assert (res[5].get(("A", 5)) == 1) is follows


@pytest.mark.parametrize("motion, jump, keeps", [(False, 2.0, True), (True, 2.0, False), (True, 0.3, True)])
def test_motion_gate_on_the_predicted_position(motion, jump, keeps):
    """An object walking at 1.5 m/s keeps its id with the motion gate (the gate follows the prediction); a
    local id that jumps 2 m in one frame (1 m gate) loses it, where the paper's 3 m gate from the last
    position keeps it."""
    assoc = ConsistencyAssociator(cfg(temporal="consistency", motion=True, velocity_gain=0.5) if motion
                                  else cfg(temporal="consistency"), fps=30.0)
    walk = [[("A", 5, 0, (0.05 * f, 0.0), 0)] for f in range(20)]
    res = run(assoc, walk)
    assert all(r == {("A", 5): 1} for r in res[2:20])
    if motion:
        assert assoc.book.tracks[0].velocity[0] == pytest.approx(1.5, rel=0.01)
    obs, cl = frame_of([("A", 5, 0, (0.05 * 19 + jump, 0.0), 0)])
    out = assoc.step(20, obs, cl)
    assert (len(out) == 1 and out[0].gid == 1) is keeps


@pytest.mark.parametrize("keys_stay", [False, True])
def test_a_cluster_merging_on_alternate_frames_keeps_or_flips_its_ids(keys_stay):
    """Camera A's and camera B's views of one object were never clustered (two tracks X = {A:1}, Y = {B:1}),
    then the spatial stage merges them on every other frame. By default the merged cluster's track takes both
    keys and the other id comes back when they split again (the ids flip); with ``keys_stay`` each key stays
    with the track that held it."""
    assoc = ConsistencyAssociator(cfg(temporal="consistency+split", keys_stay=keys_stay))
    apart = [("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 1, (1.0, 0.0), 0)]
    merged = [("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 0, (1.0, 0.0), 0)]
    res = run(assoc, [apart] * 4 + [merged, apart] * 3)
    x, y = res[3][("A", 1)], res[3][("B", 1)]
    assert x != y
    ids = {res[f][("A", 1)] for f in range(4, 10)} | {res[f][("B", 1)] for f in range(4, 10)}
    if keys_stay:
        assert all(res[f] == {("A", 1): x, ("B", 1): y} for f in range(4, 10))
    else:
        assert any(res[f][("A", 1)] == res[f][("B", 1)] for f in range(4, 10)) and ids >= {x}


@pytest.mark.parametrize("rejoin_frames", [0, 10])
def test_a_view_left_out_of_its_cluster_rejoins_the_track_it_was_with(rejoin_frames):
    """One object seen by A and B, clustered together for 4 frames (track {A:1, B:1}); then B's view looks
    different (an occluded view: cosine distance 1) and the spatial stage leaves it out. Off (paper), it
    spawns a track of its own and the object's output holds A's view only; with ``rejoin_frames`` B's view
    rejoins the track its key was with."""
    assoc = ConsistencyAssociator(cfg(temporal="consistency+split", rejoin_frames=rejoin_frames))
    together = [("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 0, (0.2, 0.0), 0)]
    apart = [("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 1, (0.2, 0.0), 1)]
    res = run(assoc, [together] * 4 + [apart] * 4)
    gid = res[3][("A", 1)]
    assert res[3][("B", 1)] == gid
    for f in range(4, 8):
        assert res[f][("A", 1)] == gid
        assert (res[f].get(("B", 1)) == gid) is (rejoin_frames > 0)


@pytest.mark.parametrize("case", ["too far", "camera taken", "other track holds it", "forgotten"])
def test_a_view_does_not_rejoin_when_it_cannot_be_the_tracks(case):
    """The guards of the rejoin stage: the view lies beyond ground_cut of the track's match, the track already
    has a view of that camera, another confirmed track held the key at t-1, or the key was with the track
    longer ago than rejoin_frames."""
    assoc = ConsistencyAssociator(cfg(temporal="consistency+split", rejoin_frames=3))
    together = [("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 0, (0.2, 0.0), 0)]
    frames = [together] * 4
    if case == "too far":
        frames += [[("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 1, (1.4, 0.0), 1)]]
    elif case == "camera taken":
        frames += [[("A", 1, 0, (0.0, 0.0), 0), ("B", 2, 0, (0.1, 0.0), 0), ("B", 1, 1, (0.2, 0.0), 1)]]
    elif case == "other track holds it":  # B:1 went to a second object's track (a single-camera id switch)
        other = [("C", 7, 1, (0.6, 0.0), 2), ("D", 7, 1, (0.6, 0.1), 2)]
        frames = [together + other] * 4 + [[("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 1, (0.6, 0.0), 2), *other]]
        frames += [[("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 2, (0.3, 0.0), 1), *other]]
    else:
        frames += [[("A", 1, 0, (0.0, 0.0), 0)]] * 4 + [[("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 1, (0.2, 0.0), 1)]]
    res = run(assoc, frames)
    gid = res[3][("A", 1)]
    assert res[-1][("A", 1)] == gid
    assert res[-1].get(("B", 1)) != gid


@pytest.mark.parametrize("same_class", [False, True])
def test_a_lost_track_takes_only_a_cluster_of_its_class_with_lost_same_class(same_class):
    """A robot (class 5) seen by two cameras is lost; a transporter (class 3) with a look-alike descriptor
    appears 0.5 m away under new local ids. Stage 2 re-matches the robot's lost track to it unless
    ``lost_same_class``; then the transporter gets an id of its own."""
    assoc = ConsistencyAssociator(cfg(temporal="consistency+split", lost_same_class=same_class))
    gids = []
    for f in range(30):
        if f < 5:
            rows, classes = [("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 0, (0.0, 0.0), 0)], [5, 5]
        elif f < 7:
            rows, classes = [], []
        else:
            rows, classes = [("A", 7, 0, (0.5, 0.0), 0), ("B", 7, 0, (0.5, 0.0), 0)], [3, 3]
        obs, cl = frame_of(rows, classes=classes)
        gids.append({t.gid for t in assoc.step(f, obs, cl)})
    robot = gids[4]
    assert len(robot) == 1 and gids[-1]
    assert (gids[-1] == robot) is (not same_class)


def test_a_long_lost_track_does_not_keep_the_keys_it_had_from_a_rejoin():
    """An object's first track is lost for 20 frames (longer than ``rejoin_frames``) and stays lost; the object
    comes back 10 m away under the same local ids and gets a second track. When one of its views is then left
    out of the cluster, the lost track's old keys do not count as held at t-1: the view rejoins the second
    track (a parked forklift of a held-out-like scene flipped between two ids this way)."""
    assoc = ConsistencyAssociator(cfg(temporal="consistency+split", rejoin_frames=3))
    near = [("A", 1, 0, (0.0, 0.0), 0), ("B", 1, 0, (0.2, 0.0), 0)]
    far = [("A", 1, 0, (10.0, 0.0), 0), ("B", 1, 0, (10.2, 0.0), 0)]
    apart = [("A", 1, 0, (10.0, 0.0), 0), ("B", 1, 1, (10.2, 0.0), 1)]
    res = run(assoc, [near] * 4 + [[]] * 20 + [far] * 6 + [apart] * 3)
    first, second = res[3][("A", 1)], res[29][("A", 1)]
    assert first != second and res[29][("B", 1)] == second
    for f in range(30, 33):
        assert res[f][("A", 1)] == second and res[f].get(("B", 1)) == second


def test_absorbed_names_unmatched_tracks_whose_views_an_output_track_holds():
    """Q's only view joins P's cluster and P's track (keys_stay off): Q is unmatched and its last view is now
    P's, so the frame names Q as absorbed (the track stage does not coast it); P is not."""
    assoc = ConsistencyAssociator(cfg(temporal="consistency"))
    apart = [("A", 1, 0, (0.0, 0.0), 0), ("B", 2, 1, (3.0, 0.0), 1)]
    merged = [("A", 1, 0, (0.0, 0.0), 0), ("B", 2, 0, (0.3, 0.0), 1)]
    res = run(assoc, [apart] * 4)
    p, q = res[-1][("A", 1)], res[-1][("B", 2)]
    obs, cl = frame_of(merged)
    out = assoc.step(4, obs, cl)
    assert [t.gid for t in out] == [p]
    assert assoc.book.absorbed(out).tolist() == [q]
    obs, cl = frame_of(apart)
    assert assoc.book.absorbed(assoc.step(5, obs, cl)).tolist() == []


@pytest.mark.parametrize("same_place", [0.0, 0.5])
def test_a_lost_track_is_re_matched_at_its_place_whatever_the_looks_with_lost_same_place(same_place):
    """A person seen by camera A only is lost there; two frames later camera B picks it up 0.3 m from where it
    was, with another descriptor (another viewpoint: cosine distance 1). Appearance alone rejects the re-match
    and the person gets a new id; with ``lost_same_place`` the place decides and the id is kept. A cluster 0.9 m
    away (inside the radius, beyond the place) still needs the appearance."""
    for offset, near in ((0.3, True), (0.9, False)):
        assoc = ConsistencyAssociator(cfg(temporal="consistency+split", lost_same_place=same_place))
        frames = [[("A", 1, 0, (0.0, 0.0), 0)]] * 5 + [[]] * 2 + [[("B", 4, 0, (offset, 0.0), 1)]] * 12
        res = run(assoc, frames)
        kept = res[-1].get(("B", 4)) == res[4][("A", 1)]
        assert kept is (same_place > 0 and near)
