"""The composed configuration: defaults, TOML files, --set overrides and validation messages."""

from __future__ import annotations

import tomllib

import pytest

from mtmc3d.config import PipelineConfig, load_config, parse_overrides, to_toml
from mtmc3d.core.errors import ConfigError


def test_defaults_are_the_paper_system():
    cfg = PipelineConfig()
    assert cfg.mtmc.temporal == "consistency+split"
    assert cfg.lift.mode == "late" and cfg.lift.yaw_refine is True and cfg.lift.segmenter == "depth"
    assert cfg.lift.min_samples == 50 and cfg.lift.alpha_lower == 0.7 and cfg.lift.alpha_upper == 1.5
    assert cfg.lift.fusion_ioa == 0.1 and cfg.lift.yaw_interval == 10 and cfg.lift.yaw_min_displacement == 0.15
    assert cfg.sct.method == "deepocsort"


def test_defaults_toml_round_trip(tmp_path):
    text = to_toml()
    doc = tomllib.loads(text)
    assert set(doc) == {"perception", "sct", "mtmc", "lift", "state", "run", "refine"}
    assert "# " in text
    (tmp_path / "c.toml").write_text(text)
    assert load_config(tmp_path / "c.toml").as_dict() == PipelineConfig().as_dict()


@pytest.mark.parametrize("items, expected", [
    ([], {}),
    (["mtmc.temporal=hungarian"], {"mtmc.temporal": "hungarian"}),
    (["lift.yaw_refine=false", "sct.max_age=40"], {"lift.yaw_refine": False, "sct.max_age": 40}),
    (['lift.mode="baseline"'], {"lift.mode": "baseline"}),
    (["lift.eps=[0.3, 0.2, 0.3, 0.3, 0.3, 0.3]"], {"lift.eps": (0.3, 0.2, 0.3, 0.3, 0.3, 0.3)}),
])
def test_parse_overrides(items, expected):
    assert parse_overrides(items) == expected


def test_overrides_apply():
    cfg = load_config(None, ["mtmc.temporal=hungarian", "lift.yaw_refine=false", "sct.max_age=40"])
    assert cfg.mtmc.temporal == "hungarian" and cfg.lift.yaw_refine is False and cfg.sct.max_age == 40


@pytest.mark.parametrize("items, match", [
    (["mtmc.tempora=hungarian"], r"unknown config key mtmc.tempora \(did you mean mtmc.temporal\?\)"),
    (["lift.zzzz=1"], r"unknown config key lift.zzzz \(`mtmc3d config --defaults --all` lists the \d+ keys"),
    (["track.x=1"], "unknown config section 'track'"),
    (["mtmc.temporal=greedy"], "mtmc.temporal"),
    (["lift.alpha_lower=-1"], "lift.alpha_lower"),
    (["sct.max_age=abc"], "sct.max_age"),
    (["noequals"], "expected section.key=value"),
    (["lift=1"], "expected section.key"),
])
def test_bad_overrides(items, match):
    with pytest.raises(ConfigError, match=match):
        load_config(None, items)


def test_bad_toml_file(tmp_path):
    (tmp_path / "a.toml").write_text("[lift]\nnot_a_key = 3\n")
    with pytest.raises(ConfigError, match=r"a.toml: unknown config key lift.not_a_key"):
        load_config(tmp_path / "a.toml")
    (tmp_path / "b.toml").write_text("[lift\n")
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_config(tmp_path / "b.toml")
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")


def test_config_command_prints_defaults(capsys):
    from mtmc3d.cli import main

    assert main(["config", "--defaults"]) == 0
    out = capsys.readouterr().out
    assert tomllib.loads(out)["mtmc"]["temporal"] == "consistency+split"
    assert main(["config", "--set", "lift.mode=nope"]) == 2


def test_defaults_show_the_paper_facing_keys_and_all_shows_the_rest(tmp_path, capsys):
    import dataclasses

    from mtmc3d.cli import main
    from mtmc3d.config import SECTIONS
    from mtmc3d.core.params import is_advanced

    assert main(["config", "--defaults"]) == 0
    short = tomllib.loads(capsys.readouterr().out)
    assert main(["config", "--all"]) == 0
    full = tomllib.loads(capsys.readouterr().out)
    for section, cls in SECTIONS.items():
        fields = dataclasses.fields(cls)
        assert set(full[section]) == {f.name for f in fields}
        assert set(short[section]) == {f.name for f in fields if not is_advanced(f)}
    # the implementation and speed knobs named by issue #16 are all advanced, the paper's settings are not
    advanced = {f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in dataclasses.fields(cls) if is_advanced(f)}
    for prefix in ("sct.kf_", "mtmc.hungarian_", "perception.classic_"):
        named = {f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)}
        assert {k for k in named if k.startswith(prefix)} <= advanced and any(k.startswith(prefix) for k in named)
    assert {"lift.kernels", "lift.threads", "run.depth_threads", "run.camera_workers", "run.inflate"} <= advanced
    assert not advanced & {"lift.eps", "lift.min_samples", "lift.fusion_ioa", "mtmc.temporal", "sct.method"}
    assert len(short["sct"]) < len(full["sct"])
    # an advanced key set away from its default is shown, and the short file loads back to the same config
    assert main(["config", "--set", "sct.kf_q_pos=2.0", "-o", str(tmp_path / "c.toml")]) == 0
    assert tomllib.loads((tmp_path / "c.toml").read_text())["sct"]["kf_q_pos"] == 2.0
    assert load_config(tmp_path / "c.toml") == load_config(None, ["sct.kf_q_pos=2.0"])


def test_preset_choices_of_the_cli_are_the_presets():
    from mtmc3d.commands.common import PRESET_NAMES
    from mtmc3d.config import PRESETS

    assert PRESET_NAMES == tuple(PRESETS)


def test_presets_and_the_paper_rows():
    from mtmc3d.apps.ablation import BEYOND_ROWS, TABLE2_ROWS
    from mtmc3d.config import PRESETS, PipelineConfig, load_config, preset_config

    assert preset_config("default") == PipelineConfig() == load_config()
    paper = preset_config("paper")
    assert paper.lift.xy_centre == "mean" and paper.mtmc.position == "foot" and paper.lift.rigid_size_cv == 0
    assert paper != PipelineConfig()
    # the paper's full system is the last Table 2 row; the last beyond-the-paper row is the default
    assert PipelineConfig().with_overrides(TABLE2_ROWS[-1].overrides) == paper
    assert PipelineConfig().with_overrides(BEYOND_ROWS[-1].overrides) == PipelineConfig()
    assert load_config(None, ["lift.xy_centre=midrange"], preset="paper").lift.xy_centre == "midrange"
    assert set(PRESETS) == {"default", "paper"}
    with pytest.raises(ConfigError, match="unknown preset"):
        preset_config("nope")
