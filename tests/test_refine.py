"""The offline pass (issue 19): smoother against a reference RTS, learned noise, relinking rules, gap filling,
trimming, the track store's blocks, evidence (online output unchanged by writing it), the command."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mtmc3d.cli import main
from mtmc3d.core.errors import SceneFormatError
from mtmc3d.io.submission import BoxTable, read_submission, write_submission
from mtmc3d.refine.config import RefineConfig
from mtmc3d.refine.refiner import refine_submission
from mtmc3d.refine.relink import TrackSummaries, border_points, chains, relink
from mtmc3d.refine.smooth import NoiseStats, cv_smooth, robust_cv_smooth, smooth_yaw
from mtmc3d.refine.store import TrackStore
from scene_factory import three_cameras


def _reference_rts(frames: np.ndarray, z: np.ndarray, fps: float, q: float, r: float) -> np.ndarray:
    """Textbook Kalman filter + Rauch-Tung-Striebel pass, one axis at a time, a loop over frames."""
    h = 1.0 / fps
    F = np.array([[1, h], [0, 1]])
    Q = q * q * np.array([[h ** 3 / 3, h ** 2 / 2], [h ** 2 / 2, h]])
    t0, m = frames[0], frames[-1] - frames[0] + 1
    meas = {int(f): i for i, f in enumerate(frames)}
    out = np.zeros((m, z.shape[1]))
    for ax in range(z.shape[1]):
        xs, Ps, xp, Pp = [], [], [], []
        x, P = np.zeros(2), np.diag([1e6, 1e6])
        for k in range(m):
            if k:
                x, P = F @ x, F @ P @ F.T + Q
            xp.append(x.copy())
            Pp.append(P.copy())
            if t0 + k in meas:
                K = P[:, 0] / (P[0, 0] + r * r)
                x = x + K * (z[meas[t0 + k], ax] - x[0])
                P = P - np.outer(K, P[0])
            xs.append(x.copy())
            Ps.append(P.copy())
        for k in range(m - 2, -1, -1):
            C = Ps[k] @ F.T @ np.linalg.inv(Pp[k + 1])
            xs[k] = xs[k] + C @ (xs[k + 1] - xp[k + 1])
        out[:, ax] = [s[0] for s in xs]
    return out


@pytest.mark.parametrize("q, r", [(1.0, 0.1), (0.2, 0.02), (5.0, 0.3)])
def test_banded_smoother_is_the_rts_smoother(q: float, r: float) -> None:
    rng = np.random.default_rng(1)
    frames = np.sort(rng.choice(120, 70, replace=False))
    z = rng.normal(size=(70, 2)).cumsum(0) * 0.05
    f, p, v = cv_smooth(frames, z, 30.0, q, r)
    assert f[0] == frames[0] and f[-1] == frames[-1] and len(f) == frames[-1] - frames[0] + 1
    assert np.allclose(p, _reference_rts(frames, z, 30.0, q, r), atol=1e-6)
    assert v.shape == p.shape


@pytest.mark.parametrize("n", [0, 1, 2])
def test_smoother_edge_cases(n: int) -> None:
    frames = np.arange(n, dtype=np.int64) * 3
    z = np.arange(2 * n, dtype=np.float64).reshape(n, 2)
    f, p, _v = cv_smooth(frames, z, 30.0, 1.0, 0.1)
    assert len(f) == (0 if n == 0 else frames[-1] - frames[0] + 1) and p.shape == (len(f), 2)
    if n:
        assert np.allclose(p[frames - frames[0]], z, atol=0.05)


def test_robust_smoother_ignores_a_one_frame_jump() -> None:
    frames = np.arange(40)
    xy = np.column_stack([0.05 * frames, np.zeros(40)])
    xy[20] = [6.0, 4.0]  # a box of one frame put on another object
    _, p, _, inlier = robust_cv_smooth(frames, xy, 30.0, 1.0, 0.02)
    assert not inlier[20] and inlier.sum() == 39
    assert np.linalg.norm(p[20] - [1.0, 0.0]) < 0.05
    _, p_plain, _ = cv_smooth(frames, xy, 30.0, 1.0, 0.02)
    assert np.linalg.norm(p_plain[20] - [1.0, 0.0]) > 1.0  # the plain smoother is pulled off


def test_yaw_is_smoothed_modulo_pi() -> None:
    frames = np.arange(30)
    yaw = np.where(frames % 2 == 0, np.pi / 2 - 0.02, -np.pi / 2 + 0.02)  # the same box orientation
    _, y = smooth_yaw(frames, yaw, 0.01, 0.3)
    d = (y - np.pi / 2 + np.pi / 2) % np.pi - np.pi / 2
    assert np.all(np.abs(d) < 0.03)
    assert np.all(np.abs(y - yaw) < 0.05)  # each frame keeps its branch (its w / l stay as fitted)


def test_noise_levels_are_learned() -> None:
    rng = np.random.default_rng(0)
    fps, q, r = 30.0, 1.5, 0.05
    stats = NoiseStats(fps)
    h = 1.0 / fps
    for _ in range(40):
        n = 300
        acc = rng.normal(size=(n, 2)) * q / np.sqrt(h)
        v = np.cumsum(acc * h, axis=0)
        p = np.cumsum(v * h, axis=0)
        stats.add(0, np.arange(n), p + rng.normal(size=(n, 2)) * r, np.zeros(n))
    qq, rr = stats.position_noise(np.ones(6), np.full(6, 0.5))
    assert abs(rr[0] - r) < 0.15 * r and abs(qq[0] - q) < 0.3 * q
    assert rr[1] == 0.5 and qq[1] == 1.0  # no rows of class 1: the defaults


def _summ(first, last, start, end, cls=None, start_v=None, end_v=None) -> TrackSummaries:
    n = len(first)
    z2 = np.zeros((n, 2))
    return TrackSummaries(object_id=np.arange(1, n + 1), class_id=np.zeros(n, dtype=np.int64) if cls is None else
                          np.asarray(cls), first=np.asarray(first), last=np.asarray(last),
                          observed=np.asarray(last) - np.asarray(first) + 1, start_xy=np.asarray(start, float),
                          end_xy=np.asarray(end, float), start_v=z2 if start_v is None else np.asarray(start_v, float),
                          end_v=z2 if end_v is None else np.asarray(end_v, float), head=np.zeros((n, 0)),
                          tail=np.zeros((n, 0)))


def _relink(s: TrackSummaries, **kw) -> np.ndarray:
    args = dict(fps=30.0, speed=np.full(6, 1.5), slack=0.5, max_gap=300, app_threshold=float("nan"),
                at_exit=np.zeros(len(s), bool), at_entry=np.zeros(len(s), bool))
    args.update(kw)
    return relink(s, **args)


@pytest.mark.parametrize("case, expect", [
    ("feasible", [1, -1]),             # 1 m in 1 s at 1.5 m/s
    ("too_far", [-1, -1]),             # 5 m in 1 s
    ("overlap", [-1, -1]),             # the two share frames 20..30
    ("other_class", [-1, -1]),
    ("border_no_appearance", [-1, -1]),  # ends at an exit, starts at an entry, nothing tells they are one
])
def test_relink_rules(case: str, expect: list[int]) -> None:
    first, last = [0, 60], [30, 100]
    start, end = [[0, 0], [1, 0]], [[0, 0], [2, 0]]
    kw = {}
    cls = None
    if case == "too_far":
        start = [[0, 0], [5, 0]]
    if case == "overlap":
        first = [0, 20]
    if case == "other_class":
        cls = [0, 1]
    if case == "border_no_appearance":
        kw = {"at_exit": np.array([True, True]), "at_entry": np.array([True, True])}
    s = _summ(first, last, start, end, cls)
    assert _relink(s, **kw).tolist() == expect


def test_relink_is_one_to_one_and_chains() -> None:
    # 1 -> 2 -> 3 in a row; 4 could follow 1 too but 2 is closer
    s = _summ([0, 40, 80, 45], [30, 70, 120, 90], [[0, 0], [0.2, 0], [0.3, 0], [1.0, 0]],
              [[0, 0], [0.25, 0], [0.4, 0], [1.0, 0]])
    succ = _relink(s)
    assert succ.tolist()[:2] == [1, 2]
    assert next(c.tolist() for c in chains(succ)) == [0, 1, 2]
    assert sorted(int(i) for c in chains(succ) for i in c) == [0, 1, 2, 3]
    assert _relink(_summ([], [], np.zeros((0, 2)), np.zeros((0, 2)))).size == 0


def test_border_points() -> None:
    xy = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    assert border_points(xy, 1.0, np.array([[5, 5], [0.5, 5], [12, 5]])).tolist() == [False, True, True]


# ---------------------------------------------------------------------------------------------- end to end
def _table(rows: list[tuple[int, int, int, float, float]]) -> BoxTable:
    """rows of (object id, class, frame, x, y) -> a submission table of scene 5 (person-size boxes)."""
    a = np.array(rows, dtype=np.float64).reshape(-1, 5)
    n = len(a)
    size = np.tile([0.6, 0.46, 1.8], (n, 1))
    centre = np.column_stack([a[:, 3], a[:, 4], np.full(n, 0.9)])
    return BoxTable(np.full(n, 5), a[:, 1].astype(int), a[:, 0].astype(int), a[:, 2].astype(int), centre, size,
                    np.zeros(n)).sorted()


def _walk(oid: int, frames: range, x0: float, vx: float, y: float = 4.0, cls: int = 0) -> list:
    return [(oid, cls, f, x0 + vx * (f - frames.start) / 30.0, y) for f in frames]


def _parked(frames: range, first_id: int = 4) -> list:
    """Four tracks parked at the corners of the floor (its border: the zones' hull) over ``frames``."""
    return [r for k, (x, y) in enumerate([(0, 0), (10, 0), (10, 8), (0, 8)])
            for r in _walk(first_id + k, frames, x, 0.0, y)]


@pytest.fixture
def cams():
    return {c.id: c for c in three_cameras()}


def test_refine_relinks_fills_and_drops(tmp_path: Path, cams) -> None:
    # a person walking at 0.6 m/s, lost for 1 s in the middle (ids 1 and 2), with a 3-frame gap inside id 1;
    # a 3-frame false track (id 9); a second person far away (id 3)
    rows = _walk(1, range(0, 60), 3.0, 0.6) + _walk(2, range(90, 150), 3.0 + 0.6 * 3, 0.6)
    rows = [r for r in rows if not (30 <= r[2] < 33)]
    rows += _walk(9, range(10, 13), 7.0, 0.0, 6.0) + _walk(3, range(0, 150), 8.0, -0.3, 2.0)
    rows += _parked(range(0, 150))
    sub = tmp_path / "sub.txt"
    write_submission(sub, _table(rows))
    out = tmp_path / "out.txt"
    cfg = RefineConfig(head=False, fill_seconds=2.0)
    s = refine_submission(sub, out, cameras=cams, config=cfg)
    t = read_submission(out)
    assert s.links == 1 and s.tracks_in == 8 and s.tracks_out == 6
    assert sorted(set(t.object_id.tolist())) == [1, 3, 4, 5, 6, 7]
    one = t.frame[t.object_id == 1]
    assert one.min() == 0 and one.max() == 149 and len(one) == 150  # the 1 s gap and the 3 frames filled
    assert 9 not in t.object_id  # too few frames
    # interpolated inside the gap, on the straight line
    m = (t.object_id == 1) & (t.frame == 75)
    assert np.allclose(t.centre[m, :2], [[3.0 + 0.6 * 2.5, 4.0]], atol=0.05)
    # every output row of one id in one frame only once
    key = t.object_id * 100000 + t.frame
    assert np.unique(key).size == key.size
    # same input, same bytes
    out2 = tmp_path / "out2.txt"
    refine_submission(sub, out2, cameras=cams, config=cfg)
    assert out.read_bytes() == out2.read_bytes()


def test_refine_steps_switch_off(tmp_path: Path, cams) -> None:
    rows = _walk(1, range(0, 60), 3.0, 0.6) + _walk(2, range(90, 150), 4.8, 0.6)
    sub = tmp_path / "sub.txt"
    write_submission(sub, _table(rows))
    off = RefineConfig(relink=False, smooth=False, smooth_yaw=False, size=False, fill=False, head=False,
                       hold_unseen=False)
    s = refine_submission(sub, tmp_path / "o.txt", cameras=cams, config=off)
    a, b = read_submission(sub), read_submission(tmp_path / "o.txt")
    assert s.links == 0 and len(a) == len(b)
    b = b.sorted()
    assert np.array_equal(a.object_id, b.object_id) and np.allclose(a.centre, b.centre, atol=1e-4)


def test_head_extension_and_hold(tmp_path: Path, cams) -> None:
    rows = _walk(1, range(20, 80), 3.0, 0.6) + _walk(2, range(40, 80), 5.0, 0.0, 5.0)
    rows += _parked(range(0, 80))
    sub = tmp_path / "sub.txt"
    write_submission(sub, _table(rows))
    out = tmp_path / "o.txt"
    s = refine_submission(sub, out, cameras=cams, config=RefineConfig(relink=False), head_frames=8,
                          unseen_fraction=0.0)
    t = read_submission(out)
    assert t.frame[t.object_id == 1].min() == 12 and s.head_rows == 16
    x12 = t.centre[(t.object_id == 1) & (t.frame == 12), 0]
    assert np.allclose(x12, 3.0 - 0.6 * 8 / 30, atol=0.03)  # extrapolated backwards along the motion
    # where the GT keeps unseen objects, the still track inside the floor is held to the sequence start
    s = refine_submission(sub, out, cameras=cams, config=RefineConfig(relink=False, zone_radius=0.1),
                          head_frames=8, unseen_fraction=0.2)
    t = read_submission(out)
    assert t.frame[t.object_id == 2].min() == 0 and s.held_rows >= 40


def test_store_blocks_and_errors(tmp_path: Path) -> None:
    rows = _walk(1, range(0, 50), 0.0, 1.0) + _walk(2, range(10, 40), 5.0, -1.0)
    sub = tmp_path / "sub.txt"
    write_submission(sub, _table(rows))
    with TrackStore(sub) as one, TrackStore(sub, block_rows=7) as many:
        assert one.object_ids.tolist() == many.object_ids.tolist() == [1, 2]
        for i in (1, 2):
            a, b = one.track(i), many.track(i)
            assert np.array_equal(a.frame, b.frame) and np.array_equal(a.centre, b.centre)
    with pytest.raises(SceneFormatError, match="frame 10"):
        with TrackStore(sub, block_rows=7) as st:
            st.track([1, 2])  # overlapping ids as one track: refused, naming the frame
    lines = sub.read_text().splitlines()
    lines[20] = lines[20].replace(" 0 1 ", " 0 x ", 1) if " 0 1 " in lines[20] else "5 0 1 x 0 0 0 1 1 1 0"
    bad = tmp_path / "bad.txt"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(SceneFormatError, match=r"bad.txt: line 21"):
        TrackStore(bad, block_rows=7)
    with pytest.raises(SceneFormatError, match="evidence"):
        TrackStore(sub, evidence=sub)  # not an evidence file


def test_refine_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from scene_factory import make_scene

    scene = make_scene(tmp_path / "Warehouse_005", frames=3)
    rows = _walk(1, range(0, 60), 3.0, 0.6) + _walk(2, range(90, 150), 4.8, 0.6)
    rows += _parked(range(0, 150))
    sub = tmp_path / "sub.txt"
    write_submission(sub, _table(rows))
    out = tmp_path / "r.txt"
    assert main(["refine", str(sub), "--scene", str(scene), "-o", str(out), "--json", str(tmp_path / "r.json")]) == 0
    assert "links 1" in capsys.readouterr().out and out.is_file() and (tmp_path / "r.json").is_file()
    assert main(["refine", str(sub), "--scene", str(scene), "-o", str(sub)]) == 2
    assert "overwrite" in capsys.readouterr().err
    assert main(["refine", str(sub), "--scene", str(scene), "-o", str(out), "--set", "refine.nope=1"]) == 2


# ---------------------------------------------------------------------------------------------- evidence
@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from mtmc3d.sim.generate import generate_scene, preset_config

    return generate_scene(tmp_path_factory.mktemp("refine") / "Warehouse_003", preset_config("tiny"))


@pytest.mark.slow
def test_evidence_leaves_the_online_output_unchanged_and_offline_runs(tiny: Path, tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    from mtmc3d.refine.evidence import appearance_path, parse_evidence_block, read_header

    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    assert main(["track", str(tiny), "-o", str(a), "--no-progress", "--frames", "0:60"]) == 0
    assert main(["track", str(tiny), "-o", str(b), "--no-progress", "--frames", "0:60", "--evidence"]) == 0
    assert a.read_bytes() == b.read_bytes()
    ev = Path(str(b) + ".evidence")
    cams = read_header(ev)
    m = parse_evidence_block(ev.read_text(), ev)
    sub = read_submission(b)
    assert len(m) == len(sub) and len(cams) >= 2
    assert set(m[:, 1].astype(int).tolist()) == set(sub.object_id.tolist())
    assert (m[:, 4] >= 1).any() and (m[:, 5] < (1 << len(cams))).all()
    assert appearance_path(ev).is_file()
    capsys.readouterr()
    r = tmp_path / "r.txt"
    assert main(["track", str(tiny), "-o", str(r), "--no-progress", "--frames", "0:60", "--offline", "--eval"]) == 0
    text = capsys.readouterr().out
    assert "refined" in text and "HOTA=" in text
    assert (tmp_path / "r.online.txt").read_bytes() == a.read_bytes()
    assert len(read_submission(r)) > 0


def test_bad_evidence_is_named(tmp_path: Path) -> None:
    from mtmc3d.refine.evidence import MAGIC, parse_evidence_block

    p = tmp_path / "e.evidence"
    p.write_text(f"{MAGIC} cameras=Camera\n0 1 0 1 1 1 0.9\n1 1 0 2 1 1 0.9\n")
    with pytest.raises(SceneFormatError, match=r"e.evidence: line 3: field 'observed'"):
        parse_evidence_block(p.read_text(), p)


def test_moving_ends_carried_on_where_no_camera_sees(tmp_path: Path) -> None:
    """Where the GT keeps unseen objects, a track that starts / ends moving goes on along its line for the
    priors' unseen move length, only over frames whose box centre no camera's view holds."""
    from mtmc3d.geometry.camera import Camera
    from mtmc3d.refine.refiner import _in_view

    # one camera over the middle of the floor (x about 3.5-8.5 at y = 4), one over x < 1 or so
    cams = {c.id: c for c in (Camera.look_at("Camera", (6.0, -2.0, 5.0), (6.0, 4.0, 0.0), width=320, height=180,
                                             hfov_deg=40.0),
                              Camera.look_at("Camera_01", (0.0, -2.0, 5.0), (0.0, 4.0, 0.0), width=320,
                                             height=180, hfov_deg=20.0))}
    # id 1 enters at x = 2 walking +x at 0.6 m/s; id 2 walks -x from x = 3.6 and ends at x = 1.62
    rows = _walk(1, range(100, 200), 2.0, 0.6) + _walk(2, range(0, 100), 3.6, -0.6, y=3.8)
    rows += _parked(range(0, 300))
    sub = tmp_path / "sub.txt"
    write_submission(sub, _table(rows))
    out = tmp_path / "o.txt"
    cfg = RefineConfig(relink=False, merge=False)
    s = refine_submission(sub, out, cameras=cams, config=cfg, head_frames=8, unseen_fraction=0.2,
                          unseen_move_seconds=2.0)
    t = read_submission(out)
    f1 = t.frame[t.object_id == 1]
    x1 = t.centre[t.object_id == 1, 0]
    # the head (8 frames), then along the line back from x = 2 - 0.16 while no view holds it, 60 frames at most
    back = np.arange(91, 31, -1)
    xb = 2.0 + 0.6 * (back - 100) / 30.0
    seen = _in_view(cams, np.column_stack([xb, np.full(back.size, 4.0), np.full(back.size, 0.9)]))
    n = int(np.argmax(seen)) if seen.any() else back.size
    assert 0 < n < back.size  # the test's geometry: some frames hidden, then the narrow camera's view
    assert f1.min() == back[n - 1] and np.array_equal(f1, np.arange(back[n - 1], 200))
    assert np.allclose(x1[: n + 8], 2.0 + 0.6 * (f1[: n + 8] - 100) / 30.0, atol=0.03)
    assert np.allclose(t.yaw[(t.object_id == 1) & (t.frame < 92)], 0.0, atol=0.02)  # the line's heading
    # id 2 ends walking -x: carried on to the first frame the narrow camera sees it
    f2 = t.frame[t.object_id == 2]
    on = np.arange(100, 160)
    x_on = 3.6 - 0.6 * on / 30.0
    seen2 = _in_view(cams, np.column_stack([x_on, np.full(on.size, 3.8), np.full(on.size, 0.9)]))
    m = int(np.argmax(seen2)) if seen2.any() else on.size
    assert 0 < m < on.size and f2.max() == 99 + m
    assert s.unseen_move_rows == n + m
    # a ground truth that drops unseen objects, or the step off: no such rows
    for kw in ({"unseen_fraction": 0.0}, {"unseen_fraction": 0.2, "config": replace(cfg, unseen_moves=False)}):
        s = refine_submission(sub, out, cameras=cams, head_frames=8, unseen_move_seconds=2.0,
                              **{"config": cfg, **kw})
        assert s.unseen_move_rows == 0
