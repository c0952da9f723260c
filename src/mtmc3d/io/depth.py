"""AIC25 depth maps: ``depth_maps/<cam>.h5``, one dataset per frame at the root.

Dataset name ``distance_to_image_plane_{frame:05d}.png``, a decoded uint16 (H, W) array of z-depth along the
optical axis in millimetres (0 = no surface), usually gzip-compressed. Real files are 5-13 GB per camera, so
the reader opens the file once and reads one frame (or one region of a frame: only the HDF5 chunks that
overlap it are decompressed) at a time. Output of :meth:`DepthReader.read` is float32 metres with NaN where
the depth is invalid.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import DepthFileError, SceneFormatError, where
from mtmc3d.io.atomic import AtomicOutput, atomic_path
from mtmc3d.io.inflate import INFLATE_ERRORS, Inflate, resolve

DEPTH_NAME = "distance_to_image_plane_{frame:05d}.png"
_DEPTH_RE = re.compile(r"^distance_to_image_plane_(\d+)\.png$")

# What h5py raises for a file that is truncated or corrupt after a successful open (a chunk that does not
# inflate, a damaged object header or B-tree).
_H5_READ_ERRORS = (OSError, RuntimeError, KeyError)

Roi = tuple[int, int, int, int]  # x1, y1, x2, y2 in pixels, half-open, clipped to the image


def depth_dataset_name(frame: int) -> str:
    return DEPTH_NAME.format(frame=frame)


class DepthReader:
    """Frame-by-frame reader of one camera's depth file. Use as a context manager or call :meth:`close`.

    ``inflate``: the library that inflates raw chunks in :meth:`read_regions` (``run.inflate``,
    :mod:`mtmc3d.io.inflate`: ``auto`` = the fastest installed); every choice gives the same values.
    """

    def __init__(self, path: str | Path, camera: str | None = None, *, inflate: str = "auto"):
        from mtmc3d.io.hdf5 import open_read

        self.path = Path(path)
        self.camera = camera
        self.inflate_backend, self._inflate = resolve(inflate)
        try:
            self._f: Any = open_read(self.path)
        except (OSError, ValueError) as exc:
            raise DepthFileError(f"{self._at()}: cannot open depth file as HDF5 ({exc})", "not_hdf5") from None
        try:
            names = list(self._f.keys())
        except _H5_READ_ERRORS as exc:
            self._f.close()
            raise DepthFileError(f"{self._at()}: cannot list the depth datasets ({exc})", "corrupt") from None
        frames = []
        for name in names:
            m = _DEPTH_RE.match(name)
            if m:
                frames.append(int(m.group(1)))
        self._frames = sorted(frames)
        self._shape: tuple[int, int] | None = None
        if self._frames:  # the kind of the file is checked now, not at the first frame the tracker reads
            try:
                self._dataset(self._frames[0])
            except DepthFileError:
                self._f.close()
                raise

    def _at(self, frame: int | None = None) -> str:
        return where(self.path, camera=self.camera, frame=frame)

    @property
    def frames(self) -> list[int]:
        """Sorted frame numbers that have a depth dataset."""
        return list(self._frames)

    def __contains__(self, frame: int) -> bool:
        """Whether the file has a dataset for ``frame`` (False = the frame's depth is legitimately absent)."""
        try:
            return depth_dataset_name(frame) in self._f
        except _H5_READ_ERRORS as exc:
            raise DepthFileError(f"{self._at(frame)}: cannot look up the depth dataset ({exc})", "corrupt") from None

    def _dataset(self, frame: int) -> Any:
        """The frame's dataset; :class:`DepthFileError` when it is not a 2-D integer (millimetre) array."""
        import h5py

        name = depth_dataset_name(frame)
        try:
            ds = self._f[name]
        except KeyError:
            raise SceneFormatError(f"{self._at(frame)}: dataset {name!r} not found") from None
        except _H5_READ_ERRORS as exc:
            raise DepthFileError(f"{self._at(frame)}: dataset {name!r}: cannot open ({exc})", "corrupt") from None
        if not isinstance(ds, h5py.Dataset):
            raise DepthFileError(f"{self._at(frame)}: {name!r} is a {type(ds).__name__}, expected a dataset",
                                 "not_dataset")
        if ds.ndim != 2:
            raise DepthFileError(f"{self._at(frame)}: dataset {name!r}: expected a 2-D (H, W) array, got shape "
                                 f"{ds.shape}", "not_2d")
        if ds.dtype.kind == "f":
            raise DepthFileError(f"{self._at(frame)}: dataset {name!r}: dtype {ds.dtype} is floating point; AIC25 "
                                 "depth is uint16 millimetres (metres stored as float would be read 1000x too "
                                 "near): convert it with round(depth_m * 1000).astype(uint16)", "float_depth")
        if ds.dtype.kind not in "ui":
            raise DepthFileError(f"{self._at(frame)}: dataset {name!r}: dtype {ds.dtype}, expected uint16 "
                                 "millimetres", "wrong_dtype")
        return ds

    def shape(self, frame: int) -> tuple[int, int]:
        return tuple(self._dataset(frame).shape)  # type: ignore[return-value]

    def read_raw(self, frame: int, roi: Roi | None = None) -> npt.NDArray[Any]:
        """The stored array (uint16 millimetres) for ``frame``, optionally only the region ``roi``."""
        ds = self._dataset(frame)
        try:
            if roi is None:
                return ds[()]
            h, w = ds.shape
            x1, y1, x2, y2 = (int(v) for v in roi)
            x1, x2 = max(0, min(x1, w)), max(0, min(x2, w))
            y1, y2 = max(0, min(y1, h)), max(0, min(y2, h))
            return ds[y1:y2, x1:x2]
        except _H5_READ_ERRORS as exc:
            raise DepthFileError(f"{self._at(frame)}: cannot decode depth ({exc})", "corrupt") from None

    def read(self, frame: int, roi: Roi | None = None) -> npt.NDArray[np.float32]:
        """Depth of ``frame`` in metres (float32, NaN = invalid / no surface), optionally a region."""
        return mm_to_metres(self.read_raw(frame, roi))

    def read_regions(self, frame: int, boxes: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """Full-size depth of ``frame`` (float32 metres) decoded only where the ``(N, 4)`` pixel boxes
        ``x1, y1, x2, y2`` need it, NaN elsewhere.

        Every storage chunk overlapping a box is decompressed once; inside every box the values equal
        :meth:`read`'s. uint16 datasets with deflate (gzip, the AIC25 files), shuffle + deflate (the
        simulator's) or no filter are read as raw chunks and inflated by the reader's backend
        (:mod:`mtmc3d.io.inflate`; zlib-ng is 2.5-10x zlib), which releases the GIL (so two threads decode
        two cameras in parallel, ``run.depth_threads``; h5py's own decoding holds it); others go through
        h5py, one slab per run of adjacent chunks. Cost: proportional to the chunk area the
        boxes touch instead of the frame (see docs/benchmarks/scale.md).
        """
        ds = self._dataset(frame)
        h, w = ds.shape
        out = np.full((h, w), np.nan, dtype=np.float32)
        rects = chunk_rects(boxes, (h, w), ds.chunks).tolist()
        try:
            kind = _raw_chunk_filter(ds)
            for x0, y0, x1, y1 in rects:
                if kind is None:
                    mm_to_metres(ds[y0:y1, x0:x1], out=out[y0:y1, x0:x1])
                    continue
                ch, cw = ds.chunks
                for cx in range(x0, x1, cw):
                    raw = _read_chunk(ds, (y0, cx), (ch, cw), kind, self._inflate)
                    hh, ww = min(ch, h - y0), min(cw, w - cx)
                    # an unallocated or odd chunk is left to h5py
                    mm_to_metres(ds[y0:y0 + hh, cx:cx + ww] if raw is None else raw[:hh, :ww],
                                 out=out[y0:y0 + hh, cx:cx + ww])
        except _H5_READ_ERRORS as exc:
            raise DepthFileError(f"{self._at(frame)}: cannot decode depth ({exc})", "corrupt") from None
        return out

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> DepthReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class RawChunks:
    """How the stored chunks of a chunked uint16 dataset decode outside h5py: HDF5's byte shuffle undone
    (``shuffle``) after inflating (``deflate``)."""

    shuffle: bool
    deflate: bool


def _raw_chunk_filter(ds: Any) -> RawChunks | None:
    """For a chunked uint16 dataset whose filters are none, deflate, or shuffle + deflate (the AIC25 and the
    simulator's files): how to decode its stored chunks; ``None`` when h5py must (other filters, other dtypes,
    contiguous storage)."""
    import h5py

    if ds.chunks is None or ds.dtype != np.dtype("<u2"):
        return None
    plist = ds.id.get_create_plist()
    ids = tuple(plist.get_filter(i)[0] for i in range(plist.get_nfilters()))
    kinds = {(): RawChunks(False, False), (h5py.h5z.FILTER_DEFLATE,): RawChunks(False, True),
             (h5py.h5z.FILTER_SHUFFLE, h5py.h5z.FILTER_DEFLATE): RawChunks(True, True)}
    return kinds.get(ids)


def _read_chunk(ds: Any, offset: tuple[int, int], chunks: tuple[int, int], kind: RawChunks,
                inflate: Inflate) -> npt.NDArray[Any] | None:
    """The (ch, cw) uint16 chunk at ``offset`` from its stored bytes (inflated with ``inflate`` and
    un-shuffled as its filters say), or None when the chunk is not stored or does not decode to a whole chunk
    (h5py then decodes it, or reports the error)."""
    ch, cw = chunks
    size = ch * cw * 2
    try:
        mask, data = ds.id.read_direct_chunk(offset)
    except (OSError, ValueError, KeyError, RuntimeError):
        return None
    if mask:  # a filter was skipped for this chunk (HDF5 does that when a chunk does not compress): h5py decodes it
        return None
    if kind.deflate:
        try:
            data = inflate(data, size)
        except INFLATE_ERRORS:
            return None
    if len(data) != size:
        return None
    if kind.shuffle:  # HDF5 shuffle: all low bytes, then all high bytes (shift + or: 13x a transposed copy)
        u8 = np.frombuffer(data, dtype=np.uint8)
        n = ch * cw
        return ((u8[n:].astype(np.uint16) << 8) | u8[:n]).reshape(ch, cw)
    return np.frombuffer(data, dtype="<u2").reshape(ch, cw)


def chunk_rects(boxes: npt.ArrayLike, shape: tuple[int, int],
                chunks: tuple[int, int] | None) -> npt.NDArray[np.int64]:
    """(K, 4) rectangles ``x0, y0, x1, y1`` (half-open pixels) covering, once each, the storage chunks of an
    ``(H, W)`` dataset chunked ``(ch, cw)`` that overlap any of the ``(N, 4)`` float pixel boxes (outward-
    rounded); one rectangle per run of adjacent needed chunks in a chunk row. ``chunks=None`` (contiguous
    storage) gives the rounded boxes themselves. Vectorised: a 2-D difference array over the chunk grid.
    """
    h, w = shape
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    b = b[np.all(np.isfinite(b), axis=1)]
    x0 = np.clip(np.floor(b[:, 0]), 0, w).astype(np.int64)
    y0 = np.clip(np.floor(b[:, 1]), 0, h).astype(np.int64)
    x1 = np.clip(np.ceil(b[:, 2]), 0, w).astype(np.int64)
    y1 = np.clip(np.ceil(b[:, 3]), 0, h).astype(np.int64)
    live = (x1 > x0) & (y1 > y0)
    x0, y0, x1, y1 = x0[live], y0[live], x1[live], y1[live]
    if chunks is None or x0.size == 0:
        return np.stack([x0, y0, x1, y1], axis=1).reshape(-1, 4)
    ch, cw = int(chunks[0]), int(chunks[1])
    ny, nx = -(-h // ch), -(-w // cw)
    cx0, cy0, cx1, cy1 = x0 // cw, y0 // ch, -(-x1 // cw), -(-y1 // ch)
    diff = np.zeros((ny + 1, nx + 1), dtype=np.int64)
    np.add.at(diff, (cy0, cx0), 1)
    np.add.at(diff, (cy0, cx1), -1)
    np.add.at(diff, (cy1, cx0), -1)
    np.add.at(diff, (cy1, cx1), 1)
    need = diff.cumsum(axis=0).cumsum(axis=1)[:ny, :nx] > 0
    pad = np.zeros((ny, 1), dtype=np.int8)
    edges = np.diff(np.concatenate([pad, need.astype(np.int8), pad], axis=1), axis=1)
    sr, sc = np.nonzero(edges == 1)
    _, ec = np.nonzero(edges == -1)
    return np.stack([sc * cw, sr * ch, np.minimum(ec * cw, w), np.minimum((sr + 1) * ch, h)], axis=1).astype(np.int64)


def mm_to_metres(raw: npt.NDArray[Any], out: npt.NDArray[np.float32] | None = None) -> npt.NDArray[np.float32]:
    """uint16 millimetres -> float32 metres with 0 (and non-finite) -> NaN, into ``out`` (same shape) when given."""
    if out is None:
        out = np.empty(raw.shape, dtype=np.float32)
    np.multiply(raw, np.float32(1e-3), out=out, dtype=np.float32)  # each value to float32, then the product
    np.copyto(out, np.float32(np.nan), where=~(out > 0))
    return out


class DepthWriter(AtomicOutput):
    """Writes an AIC25 depth file, one frame at a time; the file appears atomically on :meth:`close`."""

    def __init__(self, path: str | Path, *, compression: str | None = "gzip", level: int = 4,
                 chunk: int = 256):
        import h5py

        self.path = Path(path)
        self._atomic = atomic_path(self.path)
        self._tmp = self._atomic.__enter__()
        self._f: Any = h5py.File(self._tmp, "w", libver="earliest", track_order=False)
        self._compression = compression
        self._level = level
        self._chunk = chunk

    def write(self, frame: int, depth_mm: npt.NDArray[Any]) -> None:
        arr = np.asarray(depth_mm)
        if arr.ndim != 2:
            raise ValueError(f"depth frame {frame}: expected (H, W), got {arr.shape}")
        arr = arr.astype(np.uint16, copy=False)
        h, w = arr.shape
        kw: dict[str, Any] = {"chunks": (min(h, self._chunk), min(w, self._chunk)), "track_times": False}
        if self._compression:
            kw["compression"] = self._compression
            if self._compression == "gzip":
                kw["compression_opts"] = self._level
        self._f.create_dataset(depth_dataset_name(frame), data=arr, **kw)

    def _release(self) -> None:
        self._f.close()
