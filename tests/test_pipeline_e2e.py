"""End to end: a tiny simulated scene through ``track`` and ``eval``, causality, determinism, outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mtmc3d.cli import main
from mtmc3d.config import load_config
from mtmc3d.io.motdet import read_tracks
from mtmc3d.io.scene import Scene
from mtmc3d.io.submission import read_submission
from mtmc3d.pipeline import Pipeline

pytestmark = pytest.mark.slow  # the module's scene fixture takes seconds; `pytest -m 'not slow'` skips it

# The official 3D HOTA of the default system on the tiny preset (seed 3, medium detection noise) when this
# test was written; a change of more than the tolerance means the tracker's behaviour changed.
# the default system, and the paper's (--preset paper; 53.67 before the built-in priors got heading axes
# consistent with their sizes)
# default: 67.51 before the depth masks from the dominant near peak (lift.mode_fraction 0.9) and rigid_size_cv
# 0.02, 64.80 before the still walkers' yaw and the refitted heading, 64.01 before the track state was on
STORED_HOTA = {"default": 68.69, "paper": 59.40}
TOLERANCE = 0.5


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from mtmc3d.sim.generate import generate_scene, preset_config

    return generate_scene(tmp_path_factory.mktemp("e2e") / "Warehouse_003", preset_config("tiny"))


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_track_then_eval_matches_stored_score(tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                              preset: str):
    out = tmp_path / "track1.txt"
    assert main(["track", str(tiny), "-o", str(out), "--no-progress", "--preset", preset]) == 0
    sub = read_submission(out)
    assert len(sub) > 0 and set(sub.scene_id.tolist()) == {3}  # scene id from the folder name
    assert np.isfinite(sub.centre).all() and (sub.size > 0).all()
    capsys.readouterr()
    assert main(["eval", "--gt", str(tiny / "ground_truth.json"), "--scene-id", "3", "--pred", str(out),
                 "--json", str(tmp_path / "scores.json")]) == 0
    text = capsys.readouterr().out
    assert "HOTA=" in text.splitlines()[-1]
    scores = json.loads((tmp_path / "scores.json").read_text())
    assert abs(scores["final"]["HOTA"] - STORED_HOTA[preset]) < TOLERANCE, scores["final"]


def test_same_input_same_bytes(tiny: Path, tmp_path: Path):
    for name in ("a.txt", "b.txt"):
        assert main(["track", str(tiny), "-o", str(tmp_path / name), "--no-progress"]) == 0
    assert (tmp_path / "a.txt").read_bytes() == (tmp_path / "b.txt").read_bytes()


def test_online_causality(tiny: Path):
    """The boxes of frames < 30 do not depend on whether frames >= 30 exist."""
    scene = Scene.open(tiny)
    cfg = load_config()
    with Pipeline(cfg, scene, tiny / "detections") as full:
        full_out = [full.step(f).boxes for f in range(60)]
    with Pipeline(cfg, scene, tiny / "detections") as short:
        short_out = [short.step(f).boxes for f in range(30)]
    for a, b in zip(full_out[:30], short_out, strict=True):
        assert np.array_equal(a.track_id, b.track_id) and np.array_equal(a.centre, b.centre)
    with Pipeline(cfg, scene, tiny / "detections") as p, pytest.raises(ValueError, match="increasing"):
        p.step(5)
        p.step(5)


def test_intermediate_outputs_and_frames(tiny: Path, tmp_path: Path):
    args = ["track", str(tiny), "-o", str(tmp_path / "t.txt"), "--frames", "10:40", "--no-progress",
            "--sct-out", str(tmp_path / "sct"), "--mtmc-out", str(tmp_path / "mtmc"), "--scene-id", "9",
            "--json", str(tmp_path / "timings.json")]
    assert main(args) == 0
    sub = read_submission(tmp_path / "t.txt")
    assert sub.frame.min() >= 10 and sub.frame.max() < 40 and set(sub.scene_id.tolist()) == {9}
    for cam in Scene.open(tiny).camera_ids:
        sct = read_tracks(tmp_path / "sct" / f"{cam}.txt")
        mtmc = read_tracks(tmp_path / "mtmc" / f"{cam}.txt")
        assert len(sct) >= len(mtmc) > 0
        # every (frame, global id) a camera's track file shows is a box of the submission in that frame
        boxes = set(zip(sub.frame.tolist(), sub.object_id.tolist(), strict=True))
        assert set(zip(mtmc.frame_of_row.tolist(), mtmc.ids.tolist(), strict=True)) <= boxes
    timings = json.loads((tmp_path / "timings.json").read_text())
    assert timings["frames"] == 30 and {"sct", "mtmc", "lift"} <= set(timings["seconds"])


@pytest.mark.parametrize("overrides", [
    ["mtmc.temporal=hungarian", "lift.mode=baseline"],
    ["lift.segmenter=oracle"],
    ["lift.segmenter=box", "lift.yaw_refine=false"],
    ["sct.method=sort", "perception.embedder=none"],
])
def test_config_variants_run(tiny: Path, tmp_path: Path, overrides: list[str]):
    argv = ["track", str(tiny), "-o", str(tmp_path / "v.txt"), "--no-progress", "--frames", "0:25"]
    for o in overrides:
        argv += ["--set", o]
    assert main(argv) == 0
    sub = read_submission(tmp_path / "v.txt")
    assert len(sub) > 0 and np.isfinite(sub.as_matrix()).all()


def test_bad_inputs_are_clear(tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    assert main(["track", str(tiny), "-o", str(tmp_path / "x.txt"), "--detections", str(tmp_path / "none"),
                 "--no-progress"]) == 2
    assert "detections folder not found" in capsys.readouterr().err
    assert main(["track", str(tiny), "-o", str(tmp_path / "x.txt"), "--set", "mtmc.temporal=greedy"]) == 2
    assert "mtmc.temporal" in capsys.readouterr().err
    assert not (tmp_path / "x.txt").exists()


def test_ablate_json(tiny: Path, tmp_path: Path):
    assert main(["ablate", str(tiny), "--frames", "0:30", "--no-progress", "--json", str(tmp_path / "a.json"),
                 "--out", str(tmp_path / "rows")]) == 0
    doc = json.loads((tmp_path / "a.json").read_text())
    names = [r["name"] for r in doc["rows"]]
    assert names == ["Baseline", "+ MOT ID Consistency", "+ Late 3D Aggregation", "+ Yaw Refinement",
                     "+ surface centre, rigid sizes", "+ footprint yaw when still", "+ 2D-box yaw, held yaw",
                     "+ depth positions", "+ line-fit heading", "+ same-class fusion", "+ border-cut views",
                     "+ box-edge position check", "+ height-scaled sizes", "+ cluster near the track",
                     "+ far clusters not used", "+ track state", "+ unfitted boxes from the filter",
                     "+ far face of bottom-cut low objects", "+ border-cut views in the box fit",
                     "+ surface depth learned on the scene", "+ output speed bound",
                     "+ still walkers' yaw from their spread",
                     "+ heading refitted between samples",
                     "+ moving vehicles' yaw from their footprint",
                     "+ moving low vehicles' yaw from their spread",
                     "+ left-out views rejoin their track",
                     "+ heading from the fitted centres too",
                     "+ lost tracks re-matched within their class",
                     "+ measured heights where footprints do not scale",
                     "+ depth masks from the dominant near peak",
                     "+ merged views stay with their track",
                     "+ lost tracks' radius at their class's top speed",
                     "+ ReID views at the same place cluster",
                     "+ no coasting of tracks whose views another holds",
                     "+ hidden bottoms placed from the top edge",
                     "+ one camera's two detections never fused",
                     "+ lost tracks re-matched at their place (classic descriptor)",
                     "+ 2D-box yaw scored at the box fitted at each yaw",
                     "+ 2D-box yaw held unless clearly beaten",
                     "+ rare legged classes' surface depth pooled (default)",
                     "+ offline: alternating ids merged", "+ relinked across gaps",
                     "+ smoothed centre and yaw",
                     "+ one size per track", "+ short gaps filled", "+ confirmation delay",
                     "+ unseen still held", "+ one-camera view bias (offline)",
                     "+ turns in place at stops", "+ stops told then held turned on",
                     "+ the motion heading's lag taken out",
                     "+ moves into / out of the views carried on unseen"]
    for r in doc["rows"]:
        assert {"HOTA", "DetA", "AssA", "LocA"} <= set(r) and Path(r["submission"]).is_file()


def test_ablation_rows_in_worker_processes_give_the_same_submissions(tiny: Path, tmp_path: Path):
    from mtmc3d.apps.ablation import BEYOND_ROWS, TABLE2_ROWS, run_ablation
    from mtmc3d.config import PipelineConfig
    from mtmc3d.pipeline import track_scene

    rows = (TABLE2_ROWS[0], TABLE2_ROWS[-1], BEYOND_ROWS[-1])
    seen: list[str] = []
    one = run_ablation(PipelineConfig(), tiny, tmp_path / "one", frames=range(30), rows=rows, progress=False)
    two = run_ablation(PipelineConfig(), tiny, tmp_path / "two", frames=range(30), rows=rows, progress=False,
                       workers=2, on_row=lambda r: seen.append(r["name"]))
    assert seen == [r.name for r in rows]  # reported in row order
    for a, b in zip(one, two, strict=True):
        assert Path(a["submission"]).read_bytes() == Path(b["submission"]).read_bytes()
        assert a["HOTA"] == b["HOTA"]
    for row, a in zip(rows, one, strict=True):  # the rows shared their front: each is the bytes of its run alone
        alone = tmp_path / f"alone_{row.slug}.txt"
        track_scene(PipelineConfig().with_overrides(row.overrides), tiny, alone, frames=range(30),
                    progress=False)
        assert alone.read_bytes() == Path(a["submission"]).read_bytes()


def test_demo_quick(tmp_path: Path):
    import re

    from mtmc3d.apps.demo import QUICK_NOTE, run_demo

    lines: list[str] = []
    report = run_demo(tmp_path / "demo", quick=True, workers=1, progress=False, log=lines.append)
    html = report.read_text()
    assert "Metrics" in html and "+ Yaw Refinement" in html
    for ref in re.findall(r'(?:src|href)="([^"#:]+)"', html):
        assert (report.parent / ref).exists(), ref
    assert (tmp_path / "demo" / "priors.json").is_file()
    # learned from the training scene's calibration and visible boxes too: the box edges' offsets
    from mtmc3d.lift.priors import ClassPriors
    learned = ClassPriors.load(tmp_path / "demo" / "priors.json")
    assert np.isfinite(learned.edge_offset[0]).all() and np.isfinite(learned.box_yaw_error[0])
    # a smoke test that says so, in the log (before the table) and in the report
    assert f"note: {QUICK_NOTE}" in lines and QUICK_NOTE.split(":")[0] in html
    assert "--set lift.yaw_refine=false" in html and "yaw_refine=False" not in html
    # the announced object count is the ground truth's, and the scene id is the one track / eval give it
    scene = tmp_path / "demo" / "scene"
    gt = read_submission_gt(scene)
    announced = int(re.search(r"ground truth: (\d+) objects", "\n".join(lines)).group(1))
    assert announced == len(set(zip(gt.class_id.tolist(), gt.object_id.tolist(), strict=True)))
    from mtmc3d.apps.ablation import BEYOND_ROWS
    sub = tmp_path / "demo" / "rows" / f"{BEYOND_ROWS[-1].slug}.txt"  # the default's row
    assert set(read_submission(sub).scene_id.tolist()) == {0}
    assert main(["eval", "--gt", str(scene), "--pred", str(sub)]) == 0


def read_submission_gt(scene: Path):
    from mtmc3d.eval.aic25 import load_ground_truth_table

    return load_ground_truth_table(scene / "ground_truth.json", 0)


def test_frames_window_is_what_eval_scores(tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "part.txt"
    assert main(["track", str(tiny), "-o", str(out), "--frames", "0:20", "--no-progress", "--eval",
                 "--json", str(tmp_path / "run.json")]) == 0
    text = capsys.readouterr().out
    assert "scored frames 0 <= f < 20 only" in text
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["eval"]["config"]["max_frame"] == 20 and run["scene_id"] == 3
    # the same numbers as scoring the 20 frames by hand, and not those of the whole ground truth
    assert main(["eval", "--gt", str(tiny), "--pred", str(out), "--max-frame", "20"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == text.splitlines()[-1]
    assert main(["eval", "--gt", str(tiny), "--pred", str(out)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] != text.splitlines()[-1]


def test_one_scene_id_story(tiny: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]):
    out = tmp_path / "t.txt"
    assert main(["track", str(tiny), "-o", str(out), "--frames", "0:10", "--no-progress"]) == 0
    assert "scene id 3 (from the folder name 'Warehouse_003'" in capfd.readouterr().out
    # eval on the folder track read takes the same id without --scene-id, and says which
    assert main(["eval", "--gt", str(tiny / "ground_truth.json"), "--pred", str(out)]) == 0
    assert "scene id 3" in capfd.readouterr().err
    # an id that the submission does not hold: one line, exit 2, no Python warning and no table of zeros
    assert main(["eval", "--gt", str(tiny), "--pred", str(out), "--scene-id", "4"]) == 2
    cap = capfd.readouterr()
    assert cap.out == ""
    assert cap.err.count("\n") == 1 and "holds scene id(s) 3, but the ground truth is read as scene id 4" in cap.err
    assert "Warning" not in cap.err
    # a text GT without the id asked for
    assert main(["eval", "--gt", str(out), "--pred", str(out), "--scene-id", "5"]) == 2
    assert "no ground-truth rows" in capfd.readouterr().err


def test_inspect_fails_on_problems_and_keeps_ffmpeg_quiet(tiny: Path, tmp_path: Path,
                                                          capfd: pytest.CaptureFixture[str]):
    import shutil

    scene = tmp_path / "Warehouse_003"
    shutil.copytree(tiny, scene)
    assert main(["inspect", str(scene)]) == 0
    capfd.readouterr()
    cams = Scene.open(scene).camera_ids
    video = scene / "videos" / f"{cams[0]}.mp4"
    video.write_bytes(video.read_bytes()[:200])  # truncated: no moov atom
    (scene / "depth_maps" / f"{cams[1]}.h5").unlink()
    assert main(["inspect", str(scene)]) == 1
    cap = capfd.readouterr()
    problems = [ln for ln in cap.out.splitlines() if ln.startswith("problem:")]
    assert any(str(video) in p for p in problems) and any("no depth file" in p for p in problems)
    assert cap.err.splitlines() == [f"mtmc3d inspect: 2 problem(s) found in {scene}"]  # nothing from ffmpeg
    assert main(["inspect", str(scene), "--json", "-"]) == 1
    assert len(json.loads(capfd.readouterr().out)["problems"]) == 2


@pytest.mark.parametrize("embeddings, which, kept", [("files", "classic", 0.0), ("classic", "classic", 0.3),
                                                     ("files", "any", 0.3), ("classic", "any", 0.3)])
def test_same_place_clustering_overrides_the_appearance_sources_it_names(tiny: Path, embeddings: str, which: str,
                                                                          kept: float):
    """``same_place_appearance = classic`` (paper preset) keeps ReID embeddings deciding; ``any`` (default)
    lets views at the same place cluster whatever the source."""
    from mtmc3d.config import PipelineConfig
    from mtmc3d.io.scene import Scene
    from mtmc3d.pipeline import Pipeline

    cfg = PipelineConfig().with_overrides({"perception.embedder": embeddings, "mtmc.same_place_distance": 0.3,
                                           "mtmc.same_place_appearance": which})
    with Pipeline(cfg, Scene.open(tiny)) as pipe:
        assert pipe.sources.embed_mode == embeddings
        assert pipe.mtmc.config.same_place_distance == kept
        # the lost tracks' re-match at their place: the classic descriptor only, whatever same_place_appearance
        assert pipe.mtmc.config.lost_same_place == (0.5 if embeddings == "classic" else 0.0)
