"""The offline pass over a finished online run: merge, relink, smooth, size, fill, trim and extend its tracks.

Passes over the tracks of the submission (:class:`~mtmc3d.refine.store.TrackStore`, one track in memory at a
time; the rows the identity steps move between tracks are a :class:`~mtmc3d.refine.merge.Reassignment`
applied whenever a track is read):

0. **view bias** (with evidence) -- per class, how far the boxes one camera alone placed lie along its viewing
   ray from the rows of several cameras around them (:mod:`mtmc3d.refine.viewbias`); every later read of a
   track moves those rows back;
1. **noise** -- per class, the measurement and process noise of the centre and yaw from the differences of
   consecutive observed rows (:class:`~mtmc3d.refine.smooth.NoiseStats`);
2. **merge** (:mod:`mtmc3d.refine.merge`) -- every track's robust path, the per-class distance bound, and
   the rows of tracks that alternate with another one on one object (or duplicate it) moved to it;
3. **split** (optional) -- each track cut where it jumps onto another object (:func:`jumps`), the pieces
   given new ids; then the noise is learned again on the cleaned tracks;
4. **summaries** -- each track smoothed (:func:`~mtmc3d.refine.smooth.cv_smooth`) for its start / end
   position and velocity, its smoothed speeds into a per-class histogram (the speed bound of a gap is a high
   quantile of it), its moving frames' yaws against its velocity's heading (the online heading's lag,
   :mod:`mtmc3d.refine.yawlag`), its appearance from the evidence; then the relinking
   (:func:`~mtmc3d.refine.relink.relink`, the two sides of a cut first) and entry / exit zones
   (:func:`~mtmc3d.refine.relink.border_points`);
5. **chains** -- each chain of relinked tracklets as one track: the centre smoothed across all its observed
   frames, the yaw smoothed modulo pi (:func:`~mtmc3d.refine.smooth.smooth_yaw`), its moving frames' yaw taken
   from the learned lag later (:func:`~mtmc3d.refine.yawlag.shift_moving`) and its stops rebuilt as turns
   in place (:mod:`mtmc3d.refine.turns`), one median size; frames
   missing inside the chain filled from the smoothed state (only where a camera's view holds the object,
   unless the ground truth keeps unseen objects), coasted-only ends trimmed, the start extended backwards by
   the online confirmation delay, and a still track whose start / end lies inside the floor held in place to
   the sequence's start / end where the ground truth keeps unseen objects, and a track that starts / ends
   moving there carried on along the line of its well-seen path for the priors' ``unseen_move_seconds``
   while no camera's view holds its box (:meth:`Refiner._unseen_move`). Rows are written chain by chain
   (object id, then frame) into an atomic file.

Cost: O(N) array work per pass for N rows (banded solves), plus the merge's O(P (n_a + n_b)) over the P pairs
of tracks of one class that overlap in time and space and the relinking's O(P' log P') for P' candidate
pairs; memory O(rows of the longest chain + T + moved rows) for T tracks.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.histograms import quantile_edge
from mtmc3d.core.types import NUM_CLASSES, FloatArray, IntArray
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.atomic import atomic_write
from mtmc3d.io.submission import BoxTable, format_submission
from mtmc3d.refine.config import RefineConfig
from mtmc3d.refine.merge import PathStats, Reassignment, fetch, reassign
from mtmc3d.refine.relink import TrackSummaries, appearance_threshold, border_points, chains, relink
from mtmc3d.refine.smooth import NoiseStats, robust_cv_smooth, smooth_yaw
from mtmc3d.refine.store import Track, TrackStore, release_freed_memory
from mtmc3d.refine.support import DetectionSupport, supported_start
from mtmc3d.refine.turns import still_frames, stop_yaw
from mtmc3d.refine.viewbias import ViewBias
from mtmc3d.refine.yawlag import YawLag, shift_moving

SPEED_BIN = 0.02      # m/s per bin of the per-class speed histograms
SPEED_BINS = 1000     # up to 20 m/s
HULL_SAMPLES = 64     # floor positions kept per track for the zones' hull


@dataclass(frozen=True)
class RefineSummary:
    """What the offline pass did (counts over the scene) and how long it took."""

    tracks_in: int
    tracks_out: int
    links: int
    merged_rows: int
    duplicate_rows: int
    emptied: int
    cuts: int
    rejoined: int
    rows_in: int
    rows_out: int
    filled: int
    trimmed: int
    dropped_rows: int
    head_rows: int
    held_rows: int
    seconds: float
    learned: dict[str, Any] = field(default_factory=dict)
    head_cut_rows: int = 0
    unseen_move_rows: int = 0

    def as_dict(self) -> dict[str, Any]:
        from dataclasses import asdict

        return asdict(self)


@dataclass
class _Context:
    config: RefineConfig
    fps: float
    cameras: Mapping[str, Camera]
    unseen_kept: bool
    head_frames: int
    last_frame: int
    unseen_move_frames: int = 0
    yaw_lag: int = 0  # frames the online motion heading lags (learned in the summaries pass, mtmc3d.refine.yawlag)
    q: FloatArray = field(default_factory=lambda: np.ones(NUM_CLASSES))
    r: FloatArray = field(default_factory=lambda: np.full(NUM_CLASSES, 0.1))
    ys: FloatArray = field(default_factory=lambda: np.full(NUM_CLASSES, 0.05))
    yr: FloatArray = field(default_factory=lambda: np.full(NUM_CLASSES, 0.3))
    speed: FloatArray = field(default_factory=lambda: np.full(NUM_CLASSES, 2.0))
    re: Reassignment | None = None
    klass: dict[int, int] = field(default_factory=dict)         # track id -> class, with the split pieces
    pieces: list[list[int]] = field(default_factory=list)       # the ids of each split track's pieces, in order
    bound: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))
    starts: dict[int, tuple[int, int]] = field(default_factory=dict)  # track id -> (first, first measured) frame
    support: DetectionSupport | None = None
    view_bias: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))


def _measured(t: Track) -> npt.NDArray[np.bool_]:
    """The rows the smoother takes as measurements: the observed ones (all when none is)."""
    return t.observed if t.observed.any() else np.ones(len(t), dtype=bool)


def _in_view(cameras: Mapping[str, Camera], centre: FloatArray) -> npt.NDArray[np.bool_]:
    """(n,) whether each box centre (n, 3) projects inside at least one camera's image, in front of it."""
    seen = np.zeros(centre.shape[0], dtype=bool)
    for cam in cameras.values():
        uv, z = cam.project(centre)
        seen |= (z > 0.1) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    return seen


