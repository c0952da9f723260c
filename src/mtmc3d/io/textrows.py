"""Shared slow path of the text-table readers: split lines into fields and convert them, naming bad input.

The readers (:mod:`mtmc3d.io.submission`, :mod:`mtmc3d.io.motdet`) try numpy's C parser first; only text that
it rejects comes here, to find and report the first bad line and field.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from mtmc3d.core.errors import SceneFormatError

# Longest line accepted, in bytes: a table line is ~100 bytes, so a longer one means the file is not a text
# table (e.g. /dev/zero or a binary file), which would otherwise be read into memory whole.
MAX_LINE_BYTES = 1 << 20
_READ_BYTES = 1 << 22


def read_text(path: Path) -> str:
    """A UTF-8 text file's content; unreadable, binary (NUL bytes, a line over :data:`MAX_LINE_BYTES`) or
    undecodable files raise naming the file. Read in chunks, so an endless device fails early."""
    parts: list[bytes] = []
    offset = 0
    line_start = 0  # byte offset where the current line began
    try:
        with open(path, "rb") as fh:
            while chunk := fh.read(_READ_BYTES):
                nul = chunk.find(b"\0")
                if nul >= 0:
                    raise SceneFormatError(f"{path}: not a text file (NUL byte at byte {offset + nul})")
                nl = chunk.rfind(b"\n")
                first_nl = chunk.find(b"\n")
                if (first_nl if first_nl >= 0 else len(chunk)) + offset - line_start > MAX_LINE_BYTES:
                    raise SceneFormatError(f"{path}: not a text table (a line longer than {MAX_LINE_BYTES} "
                                           f"bytes at byte {line_start})")
                if nl >= 0:
                    line_start = offset + nl + 1
                parts.append(chunk)
                offset += len(chunk)
    except OSError as exc:
        raise SceneFormatError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        return b"".join(parts).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneFormatError(f"{path}: not UTF-8 text ({exc})") from None


def split_rows(text: str, source: str, names: Sequence[str], split: Callable[[str], list[str]],
               describe: str, comments: bool = False) -> tuple[list[list[str]], list[int]]:
    """Non-blank lines (and, with ``comments``, not starting with ``#``) split into exactly ``len(names)``
    fields, with their 1-based line numbers."""
    rows: list[list[str]] = []
    lines: list[int] = []
    for i, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or (comments and s.startswith("#")):
            continue
        parts = split(s)
        if len(parts) != len(names):
            raise SceneFormatError(f"{source}: line {i}: expected {len(names)} {describe} fields "
                                   f"({describe_names(names, describe)}), got {len(parts)}")
        rows.append(parts)
        lines.append(i)
    return rows, lines


def describe_names(names: Sequence[str], describe: str) -> str:
    return ("," if describe.startswith("comma") else " ").join(names)


def to_matrix(rows: list[list[str]], lines: list[int], source: str, names: Sequence[str]) -> np.ndarray:
    """(N, F) float64 matrix of the fields; a field that is not a number raises naming its line and name."""
    if not rows:
        return np.zeros((0, len(names)))
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        at_frame = next((k for k, n in enumerate(names) if n in ("frame", "frame_id")), -1)
        for parts, ln in zip(rows, lines, strict=True):
            for name, tok in zip(names, parts, strict=True):
                try:
                    float(tok)
                except ValueError:
                    where = f"line {ln}"
                    if at_frame >= 0 and name != names[at_frame]:  # the row's frame as the file writes it
                        where += f" (frame {parts[at_frame]})"
                    raise SceneFormatError(f"{source}: {where}: field {name!r}: not a number: {tok!r}") from None
        raise
