"""Resuming a batch: finished scenes are skipped, stale or partial ones recomputed, a dead worker fails alone."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from mtmc3d.batch.runner import plan_tasks, run_batch
from mtmc3d.batch.tasks import SceneTask, is_complete, track_task
from mtmc3d.config import PipelineConfig
from test_batch_scenes import TIMEOUT, reference, tiny_scenes  # noqa: F401  (fixtures)

pytestmark = pytest.mark.slow  # the module's scene fixture takes seconds; `pytest -m 'not slow'` skips it


def die_on_scene_002(task: SceneTask) -> dict:
    """A per-scene function whose worker process dies on one scene (as if killed for memory)."""
    if task.name == "scene_002":
        os._exit(3)
    return track_task(task)


def test_rerun_after_interruption_skips_finished_scenes(tiny_scenes, reference, tmp_path: Path) -> None:  # noqa: F811
    ref_out, _, _ = reference
    out = tmp_path / "out"

    def interrupt(res) -> None:  # Ctrl-C in the parent once the first scene is in
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_batch(tiny_scenes, None, out, workers=1, timeout=TIMEOUT, on_result=interrupt, evaluate=False)
    assert not (out / "track1.txt").exists()
    finished = sorted(p.stem for p in (out / "scenes").glob("*.json"))
    assert "scene_001" in finished and "scene_003" not in finished
    before = {n: (out / "scenes" / f"{n}.txt").stat().st_mtime_ns for n in finished}
    res = run_batch(tiny_scenes, None, out, workers=1, timeout=TIMEOUT, evaluate=False)
    assert {s.name: s.state for s in res.scenes} == {n: "skipped" if n in finished else "done"
                                                     for n in ("scene_001", "scene_002", "scene_003")}
    assert all((out / "scenes" / f"{n}.txt").stat().st_mtime_ns == t for n, t in before.items())
    assert (out / "track1.txt").read_bytes() == (ref_out / "track1.txt").read_bytes()
    assert not list((out / "scenes").glob(".*.tmp"))  # no temporary file of the killed worker is left


def _tasks(scenes: list[Path], out: Path, **over) -> dict[str, SceneTask]:
    cfg = PipelineConfig().with_overrides(over)
    return {t.name: t for t in plan_tasks(scenes, None, out, cfg)}


@pytest.mark.parametrize("damage, stale", [
    ("nothing", []),
    ("truncate output", ["scene_001"]),
    ("delete status", ["scene_002"]),
    ("delete output", ["scene_003"]),
    ("touch input", ["scene_002"]),
    ("touch ground truth", []),  # GT is not a tracking input: a corrected GT re-scores, it does not re-track
    ("other config", ["scene_001", "scene_002", "scene_003"]),
])
def test_only_complete_current_scenes_count_as_done(tiny_scenes, reference, tmp_path: Path, damage: str,  # noqa: F811
                                                    stale: list[str]) -> None:
    ref_out, _, _ = reference
    scenes = tmp_path / "scenes"
    for s in tiny_scenes:
        shutil.copytree(s, scenes / s.name)
    copies = sorted(scenes.iterdir())
    out = tmp_path / "out"
    # adopt the reference outputs as if computed for the copies (statuses carry the copies' hashes)
    from mtmc3d.batch.tasks import SceneResult, _write_status, file_digest

    for t in _tasks(copies, out).values():
        (out / "scenes").mkdir(parents=True, exist_ok=True)
        shutil.copy(ref_out / "scenes" / f"{t.name}.txt", t.output)
        size, digest = file_digest(t.output)
        _write_status(t, SceneResult(t.name, t.scene_id, "done", Path(t.output)),
                      {"output_bytes": size, "output_sha256": digest})
    sc = out / "scenes"
    if damage == "truncate output":
        p = sc / "scene_001.txt"
        p.write_bytes(p.read_bytes()[:-20])
    elif damage == "delete status":
        (sc / "scene_002.json").unlink()
    elif damage == "delete output":
        (sc / "scene_003.txt").unlink()
    elif damage == "touch ground truth":
        p = scenes / "scene_001" / "ground_truth.json"
        p.write_text(p.read_text() + " ")
    elif damage == "touch input":
        p = scenes / "scene_002" / "detections" / "Camera.txt"
        os.utime(p, ns=(p.stat().st_atime_ns, p.stat().st_mtime_ns + 10**9))
    over = {"mtmc.temporal": "hungarian"} if damage == "other config" else {}
    tasks = _tasks(copies, out, **over)
    assert sorted(n for n, t in tasks.items() if is_complete(t) is None) == stale


def test_a_dying_worker_fails_only_its_scene(tiny_scenes, reference, tmp_path: Path) -> None:  # noqa: F811
    ref_out, _, _ = reference
    res = run_batch(tiny_scenes, None, tmp_path / "out", workers=2, timeout=TIMEOUT, evaluate=False,
                    scene_fn=die_on_scene_002)
    assert {s.name: s.state for s in res.scenes} == {"scene_001": "done", "scene_002": "failed",
                                                     "scene_003": "done"}
    assert "worker process died" in res.failed[0].error.message
    ref = {k: (ref_out / "scenes" / f"scene_00{k}.txt").read_bytes() for k in (1, 3)}
    assert (tmp_path / "out" / "track1.txt").read_bytes() == ref[1] + ref[3]
