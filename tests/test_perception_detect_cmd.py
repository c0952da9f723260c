"""``mtmc3d detect``: a tiny scene with videos, tiny ONNX models, files that the tracker's readers consume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from mtmc3d.cli import main
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.calibration import write_calibration
from mtmc3d.io.motdet import read_detections
from mtmc3d.io.video import VideoWriter
from mtmc3d.perception.protocols import LEFT_ANKLE
from test_perception_onnxmodels import head_model, identity_embedding_model

FRAMES = 4


def _scene(root: Path) -> Path:
    cams = [Camera.look_at(f"Camera{s}", (x, -8.0, 5.0), (x, 0.0, 0.0), width=64, height=64)
            for s, x in (("", 0.0), ("_01", 4.0))]
    write_calibration(root / "calibration.json", cams)
    for cam, level in ((cams[0], 255), (cams[1], 0)):             # a bright and a dark camera
        with VideoWriter(root / "videos" / f"{cam.id}.mp4", 30.0, (64, 64)) as w:
            for _ in range(FRAMES):
                w.write(np.full((64, 64, 3), level, np.uint8))
    return root


def _models(tmp: Path) -> tuple[Path, Path, Path]:
    raw = np.array([[32, 32, 10, 20, 0.2, 0.0]], np.float32).T
    gain = np.zeros_like(raw)
    gain[4] = 0.7                                     # person score = 0.2 + 0.7 * mean intensity
    det = head_model(tmp / "yolo.onnx", raw, input_shape=(None, 3, 64, 64), brightness_gain=gain,
                     names={0: "person", 1: "car"})
    kp = np.array([(20 + j, 30 + j, 0.9) for j in range(17)], np.float32).ravel()
    pose_raw = np.concatenate([[32, 32, 10, 20, 0.9], kp]).astype(np.float32)[:, None]
    pose = head_model(tmp / "pose.onnx", pose_raw, names={0: "person"}, kpt_shape=(17, 3))
    reid = identity_embedding_model(tmp / "reid.onnx", 8, 4)
    return det, reid, pose


def test_detect_writes_files_the_tracker_reads(tmp_path: Path) -> None:
    scene = _scene(tmp_path / "scene")
    det, reid, pose = _models(tmp_path)
    out = tmp_path / "dets"
    rc = main(["detect", str(scene), "--detector", str(det), "--reid", str(reid), "--pose", str(pose),
               "-o", str(out), "--set", "reid_height=8", "--set", "reid_width=4", "--no-progress"])
    assert rc == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        f"{c}{ext}" for c in ("Camera", "Camera_01") for ext in (".txt", ".emb.npy", ".kpt.npy"))
    t = read_detections(out / "Camera.txt", emb=True, kpt=True)
    assert t.frames == list(range(FRAMES)) and len(t) == FRAMES
    np.testing.assert_allclose(t.xyxy, np.tile([27, 22, 37, 42], (FRAMES, 1)))
    np.testing.assert_array_equal(t.class_id, 0)
    assert np.all(t.score > 0.8)
    assert t.embedding.shape == (FRAMES, 96)
    np.testing.assert_allclose(np.linalg.norm(t.embedding, axis=1), 1.0, rtol=1e-5)
    assert t.keypoints.shape == (FRAMES, 14, 3)
    np.testing.assert_allclose(t.keypoints[0, LEFT_ANKLE], [35, 45, 0.9], rtol=1e-5)   # COCO 15
    dark = read_detections(out / "Camera_01.txt", emb=True, kpt=True)                # no detections at all
    assert len(dark) == 0


def test_detect_then_scene_sources(tmp_path: Path) -> None:
    """The written folder is consumed unchanged by the tracker's input layer (mtmc3d.pipeline.sources)."""
    sources = pytest.importorskip("mtmc3d.pipeline.sources")
    from mtmc3d.io.scene import Scene
    from mtmc3d.perception.config import PerceptionConfig

    scene = _scene(tmp_path / "scene")
    det, _, _ = _models(tmp_path)
    out = tmp_path / "dets"
    assert main(["detect", str(scene), "--detector", str(det), "--classic", "-o", str(out), "--frames", "1:3",
                 "--no-progress"]) == 0
    src = sources.SceneSources(PerceptionConfig(), Scene.open(scene), out)
    assert src.embed_mode == "files"
    assert src.frame_count() == 3
    d = src.detections("Camera", 1)
    assert len(d) == 1 and d.embedding.shape == (1, 342)
    assert len(src.detections("Camera", 0)) == 0 and len(src.detections("Camera_01", 1)) == 0
    src.close()


def test_detect_errors(tmp_path: Path, capsys) -> None:
    scene = _scene(tmp_path / "scene")
    rc = main(["detect", str(scene), "--detector", str(tmp_path / "missing.onnx"), "-o", str(tmp_path / "o")])
    assert rc == 2
    assert "YOLO detector model" in capsys.readouterr().err
    det, _, _ = _models(tmp_path)
    rc = main(["detect", str(scene), "--detector", str(det), "-o", str(tmp_path / "o"), "--cameras", "Camera_07"])
    assert rc == 2
    assert "unknown camera(s) Camera_07" in capsys.readouterr().err


def test_tracker_runs_the_onnx_backends_by_config(tmp_path: Path, monkeypatch) -> None:
    """`mtmc3d track` with YOLO + ReID + pose + SAM chosen by config keys only (no detection files)."""
    pytest.importorskip("mtmc3d.pipeline")
    import test_perception_detect_cmd as this
    from test_perception_onnxmodels import sam_decoder_model, sam_encoder_model

    monkeypatch.setattr(this, "FRAMES", 12)
    scene = _scene(tmp_path / "scene")
    det, reid, pose = _models(tmp_path)
    enc = sam_encoder_model(tmp_path / "enc.onnx", 64, variant="sam2")
    dec = sam_decoder_model(tmp_path / "dec.onnx", 64, variant="sam2")
    out = tmp_path / "track1.txt"
    sets = {"perception.detector": "yolo", "perception.detector_model": det, "perception.embedder": "onnx",
            "perception.reid_model": reid, "perception.reid_height": 8, "perception.reid_width": 4,
            "perception.pose": "onnx", "perception.pose_model": pose, "lift.segmenter": "sam",
            "perception.sam_encoder": enc, "perception.sam_decoder": dec}
    argv = ["track", str(scene), "--detections", str(tmp_path / "none"), "-o", str(out), "--no-progress"]
    for k, v in sets.items():
        argv += ["--set", f"{k}={v}"]
    assert main(argv) == 0
    rows = [line.split() for line in out.read_text().splitlines()]
    assert rows and all(len(r) == 11 for r in rows)
    assert {r[1] for r in rows} == {"0"}                       # the one person the fake YOLO sees
