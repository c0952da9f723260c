"""One 3D state per global track: a floor-plane motion filter that owns the output box and coasts it.

The late 3D aggregation (:mod:`mtmc3d.lift`) fits every frame's boxes from scratch; this stage, run after it,
keeps per global id

* a constant-velocity Kalman filter on the floor plane (state ``x, y, vx, vy``; white-noise acceleration
  with a per-class standard deviation; measurement = the fitted box centre with a per-class noise): the
  output centre is the filtered one (``smooth``);
* a size: the fitted size's exponential moving average for classes not boxed at the prior size;
* a yaw: while the filtered speed is below ``yaw_still_speed`` the doubled-angle (modulo pi) running mean of
  the frame's yaws, so a still object's box does not flicker between footprint estimates;
* a speed bound: an output centre moves at most ``speed_cap`` times its class's top speed (learned from a
  training scene's ground truth, :attr:`mtmc3d.lift.priors.ClassPriors.max_speed`) from the track's previous
  output, so a fit that jumps (a new view, a view cut by the image border, a cluster of another object) moves
  the box no faster than the object could move (the filter itself takes the measurement as it is);
* coasting: a track that was output on at least ``coast_min_frames`` frames and that no camera gives a box
  for keeps a predicted box (velocity decaying, speed capped) for up to ``coast_seconds[class]``, unless that
  box overlaps one of the frame's observed boxes or another output track holds one of its last views (the
  object is already there under another id), or a camera sees through it (tested on its first coasted frame
  and every ``see_through_interval`` frames after).

All state lives in flat arrays indexed by slot (no per-track Python objects); one frame costs
O(T) array work for T live states plus one 3D IoA matrix between coasted and observed boxes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from mtmc3d.core.angles import wrap_half_turn
from mtmc3d.core.types import NUM_CLASSES, Boxes3D, FloatArray, IntArray
from mtmc3d.geometry.boxes import ioa_3d_arrays
from mtmc3d.state.config import StateConfig

Evidence = Callable[[Boxes3D], np.ndarray]
# the per-slot arrays of TrackStates, one row per live state (grown by _slots, filtered by _prune)
_FIELDS = ("gid", "x", "P", "t", "last_seen", "hits", "cls", "size", "yaw", "yaw_vec", "score", "out_xy", "out_t")


class TrackStates:
    """The 3D states of a scene's global tracks (see module docstring).

    Args:
        config: the stage's settings.
        fps: frame rate (frames -> seconds).
        rigid: (C,) classes whose size is the prior's (their fitted size is passed through, not averaged).
        max_speed: (C,) the classes' top speeds (m/s; NaN: the largest of the others; all NaN or None: no
            bound).
    """

    def __init__(self, config: StateConfig, fps: float = 30.0, rigid: np.ndarray | None = None,
                 max_speed: np.ndarray | None = None) -> None:
        self.config = config
        self.fps = float(fps) if fps > 0 else 30.0
        self.rigid = np.zeros(NUM_CLASSES, dtype=bool) if rigid is None else np.asarray(rigid, dtype=bool)
        self._acc = np.asarray(config.acceleration, dtype=np.float64)
        self._meas = np.asarray(config.measurement_noise, dtype=np.float64)
        top = np.full(NUM_CLASSES, np.nan) if max_speed is None else np.asarray(max_speed, dtype=np.float64).copy()
        if np.isfinite(top).any():  # a class the training scene did not have: the fastest class's bound
            top[~np.isfinite(top)] = np.nanmax(top)
        self._step = config.speed_cap * top / self.fps if config.speed_cap > 0 else np.full(NUM_CLASSES, np.nan)
        self._coast = np.round(np.asarray(config.coast_seconds, dtype=np.float64) * self.fps).astype(np.int64)
        self.gid = np.zeros(0, dtype=np.int64)
        self.x = np.zeros((0, 4))            # x, y, vx, vy
        self.P = np.zeros((0, 4, 4))
        self.t = np.zeros(0, dtype=np.int64)  # frame of the state
        self.last_seen = np.zeros(0, dtype=np.int64)
        self.hits = np.zeros(0, dtype=np.int64)
        self.cls = np.zeros(0, dtype=np.int64)
        self.size = np.zeros((0, 3))
        self.yaw = np.zeros(0)
        self.yaw_vec = np.zeros((0, 2))      # doubled-angle running mean (cos 2y, sin 2y)
        self.score = np.zeros(0)
        self.out_xy = np.zeros((0, 2))       # the centre last output, and its frame (-1: none yet)
        self.out_t = np.zeros(0, dtype=np.int64)
        self.coasted = 0                     # boxes output by coasting so far
        self.seen_gone = 0                   # coasting stopped because a camera saw through the prediction
        self.absorbed = 0                    # tracks kept from coasting because another track holds their views

    # ------------------------------------------------------------------------------------------ filter
    def _transition(self, dt: FloatArray, cls: IntArray) -> tuple[np.ndarray, np.ndarray]:
        n = dt.shape[0]
        F = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        F[:, 0, 2] = F[:, 1, 3] = dt
        q = self._acc[cls] ** 2
        Q = np.zeros((n, 4, 4))
        for a, b in ((0, 2), (1, 3)):
            Q[:, a, a] = q * dt ** 4 / 4
            Q[:, a, b] = Q[:, b, a] = q * dt ** 3 / 2
            Q[:, b, b] = q * dt ** 2
        return F, Q

    def _predict(self, idx: IntArray, frame: int) -> tuple[FloatArray, np.ndarray]:
        dt = (frame - self.t[idx]) / self.fps
        F, Q = self._transition(dt, self.cls[idx])
        x = np.einsum("nij,nj->ni", F, self.x[idx])
        P = F @ self.P[idx] @ F.transpose(0, 2, 1) + Q
        return x, P

    def _correct(self, x: FloatArray, P: np.ndarray, z: FloatArray, cls: IntArray,
                 scale: FloatArray | None = None) -> tuple[FloatArray, np.ndarray]:
        """Kalman update with the class's measurement noise (times ``scale`` (n,) where given)."""
        r = self._meas[cls] if scale is None else self._meas[cls] * scale
        S = P[:, :2, :2] + (r ** 2)[:, None, None] * np.eye(2)
        K = P[:, :, :2] @ np.linalg.inv(S)
        x = x + np.einsum("nij,nj->ni", K, z - x[:, :2])
        P = P - K @ P[:, :2, :]
        return x, 0.5 * (P + P.transpose(0, 2, 1))

    # ------------------------------------------------------------------------------------------ slots
    def _slots(self, gids: IntArray, boxes: Boxes3D, frame: int) -> IntArray:
        """Slot of each observed gid; new gids get a fresh state at their box."""
        order = np.argsort(self.gid, kind="stable")
        slot = np.full(gids.size, -1, dtype=np.int64)
        if order.size:
            pos = np.minimum(np.searchsorted(self.gid[order], gids), order.size - 1)
            hit = self.gid[order[pos]] == gids
            slot[hit] = order[pos[hit]]
        new = np.flatnonzero(slot < 0)
        if new.size:
            m = new.size
            c = boxes.class_id[new]
            P0 = np.zeros((m, 4, 4))
            P0[:, 0, 0] = P0[:, 1, 1] = self._meas[c] ** 2
            P0[:, 2, 2] = P0[:, 3, 3] = 1.0
            x0 = np.zeros((m, 4))
            x0[:, :2] = boxes.centre[new, :2]
            fresh = {"gid": gids[new], "x": x0, "P": P0, "t": np.full(m, frame), "last_seen": np.full(m, frame),
                     "hits": np.zeros(m, dtype=np.int64), "cls": c, "size": boxes.size[new], "yaw": boxes.yaw[new],
                     "yaw_vec": np.stack([np.cos(2 * boxes.yaw[new]), np.sin(2 * boxes.yaw[new])], axis=1),
                     "score": boxes.score[new], "out_xy": boxes.centre[new, :2],
                     "out_t": np.full(m, -1, dtype=np.int64)}
            base = self.gid.size
            for name in _FIELDS:
                setattr(self, name, np.concatenate([getattr(self, name), fresh[name]]))
            slot[new] = base + np.arange(m)
        return slot

    def _prune(self, frame: int) -> None:
        c = self.config
        keep = frame - self.last_seen <= np.maximum(self._coast[self.cls], 0) + int(10 * self.fps)
        if keep.sum() > c.max_tracks:
            recent = np.argsort(-self.last_seen, kind="stable")[: c.max_tracks]
            keep = np.zeros_like(keep)
            keep[recent] = True
        if not keep.all():
            for name in _FIELDS:
                setattr(self, name, getattr(self, name)[keep])

    # ------------------------------------------------------------------------------------------ the step
    def update(self, frame: int, boxes: Boxes3D, absent: Evidence | None = None,
               fitted: npt.NDArray[np.bool_] | None = None, absorbed: IntArray | None = None) -> Boxes3D:
        """The frame's output boxes from the lifted ``boxes`` (one per global id; ``track_id`` = global id):
        filtered observed boxes, then coasted ones (frames must increase). ``absent(predicted boxes) -> (K,)
        bool`` marks predictions that a camera sees through (:func:`mtmc3d.state.visibility.seen_through`):
        those tracks stop coasting. ``fitted`` (K,) marks the boxes the lift fitted to a point cloud (None =
        all): the others sit at the association's position, so the filter takes them with ``unfitted_noise``
        times the measurement noise and outputs its filtered centre for them. ``absorbed``: global ids whose
        views another output track holds now (:attr:`mtmc3d.mtmc.MTMCFrame.absorbed`): with
        ``coast_absorbed`` they do not coast."""
        frame = int(frame)
        observed = self._observe(frame, boxes, np.ones(len(boxes), dtype=bool) if fitted is None else fitted)
        if self.config.coast_absorbed and absorbed is not None and len(absorbed):
            gone = np.isin(self.gid, absorbed) & (self.last_seen < frame)
            self.hits[gone] = 0  # observed under another id: no coasting until output again
            self.absorbed += int(gone.sum())
        coasted = self._coast_boxes(frame, observed, absent)
        self._prune(frame)
        return Boxes3D.concat([observed, coasted]) if len(coasted) else observed

    def _observe(self, frame: int, boxes: Boxes3D, fitted: npt.NDArray[np.bool_]) -> Boxes3D:
        if len(boxes) == 0:
            return boxes
        c = self.config
        slot = self._slots(boxes.track_id, boxes, frame)
        x, P = self._predict(slot, frame)
        loose = ~np.asarray(fitted, dtype=bool) & (c.unfitted_noise != 1.0)
        x, P = self._correct(x, P, boxes.centre[:, :2], boxes.class_id,
                             np.where(loose, c.unfitted_noise, 1.0))
        self.x[slot], self.P[slot], self.t[slot] = x, P, frame
        self.last_seen[slot] = frame
        self.hits[slot] += 1
        self.cls[slot] = boxes.class_id
        self.score[slot] = boxes.score
        # size: the prior for rigid classes (the Lifter's), else a running mean
        rigid = self.rigid[boxes.class_id]
        fresh = self.hits[slot] == 1
        m = np.where(rigid | fresh, 0.0, c.size_momentum)[:, None]
        self.size[slot] = m * self.size[slot] + (1.0 - m) * boxes.size
        # yaw: the frame's while moving; the running (mod pi) mean while still
        speed = np.hypot(x[:, 2], x[:, 3])
        still = (speed < c.yaw_still_speed) & ~fresh
        yv = np.stack([np.cos(2 * boxes.yaw), np.sin(2 * boxes.yaw)], axis=1)
        mean = c.yaw_momentum * self.yaw_vec[slot] + (1.0 - c.yaw_momentum) * yv
        self.yaw_vec[slot] = np.where(still[:, None], mean, yv)
        held = 0.5 * np.arctan2(mean[:, 1], mean[:, 0])
        # keep the frame's yaw where it agrees modulo pi (so the box's w/l stay as fitted)
        d = wrap_half_turn(boxes.yaw - held)
        yaw = np.where(still, boxes.yaw - d, boxes.yaw)
        self.yaw[slot] = yaw
        size = self.size[slot]
        centre = boxes.centre.copy()
        if c.smooth:
            centre[:, :2] = x[:, :2]
        else:  # a box the lift placed at the association's position: the filter's centre, once it has one
            use = loose & ~fresh
            centre[use, :2] = x[use, :2]
        centre[:, 2] = 0.5 * size[:, 2]
        centre[:, :2] = self._bounded(slot, frame, centre[:, :2], boxes.class_id)
        return boxes.with_(centre=centre, size=size.copy(), yaw=yaw)

    def _bounded(self, slot: IntArray, frame: int, xy: FloatArray, cls: IntArray) -> FloatArray:
        """``xy`` (n, 2) moved towards the slots' previous outputs so that none moves faster than the speed
        bound; records them as the slots' last outputs."""
        prev = self.out_t[slot]
        lim = self._step[cls] * (frame - prev)
        d = xy - self.out_xy[slot]
        dist = np.hypot(d[:, 0], d[:, 1])
        over = (prev >= 0) & np.isfinite(lim) & (dist > lim)
        if over.any():
            xy = xy.copy()
            xy[over] = self.out_xy[slot[over]] + d[over] * (lim[over] / dist[over])[:, None]
        self.out_xy[slot], self.out_t[slot] = xy, frame
        return xy

    def _coast_boxes(self, frame: int, observed: Boxes3D, absent: Evidence | None) -> Boxes3D:
        c = self.config
        gap = frame - self.last_seen
        cand = np.flatnonzero((gap > 0) & (gap <= self._coast[self.cls]) & (self.hits >= c.coast_min_frames)
                              & (self.t < frame))
        if cand.size == 0:
            return Boxes3D.empty()
        # propagate: velocity decays, speed capped
        dt = (frame - self.t[cand]) / self.fps
        F, Q = self._transition(dt, self.cls[cand])
        v = self.x[cand, 2:] * c.coast_velocity_decay
        sp = np.hypot(v[:, 0], v[:, 1])
        v *= np.minimum(1.0, c.coast_max_speed / np.maximum(sp, 1e-12))[:, None]
        self.x[cand, :2] += v * dt[:, None]
        self.x[cand, 2:] = v
        self.P[cand] = F @ self.P[cand] @ F.transpose(0, 2, 1) + Q
        self.t[cand] = frame
        centre = np.column_stack([self.x[cand, :2], 0.5 * self.size[cand, 2]])
        out = Boxes3D(centre=centre, size=self.size[cand].copy(), yaw=self.yaw[cand].copy(),
                      class_id=self.cls[cand].copy(), score=self.score[cand] * c.coast_score,
                      track_id=self.gid[cand].copy())
        keep = np.ones(len(out), dtype=bool)
        if len(observed):
            ioa = ioa_3d_arrays(out.centre, out.size, out.yaw, observed.centre, observed.size, observed.yaw)
            keep &= ~np.any(ioa > c.coast_max_ioa, axis=1)
        test = keep & ((gap[cand] - 1) % c.see_through_interval == 0)  # the first coasted frame, then every k
        if absent is not None and test.any():
            gone = np.zeros(len(out), dtype=bool)
            gone[test] = absent(out[test])
            self.hits[cand[gone]] = 0  # seen to be gone: no more coasting until it is output again
            self.seen_gone += int(gone.sum())
            keep &= ~gone
        out = out[keep]
        self.out_xy[cand[keep]], self.out_t[cand[keep]] = out.centre[:, :2], frame
        self.coasted += len(out)
        return out
