"""Inflated depth chunks -> float32 metres in place: HDF5's byte shuffle undone and uint16 millimetres converted
(``mm * float32(1e-3)`` in float32, 0 -> NaN) in one pass over a rectangle of the chunk (the part the frame's
boxes need), straight into the output frame.

The numpy path (:func:`decode_numpy`) un-shuffles with a shift and an or, then converts with
:func:`mm_to_metres` (a multiply and a masked copy): five passes and three temporaries per chunk. The compiled
twin (numba, ``pip install mtmc3d[fast]``; :mod:`mtmc3d.core.jit`) reads each stored pixel's two bytes once and
writes its float once; it releases the GIL (``nogil``), so the two threads of ``run.depth_threads`` convert as
they inflate, in parallel. Both give the same bits (one IEEE float32
multiply per pixel; tested). Cost O(chunk pixels) either way. ``kernels``: ``auto`` (numba when it is
installed and compiles), ``numba``, ``numpy``; the depth reader takes ``lift.kernels``. Speed:
docs/benchmarks/scale.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.jit import HAVE_NUMBA

#: ``decode(buf, shuffle, cw, i0, j0, out)``: ``buf`` the inflated chunk as uint8 (``2 * ch * cw`` bytes), ``cw``
#: the stored chunk width, ``out`` the (hh, ww) float32 view of the frame that receives the chunk's rows
#: ``i0 .. i0 + hh`` and columns ``j0 .. j0 + ww``.
Decode = Callable[[npt.NDArray[np.uint8], bool, int, int, int, npt.NDArray[np.float32]], None]

MM_TO_M = np.float32(1e-3)


def mm_to_metres(raw: npt.NDArray[Any], out: npt.NDArray[np.float32] | None = None) -> npt.NDArray[np.float32]:
    """uint16 millimetres -> float32 metres with 0 (and non-finite) -> NaN, into ``out`` (same shape) when given."""
    if out is None:
        out = np.empty(raw.shape, dtype=np.float32)
    np.multiply(raw, MM_TO_M, out=out, dtype=np.float32)  # each value to float32, then the product
    np.copyto(out, np.float32(np.nan), where=~(out > 0))
    return out


def decode_numpy(buf: npt.NDArray[np.uint8], shuffle: bool, cw: int, i0: int, j0: int,
                 out: npt.NDArray[np.float32]) -> None:
    """The numpy path of :data:`Decode` (the reference)."""
    n = buf.shape[0] // 2
    hh, ww = out.shape
    if shuffle:  # HDF5 shuffle: all low bytes, then all high bytes (shift + or: 13x a transposed copy)
        lo, hi = buf[:n].reshape(-1, cw), buf[n:].reshape(-1, cw)
        rows, cols = slice(i0, i0 + hh), slice(j0, j0 + ww)
        raw = (hi[rows, cols].astype(np.uint16) << 8) | lo[rows, cols]
    else:
        raw = buf.view("<u2").reshape(-1, cw)[i0:i0 + hh, j0:j0 + ww]
    mm_to_metres(raw, out=out)


def _decode(buf: Any, shuffle: bool, cw: int, i0: int, j0: int, out: Any) -> None:  # pragma: no cover - compiled
    hh, ww = out.shape
    n = buf.shape[0] // 2
    scale = np.float32(0.001)
    nan = np.float32(np.nan)
    for i in range(hh):
        for j in range(ww):
            k = (i0 + i) * cw + j0 + j
            if shuffle:
                v = np.uint16(buf[k]) | (np.uint16(buf[n + k]) << np.uint16(8))
            else:
                v = np.uint16(buf[2 * k]) | (np.uint16(buf[2 * k + 1]) << np.uint16(8))
            out[i, j] = np.float32(v) * scale if v != 0 else nan


def _probe(kernel: Any) -> None:
    """Compile the signatures the reader uses: writable and read-only buffers, both filters, and a whole
    (C-contiguous) or sliced (strided, as ``read_regions`` passes a rectangle of the frame) output."""
    out = np.empty((2, 4), dtype=np.float32)
    for buf in (np.zeros(8, np.uint8), np.frombuffer(bytes(8), np.uint8)):
        for shuffle in (False, True):
            kernel(buf, shuffle, 2, 0, 0, out[:1, :2].copy())
            kernel(buf, shuffle, 2, 0, 0, out[:1, 1:3])


def resolve(kernels: str = "auto") -> Decode:
    """The decoder for ``kernels`` ('auto', 'numba', 'numpy'; :func:`mtmc3d.core.jit.compiled`): 'auto' falls
    back to numpy (one warning) when numba is missing or does not compile."""
    from mtmc3d.core import jit

    if not HAVE_NUMBA and kernels == "auto":  # the module's flag (tests hide numba through it)
        return decode_numpy
    kernel = jit.compiled(_decode, _probe, kernels)
    return decode_numpy if kernel is None else kernel  # type: ignore[no-any-return]
