"""Depth files that are unreadable or of the wrong kind raise :class:`DepthFileError` naming the file,
frame and reason (issue 18); a frame that is legitimately absent from a good file stays "no depth"."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np
import pytest

from mtmc3d.core.errors import DepthFileError
from mtmc3d.core.timing import StageTimer
from mtmc3d.core.types import Detections
from mtmc3d.io.depth import DepthReader, DepthWriter, depth_dataset_name
from mtmc3d.pipeline.depth import FrameDepth

H, W = 64, 96
FRAME = (np.arange(H * W).reshape(H, W) % 5000 + 500).astype(np.uint16)


def _good(path: Path, frames: int = 3) -> Path:
    with DepthWriter(path, chunk=32) as w:
        for f in range(frames):
            w.write(f, FRAME)
    return path


def _corrupt_chunk(tmp_path: Path) -> Path:
    """A good file with the bytes of frame 1's first gzip chunk scrambled."""
    good = _good(tmp_path / "good.h5")
    with h5py.File(good) as f:
        info = f[depth_dataset_name(1)].id.get_chunk_info(0)
    data = bytearray(good.read_bytes())
    for i in range(info.byte_offset + 2, info.byte_offset + info.size - 2):
        data[i] ^= 0x5A
    out = tmp_path / "corrupt.h5"
    out.write_bytes(bytes(data))
    return out


def _with_dataset(tmp_path: Path, data: np.ndarray) -> Path:
    p = tmp_path / "odd.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset(depth_dataset_name(0), data=data)
    return p


def _not_hdf5(tmp_path: Path) -> Path:
    p = tmp_path / "text.h5"
    p.write_bytes(b"this is not an HDF5 file\n" * 50)
    return p


