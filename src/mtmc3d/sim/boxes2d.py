"""A moving-boxes generator for testing and benchmarking single-camera trackers without rendering.

One synthetic camera (image pixels): persons and robots walk with random heading drift, occasional sharp
turns and bounces off the image borders; their boxes grow with the image row (perspective), nearer boxes
(larger bottom y) occlude farther ones, and full-height pillars hide what walks behind them. The detector
follows the "medium" model of :mod:`mtmc3d.sim.perception`: box noise proportional to the size and to the
occlusion, misses above an occlusion level and at random, scores ``0.3 + 0.65 IoU (1 - 0.4 occ)`` + noise,
Poisson false positives; ReID embeddings are an identity latent (look-alike groups share part of it) plus
noise growing with occlusion. GT rows are the true boxes of objects not (almost) fully hidden.

:func:`mtmc3d.eval.eval2d.score_2d` scores track rows (:func:`mtmc3d.eval.eval2d.rows`) against GT rows.

Cost: O(K^2) per frame for K objects (pairwise occlusion).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from mtmc3d.core.types import Detections, FloatArray, IntArray


@dataclass(frozen=True, kw_only=True)
class MovingBoxes:
    """Parameters of the generator (pixels, frames)."""

    width: float = 1920.0
    height: float = 1080.0
    num_objects: int = 30
    num_frames: int = 600
    embedding_dim: int = 32
    num_pillars: int = 3
    pillar_width: tuple[float, float] = (60.0, 160.0)     # uniform range, px
    person_fraction: float = 0.75                         # the rest are robots of classes 1..3
    speed: tuple[float, float] = (1.0, 6.0)               # px / frame, uniform range
    heading_drift: float = 0.05                           # rad / frame, std
    turn_probability: float = 0.01                        # per frame: a sharp turn of std turn_std
    turn_std: float = 1.5
    box_noise: float = 0.04                               # edge std as a fraction of w / h, x (1 + 2 occ)
    miss_occlusion: float = 0.7                           # not detected above this occlusion
    miss_probability: float = 0.03
    score_noise: float = 0.05
    false_positives: float = 1.0                          # Poisson mean per frame
    lookalike_share: float = 0.6                          # weight of the shared group latent
    emb_noise: float = 0.05
    emb_occlusion_noise: float = 0.12
    gt_max_occlusion: float = 0.9                         # GT rows: objects less occluded than this


@dataclass(frozen=True, eq=False)
class SyntheticFrame:
    """GT of one frame (ids (G,), xyxy (G, 4), class (G,)) and the simulated detections."""

    gt_id: IntArray
    gt_xyxy: FloatArray
    gt_class: IntArray
    detections: Detections


def _pair_overlap(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    return iw, ih


def moving_boxes(seed: int, p: MovingBoxes | None = None) -> Iterator[SyntheticFrame]:
    """Yield ``p.num_frames`` frames of one synthetic camera; deterministic for a seed."""
    p = p or MovingBoxes()
    rng = np.random.default_rng(seed)
    n, dim, W, H = p.num_objects, p.embedding_dim, p.width, p.height
    px = rng.uniform(0.1 * W, 0.85 * W, p.num_pillars)
    pillars = np.column_stack([px, px + rng.uniform(*p.pillar_width, p.num_pillars)])
    cls = np.where(rng.random(n) < p.person_fraction, 0, rng.integers(1, 4, n))
    bh = np.where(cls == 0, rng.uniform(0.11 * H, 0.24 * H, n), rng.uniform(0.065 * H, 0.13 * H, n))
    bw = np.where(cls == 0, bh * rng.uniform(0.35, 0.45, n), bh * rng.uniform(1.0, 1.6, n))
    pos = rng.uniform([0.05 * W, 0.2 * H], [0.95 * W, H - 20], (n, 2))        # box bottom centres
    speed = rng.uniform(*p.speed, n)
    heading = rng.uniform(0, 2 * np.pi, n)
    n_groups = max(1, n // 3)
    groups = rng.integers(0, n_groups, n)
    group_lat = rng.normal(size=(n_groups, dim))
    lat = p.lookalike_share * group_lat[groups] + (1 - p.lookalike_share) * rng.normal(size=(n, dim))
    lat /= np.linalg.norm(lat, axis=1, keepdims=True)
    lo = np.array([50.0, 0.14 * H])
    hi = np.array([W - 50.0, H - 5.0])
    for _ in range(p.num_frames):
        turn = np.where(rng.random(n) < p.turn_probability, rng.normal(0, p.turn_std, n), 0.0)
        heading = heading + rng.normal(0, p.heading_drift, n) + turn
        pos = pos + speed[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
        out_x = (pos[:, 0] < lo[0]) | (pos[:, 0] > hi[0])
        heading = np.where(out_x, np.pi - heading, heading)
        out_y = (pos[:, 1] < lo[1]) | (pos[:, 1] > hi[1])
        heading = np.where(out_y, -heading, heading)
        pos = np.clip(pos, lo, hi)
        scale = 0.6 + 0.4 * pos[:, 1] / H
        w, h = bw * scale, bh * scale
        true = np.column_stack([pos[:, 0] - w / 2, pos[:, 1] - h, pos[:, 0] + w / 2, pos[:, 1]])
        iw, ih = _pair_overlap(true, true)
        nearer = pos[None, :, 1] > pos[:, None, 1]
        occ_obj = np.clip((iw * ih * nearer).sum(axis=1) / (w * h), 0, 1)
        cover = np.clip(np.minimum(true[:, None, 2], pillars[None, :, 1])
                        - np.maximum(true[:, None, 0], pillars[None, :, 0]), 0, None).sum(axis=1) / w
        occ = 1 - (1 - occ_obj) * (1 - np.clip(cover, 0, 1))
        gt = np.flatnonzero(occ < p.gt_max_occlusion)
        det = np.flatnonzero((occ < p.miss_occlusion) & (rng.random(n) >= p.miss_probability))
        size = np.column_stack([w[det], h[det], w[det], h[det]])
        noisy = true[det] + rng.normal(size=(det.size, 4)) * p.box_noise * (1 + 2 * occ[det])[:, None] * size
        noisy[:, 2:] = np.maximum(noisy[:, 2:], noisy[:, :2] + 4.0)
        iw, ih = _pair_overlap(noisy, true[det])
        inter = np.diagonal(iw * ih)
        area_n = (noisy[:, 2] - noisy[:, 0]) * (noisy[:, 3] - noisy[:, 1])
        iou = inter / np.maximum(area_n + w[det] * h[det] - inter, 1e-9)
        score = np.clip(0.3 + 0.65 * iou * (1 - 0.4 * occ[det]) + rng.normal(0, p.score_noise, det.size),
                        0.05, 0.99)
        emb = lat[det] + rng.normal(size=(det.size, dim)) * (p.emb_noise + p.emb_occlusion_noise * occ[det])[:, None]
        n_fp = int(rng.poisson(p.false_positives))
        fp_wh = rng.uniform([30, 60], [120, 250], (n_fp, 2))
        fp_xy = rng.uniform([0, 0], [W - 120, H - 250], (n_fp, 2))
        xyxy = np.concatenate([noisy, np.column_stack([fp_xy, fp_xy + fp_wh])])
        embs = np.concatenate([emb, rng.normal(size=(n_fp, dim))]).astype(np.float32)
        embs /= np.linalg.norm(embs, axis=1, keepdims=True)
        dets = Detections(xyxy=xyxy, score=np.concatenate([score, rng.uniform(0.3, 0.7, n_fp)]),
                          class_id=np.concatenate([cls[det], rng.integers(0, 4, n_fp)]), embedding=embs)
        yield SyntheticFrame(gt_id=gt.astype(np.int64), gt_xyxy=true[gt], gt_class=cls[gt].astype(np.int64),
                             detections=dets)
