"""The rows of all cameras at one frame, flattened into one struct of arrays for the association.

Every single-camera track row becomes one *observation*: (camera, row, local id, class, score, ground
point, embedding). Its key ``camera_index * KEY_STRIDE + local_id`` names the (camera, local id) pair the
MOT-ID-consistency association reasons about. Rows without a local id (``track_id < 0``) and rows whose
foot point does not meet the floor (non-finite ground point) take no part and get global id -1.

Embeddings are optional per camera: a camera whose ``Detections.embedding`` is ``None`` contributes rows
with ``has_embedding = False`` and zero vectors; every appearance term downstream checks that flag (see
:mod:`mtmc3d.mtmc.spatial` and :mod:`mtmc3d.mtmc.temporal` for the fall-backs).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError, where
from mtmc3d.core.types import NUM_CLASSES, BoolArray, Detections, FloatArray, IntArray
from mtmc3d.geometry.camera import Camera
from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.footpoint import ground_points

KEY_STRIDE = 1 << 40  # local ids must stay below this (about 1.1e12)


@dataclass(frozen=True, eq=False)
class Observations:
    """N association rows of one frame (all cameras).

    Attributes:
        camera: (N,) camera index into the tracker's camera list.
        row: (N,) row of ``tracked[camera]`` the observation came from.
        local_id: (N,) single-camera track id (>= 0).
        class_id: (N,) AIC25 class id.
        score: (N,) detection confidence.
        xy: (N, 2) ground-plane foot point, world metres.
        embedding: (N, D) float32 L2-normalised embedding, zero rows where ``has_embedding`` is False;
            ``None`` when no camera gave embeddings.
        has_embedding: (N,) bool.
    """

    camera: IntArray
    row: IntArray
    local_id: IntArray
    class_id: IntArray
    score: FloatArray
    xy: FloatArray
    embedding: npt.NDArray[np.float32] | None
    has_embedding: BoolArray

    def __len__(self) -> int:
        return int(self.camera.shape[0])

    @property
    def key(self) -> IntArray:
        """(N,) int64 (camera, local id) keys."""
        return self.camera * KEY_STRIDE + self.local_id

    def select(self, idx: npt.ArrayLike) -> Observations:
        i = np.asarray(idx)
        return Observations(self.camera[i], self.row[i], self.local_id[i], self.class_id[i], self.score[i],
                            self.xy[i], None if self.embedding is None else self.embedding[i],
                            self.has_embedding[i])

    @classmethod
    def empty(cls) -> Observations:
        z = np.zeros(0, dtype=np.int64)
        return cls(z, z, z, z, np.zeros(0), np.zeros((0, 2)), None, np.zeros(0, dtype=bool))


def gather(frame: int, camera_ids: Sequence[str], cameras: Mapping[str, Camera],
           tracked: Mapping[str, Detections], config: MTMCConfig,
           positions: Mapping[str, FloatArray] | None = None) -> tuple[Observations, dict[str, FloatArray]]:
    """Flatten one frame of single-camera tracks into :class:`Observations`.

    Args:
        frame: frame index (error messages only).
        camera_ids: the tracker's camera order; ``tracked`` may omit cameras (no rows) but not add unknown ones.
        cameras: calibrated cameras by id.
        tracked: per camera the single-camera tracker's output (``track_id`` required).
        config: foot-point settings.
        positions: per camera, (N_cam, 2) world xy of each row measured otherwise (from depth,
            :meth:`mtmc3d.lift.Lifter.observe`); it replaces the foot point where finite.

    Returns:
        ``(observations, foot_xy)`` where ``foot_xy[cam]`` is the (N_cam, 2) ground point of every input row
        (NaN where undefined).
    """
    unknown = sorted(set(tracked) - set(camera_ids))
    if unknown:
        raise SceneFormatError(f"{where(frame=frame)}: detections for unknown camera(s) {', '.join(unknown)}; "
                               f"known: {', '.join(camera_ids)}")
    parts: list[tuple[int, Detections, FloatArray]] = []
    foot: dict[str, FloatArray] = {}
    dim: int | None = None
    for ci, cam in enumerate(camera_ids):
        dets = tracked.get(cam)
        if dets is None:
            continue
        if not isinstance(dets, Detections):
            raise SceneFormatError(f"{where(camera=cam, frame=frame)}: expected Detections, got {type(dets).__name__}")
        if dets.track_id is None:
            if len(dets) == 0:
                continue
            raise SceneFormatError(f"{where(camera=cam, frame=frame, field='track_id')}: the multi-camera "
                                   "tracker needs single-camera track ids (run the SCT stage first)")
        bad = (dets.class_id < 0) | (dets.class_id >= NUM_CLASSES)
        if np.any(bad):
            raise SceneFormatError(f"{where(camera=cam, frame=frame, field='class_id')}: class id "
                                   f"{int(dets.class_id[bad][0])} outside 0..{NUM_CLASSES - 1}")
        tid = dets.track_id
        valid = tid >= 0
        if np.any(tid >= KEY_STRIDE):
            raise SceneFormatError(f"{where(camera=cam, frame=frame, field='track_id')}: local id "
                                   f"{int(tid.max())} exceeds {KEY_STRIDE - 1}")
        v = np.sort(tid[valid])
        twice = v[1:] == v[:-1]  # a local id in more than one row (sorted: the smallest such first)
        if np.count_nonzero(twice):
            dup = int(v[1:][twice][0])
            raise SceneFormatError(f"{where(camera=cam, frame=frame, field='track_id')}: local id {dup} "
                                   "appears in more than one row")
        if dets.embedding is not None and len(dets):
            if dim is not None and dets.embedding.shape[1] != dim:
                raise SceneFormatError(f"{where(camera=cam, frame=frame, field='embedding')}: dimension "
                                       f"{dets.embedding.shape[1]} differs from other cameras' {dim}")
            dim = dets.embedding.shape[1]
        xy, _ = ground_points(dets, cameras[cam], config, frame=frame)
        if positions is not None and cam in positions:
            pos = np.asarray(positions[cam], dtype=np.float64).reshape(len(dets), 2)
            measured = np.all(np.isfinite(pos), axis=1)
            xy = np.where(measured[:, None], pos, xy)
        foot[cam] = xy
        parts.append((ci, dets, xy))
    rows = [(ci, d, xy, np.flatnonzero((d.track_id >= 0) & np.all(np.isfinite(xy), axis=1)))
            for ci, d, xy in parts]
    rows = [r for r in rows if r[3].size]
    if not rows:
        return Observations.empty(), foot
    n = sum(r[3].size for r in rows)
    emb = np.zeros((n, dim), dtype=np.float32) if dim is not None else None
    has = np.zeros(n, dtype=bool)
    o = 0
    for _, d, _, idx in rows:
        if d.embedding is not None and emb is not None:
            emb[o:o + idx.size] = d.embedding[idx]
            has[o:o + idx.size] = True
        o += idx.size
    if emb is not None:  # defensive re-normalisation (embeddings are L2-normalised by convention)
        norm = np.linalg.norm(emb, axis=1, keepdims=True)
        np.divide(emb, norm, out=emb, where=norm > 0)
        has &= norm[:, 0] > 0
    obs = Observations(
        camera=np.concatenate([np.full(r[3].size, r[0], dtype=np.int64) for r in rows]),
        row=np.concatenate([r[3] for r in rows]).astype(np.int64),
        local_id=np.concatenate([r[1].track_id[r[3]] for r in rows]),
        class_id=np.concatenate([r[1].class_id[r[3]] for r in rows]),
        score=np.concatenate([r[1].score[r[3]] for r in rows]),
        xy=np.concatenate([r[2][r[3]] for r in rows]),
        embedding=emb, has_embedding=has)
    return obs, foot
