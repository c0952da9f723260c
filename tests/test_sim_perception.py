"""Simulated detector / ReID / pose: noise levels, seeded determinism, shapes, and read-back through io.motdet."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtmc3d.geometry.camera import Camera
from mtmc3d.io.motdet import read_detections
from mtmc3d.sim.bodies import KEYPOINT_NAMES, LEFT_ANKLE, RIGHT_ANKLE, Pose, keypoints_3d
from mtmc3d.sim.config import SimConfig
from mtmc3d.sim.perception import NOISE_LEVELS, identity_latents, simulate_detections

CAM = Camera.look_at("Camera", [0.0, -8.0, 5.0], [0.0, 0.0, 0.0], width=640, height=360)
CFG = SimConfig()


def _objects(m: int, occ: float = 0.0) -> dict:
    x0 = 20 + 60 * np.arange(m, dtype=np.float64)
    vis = np.column_stack([x0, np.full(m, 100.0), x0 + 40, np.full(m, 220.0)])
    amodal = vis.copy()
    amodal[:, 3] += 120 * occ
    return {"ids": np.arange(m, dtype=np.int64), "visible_xyxy": vis, "amodal_xyxy": amodal,
            "visible_px": np.full(m, int(4800 * (1 - occ))), "amodal_px": np.full(m, 4800),
            "class_of": np.zeros(max(m, 1), dtype=np.int64)}


@pytest.mark.parametrize("level", list(NOISE_LEVELS))
@pytest.mark.parametrize("m", [0, 1, 6])
def test_levels_shapes_and_determinism(level: str, m: int) -> None:
    obj = _objects(m, occ=0.3)
    lat = identity_latents(np.full(max(m, 1), -1), CFG, np.random.default_rng(0))
    run = [simulate_detections(CAM, **obj, model=NOISE_LEVELS[level], rng=np.random.default_rng(5), cfg=CFG,
                               latents=lat) for _ in range(2)]
    a, b = run
    np.testing.assert_array_equal(a.xyxy, b.xyxy)
    np.testing.assert_array_equal(a.embedding, b.embedding)
    assert a.embedding is not None and a.embedding.shape == (len(a), 64) and a.embedding.dtype == np.float32
    if len(a):
        np.testing.assert_allclose(np.linalg.norm(a.embedding, axis=1), 1.0, atol=1e-5)
        assert np.all(np.diff(a.score) <= 0), "rows sorted by descending score"
        assert np.all((a.xyxy[:, 0] >= 0) & (a.xyxy[:, 2] <= 640) & (a.xyxy[:, 1] >= 0) & (a.xyxy[:, 3] <= 360))
    if level == "none":
        assert len(a) == m
        np.testing.assert_array_equal(np.sort(a.xyxy[:, 0]), obj["visible_xyxy"][:, 0])
        np.testing.assert_allclose(a.score, 0.9 - 0.3 * 0.3)


def test_misses_rise_with_occlusion_and_scores_track_quality() -> None:
    model = NOISE_LEVELS["hard"]
    rng = np.random.default_rng(1)
    found = {}
    for occ in (0.0, 0.8):
        n = 0
        for _ in range(200):
            d = simulate_detections(CAM, **_objects(5, occ), model=model, rng=rng, cfg=CFG)
            n += int(np.sum(d.score > 0.5))
        found[occ] = n
    assert found[0.8] < 0.8 * found[0.0]
    # false positives appear at the hard level, never at none
    n_fp = sum(len(simulate_detections(CAM, **_objects(0), model=model, rng=rng, cfg=CFG)) for _ in range(100))
    assert n_fp > 20
    assert all(len(simulate_detections(CAM, **_objects(0), model=NOISE_LEVELS["none"], rng=rng, cfg=CFG)) == 0
               for _ in range(20))


def test_confusion_stays_within_legged_classes() -> None:
    obj = _objects(6)
    obj["class_of"] = np.array([0, 4, 5, 1, 2, 3])
    rng = np.random.default_rng(2)
    for _ in range(200):
        d = simulate_detections(CAM, **obj, model=NOISE_LEVELS["hard"], rng=rng, cfg=CFG)
        real = d.score > 0.5
        legged_row = np.isin(d.class_id, [0, 4, 5])
        # a forklift (the only tall box at x = 200..240) is never called a person
        fork = real & (np.abs(d.xyxy[:, 0] - 200) < 10)
        assert not np.any(fork & legged_row)


def test_lookalike_latents_are_close() -> None:
    groups = np.array([0, 0, 0, -1, -1, -1, 1, 1])
    lat = identity_latents(groups, CFG, np.random.default_rng(3))
    np.testing.assert_allclose(np.linalg.norm(lat, axis=1), 1.0)
    sim = lat @ lat.T
    same = sim[0, 1], sim[0, 2], sim[6, 7]
    other = sim[3, 4], sim[3, 5], sim[0, 3]
    assert min(same) > max(other) and min(same) > 0.8


def test_keypoints_layout_and_visibility() -> None:
    assert len(KEYPOINT_NAMES) == 14 and KEYPOINT_NAMES[LEFT_ANKLE] == "left_ankle"
    pose = Pose(0.0, 0.0, 0.0, (0.46, 0.6, 1.8), 0.0, 1.0)
    kp = keypoints_3d(pose)
    assert kp[LEFT_ANKLE, 2] < 0.1 and kp[RIGHT_ANKLE, 2] < 0.1 and kp[12, 2] > 1.7
    assert kp[0, 1] > 0 > kp[1, 1]  # left shoulder on the agent's left (+y when heading along +x)
    uv, _ = CAM.project(kp)
    inst = np.zeros((360, 640), dtype=np.uint16)
    x1, y1 = np.floor(uv.min(axis=0)).astype(int) - 3
    x2, y2 = np.ceil(uv.max(axis=0)).astype(int) + 3
    inst[y1:y2, x1:x2] = 1
    inst[y1:(y1 + y2) // 2, x1:x2] = 0  # upper body hidden
    obj = {"ids": np.array([0]), "visible_xyxy": np.array([[x1, y1, x2, y2]], float),
           "amodal_xyxy": np.array([[x1, y1, x2, y2]], float), "visible_px": np.array([500]),
           "amodal_px": np.array([900]), "class_of": np.array([0])}
    d = simulate_detections(CAM, **obj, model=NOISE_LEVELS["none"], rng=np.random.default_rng(0),
                            cfg=CFG, keypoints_3d={0: kp}, instance=inst)
    assert d.keypoints is not None and d.keypoints.shape == (1, 14, 3)
    conf = d.keypoints[0, :, 2]
    assert conf[LEFT_ANKLE] > 0.6 and conf[RIGHT_ANKLE] > 0.6 and conf[12] < 0.4
    assert np.all(np.abs(d.keypoints[0, [LEFT_ANKLE, RIGHT_ANKLE], :2] - uv[[LEFT_ANKLE, RIGHT_ANKLE]]) < 5)


@pytest.mark.slow
def test_scene_detections_read_back(tmp_path: Path) -> None:
    from mtmc3d.io.ground_truth import read_ground_truth
    from mtmc3d.sim.generate import generate_scene, preset_config

    cfg = preset_config("tiny", num_cameras=1, num_frames=6, width=320, height=180, det_noise="none",
                        gt_min_visible_pixels=8)
    out = generate_scene(tmp_path / "s", cfg)
    table = read_detections(out / "detections" / "Camera.txt", emb=True, kpt=True)
    gt = read_ground_truth(out / "ground_truth.json")
    for f in range(6):
        dets = table.frame(f)
        _, xyxy = gt[f].visible_in("Camera")
        # with no noise the detections are exactly the visible ground-truth boxes (2-decimal text)
        assert len(dets) == len(xyxy)
        np.testing.assert_allclose(np.sort(dets.xyxy, axis=0), np.sort(xyxy, axis=0), atol=0.011)
        if len(dets):
            assert dets.embedding is not None and dets.embedding.shape[1] == 64
            assert dets.keypoints is not None and dets.keypoints.shape[1:] == (14, 3)


def test_scores_correlate_with_box_quality() -> None:
    obj = _objects(6, occ=0.2)
    rng = np.random.default_rng(4)
    ious, scores = [], []
    gt = obj["visible_xyxy"]
    for _ in range(100):
        d = simulate_detections(CAM, **obj, model=NOISE_LEVELS["hard"], rng=rng, cfg=CFG)
        for box, s in zip(d.xyxy, d.score, strict=True):
            x1, y1 = np.maximum(box[:2], gt[:, :2]).T
            x2, y2 = np.minimum(box[2:], gt[:, 2:]).T
            inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
            union = (box[2] - box[0]) * (box[3] - box[1]) + (gt[:, 2] - gt[:, 0]) * (gt[:, 3] - gt[:, 1]) - inter
            ious.append((inter / union).max())
            scores.append(s)
    assert np.corrcoef(ious, scores)[0, 1] > 0.5
