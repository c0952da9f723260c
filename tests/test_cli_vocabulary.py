"""The command line's one vocabulary (docs/cli.md), checked on every sub-command's parser, and the
diagnostics it promises: one-line warnings, log lines above the progress bar, `sim`'s announcement and the
report's configuration texts that read back."""

from __future__ import annotations

import argparse
import logging
import warnings
from pathlib import Path

import numpy as np
import pytest

from mtmc3d.cli import COMMANDS, build_parser, main

LONG_COMMANDS = {"demo", "sim", "detect", "sct", "track", "ablate", "batch"}  # the ones that show progress
WRITES_OUTPUT = {"demo", "sim", "detect", "sct", "track", "refine", "ablate", "batch", "priors", "render", "bev",
                 "config"}


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _options(p: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {s: a for a in p._actions for s in a.option_strings}


def test_every_command_is_walked() -> None:
    assert set(_subparsers()) == set(COMMANDS)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_flag_vocabulary(name: str) -> None:
    p = _subparsers()[name]
    opts = _options(p)
    # -q / -v: the logging level, everywhere
    assert opts["-q"] is opts["--quiet"] and opts["-v"] is opts["--verbose"]
    # -o / --out: the main output, with --output only as a hidden alias of the same destination
    if name in WRITES_OUTPUT:
        assert opts["-o"] is opts["--out"] and opts["-o"].dest == "out"
        assert opts["--output"].dest == "out" and opts["--output"].help == argparse.SUPPRESS
    else:
        assert "-o" not in opts and "--out" not in opts
    for a in p._actions:  # no visible option spells the output another way
        if a.help != argparse.SUPPRESS:
            assert "--output" not in a.option_strings
    # --json FILE means the same in every command: one argument, '-' for stdout
    if "--json" in opts:
        a = opts["--json"]
        assert a.nargs is None and a.metavar == "FILE" and "'-' = stdout" in a.help
    # --progress / --no-progress on every long command, as one boolean option
    if name in LONG_COMMANDS:
        assert opts["--progress"] is opts["--no-progress"] and opts["--progress"].dest == "progress"
        assert isinstance(opts["--progress"], argparse.BooleanOptionalAction)
    else:
        assert "--no-progress" not in opts


def test_docs_list_the_vocabulary() -> None:
    text = (Path(__file__).parents[1] / "docs" / "cli.md").read_text()
    for flag in ("-o/--out", "--json FILE", "--progress/--no-progress", "-q/--quiet", "-v/--verbose"):
        assert f"`{flag}" in text


def test_hidden_output_alias_still_works(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "--output", str(tmp_path / "c.toml"), "--no-comments"]) == 0
    assert "[lift]" in (tmp_path / "c.toml").read_text()
    # also where the output is required: either spelling satisfies it, neither is an error naming -o/--out
    from mtmc3d.core.types import Boxes3D
    from mtmc3d.io.ground_truth import GTFrame, write_ground_truth

    gt = tmp_path / "ground_truth.json"
    b = Boxes3D(centre=np.array([[1.0, 1.0, 0.9]]), size=np.array([[0.6, 0.5, 1.8]]), yaw=np.zeros(1),
                class_id=np.zeros(1, dtype=np.int64), track_id=np.ones(1, dtype=np.int64))
    write_ground_truth(gt, ((f, GTFrame(b)) for f in range(3)))
    assert main(["priors", str(gt), "--output", str(tmp_path / "p.json")]) == 0
    assert (tmp_path / "p.json").is_file()
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["priors", str(gt)])
    assert "-o/--out" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["priors", str(gt), "-o", str(tmp_path / "a.json"), "--output", str(tmp_path / "b.json")])


