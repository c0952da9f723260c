"""2D evaluation: per camera, combined, multi-camera id consistency, CLI, TrackEval cross-check."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.cli import main
from mtmc3d.core.types import Boxes3D, Detections
from mtmc3d.eval.eval2d import Boxes2DTable, evaluate_2d, gt_2d_tables
from mtmc3d.geometry.boxes import iou_2d_xyxy
from mtmc3d.io.ground_truth import GTFrame, write_ground_truth
from mtmc3d.io.motdet import write_tracks

CAMS = ("Camera", "Camera_01")


def make_gt(rng: np.random.Generator, frames: int = 12, objects: int = 4) -> list[tuple[int, GTFrame]]:
    start = rng.uniform(50, 400, (objects, 2))
    out = []
    for f in range(frames):
        ids = np.arange(1, objects + 1)
        b = Boxes3D(centre=np.c_[rng.uniform(0, 5, (objects, 2)), np.full(objects, 0.9)],
                    size=np.tile([0.6, 0.5, 1.8], (objects, 1)), yaw=np.zeros(objects),
                    class_id=np.zeros(objects, dtype=np.int64), track_id=ids)
        vis = {}
        for k, cam in enumerate(CAMS):
            xy = start + 3.0 * f + 40 * k
            seen = ids[(ids + f + k) % 5 != 0]  # some occlusion
            sel = seen - 1
            vis[cam] = (seen, np.c_[xy[sel], xy[sel] + [30, 80]])
        out.append((f, GTFrame(boxes=b, visible=vis)))
    return out


def tracks_from_gt(gt: dict[str, Boxes2DTable], rng: np.random.Generator, noise: float = 0.0,
                   id_offset_per_camera: int = 0) -> dict[str, Boxes2DTable]:
    out = {}
    for k, (cam, t) in enumerate(gt.items()):
        out[cam] = Boxes2DTable(t.frame.copy(), t.ids + k * id_offset_per_camera,
                                t.xyxy + rng.normal(0, noise, t.xyxy.shape))
    return out


@pytest.fixture()
def gt_frames():
    return make_gt(np.random.default_rng(0))


def test_perfect_and_multi_camera_consistency(gt_frames):
    gt = gt_2d_tables(gt_frames)
    assert set(gt) == set(CAMS)
    rng = np.random.default_rng(1)
    r = evaluate_2d(gt, tracks_from_gt(gt, rng), multi_camera=True)
    for v in [*r.per_camera.values(), r.combined, r.multi_camera]:
        assert v["HOTA"] == pytest.approx(1.0) and v["IDF1"] == pytest.approx(1.0)
    # per camera perfect, but ids differ across cameras: the multi-camera association drops
    r2 = evaluate_2d(gt, tracks_from_gt(gt, rng, id_offset_per_camera=100), multi_camera=True)
    assert r2.combined["HOTA"] == pytest.approx(1.0)
    assert r2.multi_camera["AssA"] < 0.6 and r2.multi_camera["DetA"] == pytest.approx(1.0)


def test_per_camera_matches_trackeval(gt_frames):
    trackeval = pytest.importorskip("trackeval")
    gt = gt_2d_tables(gt_frames)
    pred = tracks_from_gt(gt, np.random.default_rng(2), noise=6.0)
    pred = {c: Boxes2DTable(t.frame, t.ids + 10 * (t.frame // 5), t.xyxy) for c, t in pred.items()}
    r = evaluate_2d(gt, pred)
    for cam in CAMS:
        g, p = gt[cam], pred[cam]
        ug, up = np.unique(g.ids), np.unique(p.ids)
        data = {"gt_ids": [], "tracker_ids": [], "similarity_scores": []}
        for f in range(12):
            gm, pm = g.frame == f, p.frame == f
            data["gt_ids"].append(np.searchsorted(ug, g.ids[gm]))
            data["tracker_ids"].append(np.searchsorted(up, p.ids[pm]))
            data["similarity_scores"].append(iou_2d_xyxy(g.xyxy[gm], p.xyxy[pm]))
        data.update(num_timesteps=12, num_gt_ids=ug.size, num_tracker_ids=up.size, num_gt_dets=len(g.ids),
                    num_tracker_dets=len(p.ids), seq=cam)
        ref = trackeval.metrics.HOTA().eval_sequence(data)
        for k in ("HOTA", "DetA", "AssA", "LocA"):
            assert r.per_camera[cam][k] == pytest.approx(float(np.mean(ref[k])), abs=1e-9)


def test_missing_camera_and_empty(gt_frames):
    gt = gt_2d_tables(gt_frames)
    pred = tracks_from_gt(gt, np.random.default_rng(0))
    del pred["Camera_01"]
    r = evaluate_2d(gt, pred)
    assert r.skipped == ["Camera_01: no prediction file"]
    with pytest.warns(UserWarning, match="every score is 0"):
        r = evaluate_2d(gt, {})
    assert r.combined["HOTA"] == 0.0


def _write_scene(tmp_path, gt_frames, pred: dict[str, Boxes2DTable]):
    write_ground_truth(tmp_path / "ground_truth.json", gt_frames)
    tdir = tmp_path / "tracks"
    for cam, t in pred.items():
        per_frame = []
        for f in np.unique(t.frame):
            m = t.frame == f
            per_frame.append((int(f), Detections(xyxy=t.xyxy[m], score=np.ones(m.sum()),
                                                 class_id=np.zeros(m.sum(), dtype=np.int64), track_id=t.ids[m])))
        write_tracks(tdir / f"{cam}.txt", per_frame)
    return tdir


def test_eval2d_cli(gt_frames, tmp_path, capsys):
    gt = gt_2d_tables(gt_frames)
    tdir = _write_scene(tmp_path, gt_frames, tracks_from_gt(gt, np.random.default_rng(0)))
    rc = main(["eval2d", "--gt", str(tmp_path), "--pred", str(tdir), "--multi-camera", "--json",
               str(tmp_path / "o.json")])
    out = capsys.readouterr().out
    assert rc == 0
    assert out.strip().splitlines()[-1] == "HOTA=100.00 DetA=100.00 AssA=100.00 LocA=100.00"
    assert "COMBINED" in out and "MULTI-CAMERA" in out
    import json

    d = json.loads((tmp_path / "o.json").read_text())
    assert d["combined"]["HOTA"] == pytest.approx(100.0) and d["multi_camera"]["IDF1"] == pytest.approx(100.0)
    assert set(d["per_camera"]) == set(CAMS)


def test_eval_cli_with_json_gt(gt_frames, tmp_path, capsys):
    from mtmc3d.io.ground_truth import read_ground_truth
    from mtmc3d.io.submission import write_submission

    write_ground_truth(tmp_path / "ground_truth.json", gt_frames)
    table = read_ground_truth(tmp_path / "ground_truth.json").to_table(15)
    write_submission(tmp_path / "track1.txt", table)
    rc = main(["eval", "--gt", str(tmp_path / "ground_truth.json"), "--scene-id", "15", "--pred",
               str(tmp_path / "track1.txt"), "--json", str(tmp_path / "e.json")])
    out = capsys.readouterr().out
    assert rc == 0
    assert out.strip().splitlines()[-1] == "HOTA=100.00 DetA=100.00 AssA=100.00 LocA=100.00"
    assert "Person" in out
    rc = main(["eval", "--gt", str(tmp_path / "ground_truth.json"), "--pred", str(tmp_path / "track1.txt")])
    assert rc == 2 and "--scene-id" in capsys.readouterr().err


@pytest.mark.parametrize("line,message", [
    ("15 0 1 0 1 2 3 0.5 0.5 1.8", "expected 11"),
    ("15 6 1 0 1 2 3 0.5 0.5 1.8 0", "class id"),
    ("15 0 1 0 1 2 3 -0.5 0.5 1.8 0", "negative size"),
    ("15 0 1 0 nan 2 3 0.5 0.5 1.8 0", "NaN"),
])
def test_eval_cli_bad_prediction_line(gt_frames, tmp_path, capsys, line, message):
    write_ground_truth(tmp_path / "ground_truth.json", gt_frames)
    (tmp_path / "bad.txt").write_text("15 0 1 0 1 2 0.9 0.5 0.5 1.8 0\n" + line + "\n")
    rc = main(["eval", "--gt", str(tmp_path), "--scene-id", "15", "--pred", str(tmp_path / "bad.txt")])
    err = capsys.readouterr().err
    assert rc == 2 and "line 2" in err and message in err


def test_eval_cli_empty_prediction_file(gt_frames, tmp_path, capsys):
    write_ground_truth(tmp_path / "ground_truth.json", gt_frames)
    (tmp_path / "empty.txt").write_text("")
    rc = main(["eval", "--gt", str(tmp_path), "--scene-id", "3", "--pred", str(tmp_path / "empty.txt")])
    assert rc == 0
    cap = capsys.readouterr()
    assert cap.out.strip().splitlines()[-1] == "HOTA=0.00 DetA=0.00 AssA=0.00 LocA=0.00"
    # the Python warning becomes one line, without a source line
    warned = [ln for ln in cap.err.splitlines() if "every score is 0" in ln]
    assert len(warned) == 1 and warned[0].startswith("mtmc3d eval: warning: evaluate_aic25:")
