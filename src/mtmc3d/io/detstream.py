"""Frame-by-frame reading of a frame-sorted MOT-det file and its side files, in memory bounded by a window.

:class:`~mtmc3d.io.motdet.DetectionTable` parses a whole camera file at start (~64 B per row plus the
memory-mapped side files, whose touched pages stay in the process's RSS): for a 9000-frame AIC25 camera with
512-D embeddings that is ~0.4 GB per camera. :class:`DetectionStream` keeps only an index of the frames
(five integers per frame) and the rows of a window of ``window`` consecutive frames:

- **open** (:func:`open_detections`): one pass over the text in blocks of ~1 MiB (numpy's C parser per
  block, the same checks as the table; a block that fails them is re-read by the table's line-by-line
  parser, which names the line and field), recording for every frame its first row, row count and byte
  range; the side files' headers are checked (row count, shape) and their values scanned for NaN / inf in
  blocks read with ``np.fromfile`` (no memory map, so nothing stays resident). Files whose frames are not
  in non-decreasing order, or with blank or comment lines, are read as a whole table instead (the stream
  needs each frame's rows to be one contiguous byte range).
- **frame(f)**: when ``f`` is outside the window, the next ``window`` frames from ``f`` on are read with one
  seek + read of their byte range (and of their side-file rows) and parsed at once; a frame is then a
  slice of the window's arrays. The pipeline asks for frames in increasing order, so every byte is read
  twice in all (index pass + window).

Returns the same :class:`~mtmc3d.core.types.Detections` as the table (``det_index`` = file row; pinned by
tests/test_io_detstream.py). Cost: O(rows) for the index pass; per frame O(rows of the frame) amortised.
Memory: O(frames) for the index + O(window x rows per frame x (1 + embedding dim)) for the window.
"""

from __future__ import annotations

import io
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import Detections
from mtmc3d.io.motdet import (
    COLUMNS,
    MOT_COLUMNS,
    NPY_HEADER_ERRORS,
    DetectionTable,
    _parse_rows,
    _rows_ok,
    native_rows,
    read_detections,
    resolve_side_paths,
)

BLOCK_BYTES = 1 << 20  # text read per step of the index pass
SIDE_BLOCK_ROWS = 4096  # side-file rows checked per step (bounded transient memory)


class _Unstreamable(Exception):
    """The file is valid for the table reader but cannot be streamed (unsorted, blank / comment lines)."""


@dataclass(frozen=True)
class _Side:
    """A row-aligned ``.npy`` side file read by rows without a memory map."""

    path: Path
    what: str  # "embeddings" or "keypoints", for messages
    offset: int  # bytes before row 0
    row_shape: tuple[int, ...]
    dtype: np.dtype

    @property
    def row_items(self) -> int:
        return int(np.prod(self.row_shape)) if self.row_shape else 1

    def rows(self, a: int, b: int, fh: io.BufferedReader) -> npt.NDArray[np.float32]:
        """Rows ``a:b`` as float32, checked finite (the error names the file and the row)."""
        n = b - a
        fh.seek(self.offset + a * self.row_items * self.dtype.itemsize)
        arr = np.fromfile(fh, dtype=self.dtype, count=n * self.row_items)
        if arr.shape[0] != n * self.row_items:
            raise SceneFormatError(f"{self.path}: truncated: rows {a}..{b - 1} cannot be read")
        arr = arr.reshape((n, *self.row_shape)).astype(np.float32, copy=False)
        fin = np.isfinite(arr.reshape(n, -1)).all(axis=1)
        if not fin.all():
            raise SceneFormatError(f"{self.path}: {self.what}: row {a + int(np.flatnonzero(~fin)[0])} has NaN or "
                                   "infinite values")
        return arr


