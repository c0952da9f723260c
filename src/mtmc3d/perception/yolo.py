"""ONNX detector for the Ultralytics YOLO detect export (YOLOv8 / YOLO11 style heads).

Model format (``yolo export format=onnx``): one input ``(B, 3, H, W)`` float32 RGB in [0, 1], letterboxed
(aspect-preserving resize, centred grey padding); one output ``(B, 4 + nc, A)``: per anchor ``cx, cy, w, h``
in letterbox pixels followed by ``nc`` class scores (already sigmoid-activated, no objectness). Ultralytics
writes the class names into the model metadata (``names``), which the class map uses. The end-to-end
(NMS-free, one-to-one head) output of YOLOv10 / YOLO26 / ``nms=True`` exports, ``(B, N, 6)`` rows
``x1, y1, x2, y2, score, class`` in letterbox pixels, is recognised and decoded too.

Post-processing, as Ultralytics' ``predict``: best class per anchor, confidence filter, class-wise greedy
NMS, at most ``det_max`` boxes, boxes mapped back through the letterbox and clipped to the image. Model
classes are mapped to AIC25 classes (``det_class_map``; unmapped classes are dropped) before NMS, so NMS is
class-wise on the AIC25 class.

Cost: pre-processing O(H W) per image (one resize + pad); decoding O(A nc) vectorised; NMS runs one Python
iteration per *kept* box (at most ``det_max``): with up to ``MATRIX_NMS_MAX`` candidates against a
precomputed (n, n) suppression matrix (O(n^2) memory), above that a vectorised IoU against the remaining
candidates (O(n) memory); O(kept x candidates) time either way (speed: benchmarks/bench_perception.py). The
cameras of a frame go through the model in one call
when its batch axis is dynamic, one call per camera otherwise.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import ConfigError
from mtmc3d.core.types import CLASS_NAMES, Detections, FloatArray
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.perception.onnx_common import OnnxModel, parse_metadata_literal
from mtmc3d.perception.protocols import ImageBGR

# --------------------------------------------------------------------------------------------------------------
# Letterbox
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Letterbox:
    """The transform image -> letterbox: ``x_lb = x * ratio + pad_x``, ``y_lb = y * ratio + pad_y``.

    ``image_shape`` is the original ``(H, W)``, ``shape`` the letterbox ``(H, W)``.
    """

    ratio: float
    pad_x: int
    pad_y: int
    image_shape: tuple[int, int]
    shape: tuple[int, int]

    def to_image_xyxy(self, xyxy: npt.ArrayLike) -> FloatArray:
        """(N, 4) boxes in letterbox pixels -> original image pixels, clipped to the image."""
        b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
        out = (b - np.array([self.pad_x, self.pad_y, self.pad_x, self.pad_y], dtype=np.float64)) / self.ratio
        h, w = self.image_shape
        out[:, 0::2] = np.clip(out[:, 0::2], 0.0, w)
        out[:, 1::2] = np.clip(out[:, 1::2], 0.0, h)
        return out

    def to_image_points(self, xy: npt.ArrayLike) -> FloatArray:
        """(..., 2) points in letterbox pixels -> original image pixels (not clipped)."""
        p = np.asarray(xy, dtype=np.float64)
        return (p - np.array([self.pad_x, self.pad_y], dtype=np.float64)) / self.ratio


def letterbox(image: ImageBGR, shape: tuple[int, int], pad_value: int = 114) -> tuple[np.ndarray, Letterbox]:
    """Aspect-preserving resize of ``image`` into ``shape = (H, W)`` with centred constant padding.

    Rounding as Ultralytics' ``LetterBox``: the resized size is ``round(w * r), round(h * r)`` with
    ``r = min(H / h, W / w)``; the padding is split ``round(d / 2 - 0.1)`` before, the rest after.
    """
    h, w = image.shape[:2]
    H, W = int(shape[0]), int(shape[1])
    r = min(H / h, W / w)
    new_w, new_h = max(1, int(round(w * r))), max(1, int(round(h * r)))  # >= 1 px for extreme aspect ratios
    dw, dh = (W - new_w) / 2.0, (H - new_h) / 2.0
    resized = image if (new_w, new_h) == (w, h) else cv2.resize(image, (new_w, new_h),
                                                                 interpolation=cv2.INTER_LINEAR)
    top, left = int(round(dh - 0.1)), int(round(dw - 0.1))
    bottom, right = H - new_h - top, W - new_w - left
    out = cv2.copyMakeBorder(resized, top, bottom, left, right, cv2.BORDER_CONSTANT,
                             value=(pad_value, pad_value, pad_value))
    return out, Letterbox(ratio=r, pad_x=left, pad_y=top, image_shape=(h, w), shape=(H, W))


def to_input_tensor(images: Sequence[np.ndarray]) -> npt.NDArray[np.float32]:
    """Stack BGR uint8 images ``(H, W, 3)`` into a ``(B, 3, H, W)`` float32 RGB tensor in [0, 1]."""
    batch = np.stack(images, axis=0)[..., ::-1]
    return np.ascontiguousarray(batch.transpose(0, 3, 1, 2), dtype=np.float32) * np.float32(1.0 / 255.0)


# --------------------------------------------------------------------------------------------------------------
# NMS and decoding
# --------------------------------------------------------------------------------------------------------------


def iou_one_to_many(box: FloatArray, boxes: FloatArray) -> FloatArray:
    """IoU of one xyxy box (4,) against (N, 4) boxes."""
    ix1 = np.maximum(box[0], boxes[:, 0])
    iy1 = np.maximum(box[1], boxes[:, 1])
    ix2 = np.minimum(box[2], boxes[:, 2])
    iy2 = np.minimum(box[3], boxes[:, 3])
    inter = np.clip(ix2 - ix1, 0.0, None) * np.clip(iy2 - iy1, 0.0, None)
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    union = area + areas - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def pairwise_iou_xyxy(a: FloatArray, b: FloatArray) -> FloatArray:
    """(N, M) IoU of xyxy boxes (N, 4) and (M, 4) (0 where the union is empty)."""
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0.0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0.0, None)
    inter = iw * ih
    union = ((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]))[:, None] + ((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]))[None] \
        - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


#: Up to this many candidates NMS precomputes the full (n, n) IoU matrix (8 n^2 bytes); above it, IoUs are
#: computed row by row for the kept boxes only. Both give identical results; this only trades memory for speed.
MATRIX_NMS_MAX = 1024


def nms(xyxy: npt.ArrayLike, scores: npt.ArrayLike, class_ids: npt.ArrayLike | None, iou_threshold: float,
        max_keep: int | None = None) -> npt.NDArray[np.int64]:
    """Greedy class-wise non-maximum suppression.

    Boxes are visited by decreasing score (ties: lower index first); a box is suppressed when its IoU with a
    kept box of the same class is strictly greater than ``iou_threshold``. Returns the kept indices in
    decreasing score order, at most ``max_keep``.
    """
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    c = np.zeros(len(s), dtype=np.int64) if class_ids is None else np.asarray(class_ids, dtype=np.int64)
    order = np.argsort(-s, kind="stable")
    b, c = b[order], c[order]
    n = len(order)
    alive = np.ones(n, dtype=bool)
    keep: list[int] = []
    limit = n if max_keep is None else int(max_keep)
    matrix = None
    if n <= MATRIX_NMS_MAX:
        matrix = (pairwise_iou_xyxy(b, b) > iou_threshold) & (c[:, None] == c[None, :])
    for i in range(n):
        if len(keep) >= limit:
            break
        if not alive[i]:
            continue
        keep.append(i)
        if matrix is not None:
            alive &= ~matrix[i]
            continue
        rest = np.flatnonzero(alive[i + 1:]) + i + 1
        cand = rest[c[rest] == c[i]]
        if cand.size:
            alive[cand[iou_one_to_many(b[i], b[cand]) > iou_threshold]] = False
    return order[np.asarray(keep, dtype=np.int64)] if keep else np.zeros(0, dtype=np.int64)


def xywh_to_xyxy(xywh: npt.ArrayLike) -> FloatArray:
    """(N, 4) centre-size boxes -> corner boxes."""
    a = np.asarray(xywh, dtype=np.float64).reshape(-1, 4)
    half = a[:, 2:4] * 0.5
    return np.concatenate([a[:, 0:2] - half, a[:, 0:2] + half], axis=1)


@dataclass(frozen=True)
class Decoded:
    """Decoded detections of one image in *letterbox* pixels; ``anchor`` indexes the raw output's anchors."""

    xyxy: FloatArray
    score: FloatArray
    class_id: npt.NDArray[np.int64]
    anchor: npt.NDArray[np.int64]


