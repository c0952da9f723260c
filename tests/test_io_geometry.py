"""Camera geometry and calibration I/O."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.geometry.camera import Camera, apply_homography
from mtmc3d.io.calibration import MapInfo, read_calibration, write_calibration
from mtmc3d.io.ground_truth import read_ground_truth
from scene_factory import box_corners, make_scene, three_cameras, walking_boxes


@pytest.mark.parametrize("n", [0, 1, 50])
def test_project_backproject_round_trip(n):
    rng = np.random.default_rng(0)
    for cam in three_cameras():
        pts = rng.uniform([0, 0, 0], [10, 8, 3], size=(n, 3))
        uv, z = cam.project(pts)
        assert uv.shape == (n, 2) and z.shape == (n,)
        back = cam.backproject(uv, z)
        assert np.abs(back - pts).max(initial=0) < 1e-6


def test_ground_point_ray_and_homography_agree():
    rng = np.random.default_rng(1)
    for cam in three_cameras():
        xy = rng.uniform([1, 1], [9, 7], size=(40, 2))
        uv, z = cam.project(np.column_stack([xy, np.zeros(40)]))
        assert (z > 0).all()
        assert np.allclose(cam.ground_point(uv), xy, atol=1e-6)
        assert np.allclose(cam.ground_point_homography(uv), xy, atol=1e-6)
        assert np.allclose(cam.project_ground(xy), uv, atol=1e-6)


def test_camera_centre_and_matrix():
    cam = Camera.look_at("Camera", (1.0, 2.0, 5.0), (4.0, 4.0, 0.0), width=640, height=360)
    assert np.allclose(cam.centre, [1, 2, 5])
    uv, z = cam.project([[4.0, 4.0, 0.0]])
    assert np.allclose(uv, [[320, 180]], atol=1e-6) and z[0] > 0
    hom = np.hstack([[[4.0, 4.0, 0.0]], [[1.0]]]) @ cam.P.T
    assert np.allclose(hom[:, :2] / hom[:, 2:], uv)


@pytest.mark.parametrize("R", [np.diag([1.0, 1.0, -1.0]), np.diag([1.0, 2.0, 1.0]), np.ones((3, 3))])
def test_non_rotation_rejected(R):
    with pytest.raises(SceneFormatError, match="not a rotation"):
        Camera(id="Camera_05", K=np.eye(3) * 500 + np.diag([0, 0, -499]), R=R, t=np.zeros(3), width=10, height=10)


def test_apply_homography_empty():
    assert apply_homography(np.eye(3), np.zeros((0, 2))).shape == (0, 2)


def test_calibration_round_trip(tmp_path):
    cams = three_cameras()
    write_calibration(tmp_path / "calibration.json", cams, MapInfo(scale=10.0, tx=2.0, ty=3.0))
    cal = read_calibration(tmp_path / "calibration.json")
    assert list(cal.cameras) == [c.id for c in cams]
    for c in cams:
        r = cal.cameras[c.id]
        assert np.allclose(r.K, c.K) and np.allclose(r.R, c.R) and np.allclose(r.t, c.t)
        assert (r.width, r.height) == (c.width, c.height)
        assert np.allclose(r.ground_to_image / r.ground_to_image[2, 2], c.calibrated_homography)
    assert cal.map_info == MapInfo(scale=10.0, tx=2.0, ty=3.0)
    assert cal.warnings == []
    xy = np.array([[1.0, 2.0], [5.0, -1.0]])
    assert np.allclose(cal.map_info.map_to_world(cal.map_info.world_to_map(xy, 200), 200), xy)


def _calib_doc(tmp_path):
    write_calibration(tmp_path / "calibration.json", three_cameras())
    return json.loads((tmp_path / "calibration.json").read_text())


def test_calibration_extra_keys_and_string_attributes(tmp_path):
    doc = _calib_doc(tmp_path)
    doc["extra"] = {"anything": 1}
    doc["sensors"][0]["newKey"] = [1, 2]
    doc["sensors"].append({"type": "lidar", "id": "L"})
    (tmp_path / "c.json").write_text(json.dumps(doc))
    cal = read_calibration(tmp_path / "c.json")
    assert len(cal.cameras) == 3 and cal.cameras["Camera"].fps == 30.0


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d["sensors"][1].__setitem__("intrinsicMatrix", [[1, 0], [0, 1]]), "Camera_01.*intrinsicMatrix.*shape"),
    (lambda d: d["sensors"][0].pop("extrinsicMatrix"), "Camera.*extrinsicMatrix.*missing"),
    (lambda d: d["sensors"][2].__setitem__("extrinsicMatrix", [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]),
     "Camera_02.*not a rotation"),
    (lambda d: d.pop("sensors"), "sensors"),
    (lambda d: d["sensors"][0]["attributes"].__setitem__(1, {"name": "frameWidth", "value": "wide"}),
     "frameWidth"),
])
def test_calibration_bad_input(tmp_path, mutate, match):
    doc = _calib_doc(tmp_path)
    mutate(doc)
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(SceneFormatError, match=match):
        read_calibration(tmp_path / "bad.json")


def test_calibration_homography_disagreement_warns(tmp_path):
    doc = _calib_doc(tmp_path)
    H = np.array(doc["sensors"][1]["homography"])
    H[0, 2] += 40 * H[2, 2]  # shift image x by 40 px
    doc["sensors"][1]["homography"] = H.tolist()
    (tmp_path / "w.json").write_text(json.dumps(doc))
    with pytest.warns(UserWarning, match="Camera_01: homography disagrees"):
        cal = read_calibration(tmp_path / "w.json")
    assert any("Camera_01" in w for w in cal.warnings)


@pytest.mark.parametrize("data", [b"", b"{", b"[]", b"\xff\xfe", b'{"sensors": [1]}', b'{"sensors": []}'])
def test_calibration_garbage(tmp_path, data):
    (tmp_path / "g.json").write_bytes(data)
    with pytest.raises(SceneFormatError, match="g.json"):
        read_calibration(tmp_path / "g.json")


def test_missing_calibration_file(tmp_path):
    with pytest.raises(SceneFormatError, match="cannot read"):
        read_calibration(tmp_path / "nope.json")


def test_gt_centre_projects_inside_visible_box(tmp_path):
    root = make_scene(tmp_path / "scene", frames=4)
    cal = read_calibration(root / "calibration.json")
    gt = read_ground_truth(root / "ground_truth.json")
    checked = 0
    for f in gt.frames:
        fr = gt[f]
        for cam_id, (ids, xyxy) in fr.visible.items():
            cam = cal.cameras[cam_id]
            for oid, box in zip(ids, xyxy, strict=True):
                k = int(np.flatnonzero(fr.boxes.track_id == oid)[0])
                uv, _ = cam.project(fr.boxes.centre[k:k + 1])
                if not cam.in_image(uv)[0]:
                    continue
                assert box[0] - 1 <= uv[0, 0] <= box[2] + 1 and box[1] - 1 <= uv[0, 1] <= box[3] + 1
                checked += 1
    assert checked > 10


def test_box_corners_helper_matches_convention():
    c = box_corners(np.zeros(3), np.array([2.0, 1.0, 1.0]), np.pi / 2)
    # w (local X) is rotated onto world Y
    assert np.isclose(np.ptp(c[:, 1]), 2.0) and np.isclose(np.ptp(c[:, 0]), 1.0)
    assert len(walking_boxes(0)) == 3


def test_pair_ioa_equals_the_matrix_entries():
    from mtmc3d.core.types import Boxes3D
    from mtmc3d.geometry.boxes import ioa_3d, pair_ioa_3d

    rng = np.random.default_rng(4)
    n = 30
    b = Boxes3D(centre=np.column_stack([rng.uniform(0, 3, (n, 2)), rng.uniform(0.3, 1.2, n)]),
                size=rng.uniform(0.2, 2.0, (n, 3)), yaw=rng.uniform(-np.pi, np.pi, n),
                class_id=np.zeros(n, dtype=int), track_id=np.arange(n))
    b.size[3] = 0.0  # a degenerate box
    m = ioa_3d(b, b)
    ia, ib = np.nonzero(np.ones((n, n), dtype=bool))
    got = pair_ioa_3d(b, ia, ib)
    np.testing.assert_array_equal(got, m[ia, ib])  # the same bits, pair by pair
    assert (got > 0).sum() > n  # the boxes overlap often enough to test something
    assert pair_ioa_3d(b, [], []).shape == (0,)
