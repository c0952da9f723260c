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
from mtmc3d.io.chunkdecode import Decode, mm_to_metres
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
    :mod:`mtmc3d.io.inflate`: ``auto`` = the fastest installed); ``kernels``: what un-shuffles and converts
    them (:mod:`mtmc3d.io.chunkdecode`: ``auto`` = numba when installed); every choice gives the same values.
    """

    def __init__(self, path: str | Path, camera: str | None = None, *, inflate: str = "auto",
                 kernels: str = "auto"):
        from mtmc3d.io.chunkdecode import resolve as resolve_decode
        from mtmc3d.io.hdf5 import open_read

        self.path = Path(path)
        self.camera = camera
        self.inflate_backend, self._inflate = resolve(inflate)
        self._decode = resolve_decode(kernels)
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
        self._names = frozenset(names)  # the file is read, never written: its datasets stay these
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
        return depth_dataset_name(frame) in self._names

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

    def chunks(self, frame: int) -> tuple[int, int] | None:
        """The ``(ch, cw)`` storage chunks of the frame's dataset, None for contiguous storage."""
        c = self._dataset(frame).chunks
        return None if c is None else (int(c[0]), int(c[1]))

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

    def read_regions(self, frame: int, boxes: npt.ArrayLike, into: RegionBuffer | None = None
                     ) -> npt.NDArray[np.float32]:
        """Full-size depth of ``frame`` (float32 metres) decoded only where the ``(N, 4)`` pixel boxes
        ``x1, y1, x2, y2`` need it: inside every box (outward-rounded) the values equal :meth:`read`'s; outside
        the boxes they are NaN or, near a box, :meth:`read`'s too.

        Every storage chunk overlapping a box is decompressed once. uint16 datasets with deflate (gzip, the
        AIC25 files), shuffle + deflate (the simulator's) or no filter are read as raw chunks, inflated by the
        reader's backend (:mod:`mtmc3d.io.inflate`; zlib-ng is 2.5-10x zlib), and of each chunk only the
        rectangle bounding the boxes' parts in it (:func:`chunk_parts`) is converted to metres by the reader's
        decoder (:mod:`mtmc3d.io.chunkdecode`); both release the GIL, so two threads decode two cameras in
        parallel (``run.depth_threads``; h5py's own decoding holds it). Other datasets go through h5py, one
        slab per run of adjacent chunks (:func:`chunk_rects`). Cost: proportional to the chunk area the boxes
        touch (inflate) and to the boxes' area (conversion), not to the frame (docs/benchmarks/scale.md).

        ``into``: a buffer reused from an earlier call (the array returned then is overwritten: the caller
        is done with it). Only what held values then and is not decoded now is set back to NaN, instead of
        filling a new frame with NaN (8 MiB at 1080p: more memory traffic than the conversion of its boxes).
        """
        ds = self._dataset(frame)
        h, w = ds.shape
        chunks = ds.chunks
        try:
            kind = _raw_chunk_filter(ds)
            if kind is None:
                out = np.full((h, w), np.nan, dtype=np.float32)
                for x0, y0, x1, y1 in chunk_rects(boxes, (h, w), chunks).tolist():
                    mm_to_metres(ds[y0:y1, x0:x1], out=out[y0:y1, x0:x1])
                return out
            ch, cw = chunks
            cells = chunk_parts(boxes, (h, w), (ch, cw))
            out = into.take((h, w), (ch, cw), cells) if into is not None else None
            if out is None:
                out = np.full((h, w), np.nan, dtype=np.float32)
            dsid = ds.id
            for cy, cx, x0, y0, x1, y1 in cells.tolist():  # row by row
                view = out[y0:y1, x0:x1]
                cy0, cx0 = cy * ch, cx * cw
                if not _decode_chunk(dsid, (cy0, cx0), (ch, cw), kind, self._inflate, self._decode,
                                     (y0 - cy0, x0 - cx0), view):
                    mm_to_metres(ds[y0:y1, x0:x1], out=view)  # left to h5py
        except BaseException as exc:
            if into is not None:
                into.drop()  # part written: made anew next time
            if isinstance(exc, _H5_READ_ERRORS):
                raise DepthFileError(f"{self._at(frame)}: cannot decode depth ({exc})", "corrupt") from None
            raise
        if into is not None:
            into.keep(out, (ch, cw), cells)
        return out

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> DepthReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ChunkCache:
    """One frame of one camera's depth read region by region, each storage chunk decoded (by
    :meth:`DepthReader.read`, h5py) at most once: for many small region reads of one frame by several readers
    (the track states of pipelines sharing a front, :mod:`mtmc3d.pipeline.shared`). :meth:`read` returns
    exactly :meth:`DepthReader.read`'s values (the same decoding of the same stored chunks, converted value by
    value). Memory: the chunks touched, at most one float32 frame.
    """

    def __init__(self, reader: DepthReader, frame: int):
        self.reader = reader
        self.frame = frame
        self._layout: tuple[tuple[int, int], tuple[int, int] | None] | None = None
        self._chunks: dict[tuple[int, int], npt.NDArray[np.float32]] = {}  # (cy, cx) -> the decoded chunk
        self.decoded = 0  # chunks decoded so far

    def read(self, roi: Roi) -> npt.NDArray[np.float32]:
        """:meth:`DepthReader.read` ``(frame, roi)``: float32 metres of the clipped ``x1, y1, x2, y2`` region."""
        r, frame = self.reader, self.frame
        if self._layout is None:
            self._layout = (r.shape(frame), r.chunks(frame))
        (h, w), chunks = self._layout
        if chunks is None:  # contiguous storage: nothing to share
            return r.read(frame, roi)
        x1, y1, x2, y2 = (int(v) for v in roi)
        x1, x2 = max(0, min(x1, w)), max(0, min(x2, w))
        y1, y2 = max(0, min(y1, h)), max(0, min(y2, h))
        out = np.empty((max(y2 - y1, 0), max(x2 - x1, 0)), dtype=np.float32)
        if out.size == 0:
            return out
        ch, cw = chunks
        for cy in range(y1 // ch, -(-y2 // ch)):
            for cx in range(x1 // cw, -(-x2 // cw)):
                c = self._chunks.get((cy, cx))
                cy0, cx0 = cy * ch, cx * cw
                if c is None:
                    c = r.read(frame, (cx0, cy0, min(cx0 + cw, w), min(cy0 + ch, h)))
                    self._chunks[(cy, cx)] = c
                    self.decoded += 1
                a0, a1 = max(y1, cy0), min(y2, cy0 + ch)
                b0, b1 = max(x1, cx0), min(x2, cx0 + cw)
                out[a0 - y1:a1 - y1, b0 - x1:b1 - x1] = c[a0 - cy0:a1 - cy0, b0 - cx0:b1 - cx0]
        return out


class RegionBuffer:
    """The reusable output frame of :meth:`DepthReader.read_regions` (one camera; not shared by threads): the
    float32 array and the rectangles of it that hold values (one per storage chunk), all other pixels NaN."""

    def __init__(self) -> None:
        self._array: npt.NDArray[np.float32] | None = None
        self._chunks: tuple[int, int] | None = None
        self._held: dict[tuple[int, int], tuple[int, int, int, int]] = {}  # (cy, cx) -> x0, y0, x1, y1

    def take(self, shape: tuple[int, int], chunks: tuple[int, int],
             cells: npt.NDArray[np.int64]) -> npt.NDArray[np.float32] | None:
        """The array, NaN outside the ``cells`` (:func:`chunk_parts`, which the caller overwrites), or None when
        it does not fit (another shape or chunking: the caller makes a new one)."""
        a = self._array
        if a is None or a.shape != shape or self._chunks != tuple(chunks):
            return None
        self._array = None  # the caller's until keep()
        new = {(cy, cx): (x0, y0, x1, y1) for cy, cx, x0, y0, x1, y1 in cells.tolist()}
        for key, old in self._held.items():
            for x0, y0, x1, y1 in _minus(old, new.get(key)):
                a[y0:y1, x0:x1] = np.nan
        return a

    def keep(self, array: npt.NDArray[np.float32], chunks: tuple[int, int], cells: npt.NDArray[np.int64]) -> None:
        """``array`` is NaN outside the ``cells``: reuse it next time."""
        self._array, self._chunks = array, tuple(chunks)  # type: ignore[assignment]
        self._held = {(cy, cx): (x0, y0, x1, y1) for cy, cx, x0, y0, x1, y1 in cells.tolist()}

    def drop(self) -> None:
        self._array, self._chunks, self._held = None, None, {}


def _minus(a: tuple[int, int, int, int], b: tuple[int, int, int, int] | None) -> list[tuple[int, int, int, int]]:
    """Up to four rectangles ``x0, y0, x1, y1`` covering ``a`` minus ``b`` (None = nothing)."""
    ax0, ay0, ax1, ay1 = a
    if b is None:
        return [a]
    ix0, iy0, ix1, iy1 = max(ax0, b[0]), max(ay0, b[1]), min(ax1, b[2]), min(ay1, b[3])
    if ix0 >= ix1 or iy0 >= iy1:
        return [a]
    out = [(ax0, ay0, ax1, iy0), (ax0, iy1, ax1, ay1), (ax0, iy0, ix0, iy1), (ix1, iy0, ax1, iy1)]
    return [r for r in out if r[2] > r[0] and r[3] > r[1]]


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


def _decode_chunk(dsid: Any, offset: tuple[int, int], chunks: tuple[int, int], kind: RawChunks,
                  inflate: Inflate, decode: Decode, at: tuple[int, int], out: npt.NDArray[np.float32]) -> bool:
    """Decode the (ch, cw) uint16 chunk at ``offset`` from its stored bytes (inflated with ``inflate``), its
    rows and columns from ``at`` (within the chunk) un-shuffled and converted to metres by ``decode`` into
    ``out``; False when the chunk is not stored or does not decode to a whole chunk (h5py then decodes it, or
    reports the error)."""
    ch, cw = chunks
    size = ch * cw * 2
    try:
        mask, data = dsid.read_direct_chunk(offset)
    except (OSError, ValueError, KeyError, RuntimeError):
        return False
    if mask:  # a filter was skipped for this chunk (HDF5 does that when a chunk does not compress): h5py decodes it
        return False
    if kind.deflate:
        try:
            data = inflate(data, size)
        except INFLATE_ERRORS:
            return False
    if len(data) != size:
        return False
    decode(np.frombuffer(data, dtype=np.uint8), kind.shuffle, cw, at[0], at[1], out)
    return True


def _needed_chunks(boxes: npt.ArrayLike, shape: tuple[int, int], chunks: tuple[int, int]) -> npt.NDArray[np.bool_]:
    """(ny, nx) grid of the ``chunks``-sized storage chunks of an ``(H, W)`` dataset: True where one of the
    ``(N, 4)`` float pixel boxes (outward-rounded, clipped, non-finite and empty ones dropped) overlaps."""
    h, w = shape
    x0, y0, x1, y1 = _clipped(boxes, shape)
    ch, cw = int(chunks[0]), int(chunks[1])
    ny, nx = -(-h // ch), -(-w // cw)
    cy, cx = np.arange(ny), np.arange(nx)
    rows = (y0[:, None] // ch <= cy) & (cy < -(-y1[:, None] // ch))  # (N, ny): box spans chunk row
    cols = (x0[:, None] // cw <= cx) & (cx < -(-x1[:, None] // cw))  # (N, nx)
    return (rows.T.astype(np.int64) @ cols.astype(np.int64)) > 0


def _clipped(boxes: npt.ArrayLike, shape: tuple[int, int]) -> tuple[npt.NDArray[np.int64], ...]:
    """``x0, y0, x1, y1`` (each (N,)) of the finite, non-empty boxes, outward-rounded and clipped to the image."""
    h, w = shape
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    b = b[np.all(np.isfinite(b), axis=1)]
    x0 = np.clip(np.floor(b[:, 0]), 0, w).astype(np.int64)
    y0 = np.clip(np.floor(b[:, 1]), 0, h).astype(np.int64)
    x1 = np.clip(np.ceil(b[:, 2]), 0, w).astype(np.int64)
    y1 = np.clip(np.ceil(b[:, 3]), 0, h).astype(np.int64)
    live = (x1 > x0) & (y1 > y0)
    return x0[live], y0[live], x1[live], y1[live]


def chunk_parts(boxes: npt.ArrayLike, shape: tuple[int, int], chunks: tuple[int, int]) -> npt.NDArray[np.int64]:
    """(K, 6) ``cy, cx, x0, y0, x1, y1`` per storage chunk (``chunks = (ch, cw)``) of an ``(H, W)`` dataset that
    any of the ``(N, 4)`` float pixel boxes (outward-rounded) overlaps, row by row: its chunk-grid row and
    column and the rectangle (half-open pixels) bounding the boxes' parts inside it. Vectorised over
    (box, chunk) pairs: O(N x chunks)."""
    h, w = shape
    x0, y0, x1, y1 = _clipped(boxes, shape)
    ch, cw = int(chunks[0]), int(chunks[1])
    gy = np.arange(-(-h // ch)) * ch
    gx = np.arange(-(-w // cw)) * cw
    iy0, iy1 = np.maximum(y0[:, None], gy), np.minimum(y1[:, None], np.minimum(gy + ch, h))  # (N, ny)
    ix0, ix1 = np.maximum(x0[:, None], gx), np.minimum(x1[:, None], np.minimum(gx + cw, w))  # (N, nx)
    ok = (iy1 > iy0)[:, :, None] & (ix1 > ix0)[:, None, :]  # (N, ny, nx): box overlaps chunk
    big = np.int64(max(h, w) + 1)
    rx0 = np.where(ok, ix0[:, None, :], big).min(axis=0, initial=big)
    ry0 = np.where(ok, iy0[:, :, None], big).min(axis=0, initial=big)
    rx1 = np.where(ok, ix1[:, None, :], -1).max(axis=0, initial=-1)
    ry1 = np.where(ok, iy1[:, :, None], -1).max(axis=0, initial=-1)
    cy, cx = np.nonzero(rx1 >= 0)
    cells = np.stack([cy, cx, rx0[cy, cx], ry0[cy, cx], rx1[cy, cx], ry1[cy, cx]], axis=1)
    return cells.astype(np.int64).reshape(-1, 6)


def chunk_rects(boxes: npt.ArrayLike, shape: tuple[int, int],
                chunks: tuple[int, int] | None) -> npt.NDArray[np.int64]:
    """(K, 4) rectangles ``x0, y0, x1, y1`` (half-open pixels) covering, once each, the storage chunks of an
    ``(H, W)`` dataset chunked ``(ch, cw)`` that overlap any of the ``(N, 4)`` float pixel boxes (outward-
    rounded); one rectangle per run of adjacent needed chunks in a chunk row. ``chunks=None`` (contiguous
    storage) gives the rounded boxes themselves. Vectorised over boxes and chunk rows / columns.
    """
    h, w = shape
    if chunks is None:
        return np.stack(_clipped(boxes, shape), axis=1).reshape(-1, 4)
    ch, cw = int(chunks[0]), int(chunks[1])
    need = _needed_chunks(boxes, shape, (ch, cw))
    ny = need.shape[0]
    pad = np.zeros((ny, 1), dtype=np.int8)
    edges = np.diff(np.concatenate([pad, need.astype(np.int8), pad], axis=1), axis=1)
    sr, sc = np.nonzero(edges == 1)
    _, ec = np.nonzero(edges == -1)
    return np.stack([sc * cw, sr * ch, np.minimum(ec * cw, w), np.minimum((sr + 1) * ch, h)], axis=1).astype(np.int64)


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
