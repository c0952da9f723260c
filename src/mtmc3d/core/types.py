"""Core data passed between stages: per-camera 2D detections, 3D boxes and the AIC25 class table.

Both containers are structs of arrays (one row per object) with validated shapes; indexing with a boolean
mask or an index array returns a new container of the selected rows. No per-object Python objects.

Coordinate frames: ``Detections.xyxy`` is in image pixels of one camera (x right, y down, pixel centres at
integer coordinates + 0.5 are *not* assumed: the values are continuous image coordinates as in MOTChallenge).
``Boxes3D`` lives in the world frame of the scene (metres, z up, floor at z = 0).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


# --------------------------------------------------------------------------------------------------------------
# The AIC25 class table
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObjectClass:
    """One AIC25 object class.

    ``size`` is a default prior (w, l, h) in metres: w along the object's local X, l along local Y, h along Z.
    These are team priors seen in public AIC25 code, not ground-truth means; use :mod:`mtmc3d.lift.priors`
    to learn priors from a training scene's ground truth.
    """

    id: int
    name: str
    size: tuple[float, float, float]
    pedestrian: bool

    @property
    def volume(self) -> float:
        return float(self.size[0] * self.size[1] * self.size[2])


CLASSES: tuple[ObjectClass, ...] = (
    ObjectClass(0, "Person", (0.60, 0.46, 1.90), True),
    ObjectClass(1, "Forklift", (1.16, 2.02, 2.56), False),
    ObjectClass(2, "NovaCarter", (0.71, 0.45, 0.43), False),
    ObjectClass(3, "Transporter", (1.43, 0.65, 0.21), False),
    ObjectClass(4, "FourierGR1T2", (0.60, 0.50, 1.64), True),
    ObjectClass(5, "AgilityDigit", (0.54, 0.80, 1.71), True),
)
NUM_CLASSES = len(CLASSES)
CLASS_NAMES: tuple[str, ...] = tuple(c.name for c in CLASSES)
_BY_NAME = {c.name.lower(): c.id for c in CLASSES}


def class_id(name: str) -> int:
    """Class id of an AIC25 class name (case-insensitive). Raises ``KeyError`` naming the valid names."""
    try:
        return _BY_NAME[name.strip().lower()]
    except KeyError:
        raise KeyError(f"unknown object class {name!r}; expected one of {', '.join(CLASS_NAMES)}") from None


def default_sizes() -> FloatArray:
    """(NUM_CLASSES, 3) array of the default (w, l, h) priors in metres, indexed by class id."""
    return np.array([c.size for c in CLASSES], dtype=np.float64)


def is_pedestrian(class_ids: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Boolean mask of the classes with legs (Person and the two humanoid robots)."""
    table = np.array([c.pedestrian for c in CLASSES])
    return table[np.asarray(class_ids, dtype=np.int64)]


# --------------------------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------------------------


def _as_array(name: str, value: Any, dtype: Any, shape: tuple[int | None, ...], owner: str) -> np.ndarray:
    arr = np.asarray(value, dtype=dtype)
    if arr.ndim == len(shape):
        for s, a in zip(shape, arr.shape, strict=True):  # (a loop: this runs for every struct built)
            if s is not None and s != a:
                break
        else:
            return arr
    want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
    raise ValueError(f"{owner}.{name}: expected shape {want}, got {arr.shape}")


def _check_rows(owner: str, n: int, **arrays: np.ndarray | None) -> None:
    for name, arr in arrays.items():
        if arr is not None and arr.shape[0] != n:
            raise ValueError(f"{owner}.{name}: expected {n} rows (one per object), got {arr.shape[0]}")


