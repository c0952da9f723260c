"""The tiny preset scene: layout, read-back through mtmc3d.io, and geometric truth of the renders."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from mtmc3d.io.calibration import read_calibration
from mtmc3d.io.depth import DepthReader
from mtmc3d.io.ground_truth import read_ground_truth
from mtmc3d.io.masks import MaskReader
from mtmc3d.io.scene import Scene
from mtmc3d.sim.bodies import BOX, CAP, VCAP, Prim
from mtmc3d.sim.generate import SceneModel, box_corners, generate_scene, preset_config

pytestmark = pytest.mark.slow  # the module's scene fixture takes seconds; `pytest -m 'not slow'` skips it

TINY = preset_config("tiny")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return generate_scene(tmp_path_factory.mktemp("tiny"), TINY)


@pytest.fixture(scope="module")
def model() -> SceneModel:
    return SceneModel.build(TINY)


def test_layout_and_read_back(tiny: Path) -> None:
    scene = Scene.open(tiny)
    assert scene.camera_ids == ["Camera", "Camera_01", "Camera_02"]
    report = scene.inspect()
    assert report["problems"] == []
    for cam in report["cameras"]:
        assert (cam["width"], cam["height"]) == (640, 360)
        assert cam["depth_frames"] == 60 and cam["video_frames"] == 60
    gt = read_ground_truth(scene.gt_path)
    assert gt.frames == list(range(60)) or set(gt.frames) <= set(range(60))
    assert gt.num_rows > 0
    assert (tiny / "map.png").is_file()
    for cam in scene.camera_ids:
        for name in (f"{cam}.txt", f"{cam}.emb.npy", f"{cam}.kpt.npy"):
            assert (tiny / "detections" / name).is_file()
        assert scene.masks_path(cam).is_file()


def _residual(prim: Prim, p: np.ndarray) -> np.ndarray:
    """Signed distance-like residual of points (N, 3) to a primitive's surface (0 on it, < 0 inside)."""
    q = prim.p
    if prim.kind == CAP:
        a, b, r = np.array(q[0:3]), np.array(q[3:6]), q[6]
        ba = b - a
        k = np.clip((p - a) @ ba / (ba @ ba), 0, 1)
        return np.linalg.norm(p - a - k[:, None] * ba, axis=1) - r
    if prim.kind == BOX:
        c, yaw, h = np.array(q[0:3]), q[3], np.array(q[4:7])
        d = p - c
        loc = np.column_stack([math.cos(yaw) * d[:, 0] + math.sin(yaw) * d[:, 1],
                               -math.sin(yaw) * d[:, 0] + math.cos(yaw) * d[:, 1], d[:, 2]])
        e = np.abs(loc) - h
        return np.linalg.norm(np.maximum(e, 0), axis=1) + np.minimum(e.max(axis=1), 0)
    assert prim.kind == VCAP
    cx, cy, yaw, a, b, z0, z1, cc = q
    d = p[:, :2] - np.array([cx, cy])
    X = (math.cos(yaw) * d[:, 0] + math.sin(yaw) * d[:, 1]) / a
    Y = (-math.sin(yaw) * d[:, 0] + math.cos(yaw) * d[:, 1]) / b
    Z = p[:, 2] / cc
    dz = Z - np.clip(Z, z0 / cc, z1 / cc)
    return (np.sqrt(X ** 2 + Y ** 2 + dz ** 2) - 1.0) * min(a, b, cc)


@pytest.mark.parametrize("frame", [0, 29, 59])
def test_depth_equals_hit_on_agent_shape(tiny: Path, model: SceneModel, frame: int) -> None:
    calib = read_calibration(tiny / "calibration.json")
    agents = {oid: prims for oid, prims, _ in model.frame_agents(frame)}
    checked = 0
    for cid, cam in calib.cameras.items():
        with DepthReader(tiny / "depth_maps" / f"{cid}.h5") as dr, MaskReader(tiny / "masks" / f"{cid}.h5") as mr:
            z = dr.read(frame)
            inst = mr.read(frame)
        for oid, prims in agents.items():
            rows, cols = np.nonzero(inst == oid + 1)
            if len(rows) == 0:
                continue
            uv = np.column_stack([cols + 0.5, rows + 0.5])  # rays through pixel centres
            pts = cam.backproject(uv, z[rows, cols])
            res = np.stack([_residual(p, pts) for p in prims])
            # on the surface of one of its primitives (2 mm: 0.5 mm depth quantisation along an oblique ray),
            # and not inside any other (the first hit)
            assert np.all(np.abs(res.min(axis=0)) < 2e-3), (cid, oid, np.abs(res.min(axis=0)).max())
            assert np.all(res.min(axis=0) > -2e-3)
            checked += len(rows)
    assert checked > 0