def _smoothed(t: Track, ctx: _Context) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Dense frames over the measured interval with the smoothed xy (m, 2), velocity (m, 2) and yaw (m,)."""
    meas = _measured(t)
    f, xy, yaw = t.frame[meas], t.centre[meas, :2], t.yaw[meas]
    c = t.class_id
    frames, p, v, _ = robust_cv_smooth(f, xy, ctx.fps, float(ctx.q[c]), float(ctx.r[c]))
    pos = f - f[0]
    if not ctx.config.smooth:  # the measured values where there are some, the model's interpolation elsewhere
        p[pos] = xy
    if ctx.config.smooth_yaw:
        _, y = smooth_yaw(f, yaw, float(ctx.ys[c]), float(ctx.yr[c]))
    else:
        y = np.interp(frames, f, np.unwrap(yaw, period=np.pi))
        y[pos] = yaw
    return frames, p, v, y


class Refiner:
    """The offline pass (module docstring) for one scene.

    Args:
        config: the ``refine`` settings.
        cameras: the scene's calibrated cameras (fps, and which floor positions a camera's view holds).
        unseen_fraction: the priors' share of training GT rows no camera sees (NaN = unknown: not kept).
        head_frames: the online system's confirmation delay in frames (the start extension).
        detections: the scene's detections folder; with it (and ``config.head_support``) a frame of a start
            extension is kept only where a detection supports it (:mod:`mtmc3d.refine.support`).
        default_noise: (q, r) per class, used where a class has too few rows to learn them.
        turn_rate, yaw_offset: (C,) the priors' turn rates (rad per frame, NaN = unknown) and heading-to-yaw
            offsets, for the stops' turns (``config.turns``; None: no turns).
    """

    def __init__(self, config: RefineConfig, cameras: Mapping[str, Camera], *, unseen_fraction: float = float("nan"),
                 head_frames: int = 8, default_noise: tuple[FloatArray, FloatArray] | None = None,
                 detections: str | Path | None = None, turn_rate: npt.ArrayLike | None = None,
                 yaw_offset: npt.ArrayLike | None = None, unseen_move_seconds: float = float("nan")):
        self.config = config
        self.turn_rate = (np.full(NUM_CLASSES, np.nan) if turn_rate is None
                          else np.asarray(turn_rate, dtype=np.float64).reshape(NUM_CLASSES))
        self.yaw_offset = (np.zeros(NUM_CLASSES) if yaw_offset is None
                           else np.asarray(yaw_offset, dtype=np.float64).reshape(NUM_CLASSES))
        self.detections = Path(detections) if detections is not None else None
        self.cameras = dict(cameras)
        fps = float(np.median([c.fps for c in self.cameras.values()])) if self.cameras else 30.0
        self.fps = fps if fps > 0 else 30.0
        self.unseen_kept = bool(np.isfinite(unseen_fraction) and unseen_fraction > config.unseen_fraction)
        self.head_frames = int(config.head_frames if config.head_frames >= 0 else head_frames)
        move = float(unseen_move_seconds) if np.isfinite(unseen_move_seconds) and unseen_move_seconds > 0 else 0.0
        self.unseen_move_frames = int(round(move * self.fps)) if config.unseen_moves and self.unseen_kept else 0
        self.default_noise = default_noise or (np.full(NUM_CLASSES, 1.0), np.full(NUM_CLASSES, 0.1))

    # ------------------------------------------------------------------------------------------ passes
    def run(self, submission: str | Path, out: str | Path, *, evidence: str | Path | None = None,
            tmp: str | Path | None = None) -> RefineSummary:
        t0 = time.perf_counter()
        with TrackStore(submission, evidence, tmp=tmp) as store:
            ctx = _Context(self.config, self.fps, self.cameras, self.unseen_kept, self.head_frames, -1,
                           self.unseen_move_frames)
            ctx.klass = dict(zip(store.object_ids.tolist(), store.class_ids.tolist(), strict=True))
            if self.config.view_bias and store.has_evidence:
                ctx.view_bias = self._view_bias(store)
            self._noise(store, ctx)
            if self.config.merge:
                ctx.re = self._merge(store, ctx)
            if self.config.split:
                if ctx.re is None:
                    ctx.re = Reassignment()
                self._split(store, ctx)
            if ctx.re:  # the noise of the cleaned tracks (id flicker and swaps inflated the first estimate)
                self._noise(store, ctx)
            ids = np.asarray(sorted(ctx.klass), dtype=np.int64)
            release_freed_memory()
            summ, hull_xy = self._summaries(store, ctx, ids, evidence)
            release_freed_memory()
            emptied = int(np.sum(summ.observed[: store.object_ids.size] < 0))
            at_entry = border_points(hull_xy, self.config.zone_radius, summ.start_xy)
            at_exit = border_points(hull_xy, self.config.zone_radius, summ.end_xy)
            if self.config.relink:
                thr = appearance_threshold(summ, self.config.appearance_quantile)
                succ = relink(summ, fps=self.fps, speed=ctx.speed, slack=self.config.gap_slack,
                              max_gap=int(round(self.config.max_gap_seconds * self.fps)), app_threshold=thr,
                              at_exit=at_exit, at_entry=at_entry, origin=_origins(ids, ctx.pieces),
                              cut_ends=_cut_ends(ids, ctx.pieces) if self.config.split_strict else None)
            else:
                thr = float("nan")
                succ = np.full(len(summ), -1, dtype=np.int64)
            links = int((succ >= 0).sum())
            rejoined = _rejoin(succ, ids, ctx.pieces)
            if self.detections is not None and self.config.head and self.config.head_support and self.head_frames > 0:
                ctx.support = self._support(ctx, store.camera_ids)
                release_freed_memory()
            counts = dict.fromkeys(("rows_out", "filled", "trimmed", "dropped_rows", "head_rows", "held_rows",
                                    "head_cut_rows", "unseen_move_rows"), 0)
            n_out = 0
            sid = store.scene_id or 0
            with atomic_write(out) as fh:
                for n_ch, ch in enumerate(chains(succ)):
                    if n_ch % 64 == 63:
                        release_freed_memory()
                    t = _read(store, ctx, ids[ch], int(np.bincount(summ.class_id[ch]).argmax()))
                    table = self._chain(t, ctx, bool(at_entry[ch[0]]), bool(at_exit[ch[-1]]), counts, sid,
                                        linked=len(ch) > 1)
                    if table is not None and len(table):
                        fh.write(format_submission(table))
                        counts["rows_out"] += len(table)
                        n_out += 1
            learned = {"q": ctx.q.round(4).tolist(), "r": ctx.r.round(4).tolist(),
                       "yaw_step": ctx.ys.round(4).tolist(), "yaw_noise": ctx.yr.round(4).tolist(),
                       "speed": ctx.speed.round(3).tolist(), "appearance_threshold": thr,
                       "unseen_kept": self.unseen_kept, "head_frames": self.head_frames,
                       "unseen_move_frames": self.unseen_move_frames, "yaw_lag_frames": ctx.yaw_lag,
                       "entry_zone_starts": int(at_entry.sum()), "exit_zone_ends": int(at_exit.sum()),
                       "merge_bound": ctx.bound.round(3).tolist(), "view_bias": ctx.view_bias.round(3).tolist()}
            re = ctx.re or Reassignment()
            return RefineSummary(tracks_in=store.object_ids.size, tracks_out=n_out, links=links,
                                 merged_rows=re.count("merged"), duplicate_rows=re.count("duplicates"),
                                 emptied=emptied, cuts=ids.size - store.object_ids.size, rejoined=rejoined,
                                 rows_in=store.rows, seconds=time.perf_counter() - t0, learned=learned, **counts)

    def _summaries(self, store: TrackStore, ctx: _Context, ids: IntArray,
                   evidence: str | Path | None) -> tuple[TrackSummaries, FloatArray]:
        n = ids.size
        first, last, nobs = (np.zeros(n, dtype=np.int64) for _ in range(3))
        sxy, exy, sv, ev = (np.zeros((n, 2)) for _ in range(4))
        hist = np.zeros((NUM_CLASSES, SPEED_BINS), dtype=np.int64)
        hull: list[FloatArray] = []
        cls = np.asarray([ctx.klass[i] for i in ids.tolist()], dtype=np.int64)
        cfg = self.config
        lags = YawLag(int(round(cfg.yaw_lag_max_seconds * ctx.fps)) if cfg.yaw_lag else 0)
        for k, i in enumerate(ids.tolist()):
            t = _read(store, ctx, i)
            if len(t) == 0:  # every row went to other tracks (merge): never linked
                first[k], last[k], nobs[k] = -(10 ** 9), -(10 ** 9), -1
                continue
            frames, p, v, yaw = _smoothed(t, ctx)
            if cfg.yaw_lag:
                lags.add(v, yaw, ~self._still(p, v, ctx), float(self.yaw_offset[t.class_id]))
            first[k], last[k], nobs[k] = t.frame[0], t.frame[-1], int(t.observed.sum())
            ctx.starts[i] = (int(t.frame[0]), int(t.frame[_measured(t)][0]))
            sxy[k], exy[k], sv[k], ev[k] = t.centre[0, :2], t.centre[-1, :2], v[0], v[-1]
            meas = _measured(t)
            sxy[k] = p[t.frame[meas][0] - frames[0]]
            exy[k] = p[t.frame[meas][-1] - frames[0]]
            sp = np.linalg.norm(v, axis=1)
            np.add.at(hist[t.class_id], np.minimum((sp / SPEED_BIN).astype(np.int64), SPEED_BINS - 1), 1)
            step = max(1, len(p) // HULL_SAMPLES)
            hull.append(p[::step])
        ctx.yaw_lag = lags.lag()
        for c in range(NUM_CLASSES):
            if hist[c].sum() >= 30:
                ctx.speed[c] = quantile_edge(hist[c], self.config.speed_quantile, SPEED_BIN)
        dim = 0
        head = tail = np.zeros((n, 0))
        if evidence is not None:
            from mtmc3d.refine.evidence import read_appearance

            aid, h, tl = read_appearance(evidence)
            if aid.size:
                dim = h.shape[1]
                head, tail = np.zeros((n, dim)), np.zeros((n, dim))
                pos = np.searchsorted(aid, ids)
                ok = pos < aid.size
                ok[ok] = aid[pos[ok]] == ids[ok]
                head[ok], tail[ok] = h[pos[ok]], tl[pos[ok]]
                # a split track: its first piece has the head appearance, its last one the tail
                row = {int(i): k for k, i in enumerate(ids.tolist())}
                for pcs in ctx.pieces:
                    ks = [row[p] for p in pcs]
                    tail[ks[-1]] = tail[ks[0]]
                    tail[ks[:-1]] = 0.0
        s = TrackSummaries(object_id=ids, class_id=cls, first=first, last=last, observed=nobs, start_xy=sxy,
                           end_xy=exy, start_v=sv, end_v=ev, head=head, tail=tail)
        return s, np.concatenate(hull) if hull else np.zeros((0, 2))

    def _support(self, ctx: _Context, camera_order: tuple[str, ...]) -> DetectionSupport:
        """The detection rows on the frames a start extension may take: the ``head_frames`` frames before each
        tracklet's first row and before its first measured row (a chain starts at one of them)."""
        assert self.detections is not None
        n = max(ctx.last_frame + 1, 1)
        need = np.zeros(n + 1, dtype=np.int64)
        for a, b in ctx.starts.values():
            for s in {a, b}:
                lo, hi = max(0, min(s, n) - self.head_frames), min(s, n)
                need[lo] += 1
                need[hi] -= 1
        frames = np.cumsum(need[:n]) > 0
        return DetectionSupport(self.detections, self.cameras, frames, camera_order=camera_order,
                                iou=self.config.head_iou)

    def _view_bias(self, store: TrackStore) -> FloatArray:
        """Learn the one-camera rows' along-ray bias per class (:mod:`mtmc3d.refine.viewbias`) over the stored
        tracks and make every later track read correct it."""
        vb = ViewBias(self.cameras, store.camera_ids,
                      window=max(1, int(round(self.config.view_bias_window_seconds * self.fps))))
        for i in store.object_ids.tolist():
            vb.add(store.track(i))
        bias = vb.bias()
        store.adjust = vb.apply
        return bias

    def _noise(self, store: TrackStore, ctx: _Context) -> None:
        noise = NoiseStats(self.fps)
        for i in store.object_ids.tolist():
            t = _read(store, ctx, i)
            if len(t) == 0:
                continue
            ctx.last_frame = max(ctx.last_frame, int(t.frame[-1]))
            m = _measured(t)
            noise.add(t.class_id, t.frame[m], t.centre[m, :2], t.yaw[m])
        ctx.q, ctx.r = noise.position_noise(*self.default_noise)
        ctx.ys, ctx.yr = noise.yaw_noise()

    def _path(self, t: Track, ctx: _Context) -> tuple[IntArray, FloatArray, FloatArray]:
        """The robustly smoothed path over the observed rows: (frames (m,), xy (m, 2), residual of each
        measured row)."""
        m = _measured(t)
        f, xy = t.frame[m], t.centre[m, :2]
        frames, p, _, _ = robust_cv_smooth(f, xy, ctx.fps, float(ctx.q[t.class_id]), float(ctx.r[t.class_id]))
        return frames, p, np.linalg.norm(xy - p[f - f[0]], axis=1)

    def _merge(self, store: TrackStore, ctx: _Context) -> Reassignment:
        ids = store.object_ids
        first, last, rows, lo, hi = self._path_stats(store, ctx)

        def read(i: int) -> tuple[Track, IntArray, FloatArray]:
            t = store.track(i)
            frames, p, _ = self._path(t, ctx)
            return t, frames, p

        window = int(round(self.config.merge_window_seconds * ctx.fps))
        return reassign(read, ids, store.class_ids, first, last, lo, hi, rows, ctx.bound, window)

    def _path_stats(self, store: TrackStore, ctx: _Context) -> tuple[IntArray, IntArray, IntArray, FloatArray,
                                                                       FloatArray]:
        """Per track its span, observed rows and path bounding box; sets ``ctx.bound`` (the merge bound)."""
        ids = store.object_ids
        n = ids.size
        first, last, rows = (np.zeros(n, dtype=np.int64) for _ in range(3))
        lo, hi = np.zeros((n, 2)), np.zeros((n, 2))
        stats = PathStats()
        for k, i in enumerate(ids.tolist()):
            t = store.track(i)
            _, p, res = self._path(t, ctx)
            stats.add(t.class_id, res, t.size[_measured(t)])
            first[k], last[k], rows[k] = t.frame[0], t.frame[-1], int(t.observed.sum())
            lo[k], hi[k] = p.min(axis=0), p.max(axis=0)
        ctx.bound = stats.bounds()
        return first, last, rows, lo, hi

    def _split(self, store: TrackStore, ctx: _Context) -> None:
        """Cut every track (after the merge) where it jumps onto another object (:func:`jumps`): each later
        piece gets a new id (its rows relabelled in ``ctx.re``), so relinking can give it to the track it
        continues; pieces relinking leaves alone are joined back (:func:`_rejoin`)."""
        assert ctx.re is not None
        if not self.config.merge:
            self._path_stats(store, ctx)
        next_id = int(store.object_ids.max()) + 1 if store.object_ids.size else 1
        speed = self._speeds(store, ctx)
        window = max(1, int(round(self.config.merge_window_seconds * ctx.fps)))
        for i in store.object_ids.tolist():
            got = fetch(store.track, [i], ctx.re, ctx.klass[i], origin=True)
            assert isinstance(got, tuple)
            t, org = got
            c = t.class_id
            obs = t.observed
            fo = t.frame[obs]
            cuts = jumps(fo, t.centre[obs, :2], float(speed[c]) / ctx.fps,
                         self.config.jump_factor * float(ctx.bound[c]))
            if cuts.size == 0:
                continue
            # only cuts between two pieces of at least the merge window's observed rows each (a flicker of a
            # few frames onto a neighbour is no swap)
            seg = np.bincount(np.searchsorted(cuts, fo, side="right"), minlength=cuts.size + 1)
            cuts = cuts[(seg[:-1] >= window) & (seg[1:] >= window)]
            if cuts.size == 0:
                continue
            piece = np.searchsorted(cuts, t.frame, side="right")
            chain = [i]
            for k in range(1, cuts.size + 1):
                sel = piece == k
                for o in np.unique(org[sel]).tolist():
                    ctx.re.move(int(o), t.frame[sel & (org == o)], next_id, "split")
                ctx.klass[next_id] = ctx.klass[i]
                chain.append(next_id)
                next_id += 1
            ctx.pieces.append(chain)

    def _speeds(self, store: TrackStore, ctx: _Context) -> FloatArray:
        """(C,) per class the ``speed_quantile`` of the tracks' smoothed speeds (m/s)."""
        hist = np.zeros((NUM_CLASSES, SPEED_BINS), dtype=np.int64)
        for i in store.object_ids.tolist():
            t = _read(store, ctx, i)
            if len(t) == 0:
                continue
            _, _, v, _ = _smoothed(t, ctx)
            sp = np.linalg.norm(v, axis=1)
            np.add.at(hist[t.class_id], np.minimum((sp / SPEED_BIN).astype(np.int64), SPEED_BINS - 1), 1)
        out = ctx.speed.copy()
        for c in range(NUM_CLASSES):
            if hist[c].sum() >= 30:
                out[c] = quantile_edge(hist[c], self.config.speed_quantile, SPEED_BIN)
        return out

    # ------------------------------------------------------------------------------------------ one chain
    def _chain(self, t: Track, ctx: _Context, at_entry: bool, at_exit: bool, counts: dict[str, int], sid: int,
               *, linked: bool) -> BoxTable | None:
        cfg = self.config
        if len(t) == 0:
            return None
        if not linked and int(t.observed.sum()) < cfg.min_track_frames:
            counts["dropped_rows"] += len(t)
            return None
        meas = _measured(t)
        frames, p, v, yaw = _smoothed(t, ctx)
        c = t.class_id
        if ctx.yaw_lag > 0:
            yaw = shift_moving(yaw, ~self._still(p, v, ctx), ctx.yaw_lag)
        if cfg.turns:
            yaw = stop_yaw(frames, p, v, yaw, t.frame[meas], t.yaw[meas], rate=float(self.turn_rate[c]),
                           offset=float(self.yaw_offset[c]), still_speed=cfg.still_speed,
                           move_frames=int(round(cfg.turn_move_seconds * ctx.fps)),
                           move_distance=cfg.turn_move_distance, start=cfg.turn_start,
                           held_tail=cfg.turn_held_tail,
                           heading_frames=int(round(cfg.turn_heading_seconds * ctx.fps)))
        size = np.median(t.size[meas], axis=0) if cfg.size else None
        # the rows kept: inside the measured interval every frame of the track (filled ones added below)
        f0, f1 = int(frames[0]), int(frames[-1])
        inside = (t.frame >= f0) & (t.frame <= f1)
        keep_frames = t.frame[inside]
        out_f = [keep_frames]
        if cfg.fill:
            missing = np.setdiff1d(frames, keep_frames, assume_unique=True)
            if missing.size and not ctx.unseen_kept:
                # the length of the gap each missing frame lies in: only short ones are filled
                prev = keep_frames[np.searchsorted(keep_frames, missing) - 1]
                nxt = keep_frames[np.searchsorted(keep_frames, missing)]
                missing = missing[(nxt - prev - 1) <= cfg.fill_seconds * ctx.fps]
            if missing.size and not ctx.unseen_kept:
                pos = np.column_stack([p[missing - f0], np.full(missing.size, 1.0)])
                missing = missing[_in_view(ctx.cameras, pos)]
            counts["filled"] += int(missing.size)
            out_f.append(missing)
        dense = np.sort(np.concatenate(out_f))
        k = dense - f0
        xy, yw = p[k], yaw[k]
        sz = np.broadcast_to(size, (k.size, 3)) if size is not None else self._sizes(t, dense)
        parts = [(dense, xy, yw, sz)]
        # the online rows outside the measured interval (coasted ends): trimmed with fill, else kept
        outside = ~inside
        if outside.any():
            if cfg.fill:
                counts["trimmed"] += int(outside.sum())
            else:
                of = t.frame[outside]
                osz = np.broadcast_to(size, (of.size, 3)) if size is not None else t.size[outside]
                parts.append((of, t.centre[outside, :2], t.yaw[outside], osz))
        speed_cap = float(ctx.speed[c])
        lo, hi = int(min(pp[0].min() for pp in parts)), int(max(pp[0].max() for pp in parts))
        # backwards: the confirmation delay, and holding a still track in place to the sequence start
        ext_lo = lo
        v0, v1 = v[0], v[-1]
        still0 = np.linalg.norm(v0) < cfg.still_speed
        still1 = np.linalg.norm(v1) < cfg.still_speed
        held = cfg.hold_unseen and ctx.unseen_kept and still0 and not at_entry
        if held:
            ext_lo = 0
            counts["held_rows"] += lo
        elif cfg.head and ctx.head_frames > 0:
            ext_lo = max(0, lo - ctx.head_frames)
        if ext_lo < lo:
            hf = np.arange(ext_lo, lo, dtype=np.int64)
            vv = v0 * min(1.0, speed_cap / max(float(np.linalg.norm(v0)), 1e-9))
            if still0:
                vv = np.zeros(2)
            hxy = p[0] + (hf - f0)[:, None] / ctx.fps * vv
            hsz = np.broadcast_to(size if size is not None else t.size[0], (hf.size, 3))
            if not held:
                if ctx.support is not None:  # keep the frames next to the start that the detections support
                    ok = ctx.support.supported(hf, np.column_stack([hxy, 0.5 * hsz[:, 2]]), np.asarray(hsz),
                                               np.full(hf.size, yaw[0]), c, ctx.support.cameras_of(
                                                   _first_cameras(t, ctx.head_frames)))
                    keep = supported_start(ok)
                    counts["head_cut_rows"] += hf.size - keep
                    hf, hxy, hsz = hf[hf.size - keep:], hxy[hf.size - keep:], hsz[hsz.shape[0] - keep:]
                counts["head_rows"] += hf.size
            parts.insert(0, (hf, hxy, np.full(hf.size, yaw[0]), hsz))
        first = int(parts[0][0][0]) if parts[0][0].size else lo
        if ctx.unseen_move_frames > 0 and not held and not still0 and first > 0:
            mf = np.arange(max(0, first - ctx.unseen_move_frames), first, dtype=np.int64)[::-1]
            part = self._unseen_move(mf, frames, p, c, ctx, speed_cap, size if size is not None else t.size[0],
                                     at_start=True)
            counts["unseen_move_rows"] += part[0].size
            parts.insert(0, part)
        if cfg.hold_unseen and ctx.unseen_kept and still1 and not at_exit and hi < ctx.last_frame:
            tf = np.arange(hi + 1, ctx.last_frame + 1, dtype=np.int64)
            counts["held_rows"] += tf.size
            tsz = np.broadcast_to(size if size is not None else t.size[-1], (tf.size, 3))
            parts.append((tf, np.broadcast_to(p[-1], (tf.size, 2)), np.full(tf.size, yaw[-1]), tsz))
        elif ctx.unseen_move_frames > 0 and not still1 and hi < ctx.last_frame:
            mf = np.arange(hi + 1, min(ctx.last_frame, hi + ctx.unseen_move_frames) + 1, dtype=np.int64)
            part = self._unseen_move(mf, frames, p, c, ctx, speed_cap, size if size is not None else t.size[-1],
                                     at_start=False)
            counts["unseen_move_rows"] += part[0].size
            parts.append(part)
        fr = np.concatenate([pp[0] for pp in parts])
        order = np.argsort(fr, kind="stable")
        fr = fr[order]
        xy = np.concatenate([pp[1] for pp in parts])[order]
        yw = np.concatenate([pp[2] for pp in parts])[order]
        sz = np.concatenate([np.asarray(pp[3]) for pp in parts])[order]
        centre = np.column_stack([xy, 0.5 * sz[:, 2]])
        n = fr.size
        return BoxTable(np.full(n, sid), np.full(n, c), np.full(n, t.object_id), fr, centre, sz, yw)

    def _still(self, p: FloatArray, v: FloatArray, ctx: _Context) -> npt.NDArray[np.bool_]:
        """(m,) the still frames of a track's smoothed path (:func:`mtmc3d.refine.turns.still_frames`)."""
        cfg = self.config
        return still_frames(p, v, still_speed=cfg.still_speed, move_frames=int(round(cfg.turn_move_seconds * ctx.fps)),
                            move_distance=cfg.turn_move_distance)

    def _line(self, frames: IntArray, p: FloatArray, ctx: _Context, speed_cap: float, *,
              at_start: bool) -> tuple[float, FloatArray, FloatArray]:
        """The straight line fitted to a track's smoothed path ``p`` over ``unseen_move_window`` seconds starting
        ``unseen_move_skip`` seconds after its start (``at_start``) or before its end: its mean frame, the point
        on it there and its velocity (m/s, at most the class's speed bound)."""
        skip = int(round(self.config.unseen_move_skip * ctx.fps))
        w = max(2, min(frames.size, int(round(self.config.unseen_move_window * ctx.fps))))
        skip = max(0, min(skip, frames.size - w))
        sl = slice(skip, skip + w) if at_start else slice(frames.size - w - skip, frames.size - skip)
        tm = float(frames[sl].mean())
        t = (frames[sl] - tm) / ctx.fps
        pp = p[sl]
        v = (t[:, None] * (pp - pp.mean(axis=0))).sum(axis=0) / max(float((t ** 2).sum()), 1e-12)
        v = v * min(1.0, speed_cap / max(float(np.linalg.norm(v)), 1e-9))
        return tm, pp.mean(axis=0), v

    def _unseen_move(self, out: IntArray, frames: IntArray, p: FloatArray, c: int, ctx: _Context, speed_cap: float,
                     size: FloatArray, *, at_start: bool) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
        """The rows of a track that starts (``at_start``) or ends moving carried on over ``out`` (frames ordered
        away from the track) along its start's / end's line (:meth:`_line`), up to the first frame whose box
        centre a camera's view holds: the object was hidden from every camera there, or it would have been seen.
        The yaw is the line's heading plus the class's heading-to-yaw offset."""
        tm, a, v = self._line(frames, p, ctx, speed_cap, at_start=at_start)
        xy = a + ((out - tm) / ctx.fps)[:, None] * v
        sz = np.broadcast_to(np.asarray(size, dtype=np.float64), (out.size, 3))
        seen = _in_view(ctx.cameras, np.column_stack([xy, 0.5 * sz[:, 2]]))
        n = int(np.argmax(seen)) if seen.any() else out.size
        order = np.argsort(out[:n])
        yaw = float(np.arctan2(v[1], v[0]) + self.yaw_offset[c])
        return out[:n][order], xy[:n][order], np.full(n, yaw), sz[:n][order]

    @staticmethod
    def _sizes(t: Track, frames: IntArray) -> FloatArray:
        """Per frame, the size of the nearest row of the track at or before it (for filled frames)."""
        pos = np.clip(np.searchsorted(t.frame, frames, side="right") - 1, 0, len(t) - 1)
        return t.size[pos]