class _Rows:
    """Mixin for structs of arrays: length, row selection, concatenation."""

    def __len__(self) -> int:
        return int(self._n())  # type: ignore[attr-defined]

    def __getitem__(self, index: Any) -> Any:
        idx = np.asarray(index)
        if idx.dtype == np.bool_ and idx.ndim == 1 and idx.shape[0] != len(self):
            raise IndexError(f"boolean mask of length {idx.shape[0]} for {len(self)} rows")
        if idx.ndim == 0:
            idx = idx.reshape(1)
        kw = {}
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            kw[f.name] = v[idx] if isinstance(v, np.ndarray) else v
        return type(self)(**kw)

    @classmethod
    def concat(cls, items: Sequence[Any]) -> Any:
        """Concatenate containers row-wise. Optional arrays must be present in all or none."""
        if not items:
            raise ValueError(f"{cls.__name__}.concat needs at least one item (use {cls.__name__}.empty())")
        kw = {}
        for f in fields(items[0]):
            vals = [getattr(it, f.name) for it in items]
            if all(isinstance(v, np.ndarray) for v in vals):
                kw[f.name] = np.concatenate(vals, axis=0)
            elif all(v is None for v in vals):
                kw[f.name] = None
            elif all(not isinstance(v, np.ndarray) for v in vals):
                kw[f.name] = vals[0]
            else:
                raise ValueError(f"{cls.__name__}.concat: field {f.name!r} present in some items only")
        return cls(**kw)


# --------------------------------------------------------------------------------------------------------------
# Detections (one camera, one frame)
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Detections(_Rows):
    """2D detections of one camera in one frame, struct of arrays with N rows.

    Attributes:
        xyxy: (N, 4) float64 boxes ``[x1, y1, x2, y2]`` in image pixels.
        score: (N,) float64 confidence in [0, 1].
        class_id: (N,) int64 AIC25 class ids.
        det_index: (N,) int64 provenance: the row of the input source (detection file row, detector output)
            this detection came from. Stages that drop or reorder rows keep it, so outputs never need to be
            re-matched to inputs by IoU. ``-1`` for rows with no source (e.g. a Kalman prediction).
        embedding: optional (N, D) float32 appearance embeddings (L2-normalised by convention).
        keypoints: optional (N, K, 3) float32 keypoints ``(x, y, confidence)`` in image pixels.
        track_id: optional (N,) int64 local (single-camera) track ids, set by the tracker.
    """

    xyxy: FloatArray
    score: FloatArray
    class_id: IntArray
    det_index: IntArray = field(default=None)  # type: ignore[assignment]
    embedding: npt.NDArray[np.float32] | None = None
    keypoints: npt.NDArray[np.float32] | None = None
    track_id: IntArray | None = None

    def __post_init__(self) -> None:
        o = "Detections"
        xyxy = _as_array("xyxy", self.xyxy, np.float64, (None, 4), o)
        n = xyxy.shape[0]
        object.__setattr__(self, "xyxy", xyxy)
        object.__setattr__(self, "score", _as_array("score", self.score, np.float64, (None,), o))
        object.__setattr__(self, "class_id", _as_array("class_id", self.class_id, np.int64, (None,), o))
        if self.det_index is None:
            object.__setattr__(self, "det_index", np.arange(n, dtype=np.int64))
        else:
            object.__setattr__(self, "det_index", _as_array("det_index", self.det_index, np.int64, (None,), o))
        if self.embedding is not None:
            object.__setattr__(self, "embedding", _as_array("embedding", self.embedding, np.float32, (None, None), o))
        if self.keypoints is not None:
            object.__setattr__(self, "keypoints",
                               _as_array("keypoints", self.keypoints, np.float32, (None, None, 3), o))
        if self.track_id is not None:
            object.__setattr__(self, "track_id", _as_array("track_id", self.track_id, np.int64, (None,), o))
        _check_rows(o, n, score=self.score, class_id=self.class_id, det_index=self.det_index,
                    embedding=self.embedding, keypoints=self.keypoints, track_id=self.track_id)

    def _n(self) -> int:
        return self.xyxy.shape[0]

    @classmethod
    def empty(cls, embedding_dim: int | None = None, num_keypoints: int | None = None,
              with_track_id: bool = False) -> Detections:
        """A container with zero rows (optionally with empty embedding / keypoint / track id arrays)."""
        return cls(
            xyxy=np.zeros((0, 4)), score=np.zeros(0), class_id=np.zeros(0, dtype=np.int64),
            det_index=np.zeros(0, dtype=np.int64),
            embedding=None if embedding_dim is None else np.zeros((0, embedding_dim), dtype=np.float32),
            keypoints=None if num_keypoints is None else np.zeros((0, num_keypoints, 3), dtype=np.float32),
            track_id=np.zeros(0, dtype=np.int64) if with_track_id else None,
        )

    def with_(self, **changes: Any) -> Detections:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)

    @property
    def wh(self) -> FloatArray:
        """(N, 2) width and height in pixels."""
        return self.xyxy[:, 2:4] - self.xyxy[:, 0:2]

    @property
    def bottom_centre(self) -> FloatArray:
        """(N, 2) bottom-centre point ``((x1 + x2) / 2, y2)`` of each box in pixels."""
        return np.stack([(self.xyxy[:, 0] + self.xyxy[:, 2]) * 0.5, self.xyxy[:, 3]], axis=1)


