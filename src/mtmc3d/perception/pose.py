"""ONNX pose estimator for the Ultralytics YOLO-pose export, giving foot points in the CrowdPose-14 layout.

Model format (``yolo export model=yolo11n-pose.pt format=onnx``): input ``(B, 3, H, W)`` float32 RGB in
[0, 1], letterboxed; output ``(B, 4 + nc + K * d, A)``: per anchor ``cx, cy, w, h`` (letterbox pixels), ``nc``
class scores (1 for person models), then ``K`` keypoints of ``d`` values (``x, y`` in letterbox pixels and,
when ``d = 3``, an already sigmoid-activated visibility). ``K, d`` come from the ``kpt_shape`` metadata
(default COCO-17, ``[17, 3]``). End-to-end (NMS-free, YOLO26) pose exports, ``(B, N, 6 + K * d)`` rows
``x1, y1, x2, y2, score, class, keypoints``, are decoded too.

The estimator runs the model once on the whole frame (same letterbox / NMS as :mod:`mtmc3d.perception.yolo`),
then gives each requested box of a pedestrian class (Person and the two humanoids) the keypoints of the
pose detection it overlaps best (Hungarian on IoU, at least ``pose_match_iou``); other boxes get confidence
0. COCO-17 keypoints are mapped to the CrowdPose-14 layout the package uses: the 12 limb joints map one to
one, ``neck`` is the shoulder midpoint (confidence = the weaker shoulder's) and ``head`` is the nose (COCO has
no head-top point). A model that already outputs 14 keypoints is taken as CrowdPose order.

Cost: as the YOLO detector for one image, plus an (N x M) IoU and a Hungarian assignment.
"""

from __future__ import annotations

import os

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from mtmc3d.core.types import Detections, is_pedestrian
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.perception.onnx_common import OnnxModel, parse_metadata_literal
from mtmc3d.perception.protocols import NUM_KEYPOINTS, ImageBGR
from mtmc3d.perception.yolo import Letterbox, decode_yolo, input_shape, letterbox, nms, to_input_tensor

#: CrowdPose-14 index -> COCO-17 index for the 12 limb joints (shoulders .. ankles).
COCO_LIMBS = np.arange(5, 17)
COCO_NOSE, COCO_LSHOULDER, COCO_RSHOULDER = 0, 5, 6