def jumps(frame: IntArray, xy: FloatArray, step: float, slack: float) -> IntArray:
    """Frames where a track's observed centres ``xy`` (n, 2) at ``frame`` (n,) jump onto another object: the
    row k + 1 is farther from row k than ``step`` metres per frame (the class's speed bound) times their frame
    difference plus ``slack``, and so are the pairs (k - 1, k + 1) and (k, k + 2): the rows before agree with
    each other, the rows after too (a single outlying row is no jump). Returns the first frames after each
    jump."""
    n = frame.size
    if n < 4 or slack <= 0:
        return np.zeros(0, np.int64)

    def far(i: IntArray, j: IntArray) -> npt.NDArray[np.bool_]:
        return np.linalg.norm(xy[j] - xy[i], axis=1) > step * (frame[j] - frame[i]) + slack

    k = np.arange(1, n - 2)
    hit = far(k, k + 1) & far(k - 1, k + 1) & far(k, k + 2)
    return frame[k[hit] + 1]


def _first_cameras(t: Track, window: int) -> int:
    """The evidence camera bit mask of the cameras that saw a track on its observed rows within ``window``
    frames of its first observed one (0 without evidence or without observed rows)."""
    obs = np.flatnonzero(t.observed)
    if not obs.size:
        return 0
    rows = obs[t.frame[obs] <= t.frame[obs[0]] + max(window, 0)]
    return int(np.bitwise_or.reduce(t.cameras[rows].astype(np.int64)))


