"""Per-camera detection and track files in MOTChallenge style, in two layouts (docs/formats.md).

- ``mtmc3d`` (the default, 8 fields): ``frame,id,left,top,width,height,score,class_id`` with the AIC25 class
  id (0-based) in field 8. Detections have id -1, tracks id >= 1.
- ``mot`` (MOTChallenge results / public detections, 10 fields): ``frame,id,left,top,width,height,score,x,y,z``
  with ``x, y, z = -1``. It has no class field: TrackEval's MOT loader reads field 8 as the class and accepts
  only pedestrians (<= 1), so the class is not written; rows read from a ``mot`` file get class ``mot_class``
  (default Person). 2D evaluation (:mod:`mtmc3d.eval.eval2d`) is class-agnostic, so both layouts score alike.

Readers tell the layouts apart by the number of fields (8 or 10, the same in every line). Frames are 1-based
(AIC frame + 1). Optional side files ``<cam>.emb.npy`` (N_rows x D float32) and ``<cam>.kpt.npy``
(N_rows x K x 3 float32, ``x, y, confidence``) are row-aligned with the text file.

:class:`DetectionTable` keeps all rows as arrays sorted by frame (stable, so rows of one frame keep file
order) and hands out one frame as :class:`~mtmc3d.core.types.Detections` whose ``det_index`` is the file row.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from tokenize import TokenError

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import NUM_CLASSES, Detections
from mtmc3d.io.atomic import AtomicOutput, atomic_path, atomic_write
from mtmc3d.io.textrows import read_text, split_rows, to_matrix

# What numpy's .npy reader raises for a damaged header (besides OSError / ValueError): a header that does not
# tokenize or parse as a dict literal, a shape too large for a C long or for a memory map, a short file.
NPY_HEADER_ERRORS = (OSError, ValueError, EOFError, OverflowError, SyntaxError, TokenError, TypeError)

COLUMNS = ("frame", "id", "left", "top", "width", "height", "score", "class_id")
MOT_COLUMNS = ("frame", "id", "left", "top", "width", "height", "score", "x", "y", "z")
FORMATS = ("mtmc3d", "mot")  # the writers' layouts; readers accept both
MOT_CLASS = 0  # class of rows read from a ``mot`` file (MOTChallenge tracks pedestrians): Person
# Ids are read through float64: exact only below 2^53.
MAX_EXACT_INT = float(1 << 53)
# Frames at or beyond this (1-based, 2^31; 9000 frames is 5 minutes at 30 fps) are a typing or unit error.
MAX_FRAME = float(1 << 31)


def side_paths(txt: str | Path) -> tuple[Path, Path]:
    """``(<cam>.emb.npy, <cam>.kpt.npy)`` beside ``<cam>.txt``."""
    p = Path(txt)
    stem = p.name[:-4] if p.name.endswith(".txt") else p.name
    return p.with_name(stem + ".emb.npy"), p.with_name(stem + ".kpt.npy")


def _parse_rows(path: Path) -> np.ndarray:
    """The (N, 8) float64 rows of a detection / track file; errors name the line and the field.

    Fast path: numpy's C parser (``np.loadtxt``, ~10x faster than Python and without a per-token Python
    object, which matters for 9000-frame files); any file it rejects or whose values fail a check is
    re-read by the line-by-line parser below, which raises the precise error (or accepts the file).
    """
    fast = _parse_rows_fast(path)
    if fast is not None:
        return fast
    text = read_text(path)
    names = _layout(text)
    rows, lines = split_rows(text, str(path), names, lambda s: [p.strip() for p in s.split(",")],
                             "comma-separated", comments=True)
    if not rows:
        return np.zeros((0, len(COLUMNS)))
    m = native_rows(to_matrix(rows, lines, str(path), names))
    ln = np.asarray(lines)

    def check(mask: np.ndarray, col: int, why: str) -> None:
        if mask.any():
            k = int(np.flatnonzero(mask)[0])
            raise SceneFormatError(f"{path}: line {ln[k]}: field {COLUMNS[col]!r}: {why} (got {rows[k][col]!r})")

    check(~np.isfinite(m[:, 6]), 6, "score is NaN or infinite")
    for col in range(6):
        check(~np.isfinite(m[:, col]), col, "NaN or infinite value")
    check(~np.isfinite(m[:, 7]), 7, "NaN or infinite value")
    check((m[:, 0] < 1) | (m[:, 0] != np.round(m[:, 0])), 0, "frame must be an integer >= 1 (1-based)")
    check((m[:, 7] < 0) | (m[:, 7] >= NUM_CLASSES) | (m[:, 7] != np.round(m[:, 7])), 7,
          f"class id must be an integer in 0..{NUM_CLASSES - 1}")
    check((m[:, 4] < 0) | (m[:, 5] < 0), 4, "negative width or height")
    check((m[:, 6] < 0) | (m[:, 6] > 1), 6, "score must be in [0, 1]")
    check(np.abs(m[:, 1]) >= MAX_EXACT_INT, 1, "id out of range (|id| must be below 2^53)")
    check(m[:, 0] >= MAX_FRAME, 0, f"frame beyond {MAX_FRAME:g}")
    return m


def _layout(text: str) -> tuple[str, ...]:
    """The field names of a file: ``mot`` when its first data line has 10 fields, else ``mtmc3d``."""
    for line in text.splitlines():
        s = line.strip()
        if s and not s.startswith("#"):
            return MOT_COLUMNS if s.count(",") == len(MOT_COLUMNS) - 1 else COLUMNS
    return COLUMNS


def native_rows(m: np.ndarray) -> np.ndarray:
    """(N, 8) ``mtmc3d`` rows from parsed rows of either layout: a ``mot`` matrix (N, 10) drops ``x, y, z``
    and gets class :data:`MOT_CLASS`; an (N, 8) matrix is returned as is."""
    if m.ndim == 2 and m.shape[1] == len(MOT_COLUMNS):
        out = m[:, :len(COLUMNS)].copy()
        out[:, 7] = MOT_CLASS
        return out
    return m


def _rows_ok(m: np.ndarray) -> bool:
    """The checks of :func:`_parse_rows`, as one boolean (the slow path names the failure)."""
    if not np.isfinite(m).all():
        return False
    f, c, s = m[:, 0], m[:, 7], m[:, 6]
    return bool(((f >= 1) & (f == np.round(f)) & (f < MAX_FRAME) & (c >= 0) & (c < NUM_CLASSES)
                 & (c == np.round(c)) & (m[:, 4] >= 0) & (m[:, 5] >= 0) & (s >= 0) & (s <= 1)
                 & (np.abs(m[:, 1]) < MAX_EXACT_INT)).all())


def _parse_rows_fast(path: Path) -> np.ndarray | None:
    import warnings

    if not path.is_file():  # a device or pipe (e.g. /dev/zero): the bounded line reader of the slow path
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data": handled by the slow path
            m = np.loadtxt(path, delimiter=",", comments=None, dtype=np.float64, ndmin=2, encoding="utf-8")
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if m.shape[0] == 0 or m.shape[1] not in (len(COLUMNS), len(MOT_COLUMNS)):
        return None
    m = native_rows(m)
    return m if _rows_ok(m) else None


@dataclass(frozen=True, eq=False)
class DetectionTable:
    """All rows of one camera's detection (or track) file; frames are 0-based AIC frames."""

    path: Path
    frame_of_row: npt.NDArray[np.int64]
    xyxy: npt.NDArray[np.float64]
    score: npt.NDArray[np.float64]
    class_id: npt.NDArray[np.int64]
    ids: npt.NDArray[np.int64]
    embedding: npt.NDArray[np.float32] | None
    keypoints: npt.NDArray[np.float32] | None
    _order: npt.NDArray[np.int64]
    _starts: npt.NDArray[np.int64]
    _frames: npt.NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.frame_of_row.shape[0])

    @property
    def frames(self) -> list[int]:
        """Sorted distinct frames that have at least one row."""
        return self._frames.tolist()

    @property
    def has_embeddings(self) -> bool:
        return self.embedding is not None

    @property
    def has_keypoints(self) -> bool:
        return self.keypoints is not None

    def rows(self, frame: int) -> npt.NDArray[np.int64]:
        """File row indices of ``frame`` in file order."""
        k = int(np.searchsorted(self._frames, frame))
        if k >= len(self._frames) or self._frames[k] != frame:
            return np.zeros(0, dtype=np.int64)
        return self._order[self._starts[k]:self._starts[k + 1]]

    def frame(self, frame: int, with_ids: bool = False) -> Detections:
        """Detections of AIC frame ``frame`` (0-based); ``det_index`` = file row; ``track_id`` if ``with_ids``."""
        r = self.rows(frame)
        return Detections(
            xyxy=self.xyxy[r], score=self.score[r], class_id=self.class_id[r], det_index=r,
            embedding=None if self.embedding is None else self.embedding[r],
            keypoints=None if self.keypoints is None else self.keypoints[r],
            track_id=self.ids[r] if with_ids else None)