# --------------------------------------------------------------------------------------------------------------
# 3D boxes (one frame, world frame)
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Boxes3D(_Rows):
    """Yaw-only 3D boxes in the world frame, struct of arrays with N rows.

    Attributes:
        centre: (N, 3) float64 box centres ``(x, y, z)`` in metres (z = h / 2 for a box on the floor).
        size: (N, 3) float64 ``(w, l, h)`` in metres: w along the box's local X, l along local Y, h along Z.
        yaw: (N,) float64 rotation about world Z in radians (local X = (cos yaw, sin yaw, 0)).
        class_id: (N,) int64 AIC25 class ids.
        score: (N,) float64 confidence.
        track_id: (N,) int64 global object ids.
    """

    centre: FloatArray
    size: FloatArray
    yaw: FloatArray
    class_id: IntArray
    score: FloatArray = field(default=None)  # type: ignore[assignment]
    track_id: IntArray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        o = "Boxes3D"
        c = _as_array("centre", self.centre, np.float64, (None, 3), o)
        n = c.shape[0]
        object.__setattr__(self, "centre", c)
        object.__setattr__(self, "size", _as_array("size", self.size, np.float64, (None, 3), o))
        object.__setattr__(self, "yaw", _as_array("yaw", self.yaw, np.float64, (None,), o))
        object.__setattr__(self, "class_id", _as_array("class_id", self.class_id, np.int64, (None,), o))
        score = np.ones(n) if self.score is None else self.score
        object.__setattr__(self, "score", _as_array("score", score, np.float64, (None,), o))
        tid = np.arange(n, dtype=np.int64) if self.track_id is None else self.track_id
        object.__setattr__(self, "track_id", _as_array("track_id", tid, np.int64, (None,), o))
        _check_rows(o, n, size=self.size, yaw=self.yaw, class_id=self.class_id, score=self.score,
                    track_id=self.track_id)

    def _n(self) -> int:
        return self.centre.shape[0]

    @classmethod
    def empty(cls) -> Boxes3D:
        return cls(centre=np.zeros((0, 3)), size=np.zeros((0, 3)), yaw=np.zeros(0),
                   class_id=np.zeros(0, dtype=np.int64), score=np.zeros(0), track_id=np.zeros(0, dtype=np.int64))

    def with_(self, **changes: Any) -> Boxes3D:
        return replace(self, **changes)

    @property
    def volume(self) -> FloatArray:
        return np.prod(self.size, axis=1)