def coco17_to_crowdpose14(kpts: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """(N, 17, 3) COCO keypoints -> (N, 14, 3) CrowdPose layout (see module docstring)."""
    k = np.asarray(kpts, dtype=np.float32).reshape(-1, 17, 3)
    out = np.zeros((k.shape[0], NUM_KEYPOINTS, 3), dtype=np.float32)
    out[:, :12] = k[:, COCO_LIMBS]
    out[:, 12] = k[:, COCO_NOSE]
    ls, rs = k[:, COCO_LSHOULDER], k[:, COCO_RSHOULDER]
    out[:, 13, :2] = 0.5 * (ls[:, :2] + rs[:, :2])
    out[:, 13, 2] = np.minimum(ls[:, 2], rs[:, 2])
    return out


def pairwise_iou(a: npt.ArrayLike, b: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(N, M) IoU of xyxy boxes (N, 4) and (M, 4)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = iw * ih
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def pose_targets(model: OnnxModel, camera: str, frame: int, image: ImageBGR | None, dets: Detections
                 ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.intp]]:
    """The zero (N, 14, 3) keypoints of ``dets`` and the rows a pose model fills (pedestrian classes); a
    missing video frame is the model's error naming camera and frame."""
    if image is None:
        raise model.error(f"camera {camera}: frame {frame}: a pose model needs the video frame")
    out = np.zeros((len(dets), NUM_KEYPOINTS, 3), dtype=np.float32)
    ped = np.flatnonzero(is_pedestrian(dets.class_id)) if len(dets) else np.zeros(0, np.intp)
    return out, ped


class YoloPoseEstimator:
    """:class:`~mtmc3d.perception.protocols.PoseEstimator` backed by a YOLO-pose ONNX export."""

    EXPECTED = "(B, 4 + nc + K * d, anchors): box cx, cy, w, h, nc class scores, K keypoints x, y[, conf]"

    def __init__(self, model_path: str | os.PathLike[str], config: PerceptionConfig | None = None) -> None:
        self.config = config or PerceptionConfig()
        self.model = OnnxModel(model_path, role="YOLO-pose", num_threads=self.config.num_threads)
        spec = self.model.expect_image_input("images(B, 3, H, W) float32 RGB in [0, 1]")
        self.input_name = spec.name
        self.shape = input_shape(self.model, 0, self.config)
        out = self.model.expect_outputs(1, self.EXPECTED)[0]
        kpt_shape = parse_metadata_literal(self.model.metadata.get("kpt_shape")) or [17, 3]
        try:
            self.num_kpts, self.kpt_dims = int(kpt_shape[0]), int(kpt_shape[1])
        except (TypeError, ValueError, IndexError):
            raise self.model.error(f"metadata kpt_shape {kpt_shape!r} is not [K, d]") from None
        if self.kpt_dims not in (2, 3) or self.num_kpts not in (17, NUM_KEYPOINTS):
            raise self.model.error(f"expected COCO-17 or CrowdPose-14 keypoints with 2 or 3 values each "
                                   f"(metadata kpt_shape), got {kpt_shape!r}")
        channels = out.dim(1)
        per_kpt = self.num_kpts * self.kpt_dims
        # end-to-end (NMS-free) pose export: (B, N, 6 + K * d) rows x1, y1, x2, y2, score, class, keypoints
        self.end2end = len(out.shape) == 3 and out.dim(2) == 6 + per_kpt and (channels is None
                                                                               or channels > out.dim(2))
        if self.end2end:
            self.num_classes = 1
            return
        if len(out.shape) != 3 or channels is None or channels - 4 - per_kpt < 1:
            raise self.model.error(f"expected output {self.EXPECTED} with K = {self.num_kpts}, d = "
                                   f"{self.kpt_dims} (at least {5 + self.num_kpts * self.kpt_dims} channels), "
                                   f"got {out}")
        self.num_classes = channels - 4 - self.num_kpts * self.kpt_dims

    def detect_poses(self, image: ImageBGR) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64],
                                                     npt.NDArray[np.float32]]:
        """Person boxes (M, 4) xyxy, scores (M,) and keypoints (M, 14, 3) in image pixels."""
        padded, lb = letterbox(image, self.shape, self.config.det_pad_value)
        raw = np.asarray(self.model.run({self.input_name: to_input_tensor([padded])})[0])
        c = self.config
        if self.end2end:
            if raw.ndim != 3 or raw.shape[2] != 6 + self.num_kpts * self.kpt_dims:
                raise self.model.error(f"expected an end-to-end output (B, N, {6 + self.num_kpts * self.kpt_dims}), "
                                       f"got an array of shape {raw.shape}")
            rows = raw[0].astype(np.float64)
            cand = np.flatnonzero(rows[:, 4] > c.pose_conf)
            sel = cand[nms(rows[cand, :4], rows[cand, 4], None, c.pose_nms_iou, max_keep=c.det_max)]
            return self._finish(lb, rows[sel, :4], rows[sel, 4], rows[sel, 6:].astype(np.float32))
        if raw.ndim != 3 or raw.shape[1] != 4 + self.num_classes + self.num_kpts * self.kpt_dims:
            raise self.model.error(f"expected output {self.EXPECTED}, got an array of shape {raw.shape}")
        raw = raw[0]
        all_person = np.zeros(self.num_classes, dtype=np.int64)  # every class of a pose model is a person
        d = decode_yolo(raw, self.num_classes, all_person, c.pose_conf, c.pose_nms_iou, c.det_max)
        return self._finish(lb, d.xyxy, d.score, raw[4 + self.num_classes:, d.anchor].T)

    def _finish(self, lb: Letterbox, xyxy: npt.NDArray[np.float64], score: npt.NDArray[np.float64],
                kflat: np.ndarray) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64],
                                            npt.NDArray[np.float32]]:
        """Letterbox -> image pixels, keypoints (M, K * d) -> (M, 14, 3) CrowdPose."""
        k = np.asarray(kflat, dtype=np.float32).reshape(-1, self.num_kpts, self.kpt_dims)
        kp = np.ones((k.shape[0], self.num_kpts, 3), dtype=np.float32)
        kp[..., :self.kpt_dims] = k
        kp[..., :2] = lb.to_image_points(kp[..., :2])
        if self.num_kpts == 17:
            kp = coco17_to_crowdpose14(kp)
        return lb.to_image_xyxy(xyxy), np.asarray(score, dtype=np.float64), kp

    def estimate(self, camera: str, frame: int, image: ImageBGR | None,
                 dets: Detections) -> npt.NDArray[np.float32]:
        """(N, 14, 3) keypoints for the boxes of ``dets`` (confidence 0 where no pose detection matched)."""
        out, ped = pose_targets(self.model, camera, frame, image, dets)
        if ped.size == 0:
            return out
        boxes, _, kp = self.detect_poses(image)
        if len(boxes) == 0:
            return out
        iou = pairwise_iou(dets.xyxy[ped], boxes)
        rows, cols = linear_sum_assignment(-iou)
        ok = iou[rows, cols] >= self.config.pose_match_iou
        out[ped[rows[ok]]] = kp[cols[ok]]
        return out
