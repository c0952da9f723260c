"""MOT-ID-consistency temporal association (paper, "MOT ID Consistency Temporal Association").

Each frame, the clusters of the spatial stage are matched to multi-camera tracks in stages:

1. **Confirmed tracks, MOT ID consistency.** The overlap ``|G_j ∩ M_i^{t-1}|`` between each cluster's
   (camera, local id) keys and each track's keys of the previous frame is resolved optimally (Hungarian,
   maximum total overlap; equal overlaps broken by the age of the shared keys -- how long each has been
   with the track without interruption -- then by ground distance; a cluster farther than
   ``consistency_max_distance`` from the track is inadmissible). The matched cluster's "expected" elements
   (in both sets) take the track's id. "Unexpected" elements (in the cluster, not in the track):

   * ``temporal = "consistency"``: they take the id too (a camera that starts seeing the object joins it);
   * ``temporal = "consistency+split"`` (**track splitting**): an unexpected element of camera c whose track
     held another local id o of camera c at t-1, and o is observed at t (in another cluster), competes
     with o: if ``cos(u, E) > cos(o, E) + split_margin`` (E = mean embedding of the expected elements) the
     track splits -- u takes the id from t on and o is dropped from the track -- otherwise u is sent, with
     the other rejected elements of its cluster, to the later stages. Without a competitor, or without the
     embeddings to compare (explicit fall-back), u is accepted as in "consistency".

   Our addition (``keys_stay``): an element of the matched cluster whose key another candidate track held at
   t-1 stays with that track when it lies within its gate (a cluster that merged two objects does not hand
   one object's views to the other's track).

   Unmatched confirmed tracks become Lost at once (and so take part in stage 2 of the same frame: an object
   handed over from one camera to another, all local ids new, is re-matched without a gap).
2. **Lost tracks**: Hungarian on the cosine distance between cluster embedding and
   the track's gallery (<= ``lost_max_appearance_distance``), admissible only within a radius of the last
   position that grows with the time since the last match (ours, ``lost_radius_top_speed``: at most at the
   class's top speed learned from a training scene; ``lost_same_place``: with the classic descriptor a cluster
   at the track's place is matched on distance, whatever its colour histogram); a lost track needs a number
   of consecutive matches that grows with its lost duration before it is re-activated (and output again). Without
   embeddings on either side the cost is the ground distance over the radius, scaled to the same units.
   Our addition: a matching cascade, most recently seen lost tracks first (``lost_cascade_seconds``).
3. **Tentative tracks**: the same MOT-ID-consistency matching (and splitting); confirmed after
   ``confirm_hits`` consecutive matches, removed when unmatched.
4. Remaining clusters spawn tentative tracks; lost tracks expire.

Cost: stage 1 and 3 are O(K + T + nnz) to build the overlap matrix plus a Hungarian on T x K (T tracks,
K clusters), stage 2 O(L x K x G x D). Speed: benchmarks/bench_mtmc.py, docs/benchmarks/mtmc.md.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from mtmc3d.core.types import FloatArray, IntArray
from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.observations import KEY_STRIDE, Observations
from mtmc3d.mtmc.spatial import Clusters, summarise
from mtmc3d.mtmc.tracks import Track, TrackBook, TrackState

INADMISSIBLE = 1e6  # the cost of a (track, cluster) pair that may not match


def assign_admissible(cost: FloatArray, tracks: list[Track], groups: list[IntArray]
                      ) -> tuple[list[tuple[Track, IntArray]], list[IntArray], list[int]]:
    """Minimum-cost assignment of tracks (rows of ``cost``) to observation groups (columns), then the pairs
    whose cost is :data:`INADMISSIBLE` (or more) dropped. Returns ``(matches in track-row order, leftover
    groups, unmatched track rows)``."""
    rows, cols = linear_sum_assignment(cost)
    keep = cost[rows, cols] < INADMISSIBLE
    rows, cols = rows[keep].tolist(), cols[keep].tolist()
    used_r, used_c = set(rows), set(cols)
    matches = [(tracks[r], groups[c]) for r, c in zip(rows, cols, strict=True)]
    return (matches, [g for j, g in enumerate(groups) if j not in used_c],
            [i for i in range(len(tracks)) if i not in used_r])


def pool_clusters(obs: Observations, groups: list[IntArray]) -> Clusters:
    """Cluster summaries of a list of observation-index groups (label k = ``groups[k]``)."""
    label = np.full(len(obs), -1, dtype=np.int64)
    for k, g in enumerate(groups):
        label[g] = k
    used = label >= 0
    sub = summarise(obs.select(np.flatnonzero(used)), label[used], len(groups))
    return sub


def overlap_matrix(tracks: list[Track], obs: Observations, label: IntArray, k: int, step: int | None = None
                   ) -> FloatArray:
    """(T, K) number of each track's previous keys found among each cluster's current keys.

    ``label`` (N,) is the cluster (``0..k-1``) of each observation, -1 for observations not in play. With
    ``step`` (the current update step) each shared key counts its age instead (consecutive steps with the
    track, ``step - key_since``).
    """
    out = np.zeros((len(tracks), k))
    if not tracks or k == 0 or len(obs) == 0:
        return out
    okeys = obs.key
    order = np.argsort(okeys, kind="stable")
    skeys = okeys[order]
    tk = np.concatenate([t.keys for t in tracks])
    if tk.size == 0:
        return out
    ti = np.repeat(np.arange(len(tracks)), [t.keys.shape[0] for t in tracks])
    weight = np.ones(tk.shape[0]) if step is None else \
        (step - np.concatenate([t.key_since for t in tracks])).astype(np.float64)
    pos = np.searchsorted(skeys, tk)
    pos = np.minimum(pos, skeys.shape[0] - 1)
    hit = skeys[pos] == tk
    oi = order[pos[hit]]
    lab = label[oi]
    ok = lab >= 0
    np.add.at(out, (ti[hit][ok], lab[ok]), weight[hit][ok])
    return out


def consistency_match(tracks: list[Track], obs: Observations, groups: list[IntArray], config: MTMCConfig,
                      split: bool, step: int, book: TrackBook | None = None, frame: int | None = None
                      ) -> tuple[list[tuple[Track, IntArray]], list[IntArray], list[int]]:
    """MOT-ID-consistency matching of tracks to clusters (stage 1 and 3).

    Args:
        tracks: candidate tracks (rows).
        obs: the frame's observations.
        groups: clusters as observation-index arrays (columns).
        config: thresholds.
        split: apply track splitting to unexpected elements.
        step: the current update step (for the age of the tracks' keys).
        book, frame: with both, each track's gate is centred on its predicted position with its per-class
            radius (:meth:`TrackBook.predicted_xy`, :meth:`TrackBook.gate`); else the last position and
            ``consistency_max_distance``. With embeddings on both sides a cluster whose mean embedding is
            farther than ``consistency_max_appearance_distance`` from the track's is inadmissible too.

    Returns:
        ``(matches, leftover, unmatched_tracks)``: per matched track the observations it takes, the groups
        left for later stages (unmatched clusters and elements rejected by splitting), and the indices of
        unmatched tracks.
    """
    k = len(groups)
    if not tracks or k == 0:
        return [], list(groups), list(range(len(tracks)))
    label = np.full(len(obs), -1, dtype=np.int64)
    for j, g in enumerate(groups):
        label[g] = j
    ov = overlap_matrix(tracks, obs, label, k)
    cen = np.stack([obs.xy[g].mean(axis=0) for g in groups])
    if book is not None and frame is not None:
        txy = np.stack([book.predicted_xy(t, frame) for t in tracks])
        gate = np.array([book.gate(t, frame) for t in tracks])
    else:
        txy = np.stack([t.xy for t in tracks])
        gate = np.full(len(tracks), config.consistency_max_distance)
    dist = np.linalg.norm(txy[:, None, :] - cen[None, :, :], axis=2)
    ov[dist > gate[:, None]] = 0.0
    if config.consistency_max_appearance_distance < 2.0 and obs.embedding is not None:
        _appearance_gate(ov, tracks, obs, groups, config.consistency_max_appearance_distance)
    # lexicographic objective: overlap count first; among equal counts the cluster holding the track's
    # longest-held keys (share of the track's key age), then the nearer one. Every tie term is < 1 and
    # scaled by 1 / (min(T, K) + 1), so no sum of tie terms can outweigh one shared key.
    age = overlap_matrix(tracks, obs, label, k, step=step)
    total = np.array([max(float((step - t.key_since).sum()), 1.0) for t in tracks])
    tie = 0.9 * age / total[:, None] + 0.09 * (1.0 - np.minimum(dist / gate[:, None], 1.0))
    cost = np.where(ov > 0, -(ov + tie / (min(len(tracks), k) + 1)), 0.0)
    rows, cols = linear_sum_assignment(cost)
    present = _KeyIndex(obs)
    matches: list[tuple[Track, IntArray]] = []
    leftover: list[IntArray] = []
    matched_rows: set[int] = set()
    matched_cols: set[int] = set()
    taken: dict[int, list[IntArray]] = {}
    for r, c in zip(rows.tolist(), cols.tolist(), strict=True):
        if ov[r, c] <= 0:
            continue
        matched_rows.add(r)
        matched_cols.add(c)
        take, rejected = _expected_and_accepted(tracks[r], groups[c], obs, present, config, split)
        taken.setdefault(r, []).append(take)
        if rejected.size:
            leftover.append(rejected)
    if config.keys_stay:
        _keys_stay(taken, tracks, obs, txy, gate)
        matched_rows = set(taken)
    matches = [(tracks[r], np.concatenate(parts)) for r, parts in taken.items()]
    leftover.extend(groups[j] for j in range(k) if j not in matched_cols)
    unmatched = [i for i in range(len(tracks)) if i not in matched_rows]
    return matches, leftover, unmatched


def _keys_stay(taken: dict[int, list[IntArray]], tracks: list[Track], obs: Observations, txy: FloatArray,
               gate: FloatArray) -> None:
    """In place (``mtmc.keys_stay``): the elements a track took whose keys another of ``tracks`` held at t-1
    move to that track when they lie within its gate (it then counts as matched). A key held by several
    tracks belongs to the first of them. One vectorised owner lookup over all taken elements; the per-track
    loop runs only where something moves."""
    rows = list(taken)
    n_parts = {r: len(taken[r]) for r in rows}
    parts = [np.concatenate(taken[r]) if taken[r] else np.zeros(0, dtype=np.int64) for r in rows]
    sizes = np.array([p.size for p in parts], dtype=np.int64)
    if sizes.sum() and tracks:
        held = [t.keys for t in tracks]
        allk = np.concatenate(held).astype(np.int64)
        holder = np.repeat(np.arange(len(tracks), dtype=np.int64), [k.size for k in held])
        order = np.lexsort((holder, allk))
        sk, sh = allk[order], holder[order]
        first = np.ones(sk.size, dtype=bool)
        first[1:] = sk[1:] != sk[:-1]
        uk, uh = sk[first], sh[first]
        take = np.concatenate(parts)
        row_of = np.repeat(np.array(rows, dtype=np.int64), sizes)
        q = obs.key[take]
        own = row_of
        if uk.size:
            at = np.minimum(np.searchsorted(uk, q), uk.size - 1)
            own = np.where(uk[at] == q, uh[at], row_of)
        move = (own != row_of) & (np.linalg.norm(obs.xy[take] - txy[own], axis=1) <= gate[own])
        if move.any():
            bounds = np.concatenate([[0], np.cumsum(sizes)])
            for k, r in enumerate(rows):
                a, b = int(bounds[k]), int(bounds[k + 1])
                m, o_k, t_k = move[a:b], own[a:b], take[a:b]
                if not m.any():
                    continue
                taken[r] = [t_k[~m]] + taken[r][n_parts[r]:]  # and what earlier tracks moved in
                for o in np.unique(o_k[m]).tolist():
                    taken.setdefault(int(o), []).append(t_k[m & (o_k == o)])
    for r in [r for r, ps in taken.items() if sum(p.size for p in ps) == 0]:
        del taken[r]


def _appearance_gate(ov: FloatArray, tracks: list[Track], obs: Observations, groups: list[IntArray],
                     max_distance: float) -> None:
    """In place: zero the overlap of track / cluster pairs whose appearances disagree (cluster mean embedding
    to the track's EMA embedding, cosine distance > ``max_distance``); pairs without embeddings stay."""
    emb, has = obs.embedding, obs.has_embedding
    assert emb is not None
    for j in np.flatnonzero(ov.any(axis=0)):
        g = groups[j][has[groups[j]]]
        if g.size == 0:
            continue
        v = emb[g].astype(np.float64).sum(axis=0)
        nv = np.sqrt(v.dot(v))   # np.linalg.norm of a vector, without its Python wrapper
        if nv <= 0:
            continue
        v /= nv
        for i in np.flatnonzero(ov[:, j] > 0):
            t = tracks[i]
            if t.embedding is not None and 1.0 - float(t.embedding.astype(np.float64) @ v) > max_distance:
                ov[i, j] = 0.0


class _KeyIndex(dict):
    """Observation index of each key present in this frame, built on first use."""

    def __init__(self, obs: Observations) -> None:
        super().__init__()
        self._obs: Observations | None = obs

    def _fill(self) -> None:
        if self._obs is not None:
            self.update({q: i for i, q in enumerate(self._obs.key.tolist())})
            self._obs = None

    def __contains__(self, key: object) -> bool:
        self._fill()
        return super().__contains__(key)

    def __getitem__(self, key: int) -> int:
        self._fill()
        return super().__getitem__(key)


def _expected_and_accepted(track: Track, members: IntArray, obs: Observations, present: _KeyIndex,
                           config: MTMCConfig, split: bool) -> tuple[IntArray, IntArray]:
    """Split a matched cluster into the observations the track takes and those sent to later stages."""
    if not split:
        return members, members[:0]
    held = set(track.keys.tolist())
    expected = np.array([q in held for q in obs.key[members].tolist()], dtype=bool)
    if expected.all():
        return members, members[:0]
    accept = expected.copy()
    emb = obs.embedding
    e_mean = None
    if emb is not None:
        eh = members[expected & obs.has_embedding[members]]
        if eh.size:
            v = emb[eh].astype(np.float64).sum(axis=0)
            nv = np.sqrt(v.dot(v))   # np.linalg.norm of a vector, without its Python wrapper
            e_mean = v / nv if nv > 0 else None
    track_cams = track.keys // KEY_STRIDE
    for i in np.flatnonzero(~expected):
        u = int(members[i])
        cam = int(obs.camera[u])
        rivals = [present[int(q)] for q in track.keys[track_cams == cam] if int(q) in present]
        if not rivals:
            accept[i] = True  # no competing old local id observed now: a camera joins
            continue
        o = rivals[0]
        if e_mean is None or not (obs.has_embedding[u] and obs.has_embedding[o]):
            accept[i] = True  # cannot compare appearance: behave as "consistency"
            continue
        s_u = float(emb[u].astype(np.float64) @ e_mean)
        s_o = float(emb[o].astype(np.float64) @ e_mean)
        accept[i] = s_u > s_o + config.split_margin
    return members[accept], members[~accept]


def rejoin(matches: list[tuple[Track, IntArray]], pool: list[IntArray], tracks: list[Track], obs: Observations,
           frame: int, config: MTMCConfig) -> tuple[list[tuple[Track, IntArray]], list[IntArray]]:
    """Stage 1b (``rejoin_frames``): leftover views rejoin the matched track their key was recently with.

    A view of a leftover group joins matched track T when its (camera, local id) key was with T within
    ``rejoin_frames`` frames (and with no other track more recently), no other confirmed or lost track
    matched within those frames holds the key from its last match (a key of a track lost longer ago is no
    claim), T's match has no view of that camera yet, the view has T's class and lies within
    ``ground_cut[class]`` of the centroid of T's match. Views are taken in observation order; the groups
    they leave keep the rest. Returns ``(matches, pool)``. Cost: O(N + sum of the tracks' recent keys).
    """
    if not matches or not pool:
        return matches, pool
    since = frame - config.rejoin_frames
    holder: dict[int, tuple[int, int]] = {}  # key -> (last frame, match index); -1 index = ambiguous
    for k, (t, _) in enumerate(matches):
        for q, f in t.recent.items():
            if f < since:
                continue
            prev = holder.get(q)
            if prev is None or f > prev[0]:
                holder[q] = (f, k)
            elif f == prev[0] and prev[1] != k:
                holder[q] = (f, -1)
    if not holder:
        return matches, pool
    matched = {id(t): k for k, (t, _) in enumerate(matches)}
    for t in tracks:  # a key another (non-tentative) track held at t-1 stays that track's to claim
        if t.state == TrackState.TENTATIVE or t.last_frame < since:  # keys older than the window: no claim
            continue
        k_own = matched.get(id(t), -2)
        for q in t.keys.tolist():
            h = holder.get(q)
            if h is not None and h[1] != k_own:
                holder[q] = (h[0], -1)
    members = [m for _, m in matches]
    cams = [set(obs.camera[m].tolist()) for m in members]
    cen = [obs.xy[m].mean(axis=0) if m.size else None for m in members]
    cut = np.asarray(config.ground_cut)
    cen_all = np.stack([c if c is not None else np.full(2, np.inf) for c in cen])
    far = np.asarray(config.max_ground_distance)
    new_pool: list[IntArray] = []
    for g in pool:
        keep = np.ones(g.size, dtype=bool)
        for j, i in enumerate(g.tolist()):
            h = holder.get(int(obs.key[i]))
            if h is None or h[1] < 0:
                continue
            k = h[1]
            cam = int(obs.camera[i])
            t = matches[k][0]
            if cam in cams[k] or cen[k] is None or int(obs.class_id[i]) != t.class_id:
                continue
            cls = int(obs.class_id[i])
            d = np.hypot(*(obs.xy[i] - cen_all).T)
            if d[k] > cut[cls]:
                continue
            if not _most_alike(i, k, d <= far[cls], matches, obs):
                continue
            members[k] = np.append(members[k], i)
            cams[k].add(cam)
            keep[j] = False
        if keep.all():
            new_pool.append(g)
        elif keep.any():
            new_pool.append(g[keep])
    return [(t, m) for (t, _), m in zip(matches, members, strict=True)], new_pool


def _most_alike(i: int, k: int, near: np.ndarray, matches: list[tuple[Track, IntArray]], obs: Observations) -> bool:
    """Whether view ``i`` looks more like track ``k`` than like every other matched track of its class that is
    ``near`` it (smallest gallery distance); True without embeddings to compare."""
    emb = obs.embedding
    if emb is None or not obs.has_embedding[i]:
        return True
    cls = int(obs.class_id[i])
    rivals = [j for j in np.flatnonzero(near).tolist() if j != k and matches[j][0].class_id == cls]
    if not rivals:
        return True
    e = emb[i:i + 1]
    mine = float(matches[k][0].gallery_distance(e)[0])
    return all(mine < float(matches[j][0].gallery_distance(e)[0]) for j in rivals)


def match_lost(book: TrackBook, tracks: list[Track], obs: Observations, groups: list[IntArray], frame: int,
               config: MTMCConfig) -> tuple[list[tuple[Track, IntArray]], list[IntArray]]:
    """Stage 2: Hungarian of lost tracks to clusters on appearance within the growing radius.

    Matching cascade (our addition, as DeepSORT's): the lost tracks are matched level by level, most recently
    seen first -- level boundaries ``lost_cascade_seconds`` on the time since the last match -- so that an old
    fragment of an object cannot take over from the track that followed it moments ago when their
    appearance is equally close. An empty ``lost_cascade_seconds`` gives one Hungarian over all lost tracks.

    Returns ``(matches, leftover groups)``.
    """
    bounds = np.asarray(config.lost_cascade_seconds, dtype=np.float64)
    if bounds.size == 0 or len(tracks) < 2:
        return _match_lost(book, tracks, obs, groups, frame, config)
    gap = np.array([(frame - t.last_frame - 1) / book.fps for t in tracks])
    level = np.searchsorted(bounds, gap, side="left")
    matches: list[tuple[Track, IntArray]] = []
    left = list(groups)
    for lv in np.unique(level):
        if not left:
            break
        m, left = _match_lost(book, [t for t, v in zip(tracks, level, strict=True) if v == lv], obs, left, frame,
                              config)
        matches += m
    return matches, left


def _match_lost(book: TrackBook, tracks: list[Track], obs: Observations, groups: list[IntArray], frame: int,
                config: MTMCConfig) -> tuple[list[tuple[Track, IntArray]], list[IntArray]]:
    if not tracks or not groups:
        return [], list(groups)
    cl = pool_clusters(obs, groups)
    radius = np.array([book.lost_radius(t, frame) for t in tracks])
    txy = np.stack([t.xy for t in tracks])
    dist = np.linalg.norm(txy[:, None, :] - cl.centroid[None, :, :], axis=2)
    gmax = config.lost_max_appearance_distance
    cost = gmax * dist / radius[:, None]  # ground fall-back in appearance units
    near = dist <= radius[:, None]
    if config.lost_same_class:
        near &= np.array([t.class_id for t in tracks], dtype=np.int64)[:, None] == cl.class_id[None, :]
    if cl.embedding is not None:
        here = dist <= config.lost_same_place  # at the lost track's place: where it is decides, not the looks
        for i in np.flatnonzero(near.any(axis=1)):  # appearance only where some cluster is inside the radius
            t = tracks[i]
            if t.embedding is None:
                continue
            app = t.gallery_distance(cl.embedding)
            cost[i] = np.where(cl.has_embedding & ~here[i], app, cost[i])
    cost = np.where(~near | (cost > gmax), INADMISSIBLE, cost)
    matches, left, _ = assign_admissible(cost, tracks, groups)
    return matches, left


def apply_lost_matches(book: TrackBook, matches: list[tuple[Track, IntArray]], obs: Observations,
                       frame: int) -> None:
    """Update lost tracks matched in stage 2 and re-activate those with enough consecutive matches."""
    for t, m in matches:
        consecutive = t.last_step == book.step - 1 and t.hits > 0
        if not consecutive:
            t.needed_hits = book.required_hits(frame - t.lost_frame)
        book.observe(t, frame, obs, m)
        if not consecutive:
            t.hits = 1
        if t.hits >= t.needed_hits:
            book.confirm(t)


class StagedAssociator:
    """The stage order shared by both temporal associations: confirmed, lost, tentative, spawn, expire.

    Subclasses define :meth:`match` (how confirmed and tentative tracks take clusters).

    Args:
        config: stage settings.
        fps: frame rate (for the lost stage's per-second rates).
        top_speed: (C,) learned top speeds per class (:class:`TrackBook`), or None.
    """

    def __init__(self, config: MTMCConfig, fps: float = 30.0, top_speed: FloatArray | None = None) -> None:
        self.config = config
        self.book = TrackBook(config, fps, top_speed)
        self._frame: int | None = None  # the frame being associated

    def match(self, tracks: list[Track], obs: Observations, groups: list[IntArray], tentative: bool
              ) -> tuple[list[tuple[Track, IntArray]], list[IntArray], list[int]]:
        """Returns ``(matches, leftover groups, unmatched track indices)``."""
        raise NotImplementedError

    def step(self, frame: int, obs: Observations, clusters: Clusters) -> list[Track]:
        """Associate one frame; returns the tracks output at this frame (confirmed and matched now)."""
        c = self.config
        book = self.book
        self._frame = frame
        book.begin_frame()
        groups = clusters.groups()
        confirmed = book.with_state(TrackState.CONFIRMED)
        lost = book.with_state(TrackState.LOST)
        tentative = book.with_state(TrackState.TENTATIVE)

        matches, pool, unmatched = self.match(confirmed, obs, groups, False)
        if c.rejoin_frames > 0:
            matches, pool = rejoin(matches, pool, book.tracks, obs, frame, c)
        book.observe_many(matches, frame, obs)
        for i in unmatched:  # lost at once: they take part in this frame's stage 2 (e.g. a camera hand-over)
            book.mark_lost(confirmed[i])
            lost.append(confirmed[i])

        lost_matches, pool = match_lost(book, lost, obs, pool, frame, c)
        apply_lost_matches(book, lost_matches, obs, frame)

        tmatches, pool, tunmatched = self.match(tentative, obs, pool, True)
        book.observe_many(tmatches, frame, obs)
        for t, _ in tmatches:
            if t.hits >= c.confirm_hits:
                book.confirm(t)
        book.remove([tentative[i] for i in tunmatched])

        for g in pool:
            book.spawn(frame, obs, g)
        book.expire(frame)
        return [t for t in book.tracks if t.state == TrackState.CONFIRMED and book.matched_now(t)]


class ConsistencyAssociator(StagedAssociator):
    """Temporal association by MOT ID consistency (track splitting when ``config.split``)."""

    def match(self, tracks: list[Track], obs: Observations, groups: list[IntArray], tentative: bool
              ) -> tuple[list[tuple[Track, IntArray]], list[IntArray], list[int]]:
        return consistency_match(tracks, obs, groups, self.config, self.config.split, self.book.step,
                                 self.book, self._frame)
