"""Detection files at scale: the fast (C) parser agrees with the line-by-line one, defers every file it
cannot take to it (so errors still name the line and field), and side-file checks run in bounded blocks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.io import motdet

GOOD = {
    "empty file": "",
    "plain rows": "1,-1,10.5,20,30,40,0.9,0\n2,-1,1,2,3,4,0.5,1\n",
    "spaces and CRLF": "1, -1, 10.5, 20, 30, 40, 0.9, 0\r\n3,-1,1,2,3,4,0.25,5\r\n",
    "blank and comment lines": "# header\n\n1,-1,1,2,3,4,0.5,1\n   \n",
    "python-only number syntax": "1,-1,1_0,2,3,4,0.5,1\n",
}
BAD = {
    "trailing comment": ("1,-1,1,2,3,4,0.5,1 # x\n", r"line 1 \(frame 1\): field 'class_id'"),
    "seven fields": ("1,-1,1,2,3,4,0.5\n", "line 1: expected 8"),
    "frame zero": ("2,-1,1,2,3,4,0.5,1\n0,-1,1,2,3,4,0.5,1\n", "line 2: field 'frame'"),
    "class out of range": ("1,-1,1,2,3,4,0.5,6\n", "field 'class_id'"),
    "negative width": ("1,-1,1,2,-3,4,0.5,1\n", "negative width"),
    "NaN score": ("1,-1,1,2,3,4,nan,1\n", "score is NaN"),
}


def _slow(path: Path, monkeypatch: pytest.MonkeyPatch) -> np.ndarray:
    with monkeypatch.context() as m:
        m.setattr(motdet, "_parse_rows_fast", lambda p: None)
        return motdet._parse_rows(path)


@pytest.mark.parametrize("case", list(GOOD))
def test_fast_parser_agrees_with_the_line_parser(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, case: str) -> None:
    p = tmp_path / "Camera.txt"
    p.write_text(GOOD[case], encoding="utf-8")
    fast = motdet._parse_rows(p)
    np.testing.assert_array_equal(fast, _slow(p, monkeypatch))
    assert fast.shape[1] == len(motdet.COLUMNS)


@pytest.mark.parametrize("case", list(BAD))
def test_rejected_files_still_name_line_and_field(tmp_path: Path, case: str) -> None:
    text, message = BAD[case]
    p = tmp_path / "Camera.txt"
    p.write_text(text, encoding="utf-8")
    assert motdet._parse_rows_fast(p) is None
    with pytest.raises(SceneFormatError, match=message):
        motdet.read_detections(p)


@pytest.mark.parametrize("rows, bad_row", [(0, None), (5, None), (70000, None), (70000, 69001)])
def test_side_file_check_finds_the_bad_row_in_any_block(tmp_path: Path, rows: int, bad_row: int | None) -> None:
    emb = np.ones((rows, 4), dtype=np.float32)
    if bad_row is not None:
        emb[bad_row, 2] = np.inf
    p = tmp_path / "e.npy"
    np.save(p, emb)
    if bad_row is None:
        out = motdet._load_side(p, rows, 2, "embeddings")
        assert out.shape == (rows, 4) and out.dtype == np.float32
    else:
        with pytest.raises(SceneFormatError, match=f"row {bad_row} has NaN"):
            motdet._load_side(p, rows, 2, "embeddings")
