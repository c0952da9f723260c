"""OC-SORT (Cao et al. 2023) with the Deep OC-SORT appearance stage, one camera, struct-of-arrays tracks.

One :class:`OCSortTracker` per camera; call :meth:`OCSortTracker.update` once per frame (also for empty
frames). Each frame:

1. checks the detections (NaN scores / boxes raise; degenerate boxes are skipped or raise, see
   ``SCTConfig.degenerate_boxes``), applies the optional camera-motion-compensation hook;
2. predicts every track (batched Kalman, :mod:`mtmc3d.sct.kalman`); tracks whose prediction is invalid
   (negative area) are dropped as in the reference;
3. **first stage** — high-score detections (``score > det_thresh``) vs predicted boxes, similarity
   ``IoU + OCM direction term + Deep OC-SORT appearance term`` (:mod:`mtmc3d.sct.association`), Hungarian,
   accept if IoU >= ``iou_threshold``;
4. **BYTE stage** (``use_byte``) — leftover tracks vs low-score detections by ``asso_func``;
5. **OCR** — leftover high-score detections vs the *last observations* of leftover tracks by ``asso_func``;
6. updates matched tracks (ORU when a lost track is re-found, direction from the observation ``delta_t``
   back, Dynamic Appearance EMA), spawns tracks for leftover high-score detections;
7. outputs the input rows whose track was matched this frame and has ``hit_streak >= min_hits`` (or the
   sequence is still in its first ``min_hits`` frames), with ``track_id`` set; deletes tracks unmatched for
   more than ``max_age`` frames.

Every stage only pairs a detection with tracks of its class. Public ids are assigned when a track is first
output, so they are 1, 2, 3, ... per tracker instance without gaps (the references number every spawned
track, output or not).

SORT (Bewley et al. 2016, ``method = 'sort'``) is the same loop with every OC-SORT / Deep OC-SORT addition
off (:meth:`Features.for_config`): the same box Kalman filter, one Hungarian stage on the IoU of *predicted*
boxes, no direction term (OCM), no re-update after occlusion (ORU), no recovery on last observations (OCR),
no BYTE stage, no appearance; it shares the ``sct`` lifecycle fields, so comparing ``method = sort | ocsort |
deepocsort`` isolates the additions (the SORT paper's own ``max_age`` is 1).

Complexity per frame: O(T N) cost matrices + Hungarian O((T + N)^3) worst case + O(gap) for each ORU
(speed: docs/benchmarks/sct.md).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError, where
from mtmc3d.core.types import Detections, FloatArray, IntArray
from mtmc3d.sct import association as asc
from mtmc3d.sct import kalman as kf
from mtmc3d.sct.config import SCTConfig
from mtmc3d.sct.deepocsort import dynamic_alpha, ema_update, prepare_embeddings

#: Camera-motion-compensation hook: 0-based frame index -> (2, 3) affine ``[m | t]`` mapping the previous
#: frame's pixels to this frame's, or None for no motion.
CMCHook = Callable[[int], "npt.ArrayLike | None"]

_NO_AGE = -(1 << 40)   # ring-buffer age of an empty slot: never equals a real age
_log = logging.getLogger("mtmc3d.sct")


@dataclass(frozen=True)
class Features:
    """Which of the OC-SORT / Deep OC-SORT additions are on."""

    ocm: bool          # velocity-direction consistency term
    oru: bool          # observation-centric re-update
    ocr: bool          # observation-centric recovery stage
    byte: bool         # low-score second stage
    appearance: bool   # Deep OC-SORT appearance term + Dynamic Appearance

    @classmethod
    def for_config(cls, c: SCTConfig) -> Features:
        if c.method == "sort":
            return cls(ocm=False, oru=False, ocr=False, byte=False, appearance=False)
        return cls(ocm=c.inertia > 0, oru=c.use_oru, ocr=c.use_ocr, byte=c.use_byte,
                   appearance=c.method == "deepocsort" and not c.embedding_off)


class OCSortTracker:
    """Per-camera OC-SORT / Deep OC-SORT / SORT tracker (see module docstring).

    Args:
        config: the ``sct`` section.
        features: override of the feature switches (default: from ``config.method``).
        camera: camera id used in error messages.
        cmc: optional camera-motion-compensation hook (:data:`CMCHook`).
    """

    def __init__(self, config: SCTConfig, *, features: Features | None = None, camera: str | None = None,
                 cmc: CMCHook | None = None) -> None:
        self.config = config
        self.features = features or Features.for_config(config)
        self.camera = camera
        self._cmc = cmc
        self._model = kf.BoxKalmanModel.from_config(config)
        self._k = config.delta_t
        self._frame = 0            # number of update() calls so far
        self._next_uid = 0         # internal creation counter (stable order)
        self._next_id = 1          # next public id
        self._dim: int | None = None
        self._noted_no_emb = False
        self._score_seen = 0       # usable detections counted for the score-scale check (until it has run)
        self._score_hi = 0         # ... of which above det_thresh
        self._score_max = -np.inf
        self._t = self._empty_tracks(0)

    # ------------------------------------------------------------------------------------------ state
    def _empty_tracks(self, dim: int) -> dict[str, np.ndarray]:
        k = self._k
        return {
            "x": np.zeros((0, kf.DIM_X)), "P": np.zeros((0, kf.DIM_X, kf.DIM_X)),
            "xs": np.zeros((0, kf.DIM_X)), "Ps": np.zeros((0, kf.DIM_X, kf.DIM_X)),  # posterior at last obs
            "cls": np.zeros(0, np.int64), "uid": np.zeros(0, np.int64), "pid": np.zeros(0, np.int64),
            "age": np.zeros(0, np.int64), "tsu": np.zeros(0, np.int64), "hits": np.zeros(0, np.int64),
            "streak": np.zeros(0, np.int64),
            "obs": np.zeros((0, 4)), "obs_age": np.zeros(0, np.int64), "has_obs": np.zeros(0, bool),
            "ring": np.zeros((0, k, 4)), "ring_age": np.zeros((0, k), np.int64),
            "vel": np.zeros((0, 2)), "emb": np.zeros((0, dim)), "has_emb": np.zeros(0, bool),
        }

    def _select(self, keep: np.ndarray) -> None:
        self._t = {k: v[keep] for k, v in self._t.items()}

    @property
    def frame_count(self) -> int:
        """Number of frames processed so far."""
        return self._frame

    def skip_empty(self, n: int) -> None:
        """Advance ``n`` frames without detections while no track is alive: exactly what ``n`` calls of
        ``update(Detections.empty())`` would do then (only the frame counter moves), in O(1). Lets a caller
        jump over long empty stretches (a row at frame 5,000,000) instead of looping over them."""
        if n < 0:
            raise ValueError(f"skip_empty: n = {n} < 0")
        if self.num_tracks:
            raise ValueError("skip_empty: live tracks must see every frame (call update)")
        self._frame += int(n)

    @property
    def num_tracks(self) -> int:
        """Live tracks (confirmed, tentative and lost)."""
        return int(self._t["x"].shape[0])

    # ------------------------------------------------------------------------------------------ checks
    def _where(self) -> str:
        return where(camera=self.camera, frame=self._frame - 1) or "sct"

    def _check(self, dets: Detections) -> np.ndarray:
        """(N,) mask of usable rows; raises on NaN scores / boxes (and degenerate boxes if configured)."""
        if len(dets) == 0:
            return np.zeros(0, bool)
        bad = ~np.isfinite(dets.score)
        if bad.any():
            raise SceneFormatError(f"{self._where()}: field 'score': NaN or infinite score in rows "
                                   f"{np.flatnonzero(bad).tolist()[:10]} (det_index "
                                   f"{dets.det_index[bad].tolist()[:10]})")
        fin = np.isfinite(dets.xyxy)
        bad = None if fin.all() else ~np.logical_and.reduce(fin, axis=1)
        if bad is not None and bad.any():
            raise SceneFormatError(f"{self._where()}: field 'xyxy': NaN or infinite box in rows "
                                   f"{np.flatnonzero(bad).tolist()[:10]} (det_index "
                                   f"{dets.det_index[bad].tolist()[:10]})")
        ok = (dets.xyxy[:, 2] > dets.xyxy[:, 0]) & (dets.xyxy[:, 3] > dets.xyxy[:, 1])
        if self.config.degenerate_boxes == "error" and not ok.all():
            raise SceneFormatError(f"{self._where()}: field 'xyxy': zero-area or inverted box in rows "
                                   f"{np.flatnonzero(~ok).tolist()[:10]} (det_index "
                                   f"{dets.det_index[~ok].tolist()[:10]})")
        return ok

    def _check_score_scale(self, dets: Detections, usable: np.ndarray, n_hi: int) -> None:
        """Warn once when, over the first ``score_check_detections`` usable detections, fewer than
        ``score_check_fraction`` scored above ``det_thresh`` (no tracks would start: an empty output)."""
        c = self.config
        if c.score_check_detections <= 0 or self._score_seen >= c.score_check_detections:
            return
        n = int(usable.sum())
        if n == 0:
            return
        self._score_seen += n
        self._score_hi += n_hi
        self._score_max = max(self._score_max, float(dets.score[usable].max()))
        if self._score_seen >= c.score_check_detections and \
                self._score_hi < c.score_check_fraction * self._score_seen:
            _log.warning("%s: only %d of the first %d detections score above sct.det_thresh = %g (highest score "
                         "%.3f): few or no tracks start on this camera. If the detector's scores are on another "
                         "scale, lower sct.det_thresh (e.g. --set sct.det_thresh=...)", self._where(),
                         self._score_hi, self._score_seen, c.det_thresh, self._score_max)

    def _embeddings(self, dets: Detections) -> FloatArray | None:
        if not self.features.appearance:
            return None
        emb = prepare_embeddings(dets, self._dim, self._where())
        if emb is None:
            if len(dets) and not self._noted_no_emb:
                _log.info("%s: detections carry no embeddings; Deep OC-SORT runs as OC-SORT (motion only) "
                          "for such frames", self._where())
                self._noted_no_emb = True
            return None
        if self._dim is None and len(dets):
            self._dim = emb.shape[1]
            self._t["emb"] = np.zeros((self.num_tracks, self._dim))
        return emb if len(dets) else None

    # ------------------------------------------------------------------------------------------ steps
    def _apply_cmc(self) -> None:
        if self._cmc is None or self.num_tracks == 0:
            return
        a = self._cmc(self._frame - 1)
        if a is None:
            return
        a = np.asarray(a, dtype=np.float64)
        if a.shape != (2, 3) or not np.isfinite(a).all():
            raise SceneFormatError(f"{self._where()}: camera-motion hook returned {a.shape} (need a finite 2x3)")
        m, tr = a[:, :2], a[:, 2]
        t = self._t
        t["x"], t["P"] = kf.affine_correct(t["x"], t["P"], m, tr)
        t["xs"], t["Ps"] = kf.affine_correct(t["xs"], t["Ps"], m, tr)
        for key in ("obs", "ring"):
            b = t[key].reshape(-1, 2, 2) @ m.T + tr
            t[key] = b.reshape(t[key].shape)

    def _predict(self) -> FloatArray:
        t = self._t
        t["x"], t["P"] = kf.predict(t["x"], t["P"], self._model)
        t["age"] = t["age"] + 1
        t["streak"] = np.where(t["tsu"] > 0, 0, t["streak"])
        t["tsu"] = t["tsu"] + 1
        boxes = kf.x_to_xyxy(t["x"])
        fin = np.isfinite(boxes)
        if not fin.all():
            good = fin.all(axis=1)
            self._select(good)
            boxes = boxes[good]
        return boxes

    def _previous_obs(self) -> FloatArray:
        """(T, 4) each track's observation delta_t frames back (oldest in the window), else its last one."""
        t, k = self._t, self._k
        n = t["age"].shape[0]
        expected = t["age"][:, None] - np.arange(k, 0, -1)[None, :]            # (T, k), oldest first
        slot = expected % k
        rows = np.arange(n)[:, None]
        found = t["ring_age"][rows, slot] == expected
        first = found.argmax(axis=1)
        r = np.arange(n)
        pick = t["ring"][r, slot[r, first]]
        return np.where(found.any(axis=1)[:, None], pick, t["obs"])

    def _first_stage(self, pred: FloatArray, prev: FloatArray, dets: Detections, hi: IntArray,
                     emb: FloatArray | None) -> tuple[IntArray, IntArray]:
        t, c = self._t, self.config
        boxes, score = dets.xyxy[hi], dets.score[hi]
        allowed = t["cls"][:, None] == dets.class_id[hi][None, :]
        gate = asc.iou(pred, boxes)
        sim = gate
        if self.features.ocm:
            sim = sim + asc.direction_consistency(prev, t["has_obs"], t["vel"], boxes, score, c.inertia)
        if emb is not None:
            sim = sim + asc.adaptive_appearance(t["emb"], emb[hi], t["has_emb"], allowed, c.w_association_emb,
                                                None if c.aw_off else c.aw_param)
        r, col = asc.assign(sim, allowed, gate, c.iou_threshold)
        return r, hi[col]

    def _second_stage(self, track_boxes: FloatArray, trk: IntArray, dets: Detections, cand: IntArray,
                      extra_allowed: np.ndarray | None = None) -> tuple[IntArray, IntArray]:
        """BYTE / OCR: leftover tracks ``trk`` (boxes given) vs candidate detections, by ``asso_func``."""
        if trk.size == 0 or cand.size == 0:
            e = np.zeros(0, np.int64)
            return e, e.copy()
        allowed = self._t["cls"][trk][:, None] == dets.class_id[cand][None, :]
        if extra_allowed is not None:
            allowed &= extra_allowed[:, None]
        gate = asc.box_similarity(track_boxes, dets.xyxy[cand], self.config.asso_func)
        r, col = asc.assign(gate, allowed, gate, self.config.iou_threshold)
        return trk[r], cand[col]

    def _update_matched(self, mt: IntArray, md: IntArray, dets: Detections, prev: FloatArray,
                        emb: FloatArray | None) -> None:
        t = self._t
        if mt.size == 0:
            return
        z_box = dets.xyxy[md]
        age = t["age"][mt]
        seen = t["has_obs"][mt]
        gap = age - t["obs_age"][mt]
        oru = (seen & (gap > 1)) if self.features.oru else np.zeros(mt.size, bool)
        n_oru = int(np.count_nonzero(oru))
        if n_oru == 0:  # every matched track a plain Kalman update (the same rows as the general branch)
            x_new, p_new = kf.update(t["x"][mt], t["P"][mt], kf.xyxy_to_z(z_box), self._model)
            t["x"][mt] = t["xs"][mt] = x_new
            t["P"][mt] = t["Ps"][mt] = p_new
        else:
            normal = ~oru
            if n_oru < mt.size:
                tn = mt[normal]
                t["x"][tn], t["P"][tn] = kf.update(t["x"][tn], t["P"][tn], kf.xyxy_to_z(z_box[normal]),
                                                   self._model)
            to = mt[oru]
            t["x"][to], t["P"][to] = kf.reupdate(t["xs"][to], t["Ps"][to], t["obs"][to], z_box[oru], gap[oru],
                                                 self._model)
            t["xs"][mt] = t["x"][mt]
            t["Ps"][mt] = t["P"][mt]
        if seen.all():
            t["vel"][mt] = asc.direction(prev[mt], z_box)
        elif seen.any():
            t["vel"][mt[seen]] = asc.direction(prev[mt[seen]], z_box[seen])
        t["obs"][mt] = z_box
        t["obs_age"][mt] = age
        t["has_obs"][mt] = True
        slot = age % self._k
        t["ring"][mt, slot] = z_box
        t["ring_age"][mt, slot] = age
        t["tsu"][mt] = 0
        t["hits"][mt] += 1
        t["streak"][mt] += 1
        if emb is not None:
            e = emb[md]
            alpha = dynamic_alpha(dets.score[md], self.config.det_thresh, self.config.alpha_fixed_emb)
            had = t["has_emb"][mt]
            if had.all():  # every track has an appearance: the EMA of all rows (the same rows)
                t["emb"][mt] = ema_update(t["emb"][mt], e, alpha)
            else:
                new = e.copy()
                if had.any():
                    new[had] = ema_update(t["emb"][mt[had]], e[had], alpha[had])
                t["emb"][mt] = new
            t["has_emb"][mt] = True

    def _spawn(self, rows: IntArray, dets: Detections, emb: FloatArray | None) -> None:
        n = rows.size
        if n == 0:
            return
        boxes = dets.xyxy[rows]
        x, p = kf.initiate(kf.xyxy_to_z(boxes), self._model)
        zeros = np.zeros(n, np.int64)
        dim = self._t["emb"].shape[1]
        new: dict[str, Any] = {
            "x": x, "P": p, "xs": x.copy(), "Ps": p.copy(), "cls": dets.class_id[rows].copy(),
            "uid": np.arange(self._next_uid, self._next_uid + n, dtype=np.int64), "pid": zeros,
            "age": zeros, "tsu": zeros, "hits": zeros, "streak": zeros,
            "obs": boxes.copy(), "obs_age": zeros, "has_obs": np.zeros(n, bool),
            "ring": np.zeros((n, self._k, 4)), "ring_age": np.full((n, self._k), _NO_AGE, np.int64),
            "vel": np.zeros((n, 2)),
            "emb": emb[rows] if emb is not None else np.zeros((n, dim)),
            "has_emb": np.full(n, emb is not None),
        }
        self._next_uid += n
        self._t = {k: np.concatenate([v, new[k]]) for k, v in self._t.items()}

    # ------------------------------------------------------------------------------------------ public
    def update(self, dets: Detections) -> Detections:
        """Track one frame of one camera.

        Args:
            dets: this frame's detections (any number of rows, possibly 0), boxes in image pixels.
        Returns:
            The rows of ``dets`` whose track is output this frame, in input order, with the original boxes,
            scores, embeddings, keypoints and ``det_index`` and with ``track_id`` (>= 1) set.
        """
        self._frame += 1
        usable = self._check(dets)
        emb = self._embeddings(dets)
        self._apply_cmc()
        c, f = self.config, self.features
        pred = self._predict()
        prev = self._previous_obs()
        hi = np.flatnonzero(usable & (dets.score > c.det_thresh))
        self._check_score_scale(dets, usable, hi.size)
        n_trk = self.num_tracks
        det_of_track = np.full(n_trk, -1, np.int64)

        mt, md = self._first_stage(pred, prev, dets, hi, emb)
        det_of_track[mt] = md
        if f.byte:
            lo = np.flatnonzero(usable & (dets.score > c.low_det_thresh) & (dets.score <= c.det_thresh))
            ut = np.flatnonzero(det_of_track < 0)
            bt, bd = self._second_stage(pred[ut], ut, dets, lo)
            det_of_track[bt] = bd
        if f.ocr:
            ut = np.flatnonzero(det_of_track < 0)
            taken = np.zeros(len(dets), bool)
            taken[det_of_track[det_of_track >= 0]] = True
            ud = hi[~taken[hi]]
            ot, od = self._second_stage(self._t["obs"][ut], ut, dets, ud, self._t["has_obs"][ut])
            det_of_track[ot] = od
        matched = np.flatnonzero(det_of_track >= 0)
        self._update_matched(matched, det_of_track[matched], dets, prev, emb)

        taken = np.zeros(len(dets), bool)
        taken[det_of_track[matched]] = True
        spawn = hi[~taken[hi]]
        self._spawn(spawn, dets, emb)
        det_of_track = np.concatenate([det_of_track, spawn])
        out = self._output(det_of_track, dets)
        alive = self._t["tsu"] <= c.max_age
        if not alive.all():
            self._select(alive)
        return out

    def _output(self, det_of_track: IntArray, dets: Detections) -> Detections:
        t, c = self._t, self.config
        warm = c.output_warmup and self._frame <= c.min_hits
        ok = (t["streak"] >= c.min_hits) | (t["pid"] > 0) if c.output_confirmed else t["streak"] >= c.min_hits
        show = (t["tsu"] == 0) & (ok | warm)
        need = show & (t["pid"] == 0)
        if need.any():
            k = int(need.sum())                       # tracks are stored in creation (uid) order
            t["pid"][need] = np.arange(self._next_id, self._next_id + k)
            self._next_id += k
        rows = det_of_track[show]
        ids = t["pid"][show]
        order = rows.argsort(kind="stable")
        rows, ids = rows[order], ids[order]
        return Detections(
            xyxy=dets.xyxy[rows], score=dets.score[rows], class_id=dets.class_id[rows],
            det_index=dets.det_index[rows],
            embedding=None if dets.embedding is None else dets.embedding[rows],
            keypoints=None if dets.keypoints is None else dets.keypoints[rows], track_id=ids)

    def track_embedding(self, track_ids: npt.ArrayLike) -> FloatArray:
        """(N, D) current appearance (Dynamic Appearance EMA, unit norm) of live tracks by public id.

        Rows of tracks without appearance are NaN; D = 0 if no embedding was ever seen. Unknown ids (never
        output, or deleted) raise ``KeyError``."""
        ids = np.asarray(track_ids, dtype=np.int64).reshape(-1)
        t = self._t
        lookup = {int(p): i for i, p in enumerate(t["pid"].tolist()) if p > 0}
        missing = [int(i) for i in ids if int(i) not in lookup]
        if missing:
            raise KeyError(f"{self._where()}: no live track with id {missing[:10]}")
        rows = np.array([lookup[int(i)] for i in ids], dtype=np.int64)
        out = t["emb"][rows].astype(np.float64)
        out[~t["has_emb"][rows]] = np.nan
        return out

    def track_boxes(self) -> tuple[IntArray, FloatArray]:
        """Public ids (K,) and Kalman boxes (K, 4) (xyxy, this frame's posterior) of the output-id tracks."""
        t = self._t
        has = t["pid"] > 0
        return t["pid"][has].copy(), kf.x_to_xyxy(t["x"][has])