def _load_side(path: Path, n: int, ndim: int, what: str) -> np.ndarray:
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except NPY_HEADER_ERRORS as exc:
        raise SceneFormatError(f"{path}: cannot read {what} array ({exc})") from None
    if arr.dtype.kind not in "fiu":
        raise SceneFormatError(f"{path}: {what}: dtype {arr.dtype}, expected float32 numbers")
    if arr.ndim != ndim or (ndim == 3 and arr.shape[2] != 3):
        want = "(N, D)" if ndim == 2 else "(N, K, 3)"
        raise SceneFormatError(f"{path}: {what}: expected shape {want}, got {arr.shape}")
    if arr.shape[0] != n:
        raise SceneFormatError(f"{path}: {what}: {arr.shape[0]} rows but the detection file has {n} rows "
                               "(side files must be row-aligned with the .txt)")
    out = np.asarray(arr, dtype=np.float32)  # stays memory-mapped when the file is float32
    block = 1 << 16  # rows checked at a time: bounded temporary memory for any file length
    for a in range(0, n, block):
        fin = np.isfinite(out[a:a + block].reshape(min(block, n - a), -1)).all(axis=1)
        if not fin.all():
            bad = a + int(np.flatnonzero(~fin)[0])
            raise SceneFormatError(f"{path}: {what}: row {bad} has NaN or infinite values")
    return out


