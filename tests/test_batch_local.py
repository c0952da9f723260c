"""``run_batch`` / ``mtmc3d batch`` on the local process pool: merge order and scene ids, failure isolation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mtmc3d.batch.runner import run_batch
from test_batch_scenes import TIMEOUT, copy_detections, corrupt, reference, tiny_scenes  # noqa: F401  (fixtures)

pytestmark = pytest.mark.slow  # the module's scene fixture takes seconds; `pytest -m 'not slow'` skips it


def test_all_scenes_merge_in_scene_id_order_with_their_ids(reference) -> None:  # noqa: F811
    out, res, seen = reference
    assert res.ok and all(s.state in ("done", "skipped") for s in res.scenes)
    assert sorted(s.name for s in seen) == ["scene_001", "scene_002", "scene_003"]
    parts = [(out / "scenes" / f"scene_00{k}.txt").read_bytes() for k in (1, 2, 3)]
    assert all(parts)
    assert (out / "track1.txt").read_bytes() == b"".join(parts)
    for k, part in enumerate(parts, start=1):
        assert {line.split()[0] for line in part.decode().splitlines()} == {str(k)}
    status = json.loads((out / "scenes" / "scene_002.json").read_text())
    assert status["state"] == "done" and status["scene_id"] == 2 and status["rows"] == res.scenes[1].rows
    # the scenes have ground truth: the merged submission is scored with the official protocol
    assert res.evaluation is not None and set(res.evaluation.per_scene) == {1, 2, 3}
    assert 0.0 < res.evaluation.final["HOTA"] <= 1.0
    assert (out / "eval.json").is_file()


def test_corrupt_scene_fails_alone_with_a_clear_message(tiny_scenes, reference, tmp_path: Path) -> None:  # noqa: F811
    ref_out, _, _ = reference
    det = copy_detections(tiny_scenes, tmp_path / "dets")
    bad = corrupt(det, "scene_002")
    res = run_batch(tiny_scenes, det, tmp_path / "out", workers=2, timeout=TIMEOUT, evaluate=False)
    states = {s.name: s.state for s in res.scenes}
    assert states == {"scene_001": "done", "scene_002": "failed", "scene_003": "done"}
    err = res.failed[0].error
    assert err.type == "SceneFormatError"
    assert str(bad) in err.message and "line 3" in err.message
    assert "SceneFormatError" in err.traceback
    status = json.loads((tmp_path / "out" / "scenes" / "scene_002.json").read_text())
    assert status["state"] == "failed" and status["error"]["type"] == "SceneFormatError"
    ref = {k: (ref_out / "scenes" / f"scene_00{k}.txt").read_bytes() for k in (1, 3)}
    assert (tmp_path / "out" / "track1.txt").read_bytes() == ref[1] + ref[3]


def test_batch_command_reports_each_scene_and_fails_with_status_1(tiny_scenes, tmp_path: Path,  # noqa: F811
                                                                  capsys: pytest.CaptureFixture) -> None:
    from mtmc3d.cli import main

    det = copy_detections(tiny_scenes, tmp_path / "dets")
    corrupt(det, "scene_003", camera="Camera")
    args = ["batch", str(tiny_scenes[0].parent), "--detections-root", str(det), "-o", str(tmp_path / "out"),
            "--workers", "2", "--no-eval", "--frames", "0:6", "--timeout", str(TIMEOUT)]
    assert main(args) == 1
    cap = capsys.readouterr()
    lines = [ln for ln in cap.out.splitlines() if ln.startswith("[")]
    assert len(lines) == 3 and sum("done, 6 frames" in ln for ln in lines) == 2
    assert any("scene_003 (scene 3): FAILED: SceneFormatError" in ln for ln in lines)
    assert "scene_003 failed" in cap.err and "line 3" in cap.err
    assert "merged 2/3 scenes" in cap.out
    rows = (tmp_path / "out" / "track1.txt").read_text().splitlines()
    assert rows and {r.split()[0] for r in rows} == {"1", "2"} and {int(r.split()[3]) for r in rows} <= set(range(6))


def test_bad_ground_truth_is_reported_without_losing_the_submission(tiny_scenes, reference, tmp_path: Path) -> None:  # noqa: F811
    import shutil

    ref_out, _, _ = reference
    scenes = []
    for s in tiny_scenes[:2]:
        shutil.copytree(s, tmp_path / "scenes" / s.name)
        scenes.append(tmp_path / "scenes" / s.name)
    (scenes[1] / "ground_truth.json").write_text('{"0": [{"object type": "Person"}]}')
    out = tmp_path / "out"
    res = run_batch(scenes, None, out, workers=2, timeout=TIMEOUT)
    assert res.ok and res.evaluation is None
    assert res.evaluation_error and "ground_truth.json" in res.evaluation_error
    assert (out / "track1.txt").read_bytes() == b"".join(
        (ref_out / "scenes" / f"{n}.txt").read_bytes() for n in ("scene_001", "scene_002"))


def test_frames_window_is_what_the_batch_scores(tiny_scenes, tmp_path: Path) -> None:  # noqa: F811
    import numpy as np

    from mtmc3d.eval.aic25 import evaluate_aic25, load_ground_truth_table
    from mtmc3d.io.submission import BoxTable, read_submission

    res = run_batch(tiny_scenes, None, tmp_path / "out", workers=2, timeout=TIMEOUT, frames=(0, 6))
    assert res.ok and res.evaluation is not None
    gt = BoxTable.concat([load_ground_truth_table(s / "ground_truth.json", k)
                          for k, s in enumerate(tiny_scenes, start=1)])
    inside = gt[gt.frame < 6]
    assert 0 < len(inside) < len(gt)
    pred = read_submission(res.submission)
    want = evaluate_aic25(inside, pred)
    assert res.evaluation.per_class.keys() == want.per_class.keys()
    for key, v in want.per_class.items():
        assert res.evaluation.per_class[key]["GT_rows"] == v["GT_rows"]
    assert np.isclose(res.evaluation.final["HOTA"], want.final["HOTA"])
    assert not np.isclose(res.evaluation.final["HOTA"], evaluate_aic25(gt, pred).final["HOTA"])
