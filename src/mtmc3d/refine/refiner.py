"""The offline pass over a finished online run: relink, smooth, size, fill, trim and extend its tracks.

Three passes over the tracks of the submission (:class:`~mtmc3d.refine.store.TrackStore`, one track in memory
at a time):

1. **noise** -- per class, the measurement and process noise of the centre and yaw from the differences of
   consecutive observed rows (:class:`~mtmc3d.refine.smooth.NoiseStats`);
2. **summaries** -- each track smoothed (:func:`~mtmc3d.refine.smooth.cv_smooth`) for its start / end
   position and velocity, its smoothed speeds into a per-class histogram (the speed bound of a gap is a high
   quantile of it), its appearance from the evidence; then the relinking
   (:func:`~mtmc3d.refine.relink.relink`) and entry / exit zones (:func:`~mtmc3d.refine.relink.border_points`);
3. **chains** -- each chain of relinked tracklets as one track: the centre smoothed across all its observed
   frames, the yaw smoothed modulo pi (:func:`~mtmc3d.refine.smooth.smooth_yaw`), one median size; frames
   missing inside the chain filled from the smoothed state (only where a camera's view holds the object,
   unless the ground truth keeps unseen objects), coasted-only ends trimmed, the start extended backwards by
   the online confirmation delay, and a still track whose start / end lies inside the floor held in place to
   the sequence's start / end where the ground truth keeps unseen objects. Rows are written chain by chain
   (object id, then frame) into an atomic file.

Cost: O(N) array work per pass for N rows (banded solves), plus the relinking's O(P log P) for P candidate
pairs; memory O(rows of the longest chain + T) for T tracks.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import NUM_CLASSES, FloatArray, IntArray
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.atomic import atomic_write
from mtmc3d.io.submission import BoxTable, format_submission
from mtmc3d.refine.config import RefineConfig
from mtmc3d.refine.relink import TrackSummaries, appearance_threshold, border_points, chains, relink
from mtmc3d.refine.smooth import NoiseStats, robust_cv_smooth, smooth_yaw
from mtmc3d.refine.store import Track, TrackStore

SPEED_BIN = 0.02      # m/s per bin of the per-class speed histograms
SPEED_BINS = 1000     # up to 20 m/s
HULL_SAMPLES = 64     # floor positions kept per track for the zones' hull


@dataclass(frozen=True)
class RefineSummary:
    """What the offline pass did (counts over the scene) and how long it took."""

    tracks_in: int
    tracks_out: int
    links: int
    rows_in: int
    rows_out: int
    filled: int
    trimmed: int
    dropped_rows: int
    head_rows: int
    held_rows: int
    seconds: float
    learned: dict[str, Any] = field(default_factory=dict)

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
    q: FloatArray = field(default_factory=lambda: np.ones(NUM_CLASSES))
    r: FloatArray = field(default_factory=lambda: np.full(NUM_CLASSES, 0.1))
    ys: FloatArray = field(default_factory=lambda: np.full(NUM_CLASSES, 0.05))
    yr: FloatArray = field(default_factory=lambda: np.full(NUM_CLASSES, 0.3))
    speed: FloatArray = field(default_factory=lambda: np.full(NUM_CLASSES, 2.0))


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
        default_noise: (q, r) per class, used where a class has too few rows to learn them.
    """

    def __init__(self, config: RefineConfig, cameras: Mapping[str, Camera], *, unseen_fraction: float = float("nan"),
                 head_frames: int = 8, default_noise: tuple[FloatArray, FloatArray] | None = None):
        self.config = config
        self.cameras = dict(cameras)
        fps = float(np.median([c.fps for c in self.cameras.values()])) if self.cameras else 30.0
        self.fps = fps if fps > 0 else 30.0
        self.unseen_kept = bool(np.isfinite(unseen_fraction) and unseen_fraction > config.unseen_fraction)
        self.head_frames = int(config.head_frames if config.head_frames >= 0 else head_frames)
        self.default_noise = default_noise or (np.full(NUM_CLASSES, 1.0), np.full(NUM_CLASSES, 0.1))

    # ------------------------------------------------------------------------------------------ passes
    def run(self, submission: str | Path, out: str | Path, *, evidence: str | Path | None = None,
            tmp: str | Path | None = None) -> RefineSummary:
        t0 = time.perf_counter()
        with TrackStore(submission, evidence, tmp=tmp) as store:
            ids = store.object_ids
            ctx = _Context(self.config, self.fps, self.cameras, self.unseen_kept, self.head_frames, -1)
            noise = NoiseStats(self.fps)
            for i in ids.tolist():
                t = store.track(i)
                ctx.last_frame = max(ctx.last_frame, int(t.frame[-1]) if len(t) else -1)
                m = _measured(t)
                noise.add(t.class_id, t.frame[m], t.centre[m, :2], t.yaw[m])
            ctx.q, ctx.r = noise.position_noise(*self.default_noise)
            ctx.ys, ctx.yr = noise.yaw_noise()
            summ, hull_xy = self._summaries(store, ctx, evidence)
            at_entry = border_points(hull_xy, self.config.zone_radius, summ.start_xy)
            at_exit = border_points(hull_xy, self.config.zone_radius, summ.end_xy)
            if self.config.relink:
                thr = appearance_threshold(summ, self.config.appearance_quantile)
                succ = relink(summ, fps=self.fps, speed=ctx.speed, slack=self.config.gap_slack,
                              max_gap=int(round(self.config.max_gap_seconds * self.fps)), app_threshold=thr,
                              at_exit=at_exit, at_entry=at_entry)
            else:
                thr = float("nan")
                succ = np.full(len(summ), -1, dtype=np.int64)
            counts = dict.fromkeys(("rows_out", "filled", "trimmed", "dropped_rows", "head_rows", "held_rows"), 0)
            n_out = 0
            sid = store.scene_id or 0
            with atomic_write(out) as fh:
                for ch in chains(succ):
                    t = store.track(ids[ch], int(np.bincount(summ.class_id[ch]).argmax()))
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
                       "entry_zone_starts": int(at_entry.sum()), "exit_zone_ends": int(at_exit.sum())}
            return RefineSummary(tracks_in=len(ids), tracks_out=n_out, links=int((succ >= 0).sum()),
                                 rows_in=store.rows, seconds=time.perf_counter() - t0, learned=learned, **counts)

    def _summaries(self, store: TrackStore, ctx: _Context, evidence: str | Path | None) -> tuple[TrackSummaries,
                                                                                              FloatArray]:
        ids = store.object_ids
        n = ids.size
        first, last, nobs = (np.zeros(n, dtype=np.int64) for _ in range(3))
        sxy, exy, sv, ev = (np.zeros((n, 2)) for _ in range(4))
        hist = np.zeros((NUM_CLASSES, SPEED_BINS), dtype=np.int64)
        hull: list[FloatArray] = []
        cls = store.class_ids.copy()
        for k, i in enumerate(ids.tolist()):
            t = store.track(i)
            frames, p, v, _ = _smoothed(t, ctx)
            first[k], last[k], nobs[k] = t.frame[0], t.frame[-1], int(t.observed.sum())
            sxy[k], exy[k], sv[k], ev[k] = t.centre[0, :2], t.centre[-1, :2], v[0], v[-1]
            meas = _measured(t)
            sxy[k] = p[t.frame[meas][0] - frames[0]]
            exy[k] = p[t.frame[meas][-1] - frames[0]]
            sp = np.linalg.norm(v, axis=1)
            np.add.at(hist[t.class_id], np.minimum((sp / SPEED_BIN).astype(np.int64), SPEED_BINS - 1), 1)
            step = max(1, len(p) // HULL_SAMPLES)
            hull.append(p[::step])
        cum = np.cumsum(hist, axis=1)
        for c in range(NUM_CLASSES):
            if cum[c, -1] >= 30:
                ctx.speed[c] = (np.searchsorted(cum[c], self.config.speed_quantile * cum[c, -1]) + 1) * SPEED_BIN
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
        s = TrackSummaries(object_id=ids, class_id=cls, first=first, last=last, observed=nobs, start_xy=sxy,
                           end_xy=exy, start_v=sv, end_v=ev, head=head, tail=tail)
        return s, np.concatenate(hull) if hull else np.zeros((0, 2))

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
        if cfg.hold_unseen and ctx.unseen_kept and still0 and not at_entry:
            ext_lo = 0
            counts["held_rows"] += lo
        elif cfg.head and ctx.head_frames > 0:
            ext_lo = max(0, lo - ctx.head_frames)
            counts["head_rows"] += lo - ext_lo
        if ext_lo < lo:
            hf = np.arange(ext_lo, lo, dtype=np.int64)
            vv = v0 * min(1.0, speed_cap / max(float(np.linalg.norm(v0)), 1e-9))
            if still0:
                vv = np.zeros(2)
            hxy = p[0] + (hf - f0)[:, None] / ctx.fps * vv
            hsz = np.broadcast_to(size if size is not None else t.size[0], (hf.size, 3))
            parts.insert(0, (hf, hxy, np.full(hf.size, yaw[0]), hsz))
        if cfg.hold_unseen and ctx.unseen_kept and still1 and not at_exit and hi < ctx.last_frame:
            tf = np.arange(hi + 1, ctx.last_frame + 1, dtype=np.int64)
            counts["held_rows"] += tf.size
            tsz = np.broadcast_to(size if size is not None else t.size[-1], (tf.size, 3))
            parts.append((tf, np.broadcast_to(p[-1], (tf.size, 2)), np.full(tf.size, yaw[-1]), tsz))
        fr = np.concatenate([pp[0] for pp in parts])
        order = np.argsort(fr, kind="stable")
        fr = fr[order]
        xy = np.concatenate([pp[1] for pp in parts])[order]
        yw = np.concatenate([pp[2] for pp in parts])[order]
        sz = np.concatenate([np.asarray(pp[3]) for pp in parts])[order]
        centre = np.column_stack([xy, 0.5 * sz[:, 2]])
        n = fr.size
        return BoxTable(np.full(n, sid), np.full(n, c), np.full(n, t.object_id), fr, centre, sz, yw)

    @staticmethod
    def _sizes(t: Track, frames: IntArray) -> FloatArray:
        """Per frame, the size of the nearest row of the track at or before it (for filled frames)."""
        pos = np.clip(np.searchsorted(t.frame, frames, side="right") - 1, 0, len(t) - 1)
        return t.size[pos]


def refine_submission(submission: str | Path, out: str | Path, *, cameras: Mapping[str, Camera],
                      config: RefineConfig | None = None, evidence: str | Path | None = None,
                      unseen_fraction: float = float("nan"), head_frames: int = 8,
                      default_noise: tuple[FloatArray, FloatArray] | None = None, tmp: str | Path | None = None) -> \
        RefineSummary:
    """Refine one scene's submission into ``out`` (see :class:`Refiner`)."""
    return Refiner(config or RefineConfig(), cameras, unseen_fraction=unseen_fraction, head_frames=head_frames,
                   default_noise=default_noise).run(submission, out, evidence=evidence, tmp=tmp)


def refine_from_pipeline_config(submission: str | Path, out: str | Path, scene_dir: str | Path, cfg: Any, *,
                                evidence: str | Path | None = None, priors: Any = None) -> RefineSummary:
    """Refine with the settings of a :class:`~mtmc3d.config.PipelineConfig` (its ``refine`` section, the online
    confirmation delay ``sct.min_hits + mtmc.confirm_hits``, the track state's noise as defaults) and the
    scene's cameras; ``priors`` (or ``lift.priors_path``) give the ground truth's unseen fraction."""
    from mtmc3d.io.scene import Scene
    from mtmc3d.lift.priors import ClassPriors

    scene = Scene.open(scene_dir)
    if priors is None and cfg.lift.priors_path:
        priors = ClassPriors.load(cfg.lift.priors_path)
    unseen = float(getattr(priors, "unseen_fraction", float("nan"))) if priors is not None else float("nan")
    noise = (np.asarray(cfg.state.acceleration, dtype=np.float64),
             np.asarray(cfg.state.measurement_noise, dtype=np.float64))
    return refine_submission(submission, out, cameras=scene.cameras, config=cfg.refine, evidence=evidence,
                             unseen_fraction=unseen, head_frames=int(cfg.sct.min_hits + cfg.mtmc.confirm_hits),
                             default_noise=noise)
