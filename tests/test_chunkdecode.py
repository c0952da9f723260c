"""The depth chunk decoder (:mod:`mtmc3d.io.chunkdecode`): the compiled twin gives the numpy path's bits for
both filter pipelines, every offset and edge cut; ``auto`` without numba is the numpy path."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.io import chunkdecode
from mtmc3d.io.chunkdecode import decode_numpy, mm_to_metres, resolve

CH, CW = 24, 40


def _chunk(shuffle: bool) -> tuple[np.ndarray, np.ndarray]:
    """A (CH, CW) uint16 chunk with 0 (invalid), 1 and 65535 among random values, and its stored bytes."""
    rng = np.random.default_rng(2)
    raw = rng.integers(0, 65536, (CH, CW)).astype(np.uint16)
    raw[rng.random(raw.shape) < 0.2] = 0
    raw[0, :3] = (0, 1, 65535)
    b = raw.astype("<u2").tobytes()
    if shuffle:  # HDF5's shuffle filter: the low bytes of all values, then the high bytes
        u8 = np.frombuffer(b, np.uint8)
        b = np.concatenate([u8[0::2], u8[1::2]]).tobytes()
    return raw, np.frombuffer(b, np.uint8)  # read-only, as the inflate backends' bytes


# (i0, j0, hh, ww): the whole chunk, a rectangle inside it, one pixel, a chunk cut at the image border, nothing
CUTS = [(0, 0, CH, CW), (5, 7, 11, 20), (CH - 1, CW - 1, 1, 1), (0, 0, 10, CW), (3, 3, 0, 4)]


@pytest.mark.parametrize("shuffle", [False, True])
@pytest.mark.parametrize("cut", CUTS)
def test_numpy_path_converts_the_rectangle(shuffle: bool, cut: tuple[int, int, int, int]) -> None:
    raw, buf = _chunk(shuffle)
    i0, j0, hh, ww = cut
    frame = np.full((CH + 6, CW + 6), -1.0, dtype=np.float32)
    out = frame[2:2 + hh, 3:3 + ww]  # a strided view into a larger frame, as read_regions writes
    decode_numpy(buf, shuffle, CW, i0, j0, out)
    want = raw[i0:i0 + hh, j0:j0 + ww].astype(np.float32) * np.float32(1e-3)
    want[raw[i0:i0 + hh, j0:j0 + ww] == 0] = np.nan
    np.testing.assert_array_equal(out, want)
    assert (frame[:2] == -1).all() and (frame[2 + hh:] == -1).all() and (frame[:, :3] == -1).all()


@pytest.mark.skipif(not chunkdecode.HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("shuffle", [False, True])
@pytest.mark.parametrize("cut", CUTS)
def test_compiled_twin_gives_the_same_bits(shuffle: bool, cut: tuple[int, int, int, int]) -> None:
    _, buf = _chunk(shuffle)
    i0, j0, hh, ww = cut
    a = np.full((CH + 6, CW + 6), -1.0, dtype=np.float32)
    b = a.copy()
    decode_numpy(buf, shuffle, CW, i0, j0, a[2:2 + hh, 3:3 + ww])
    fn = resolve("numba")
    assert fn is not decode_numpy
    fn(buf, shuffle, CW, i0, j0, b[2:2 + hh, 3:3 + ww])
    np.testing.assert_array_equal(a.view(np.uint32), b.view(np.uint32))  # NaN payloads too


def test_auto_without_numba_is_the_numpy_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(chunkdecode, "HAVE_NUMBA", False)
    assert resolve("auto") is decode_numpy and resolve("numpy") is decode_numpy


def test_mm_to_metres_marks_zero_invalid() -> None:
    out = mm_to_metres(np.array([[0, 1, 1500, 65535]], dtype=np.uint16))
    assert np.isnan(out[0, 0]) and out.dtype == np.float32
    np.testing.assert_array_equal(out[0, 1:], np.array([1, 1500, 65535], np.float32) * np.float32(1e-3))
