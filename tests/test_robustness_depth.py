"""Depth files that are unreadable or of the wrong kind raise :class:`DepthFileError` naming the file,
frame and reason (issue 18); a frame that is legitimately absent from a good file stays "no depth"."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np
import pytest

from mtmc3d.depthsource import FrameDepth
from mtmc3d.errors import DepthFileError
from mtmc3d.io.depth import DepthReader, DepthWriter, depth_dataset_name
from mtmc3d.profiling import StageTimer
from mtmc3d.types import Detections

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
