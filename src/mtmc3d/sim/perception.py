"""Simulated perception: what a trained detector, ReID model and pose estimator would output on a frame.

Everything is derived from the renderer's per-agent statistics of one camera frame (visible box, visible and
amodal pixel counts, the instance map) with a seeded ``np.random.Generator``; the same seed gives the same rows.

Detector noise model (per ground-truth-visible object; occlusion ``occ = 1 - visible_px / amodal_px``, box
height ``h`` relative to the image height ``rel_h = h / H``):

* miss with probability ``miss_base + miss_occlusion * occ^2 + miss_small * exp(-rel_h / small_rel_h)``
  (misses rise with occlusion and small size);
* box = visible box blended towards the amodal box by ``amodal_mix`` (detectors guess hidden parts), each edge
  jittered by a normal of std ``jitter * (1 + jitter_occlusion * occ)`` times the box width / height;
* score = ``0.3 + 0.65 * IoU(noisy, true) * (1 - 0.4 occ)`` + normal(``score_noise``), clipped to [0.05, 0.99]:
  scores correlate with box quality;
* class confusion: Person / FourierGR1T2 / AgilityDigit swap with probability ``confusion``, NovaCarter /
  Transporter with half of it;
* false positives: Poisson(``fp_rate``) per camera frame, half fragments of a true box (a part of it), half
  free-standing person-shaped boxes, scores U(0.05, 0.5).

Levels (``NOISE_LEVELS``): ``none`` (exact visible boxes, scores 0.9 - 0.3 occ), ``easy``, ``medium``, ``hard``.
Rows are ordered by descending score, like a detector after NMS.

ReID embeddings (D = ``embedding_dim``, float32, L2-normalised): identity latent + normal noise of per-dim std
``emb_noise + emb_occlusion_noise * occ``; look-alike identities (persons in one uniform, robots of one model)
have latents within ``lookalike_spread`` of a shared group centre. False positives get random embeddings.

Keypoints (K = 14, CrowdPose order, see :mod:`mtmc3d.sim.bodies`): the projected 3D joints (ankles on the feet)
with pixel noise of std ``kpt_noise * box height`` (tripled for hidden joints); confidence U(0.7, 0.98) for a
joint whose pixel shows the agent (instance map) and U(0.05, 0.35) for a hidden or off-image joint. Classes
without legs and false positives get all-zero confidence (coordinates at the box bottom centre).

Cost: O(M) per frame for M visible objects (plus O(M D) for embeddings); negligible next to rendering.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import Detections, FloatArray
from mtmc3d.geometry.camera import Camera
from mtmc3d.sim.bodies import NUM_KEYPOINTS
from mtmc3d.sim.config import SimConfig

PEDESTRIAN_SET = (0, 4, 5)
ROBOT_SET = (2, 3)


@dataclass(frozen=True)
class NoiseModel:
    """Parameters of the simulated detector (see module docstring for how each enters)."""

    miss_base: float
    miss_occlusion: float
    miss_small: float
    small_rel_h: float
    jitter: float
    jitter_occlusion: float
    amodal_mix: float
    score_noise: float
    confusion: float
    fp_rate: float


NOISE_LEVELS: dict[str, NoiseModel] = {
    "none": NoiseModel(0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    "easy": NoiseModel(0.01, 0.25, 0.1, 0.02, 0.02, 1.0, 0.1, 0.03, 0.01, 0.05),
    "medium": NoiseModel(0.03, 0.5, 0.3, 0.03, 0.04, 1.5, 0.2, 0.05, 0.03, 0.2),
    "hard": NoiseModel(0.08, 0.7, 0.5, 0.04, 0.07, 2.0, 0.3, 0.08, 0.08, 0.6),
}


def identity_latents(groups: npt.NDArray[np.int64], cfg: SimConfig, rng: np.random.Generator) -> FloatArray:
    """(N, D) unit latents; identities sharing a group id >= 0 lie within ~lookalike_spread of each other."""
    n, d = len(groups), cfg.embedding_dim
    own = rng.standard_normal((n, d))
    centres = {g: rng.standard_normal(d) for g in sorted(set(groups.tolist())) if g >= 0}
    out = np.empty((n, d))
    for i, g in enumerate(groups.tolist()):
        if g >= 0:
            c = centres[g] / np.linalg.norm(centres[g])
            v = c + own[i] * (cfg.lookalike_spread / np.sqrt(2 * d))
        else:
            v = own[i]
        out[i] = v / np.linalg.norm(v)
    return out


def _iou(a: FloatArray, b: FloatArray) -> FloatArray:
    x1, y1 = np.maximum(a[:, 0], b[:, 0]), np.maximum(a[:, 1], b[:, 1])
    x2, y2 = np.minimum(a[:, 2], b[:, 2]), np.minimum(a[:, 3], b[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = lambda z: (z[:, 2] - z[:, 0]) * (z[:, 3] - z[:, 1])  # noqa: E731
    return inter / np.maximum(area(a) + area(b) - inter, 1e-9)


def simulate_detections(cam: Camera, ids: npt.NDArray[np.int64], visible_xyxy: FloatArray, amodal_xyxy: FloatArray,
                        visible_px: npt.NDArray[np.int64], amodal_px: npt.NDArray[np.int64],
                        class_of: npt.NDArray[np.int64], model: NoiseModel, rng: np.random.Generator, *,
                        cfg: SimConfig, latents: FloatArray | None = None,
                        keypoints_3d: dict[int, FloatArray] | None = None,
                        instance: npt.NDArray[np.uint16] | None = None) -> Detections:
    """Detections of one camera frame from the ground-truth-visible objects (M rows of the arguments).

    ``ids`` (M,) object ids; ``visible_xyxy`` / ``amodal_xyxy`` (M, 4) pixel boxes; ``*_px`` (M,) pixel counts;
    ``class_of`` maps object id -> class id. Embeddings are added when ``latents`` (N_ids, D) is given,
    keypoints when ``keypoints_3d`` (object id -> (14, 3) world joints) and ``instance`` are given.
    """
    W, H = cam.width, cam.height
    m = len(ids)
    occ = 1.0 - visible_px / np.maximum(amodal_px, 1)
    occ = np.clip(occ, 0.0, 1.0)
    h_rel = (visible_xyxy[:, 3] - visible_xyxy[:, 1]) / H
    p_miss = model.miss_base + model.miss_occlusion * occ ** 2 + model.miss_small * np.exp(
        -h_rel / model.small_rel_h)
    keep = rng.random(m) >= np.clip(p_miss, 0.0, 1.0)
    box = visible_xyxy + model.amodal_mix * (amodal_xyxy - visible_xyxy)
    wh = np.repeat(box[:, 2:] - box[:, :2], 2, axis=0).reshape(m, 2, 2).transpose(0, 2, 1).reshape(m, 4)
    sigma = model.jitter * (1.0 + model.jitter_occlusion * occ)
    noisy = box + rng.standard_normal((m, 4)) * sigma[:, None] * wh
    noisy = _clip_boxes(noisy, W, H)
    q = _iou(noisy, visible_xyxy) if m else np.zeros(0)
    if model == NOISE_LEVELS["none"]:
        score = 0.9 - 0.3 * occ
    else:
        score = 0.3 + 0.65 * q * (1.0 - 0.4 * occ) + model.score_noise * rng.standard_normal(m)
    score = np.clip(score, 0.05, 0.99)
    cls = class_of[ids].copy() if m else np.zeros(0, dtype=np.int64)
    u = rng.random(m)
    alt = rng.integers(0, 2, m)
    for group, p in ((PEDESTRIAN_SET, model.confusion), (ROBOT_SET, model.confusion / 2)):
        g = np.array(group)
        inside = np.isin(cls, g) & (u < p)
        for i in np.flatnonzero(inside).tolist():
            others = g[g != cls[i]]
            cls[i] = others[alt[i] % len(others)]
    ok = keep & (noisy[:, 2] - noisy[:, 0] >= 2) & (noisy[:, 3] - noisy[:, 1] >= 2)
    src = np.flatnonzero(ok)
    xyxy, sc, cl, oid, oc = noisy[src], score[src], cls[src], ids[src], occ[src]
    # ------------------------------------------------------------------ false positives
    n_fp = int(rng.poisson(model.fp_rate)) if model.fp_rate > 0 else 0
    fp_boxes = np.zeros((n_fp, 4))
    for k in range(n_fp):
        if m and rng.random() < 0.5:
            b = visible_xyxy[int(rng.integers(m))]
            bw, bh = b[2] - b[0], b[3] - b[1]
            fx0, fy0 = rng.uniform(0, 0.5, 2)
            fp_boxes[k] = (b[0] + fx0 * bw, b[1] + fy0 * bh, b[0] + (fx0 + 0.5) * bw, b[1] + (fy0 + 0.5) * bh)
        else:
            bh = rng.uniform(0.05, 0.3) * H
            bw = bh * rng.uniform(0.3, 0.6)
            x0, y0 = rng.uniform(0, W - bw), rng.uniform(0, H - bh)
            fp_boxes[k] = (x0, y0, x0 + bw, y0 + bh)
    fp_boxes = _clip_boxes(fp_boxes, W, H)
    fp_score = rng.uniform(0.05, 0.5, n_fp)
    fp_cls = rng.choice(np.array([0, 0, 0, 4, 5, 1, 2, 3]), n_fp)
    xyxy = np.vstack([xyxy, fp_boxes])
    sc = np.concatenate([sc, fp_score])
    cl = np.concatenate([cl, fp_cls]).astype(np.int64)
    oid = np.concatenate([oid, np.full(n_fp, -1)])
    oc = np.concatenate([oc, np.ones(n_fp)])
    # ------------------------------------------------------------------ side outputs
    emb = None
    if latents is not None:
        d = latents.shape[1]
        base = np.zeros((len(oid), d))
        base[oid >= 0] = latents[oid[oid >= 0]]
        std = np.where(oid >= 0, cfg.emb_noise + cfg.emb_occlusion_noise * oc, 1.0)
        v = base + rng.standard_normal((len(oid), d)) * std[:, None]
        emb = (v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)).astype(np.float32)
    kpt = None
    if keypoints_3d is not None and instance is not None:
        kpt = _keypoints(cam, xyxy, oid, keypoints_3d, instance, cfg, rng)
    order = np.argsort(-sc, kind="stable")
    return Detections(xyxy=xyxy[order], score=sc[order], class_id=cl[order],
                      det_index=np.arange(len(order), dtype=np.int64),
                      embedding=None if emb is None else emb[order],
                      keypoints=None if kpt is None else kpt[order])


def _clip_boxes(b: FloatArray, W: int, H: int) -> FloatArray:
    out = b.copy()
    out[:, [0, 2]] = np.clip(np.sort(out[:, [0, 2]], axis=1), 0, W)
    out[:, [1, 3]] = np.clip(np.sort(out[:, [1, 3]], axis=1), 0, H)
    return out


def _keypoints(cam: Camera, xyxy: FloatArray, oid: npt.NDArray[np.int64], kp3d: dict[int, FloatArray],
               instance: npt.NDArray[np.uint16], cfg: SimConfig, rng: np.random.Generator) -> npt.NDArray[np.float32]:
    n = len(oid)
    out = np.zeros((n, NUM_KEYPOINTS, 3), dtype=np.float32)
    out[:, :, 0] = ((xyxy[:, 0] + xyxy[:, 2]) / 2)[:, None]
    out[:, :, 1] = xyxy[:, 3][:, None]
    H, W = instance.shape
    for r in range(n):
        o = int(oid[r])
        if o < 0 or o not in kp3d:
            continue
        uv, z = cam.project(kp3d[o])
        col = np.floor(uv[:, 0]).astype(np.int64)
        row = np.floor(uv[:, 1]).astype(np.int64)
        inside = (z > 0) & (col >= 0) & (col < W) & (row >= 0) & (row < H)
        seen = np.zeros(NUM_KEYPOINTS, dtype=bool)
        seen[inside] = instance[row[inside], col[inside]] == o + 1
        bh = max(float(xyxy[r, 3] - xyxy[r, 1]), 1.0)
        std = cfg.kpt_noise * bh * np.where(seen, 1.0, 3.0)
        noisy = uv + rng.standard_normal((NUM_KEYPOINTS, 2)) * std[:, None]
        conf = np.where(seen, rng.uniform(0.7, 0.98, NUM_KEYPOINTS), rng.uniform(0.05, 0.35, NUM_KEYPOINTS))
        out[r, :, 0:2] = np.where(np.isfinite(noisy), noisy, 0.0)
        out[r, :, 2] = conf
    return out