def _truncated(tmp_path: Path) -> Path:
    data = _good(tmp_path / "good.h5").read_bytes()
    p = tmp_path / "truncated.h5"
    p.write_bytes(data[: len(data) // 2])
    return p


@pytest.mark.parametrize(("make", "reason"), [
    (_not_hdf5, "cannot open depth file as HDF5"),
    (_truncated, "cannot open depth file as HDF5"),
    (lambda t: _with_dataset(t, np.zeros((4, H, W), np.uint16)), "expected a 2-D"),
    (lambda t: _with_dataset(t, np.zeros(H, np.uint16)), "expected a 2-D"),
    (lambda t: _with_dataset(t, np.full((H, W), 2.5, np.float32)), "floating point"),
    (lambda t: _with_dataset(t, np.zeros((H, W), "S2")), "expected uint16"),
])
def test_wrong_kind_of_depth_file_fails_at_open(tmp_path: Path, make, reason: str):
    p = make(tmp_path)
    with pytest.raises(DepthFileError, match=reason) as err:
        DepthReader(p, "Camera_01")
    assert str(p) in str(err.value) and "camera Camera_01" in str(err.value)


def test_corrupt_chunk_fails_at_read_naming_the_frame(tmp_path: Path):
    p = _corrupt_chunk(tmp_path)
    with DepthReader(p, "Camera") as r:
        assert r.read(0).shape == (H, W)  # the intact frames still read
        for read in (lambda: r.read(1), lambda: r.read_regions(1, [[0, 0, 40, 40]])):
            with pytest.raises(DepthFileError, match="frame 1: cannot decode depth"):
                read()


def test_frame_depth_absent_frame_is_missing_but_a_bad_file_raises(tmp_path: Path):
    good = DepthReader(_good(tmp_path / "g.h5", frames=1), "a")
    bad = DepthReader(_corrupt_chunk(tmp_path), "b")
    box = {c: Detections(xyxy=np.array([[0.0, 0.0, 30.0, 30.0]]), score=np.ones(1),
                         class_id=np.zeros(1, np.int64)) for c in "ab"}
    readers = {"a": good, "b": bad}

    def opener(cam: str):
        if cam == "c":
            return DepthReader(_not_hdf5(tmp_path), "c")
        return readers[cam]

    for preload in (False, True):
        timer = StageTimer()
        absent = FrameDepth(2, opener, timer, box)  # frame 2 is not in a's file: legitimately absent
        assert absent("a") is None and timer.counters["depth_frame_missing"] == 1
        src = FrameDepth(1, opener, timer, box)
        if preload:
            with ThreadPoolExecutor(1) as pool:
                src.preload(["a", "b", "c"], pool)
        assert src("a") is None  # good file, frame 1 absent
        with pytest.raises(DepthFileError, match="frame 1"):
            src("b")
        with pytest.raises(DepthFileError, match="not an HDF5|cannot open depth file"):
            src("c")
    good.close()
    bad.close()


# ------------------------------------------------------------------------------------------ run.on_bad_depth
@pytest.fixture(scope="module")
def sim_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from mtmc3d.sim.generate import generate_scene, preset_config

    return generate_scene(tmp_path_factory.mktemp("bad_depth") / "scene", preset_config("tiny", num_frames=8))


def _scene_with(sim_scene: Path, root: Path, camera_file: bytes | None) -> Path:
    """``sim_scene`` (linked) with ``depth_maps/Camera_01.h5`` replaced by ``camera_file`` (None: absent)."""
    root.mkdir()
    for p in sim_scene.iterdir():
        if p.name != "depth_maps":
            (root / p.name).symlink_to(p)
    (root / "depth_maps").mkdir()
    for p in (sim_scene / "depth_maps").iterdir():
        if p.name != "Camera_01.h5":
            (root / "depth_maps" / p.name).symlink_to(p)
    if camera_file is not None:
        (root / "depth_maps" / "Camera_01.h5").write_bytes(camera_file)
    return root


def _corrupt_frame(path: Path, frame: int) -> bytes:
    with h5py.File(path) as f:
        info = f[depth_dataset_name(frame)].id.get_chunk_info(0)
    data = bytearray(path.read_bytes())
    for i in range(info.byte_offset + 2, info.byte_offset + info.size - 2):
        data[i] ^= 0x5A
    return bytes(data)


def _track(root: Path, out: Path, *extra: str) -> int:
    from mtmc3d.cli import main

    return main(["track", str(root), "-o", str(out), "--no-progress", "--scene-id", "1", *extra])


@pytest.mark.slow
def test_bad_depth_file_stops_the_run_by_default(sim_scene: Path, tmp_path: Path, capsys):
    root = _scene_with(sim_scene, tmp_path / "scene", b"not HDF5\n" * 100)
    assert _track(root, tmp_path / "t.txt") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Camera_01.h5" in err and "cannot open depth file as HDF5" in err, err
    assert not (tmp_path / "t.txt").exists()


@pytest.mark.slow
def test_on_bad_depth_skip_goes_on_as_without_the_file_and_counts_the_views(sim_scene: Path, tmp_path: Path,
                                                                            capsys):
    from mtmc3d.config import load_config
    from mtmc3d.pipeline import track_scene

    bad = _scene_with(sim_scene, tmp_path / "bad", b"not HDF5\n" * 100)
    absent = _scene_with(sim_scene, tmp_path / "absent", None)
    assert _track(bad, tmp_path / "bad.txt", "--set", "run.on_bad_depth=skip") == 0
    err = capsys.readouterr().err
    assert "camera views went without depth" in err and "Camera_01 not_hdf5" in err, err
    assert _track(absent, tmp_path / "absent.txt") == 0
    # the camera's objects fall back exactly as when its depth file is absent
    assert (tmp_path / "bad.txt").read_bytes() == (tmp_path / "absent.txt").read_bytes()
    assert (tmp_path / "bad.txt").stat().st_size > 0

    cfg = load_config(overrides=["run.on_bad_depth=skip", "perception.embedder=none"])
    summary = track_scene(cfg, bad, tmp_path / "api.txt", scene_id=1, progress=False)
    c = summary.timings["counters"]
    assert c["lift_depth_lost_views"] == c["lift_depth_lost_views.Camera_01.not_hdf5"] > 0
    assert not any(k.startswith("lift_depth_lost_views.Camera.") for k in c)


@pytest.mark.slow
def test_on_bad_depth_skip_counts_a_corrupt_frame_and_keeps_the_others(sim_scene: Path, tmp_path: Path):
    from mtmc3d.config import load_config
    from mtmc3d.pipeline import track_scene

    root = _scene_with(sim_scene, tmp_path / "scene", _corrupt_frame(sim_scene / "depth_maps" / "Camera_01.h5", 3))
    stop = load_config(overrides=["perception.embedder=none"])
    with pytest.raises(DepthFileError, match="Camera_01.h5: camera Camera_01: frame 3: cannot decode depth"):
        track_scene(stop, root, tmp_path / "stop.txt", scene_id=1, progress=False)
    skip = load_config(overrides=["perception.embedder=none", "run.on_bad_depth=skip"])
    c = track_scene(skip, root, tmp_path / "skip.txt", scene_id=1, progress=False).timings["counters"]
    assert c["lift_depth_lost_views"] == c["lift_depth_lost_views.Camera_01.corrupt"] > 0
    assert (tmp_path / "skip.txt").stat().st_size > 0


def test_on_bad_depth_is_checked():
    from mtmc3d.config import load_config
    from mtmc3d.core.errors import ConfigError

    assert load_config().run.on_bad_depth == "stop"
    with pytest.raises(ConfigError, match="on_bad_depth"):
        load_config(overrides=["run.on_bad_depth=ignore"])


@pytest.mark.parametrize(("make", "reason"), [
    (_not_hdf5, "not_hdf5"), (_truncated, "not_hdf5"),
    (lambda t: _with_dataset(t, np.zeros((4, H, W), np.uint16)), "not_2d"),
    (lambda t: _with_dataset(t, np.full((H, W), 2.5, np.float32)), "float_depth"),
    (lambda t: _with_dataset(t, np.zeros((H, W), "S2")), "wrong_dtype"),
])
def test_depth_file_errors_carry_a_reason_key(tmp_path: Path, make, reason: str):
    with pytest.raises(DepthFileError) as err:
        DepthReader(make(tmp_path), "Camera")
    assert err.value.reason == reason
