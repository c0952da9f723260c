"""Tracks of a submission, one at a time, in memory bounded by the tracks, not by the sequence length.

Algorithm: the submission (and the evidence file beside it, when given) is read in blocks of
:data:`BLOCK_ROWS` lines; each block's rows are sorted by (object id, frame) and appended to a temporary raw
file, with, per block, the sorted object ids it holds and where each one's rows start. A track is then the
concatenation of its slices of every block (read with ``pread``, one open file per table: no memory map, no
file opened per read), evidence columns joined by frame.
Reading costs O(N log B) for N rows in blocks of B; fetching a track of n rows O(n + blocks); memory
O(B + n_max + T * blocks) for T tracks. Parsing a block allocates many small Python objects; glibc keeps
the freed ones in its arenas, fragmented, so the resident size grew with the number of blocks although the
live heap did not: after each block the freed memory is handed back (``malloc_trim``).
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import FloatArray, IntArray
from mtmc3d.io.submission import parse_submission_text

BLOCK_ROWS = 1 << 16


@dataclass(frozen=True, eq=False)
class Track:
    """One track's rows in frame order (n rows): the output box plus the online run's evidence.

    ``centre`` (n, 3) / ``size`` (n, 3) metres, ``yaw`` (n,) radians, world frame; ``observed`` (n,) whether
    a camera gave the box on that frame (False: coasted by the online track state, or added by the offline
    pass); ``views`` (n,) cameras that saw it; ``cameras`` (n,) bit mask over the evidence's camera order
    (0 without evidence); ``score`` (n,).
    """

    object_id: int
    class_id: int
    frame: IntArray
    centre: FloatArray
    size: FloatArray
    yaw: FloatArray
    observed: npt.NDArray[np.bool_]
    views: IntArray
    cameras: IntArray
    score: FloatArray

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def select(self, keep: npt.NDArray[np.bool_] | IntArray) -> Track:
        return Track(self.object_id, self.class_id, self.frame[keep], self.centre[keep], self.size[keep],
                     self.yaw[keep], self.observed[keep], self.views[keep], self.cameras[keep], self.score[keep])


def _malloc_trim() -> Callable[[], object] | None:
    """glibc's ``malloc_trim(0)`` (None on other C libraries)."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return lambda: trim(0)


_TRIM = _malloc_trim()


def release_freed_memory() -> None:
    """Give the memory freed since the last call back to the system (glibc keeps freed small blocks in its
    arenas: parsing block after block of text otherwise leaves a resident size that grows with the file)."""
    if _TRIM is not None:
        _TRIM()


def iter_blocks(path: Path, rows: int = BLOCK_ROWS) -> Iterator[tuple[int, str]]:
    """``(first line number, text)`` of consecutive blocks of at most ``rows`` lines of a text file."""
    try:
        fh = open(path, encoding="utf-8")
    except OSError as exc:
        raise SceneFormatError(f"{path}: cannot read ({exc.strerror})") from None
    with fh:
        start, buf = 1, []
        try:
            for line in fh:
                buf.append(line)
                if len(buf) >= rows:
                    yield start, "".join(buf)
                    start += len(buf)
                    buf = []
        except UnicodeDecodeError as exc:
            raise SceneFormatError(f"{path}: not UTF-8 text ({exc})") from None
        if buf:
            yield start, "".join(buf)


def _shift_lines(exc: SceneFormatError, first: int) -> SceneFormatError:
    """The parser's error with its block-relative ``line N`` made a line of the whole file."""
    msg = re.sub(r"line (\d+)", lambda m: f"line {int(m.group(1)) + first - 1}", str(exc), count=1)
    return SceneFormatError(msg)


