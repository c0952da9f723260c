"""Fast depth / mask writing for rendered frames whose background never changes.

Most HDF5 chunks of a static camera's depth frame are identical to the empty scene's (agents cover a few
percent of the image). :class:`StaticChunkDepthWriter` is the io layer's :class:`~mtmc3d.io.depth.DepthWriter`
(same file, same dataset names, gzip) with the HDF5 *shuffle* filter added and chunks written pre-compressed
through ``write_direct_chunk``: a chunk equal to the reference (static) frame's is compressed once and its
bytes reused. The files are ordinary gzip(+shuffle) datasets that any HDF5 reader decodes; output bytes depend
only on the data (zlib at a fixed level is deterministic).

Cost per frame: one comparison of the frame with the reference (O(H W)) plus zlib of the changed chunks only.
"""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.io.depth import DepthWriter, depth_dataset_name
from mtmc3d.io.masks import MASK_NAME, MaskWriter


def _shuffled(chunk: npt.NDArray[np.uint16], level: int) -> bytes:
    """HDF5 shuffle (all low bytes, then all high bytes) then zlib, of one full-size chunk."""
    raw = np.ascontiguousarray(chunk, dtype="<u2").view(np.uint8).reshape(-1, 2)
    return zlib.compress(np.ascontiguousarray(raw.T).tobytes(), level)


class _ChunkCache:
    """Compressed-chunk cache against one reference frame (chunk side ``chunk`` pixels, zlib ``level``)."""

    def __init__(self, chunk: int, level: int):
        self.chunk, self.level = chunk, level
        self.reference: npt.NDArray[np.uint16] | None = None
        self._cache: dict[tuple[int, int], bytes] = {}

    def set_reference(self, ref: npt.NDArray[np.uint16]) -> None:
        self.reference = np.ascontiguousarray(ref, dtype=np.uint16)
        self._cache.clear()

    def write(self, f: Any, name: str, arr: npt.NDArray[np.uint16]) -> None:
        h, w = arr.shape
        c = self.chunk
        ds = f.create_dataset(name, shape=(h, w), dtype=np.uint16, chunks=(min(h, c), min(w, c)),
                              compression="gzip", compression_opts=self.level, shuffle=True, track_times=False)
        ch, cw = min(h, c), min(w, c)
        ref = self.reference if self.reference is not None and self.reference.shape == arr.shape else None
        for r0 in range(0, h, ch):
            for c0 in range(0, w, cw):
                block = arr[r0:r0 + ch, c0:c0 + cw]
                static = ref is not None and np.array_equal(block, ref[r0:r0 + ch, c0:c0 + cw])
                data = self._cache.get((r0, c0)) if static else None
                if data is None:
                    full = block
                    if block.shape != (ch, cw):
                        full = np.zeros((ch, cw), dtype=np.uint16)
                        full[:block.shape[0], :block.shape[1]] = block
                    data = _shuffled(full, self.level)
                    if static:
                        self._cache[(r0, c0)] = data
                ds.id.write_direct_chunk((r0, c0), data, 0)


class StaticChunkDepthWriter(DepthWriter):
    """A DepthWriter that reuses the compressed chunks equal to a reference frame (see module docstring)."""

    def __init__(self, path: Any, *, level: int = 1, chunk: int = 256,
                 reference: npt.NDArray[np.uint16] | None = None):
        super().__init__(path, compression="gzip", level=level, chunk=chunk)
        self._cc = _ChunkCache(chunk, level)
        if reference is not None:
            self._cc.set_reference(reference)

    def write(self, frame: int, depth_mm: npt.NDArray[Any]) -> None:
        arr = np.asarray(depth_mm)
        if arr.ndim != 2:
            raise ValueError(f"depth frame {frame}: expected (H, W), got {arr.shape}")
        self._cc.write(self._f, depth_dataset_name(frame), arr.astype(np.uint16, copy=False))


class StaticChunkMaskWriter(MaskWriter):
    """A MaskWriter (uint16 object id + 1) reusing compressed background-only chunks."""

    def __init__(self, path: Any, *, level: int = 1, chunk: int = 256, shape: tuple[int, int] | None = None):
        super().__init__(path, level=level)
        self._cc = _ChunkCache(chunk, level)
        if shape is not None:
            self._cc.set_reference(np.zeros(shape, dtype=np.uint16))

    def write(self, frame: int, instance: npt.NDArray[Any]) -> None:
        self._cc.write(self._f, MASK_NAME.format(frame=frame), np.asarray(instance).astype(np.uint16, copy=False))
