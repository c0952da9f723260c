"""The two 2D file layouts (mtmc3d 8 fields, MOTChallenge 10 fields): round trips, streaming, TrackEval's loader."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import Detections
from mtmc3d.eval.eval2d import Boxes2DTable, evaluate_2d, track_table
from mtmc3d.io.detstream import DetectionStream, open_detections
from mtmc3d.io.motdet import MOT_CLASS, read_detections, read_tracks, write_detections, write_tracks

SEQ = "Camera_01"


def _stream(rng: np.random.Generator, frames: int, with_ids: bool) -> list[tuple[int, Detections]]:
    out = []
    for f in range(frames):
        n = int(rng.integers(0, 5))
        xy = rng.uniform(0, 500, (n, 2))
        out.append((f, Detections(xyxy=np.c_[xy, xy + rng.uniform(5, 80, (n, 2))], score=rng.uniform(0, 1, n),
                                  class_id=rng.integers(0, 6, n),
                                  track_id=rng.integers(1, 9, n) if with_ids else None)))
    return out


@pytest.mark.parametrize("fmt", ["mtmc3d", "mot"])
def test_layouts_round_trip_table_and_stream(tmp_path, fmt):
    pairs = _stream(np.random.default_rng(3), 40, with_ids=False)
    p = tmp_path / f"{SEQ}.txt"
    write_detections(p, pairs, fmt=fmt)
    first = p.read_text().splitlines()[0].split(",")
    assert len(first) == (8 if fmt == "mtmc3d" else 10)
    if fmt == "mot":
        assert first[1] == "-1" and first[7:] == ["-1", "-1", "-1"]
    table = read_detections(p)
    stream = open_detections(p, window=3)
    assert isinstance(stream, DetectionStream)
    for f, d in pairs:
        for got in (table.frame(f), stream.frame(f)):
            np.testing.assert_allclose(got.xyxy, d.xyxy, atol=0.011)
            np.testing.assert_allclose(got.score, d.score, atol=1e-5)
            want = d.class_id if fmt == "mtmc3d" else np.full(len(d), MOT_CLASS)
            np.testing.assert_array_equal(got.class_id, want)


def test_tracks_mot_ids_read_back(tmp_path):
    pairs = _stream(np.random.default_rng(4), 10, with_ids=True)
    p = tmp_path / "t.txt"
    write_tracks(p, pairs, fmt="mot")
    t = read_tracks(p)
    np.testing.assert_array_equal(t.ids, np.concatenate([d.track_id for _, d in pairs]))


def test_public_mot_detections_and_mixed_layouts(tmp_path):
    # a MOT17 public-detection line (world x, y, z = -1) is read as a Person detection
    p = tmp_path / "det.txt"
    p.write_text("1,-1,10.5,20,30,60,0.9,-1,-1,-1\n2,-1,11,21,30,60,0.8,-1,-1,-1\n")
    d = open_detections(p).frame(1)
    np.testing.assert_allclose(d.xyxy, [[11, 21, 41, 81]])
    assert d.class_id.tolist() == [MOT_CLASS]
    p.write_text("1,-1,10,20,30,60,0.9,-1,-1,-1\n2,-1,11,21,30,60,0.8,3\n")
    for reader in (read_detections, open_detections):
        with pytest.raises(SceneFormatError, match=r"line 2: expected 10 comma-separated fields"):
            reader(p)
    with pytest.raises(ValueError, match="expected one of mtmc3d, mot"):
        write_tracks(tmp_path / "x.txt", [], fmt="csv")


def _trackeval_case(tmp_path, fmt: str):
    """GT (integer boxes, MOT GT layout) and noisy multi-class tracks with id switches, as TrackEval folders."""
    rng = np.random.default_rng(11)
    frames, objects = 30, 5
    start = rng.integers(0, 300, (objects, 2))
    gt_rows, pairs = [], []
    for f in range(frames):
        ids = np.flatnonzero((np.arange(objects) + f) % 7 != 0) + 1  # some occlusion
        xy = start[ids - 1] + 4 * f
        box = np.c_[xy, xy + [40, 90]].astype(np.float64)
        gt_rows += [(f + 1, i, *b[:2], *(b[2:] - b[:2]), 1, 1, 1.0) for i, b in zip(ids, box, strict=True)]
        keep = rng.random(len(ids)) < 0.85
        tid = ids[keep] + 10 * (f >= 15)  # every track switches id half-way
        pairs.append((f, Detections(xyxy=box[keep] + rng.normal(0, 4, (int(keep.sum()), 4)),
                                    score=np.full(int(keep.sum()), 0.9), class_id=rng.integers(0, 6, int(keep.sum())),
                                    track_id=tid)))
    gt_dir = tmp_path / "gt" / SEQ / "gt"
    gt_dir.mkdir(parents=True)
    np.savetxt(gt_dir / "gt.txt", np.array(gt_rows), fmt="%d,%d,%.0f,%.0f,%.0f,%.0f,%d,%d,%.1f")
    trk = tmp_path / "trackers" / "ours" / "data" / f"{SEQ}.txt"
    write_tracks(trk, pairs, fmt=fmt)
    gt = Boxes2DTable(np.array([r[0] - 1 for r in gt_rows]), np.array([r[1] for r in gt_rows]),
                      np.array([[r[2], r[3], r[2] + r[4], r[3] + r[5]] for r in gt_rows], dtype=np.float64))
    return frames, gt, trk


def _trackeval_dataset(trackeval, tmp_path, frames: int):
    return trackeval.datasets.MotChallenge2DBox({
        "GT_FOLDER": str(tmp_path / "gt"), "TRACKERS_FOLDER": str(tmp_path / "trackers"),
        "TRACKERS_TO_EVAL": ["ours"], "SEQ_INFO": {SEQ: frames}, "SKIP_SPLIT_FOL": True, "PRINT_CONFIG": False})


def test_mot_tracks_through_trackevals_loader(tmp_path):
    trackeval = pytest.importorskip("trackeval")
    frames, gt, trk = _trackeval_case(tmp_path, "mot")
    ds = _trackeval_dataset(trackeval, tmp_path, frames)
    data = ds.get_preprocessed_seq_data(ds.get_raw_seq_data("ours", SEQ), "pedestrian")
    ref = trackeval.metrics.HOTA().eval_sequence(data)
    ours = evaluate_2d({SEQ: gt}, {SEQ: track_table(read_tracks(trk))}).per_camera[SEQ]
    assert 0.2 < ours["HOTA"] < 0.9  # neither trivial nor perfect: ids switch, boxes are noisy and missed
    for k in ("HOTA", "DetA", "AssA", "LocA"):
        assert ours[k] == pytest.approx(float(np.mean(ref[k])), abs=1e-9), k


def test_mtmc3d_layout_is_what_trackeval_rejects(tmp_path):
    """Why ``mot`` exists: the 8-field layout's 0-based classes in field 8 are non-pedestrian classes to TrackEval."""
    trackeval = pytest.importorskip("trackeval")
    frames, _, _ = _trackeval_case(tmp_path, "mtmc3d")
    ds = _trackeval_dataset(trackeval, tmp_path, frames)
    with pytest.raises(trackeval.utils.TrackEvalException, match="Non pedestrian class"):
        ds.get_preprocessed_seq_data(ds.get_raw_seq_data("ours", SEQ), "pedestrian")


def test_sct_command_writes_mot_and_reads_it_back(tmp_path):
    from mtmc3d.cli import main

    dets = tmp_path / "dets"
    write_detections(dets / f"{SEQ}.txt", _stream(np.random.default_rng(5), 20, with_ids=False))
    assert main(["sct", str(dets), "-o", str(tmp_path / "mot"), "--format", "mot", "--no-progress"]) == 0
    assert main(["sct", str(dets), "-o", str(tmp_path / "ours"), "--no-progress"]) == 0
    lines = (tmp_path / "mot" / f"{SEQ}.txt").read_text().splitlines()
    assert lines and all(len(s.split(",")) == 10 and s.endswith(",-1,-1,-1") for s in lines)
    mot, ours = read_tracks(tmp_path / "mot" / f"{SEQ}.txt"), read_tracks(tmp_path / "ours" / f"{SEQ}.txt")
    np.testing.assert_array_equal(mot.ids, ours.ids)
    np.testing.assert_array_equal(mot.xyxy, ours.xyxy)
