"""Classic appearance descriptor: HSV colour histograms over horizontal body stripes (no learned model).

For each box the crop is resized to ``classic_crop_height x classic_crop_width`` and cut into
``classic_stripes`` horizontal stripes (head to feet). Per stripe two histograms are accumulated:

- a joint hue x saturation histogram in which the lowest saturation bin is one hue-independent
  "achromatic" bin (the hue of grey, black and white pixels is noise), i.e. ``hue_bins * (sat_bins - 1) + 1``
  bins; hue bins are centred on ``k * 180 / hue_bins`` (OpenCV hue units) and wrap around, so that reds on
  both sides of hue 0 fall into one bin;
- a value (brightness) histogram of ``val_bins`` bins, which tells black from grey from white.

Pixels are weighted: by the object's mask when one is given (robust to partial occlusion: occluders and
background do not vote), else by a Gaussian across the box width (``classic_centre_sigma``) that damps the
background at the box sides. Each of the two histograms of a stripe is normalised to sum 1 (stripes with
less than ``classic_min_weight`` pixel weight stay zero), square-rooted (Hellinger mapping, so that the
cosine of two descriptors is the Bhattacharyya coefficient summed over stripes) and the whole vector is
L2-normalised.

Dimension: ``stripes * (hue_bins * (sat_bins - 1) + 1 + val_bins)`` (defaults: 6 * 57 = 342). The default bin
counts were chosen on a simulated scene (seed 3) and evaluated on another (docs/benchmarks/perception.md).

Crops and masks are resampled with nearest-neighbour interpolation, so every sampled pixel is a real
image pixel with an exact mask value (area averaging would blend the object's colours with the background's
at the mask border).

Cost: one ``cv2.resize`` per crop, then everything is vectorised over all crops of the frame: one colour
conversion and two ``np.bincount`` over ``N * crop_height * crop_width`` pixels (the joint and the value
histograms; with numba, ``kernels = 'auto'``, one compiled pass over the pixels accumulates both in the same
order, so the same bits). O(N h w) with h w = 2048 by default (speed: ``benchmarks/bench_perception.py``,
docs/benchmarks/perception.md, docs/benchmarks/scale.md).
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import Detections
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.perception.protocols import ImageBGR, l2_normalise
from mtmc3d.perception.reid import crop_rois


class ClassicAppearance:
    """:class:`~mtmc3d.perception.protocols.Embedder` of HSV stripe histograms (see module docstring).
    ``kernels``: 'auto' (numba when installed), 'numba' or 'numpy' for the histogram pass; the same bits."""

    def __init__(self, config: PerceptionConfig | None = None, *, kernels: str = "auto") -> None:
        from mtmc3d.core.jit import compiled

        c = config or PerceptionConfig()
        self.config = c
        self._kernel = compiled(_histograms, _probe, kernels)
        self.hs_bins = c.classic_hue_bins * (c.classic_sat_bins - 1) + 1
        self.bins_per_stripe = self.hs_bins + c.classic_val_bins
        h, w = c.classic_crop_height, c.classic_crop_width
        self.stripe_of_row = (np.arange(h) * c.classic_stripes) // h
        if c.classic_centre_sigma > 0:
            x = (np.arange(w) + 0.5) / w - 0.5
            self.column_weight = np.exp(-0.5 * (x / c.classic_centre_sigma) ** 2)
        else:
            self.column_weight = np.ones(w)
        # lookup tables on the uint8 HSV values (OpenCV: H in 0..179, S and V in 0..255)
        hue = np.arange(180)
        hb = ((2 * c.classic_hue_bins * hue + 180) // 360) % c.classic_hue_bins  # nearest centre k * 180 / bins
        sb = np.arange(256) * c.classic_sat_bins // 256
        hs = np.where(sb[None, :] == 0, 0, 1 + hb[:, None] * (c.classic_sat_bins - 1) + (sb[None, :] - 1))
        self.hs_lut = np.zeros((256, 256), dtype=np.int32)
        self.hs_lut[:180] = hs
        self.v_lut = (self.hs_bins + np.arange(256) * c.classic_val_bins // 256).astype(np.int32)

    @property
    def dim(self) -> int:
        return int(self.config.classic_stripes * self.bins_per_stripe)

    def embed(self, camera: str, frame: int, image: ImageBGR | None, dets: Detections,
              masks: npt.NDArray[np.bool_] | None = None) -> npt.NDArray[np.float32]:
        if image is None:
            raise SceneFormatError(f"camera {camera}: frame {frame}: the classic appearance needs the video frame "
                                   "(videos/<cam>.mp4)")
        return self.describe(image, dets.xyxy, masks)

    # ---- steps ---------------------------------------------------------------------------------------------
    def crops(self, image: ImageBGR, xyxy: npt.ArrayLike,
              masks: npt.NDArray[np.bool_] | None) -> tuple[np.ndarray, np.ndarray]:
        """Resized crops ``(N, h, w, 3)`` uint8 and pixel weights ``(N, h, w)`` float32."""
        c = self.config
        h, w = c.classic_crop_height, c.classic_crop_width
        H, W = image.shape[:2]
        roi = crop_rois(xyxy, W, H)
        n = roi.shape[0]
        if masks is not None and (masks.ndim != 3 or masks.shape[0] != n or masks.shape[1:] != (H, W)):
            raise ValueError(f"classic appearance: masks of shape {masks.shape}, expected {(n, H, W)}")
        crops = np.zeros((n, h, w, 3), dtype=np.uint8)
        weights = np.zeros((n, h, w), dtype=np.float32)
        for k in range(n):
            x0, y0, x1, y1 = (int(v) for v in roi[k])
            if x1 <= x0 or y1 <= y0:
                continue
            crops[k] = cv2.resize(image[y0:y1, x0:x1], (w, h), interpolation=cv2.INTER_NEAREST)
            if masks is not None:
                m = masks[k, y0:y1, x0:x1].astype(np.uint8)
                weights[k] = cv2.resize(m, (w, h), interpolation=cv2.INTER_NEAREST)
            else:
                weights[k] = self.column_weight[None, :]
        return crops, weights

    def describe(self, image: ImageBGR, xyxy: npt.ArrayLike,
                 masks: npt.NDArray[np.bool_] | None = None) -> npt.NDArray[np.float32]:
        """(N, dim) L2-normalised descriptors of the boxes ``xyxy`` (N, 4) of a BGR image."""
        c = self.config
        crops, weights = self.crops(image, xyxy, masks)
        n, h, w = weights.shape
        if n == 0:
            return np.zeros((0, self.dim), dtype=np.float32)
        hsv = cv2.cvtColor(crops.reshape(n * h, w, 3), cv2.COLOR_BGR2HSV).reshape(n, h, w, 3)
        size = n * c.classic_stripes * self.bins_per_stripe
        if self._kernel is not None:
            hist, vhist = np.zeros(size), np.zeros(size)
            self._kernel(hsv, weights, self.stripe_of_row, c.classic_stripes, self.bins_per_stripe, self.hs_lut,
                         self.v_lut, hist, vhist)
            hist += vhist
        else:
            base = ((np.arange(n, dtype=np.int32)[:, None, None] * c.classic_stripes
                     + self.stripe_of_row.astype(np.int32)[None, :, None]) * self.bins_per_stripe)
            wt = weights.ravel().astype(np.float64)
            hist = np.bincount((base + self.hs_lut[hsv[..., 0], hsv[..., 1]]).ravel(), weights=wt, minlength=size)
            hist += np.bincount((base + self.v_lut[hsv[..., 2]]).ravel(), weights=wt, minlength=size)
        hist = hist.reshape(n, c.classic_stripes, self.bins_per_stripe)
        mass = hist[..., :self.hs_bins].sum(axis=2, keepdims=True)      # = stripe weight (both parts)
        ok = mass >= max(c.classic_min_weight, 1e-12)
        hist = np.where(ok, hist / np.where(ok, mass, 1.0), 0.0)
        return l2_normalise(np.sqrt(hist).reshape(n, -1))


def _histograms(hsv: Any, weights: Any, stripe_of_row: Any, stripes: int, per_stripe: int, hs_lut: Any, v_lut: Any,
                hist: Any, vhist: Any) -> None:  # pragma: no cover - compiled
    """The two ``np.bincount`` of :meth:`ClassicAppearance.describe` in one pass over the (n, h, w) pixels, in
    their order (so each bin sums the same float64 weights in the same order): the joint hue x saturation bins
    into ``hist``, the value bins into ``vhist`` (the caller adds them, as numpy adds the two counts)."""
    n, h, w = weights.shape
    for k in range(n):
        for i in range(h):
            b = (k * stripes + stripe_of_row[i]) * per_stripe
            for j in range(w):
                wt = np.float64(weights[k, i, j])
                hist[b + hs_lut[hsv[k, i, j, 0], hsv[k, i, j, 1]]] += wt
                vhist[b + v_lut[hsv[k, i, j, 2]]] += wt


def _probe(kernel: Any) -> None:
    one = np.zeros(4)
    kernel(np.zeros((1, 1, 1, 3), np.uint8), np.ones((1, 1, 1), np.float32), np.zeros(1, np.int64), 1, 2,
           np.zeros((256, 256), np.int32), np.zeros(256, np.int32), one, one.copy())


def cosine_distance(a: npt.ArrayLike, b: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(N, M) cosine distances ``1 - a_i . b_j`` of L2-normalised rows."""
    return 1.0 - np.asarray(a, dtype=np.float64) @ np.asarray(b, dtype=np.float64).T