def test_static_depth_is_floor_or_box(tiny: Path, model: SceneModel) -> None:
    calib = read_calibration(tiny / "calibration.json")
    cam = calib.cameras["Camera"]
    with DepthReader(tiny / "depth_maps" / "Camera.h5") as dr, MaskReader(tiny / "masks" / "Camera.h5") as mr:
        z, inst = dr.read(0), mr.read(0)
    rows, cols = np.nonzero((inst == 0) & np.isfinite(z))
    pick = np.linspace(0, len(rows) - 1, 4000).astype(int)
    pts = cam.backproject(np.column_stack([cols[pick] + 0.5, rows[pick] + 0.5]), z[rows[pick], cols[pick]])
    w = model.world
    res = [np.abs(pts[:, 2])]
    for c, h in zip(w.boxes_centre, w.boxes_half, strict=True):
        res.append(np.abs(_residual(Prim(BOX, (*c, 0.0, *h), (0, 0, 0)), pts)))
    assert np.all(np.min(res, axis=0) < 3e-3)


def test_gt_boxes_cover_visible_boxes(tiny: Path) -> None:
    calib = read_calibration(tiny / "calibration.json")
    gt = read_ground_truth(tiny / "ground_truth.json")
    n = 0
    for _, fr in gt.items():
        b = fr.boxes
        corners = box_corners(b.centre, b.size, b.yaw)
        for cid, (ids, xyxy) in fr.visible.items():
            cam = calib.cameras[cid]
            for oid, box in zip(ids.tolist(), xyxy, strict=True):
                k = int(np.flatnonzero(b.track_id == oid)[0])
                uv, depth = cam.project(corners[k])
                assert np.all(depth > 0)
                lo, hi = uv.min(axis=0), uv.max(axis=0)
                assert box[0] >= lo[0] - 1.0 and box[1] >= lo[1] - 1.0
                assert box[2] <= hi[0] + 1.0 and box[3] <= hi[1] + 1.0
                assert 0 <= box[0] < box[2] <= cam.width and 0 <= box[1] < box[3] <= cam.height
                n += 1
    assert n > 0


def test_homography_matches_projection(tiny: Path) -> None:
    calib = read_calibration(tiny / "calibration.json")
    assert calib.warnings == []
    g = np.stack(np.meshgrid(np.linspace(0, 16, 17), np.linspace(0, 12, 13)), axis=-1).reshape(-1, 2)
    for cam in calib.cameras.values():
        assert cam.homography is not None
        uv, depth = cam.project(np.column_stack([g, np.zeros(len(g))]))
        ok = (depth > 0.1) & cam.in_image(uv)
        assert ok.sum() > 10
        np.testing.assert_allclose(cam.project_ground(g[ok]), uv[ok], atol=1e-6)
        np.testing.assert_allclose(cam.P, cam.K @ np.hstack([cam.R, cam.t[:, None]]), atol=1e-9)


def test_map_transform_consistent(tiny: Path, model: SceneModel) -> None:
    scene = Scene.open(tiny)
    img = scene.read_map()
    mi = scene.map_info
    assert mi is not None and img is not None
    h, w = img.shape[:2]
    assert (w, h) == model.world.map_size()
    # a shelf centre maps onto a shelf-coloured map pixel, the room centre onto floor
    shelf = model.world.boxes_centre[model.world.boxes_kind == 1][0, :2]
    px = mi.world_to_map(shelf[None], h)[0]
    assert tuple(img[int(px[1]), int(px[0])]) == (150, 100, 60)
    np.testing.assert_allclose(mi.map_to_world(mi.world_to_map(shelf[None], h), h)[0], shelf)


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_byte_identical(tmp_path: Path) -> None:
    cfg = preset_config("tiny", num_cameras=2, num_frames=8, width=320, height=180)
    a = _digest(generate_scene(tmp_path / "a", cfg))
    b = _digest(generate_scene(tmp_path / "b", cfg))
    assert a == b
    # rendering cameras in worker processes gives the same files
    w = _digest(generate_scene(tmp_path / "w", preset_config("tiny", num_cameras=2, num_frames=8, width=320,
                                                                height=180, workers=2)))
    assert w == a
    c = _digest(generate_scene(tmp_path / "c", preset_config("tiny", num_cameras=2, num_frames=8, width=320,
                                                                height=180, seed=4)))
    assert c["ground_truth.json"] != a["ground_truth.json"]