def _open_side(path: Path, n: int, ndim: int, what: str) -> _Side:
    """Header of a side file: ``ndim`` = 2 for (N, D) embeddings, 3 for (N, K, 3) keypoints; every row is
    then scanned for NaN / inf in blocks (bounded memory)."""
    try:
        with open(path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else \
                np.lib.format.read_array_header_2_0
            shape, fortran, dtype = read_header(fh)
            offset = fh.tell()
    except NPY_HEADER_ERRORS as exc:
        raise SceneFormatError(f"{path}: cannot read {what} array ({exc})") from None
    if len(shape) != ndim or (ndim == 3 and shape[2] != 3):
        want = "(N, D)" if ndim == 2 else "(N, K, 3)"
        raise SceneFormatError(f"{path}: {what}: expected shape {want}, got {tuple(shape)}")
    if shape[0] != n:
        raise SceneFormatError(f"{path}: {what}: {shape[0]} rows but the detection file has {n} rows "
                               "(side files must be row-aligned with the .txt)")
    need = math.prod(int(v) for v in shape) * np.dtype(dtype).itemsize
    have = path.stat().st_size - offset
    if have < need:
        raise SceneFormatError(f"{path}: {what}: truncated: shape {tuple(shape)} needs {need} bytes of data, the "
                               f"file has {have}")
    if (fortran and len(shape) > 1 and shape[0] > 1 and int(np.prod(shape[1:])) > 1) or dtype.kind not in "fiu":
        raise _Unstreamable("side file not readable by rows")  # (e.g. saved as X.T, or bool): read whole
    side = _Side(path=path, what=what, offset=offset, row_shape=tuple(int(v) for v in shape[1:]), dtype=np.dtype(dtype))
    with open(path, "rb") as fh:
        for a in range(0, n, SIDE_BLOCK_ROWS):
            side.rows(a, min(n, a + SIDE_BLOCK_ROWS), fh)
    return side


def _block_rows(chunk: bytes) -> tuple[np.ndarray, npt.NDArray[np.int64]]:
    """``(rows (k, 8), line start offsets (k + 1,))`` of a block of whole lines (either layout, as ``mtmc3d``
    rows); raises ``_Unstreamable``
    for blank / comment lines and ``ValueError`` for anything numpy's parser or the checks reject."""
    buf = np.frombuffer(chunk, dtype=np.uint8)
    ends = np.flatnonzero(buf == 10)
    if ends.size == 0 or ends[-1] != len(chunk) - 1:
        ends = np.append(ends, len(chunk))  # last line without a newline
    starts = np.r_[0, ends[:-1] + 1]
    length = ends - starts
    if np.any(length == 0) or np.any(buf[np.minimum(starts, len(chunk) - 1)] == ord("#")):
        raise _Unstreamable("blank or comment line")
    if np.any((length == 1) & (buf[np.minimum(starts, len(chunk) - 1)] == 13)):
        raise _Unstreamable("blank line")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = np.loadtxt(io.StringIO(chunk.decode("utf-8"), newline=None), delimiter=",", comments=None,
                       dtype=np.float64, ndmin=2)
    if m.shape[0] != starts.shape[0] or m.shape[1] not in (len(COLUMNS), len(MOT_COLUMNS)):
        raise ValueError("rows rejected")
    m = native_rows(m)
    if not _rows_ok(m):
        raise ValueError("rows rejected")
    return m, np.append(starts, len(chunk)).astype(np.int64)


def _to_detections(m: np.ndarray, first_row: int) -> tuple[np.ndarray, ...]:
    xyxy = np.column_stack([m[:, 2], m[:, 3], m[:, 2] + m[:, 4], m[:, 3] + m[:, 5]])
    return (xyxy, m[:, 6].copy(), m[:, 7].astype(np.int64), np.arange(first_row, first_row + m.shape[0]),
            m[:, 1].astype(np.int64))


class DetectionStream:
    """One camera's detections read frame by frame (see module docstring); build with :func:`open_detections`.

    Attributes:
        path: the ``.txt`` file. frames: sorted distinct 0-based frames with rows.
    """

    def __init__(self, path: Path, frames: npt.NDArray[np.int64], row0: npt.NDArray[np.int64],
                 byte0: npt.NDArray[np.int64], n_rows: int, emb: _Side | None, kpt: _Side | None, window: int):
        self.path = path
        self._frames = frames
        self._row0 = row0  # (F + 1,) first row of each frame, then n_rows
        self._byte0 = byte0  # (F + 1,) first byte of each frame, then the end of the last row
        self._n = n_rows
        self._emb, self._kpt = emb, kpt
        self._window = max(int(window), 1)
        self._win: tuple[int, int] | None = None  # frame-index range [k0, k1) held in memory
        self._arrays: tuple[np.ndarray, ...] = ()
        self._side: tuple[np.ndarray | None, np.ndarray | None] = (None, None)

    def __len__(self) -> int:
        return self._n

    @property
    def frames(self) -> list[int]:
        return self._frames.tolist()

    @property
    def has_embeddings(self) -> bool:
        return self._emb is not None

    @property
    def has_keypoints(self) -> bool:
        return self._kpt is not None

    def _load(self, k0: int) -> None:
        k1 = min(k0 + self._window, self._frames.shape[0])
        b0, b1 = int(self._byte0[k0]), int(self._byte0[k1])
        r0, r1 = int(self._row0[k0]), int(self._row0[k1])
        with open(self.path, "rb") as fh:
            fh.seek(b0)
            chunk = fh.read(b1 - b0)
        try:
            m, _ = _block_rows(chunk)
        except (ValueError, _Unstreamable, UnicodeDecodeError):
            raise SceneFormatError(f"{self.path}: changed while being read (bytes {b0}..{b1} no longer parse as "
                                   "the rows indexed at open)") from None
        if m.shape[0] != r1 - r0:
            raise SceneFormatError(f"{self.path}: changed while being read (rows {r0}..{r1 - 1})")
        self._arrays = _to_detections(m, r0)
        side = []
        for s in (self._emb, self._kpt):
            if s is None:
                side.append(None)
                continue
            with open(s.path, "rb") as fh:
                side.append(s.rows(r0, r1, fh))
        self._side = (side[0], side[1])
        self._win = (k0, k1)

    def frame(self, frame: int, with_ids: bool = False) -> Detections:
        """Detections of AIC frame ``frame`` (0-based), ``det_index`` = file row (as the table's)."""
        k = int(np.searchsorted(self._frames, frame))
        if k >= self._frames.shape[0] or self._frames[k] != frame:  # no rows: empty, side arrays shaped as the table's
            e = Detections.empty()
            extra: dict[str, np.ndarray] = {name: np.zeros((0, *s.row_shape), dtype=np.float32)
                                            for name, s in (("embedding", self._emb), ("keypoints", self._kpt))
                                            if s is not None}
            if with_ids:
                extra["track_id"] = np.zeros(0, dtype=np.int64)
            return e.with_(**extra)
        if self._win is None or not (self._win[0] <= k < self._win[1]):
            self._load(k)
        assert self._win is not None
        base = int(self._row0[self._win[0]])
        a, b = int(self._row0[k]) - base, int(self._row0[k + 1]) - base
        xyxy, score, cls, idx, ids = self._arrays
        emb, kpt = self._side
        # copies, as the table's fancy indexing gives: a caller editing them never changes a later read
        return Detections(xyxy=xyxy[a:b].copy(), score=score[a:b].copy(), class_id=cls[a:b].copy(),
                          det_index=idx[a:b].copy(), embedding=None if emb is None else emb[a:b].copy(),
                          keypoints=None if kpt is None else kpt[a:b].copy(),
                          track_id=ids[a:b].copy() if with_ids else None)


def _index(path: Path) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64], int]:
    """``(frames (F,), first rows (F + 1,), first bytes (F + 1,), rows)`` of a frame-sorted file."""
    frames: list[np.ndarray] = []
    row0: list[np.ndarray] = []
    byte0: list[np.ndarray] = []
    n_rows = 0
    offset = 0
    last = -1
    rest = b""
    width = None  # fields per line of the first block (8 mtmc3d, 10 mot)
    with open(path, "rb") as fh:
        while True:
            data = fh.read(BLOCK_BYTES)
            buf = rest + data
            if not buf:
                break
            cut = buf.rfind(b"\n") + 1 if data else len(buf)
            if cut == 0:  # one line longer than the block: read on
                rest = buf
                continue
            chunk, rest = buf[:cut], buf[cut:]
            fields = chunk[:chunk.find(b"\n")].count(b",") + 1
            if width not in (None, fields):  # one layout per file: the table reader names the line
                raise ValueError("layouts mixed")
            width = fields
            m, starts = _block_rows(chunk)
            f = m[:, 0].astype(np.int64) - 1
            if f[0] < last or np.any(f[1:] < f[:-1]):
                raise _Unstreamable("frames not in order")
            new = np.r_[f[0] != last, f[1:] != f[:-1]]
            at = np.flatnonzero(new)
            frames.append(f[at])
            row0.append(n_rows + at)
            byte0.append(offset + starts[at])
            n_rows += m.shape[0]
            offset += len(chunk)
            last = int(f[-1])
            if not data:
                break
    fr = np.concatenate(frames) if frames else np.zeros(0, np.int64)
    r0 = np.append(np.concatenate(row0) if row0 else np.zeros(0, np.int64), n_rows)
    b0 = np.append(np.concatenate(byte0) if byte0 else np.zeros(0, np.int64), offset)
    return fr.astype(np.int64), r0.astype(np.int64), b0.astype(np.int64), n_rows


