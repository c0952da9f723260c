"""File-backed Detector / Embedder / PoseEstimator: round trip through io.motdet and row-alignment checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import Detections
from mtmc3d.io.motdet import write_detections
from mtmc3d.perception.files import DetectionFiles, FileDetector, FileEmbedder, FilePoseEstimator
from mtmc3d.perception.protocols import LEFT_ANKLE, Detector, Embedder, PoseEstimator


def _dets(boxes, emb=None, kpt=None) -> Detections:
    b = np.asarray(boxes, float).reshape(-1, 4)
    return Detections(xyxy=b, score=np.full(len(b), 0.9), class_id=np.zeros(len(b), np.int64),
                      embedding=emb, keypoints=kpt)


def _folder(tmp_path: Path, k: int = 14) -> Path:
    rng = np.random.default_rng(0)
    per_cam = {
        # frames written out of order on purpose: rows of frame 2 come before frame 0's
        "Camera": [(2, [[10, 10, 20, 40]]), (0, [[1, 2, 11, 32], [50, 5, 60, 25]]), (1, [])],
        "Camera_01": [(0, [[5, 5, 15, 35]])],
    }
    for cam, frames in per_cam.items():
        pairs = []
        for f, boxes in frames:
            n = len(boxes)
            emb = rng.normal(size=(n, 8)).astype(np.float32) * 3
            kpt = np.zeros((n, k, 3), np.float32)
            kpt[:, :, 0] = np.arange(k) + 100 * f
            kpt[:, :, 2] = 0.5
            pairs.append((f, _dets(boxes, emb, kpt) if n else Detections.empty(8, k)))
        write_detections(tmp_path / f"{cam}.txt", pairs, embeddings=True, keypoints=True)
    return tmp_path


def test_round_trip_and_protocols(tmp_path: Path) -> None:
    files = DetectionFiles(_folder(tmp_path))
    assert files.cameras == ["Camera", "Camera_01"] and files.has_embeddings and files.has_keypoints
    det, emb, pose = FileDetector(files), FileEmbedder(files), FilePoseEstimator(files)
    assert isinstance(det, Detector) and isinstance(emb, Embedder) and isinstance(pose, PoseEstimator)
    out = det.detect(0, {"Camera": None, "Camera_01": None})
    np.testing.assert_allclose(out["Camera"].xyxy, [[1, 2, 11, 32], [50, 5, 60, 25]])
    np.testing.assert_array_equal(out["Camera"].det_index, [1, 2])      # file rows
    assert out["Camera"].embedding is None and out["Camera"].keypoints is None
    e = emb.embed("Camera", 0, None, out["Camera"])
    assert e.shape == (2, 8) and emb.dim == 8
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, rtol=1e-6)
    k = pose.estimate("Camera", 2, None, det.detect(2, {"Camera": None})["Camera"])
    np.testing.assert_allclose(k[0, :, 0], np.arange(14) + 200)
    # a subset / reordering of the frame's rows keeps alignment through det_index
    sub = out["Camera"][np.array([1])]
    np.testing.assert_array_equal(emb.embed("Camera", 0, None, sub), e[[1]])
    # an empty frame
    empty = det.detect(1, {"Camera": None})["Camera"]
    assert len(empty) == 0 and emb.embed("Camera", 1, None, empty).shape == (0, 8)


def test_coco_keypoint_files_are_converted(tmp_path: Path) -> None:
    files = DetectionFiles(_folder(tmp_path, k=17))
    pose = FilePoseEstimator(files)
    d = FileDetector(files).detect(2, {"Camera": None})["Camera"]
    k = pose.estimate("Camera", 2, None, d)
    assert k.shape == (1, 14, 3)
    assert k[0, LEFT_ANKLE, 0] == 215.0                                  # COCO 15 of frame 2


@pytest.mark.parametrize(("change", "msg"), [
    (dict(det_index=np.array([7])), "det_index 7, not a row of the file"),
    (dict(det_index=np.array([0])), "row 0 is of frame 2"),
    (dict(xyxy=np.array([[1.5, 2, 11, 32]])), "row 1 has box"),
])
def test_misaligned_rows_are_errors(tmp_path: Path, change, msg) -> None:
    files = DetectionFiles(_folder(tmp_path))
    d = FileDetector(files).detect(0, {"Camera": None})["Camera"][np.array([0])].with_(**change)
    with pytest.raises(SceneFormatError, match=rf"Camera\.txt: camera Camera: frame 0: detection 0 .*{msg}"):
        FileEmbedder(files).embed("Camera", 0, None, d)


def test_missing_files(tmp_path: Path) -> None:
    with pytest.raises(SceneFormatError, match="detections folder not found"):
        DetectionFiles(tmp_path / "nope")
    folder = _folder(tmp_path)
    with pytest.raises(SceneFormatError, match=r"no detection file for camera\(s\) Camera_05"):
        DetectionFiles(folder, ["Camera", "Camera_05"])
    (folder / "Camera_01.emb.npy").unlink()
    files = DetectionFiles(folder)
    assert not files.has_embeddings
    with pytest.raises(SceneFormatError, match=r"no embedding file for camera\(s\) Camera_01"):
        FileEmbedder(files)
    with pytest.raises(SceneFormatError, match="embedding file not found"):
        DetectionFiles(folder, embeddings=True)
    with pytest.raises(SceneFormatError, match="camera Camera_09: no detection file loaded"):
        FileDetector(files).detect(0, {"Camera_09": None})