@dataclass
class _Spill:
    """Row blocks of one table, each sorted by (id, frame), appended to one raw float64 file on disk; a track's
    slices are read back with ``os.pread`` (no memory map: nothing of the file stays resident)."""

    folder: Path
    name: str
    width: int
    base: list[int] = field(default_factory=list)          # per block: its first row in the file
    ids: list[IntArray] = field(default_factory=list)      # per block: sorted unique object ids
    starts: list[IntArray] = field(default_factory=list)   # per block: row where each id starts (+ end)
    _fd: int = -1
    _rows: int = 0

    def add(self, m: FloatArray, id_col: int, frame_col: int) -> None:
        if m.shape[1] != self.width:
            raise ValueError(f"spill {self.name}: rows of width {m.shape[1]}, expected {self.width}")
        if self._fd < 0:
            self._fd = os.open(self.folder / f"{self.name}.bin", os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o600)
        order = np.lexsort((m[:, frame_col], m[:, id_col]))
        m = np.ascontiguousarray(m[order], dtype=np.float64)
        data = m.tobytes()
        done = 0
        while done < len(data):
            done += os.pwrite(self._fd, data[done:], self._rows * self.width * 8 + done)
        ids, first = np.unique(m[:, id_col].astype(np.int64), return_index=True)
        self.base.append(self._rows)
        self.ids.append(ids)
        self.starts.append(np.append(first, len(m)).astype(np.int64))
        self._rows += len(m)

    def rows(self, object_ids: IntArray) -> FloatArray:
        parts = []
        for b0, ids, st in zip(self.base, self.ids, self.starts, strict=True):
            k = np.searchsorted(ids, object_ids)
            ok = k < ids.size
            ok[ok] = ids[k[ok]] == object_ids[ok]
            for j in k[ok].tolist():
                n = int(st[j + 1] - st[j])
                buf = os.pread(self._fd, n * self.width * 8, (b0 + int(st[j])) * self.width * 8)
                parts.append(np.frombuffer(buf, dtype=np.float64).reshape(n, self.width))
        return np.concatenate(parts) if parts else np.zeros((0, self.width))

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class TrackStore:
    """A submission's tracks, fetched by object id (see module docstring). Use as a context manager (the
    spill folder is removed on exit).

    Args:
        submission: AIC25 submission text (one scene).
        evidence: the online run's evidence file (:mod:`mtmc3d.refine.evidence`), or None.
        tmp: folder for the spill files (default: the system's temporary folder).
    """

    def __init__(self, submission: str | Path, evidence: str | Path | None = None, *, tmp: str | Path | None = None,
                 block_rows: int = BLOCK_ROWS):
        self._tmp = tempfile.TemporaryDirectory(prefix="mtmc3d-refine-", dir=tmp)
        folder = Path(self._tmp.name)
        self.path = Path(submission)
        self._sub = _Spill(folder, "sub", 10)
        self._ev = _Spill(folder, "ev", 7) if evidence is not None else None
        self.camera_ids: tuple[str, ...] = ()
        self.scene_id: int | None = None
        counts: dict[tuple[int, int], int] = {}
        self.rows = 0
        try:
            for first, text in iter_blocks(self.path, block_rows):
                try:
                    t = parse_submission_text(text, str(self.path))
                except SceneFormatError as exc:
                    raise _shift_lines(exc, first) from None
                if not len(t):
                    continue
                sids = np.unique(t.scene_id)
                if self.scene_id is None:
                    self.scene_id = int(sids[0])
                if sids.size > 1 or int(sids[0]) != self.scene_id:
                    other = int(sids[sids != self.scene_id][0])
                    raise SceneFormatError(f"{self.path}: field 'scene_id': rows of scenes {self.scene_id} and "
                                           f"{other}; refine one scene at a time")
                key, n = np.unique(np.column_stack([t.object_id, t.class_id]), axis=0, return_counts=True)
                for (o, c), k in zip(key.tolist(), n.tolist(), strict=True):
                    counts[(o, c)] = counts.get((o, c), 0) + k
                m = np.column_stack([t.object_id, t.frame, t.class_id, t.centre, t.size, t.yaw]).astype(np.float64)
                self._sub.add(m, 0, 1)
                self.rows += len(t)
                del t, m
                release_freed_memory()
            if self._ev is not None:
                self.camera_ids = self._spill_evidence(Path(evidence), block_rows)
        except BaseException:
            self.close()
            raise
        ids = sorted({o for o, _ in counts})
        # a track's class: the class of most of its rows
        best: dict[int, tuple[int, int]] = {}
        for (o, c), k in counts.items():
            if o not in best or k > best[o][0] or (k == best[o][0] and c < best[o][1]):
                best[o] = (k, c)
        self.object_ids = np.asarray(ids, dtype=np.int64)
        self.class_ids = np.asarray([best[o][1] for o in ids], dtype=np.int64)
        self.has_evidence = self._ev is not None
        # a correction every track read goes through (the refiner's learned view bias), None = as stored
        self.adjust: Callable[[Track], Track] | None = None

    def _spill_evidence(self, path: Path, block_rows: int) -> tuple[str, ...]:
        from mtmc3d.refine.evidence import parse_evidence_block, read_header

        cams = read_header(path)
        assert self._ev is not None
        for first, text in iter_blocks(path, block_rows):
            m = parse_evidence_block(text, path, first)
            if len(m):
                self._ev.add(m, 1, 0)
            del m
            release_freed_memory()
        return cams

    def track(self, object_ids: int | list[int] | IntArray, class_id: int | None = None) -> Track:
        """The rows of one object id, or of several (a relinked chain) as one track, in frame order."""
        ids = np.unique(np.atleast_1d(np.asarray(object_ids, dtype=np.int64)))
        m = self._sub.rows(ids)
        m = m[np.argsort(m[:, 1], kind="stable")]
        frame = m[:, 1].astype(np.int64)
        if frame.size > 1 and np.any(np.diff(frame) == 0):
            f = int(frame[np.flatnonzero(np.diff(frame) == 0)[0]])
            raise SceneFormatError(f"{self.path}: frame {f}: object id(s) {ids.tolist()} appear twice in one frame")
        n = frame.size
        observed = np.ones(n, dtype=bool)
        views = np.ones(n, dtype=np.int64)
        cams = np.zeros(n, dtype=np.int64)
        score = np.ones(n)
        if self._ev is not None:
            e = self._ev.rows(ids)
            e = e[np.argsort(e[:, 0], kind="stable")]
            pos = np.searchsorted(e[:, 0], frame)
            ok = pos < e.shape[0]
            ok[ok] = e[pos[ok], 0] == frame[ok]
            observed = np.where(ok, e[np.minimum(pos, max(len(e) - 1, 0)), 3] > 0, True) if len(e) else observed
            if len(e):
                p = np.minimum(pos, len(e) - 1)
                views = np.where(ok, e[p, 4], 1).astype(np.int64)
                cams = np.where(ok, e[p, 5], 0).astype(np.int64)
                score = np.where(ok, e[p, 6], 1.0)
        cls = int(np.bincount(m[:, 2].astype(np.int64)).argmax()) if class_id is None and n else int(class_id or 0)
        t = Track(int(ids[0]) if ids.size else -1, cls, frame, m[:, 3:6].copy(), m[:, 6:9].copy(),
                  m[:, 9].copy(), observed, views, cams, score)
        return self.adjust(t) if self.adjust is not None else t

    def close(self) -> None:
        self._sub.close()
        if self._ev is not None:
            self._ev.close()
        self._tmp.cleanup()

    def __enter__(self) -> TrackStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