def resolve_side_paths(txt: str | Path, emb: str | Path | bool | None, kpt: str | Path | bool | None
                       ) -> tuple[Path | None, Path | None]:
    """The embedding and keypoint side files to read for ``<cam>.txt``: each argument is a path, ``True`` (the
    default side path, must exist), ``None`` (the default side path if it exists) or ``False`` (none)."""
    defaults = side_paths(txt)

    def resolve(arg: str | Path | bool | None, default: Path) -> Path | None:
        if arg is False:
            return None
        if arg is None:
            return default if default.exists() else None
        return default if arg is True else Path(arg)

    return resolve(emb, defaults[0]), resolve(kpt, defaults[1])


def read_detections(txt: str | Path, emb: str | Path | bool | None = None,
                    kpt: str | Path | bool | None = None) -> DetectionTable:
    """Read ``<cam>.txt`` and optional side files.

    ``emb`` / ``kpt``: a path, ``True`` (use the default side path, must exist), ``None`` (use the default
    side path if it exists) or ``False`` (ignore).
    """
    path = Path(txt)
    m = _parse_rows(path)
    n = m.shape[0]
    ep, kp = resolve_side_paths(path, emb, kpt)
    embedding = _load_side(ep, n, 2, "embeddings") if ep is not None else None
    keypoints = _load_side(kp, n, 3, "keypoints") if kp is not None else None
    frame = (m[:, 0].astype(np.int64) - 1) if n else np.zeros(0, dtype=np.int64)
    xyxy = np.column_stack([m[:, 2], m[:, 3], m[:, 2] + m[:, 4], m[:, 3] + m[:, 5]]) if n else np.zeros((0, 4))
    order = np.argsort(frame, kind="stable")
    frames, starts = np.unique(frame[order], return_index=True)
    return DetectionTable(
        path=path, frame_of_row=frame, xyxy=xyxy, score=m[:, 6].copy(), class_id=m[:, 7].astype(np.int64),
        ids=m[:, 1].astype(np.int64), embedding=embedding, keypoints=keypoints, _order=order.astype(np.int64),
        _starts=np.append(starts, n).astype(np.int64), _frames=frames.astype(np.int64))