def _origins(ids: IntArray, pieces: list[list[int]]) -> IntArray:
    """(T,) the online track id each of ``ids`` is a piece of."""
    org = {p: pcs[0] for pcs in pieces for p in pcs}
    return np.asarray([org.get(i, i) for i in ids.tolist()], dtype=np.int64)


def _cut_ends(ids: IntArray, pieces: list[list[int]]) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """(T,) x 2: whether each of ``ids`` ends / starts at a cut (not at the online track's own end / start)."""
    row = {int(i): k for k, i in enumerate(ids.tolist())}
    end, start = np.zeros(ids.size, dtype=bool), np.zeros(ids.size, dtype=bool)
    for pcs in pieces:
        end[[row[p] for p in pcs[:-1]]] = True
        start[[row[p] for p in pcs[1:]]] = True
    return end, start


def _rejoin(succ: IntArray, ids: IntArray, pieces: list[list[int]]) -> int:
    """Link each piece of a split track to the next one where relinking gave neither another partner (in
    place); returns how many."""
    if not pieces:
        return 0
    row = {int(i): k for k, i in enumerate(ids.tolist())}
    has_pred = np.zeros(succ.size, dtype=bool)
    has_pred[succ[succ >= 0]] = True
    n = 0
    for pcs in pieces:
        for a, b in itertools.pairwise(pcs):
            ka, kb = row[a], row[b]
            if succ[ka] < 0 and not has_pred[kb]:
                succ[ka] = kb
                has_pred[kb] = True
                n += 1
    return n


