"""Bad input and faults (issue 18): every reader rejects what it cannot use with the project's own error
naming the file and field, and the command line turns that into one line and exit code 2."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mtmc3d.cli import main
from mtmc3d.config import load_config
from mtmc3d.core.errors import ConfigError, SceneFormatError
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


# ------------------------------------------------------------------------------------------ submission
def _sub_line(**kw) -> str:
    f = {"scene": 1, "cls": 0, "oid": 5, "frame": 0, "w": 0.6, "score": None}
    f.update(kw)
    return f"{f['scene']} {f['cls']} {f['oid']} {f['frame']} 1.0 2.0 0.9 {f['w']} 0.5 1.8 0.0\n"


@pytest.mark.parametrize(("line", "field"), [
    (_sub_line(oid=10 ** 20), "object_id"),
    (_sub_line(oid=2 ** 63), "object_id"),
    (_sub_line(frame=2 ** 60), "frame_id"),
    (_sub_line(scene=2 ** 63), "scene_id"),
    (_sub_line(w=1e30), "width"),
])
def test_submission_rejects_out_of_range_values_with_file_and_line(tmp_path: Path, line: str, field: str):
    from mtmc3d.io.submission import read_submission

    p = tmp_path / "pred.txt"
    p.write_text(_sub_line() + line)
    with pytest.raises(SceneFormatError, match=rf"line 2: field '{field}'") as err:
        read_submission(p)
    assert str(p) in str(err.value)


@pytest.mark.parametrize("content", [b"\0" * (3 << 20), b"1 0 5 0 " + b"9" * (2 << 20) + b"\n"])
def test_text_readers_refuse_binary_or_endless_lines(tmp_path: Path, content: bytes):
    from mtmc3d.io.submission import read_submission

    p = tmp_path / "pred.txt"
    p.write_bytes(content)
    with pytest.raises(SceneFormatError, match="not a text"):
        read_submission(p)


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
def test_eval_pred_dev_zero_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    root = make_scene(tmp_path / "scene", frames=1)
    assert main(["eval", "--gt", str(root / "ground_truth.json"), "--scene-id", "1", "--pred", "/dev/zero"]) == 2
    _one_line_error(capsys, "/dev/zero", "NUL byte")


def test_a_closed_stdout_pipe_ends_quietly(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch):
    """`mtmc3d eval ... --json - | head`: the reader goes away; no error line, exit 141 as Unix tools."""
    import sys

    root = make_scene(tmp_path / "scene", frames=1)
    pred = tmp_path / "p.txt"
    pred.write_text(_sub_line())

    class ClosedPipe:
        def write(self, text: str) -> int:
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self) -> None:
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    assert main(["eval", "--gt", str(root), "--scene-id", "1", "--pred", str(pred), "--json", "-"]) == 141
    monkeypatch.undo()
    assert "error" not in capsys.readouterr().err


def test_missing_or_bad_priors_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    root = make_scene(tmp_path / "scene", frames=1)
    args = ["track", str(root), "-o", str(tmp_path / "t.txt"), "--no-progress"]
    assert main([*args, "--priors", str(tmp_path / "nope.json")]) == 2
    _one_line_error(capsys, "nope.json", "no such file (write one with `mtmc3d priors`)")
    (tmp_path / "bad.json").write_text("not json")
    assert main([*args, "--priors", str(tmp_path / "bad.json")]) == 2
    _one_line_error(capsys, "bad.json", "not a priors JSON file")


# ------------------------------------------------------------------------------------------ detections
def _dets(tmp_path: Path, rows: str) -> Path:
    d = tmp_path / "dets"
    d.mkdir(exist_ok=True)
    (d / "Camera.txt").write_text(rows)
    return d / "Camera.txt"


@pytest.mark.parametrize(("rows", "needle"), [
    ("1,-1,10,10,20,40,5.0,0\n", "'score'"),
    ("1,-1,10,10,20,40,-0.1,0\n", "'score'"),
    ("1,1e20,10,10,20,40,0.9,0\n", "'id'"),
    ("3000000000,-1,10,10,20,40,0.9,0\n", "'frame'"),
])
def test_detections_reject_out_of_range_values(tmp_path: Path, rows: str, needle: str):
    from mtmc3d.io.motdet import read_detections

    p = _dets(tmp_path, "1,-1,0,0,5,5,0.5,0\n" + rows)
    with pytest.raises(SceneFormatError, match=rf"line 2: field {needle}"):
        read_detections(p)


@pytest.mark.parametrize("arr", [np.array([["a", "b"]] * 2), np.ones((2, 3), dtype=bool),
                                 np.ones((2, 3), dtype=np.complex64)])
def test_embedding_side_file_of_wrong_dtype_is_rejected(tmp_path: Path, arr: np.ndarray):
    from mtmc3d.io.detstream import open_detections
    from mtmc3d.io.motdet import read_detections

    p = _dets(tmp_path, "1,-1,0,0,5,5,0.5,0\n2,-1,0,0,5,5,0.5,0\n")
    np.save(p.with_name("Camera.emb.npy"), arr)
    with pytest.raises(SceneFormatError, match="emb"):
        read_detections(p)
    with pytest.raises(SceneFormatError, match="emb"):
        open_detections(p)


# ------------------------------------------------------------------------------------------ command line
@pytest.mark.parametrize("sid", ["-1", str(2 ** 63), "1e3"])
def test_scene_id_out_of_range_is_a_usage_error(tmp_path: Path, sid: str, capsys: pytest.CaptureFixture[str]):
    root = make_scene(tmp_path / "scene", frames=1)
    with pytest.raises(SystemExit) as ex:
        main(["track", str(root), "-o", str(tmp_path / "t.txt"), "--scene-id", sid])
    assert ex.value.code == 2
    assert "--scene-id" in capsys.readouterr().err
    assert not (tmp_path / "t.txt").exists()


def test_scene_number_in_folder_name_too_large(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    root = make_scene(tmp_path / ("Warehouse_" + "9" * 30), frames=1)
    assert main(["track", str(root), "-o", str(tmp_path / "t.txt"), "--no-progress"]) == 2
    _one_line_error(capsys, "too large for a scene id")


@pytest.mark.parametrize("target", ["existing_dir", "file/child.txt", "file/sub/child.txt"])
def test_track_bad_output_path_fails_before_the_run(tmp_path: Path, target: str, capsys, monkeypatch):
    import mtmc3d.pipeline

    root = make_scene(tmp_path / "scene", frames=1)
    (tmp_path / "existing_dir").mkdir()
    (tmp_path / "file").write_text("x")

    def never(*a, **k):
        raise AssertionError("the run started")

    monkeypatch.setattr(mtmc3d.pipeline, "track_scene", never)
    assert main(["track", str(root), "-o", str(tmp_path / target), "--no-progress"]) == 2
    _one_line_error(capsys, "-o")
    for opt in ("--sct-out", "--mtmc-out", "--json"):
        assert main(["track", str(root), "-o", str(tmp_path / "ok.txt"), opt, str(tmp_path / "file" / "x"),
                     "--no-progress"]) == 2
        _one_line_error(capsys, opt, "is not a folder")


def test_eval_json_into_bad_path_fails_before_scoring(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    root = make_scene(tmp_path / "scene", frames=1)
    (tmp_path / "file").write_text("x")
    pred = tmp_path / "p.txt"
    pred.write_text(_sub_line())
    assert main(["eval", "--gt", str(root), "--scene-id", "1", "--pred", str(pred),
                 "--json", str(tmp_path / "file" / "s.json")]) == 2
    _one_line_error(capsys, "--json", "is not a folder")


def test_os_error_while_writing_is_one_line(tmp_path: Path, capsys, monkeypatch):
    import errno

    import mtmc3d.commands.track as track

    def full(args):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "t.txt"))

    monkeypatch.setattr(track, "run", full)
    assert main(["track", str(tmp_path), "-o", str(tmp_path / "t.txt")]) == 2
    _one_line_error(capsys, "No space left on device", "t.txt")


def test_sigterm_unwinds_and_removes_the_temporary_file(tmp_path: Path, capsys, monkeypatch):
    import os
    import signal

    import mtmc3d.commands.track as track
    from mtmc3d.io.atomic import atomic_write

    def run(args):
        with atomic_write(args.out) as fh:
            fh.write("partial")
            os.kill(os.getpid(), signal.SIGTERM)
            fh.write("never")  # pragma: no cover - the handler raises before this
        return 0

    monkeypatch.setattr(track, "run", run)
    before = signal.getsignal(signal.SIGTERM)
    assert main(["track", str(tmp_path), "-o", str(tmp_path / "t.txt")]) == 128 + signal.SIGTERM
    assert list(tmp_path.iterdir()) == []  # neither the target nor a hidden .tmp
    assert "terminated" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) == before


# ------------------------------------------------------------------------------------------ track inputs
def _scene_with_dets(tmp_path: Path) -> Path:
    root = make_scene(tmp_path / "scene", frames=3)
    det = root / "detections"
    det.mkdir()
    for cam in ("Camera", "Camera_01", "Camera_02", "Camera_99"):
        (det / f"{cam}.txt").write_text("".join(f"{f},-1,100,50,30,80,0.9,0\n" for f in (1, 2, 3)))
    return root


def test_detection_file_for_an_unknown_camera_is_named(tmp_path: Path):
    from mtmc3d.io.scene import Scene
    from mtmc3d.perception.config import PerceptionConfig
    from mtmc3d.pipeline.sources import SceneSources

    root = _scene_with_dets(tmp_path)
    with pytest.warns(UserWarning, match="Camera_99 which calibration.json does not have"):
        SceneSources(PerceptionConfig(embedder="none", pose="none"), Scene.open(root), root / "detections")


def test_track_frames_far_past_the_end_is_capped_and_reported(tmp_path: Path, capsys):
    root = _scene_with_dets(tmp_path)
    out = tmp_path / "t.txt"
    args = ["track", str(root), "-o", str(out), "--no-progress", "--set", "perception.embedder=none",
            "--set", "run.max_frame=20"]
    assert main([*args, "--frames", "0:100000000"]) == 0
    err = capsys.readouterr().err
    assert "capped to 0:20" in err
    assert main([*args, "--frames", "10:15"]) == 0
    assert "warning: --frames 10:15 gave no boxes: no track was confirmed" in capsys.readouterr().err
    assert main([*args, "--frames", "10:15", "-q"]) == 0  # -q: errors only
    assert capsys.readouterr().err == ""
    assert main([*args, "--frames", "20:100"]) == 2
    _one_line_error(capsys, "--frames", "run.max_frame")


def test_track_frames_past_the_scenes_end_processes_only_the_scenes_frames(tmp_path: Path, capsys):
    root = _scene_with_dets(tmp_path)  # detections on frames 0..2
    out = tmp_path / "t.txt"
    args = ["track", str(root), "-o", str(out), "--no-progress", "--set", "perception.embedder=none"]
    assert main([*args, "--frames", "1:100000000"]) == 0  # capped to run.max_frame, then to the scene: 2 frames
    cap = capsys.readouterr()
    assert "tracked 2 frames" in cap.out
    assert "2 of the 8999 frames asked for were processed" in cap.err


@pytest.mark.parametrize(("frames", "n", "want"), [
    (None, 0, []), (None, 3, [0, 1, 2]), (range(0), 5, []), (range(0, 10**9), 4, [0, 1, 2, 3]),
    (range(-5, 10**12, 3), 9, [1, 4, 7]), (range(7, 10**8), 5, []), ([4, -1, 2, 9], 5, [4, 2]),
])
def test_clip_frames_keeps_requested_frames_inside_the_scene(frames, n, want):
    from mtmc3d.pipeline import clip_frames

    got = clip_frames(frames, n)
    assert list(got) == want
    if isinstance(frames, range):
        assert isinstance(got, range)  # lazy: never a list of the request


# ------------------------------------------------------------------------------------------ full disk, read-only
def _cli_with_file_size_limit(args: list[str], limit: int) -> subprocess.CompletedProcess[str]:
    """``mtmc3d ARGS`` in a child process that may write files of at most ``limit`` bytes (``ulimit -f``; Python
    ignores SIGXFSZ, so a write past the limit fails with EFBIG as on a full disk)."""
    import resource
    import sys

    def limit_writes() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1] / "src"), PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run([sys.executable, "-m", "mtmc3d.cli", *args], capture_output=True, text=True, env=env,
                          preexec_fn=limit_writes, timeout=600)


def _files_under(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs setrlimit in the child (POSIX)")
def test_file_size_limit_is_one_line_and_leaves_no_partial_file(tmp_path: Path):
    from mtmc3d.sim.generate import generate_scene, preset_config

    sim = ["sim", "--preset", "tiny", "--frames", "4", "--no-video", "--no-masks", "--no-keypoints",
           "--no-progress", "--workers", "1"]
    res = _cli_with_file_size_limit([*sim, str(tmp_path / "sim")], 32 << 10)  # the depth files need more
    err = res.stderr.strip().splitlines()[-1]  # (sim's plan line comes first)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert err.startswith("mtmc3d sim: error:") and "File too large" in err and ".h5" in err, err
    assert not [f for f in _files_under(tmp_path / "sim") if Path(f).name.startswith(".")]

    scene = generate_scene(tmp_path / "scene", preset_config("tiny", num_frames=8, video=False, masks=False,
                                                             keypoints=False))
    out = tmp_path / "out"
    out.mkdir()
    res = _cli_with_file_size_limit(["track", str(scene), "-o", str(out / "t.txt"), "--no-progress"], 64)
    assert res.returncode == 2, res.stdout + res.stderr
    err = res.stderr.strip().splitlines()[-1]
    assert res.returncode == 2 and "File too large" in err and str(out / "t.txt") in err, res.stderr
    assert "Traceback" not in res.stderr and _files_under(out) == []


def _folder_refusing_new_files(tmp_path: Path) -> Path:
    """A folder in which creating a file fails: mode 0500, or (as root, whom modes do not stop) sysfs."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    for folder in (ro, Path("/sys/kernel")):
        try:
            (folder / ".mtmc3d-test").touch()
        except OSError:
            return folder
        (folder / ".mtmc3d-test").unlink()
    pytest.skip("no folder that refuses new files")


@pytest.mark.parametrize("command", ["track", "batch", "eval"])
def test_output_into_a_folder_refusing_new_files_fails_before_the_run(tmp_path: Path, command: str, capsys,
                                                                      monkeypatch):
    import mtmc3d.batch.runner
    import mtmc3d.pipeline

    def never(*a, **k):
        raise AssertionError("the run started")

    monkeypatch.setattr(mtmc3d.pipeline, "track_scene", never)
    monkeypatch.setattr(mtmc3d.batch.runner, "run_batch", never)
    root = make_scene(tmp_path / "scene", frames=1)
    pred = tmp_path / "p.txt"
    pred.write_text(_sub_line())
    folder = _folder_refusing_new_files(tmp_path)
    try:
        args = {"track": ["track", str(root), "-o", str(folder / "t.txt"), "--no-progress"],
                "batch": ["batch", str(root), "-o", str(folder / "out"), "--no-eval"],
                "eval": ["eval", "--gt", str(root), "--scene-id", "1", "--pred", str(pred), "--json",
                         str(folder / "s.json")]}[command]
        assert main(args) == 2
        _one_line_error(capsys, "cannot write in folder", str(folder))
    finally:
        (tmp_path / "ro").chmod(0o700)