def read_tracks(txt: str | Path) -> DetectionTable:
    """Read a track file (``frame,id,...``); ids are in ``.ids`` and ``frame(f, with_ids=True)``."""
    t = read_detections(txt, emb=False, kpt=False)
    if len(t) and (t.ids < 0).any():
        k = int(np.flatnonzero(t.ids < 0)[0])
        raise SceneFormatError(f"{txt}: row {k + 1}: field 'id': track ids must be >= 0")
    return t


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of :data:`FORMATS`, else a ValueError naming them."""
    if fmt not in FORMATS:
        raise ValueError(f"2D file format {fmt!r}: expected one of {', '.join(FORMATS)}")
    return fmt


def _format_rows(frames: list[int], dets: list[Detections], use_track_id: bool, fmt: str = "mtmc3d") -> str:
    import io

    mats = []
    for f, d in zip(frames, dets, strict=True):
        if len(d) == 0:
            continue
        ids = d.track_id if use_track_id and d.track_id is not None else np.full(len(d), -1)
        wh = d.xyxy[:, 2:] - d.xyxy[:, :2]
        tail = [d.class_id] if fmt == "mtmc3d" else [np.full((len(d), 3), -1)]
        mats.append(np.column_stack([np.full(len(d), f + 1), ids, d.xyxy[:, :2], wh, d.score, *tail]))
    buf = io.StringIO()
    if mats:
        tail_fmt = ["%d"] * (1 if fmt == "mtmc3d" else 3)
        np.savetxt(buf, np.concatenate(mats), fmt=["%d", "%d", "%.2f", "%.2f", "%.2f", "%.2f", "%.5f", *tail_fmt],
                   delimiter=",")
    return buf.getvalue()


def write_detections(txt: str | Path, per_frame: Iterable[tuple[int, Detections]], *,
                     embeddings: bool | None = None, keypoints: bool | None = None, fmt: str = "mtmc3d") -> None:
    """Write ``(frame, Detections)`` pairs (0-based frames) to ``<cam>.txt`` and its side files, atomically.

    Side files are written when the detections carry them (``None``) or as forced by the flags; ``fmt`` is the
    text layout (``mtmc3d`` or ``mot``, module docstring).
    """
    pairs = list(per_frame)
    frames = [int(f) for f, _ in pairs]
    dets = [d for _, d in pairs]
    text = _format_rows(frames, dets, use_track_id=False, fmt=check_format(fmt))
    ep, kp = side_paths(txt)
    nonempty = [d for d in dets if len(d)]
    want_emb = embeddings if embeddings is not None else bool(nonempty) and all(d.embedding is not None
                                                                                for d in nonempty)
    want_kpt = keypoints if keypoints is not None else bool(nonempty) and all(d.keypoints is not None
                                                                              for d in nonempty)
    with atomic_write(txt) as fh:
        fh.write(text)
    for want, p, attr in ((want_emb, ep, "embedding"), (want_kpt, kp, "keypoints")):
        if not want:
            continue
        arrs = [getattr(d, attr) for d in nonempty]
        if any(a is None for a in arrs):
            raise ValueError(f"{p}: some detections have no {attr}")
        if arrs:
            arr = np.concatenate(arrs).astype(np.float32)
        else:  # no rows at all: keep the per-row shape of the (empty) arrays given, so the file reads back
            shaped = [getattr(d, attr) for d in dets if getattr(d, attr) is not None]
            tail = shaped[0].shape[1:] if shaped else ((0,) if attr == "embedding" else (0, 3))
            arr = np.zeros((0, *tail), dtype=np.float32)
        with atomic_path(p) as tmp, open(tmp, "wb") as fh:
            np.save(fh, arr, allow_pickle=False)


def write_tracks(txt: str | Path, per_frame: Iterable[tuple[int, Detections]], fmt: str = "mtmc3d") -> None:
    """Write ``(frame, Detections with track_id)`` pairs (0-based frames) as a track file, atomically."""
    with TrackWriter(txt, fmt) as w:
        for f, d in per_frame:
            w.write(f, d)


class TrackWriter(AtomicOutput):
    """Streams ``frame,id,...`` track rows frame by frame; the file appears atomically on :meth:`close`."""

    def __init__(self, txt: str | Path, fmt: str = "mtmc3d"):
        self._fmt = check_format(fmt)
        self._atomic = atomic_write(txt)
        self._fh = self._atomic.__enter__()

    def write(self, frame: int, dets: Detections) -> None:
        """Rows of ``dets`` (with ``track_id``) at 0-based ``frame``."""
        if len(dets):
            self._fh.write(_format_rows([int(frame)], [dets], use_track_id=True, fmt=self._fmt))