def open_detections(txt: str | Path, emb: str | Path | bool | None = None, kpt: str | Path | bool | None = None,
                    *, window: int = 256) -> DetectionStream | DetectionTable:
    """A :class:`DetectionStream` of ``<cam>.txt`` (and side files, resolved as by
    :func:`~mtmc3d.io.motdet.read_detections`), or the whole :class:`DetectionTable` when the file cannot be
    streamed (frames out of order, blank / comment lines, an empty file). Invalid files raise the table
    reader's error naming the line and field."""
    path = Path(txt)
    try:
        frames, row0, byte0, n = _index(path)
    except _Unstreamable:
        return read_detections(path, emb, kpt)
    except (ValueError, UnicodeDecodeError):
        _parse_rows(path)  # raises the precise error (file, line, field)
        return read_detections(path, emb, kpt)  # accepted by the line-by-line parser after all
    except OSError as exc:
        raise SceneFormatError(f"{path}: cannot read ({exc})") from None
    if n == 0:
        return read_detections(path, emb, kpt)
    ep, kp = resolve_side_paths(path, emb, kpt)
    try:
        es = _open_side(ep, n, 2, "embeddings") if ep is not None else None
        ks = _open_side(kp, n, 3, "keypoints") if kp is not None else None
    except _Unstreamable:
        return read_detections(path, emb, kpt)
    return DetectionStream(path, frames, row0, byte0, n, es, ks, window)