def decode_yolo(raw: npt.ArrayLike, num_classes: int, class_map: npt.NDArray[np.int64], conf: float,
                iou: float, max_det: int) -> Decoded:
    """Decode one image's raw head output ``(4 + nc + extra, A)``.

    ``class_map`` (nc,) maps model classes to AIC25 ids (-1 = dropped). Keeps anchors whose best class score
    is > ``conf`` and whose best class is mapped, then class-wise NMS on the AIC25 class.
    """
    r = np.asarray(raw, dtype=np.float32)
    cls_scores = r[4:4 + num_classes]
    if cls_scores.shape[1] == 0:
        return Decoded(np.zeros((0, 4)), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64))
    cand = np.flatnonzero(cls_scores.max(axis=0) > conf)        # max along axis 0 is fast; argmax is not
    best = np.argmax(cls_scores[:, cand], axis=0)
    score = cls_scores[best, cand].astype(np.float64)
    aic = class_map[best]
    mapped = aic >= 0
    cand, score, aic = cand[mapped], score[mapped], aic[mapped]
    xyxy = xywh_to_xyxy(r[0:4, cand].T)
    keep = nms(xyxy, score, aic, iou, max_keep=max_det)
    return Decoded(xyxy[keep], score[keep], aic[keep].astype(np.int64), cand[keep].astype(np.int64))


