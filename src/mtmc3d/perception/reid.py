"""ONNX ReID embedder: image crops of the boxes -> L2-normalised appearance vectors.

Model format: one input ``(B, 3, H, W)`` float32 (a normalised crop per batch row), one output ``(B, D)``
(``(B, D, 1, 1)`` is accepted and flattened). The crop geometry and normalisation are not stored in ONNX
files, so they come from a small model card (:class:`ReIDCard`, built from ``PerceptionConfig.reid_*``):
input size, per-channel mean and std applied to pixels scaled to [0, 1], and RGB or BGR order. Defaults are
the torchreid / FastReID convention (256 x 128, ImageNet mean/std, RGB); CLIP-ReID uses mean = std = 0.5.

Cost: one ``cv2.resize`` per crop (O(h w) each) and one model call per ``reid_batch`` crops (a fixed-batch
model is called per its batch size, the last call zero-padded).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import ConfigError
from mtmc3d.core.types import Detections
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.perception.onnx_common import OnnxModel
from mtmc3d.perception.protocols import ImageBGR, l2_normalise


@dataclass(frozen=True)
class ReIDCard:
    """How crops are fed to a ReID model: ``x = (pixel / 255 - mean) / std`` per channel, ``height x width``."""

    height: int = 256
    width: int = 128
    mean: tuple[float, float, float] = (0.485, 0.456, 0.406)
    std: tuple[float, float, float] = (0.229, 0.224, 0.225)
    rgb: bool = True

    def __post_init__(self) -> None:
        if len(self.mean) != 3 or len(self.std) != 3:
            raise ConfigError(f"perception.reid_mean / reid_std: expected 3 values each, got {self.mean!r}, "
                              f"{self.std!r}")
        if any(s <= 0 for s in self.std):
            raise ConfigError(f"perception.reid_std: values must be > 0, got {self.std!r}")

    @classmethod
    def from_config(cls, config: PerceptionConfig) -> ReIDCard:
        return cls(height=config.reid_height, width=config.reid_width, mean=tuple(config.reid_mean),
                   std=tuple(config.reid_std), rgb=config.reid_rgb)


def crop_rois(xyxy: npt.ArrayLike, width: int, height: int) -> npt.NDArray[np.int64]:
    """(N, 4) float boxes -> integer crops ``(x0, y0, x1, y1)`` (exclusive ends) covering the box, clipped
    to the image; empty crops (box outside the image) have ``x1 <= x0`` or ``y1 <= y0``."""
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    b = np.where(np.isfinite(b), b, 0.0)
    lo = np.floor(b[:, :2])
    hi = np.ceil(b[:, 2:])
    roi = np.concatenate([lo, hi], axis=1)
    roi[:, 0::2] = np.clip(roi[:, 0::2], 0, width)
    roi[:, 1::2] = np.clip(roi[:, 1::2], 0, height)
    return roi.astype(np.int64)


def crop_batch(image: ImageBGR, xyxy: npt.ArrayLike, card: ReIDCard) -> tuple[npt.NDArray[np.float32],
                                                                            npt.NDArray[np.bool_]]:
    """Normalised model input ``(N, 3, card.height, card.width)`` of the boxes' crops, and ``(N,)`` validity
    (False for boxes with an empty crop, whose input rows are zero)."""
    h, w = image.shape[:2]
    roi = crop_rois(xyxy, w, h)
    n = roi.shape[0]
    valid = (roi[:, 2] > roi[:, 0]) & (roi[:, 3] > roi[:, 1])
    crops = np.zeros((n, card.height, card.width, 3), dtype=np.uint8)
    for k in np.flatnonzero(valid):
        x0, y0, x1, y1 = roi[k]
        crops[k] = cv2.resize(image[y0:y1, x0:x1], (card.width, card.height), interpolation=cv2.INTER_LINEAR)
    x = np.empty((n, 3, card.height, card.width), dtype=np.float32)
    for c in range(3):  # model channel c <- BGR plane 2 - c (RGB model) or c (BGR model); one fused pass each
        plane = x[:, c]
        np.multiply(crops[..., 2 - c if card.rgb else c], np.float32(1.0 / (255.0 * card.std[c])), out=plane,
                    casting="unsafe")
        plane += np.float32(-card.mean[c] / card.std[c])
    x[~valid] = 0.0
    return x, valid


class OnnxEmbedder:
    """:class:`~mtmc3d.perception.protocols.Embedder` backed by a ReID ONNX model.

    Args:
        model_path: local ``.onnx`` file.
        config: the model card (``reid_*`` fields) and batch size; defaults if None.
    """

    def __init__(self, model_path: str | os.PathLike[str], config: PerceptionConfig | None = None) -> None:
        self.config = config or PerceptionConfig()
        self.card = ReIDCard.from_config(self.config)
        self.model = OnnxModel(model_path, role="ReID", num_threads=self.config.num_threads)
        spec = self.model.expect_image_input("(B, 3, H, W) float32 normalised crops")
        self.input_name = spec.name
        fixed_h, fixed_w = spec.dim(2), spec.dim(3)
        if (fixed_h is not None and fixed_h != self.card.height) or (fixed_w is not None
                                                                      and fixed_w != self.card.width):
            raise self.model.error(f"input {spec} does not match the model card's crop size "
                                   f"{self.card.height} x {self.card.width} (set perception.reid_height / "
                                   f"reid_width to the model's input size)")
        self.batch = spec.dim(0) or self.config.reid_batch
        self.fixed_batch = spec.dim(0) is not None
        out = self.model.expect_outputs(1, "(B, D) embeddings")[0]
        if len(out.shape) not in (2, 4) or (len(out.shape) == 4 and (out.dim(2), out.dim(3)) != (1, 1)):
            raise self.model.error(f"expected output (B, D) embeddings, got {out}")
        self._dim = out.dim(1)

    @property
    def dim(self) -> int:
        """Embedding dimension D (known after the first call when the model's output axis is dynamic)."""
        return int(self._dim or 0)

    def embed(self, camera: str, frame: int, image: ImageBGR | None, dets: Detections,
              masks: npt.NDArray[np.bool_] | None = None) -> npt.NDArray[np.float32]:
        """(N, D) L2-normalised embeddings of the boxes of ``dets`` (``masks`` is ignored by ReID models;
        rows of boxes entirely outside the image are zero)."""
        if image is None:
            raise self.model.error(f"camera {camera}: frame {frame}: a ReID model needs the video frame")
        return self.embed_boxes(image, dets.xyxy)

    def embed_boxes(self, image: ImageBGR, xyxy: npt.ArrayLike) -> npt.NDArray[np.float32]:
        x, valid = crop_batch(image, xyxy, self.card)
        n = x.shape[0]
        if n == 0:
            return np.zeros((0, self.dim), dtype=np.float32)
        outs = []
        for s in range(0, n, self.batch):
            chunk = x[s:s + self.batch]
            m = chunk.shape[0]
            if self.fixed_batch and m < self.batch:
                chunk = np.concatenate([chunk, np.zeros((self.batch - m, *chunk.shape[1:]), np.float32)])
            y = np.asarray(self.model.run({self.input_name: chunk})[0], dtype=np.float32)
            if y.ndim == 4 and y.shape[2:] == (1, 1):
                y = y[:, :, 0, 0]
            if y.ndim != 2 or y.shape[0] != chunk.shape[0]:
                raise self.model.error(f"expected output (B, D) for a batch of {chunk.shape[0]}, got an array of "
                                       f"shape {y.shape}")
            outs.append(y[:m])
        emb = np.concatenate(outs, axis=0)
        self._dim = emb.shape[1]
        emb[~valid] = 0.0
        return l2_normalise(emb)
