"""The push API: an in-memory stream gives the folder pipeline's boxes; converters from numpy and Ultralytics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtmc3d.config import load_config
from mtmc3d.core.errors import ConfigError, SceneFormatError
from mtmc3d.core.types import Detections
from mtmc3d.io.depth import DepthReader
from mtmc3d.io.motdet import read_detections
from mtmc3d.io.scene import Scene
from mtmc3d.pipeline import Pipeline
from mtmc3d.pipeline.live import LivePipeline, detections_from_numpy, detections_from_ultralytics

pytestmark = pytest.mark.slow  # the module's scene fixture takes seconds; `pytest -m 'not slow'` skips it

FRAMES = 40


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from mtmc3d.sim.generate import generate_scene, preset_config

    return generate_scene(tmp_path_factory.mktemp("live") / "Warehouse_004",
                          preset_config("tiny", num_frames=FRAMES, masks=False))


def _same(a, b) -> None:
    np.testing.assert_array_equal(a.track_id, b.track_id)
    np.testing.assert_array_equal(a.class_id, b.class_id)
    for k in ("centre", "size", "yaw", "score"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


def test_pushed_stream_gives_the_folder_pipelines_boxes(tiny: Path):
    cfg = load_config(None, ["perception.embedder=files", "perception.pose=files"])
    scene = Scene.open(tiny)
    tables = {c: read_detections(tiny / "detections" / f"{c}.txt") for c in scene.camera_ids}
    assert all(t.has_embeddings and t.has_keypoints for t in tables.values())
    depth = {c: DepthReader(scene.depth_path(c), c) for c in scene.camera_ids}
    total = 0
    with Pipeline(cfg, scene, tiny / "detections", scene_id=4) as ref, \
            LivePipeline(cfg, tiny / "calibration.json", scene_id=4) as live:
        assert live.camera_ids == scene.camera_ids
        for f in range(FRAMES):
            for c in scene.camera_ids:
                d = tables[c].frame(f)
                # arrays as a detector gives them: boxes, scores, classes; embeddings / keypoints beside
                dets = detections_from_numpy(d.xyxy, d.score, d.class_id)
                live.push(c, dets, embeddings=d.embedding, keypoints=d.keypoints,
                          depth=depth[c].read_raw(f) if f in depth[c] else None)
            got, want = live.step(), ref.step(f)
            assert got.frame == f
            _same(got.boxes, want.boxes)
            total += len(got.boxes)
    for r in depth.values():
        r.close()
    assert total > FRAMES  # boxes came out, most frames have several


def test_depth_in_metres_equals_millimetres(tiny: Path):
    scene = Scene.open(tiny)
    cam = scene.camera_ids[0]
    with DepthReader(scene.depth_path(cam), cam) as r:
        mm = r.read_raw(5)
    det = read_detections(tiny / "detections" / f"{cam}.txt").frame(5)
    outs = []
    for dep in (mm, mm.astype(np.float64) / 1000.0):
        with LivePipeline(None, scene) as live:
            for _ in range(6):
                live.push(cam, det, depth=dep)
                out = live.step()
            outs.append(out.boxes)
    assert len(outs[0])
    np.testing.assert_allclose(outs[0].centre, outs[1].centre, atol=1e-5)


def test_push_errors_name_camera_frame_and_field(tiny: Path):
    scene = Scene.open(tiny)
    cam = scene.camera_ids[0]
    h, w = scene.cameras[cam].height, scene.cameras[cam].width
    live = LivePipeline(None, scene.cameras)
    with pytest.raises(SceneFormatError, match="camera Nope: frame 0: not a camera"):
        live.push("Nope")
    with pytest.raises(SceneFormatError, match=rf"camera {cam}: frame 0: field 'depth': shape \(3, 4\)"):
        live.push(cam, depth=np.zeros((3, 4), np.uint16))
    with pytest.raises(SceneFormatError, match="field 'class_id': 9"):
        live.push(cam, Detections(xyxy=[[0, 0, 5, 5]], score=[0.5], class_id=[9]))
    with pytest.raises(SceneFormatError, match="embedding: expected 1 rows"):
        live.push(cam, Detections(xyxy=[[0, 0, 5, 5]], score=[0.5], class_id=[0]), embeddings=np.zeros((2, 8)))
    live.push(cam, depth=np.zeros((h, w), np.uint16))
    with pytest.raises(SceneFormatError, match="pushed twice"):
        live.push(cam)
    assert len(live.step().boxes) == 0 and live.frame == 1
    live.push(cam)  # the next frame takes a push again
    live.close()
    with pytest.raises(ConfigError, match="oracle"):
        LivePipeline(load_config(None, ["lift.segmenter=oracle"]), scene)


def test_from_numpy_xywh_and_class_map():
    d = detections_from_numpy([[10, 20, 30, 40], [0, 0, 5, 5], [1, 1, 2, 2]], [0.9, 0.5, 0.7], [0, 7, 2],
                              box_format="xywh", class_map={0: 0, 2: 1}, embeddings=np.eye(3, 4))
    np.testing.assert_array_equal(d.xyxy, [[10, 20, 40, 60], [1, 1, 3, 3]])
    assert d.class_id.tolist() == [0, 1] and d.det_index.tolist() == [0, 1]
    np.testing.assert_array_equal(d.embedding, np.eye(3, 4)[[0, 2]])
    with pytest.raises(ValueError, match="box_format"):
        detections_from_numpy(np.zeros((0, 4)), [], [], box_format="cxcywh")


class _Tensor:
    """What an Ultralytics field is: a torch tensor (``.cpu().numpy()``), here without torch."""

    def __init__(self, a):
        self._a = np.asarray(a, dtype=np.float32)

    def cpu(self):
        return self

    def numpy(self):
        return self._a


class _Boxes:
    def __init__(self, xyxy, conf, cls):
        self.xyxy, self.conf, self.cls = _Tensor(xyxy), _Tensor(conf), _Tensor(cls)


class _Keypoints:
    def __init__(self, data):
        self.data = _Tensor(data)


class _Results:
    def __init__(self, boxes, names, keypoints=None):
        self.boxes, self.names, self.keypoints = boxes, names, keypoints


def test_from_ultralytics_maps_classes_and_pose_keypoints():
    kp = np.random.default_rng(0).uniform(0, 100, (3, 17, 3))
    r = _Results(_Boxes([[0, 0, 10, 20], [5, 5, 50, 60], [1, 2, 3, 4]], [0.9, 0.8, 0.7], [0, 2, 1]),
                 {0: "person", 1: "car", 2: "Forklift"}, _Keypoints(kp))
    d = detections_from_ultralytics(r)
    assert d.class_id.tolist() == [0, 1]  # person -> Person, Forklift -> Forklift, car dropped
    np.testing.assert_allclose(d.score, [0.9, 0.8], rtol=1e-6)
    assert d.keypoints.shape == (2, 14, 3)
    np.testing.assert_allclose(d.keypoints[1, 10, :2], kp[1, 15, :2], rtol=1e-6)  # left ankle
    np.testing.assert_allclose(d.keypoints[0, 13, :2], (kp[0, 5, :2] + kp[0, 6, :2]) / 2, rtol=1e-6)  # neck
    d = detections_from_ultralytics(r, class_map=["car=NovaCarter"])
    assert d.class_id.tolist() == [2] and d.keypoints is not None
    empty = detections_from_ultralytics(_Results(_Boxes(np.zeros((0, 4)), [], []), ["person"]))
    assert len(empty) == 0
    with pytest.raises(TypeError, match="Results with .boxes"):
        detections_from_ultralytics(object())


def test_example_runs_on_frames_of_the_video(tiny: Path, tmp_path: Path, monkeypatch, capsys):
    import runpy

    example = Path(__file__).resolve().parents[1] / "examples" / "live_video.py"
    out = tmp_path / "boxes.txt"
    monkeypatch.setattr("sys.argv", [str(example), str(tiny), "--frames", "12", "-o", str(out)])
    with pytest.raises(SystemExit) as done:
        runpy.run_path(str(example), run_name="__main__")
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "frame 0:" in text and "frame 11:" in text
    from mtmc3d.io.submission import read_submission

    sub = read_submission(out)
    assert len(sub) > 0 and sub.frame.max() <= 11
