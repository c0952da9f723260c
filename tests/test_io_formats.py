"""Round trips and bad input of every AIC25 / MOT file format."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import Detections
from mtmc3d.io import ground_truth as gtio
from mtmc3d.io.depth import DepthReader, DepthWriter
from mtmc3d.io.masks import MaskReader, MaskWriter
from mtmc3d.io.motdet import read_detections, read_tracks, write_detections, write_tracks
from mtmc3d.io.scene import Scene
from mtmc3d.io.submission import BoxTable, parse_submission_text, read_submission, write_submission
from scene_factory import make_scene

# ----------------------------------------------------------------------------------------- ground truth


@pytest.mark.parametrize("chunk", [7, 64, 1 << 20])
def test_ground_truth_round_trip_streaming(tmp_path, monkeypatch, chunk):
    root = make_scene(tmp_path / "s", frames=6)
    monkeypatch.setattr(gtio, "CHUNK_BYTES", chunk)
    gt = gtio.read_ground_truth(root / "ground_truth.json")
    assert gt.frames == list(range(6))
    fr = gt[3]
    assert fr.boxes.track_id.tolist() == [1, 2, 3] and fr.boxes.class_id.tolist() == [0, 0, 1]
    assert np.allclose(fr.boxes.centre[0], [2.3, 3.0, 0.95])
    assert set(fr.visible) <= {"Camera", "Camera_01", "Camera_02"} and fr.visible
    gtio.write_ground_truth(tmp_path / "again.json", gt.items())
    gt2 = gtio.read_ground_truth(tmp_path / "again.json")
    assert (tmp_path / "again.json").read_text() == (root / "ground_truth.json").read_text()
    assert gt2.num_rows == gt.num_rows == 18
    table = gt.to_table(scene_id=7)
    assert len(table) == 18 and set(table.scene_id.tolist()) == {7}


def test_ground_truth_empty_and_missing_frames(tmp_path):
    (tmp_path / "gt.json").write_text('{ }')
    gt = gtio.read_ground_truth(tmp_path / "gt.json")
    assert len(gt) == 0 and len(gt[5].boxes) == 0 and len(gt.to_table(1)) == 0


def _obj(**over):
    o = {"object type": "Person", "object id": 3, "3d location": [1, 2, 0.9], "3d bounding box scale": [0.6, 0.5, 1.8],
         "3d bounding box rotation": [0, 0, 0.5], "2d bounding box visible": {"Camera": [1, 2, 30, 40]}}
    o.update(over)
    return o


@pytest.mark.parametrize("obj, match", [
    (_obj(**{"3d bounding box scale": [0.6, -0.5, 1.8]}), "frame 4: object 3: .*scale.*negative"),
    (_obj(**{"3d location": [1, "NaN", 0.9]}), "frame 4: object 3: .*3d location"),
    (_obj(**{"3d location": [1, 2]}), "3d location.*3 numbers"),
    (_obj(**{"object type": "Robot"}), "unknown class"),
    (_obj(**{"object id": "seven"}), "object id"),
    (_obj(**{"2d bounding box visible": {"Camera": [1, 2, 3]}}), "frame 4: object 3"),
])
def test_ground_truth_bad_fields(tmp_path, obj, match):
    (tmp_path / "gt.json").write_text(json.dumps({"4": [obj]}))
    with pytest.raises(SceneFormatError, match=match):
        gtio.read_ground_truth(tmp_path / "gt.json")


def test_ground_truth_nan_literal(tmp_path):
    (tmp_path / "gt.json").write_text(json.dumps({"0": [_obj(**{"3d location": [float("nan"), 1, 1]})]}))
    with pytest.raises(SceneFormatError, match="NaN"):
        gtio.read_ground_truth(tmp_path / "gt.json")


@pytest.mark.parametrize("text", ['{"0": [', '{"0": []', '{"0" []}', '[]', '{"a": []}', '{"0": []} x', ''])
def test_ground_truth_malformed(tmp_path, text):
    (tmp_path / "gt.json").write_text(text)
    with pytest.raises(SceneFormatError, match="gt.json"):
        gtio.read_ground_truth(tmp_path / "gt.json")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=200))
def test_ground_truth_arbitrary_bytes(tmp_path, data):
    p = tmp_path / "fuzz.json"
    p.write_bytes(data)
    try:
        gtio.read_ground_truth(p)
    except SceneFormatError:
        pass


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.text(alphabet='{}[]":,0123456789 .-aeNPrsno\n', max_size=120))
def test_ground_truth_arbitrary_json_like(tmp_path, data):
    p = tmp_path / "fuzz2.json"
    p.write_text(data)
    try:
        gtio.read_ground_truth(p)
    except SceneFormatError:
        pass


# ----------------------------------------------------------------------------------------- submission


def _table(n, seed=0):
    rng = np.random.default_rng(seed)
    return BoxTable(np.full(n, 15), rng.integers(0, 6, n), rng.integers(1, 50, n), rng.integers(0, 100, n),
                    rng.normal(size=(n, 3)).round(4), rng.uniform(0.2, 3, (n, 3)).round(4),
                    rng.uniform(-3, 3, n).round(5))


@pytest.mark.parametrize("n", [0, 1, 25])
def test_submission_round_trip(tmp_path, n):
    t = _table(n)
    write_submission(tmp_path / "s.txt", t)
    r = read_submission(tmp_path / "s.txt")
    assert len(r) == n
    assert np.array_equal(r.as_matrix(), t.as_matrix())
    if n:
        assert len((tmp_path / "s.txt").read_text().splitlines()[0].split()) == 11


@pytest.mark.parametrize("line, match", [
    ("15 0 1 0 1 2 0.9 0.6 0.5 1.8", "line 2: expected 11"),
    ("15 0 1 0 1 2 0.9 0.6 0.5 1.8 0.1 9", "line 2: expected 11"),
    ("15 0 1 0 1 2 nan 0.6 0.5 1.8 0.1", "line 2: field 'z'"),
    ("15 0 1 0 1 2 0.9 -0.6 0.5 1.8 0.1", "line 2: field 'width': negative"),
    ("15 6 1 0 1 2 0.9 0.6 0.5 1.8 0.1", "line 2: field 'class_id': unknown class"),
    ("15 0 1.5 0 1 2 0.9 0.6 0.5 1.8 0.1", "line 2: field 'object_id'"),
    ("15 0 1 0 1 two 0.9 0.6 0.5 1.8 0.1", r"line 2 \(frame 0\): field 'y': not a number"),
    ("15 0 1 -1 1 2 0.9 0.6 0.5 1.8 0.1", "line 2: field 'frame_id'"),
])
def test_submission_bad_lines(line, match):
    good = "15 0 1 0 1 2 0.9 0.6 0.5 1.8 0.1"
    with pytest.raises(SceneFormatError, match=match):
        parse_submission_text(good + "\n" + line + "\n", "pred.txt")


@settings(max_examples=100, deadline=None)
@given(text=st.text(alphabet="0123456789 .-en\nai", max_size=200))
def test_submission_arbitrary_text(text):
    try:
        parse_submission_text(text)
    except SceneFormatError:
        pass


def test_write_is_atomic(tmp_path, monkeypatch):
    t = _table(5)
    write_submission(tmp_path / "s.txt", t)
    before = (tmp_path / "s.txt").read_bytes()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    import mtmc3d.io.submission as sub
    monkeypatch.setattr(sub, "format_submission", boom)
    with pytest.raises(RuntimeError):
        write_submission(tmp_path / "s.txt", _table(9))
    assert (tmp_path / "s.txt").read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["s.txt"]


# ----------------------------------------------------------------------------------------- depth, masks


def test_depth_round_trip_and_roi(tmp_path):
    rng = np.random.default_rng(0)
    frames = {f: rng.integers(0, 20000, (36, 64), dtype=np.uint16) for f in (0, 7)}
    frames[0][:2, :] = 0
    with DepthWriter(tmp_path / "Camera.h5") as w:
        for f, a in frames.items():
            w.write(f, a)
    with DepthReader(tmp_path / "Camera.h5") as r:
        assert r.frames == [0, 7]
        assert np.array_equal(r.read_raw(7), frames[7])
        d = r.read(0)
        assert d.dtype == np.float32 and np.isnan(d[:2]).all()
        assert np.allclose(d[5, 5], frames[0][5, 5] / 1000.0)
        roi = r.read(7, roi=(10, 5, 30, 20))
        assert roi.shape == (15, 20) and np.allclose(roi, frames[7][5:20, 10:30] / 1000.0)
        assert r.read(7, roi=(60, 30, 100, 100)).shape == (6, 4)
        with pytest.raises(SceneFormatError, match="frame 3: dataset 'distance_to_image_plane_00003.png'"):
            r.read(3)


def test_depth_bad_file(tmp_path):
    (tmp_path / "x.h5").write_bytes(b"not hdf5")
    with pytest.raises(SceneFormatError, match="x.h5"):
        DepthReader(tmp_path / "x.h5")


def test_depth_writer_aborted_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError), DepthWriter(tmp_path / "C.h5") as w:
        w.write(0, np.zeros((4, 4), np.uint16))
        raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []


def test_masks_round_trip(tmp_path):
    m = np.zeros((10, 12), np.uint16)
    m[2:5, 3:7] = 4
    with MaskWriter(tmp_path / "Camera.h5") as w:
        w.write(2, m)
    with MaskReader(tmp_path / "Camera.h5") as r:
        assert np.array_equal(r.read(2), m)
        assert np.array_equal(r.read(2, roi=(3, 2, 7, 5)), np.full((3, 4), 4))
        with pytest.raises(SceneFormatError, match="frame 1"):
            r.read(1)


# ----------------------------------------------------------------------------------------- MOT files


def _dets(n, d=8, k=14, seed=0):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 300, (n, 2))
    return Detections(xyxy=np.column_stack([xy, xy + rng.uniform(5, 50, (n, 2))]).round(2),
                      score=rng.uniform(0, 1, n).round(5), class_id=rng.integers(0, 6, n),
                      embedding=rng.normal(size=(n, d)).astype(np.float32),
                      keypoints=rng.uniform(0, 1, (n, k, 3)).astype(np.float32))


def test_detections_round_trip_with_side_files(tmp_path):
    per = [(0, _dets(3)), (1, _dets(0)), (4, _dets(2, seed=1))]
    write_detections(tmp_path / "Camera_01.txt", per)
    assert (tmp_path / "Camera_01.emb.npy").exists() and (tmp_path / "Camera_01.kpt.npy").exists()
    lines = (tmp_path / "Camera_01.txt").read_text().splitlines()
    assert len(lines) == 5 and lines[0].startswith("1,-1,") and lines[-1].startswith("5,-1,")
    t = read_detections(tmp_path / "Camera_01.txt")
    assert t.frames == [0, 4]
    d4 = t.frame(4)
    assert np.allclose(d4.xyxy, per[2][1].xyxy, atol=0.006)
    assert np.array_equal(d4.embedding, per[2][1].embedding) and d4.det_index.tolist() == [3, 4]
    assert np.array_equal(d4.keypoints, per[2][1].keypoints)
    assert len(t.frame(1)) == 0 and t.frame(1).embedding.shape == (0, 8)


def test_detections_misaligned_embeddings(tmp_path):
    write_detections(tmp_path / "C.txt", [(0, _dets(3))])
    np.save(tmp_path / "C.emb.npy", np.zeros((2, 8), np.float32))
    with pytest.raises(SceneFormatError, match="2 rows but the detection file has 3"):
        read_detections(tmp_path / "C.txt")


@pytest.mark.parametrize("line, match", [
    ("1,-1,1,2,3,4,0.5", "line 2: expected 8"),
    ("0,-1,1,2,3,4,0.5,0", "line 2: field 'frame'"),
    ("1,-1,1,2,3,4,nan,0", "line 2: field 'score'"),
    ("1,-1,1,2,3,4,0.5,7", "line 2: field 'class_id'"),
    ("1,-1,1,2,-3,4,0.5,0", "line 2: field 'width'"),
    ("1,-1,1,x,3,4,0.5,0", r"line 2 \(frame 1\): field .top."),
])
def test_detections_bad_lines(tmp_path, line, match):
    (tmp_path / "C.txt").write_text("1,-1,1,2,3,4,0.5,0\n" + line + "\n")
    with pytest.raises(SceneFormatError, match=match):
        read_detections(tmp_path / "C.txt")


def test_tracks_round_trip(tmp_path):
    d = _dets(3).with_(track_id=np.array([5, 1, 9]), embedding=None, keypoints=None)
    write_tracks(tmp_path / "T.txt", [(2, d), (3, Detections.empty())])
    t = read_tracks(tmp_path / "T.txt")
    assert t.frame(2, with_ids=True).track_id.tolist() == [5, 1, 9]


def test_empty_detection_file(tmp_path):
    (tmp_path / "E.txt").write_text("")
    t = read_detections(tmp_path / "E.txt")
    assert len(t) == 0 and t.frames == [] and len(t.frame(0)) == 0


# ----------------------------------------------------------------------------------------- scene


def test_scene_open_and_inspect(tmp_path):
    root = make_scene(tmp_path / "s", frames=3)
    with DepthWriter(root / "depth_maps" / "Camera.h5") as w:
        for f in range(3):
            w.write(f, np.full((180, 320), 5000, np.uint16))
    sc = Scene.open(root)
    assert sc.camera_ids == ["Camera", "Camera_01", "Camera_02"]
    info = sc.inspect()
    assert info["gt_frames"] == 3 and info["objects_per_class"] == {"Person": 2, "Forklift": 1}
    cams = {c["id"]: c for c in info["cameras"]}
    assert cams["Camera"]["depth_frames"] == 3 and cams["Camera_01"]["depth_frames"] == 0
    assert any("Camera_01: no depth" in p for p in info["problems"])


def test_inspect_cli_json(tmp_path, capsys):
    from mtmc3d.cli import main

    root = make_scene(tmp_path / "s", frames=2)
    rc = main(["inspect", str(root), "--json", "-"])
    info = json.loads(capsys.readouterr().out)
    assert rc == (1 if info["problems"] else 0)
    assert {"cameras", "gt_frames", "objects_per_class"} <= set(info)
    assert info["cameras"][0]["width"] == 320 and "video_frames" in info["cameras"][0]
    assert main(["inspect", str(tmp_path / "missing")]) == 2


def test_scene_missing_calibration(tmp_path):
    (tmp_path / "s").mkdir()
    with pytest.raises(SceneFormatError, match="calibration"):
        Scene.open(tmp_path / "s")


def test_video_round_trip_random_access(tmp_path):
    from mtmc3d.io.video import VideoReader, VideoWriter

    frames = [np.full((48, 64, 3), 20 * i, np.uint8) for i in range(6)]
    with VideoWriter(tmp_path / "Camera.mp4", fps=30, size=(64, 48)) as w:
        for f in frames:
            w.write(f)
    with VideoReader(tmp_path / "Camera.mp4") as r:
        assert r.frame_count == 6 and r.size == (64, 48)
        assert abs(float(r.read(4).mean()) - 80) < 6
        assert abs(float(r.read(1).mean()) - 20) < 6
        assert len(list(r)) == 6
        with pytest.raises(SceneFormatError, match="frame 10"):
            r.read(10)
    with pytest.raises(SceneFormatError, match="not found"):
        VideoReader(tmp_path / "none.mp4")
