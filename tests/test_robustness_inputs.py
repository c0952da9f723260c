"""Bad input and faults (issue 18): every reader rejects what it cannot use with the project's own error
naming the file and field, and the command line turns that into one line and exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mtmc3d.cli import main
from mtmc3d.config import load_config
from mtmc3d.errors import ConfigError, SceneFormatError
from mtmc3d.io.calibration import read_calibration
from mtmc3d.io.ground_truth import read_ground_truth
from scene_factory import make_scene


def _calib(tmp_path: Path) -> tuple[Path, dict]:
    root = make_scene(tmp_path / "scene", frames=2)
    p = root / "calibration.json"
    return p, json.loads(p.read_text())


def _one_line_error(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
    return err


# ------------------------------------------------------------------------------------------ calibration
@pytest.mark.parametrize("bad_id", ["../../X", "/abs/path", "a/b", "a\\b", ".", "..", "Cam\x00era", "Cam\nera", ""])
def test_calibration_rejects_camera_ids_that_are_not_plain_file_names(tmp_path: Path, bad_id: str):
    p, doc = _calib(tmp_path)
    doc["sensors"][1]["id"] = bad_id
    p.write_text(json.dumps(doc))
    with pytest.raises(SceneFormatError, match=r"sensors\[1\]: field 'id'"):
        read_calibration(p)


def test_calibration_accepts_plain_camera_ids(tmp_path: Path):
    p, doc = _calib(tmp_path)
    doc["sensors"][1]["id"] = "Camera_01.left-view"
    p.write_text(json.dumps(doc))
    assert "Camera_01.left-view" in read_calibration(p).cameras


def test_track_with_path_camera_id_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    p, doc = _calib(tmp_path)
    doc["sensors"][0]["id"] = "../../escape"
    p.write_text(json.dumps(doc))
    out = tmp_path / "o"
    assert main(["track", str(p.parent), "-o", str(out / "t.txt"), "--sct-out", str(out / "sct"),
                 "--no-progress"]) == 2
    _one_line_error(capsys, "sensors[0]", "'id'")
    assert not (tmp_path / "escape.txt").exists() and not out.exists()


@pytest.mark.parametrize(("edit", "field"), [
    (lambda s: s["attributes"].__setitem__(0, {"name": "fps", "value": "0"}), "fps"),
    (lambda s: s["attributes"].__setitem__(0, {"name": "fps", "value": "-5"}), "fps"),
    (lambda s: s.__setitem__("homography", [[0.0] * 3] * 3), "homography"),
    (lambda s: s.__setitem__("homography", [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]), "homography"),
    (lambda s: s["extrinsicMatrix"][0].__setitem__(3, 1e300), "extrinsicMatrix"),
])
def test_calibration_rejects_unusable_cameras(tmp_path: Path, edit, field: str):
    p, doc = _calib(tmp_path)
    assert doc["sensors"][0]["attributes"][0]["name"] == "fps"
    edit(doc["sensors"][0])
    p.write_text(json.dumps(doc))
    with pytest.raises(SceneFormatError, match=field) as err:
        read_calibration(p)
    assert str(p) in str(err.value)


def _deep_json(depth: int) -> str:
    return "[" * depth + "]" * depth


def test_deeply_nested_json_is_a_format_error(tmp_path: Path):
    p = tmp_path / "calibration.json"
    p.write_text('{"sensors": ' + _deep_json(100_000) + "}")
    with pytest.raises(SceneFormatError, match="nested too deeply"):
        read_calibration(p)
    g = tmp_path / "ground_truth.json"
    g.write_text('{"0": ' + _deep_json(100_000) + "}")
    with pytest.raises(SceneFormatError, match="nested too deeply"):
        read_ground_truth(g)


# ------------------------------------------------------------------------------------------ ground truth
def _gt_with(tmp_path: Path, **changes) -> Path:
    root = make_scene(tmp_path / "scene", frames=1)
    g = root / "ground_truth.json"
    doc = json.loads(g.read_text())
    key = changes.pop("frame_key", "0")
    objs = doc.pop("0")
    objs[0].update(changes)
    g.write_text(json.dumps({key: objs}))
    return g


@pytest.mark.parametrize(("changes", "needle"), [
    ({"object id": True}, "object id"),
    ({"object id": 2 ** 63}, "object id"),
    ({"object id": -(2 ** 70)}, "object id"),
    ({"object id": 1e20}, "object id"),
    ({"3d bounding box scale": [1e30, 1.0, 1.0]}, "3d bounding box scale"),
    ({"frame_key": str(2 ** 63)}, "frame key"),
    ({"frame_key": "9" * 5000}, "frame key"),
])
def test_ground_truth_rejects_out_of_range_values(tmp_path: Path, changes: dict, needle: str):
    g = _gt_with(tmp_path, **changes)
    with pytest.raises(SceneFormatError, match=needle) as err:
        read_ground_truth(g)
    assert str(g) in str(err.value) and len(str(err.value)) < 300


# ------------------------------------------------------------------------------------------ config
def test_config_not_utf8_is_a_config_error(tmp_path: Path):
    p = tmp_path / "c.toml"
    p.write_bytes(b"[sct]\nmax_age = 3 # \xff\xfe\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_config(p)


def test_config_nested_too_deeply_is_a_config_error(tmp_path: Path):
    p = tmp_path / "c.toml"
    p.write_text("v = " + _deep_json(100_000) + "\n")
    with pytest.raises(ConfigError):
        load_config(p)
