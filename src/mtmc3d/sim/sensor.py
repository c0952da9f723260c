"""Depth at a realistic cost: sensor noise, quantisation and surface texture on exact ray-cast depth.

Exact depth of a few planes compresses extremely well (gzip: ~0.12 MiB per 1920x1080 frame), real AIC25
depth does not (5-13 GB per camera for 9000 frames: 0.55-1.4 MiB per 1080p frame), so benchmarks on clean
simulated depth understate decoding by 4-10x. :func:`sensor_depth` adds, per valid pixel (0 stays 0):

1. **texture**: a static per-camera relief (the same every frame, like surface detail of the scene), a
   uniform field of +-``texture_mm`` millimetres drawn once per camera (:func:`texture_field`);
2. **noise**: multiplicative Gaussian noise of relative std ``noise`` (a new draw every frame);
3. **quantisation**: the depth rounded to a geometric grid of levels ``(1 + quant_rel)`` apart (steps of
   about ``quant_rel * z``), as a disparity-based sensor quantises more coarsely far away; this bounds the
   bits the noise adds.

:data:`AIC25_LIKE` lands gzip-4 files in the AIC25 range (measured with ``benchmarks/bench_scale.py``: see
docs/benchmarks/scale.md). Cost: a few vectorised passes over the frame, at write time only.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

#: A sensor whose gzip files match AIC25's bytes per frame (1080p bench scene: 0.79 MiB at gzip 4, 0.90 MiB with
#: the simulator's shuffle + gzip 1; clean depth: 0.11 / 0.12). SimConfig: depth_noise, depth_quant_rel,
#: depth_texture_mm.
AIC25_LIKE = {"noise": 0.002, "quant_rel": 0.001, "texture_mm": 2.0}


def texture_field(shape: tuple[int, int], texture_mm: float, rng: np.random.Generator) -> npt.NDArray[np.float32]:
    """A static (H, W) relief in millimetres, uniform in +-``texture_mm`` (zeros when it is 0)."""
    if texture_mm <= 0:
        return np.zeros(shape, dtype=np.float32)
    return rng.uniform(-texture_mm, texture_mm, shape).astype(np.float32)


def sensor_depth(mm: npt.NDArray[np.uint16], rng: np.random.Generator, *, noise: float = 0.0,
                 quant_rel: float = 0.0, texture: npt.NDArray[np.float32] | None = None) -> npt.NDArray[np.uint16]:
    """``mm`` (H, W) uint16 millimetres (0 = none) with texture, noise and quantisation (module docstring).

    Deterministic for the same ``rng`` state; returns ``mm`` itself when nothing is to be added.
    """
    if noise <= 0 and quant_rel <= 0 and texture is None:
        return mm
    z = mm.astype(np.float32)
    if texture is not None:
        if texture.shape != mm.shape:
            raise ValueError(f"sensor_depth: texture of shape {texture.shape} for a frame of shape {mm.shape}")
        z += texture
    if noise > 0:
        z *= 1.0 + np.float32(noise) * rng.standard_normal(mm.shape, dtype=np.float32)
    if quant_rel > 0:  # a geometric grid of levels, (1 + quant_rel) apart
        lg = np.float32(np.log1p(quant_rel))
        z = np.exp(np.rint(np.log(np.maximum(z, np.float32(1.0))) / lg) * lg)
    return np.where(mm > 0, np.clip(np.rint(z), 1, 65535), 0).astype(np.uint16)
