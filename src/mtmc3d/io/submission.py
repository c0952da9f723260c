"""AIC25 submission / prediction text: ``scene_id class_id object_id frame_id x y z width length height yaw``.

One line per box, exactly 11 space-separated fields, frame 0-based, metres, radians. :class:`BoxTable` is
the struct-of-arrays form used by the evaluator and the pipeline's sink. Reading ~1M lines takes about a
second (one split per line, columns converted with numpy); writing uses ``np.savetxt`` into an atomic file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import NUM_CLASSES, Boxes3D
from mtmc3d.io.atomic import AtomicOutput, atomic_write
from mtmc3d.io.textrows import read_text, split_rows, to_matrix

NUM_FIELDS = 11
# Integer fields (scene, class, object id, frame) are read exactly only below 2^53 (they go through float64);
# larger ones would be silently rounded or wrap to the int64 minimum.
MAX_EXACT_INT = float(1 << 53)
# Largest box side accepted, in metres (as in ground_truth.json): beyond it a value is a unit error.
MAX_BOX_SIZE_M = 1e3
FIELD_NAMES = ("scene_id", "class_id", "object_id", "frame_id", "x", "y", "z", "width", "length", "height", "yaw")


@dataclass(frozen=True, eq=False)
class BoxTable:
    """Rows of 3D boxes over scenes and frames (struct of arrays, N rows)."""

    scene_id: npt.NDArray[np.int64]
    class_id: npt.NDArray[np.int64]
    object_id: npt.NDArray[np.int64]
    frame: npt.NDArray[np.int64]
    centre: npt.NDArray[np.float64]
    size: npt.NDArray[np.float64]
    yaw: npt.NDArray[np.float64]

    def __post_init__(self) -> None:
        n = np.asarray(self.scene_id).shape[0]
        for f in fields(self):
            want_2d = f.name in ("centre", "size")
            dtype = np.float64 if f.name in ("centre", "size", "yaw") else np.int64
            arr = np.asarray(getattr(self, f.name), dtype=dtype)
            if want_2d:
                arr = arr.reshape(-1, 3)
            if arr.shape[0] != n or (not want_2d and arr.ndim != 1):
                raise ValueError(f"BoxTable.{f.name}: expected {n} rows, got shape {arr.shape}")
            object.__setattr__(self, f.name, arr)

    def __len__(self) -> int:
        return int(self.scene_id.shape[0])

    def __getitem__(self, index: Any) -> BoxTable:
        return BoxTable(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    @classmethod
    def empty(cls) -> BoxTable:
        z = np.zeros(0, dtype=np.int64)
        return cls(z, z, z, z, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))

    @classmethod
    def concat(cls, tables: Sequence[BoxTable]) -> BoxTable:
        if not tables:
            return cls.empty()
        return cls(**{f.name: np.concatenate([getattr(t, f.name) for t in tables]) for f in fields(cls)})

    @classmethod
    def from_boxes(cls, scene_id: int, frame: int, boxes: Boxes3D) -> BoxTable:
        n = len(boxes)
        return cls(np.full(n, scene_id), boxes.class_id, boxes.track_id, np.full(n, frame), boxes.centre,
                   boxes.size, boxes.yaw)

    def boxes(self, index: Any = slice(None)) -> Boxes3D:
        """The selected rows as :class:`Boxes3D` (``track_id`` = object id)."""
        return Boxes3D(centre=self.centre[index], size=self.size[index], yaw=self.yaw[index],
                       class_id=self.class_id[index], track_id=self.object_id[index])

    def sorted(self) -> BoxTable:
        """Rows sorted by (scene, frame, class, object) — a canonical order for byte-stable output."""
        order = np.lexsort((self.object_id, self.class_id, self.frame, self.scene_id))
        return self[order]

    def as_matrix(self) -> np.ndarray:
        return np.column_stack([self.scene_id, self.class_id, self.object_id, self.frame, self.centre, self.size,
                                self.yaw])


def _fast_parse(text: str) -> np.ndarray | None:
    """All rows as an (N, 11) matrix via numpy's C parser when the text is well formed, else None."""
    import io
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "empty input" warning: handled by the caller
            m = np.loadtxt(io.StringIO(text), dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        return None
    if m.size == 0:
        return np.zeros((0, NUM_FIELDS))
    if m.shape[1] != NUM_FIELDS or not np.isfinite(m).all():
        return None
    ints = m[:, :4]
    if (ints != np.round(ints)).any() or (m[:, 0] < 0).any() or (m[:, 3] < 0).any():
        return None
    if (np.abs(ints) >= MAX_EXACT_INT).any():
        return None
    if ((m[:, 1] < 0) | (m[:, 1] >= NUM_CLASSES)).any() or (m[:, 7:10] < 0).any():
        return None
    if (m[:, 7:10] > MAX_BOX_SIZE_M).any():
        return None
    return m


def parse_submission_text(text: str, source: str = "<text>") -> BoxTable:
    """Parse submission text; raise :class:`SceneFormatError` naming ``source``, the line and the field.

    Well-formed text goes through numpy's C parser (about 0.5 s per million lines); anything else is
    parsed again line by line to report the first bad line and field.
    """
    fast = _fast_parse(text)
    if fast is not None:
        if len(fast) == 0:
            return BoxTable.empty()
        ints = fast[:, :4].astype(np.int64)
        return BoxTable(ints[:, 0], ints[:, 1], ints[:, 2], ints[:, 3], fast[:, 4:7], fast[:, 7:10], fast[:, 10])
    rows, linenos = split_rows(text, source, FIELD_NAMES, str.split, "space-separated")
    if not rows:
        return BoxTable.empty()
    m = to_matrix(rows, linenos, source, FIELD_NAMES)
    lines = np.asarray(linenos)

    def fail(mask: np.ndarray, col: int, why: str) -> None:
        k = int(np.flatnonzero(mask)[0])
        raise SceneFormatError(f"{source}: line {lines[k]}: field {FIELD_NAMES[col]!r}: {why} "
                               f"(got {rows[k][col]!r})")

    bad = ~np.isfinite(m)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        fail(np.arange(len(m)) == r, int(c), "NaN or infinite value")
    for col in range(4):
        nonint = m[:, col] != np.round(m[:, col])
        if nonint.any():
            fail(nonint, col, "expected an integer")
        huge = np.abs(m[:, col]) >= MAX_EXACT_INT
        if huge.any():
            fail(huge, col, "integer out of range (|value| must be below 2^53)")
    if (m[:, 0] < 0).any():
        fail(m[:, 0] < 0, 0, "negative scene id")
    badcls = (m[:, 1] < 0) | (m[:, 1] >= NUM_CLASSES)
    if badcls.any():
        fail(badcls, 1, f"unknown class id (expected 0..{NUM_CLASSES - 1})")
    if (m[:, 3] < 0).any():
        fail(m[:, 3] < 0, 3, "negative frame")
    for col in (7, 8, 9):
        if (m[:, col] < 0).any():
            fail(m[:, col] < 0, col, "negative size")
        if (m[:, col] > MAX_BOX_SIZE_M).any():
            fail(m[:, col] > MAX_BOX_SIZE_M, col, f"size larger than {MAX_BOX_SIZE_M:g} m")
    ints = m[:, :4].astype(np.int64)
    return BoxTable(ints[:, 0], ints[:, 1], ints[:, 2], ints[:, 3], m[:, 4:7], m[:, 7:10], m[:, 10])


def read_submission(path: str | Path) -> BoxTable:
    """Read an AIC25 submission / prediction / GT text file."""
    path = Path(path)
    text = read_text(path)
    return parse_submission_text(text, str(path))


def format_submission(table: BoxTable) -> str:
    """Text of a table, one line per row (``%d`` ids, 4 decimals for metres, 5 for yaw)."""
    import io

    buf = io.StringIO()
    if len(table):
        np.savetxt(buf, table.as_matrix(), fmt=["%d"] * 4 + ["%.4f"] * 6 + ["%.5f"], delimiter=" ")
    return buf.getvalue()


def write_submission(path: str | Path, table: BoxTable) -> None:
    """Write a table as submission text, atomically."""
    text = format_submission(table)
    with atomic_write(path) as fh:
        fh.write(text)


class SubmissionWriter(AtomicOutput):
    """Streams boxes frame by frame into a submission file that appears atomically on :meth:`close`.

    Memory stays bounded whatever the sequence length (rows go to disk as they are produced). Rows of a
    frame are written in (class, object id) order so that output bytes do not depend on internal order.
    """

    def __init__(self, path: str | Path, scene_id: int):
        self.path = Path(path)
        self.scene_id = int(scene_id)
        self._atomic = atomic_write(self.path)
        self._fh = self._atomic.__enter__()
        self.rows = 0

    def write(self, frame: int, boxes: Boxes3D) -> None:
        if len(boxes) == 0:
            return
        t = BoxTable.from_boxes(self.scene_id, frame, boxes).sorted()
        self._fh.write(format_submission(t))
        self.rows += len(t)
