"""ONNX pose estimator for RTMPose exports (mmpose / rtmlib, SimCC heads), top-down on the given boxes.

Model format (``rtmpose-*.onnx`` as mmdeploy or rtmlib export it): one input ``(B, 3, H, W)`` float32 (the
paper's RTMPose-m: 256 x 192), normalised RGB ``(pixel - mean) / std`` with ImageNet statistics in 0..255
units; two outputs ``simcc_x (B, K, W * s)`` and ``simcc_y (B, K, H * s)``: per keypoint a 1-D
classification over sub-pixel bins of the input, ``s`` the split ratio (2.0 in every released model; read
off the output shape here). Output names are matched by name when present, else taken in order x, y.

Per frame, for each box of a pedestrian class (Person and the two humanoids): the box centre and size,
enlarged by ``padding`` (1.25, mmpose's ``bbox_padding``) and widened or heightened to the input's aspect
ratio, are warped to the input by an affine map (scale + translation, ``cv2.warpAffine`` bilinear); one run
over all crops (in chunks of a fixed batch axis). Decoding as mmpose's ``get_simcc_maximum``: the arg-max bin
of each axis / ``s`` is the input-pixel location, the confidence the smaller of the two maxima (clipped to
[0, 1]); locations go back to image pixels through the inverse affine map. COCO-17 (and the whole-body /
Halpe exports whose first 17 keypoints are COCO's) become the CrowdPose-14 layout the package uses
(:func:`~mtmc3d.perception.pose.coco17_to_crowdpose14`); a 14-keypoint model is taken as CrowdPose order.
Other boxes get confidence 0.

Cost: per box one affine warp of the input size (H x W x 3) and the model; decoding O(B x K x (W + H) x s).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import ConfigError
from mtmc3d.core.types import Detections
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.perception.onnx_common import OnnxModel
from mtmc3d.perception.pose import coco17_to_crowdpose14, pose_targets
from mtmc3d.perception.protocols import NUM_KEYPOINTS, ImageBGR


@dataclass(frozen=True)
class RTMPoseCard:
    """How crops are fed to an RTMPose model (mmpose's defaults for every released RTMPose)."""

    mean: tuple[float, float, float] = (123.675, 116.28, 103.53)  # RGB, 0..255 units
    std: tuple[float, float, float] = (58.395, 57.12, 57.375)
    rgb: bool = True  # mmpose's data preprocessor converts BGR -> RGB
    padding: float = 1.25  # box enlargement before the crop
    input_size: tuple[int, int] = (256, 192)  # (H, W) when the model's input is dynamic

    def __post_init__(self) -> None:
        if len(self.mean) != 3 or len(self.std) != 3 or any(s <= 0 for s in self.std):
            raise ConfigError(f"RTMPose card: mean / std need 3 values, std > 0 (got {self.mean!r}, {self.std!r})")
        if self.padding <= 0:
            raise ConfigError(f"RTMPose card: padding must be > 0, got {self.padding}")


def box_centre_scale(xyxy: npt.ArrayLike, aspect: float, padding: float) -> tuple[npt.NDArray[np.float64],
                                                                                   npt.NDArray[np.float64]]:
    """``(centre (N, 2), scale (N, 2) = crop w, h)``: the padded box widened or heightened to ``aspect`` = w / h."""
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    centre = 0.5 * (b[:, :2] + b[:, 2:])
    wh = np.maximum(b[:, 2:] - b[:, :2], 1.0) * padding
    w = np.maximum(wh[:, 0], wh[:, 1] * aspect)
    return centre, np.stack([w, w / aspect], axis=1)


def crop_matrices(centre: npt.NDArray[np.float64], scale: npt.NDArray[np.float64],
                  size: tuple[int, int]) -> npt.NDArray[np.float64]:
    """(N, 2, 3) affine maps image -> input (``size`` = H, W): the crop's centre to the input's centre, its
    scale to the input size (mmpose's ``get_warp_matrix`` without rotation)."""
    h, w = size
    sx, sy = w / scale[:, 0], h / scale[:, 1]
    m = np.zeros((len(centre), 2, 3))
    m[:, 0, 0], m[:, 1, 1] = sx, sy
    m[:, 0, 2] = 0.5 * w - centre[:, 0] * sx
    m[:, 1, 2] = 0.5 * h - centre[:, 1] * sy
    return m


def decode_simcc(simcc_x: np.ndarray, simcc_y: np.ndarray, split: float) -> tuple[npt.NDArray[np.float64],
                                                                                   npt.NDArray[np.float64]]:
    """``(locations (B, K, 2) in input pixels, confidence (B, K))`` from SimCC logits (mmpose's maximum)."""
    x = np.asarray(simcc_x, dtype=np.float32)
    y = np.asarray(simcc_y, dtype=np.float32)
    ix, iy = x.argmax(axis=2), y.argmax(axis=2)
    conf = np.minimum(np.take_along_axis(x, ix[..., None], 2)[..., 0], np.take_along_axis(y, iy[..., None], 2)[..., 0])
    return np.stack([ix, iy], axis=2) / split, conf.astype(np.float64)


class RTMPoseEstimator:
    """:class:`~mtmc3d.perception.protocols.PoseEstimator` backed by an RTMPose ONNX export (module docstring)."""

    EXPECTED = "simcc_x (B, K, W * s) and simcc_y (B, K, H * s)"

    def __init__(self, model_path: str | os.PathLike[str], config: PerceptionConfig | None = None,
                 card: RTMPoseCard | None = None) -> None:
        self.config = config or PerceptionConfig()
        self.card = card or RTMPoseCard()
        self.model = OnnxModel(model_path, role="RTMPose", num_threads=self.config.num_threads)
        spec = self.model.expect_image_input("input(B, 3, H, W) float32 normalised RGB crops")
        self.input_name = spec.name
        self.size = (spec.dim(2) or self.card.input_size[0], spec.dim(3) or self.card.input_size[1])
        self.batch = spec.dim(0)  # None = dynamic: all crops in one run
        outs = self.model.expect_outputs(2, self.EXPECTED)
        ox = self.model.output_named("simcc_x") or outs[0]
        oy = self.model.output_named("simcc_y") or outs[1]
        self.output_names = [ox.name, oy.name]
        if len(ox.shape) != 3 or len(oy.shape) != 3:
            raise self.model.error(f"expected outputs {self.EXPECTED}, got {ox} and {oy}")
        self.num_kpts = ox.dim(1) or oy.dim(1)
        bins = ox.dim(2)
        self.split = bins / self.size[1] if bins else None  # else read off the first output
        if self.num_kpts is not None and self.num_kpts != NUM_KEYPOINTS and self.num_kpts < 17:
            raise self.model.error(f"{self.num_kpts} keypoints: expected COCO-17 (or a superset) or CrowdPose-14")

    def _crops(self, image: ImageBGR, xyxy: npt.NDArray[np.float64]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        import cv2

        h, w = self.size
        centre, scale = box_centre_scale(xyxy, w / h, self.card.padding)
        mats = crop_matrices(centre, scale, self.size)
        src = image[..., ::-1] if self.card.rgb else image
        src = np.ascontiguousarray(src)
        crops = np.stack([cv2.warpAffine(src, m, (w, h), flags=cv2.INTER_LINEAR) for m in mats])
        x = (crops.astype(np.float32) - np.float32(self.card.mean)) / np.float32(self.card.std)
        return np.ascontiguousarray(x.transpose(0, 3, 1, 2)), centre, scale

    def keypoints(self, image: ImageBGR, xyxy: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """(N, 14, 3) CrowdPose keypoints ``(x, y, confidence)`` in image pixels for the boxes ``xyxy``."""
        b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
        if len(b) == 0:
            return np.zeros((0, NUM_KEYPOINTS, 3), dtype=np.float32)
        tensor, centre, scale = self._crops(image, b)
        step = self.batch or len(b)
        xs, ys = [], []
        for a in range(0, len(b), step):
            chunk = tensor[a:a + step]
            n = len(chunk)
            if self.batch is not None and n < self.batch:  # a fixed batch axis: pad the last chunk
                chunk = np.concatenate([chunk, np.zeros((self.batch - n, *chunk.shape[1:]), np.float32)])
            sx, sy = self.model.run({self.input_name: chunk}, self.output_names)
            xs.append(np.asarray(sx)[:n])
            ys.append(np.asarray(sy)[:n])
        sx, sy = np.concatenate(xs), np.concatenate(ys)
        if sx.ndim != 3 or sy.shape[:2] != sx.shape[:2]:
            raise self.model.error(f"expected outputs {self.EXPECTED}, got arrays of shapes {sx.shape}, {sy.shape}")
        split = self.split or sx.shape[2] / self.size[1]
        loc, conf = decode_simcc(sx, sy, split)
        h, w = self.size
        img_xy = loc / np.array([w, h]) * scale[:, None, :] + centre[:, None, :] - 0.5 * scale[:, None, :]
        k = np.concatenate([img_xy, np.clip(conf, 0.0, 1.0)[..., None]], axis=2).astype(np.float32)
        if k.shape[1] == NUM_KEYPOINTS:
            return k
        if k.shape[1] < 17:
            raise self.model.error(f"{k.shape[1]} keypoints: expected COCO-17 (or a superset) or CrowdPose-14")
        return coco17_to_crowdpose14(k[:, :17])

    def estimate(self, camera: str, frame: int, image: ImageBGR | None,
                 dets: Detections) -> npt.NDArray[np.float32]:
        """(N, 14, 3) keypoints for the boxes of ``dets`` (confidence 0 for non-pedestrian classes)."""
        out, ped = pose_targets(self.model, camera, frame, image, dets)
        if ped.size:
            out[ped] = self.keypoints(image, dets.xyxy[ped])
        return out