def _read(store: TrackStore, ctx: _Context, ids: int | IntArray, class_id: int | None = None) -> Track:
    """Tracks ``ids`` as one track, with the merge's reassignment applied when there is one."""
    if ctx.re is None:
        return store.track(ids, class_id)
    idl = np.atleast_1d(np.asarray(ids, dtype=np.int64))
    cls = class_id if class_id is not None else ctx.klass[int(idl[0])]
    t = fetch(store.track, idl.tolist(), ctx.re, cls)
    assert isinstance(t, Track)
    return t


def refine_submission(submission: str | Path, out: str | Path, *, cameras: Mapping[str, Camera],
                      config: RefineConfig | None = None, evidence: str | Path | None = None,
                      unseen_fraction: float = float("nan"), head_frames: int = 8,
                      default_noise: tuple[FloatArray, FloatArray] | None = None, tmp: str | Path | None = None,
                      detections: str | Path | None = None, turn_rate: npt.ArrayLike | None = None,
                      yaw_offset: npt.ArrayLike | None = None,
                      unseen_move_seconds: float = float("nan")) -> RefineSummary:
    """Refine one scene's submission into ``out`` (see :class:`Refiner`)."""
    return Refiner(config or RefineConfig(), cameras, unseen_fraction=unseen_fraction, head_frames=head_frames,
                   default_noise=default_noise, detections=detections, turn_rate=turn_rate,
                   yaw_offset=yaw_offset, unseen_move_seconds=unseen_move_seconds).run(submission, out,
                                                                                      evidence=evidence, tmp=tmp)


