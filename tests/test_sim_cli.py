"""The ``mtmc3d sim`` command: options, presets, the empty scene and error messages."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mtmc3d.cli import main
from mtmc3d.commands.sim import parse_classes
from mtmc3d.core.errors import ConfigError
from mtmc3d.io.ground_truth import read_ground_truth
from mtmc3d.io.scene import Scene


@pytest.mark.parametrize("text,want", [("", (0,) * 6), ("person=3", (3, 0, 0, 0, 0, 0)),
                                       ("Person=2, forklift=1,AgilityDigit=4", (2, 1, 0, 0, 0, 4))])
def test_parse_classes(text: str, want: tuple) -> None:
    assert parse_classes(text) == want


@pytest.mark.parametrize("text", ["robot=2", "person", "person=x", "person=-1"])
def test_parse_classes_errors(text: str) -> None:
    with pytest.raises(ConfigError):
        parse_classes(text)


@pytest.mark.parametrize("agents", ["0", "person=2,transporter=1"])
def test_sim_command(tmp_path: Path, capsys: pytest.CaptureFixture[str], agents: str) -> None:
    args = ["sim", str(tmp_path / "s"), "--preset", "tiny", "--frames", "3", "--width", "160", "--height", "90",
            "--cameras", "2", "--seed", "7", "--det-noise", "easy", "--no-progress", "--no-masks"]
    args += ["--agents", "0"] if agents == "0" else ["--classes", agents]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["cameras"] == 2 and summary["frames"] == 3 and summary["seed"] == 7
    scene = Scene.open(tmp_path / "s")
    assert scene.camera_ids == ["Camera", "Camera_01"]
    assert scene.inspect()["problems"] == []
    gt = read_ground_truth(scene.gt_path)
    assert not (tmp_path / "s" / "masks").exists()  # --no-masks overrides the tiny preset
    if agents == "0":
        assert gt.num_rows == 0
        assert (tmp_path / "s" / "detections" / "Camera.txt").read_text() == ""


def test_sim_command_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", str(tmp_path / "x"), "--classes", "dragon=1"]) == 2
    assert "dragon" in capsys.readouterr().err
    assert main(["sim", str(tmp_path / "x"), "--width", "4"]) == 2
    assert "sim.width" in capsys.readouterr().err