def decode_end2end(rows: npt.ArrayLike, class_map: npt.NDArray[np.int64], conf: float, iou: float,
                   max_det: int) -> Decoded:
    """Decode one image's end-to-end output ``(N, 6)`` rows ``[x1, y1, x2, y2, score, class]`` (letterbox pixels):
    confidence filter, class map (unknown / unmapped classes dropped), then class-wise NMS on the AIC25 class
    (only acts when several model classes map to one AIC25 class)."""
    r = np.asarray(rows, dtype=np.float64).reshape(-1, 6)
    cls = r[:, 5].astype(np.int64)
    known = (cls >= 0) & (cls < len(class_map))
    aic = np.where(known, class_map[np.clip(cls, 0, len(class_map) - 1)], -1)
    cand = np.flatnonzero((r[:, 4] > conf) & (aic >= 0))
    keep = nms(r[cand, :4], r[cand, 4], aic[cand], iou, max_keep=max_det)
    sel = cand[keep]
    return Decoded(r[sel, :4], r[sel, 4], aic[sel].astype(np.int64), sel.astype(np.int64))


# --------------------------------------------------------------------------------------------------------------
# Class map
# --------------------------------------------------------------------------------------------------------------


def _norm_name(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


_AIC_BY_NORM = {_norm_name(n): i for i, n in enumerate(CLASS_NAMES)}


def resolve_class_map(entries: Sequence[str], names: Mapping[int, str] | None, num_classes: int,
                      model_label: str = "model") -> npt.NDArray[np.int64]:
    """Model class index -> AIC25 class id, ``(num_classes,)`` int64 with -1 for dropped classes.

    ``entries`` are ``'MODEL=AIC'`` strings (MODEL a model class index or name, AIC an AIC25 class name or
    id). With no entries, classes are mapped by name: a model class whose name equals an AIC25 class name
    (ignoring case, spaces and underscores) maps to it, and ``person`` maps to Person.
    """
    names = dict(names or {})
    out = np.full(num_classes, -1, dtype=np.int64)
    if not entries:
        if not names:
            raise ConfigError(f"perception.det_class_map: {model_label} has no class names in its metadata; "
                              f"give the map explicitly, e.g. det_class_map = ['0=Person']")
        for idx, name in names.items():
            if 0 <= int(idx) < num_classes:
                out[int(idx)] = _AIC_BY_NORM.get(_norm_name(str(name)), -1)
        return out
    by_name = {_norm_name(str(n)): int(i) for i, n in names.items()}
    for entry in entries:
        if not isinstance(entry, str) or entry.count("=") != 1:
            raise ConfigError(f"perception.det_class_map: entry {entry!r} is not of the form 'MODEL=AIC'")
        src, dst = (p.strip() for p in entry.split("="))
        if src.isdigit():
            midx = int(src)
        elif _norm_name(src) in by_name:
            midx = by_name[_norm_name(src)]
        else:
            raise ConfigError(f"perception.det_class_map: entry {entry!r}: {src!r} is not a class index or a class "
                              f"name of {model_label} (names: {', '.join(map(str, names.values())) or 'none'})")
        if not 0 <= midx < num_classes:
            raise ConfigError(f"perception.det_class_map: entry {entry!r}: model class {midx} out of range "
                              f"(the model has {num_classes} classes)")
        if dst.isdigit() and int(dst) < len(CLASS_NAMES):
            out[midx] = int(dst)
        elif _norm_name(dst) in _AIC_BY_NORM:
            out[midx] = _AIC_BY_NORM[_norm_name(dst)]
        else:
            raise ConfigError(f"perception.det_class_map: entry {entry!r}: {dst!r} is not an AIC25 class "
                              f"(one of {', '.join(CLASS_NAMES)})")
    return out


def model_class_names(model: OnnxModel) -> dict[int, str] | None:
    """The ``names`` metadata of an Ultralytics export as ``{index: name}`` (None when absent)."""
    names = parse_metadata_literal(model.metadata.get("names"))
    if isinstance(names, dict):
        return {int(k): str(v) for k, v in names.items()}
    if isinstance(names, (list, tuple)):
        return {i: str(v) for i, v in enumerate(names)}
    return None


def input_shape(model: OnnxModel, spec_index: int, config: PerceptionConfig) -> tuple[int, int]:
    """The letterbox (H, W): the model's fixed input size, else ``det_input_size`` rounded up to the stride."""
    spec = model.inputs[spec_index]
    h, w = spec.dim(2), spec.dim(3)
    size = -(-config.det_input_size // config.det_stride) * config.det_stride
    return (h or size, w or size)


# --------------------------------------------------------------------------------------------------------------
# The detector
# --------------------------------------------------------------------------------------------------------------


class YoloDetector:
    """:class:`~mtmc3d.perception.protocols.Detector` backed by an Ultralytics YOLO detect ONNX export.

    Args:
        model_path: local ``.onnx`` file.
        config: thresholds, letterbox size and class map (``PerceptionConfig``; defaults if None).
    """

    EXPECTED = "(B, 4 + nc, anchors) with box cx, cy, w, h then nc class scores (Ultralytics YOLO detect export)"

    def __init__(self, model_path: str | os.PathLike[str], config: PerceptionConfig | None = None) -> None:
        self.config = config or PerceptionConfig()
        self.model = OnnxModel(model_path, role="YOLO detector", num_threads=self.config.num_threads)
        spec = self.model.expect_image_input("images(B, 3, H, W) float32 RGB in [0, 1]")
        self.input_name = spec.name
        self.shape = input_shape(self.model, 0, self.config)
        self.batch_dynamic = spec.dim(0) is None
        out = self.model.expect_outputs(1, self.EXPECTED)[0]
        names = model_class_names(self.model)
        if len(out.shape) != 3:
            raise self.model.error(f"expected output {self.EXPECTED}, got {out}")
        channels = out.dim(1)
        # NMS-free one-to-one head (YOLOv10, YOLO26 default, or nms=True exports): (B, max_det, 6) rows
        # [x1, y1, x2, y2, score, class] in letterbox pixels. A one-to-many head has 4 + nc >= 5 channels on
        # axis 1 and thousands of anchors on axis 2, so a last axis of 6 with more rows than that means end-to-end.
        self.end2end = out.dim(2) == 6 and (channels is None or channels > 6)
        if self.end2end:
            if not names and not self.config.det_class_map:
                raise self.model.error("an end-to-end output (B, N, 6) needs class names metadata or an explicit "
                                       "perception.det_class_map")
            indices = [int(e.split("=")[0]) for e in self.config.det_class_map if e.split("=")[0].strip().isdigit()]
            if not names and not indices:
                raise self.model.error("an end-to-end output (B, N, 6) without class names metadata needs "
                                       "perception.det_class_map entries by class index, e.g. '0=Person'")
            self.num_classes = len(names) if names else 1 + max(indices)
        else:
            if channels is not None and channels < 5:
                raise self.model.error(f"expected output {self.EXPECTED}, got {out} (fewer than 5 channels)")
            if names and channels is not None and channels != 4 + len(names):
                raise self.model.error(f"expected output {self.EXPECTED} with nc = {len(names)} classes from the "
                                       f"model's names metadata, i.e. {4 + len(names)} channels, got {out}")
            self.num_classes = len(names) if names else (channels - 4 if channels is not None else None)
            if self.num_classes is None:
                raise self.model.error(f"expected output {self.EXPECTED} with a fixed channel axis or class names "
                                       f"metadata, got {out}")
        self.class_names = names
        self.class_map = resolve_class_map(self.config.det_class_map, names, self.num_classes, self.model.label)

    # ---- protocol ------------------------------------------------------------------------------------------
    def detect(self, frame: int, images: Mapping[str, ImageBGR | None]) -> dict[str, Detections]:
        cams = list(images)
        missing = [c for c in cams if images[c] is None]
        if missing:
            raise self.model.error(f"frame {frame}: no image for camera(s) {', '.join(missing)}")
        dets = self.detect_images([images[c] for c in cams])  # type: ignore[misc]
        return dict(zip(cams, dets, strict=True))

    def detect_images(self, images: Sequence[ImageBGR]) -> list[Detections]:
        """Detect in BGR images; one model call for all of them when the batch axis is dynamic."""
        if not images:
            return []
        boxed = [letterbox(im, self.shape, self.config.det_pad_value) for im in images]
        tensor = to_input_tensor([b[0] for b in boxed])
        raw = self.forward(tensor)
        return [self._postprocess(raw[i], boxed[i][1]) for i in range(len(images))]

    # ---- steps ---------------------------------------------------------------------------------------------
    def forward(self, tensor: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """Run the model on ``(B, 3, H, W)``; returns ``(B, 4 + nc, A)``."""
        if self.batch_dynamic or tensor.shape[0] == 1:
            outs = [self.model.run({self.input_name: tensor})[0]]
        else:
            outs = [self.model.run({self.input_name: tensor[i:i + 1]})[0] for i in range(tensor.shape[0])]
        raw = np.concatenate(outs, axis=0)
        if self.end2end:
            if raw.ndim != 3 or raw.shape[0] != tensor.shape[0] or raw.shape[2] != 6:
                raise self.model.error(f"expected an end-to-end output (B, N, 6) for a batch of {tensor.shape[0]}, "
                                       f"got an array of shape {raw.shape}")
            return raw
        if raw.ndim != 3 or raw.shape[0] != tensor.shape[0] or raw.shape[1] != 4 + self.num_classes:
            raise self.model.error(f"expected output {self.EXPECTED} with nc = {self.num_classes} for a batch of "
                                   f"{tensor.shape[0]}, got an array of shape {raw.shape}")
        return raw

    def _postprocess(self, raw: np.ndarray, lb: Letterbox) -> Detections:
        c = self.config
        if self.end2end:
            d = decode_end2end(raw, self.class_map, c.det_conf, c.det_nms_iou, c.det_max)
        else:
            d = decode_yolo(raw, self.num_classes, self.class_map, c.det_conf, c.det_nms_iou, c.det_max)
        xyxy = lb.to_image_xyxy(d.xyxy)
        return Detections(xyxy=xyxy, score=d.score, class_id=d.class_id,
                          det_index=np.arange(len(d.score), dtype=np.int64))