def test_warnings_and_log_records_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import mtmc3d.commands.config as cmd

    def run(args: argparse.Namespace) -> int:
        warnings.warn("a python warning", UserWarning, stacklevel=1)
        logging.getLogger("mtmc3d.lift").warning("a log record")
        logging.getLogger("mtmc3d.lift").info("an info record")
        return 0

    monkeypatch.setattr(cmd, "run", run)
    assert main(["config"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == ["mtmc3d config: warning: a python warning", "mtmc3d config: warning: a log record"]
    assert main(["config", "-v"]) == 0
    assert "mtmc3d config: info: an info record" in capsys.readouterr().err
    assert main(["config", "-q"]) == 0
    assert capsys.readouterr().err == ""


def test_log_lines_go_above_the_progress_bar(monkeypatch: pytest.MonkeyPatch) -> None:
    import tqdm

    from mtmc3d.core.progress import BarSafeHandler

    written = []
    monkeypatch.setattr(tqdm.tqdm, "write", classmethod(lambda cls, s, file=None, **kw: written.append(s)))
    BarSafeHandler("mtmc3d track: ").emit(logging.makeLogRecord({"msg": "lift: frame %d", "args": (7,),
                                                                 "levelname": "WARNING"}))
    assert written == ["mtmc3d track: warning: lift: frame 7"]


def test_report_config_reads_back() -> None:
    from mtmc3d.apps.ablation import BEYOND_ROWS, TABLE2_ROWS
    from mtmc3d.apps.demo import config_sections
    from mtmc3d.config import PipelineConfig, load_config

    rows = TABLE2_ROWS + BEYOND_ROWS
    cfg = PipelineConfig()
    settings, toml_text = config_sections(rows, cfg)
    lines = settings.splitlines()
    assert len(lines) == len(rows)
    for row, line in zip(rows, lines, strict=True):
        name, _, opts = line.partition(": ")
        assert name == row.name
        sets = opts.split(" ")
        assert sets[0::2] == ["--set"] * len(row.overrides)
        assert load_config(None, sets[1::2]) == cfg.with_overrides(row.overrides)
    assert "False" not in settings and "True" not in settings  # TOML, not Python
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "default.toml"
        path.write_text(toml_text)
        assert load_config(path, preset="paper") == cfg  # the file alone gives the default system back


@pytest.mark.parametrize("size,large", [((3, 60, 640, 360), False), ((6, 600, 1920, 1080), True)])
def test_sim_announces_size_and_time_before_starting(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                     monkeypatch: pytest.MonkeyPatch, size: tuple, large: bool):
    import mtmc3d.sim.generate

    cams, frames, w, h = size

    def stop(*a, **k):
        err = capsys.readouterr().err
        assert f"{cams} cameras x {frames} frames at {w}x{h}" in err and "on disk" in err
        assert ("warning: a large run" in err) == large
        raise KeyboardInterrupt

    monkeypatch.setattr(mtmc3d.sim.generate, "generate_scene", stop)
    argv = ["sim", "-o", str(tmp_path / "s"), "--cameras", str(cams), "--frames", str(frames), "--no-progress"]
    if (w, h) != (1920, 1080):  # the default resolution, which the announcement must state
        argv += ["--width", str(w), "--height", str(h)]
    assert main(argv) == 130


def test_sim_expected_size_of_the_issue_run() -> None:
    from mtmc3d.commands.sim import estimate
    from mtmc3d.sim.config import SimConfig

    size, _ = estimate(SimConfig(num_cameras=6, num_frames=600))
    assert 2.0e9 < size < 3.5e9  # measured 2.6 GB (issue 15)


def test_sim_depth_like_aic25_sets_the_sensor_and_its_size() -> None:
    import argparse

    from mtmc3d.commands import sim as simcmd
    from mtmc3d.sim.sensor import AIC25_LIKE

    p = argparse.ArgumentParser()
    simcmd.add_arguments(p)
    plain = simcmd.config_from_args(p.parse_args(["-o", "x", "--cameras", "2", "--frames", "10"]))
    real = simcmd.config_from_args(p.parse_args(["-o", "x", "--cameras", "2", "--frames", "10",
                                                 "--depth-like-aic25"]))
    assert (real.depth_noise, real.depth_quant_rel, real.depth_texture_mm) == \
        (AIC25_LIKE["noise"], AIC25_LIKE["quant_rel"], AIC25_LIKE["texture_mm"])
    assert plain.depth_texture_mm == 0 and plain.depth_quant_rel == 0
    per_frame = simcmd.estimate(real)[0] / 20 - simcmd.estimate(plain)[0] / 20
    assert 0.7e6 < per_frame < 1.1e6  # about 0.85 MB more per 1080p camera-frame
    mine = simcmd.config_from_args(p.parse_args(["-o", "x", "--depth-like-aic25", "--depth-texture", "5"]))
    assert mine.depth_texture_mm == 5.0
