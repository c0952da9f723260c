"""Box-prompted object masks for the late 3D aggregation (one mask per box, stored as crops).

A :class:`Segmenter` takes one camera's frame context (:class:`CameraView`: camera geometry, depth,
auxiliary input) and ``(N, 4)`` box prompts and returns a :class:`MaskSet`: for each box its integer crop
``roi = (x0, y0, x1, y1)`` (the box clipped to the image, exclusive ends) and a boolean mask of that crop.
Crops instead of full-image masks keep memory and time proportional to the boxes.

Backends:

- :class:`DepthSegmenter` (default, no model): inside each box, pixels with valid depth whose world height
  is above the floor; the foreground depth mode is the nearest histogram peak with enough mass; pixels
  within a class-sized depth window of it are kept; where boxes overlap, pixels claimed by a nearer box
  are removed from farther boxes.
- :class:`OracleSegmenter`: the simulator's instance maps (``masks/<cam>.h5``, dataset
  ``instance_{frame:05d}``, object id + 1, 0 = background) standing in for SAM 2; each box takes the
  dominant instance inside it.
- :class:`BoxSegmenter`: the whole box (ablation).
- :class:`PerceptionSegmenter`: adapts a full-image ``mtmc3d.perception.protocols.Segmenter`` (SAM).

Post-processing (paper, Implementation Details): all masks of a camera frame are combined into one binary
mask, eroded with a ``k x k`` kernel; each object's mask is intersected with the eroded union
(:func:`erode_union`).

Cost (1920x1080, benchmarks/bench_lift.py): depth segmenter ~0.1 ms per 100x200 box; erosion ~0.05 ms per
box crop.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
import numpy.typing as npt

from mtmc3d.errors import SceneFormatError
from mtmc3d.lift.pointcloud import PixelGeometry

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class MaskSet:
    """Masks of N boxes of one camera frame.

    Attributes:
        roi: (N, 4) int64 ``(x0, y0, x1, y1)`` crops in full-image pixels (exclusive ends, may be empty).
        masks: N bool arrays, ``masks[k].shape == (y1 - y0, x1 - x0)`` of ``roi[k]``.
    """

    roi: npt.NDArray[np.int64]
    masks: tuple[BoolArray, ...]

    def __len__(self) -> int:
        return len(self.masks)

    @property
    def outside(self) -> BoolArray:
        """(N,) True where the clipped box is empty (box entirely outside the image or degenerate)."""
        return (self.roi[:, 2] <= self.roi[:, 0]) | (self.roi[:, 3] <= self.roi[:, 1])


@dataclass(frozen=True, eq=False)
class CameraView:
    """One camera frame as the segmenters see it.

    Attributes:
        geometry: the camera's precomputed pixel rays (and its :class:`Camera`).
        frame: AIC frame number.
        depth: (H, W) float depth in metres (NaN invalid) or None when missing.
        aux: optional extra input from the Lifter's ``mask_source`` (an instance map for the oracle, the BGR
            image for SAM), or None.
    """

    geometry: PixelGeometry
    frame: int
    depth: npt.NDArray[np.floating] | None = None
    aux: Any = None

    @property
    def camera_id(self) -> str:
        return self.geometry.camera.id


class Segmenter(Protocol):
    """Box prompts (N, 4) xyxy pixels + their class ids (N,) in, one mask per box out."""

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: npt.NDArray[np.int64]) -> MaskSet: ...


def clip_rois(xyxy: npt.ArrayLike, width: int, height: int) -> npt.NDArray[np.int64]:
    """(N, 4) float boxes -> (N, 4) int64 pixel crops clipped to the image (covering every pixel whose
    centre lies in the box); non-finite boxes give empty crops."""
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    good = np.all(np.isfinite(b), axis=1)
    b = np.where(good[:, None], b, 0.0)
    lo = np.floor(b[:, :2] + 0.5)
    hi = np.ceil(b[:, 2:] - 0.5)
    roi = np.concatenate([lo, hi], axis=1)
    roi[:, [0, 2]] = np.clip(roi[:, [0, 2]], 0, width)
    roi[:, [1, 3]] = np.clip(roi[:, [1, 3]], 0, height)
    roi[~good] = 0
    roi[:, 2] = np.maximum(roi[:, 2], roi[:, 0])
    roi[:, 3] = np.maximum(roi[:, 3], roi[:, 1])
    return roi.astype(np.int64)


def _empty_like(roi: npt.NDArray[np.int64]) -> tuple[BoolArray, ...]:
    return tuple(np.zeros((int(r[3] - r[1]), int(r[2] - r[0])), dtype=bool) for r in roi)


class BoxSegmenter:
    """The whole (clipped) box is the mask (ablation of the segmentation step)."""

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: npt.NDArray[np.int64]) -> MaskSet:
        cam = view.geometry.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        return MaskSet(roi, tuple(np.ones((int(r[3] - r[1]), int(r[2] - r[0])), dtype=bool) for r in roi))


class DepthSegmenter:
    """Foreground depth mode inside each box (see module docstring); needs no model.

    Args:
        class_diag: (C,) horizontal diagonal ``hypot(w, l)`` of each class in metres (from the priors).
        floor_height, depth_bin, mode_fraction, window_factor, depth_min, depth_max: see
            :class:`mtmc3d.lift.config.LiftConfig` (same names).
    """

    def __init__(self, class_diag: npt.ArrayLike, *, floor_height: float = 0.04, depth_bin: float = 0.2,
                 mode_fraction: float = 0.3, window_factor: float = 1.0, depth_min: float = 0.1,
                 depth_max: float = 80.0):
        self.class_diag = np.asarray(class_diag, dtype=np.float64)
        self.floor_height = floor_height
        self.depth_bin = depth_bin
        self.mode_fraction = mode_fraction
        self.window_factor = window_factor
        self.depth_min = depth_min
        self.depth_max = depth_max

    def _valid(self, geom: PixelGeometry, depth: npt.NDArray[np.floating], roi: npt.NDArray[np.int64]
               ) -> tuple[npt.NDArray[np.floating], BoolArray]:
        """Depth crop and its valid, above-floor pixels."""
        x0, y0, x1, y1 = (int(v) for v in roi)
        d = depth[y0:y1, x0:x1]
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(d) & (d > self.depth_min) & (d < self.depth_max)
            valid &= geom.world_height(d, roi) > self.floor_height
        return d, valid

    def _mode(self, d: npt.NDArray[np.floating], valid: BoolArray) -> float:
        """Foreground depth mode (m): the nearest histogram peak with >= mode_fraction of the largest bin."""
        if not np.any(valid):
            return np.inf
        dv = d[valid].astype(np.float64)
        dmin = float(dv.min())
        hist = np.bincount(((dv - dmin) / self.depth_bin).astype(np.int64))
        k = int(np.flatnonzero(hist >= self.mode_fraction * hist.max())[0])
        while k + 1 < hist.shape[0] and hist[k + 1] > hist[k]:  # climb to the local peak
            k += 1
        return dmin + (k + 0.5) * self.depth_bin

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: npt.NDArray[np.int64]) -> MaskSet:
        """Two passes: a first foreground mode per box orders the boxes near to far (ties within a depth bin:
        the box whose bottom edge is lower in the image is nearer); then, near to far, each box drops the
        pixels already claimed by nearer overlapping boxes, recomputes its mode and keeps the pixels in its
        class-sized depth window."""
        geom = view.geometry
        cam = geom.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        if view.depth is None:
            return MaskSet(roi, _empty_like(roi))
        n = len(roi)
        cls = np.clip(np.asarray(class_id, dtype=np.int64), 0, self.class_diag.shape[0] - 1)
        crops = [self._valid(geom, view.depth, r) for r in roi]
        mode0 = np.array([self._mode(d, v) for d, v in crops])
        bin0 = np.where(np.isfinite(mode0), np.floor(mode0 / self.depth_bin), np.inf)
        order = np.lexsort((np.arange(n), -roi[:, 3], bin0))
        ix0 = np.maximum(roi[:, None, 0], roi[None, :, 0])
        iy0 = np.maximum(roi[:, None, 1], roi[None, :, 1])
        ix1 = np.minimum(roi[:, None, 2], roi[None, :, 2])
        iy1 = np.minimum(roi[:, None, 3], roi[None, :, 3])
        touch = (ix1 > ix0) & (iy1 > iy0)
        masks: list[BoolArray] = [np.zeros(0, bool)] * n
        for pos, k in enumerate(order.tolist()):
            d, valid = crops[k]
            valid = valid.copy()
            for j in order[:pos].tolist():  # nearer boxes overlapping this one
                if not touch[j, k]:
                    continue
                x0, y0, x1, y1 = int(ix0[j, k]), int(iy0[j, k]), int(ix1[j, k]), int(iy1[j, k])
                mj = masks[j][y0 - roi[j, 1]:y1 - roi[j, 1], x0 - roi[j, 0]:x1 - roi[j, 0]]
                valid[y0 - roi[k, 1]:y1 - roi[k, 1], x0 - roi[k, 0]:x1 - roi[k, 0]] &= ~mj
            mode = self._mode(d, valid)
            if np.isfinite(mode):
                half = self.window_factor * float(self.class_diag[cls[k]]) + self.depth_bin
                with np.errstate(invalid="ignore"):
                    valid &= np.abs(d - mode) <= half
            masks[k] = valid
        return MaskSet(roi, tuple(masks))


class OracleSegmenter:
    """Instance-map masks (simulator ground truth standing in for SAM 2).

    The instance map of a camera frame comes from ``view.aux`` when given (an (H, W) integer array, object
    id + 1, 0 = background), else from ``paths[camera]`` (``masks/<cam>.h5``, dataset
    ``instance_{frame:05d}``). Each box takes the most frequent non-zero instance inside its crop.
    A missing file or dataset gives empty masks (the Lifter counts them and falls back).
    """

    def __init__(self, paths: Mapping[str, str | Path] | None = None):
        self.paths = {k: Path(v) for k, v in (paths or {}).items()}
        self._readers: dict[str, Any] = {}

    def instance_map(self, camera_id: str, frame: int) -> npt.NDArray[np.integer] | None:
        """The (H, W) instance map of a camera frame from its HDF5 file, or None when file or frame is absent."""
        from mtmc3d.io.masks import MaskReader

        path = self.paths.get(camera_id)
        if path is None:
            return None
        reader = self._readers.get(camera_id)
        if reader is None:
            if not path.exists():
                return None
            reader = self._readers[camera_id] = MaskReader(path)
        try:
            return reader.read(frame)
        except SceneFormatError:
            return None

    def close(self) -> None:
        for reader in self._readers.values():
            reader.close()
        self._readers.clear()

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: npt.NDArray[np.int64]) -> MaskSet:
        cam = view.geometry.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        inst = view.aux if view.aux is not None else self.instance_map(cam.id, view.frame)
        if inst is None:
            return MaskSet(roi, _empty_like(roi))
        inst = np.asarray(inst)
        if inst.shape != (cam.height, cam.width):
            raise SceneFormatError(f"camera {cam.id}: frame {view.frame}: instance map has shape {inst.shape}, "
                                   f"expected {(cam.height, cam.width)}")
        masks = []
        for r in roi:
            crop = inst[r[1]:r[3], r[0]:r[2]]
            ids, counts = np.unique(crop[crop > 0], return_counts=True)
            if ids.size == 0:
                masks.append(np.zeros(crop.shape, dtype=bool))
            else:
                masks.append(crop == ids[int(np.argmax(counts))])
        return MaskSet(roi, tuple(masks))


class PerceptionSegmenter:
    """Adapter: a full-image perception segmenter (``segment(camera, frame, image, boxes) -> (N, H, W)``,
    e.g. an ONNX SAM backend) as a lift :class:`Segmenter`; the image comes from ``view.aux``."""

    def __init__(self, inner: Any):
        self.inner = inner

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: npt.NDArray[np.int64]) -> MaskSet:
        cam = view.geometry.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        if len(roi) == 0:
            return MaskSet(roi, ())
        full = np.asarray(self.inner.segment(cam.id, view.frame, view.aux, np.asarray(xyxy, dtype=np.float64)))
        if full.shape != (len(roi), cam.height, cam.width):
            raise SceneFormatError(f"camera {cam.id}: frame {view.frame}: segmenter returned masks of shape "
                                   f"{full.shape}, expected {(len(roi), cam.height, cam.width)}")
        return MaskSet(roi, tuple(full[k, r[1]:r[3], r[0]:r[2]].astype(bool) for k, r in enumerate(roi)))


def erode_union(masks: MaskSet, kernel: int = 3) -> MaskSet:
    """The paper's post-processing: union of all masks of the camera frame, eroded with a ``kernel x
    kernel`` square, intersected with each mask. Works on the bounding rectangle of the crops only.
    ``kernel <= 1`` returns the masks unchanged."""
    if kernel <= 1 or len(masks) == 0:
        return masks
    live = ~masks.outside
    if not np.any(live):
        return masks
    r = masks.roi[live]
    x0, y0 = int(r[:, 0].min()), int(r[:, 1].min())
    x1, y1 = int(r[:, 2].max()), int(r[:, 3].max())
    union = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
    for k in np.flatnonzero(live):
        a = masks.roi[k]
        union[a[1] - y0:a[3] - y0, a[0] - x0:a[2] - x0] |= masks.masks[k].astype(np.uint8)
    # pixels outside the bounding rectangle are background; BORDER_CONSTANT 0 erodes at its edges too
    eroded = cv2.erode(union, np.ones((kernel, kernel), np.uint8), borderType=cv2.BORDER_CONSTANT,
                       borderValue=0).astype(bool)
    out = list(masks.masks)
    for k in np.flatnonzero(live):
        a = masks.roi[k]
        out[k] = out[k] & eroded[a[1] - y0:a[3] - y0, a[0] - x0:a[2] - x0]
    return MaskSet(masks.roi, tuple(out))