def online_config(cfg: Any) -> Any:
    """The configuration of the online pass that an offline refinement of ``cfg`` runs on (``track --offline``,
    the ablation's offline rows): ``cfg`` without the output speed bound when ``refine.unbounded_online``."""
    return cfg.with_overrides({"state.speed_cap": 0.0}) if cfg.refine.unbounded_online else cfg


def refine_from_pipeline_config(submission: str | Path, out: str | Path, scene_dir: str | Path, cfg: Any, *,
                                evidence: str | Path | None = None, priors: Any = None,
                                detections: str | Path | None = None) -> RefineSummary:
    """Refine with the settings of a :class:`~mtmc3d.config.PipelineConfig` (its ``refine`` section, the online
    confirmation delay ``sct.min_hits + mtmc.confirm_hits``, the track state's noise as defaults) and the
    scene's cameras; ``priors`` (or ``lift.priors_path``) give the ground truth's unseen fraction;
    ``detections`` the scene's detections folder (the start extensions' support, ``refine.head_support``)."""
    from mtmc3d.io.scene import Scene
    from mtmc3d.lift.priors import ClassPriors

    scene = Scene.open(scene_dir)
    if priors is None and cfg.lift.priors_path:
        priors = ClassPriors.load(cfg.lift.priors_path)
    unseen = float(getattr(priors, "unseen_fraction", float("nan"))) if priors is not None else float("nan")
    moves = float(getattr(priors, "unseen_move_seconds", float("nan")))
    if (cfg.refine.unseen_moves and np.isfinite(unseen) and unseen > cfg.refine.unseen_fraction
            and not np.isfinite(moves)):
        import warnings

        warnings.warn("the priors keep unseen objects but have no unseen_move_seconds (written before it was "
                      "learned): refine.unseen_moves does nothing; re-run `mtmc3d priors` on the training GT",
                      stacklevel=2)
    noise = (np.asarray(cfg.state.acceleration, dtype=np.float64),
             np.asarray(cfg.state.measurement_noise, dtype=np.float64))
    return refine_submission(submission, out, cameras=scene.cameras, config=cfg.refine, evidence=evidence,
                             unseen_fraction=unseen, head_frames=int(cfg.sct.min_hits + cfg.mtmc.confirm_hits),
                             default_noise=noise, detections=detections, turn_rate=getattr(priors, "turn_rate", None),
                             yaw_offset=getattr(priors, "yaw_offset", None),
                             unseen_move_seconds=moves)