# --------------------------------------------------------------------------------------------------------------
# Global tracks of one frame and the camera rows behind them (the multi-camera -> lift seam)
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GlobalTracks:
    """One frame's multi-camera tracks and the camera rows that see them, struct of arrays.

    What the multi-camera stage hands the lift stage (:class:`mtmc3d.mtmc.MTMCFrame` is one): T tracks
    and M member views, each view a row of one camera's tracked :class:`Detections` of the frame.

    Attributes:
        camera_ids: the cameras ``member_camera`` indexes.
        track_id: (T,) int64 global ids.
        class_id: (T,) int64 class ids.
        xy: (T, 2) float64 world floor position of each track (metres).
        score: (T,) float64 track scores.
        member_track: (M,) int64 track (0..T-1) of each member view; a track's views keep their order.
        member_camera: (M,) int64 index into ``camera_ids`` of each member view.
        member_row: (M,) int64 row of each member view in its camera's tracked detections.
    """

    camera_ids: tuple[str, ...]
    track_id: IntArray
    class_id: IntArray
    xy: FloatArray
    score: FloatArray
    member_track: IntArray
    member_camera: IntArray
    member_row: IntArray

    def __post_init__(self) -> None:
        o = type(self).__name__
        object.__setattr__(self, "camera_ids", tuple(str(c) for c in self.camera_ids))
        for name, dtype, shape in (("track_id", np.int64, (None,)), ("class_id", np.int64, (None,)),
                                   ("xy", np.float64, (None, 2)), ("score", np.float64, (None,)),
                                   ("member_track", np.int64, (None,)), ("member_camera", np.int64, (None,)),
                                   ("member_row", np.int64, (None,))):
            object.__setattr__(self, name, _as_array(name, getattr(self, name), dtype, shape, o))
        n = self.track_id.shape[0]
        _check_rows(o, n, class_id=self.class_id, xy=self.xy, score=self.score)
        _check_rows(f"{o} member", self.member_track.shape[0], member_camera=self.member_camera,
                    member_row=self.member_row)
        if self.member_track.size and (self.member_track.min() < 0 or self.member_track.max() >= n):
            raise ValueError(f"{o}.member_track: indices must lie in 0..{n - 1}")
        if self.member_camera.size and (self.member_camera.min() < 0
                                        or self.member_camera.max() >= len(self.camera_ids)):
            raise ValueError(f"{o}.member_camera: indices must lie in 0..{len(self.camera_ids) - 1}")

    def __len__(self) -> int:
        return int(self.track_id.shape[0])

    @classmethod
    def from_members(cls, track_id: Any, class_id: Any, xy: Any, score: Any,
                     members: Sequence[Sequence[tuple[str, int]]],
                     camera_ids: Sequence[str] | None = None) -> GlobalTracks:
        """Tracks whose member views are given as T lists of ``(camera id, row)`` (tests, adapters);
        ``camera_ids`` defaults to the cameras named, sorted."""
        cams = tuple(sorted({str(c) for mem in members for c, _ in mem})) if camera_ids is None else tuple(camera_ids)
        index = {c: k for k, c in enumerate(cams)}
        flat = [(t, index[str(c)], int(r)) for t, mem in enumerate(members) for c, r in mem]
        m = np.array(flat, dtype=np.int64).reshape(-1, 3)
        return cls(camera_ids=cams, track_id=track_id, class_id=class_id, xy=np.asarray(xy).reshape(-1, 2),
                   score=score, member_track=m[:, 0], member_camera=m[:, 1], member_row=m[:, 2])

    def members(self, i: int) -> list[tuple[str, int]]:
        """(camera id, row) of the member views of track ``i`` (0..T-1), in their order."""
        sel = np.flatnonzero(self.member_track == i)
        return [(self.camera_ids[int(self.member_camera[k])], int(self.member_row[k])) for k in sel]

    def views(self) -> IntArray:
        """(T,) number of member views of each track."""
        return np.bincount(self.member_track, minlength=len(self)).astype(np.int64)

    def select(self, index: Any) -> GlobalTracks:
        """The tracks ``index`` (an index array, in its order) with their member views, as a plain
        :class:`GlobalTracks`; the views keep their order within each track."""
        idx = np.asarray(index, dtype=np.int64).reshape(-1)
        new = np.full(len(self), -1, dtype=np.int64)
        new[idx] = np.arange(idx.size)
        keep = np.flatnonzero(new[self.member_track] >= 0)
        keep = keep[np.argsort(new[self.member_track[keep]], kind="stable")]
        return GlobalTracks(camera_ids=self.camera_ids, track_id=self.track_id[idx], class_id=self.class_id[idx],
                            xy=self.xy[idx], score=self.score[idx], member_track=new[self.member_track[keep]],
                            member_camera=self.member_camera[keep], member_row=self.member_row[keep])
