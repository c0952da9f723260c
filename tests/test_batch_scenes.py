"""Tiny simulated scenes shared by the batch tests (session-scoped), and checks of the batch planning step.

Three scenes from the simulator's ``tiny`` preset, shrunk to 320x180 and 12 frames without video or masks
(about a second each), with detections, embeddings, depth and ground truth.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest

from mtmc3d.config import PipelineConfig
from mtmc3d.core.errors import ConfigError

NAMES = ("scene_001", "scene_002", "scene_003")
TIMEOUT = 120.0  # seconds; a hung batch fails the test instead of blocking CI


def _shared_dir(factory: pytest.TempPathFactory, name: str) -> tuple[Path, bool]:
    """A folder shared by every module of the session (the fixtures are imported into several modules, which
    makes pytest run them once per module): ``(folder, already built)``."""
    d = factory.getbasetemp() / name
    return d, (d / ".complete").is_file()


@pytest.fixture(scope="session")
def tiny_scenes(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    root, built = _shared_dir(tmp_path_factory, "batch_scenes")
    if not built:
        from mtmc3d.sim.generate import generate_scene, preset_config

        for k, name in enumerate(NAMES, start=1):
            cfg = preset_config("tiny", num_frames=12, width=320, height=180, video=False, masks=False,
                                keypoints=False, seed=100 + k)
            generate_scene(root / name, cfg)
        (root / ".complete").touch()
    return [root / n for n in NAMES]


@pytest.fixture(scope="session")
def reference(tiny_scenes: list[Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any, list[Any]]:
    """A complete local batch of the three scenes: ``(out_dir, BatchResult, results as reported)`` (the
    result of a re-run, all scenes ``skipped``, when another module built it first)."""
    from mtmc3d.batch.runner import run_batch

    out, _ = _shared_dir(tmp_path_factory, "batch_ref")
    seen: list[Any] = []
    res = run_batch(tiny_scenes, None, out, workers=2, timeout=TIMEOUT, on_result=seen.append)
    return out, res, seen


def copy_detections(scenes: list[Path], root: Path) -> Path:
    """``root/<scene name>/<cam>.txt`` copies of the scenes' detections (a --detections-root folder)."""
    for s in scenes:
        shutil.copytree(s / "detections", root / s.name)
    return root


def corrupt(det_root: Path, scene: str, camera: str = "Camera_01") -> Path:
    """Break line 3 of one camera's detection file; returns the file."""
    p = det_root / scene / f"{camera}.txt"
    lines = p.read_text().splitlines()
    lines[2] = lines[2].replace(",", ",x", 1)
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.mark.slow
def test_tiny_scenes_have_the_inputs_a_batch_needs(tiny_scenes: list[Path]) -> None:
    from mtmc3d.io.scene import Scene

    for s in tiny_scenes:
        sc = Scene.open(s)
        assert len(sc.camera_ids) == 3
        assert s.joinpath("ground_truth.json").is_file()
        assert all((s / "detections" / f"{c}.txt").is_file() for c in sc.camera_ids)


@pytest.mark.parametrize("names, error", [
    ((), "no scenes"),
    (("a_1", "b_1"), "same scene id"),
    (("x_4", "x_4"), "same name"),
])
def test_plan_rejects_an_ambiguous_batch(tmp_path: Path, names: tuple[str, ...], error: str) -> None:
    from mtmc3d.batch.runner import run_batch

    dirs = []
    for k, n in enumerate(names):
        d = tmp_path / str(k) / n
        d.mkdir(parents=True)
        dirs.append(d)
    with pytest.raises(ConfigError, match=error):
        run_batch(dirs, None, tmp_path / "out")


@pytest.mark.parametrize("kw, error", [
    ({"executor": "spark"}, "unknown executor"),
    ({"workers": 0}, "at least 1"),
])
def test_run_batch_rejects_bad_arguments(tmp_path: Path, kw: dict, error: str) -> None:
    from mtmc3d.batch.runner import run_batch

    with pytest.raises(ConfigError, match=error):
        run_batch([tmp_path], None, tmp_path / "out", **kw)


def test_config_hash_changes_with_what_decides_the_output() -> None:
    from mtmc3d.batch.tasks import config_hash

    base = PipelineConfig()
    h = config_hash(base, None, None, 1)
    assert h == config_hash(PipelineConfig(), None, None, 1)
    assert h != config_hash(base.with_overrides({"mtmc.temporal": "hungarian"}), None, None, 1)
    assert h != config_hash(base, None, (0, 10), 1)
    assert h != config_hash(base, None, None, 2)


def test_expand_scenes_accepts_a_folder_of_scenes(tmp_path: Path) -> None:
    from mtmc3d.batch.runner import expand_scenes

    for n in ("s_2", "s_1"):
        (tmp_path / "all" / n).mkdir(parents=True)
        (tmp_path / "all" / n / "calibration.json").write_text("{}")
    assert expand_scenes([tmp_path / "all"]) == [tmp_path / "all" / "s_1", tmp_path / "all" / "s_2"]
    assert expand_scenes([tmp_path / "all" / "s_2"]) == [tmp_path / "all" / "s_2"]
    assert expand_scenes([]) == []
