"""Box-prompted segmentation with an exported SAM / SAM 2 image-encoder + prompt-decoder ONNX pair.

This is the ``sam`` choice of the :class:`~mtmc3d.perception.protocols.Segmenter` protocol (wrapped for the
lift stage by ``mtmc3d.lift.segment.PerceptionSegmenter``): one encoder run per camera frame (cached for
repeated calls on the same camera and frame), then one decoder run per box prompt, each mask resized back
to the image and thresholded.

Supported exports (see docs/perception.md):

- ``variant = "sam"`` (SAM 1, MobileSAM; segment-anything's ``scripts/export_onnx_model.py`` decoder plus an
  encoder export such as samexporter's): the image is resized so that its longest side is S (the encoder's
  input size, 1024), normalised with SAM's pixel mean/std (0-255 RGB scale) and zero-padded bottom/right
  to S x S; prompt coordinates are scaled by the same factor; low-resolution masks cover the padded square.
  An encoder exported with its pre-processing (samexporter ``--use-preprocess``: input ``(h, w, 3)``) gets
  the resized RGB image as float 0-255 and does normalisation and padding itself.
- ``variant = "sam2"`` (SAM 2 / 2.1; samexporter's ``export_sam2.py`` or equivalent): the image is resized to
  S x S (aspect not kept), scaled to [0, 1] and normalised with ImageNet mean/std; prompt coordinates are
  scaled by ``S / W`` and ``S / H``; masks cover the whole image.

Decoder inputs are fed by name: every input named like an encoder output gets that output (``image_embeddings``
for SAM, ``image_embed`` / ``high_res_feats_0`` / ``high_res_feats_1`` for SAM 2), ``point_coords`` (1, 2, 2)
holds the box corners with ``point_labels`` (2, 3) (SAM's box-corner labels), ``mask_input`` is zero with
``has_mask_input = 0``, and ``orig_im_size`` (SAM 1 only) is (H, W). Masks are taken from ``low_res_masks``
when the decoder has it (the SAM 1 export's full-size ``masks`` output is frozen to the export's aspect
ratio), else from ``masks``; of several candidate masks the one with the highest ``iou_predictions`` wins.

Cost: encoder O(S^2) model time per camera frame; per box one decoder call plus two bilinear resizes
(SAM: 256 -> S -> H x W; SAM 2: 256 -> H x W), O(H W) per box.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import ConfigError
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.perception.onnx_common import OnnxModel
from mtmc3d.perception.protocols import ImageBGR
from mtmc3d.perception.reid import crop_rois

SAM_MEAN = np.array([123.675, 116.28, 103.53], dtype=np.float32)   # RGB, 0-255 scale
SAM_STD = np.array([58.395, 57.12, 57.375], dtype=np.float32)
SAM2_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)      # RGB, 0-1 scale
SAM2_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)
BOX_LABELS = np.array([[2.0, 3.0]], dtype=np.float32)              # top-left, bottom-right corner labels
SAM_INPUT_SIZE = 1024                                              # the longest side SAM / SAM 2 encode
PROMPT_INPUTS = ("point_coords", "point_labels", "mask_input", "has_mask_input", "orig_im_size")


@dataclass(frozen=True)
class SamGeometry:
    """Image <-> model-input square for one image: ``variant``, input size ``size`` (S), image ``(H, W)``
    and, for SAM 1, the resized (unpadded) ``(h, w)`` inside the square."""

    variant: str
    size: int
    image_shape: tuple[int, int]
    resized: tuple[int, int]

    @classmethod
    def make(cls, variant: str, size: int, image_shape: tuple[int, int]) -> SamGeometry:
        h, w = int(image_shape[0]), int(image_shape[1])
        if variant == "sam":
            scale = size / max(h, w)
            resized = (max(1, int(h * scale + 0.5)), max(1, int(w * scale + 0.5)))
        else:
            resized = (size, size)
        return cls(variant, int(size), (h, w), resized)

    def preprocess(self, image: ImageBGR, hwc: bool = False) -> npt.NDArray[np.float32]:
        """BGR uint8 (H, W, 3) -> encoder input (1, 3, S, S) float32; with ``hwc`` (an SAM 1 encoder exported
        with its pre-processing, samexporter ``--use-preprocess``) the resized RGB image (h, w, 3) in 0-255."""
        rgb = image[..., ::-1]
        rh, rw = self.resized
        x = cv2.resize(np.ascontiguousarray(rgb), (rw, rh), interpolation=cv2.INTER_LINEAR).astype(np.float32)
        if hwc:
            return x
        if self.variant == "sam":
            x = (x - SAM_MEAN) / SAM_STD
            x = np.pad(x, ((0, self.size - rh), (0, self.size - rw), (0, 0)))
        else:
            x = (x * np.float32(1.0 / 255.0) - SAM2_MEAN) / SAM2_STD
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)

    def to_input_points(self, xy: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """(..., 2) image pixels -> model-input pixels."""
        h, w = self.image_shape
        rh, rw = self.resized
        p = np.asarray(xy, dtype=np.float64)
        return (p * np.array([rw / w, rh / h])).astype(np.float32)

    def logits_to_image(self, logits: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """(m, m) mask logits covering the model-input square (or already (H, W)) -> (H, W) float32 logits."""
        m = np.asarray(logits, dtype=np.float32)
        h, w = self.image_shape
        if m.shape == (h, w):
            return m
        if self.variant == "sam":
            rh, rw = self.resized
            if m.shape != (self.size, self.size):
                m = cv2.resize(m, (self.size, self.size), interpolation=cv2.INTER_LINEAR)
            m = np.ascontiguousarray(m[:rh, :rw])
        return cv2.resize(m, (w, h), interpolation=cv2.INTER_LINEAR)


class SamSegmenter:
    """:class:`~mtmc3d.perception.protocols.Segmenter` from a SAM / SAM 2 encoder + decoder ONNX pair.

    Args:
        encoder_path, decoder_path: local ``.onnx`` files.
        config: ``sam_variant``, ``sam_mask_threshold``, ``sam_clip_to_box`` (defaults if None).
    """

    def __init__(self, encoder_path: str | os.PathLike[str], decoder_path: str | os.PathLike[str],
                 config: PerceptionConfig | None = None) -> None:
        self.config = config or PerceptionConfig()
        self.variant = self.config.sam_variant
        name = "SAM 2" if self.variant == "sam2" else "SAM"
        threads = self.config.num_threads
        self.encoder = OnnxModel(encoder_path, role=f"{name} image encoder", num_threads=threads)
        self.decoder = OnnxModel(decoder_path, role=f"{name} prompt decoder", num_threads=threads)
        ins = self.encoder.inputs
        self.hwc_input = (self.variant == "sam" and len(ins) == 1 and len(ins[0].shape) == 3
                          and ins[0].dim(2) in (3, None))
        if self.hwc_input:  # pre-processing inside the model: it takes the resized (h, w, 3) RGB image
            spec = ins[0]
            self.size = SAM_INPUT_SIZE
        else:
            spec = self.encoder.expect_image_input("(1, 3, S, S) float32 normalised image, or for SAM 1 an "
                                                   "(h, w, 3) image with built-in pre-processing")
            if spec.dim(2) is not None and spec.dim(2) != spec.dim(3):
                raise self.encoder.error(f"expected a square input (1, 3, S, S), got {spec}")
            self.size = spec.dim(2) or SAM_INPUT_SIZE
        self.encoder_input = spec.name
        self._wire_decoder()
        self._cache: tuple[tuple[str, int], SamGeometry, dict[str, np.ndarray]] | None = None
        self.encoder_runs = 0
        self.decoder_runs = 0

    @classmethod
    def from_config(cls, config: PerceptionConfig) -> SamSegmenter:
        """The segmenter of ``perception.sam_encoder`` / ``perception.sam_decoder`` (both required)."""
        missing = [k for k in ("sam_encoder", "sam_decoder") if not getattr(config, k)]
        if missing:
            raise ConfigError(f"config perception.{missing[0]}: lift.segmenter = 'sam' needs local SAM encoder "
                              "and decoder ONNX files (nothing is downloaded); use lift.segmenter = 'depth' "
                              "without a model")
        return cls(config.sam_encoder, config.sam_decoder, config)

    def _wire_decoder(self) -> None:
        dec, enc_out = self.decoder, [o.name for o in self.encoder.outputs]
        dec.require_inputs(("point_coords", "point_labels"), "a SAM prompt decoder takes the box as 2 points")
        features = [i.name for i in dec.inputs if i.name not in PROMPT_INPUTS]
        self.feature_map: dict[str, str] = {}
        for f in features:
            if f in enc_out:
                self.feature_map[f] = f
            elif len(features) == 1 and len(enc_out) == 1:
                self.feature_map[f] = enc_out[0]
            else:
                raise dec.error(f"decoder input {f!r} is neither an encoder output ({', '.join(enc_out)}) nor a "
                                f"prompt input ({', '.join(PROMPT_INPUTS)}); encoder and decoder do not match")
        names = [o.name for o in dec.outputs]
        if "low_res_masks" in names:
            self.mask_output = "low_res_masks"
        elif "masks" in names:
            self.mask_output = "masks"
        else:
            raise dec.error("expected an output 'masks' or 'low_res_masks' (N, C, h, w) of mask logits")
        self.iou_output = "iou_predictions" if "iou_predictions" in names else None
        mi = dec.input_named("mask_input")
        low = self.size // 4
        self.mask_input_shape = (1, 1, (mi.dim(2) or low) if mi else low, (mi.dim(3) or low) if mi else low)

    # ---- steps ---------------------------------------------------------------------------------------------
    def encode(self, camera: str, frame: int, image: ImageBGR) -> tuple[SamGeometry, dict[str, np.ndarray]]:
        """Encoder outputs for a camera frame (computed once per (camera, frame))."""
        key = (camera, int(frame))
        if self._cache is not None and self._cache[0] == key and self._cache[1].image_shape == image.shape[:2]:
            return self._cache[1], self._cache[2]
        geom = SamGeometry.make(self.variant, self.size, image.shape[:2])
        outs = self.encoder.run({self.encoder_input: geom.preprocess(image, hwc=self.hwc_input)})
        self.encoder_runs += 1
        feats = {o.name: v for o, v in zip(self.encoder.outputs, outs, strict=True)}
        self._cache = (key, geom, feats)
        return geom, feats

    def decode_box(self, geom: SamGeometry, feats: dict[str, np.ndarray],
                   box: npt.NDArray[np.float64]) -> npt.NDArray[np.float32]:
        """(H, W) float32 mask logits of one xyxy box prompt."""
        feeds: dict[str, np.ndarray] = {d: feats[e] for d, e in self.feature_map.items()}
        feeds["point_coords"] = geom.to_input_points(np.asarray(box, dtype=np.float64).reshape(1, 2, 2))
        feeds["point_labels"] = BOX_LABELS
        if self.decoder.input_named("mask_input") is not None:
            feeds["mask_input"] = np.zeros(self.mask_input_shape, dtype=np.float32)
        if self.decoder.input_named("has_mask_input") is not None:
            feeds["has_mask_input"] = np.zeros(1, dtype=np.float32)
        if self.decoder.input_named("orig_im_size") is not None:
            feeds["orig_im_size"] = np.asarray(geom.image_shape, dtype=np.float32)
        wanted = [self.mask_output] + ([self.iou_output] if self.iou_output else [])
        outs = self.decoder.run(feeds, wanted)
        self.decoder_runs += 1
        masks = np.asarray(outs[0])
        if masks.ndim != 4 or masks.shape[0] != 1:
            raise self.decoder.error(f"expected output {self.mask_output!r} of shape (1, C, h, w), got an array of "
                                     f"shape {masks.shape}")
        best = 0
        if self.iou_output is not None and masks.shape[1] > 1:
            best = int(np.argmax(np.asarray(outs[1]).reshape(-1)[:masks.shape[1]]))
        return geom.logits_to_image(masks[0, best])

    # ---- protocol ------------------------------------------------------------------------------------------
    def segment(self, camera: str, frame: int, image: ImageBGR | None,
                boxes: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
        """(N, H, W) bool masks of the xyxy ``boxes`` (N, 4) in the BGR ``image``."""
        if image is None:
            raise self.encoder.error(f"camera {camera}: frame {frame}: SAM needs the video frame")
        b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
        h, w = image.shape[:2]
        out = np.zeros((b.shape[0], h, w), dtype=bool)
        if b.shape[0] == 0:
            return out
        geom, feats = self.encode(camera, frame, image)
        rois = crop_rois(b, w, h)
        thr = self.config.sam_mask_threshold
        for k in range(b.shape[0]):
            x0, y0, x1, y1 = (int(v) for v in rois[k])
            if x1 <= x0 or y1 <= y0:
                continue
            mask = self.decode_box(geom, feats, b[k]) > thr
            if self.config.sam_clip_to_box:
                out[k, y0:y1, x0:x1] = mask[y0:y1, x0:x1]
            else:
                out[k] = mask
        return out
