"""The streaming detection reader equals the whole-file table, frame by frame, and rejects bad input alike."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import Detections
from mtmc3d.io import detstream
from mtmc3d.io.detstream import DetectionStream, open_detections
from mtmc3d.io.motdet import DetectionTable, read_detections, write_detections


def _write(tmp_path: Path, frames: list[int], seed: int = 0, emb: bool = True, kpt: bool = True) -> Path:
    rng = np.random.default_rng(seed)
    pairs = []
    for f in frames:
        n = int(rng.integers(0, 6))
        xy = rng.uniform(0, 500, size=(n, 2))
        d = Detections(xyxy=np.column_stack([xy, xy + rng.uniform(5, 80, size=(n, 2))]),
                       score=rng.uniform(0.1, 1, n), class_id=rng.integers(0, 6, n),
                       embedding=rng.normal(size=(n, 16)).astype(np.float32) if emb else None,
                       keypoints=rng.uniform(0, 1, size=(n, 14, 3)).astype(np.float32) if kpt else None)
        pairs.append((f, d))
    txt = tmp_path / "Camera_0001.txt"
    write_detections(txt, pairs)
    return txt


def _same(a: Detections, b: Detections) -> None:
    for f in ("xyxy", "score", "class_id", "det_index", "embedding", "keypoints"):
        x, y = getattr(a, f), getattr(b, f)
        assert (x is None) == (y is None), f
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=f)


@pytest.mark.parametrize("window", [1, 3, 256])
def test_stream_equals_table(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, window: int) -> None:
    monkeypatch.setattr(detstream, "BLOCK_BYTES", 300)  # many index blocks, frames split across blocks
    monkeypatch.setattr(detstream, "SIDE_BLOCK_ROWS", 7)
    txt = _write(tmp_path, [0, 1, 2, 5, 6, 7, 8, 20, 21, 40])
    table = read_detections(txt)
    stream = open_detections(txt, window=window)
    assert isinstance(stream, DetectionStream)
    assert stream.frames == table.frames and len(stream) == len(table)
    assert stream.has_embeddings and stream.has_keypoints
    for f in range(-1, 45):
        _same(stream.frame(f), table.frame(f))
    for f in (40, 0, 7, 7, 2):  # out of order requests too
        _same(stream.frame(f), table.frame(f))
    no_side = open_detections(txt, emb=False, kpt=False)
    assert not no_side.has_embeddings and no_side.frame(1).embedding is None


def test_unsorted_blank_or_comment_lines_fall_back_to_the_table(tmp_path: Path) -> None:
    txt = _write(tmp_path, [0, 1, 2], emb=False, kpt=False)
    lines = txt.read_text().splitlines()
    txt.write_text("\n".join(lines[::-1]) + "\n")
    assert isinstance(open_detections(txt), DetectionTable)
    txt.write_text("\n".join(lines[:2] + [""] + lines[2:]) + "\n")
    t = open_detections(txt)
    assert isinstance(t, DetectionTable) and len(t) == len(lines)
    txt.write_text("# comment\n" + "\n".join(lines) + "\n")
    assert isinstance(open_detections(txt), DetectionTable)


def test_crlf_and_missing_final_newline_stream(tmp_path: Path) -> None:
    txt = _write(tmp_path, [0, 1, 2, 3], emb=False, kpt=False)
    table = read_detections(txt)
    txt.write_bytes(txt.read_bytes().replace(b"\n", b"\r\n").rstrip(b"\r\n"))
    stream = open_detections(txt, window=2)
    assert isinstance(stream, DetectionStream)
    for f in range(4):
        _same(stream.frame(f), table.frame(f))


def test_bad_rows_and_side_files_are_named(tmp_path: Path) -> None:
    txt = _write(tmp_path, [0, 1, 2])
    good = txt.read_text().splitlines()
    txt.write_text("\n".join(good[:1] + ["2,-1,10,10,5,5,0.5,9"] + good[1:]) + "\n")
    with pytest.raises(SceneFormatError, match=r"line 2: field 'class_id'"):
        open_detections(txt)
    txt.write_text("\n".join(good) + "\n")
    emb_path = tmp_path / "Camera_0001.emb.npy"
    e = np.load(emb_path)
    e[3, 2] = np.nan
    np.save(emb_path, e)
    with pytest.raises(SceneFormatError, match=r"emb.npy: embeddings: row 3 has NaN"):
        open_detections(txt)
    np.save(emb_path, e[:-1])
    with pytest.raises(SceneFormatError, match="row-aligned"):
        open_detections(txt)
    with pytest.raises(SceneFormatError, match="embeddings"):
        open_detections(txt, emb=tmp_path / "missing.npy")


def test_window_bounds_the_rows_held(tmp_path: Path) -> None:
    txt = _write(tmp_path, list(range(50)), emb=True, kpt=False)
    stream = open_detections(txt, window=4)
    assert isinstance(stream, DetectionStream)
    for f in range(50):
        stream.frame(f)
        held = stream._arrays[0].shape[0]  # the bound is the point of the test
        assert held <= 4 * 5


def test_side_files_not_readable_by_rows_fall_back_and_frames_are_copies(tmp_path: Path) -> None:
    txt = _write(tmp_path, [0, 1, 2, 4])
    table = read_detections(txt)
    fortran = tmp_path / "fortran.emb.npy"
    np.save(fortran, np.asfortranarray(np.load(tmp_path / "Camera_0001.emb.npy")))  # e.g. saved as X.T
    t = open_detections(txt, emb=fortran)  # not readable by rows: read whole, same rows
    assert isinstance(t, DetectionTable)
    for f in range(5):
        _same(t.frame(f), table.frame(f))
    stream = open_detections(txt)
    assert isinstance(stream, DetectionStream)
    a = stream.frame(1)
    a.xyxy[:] = -1.0  # the caller owns what it gets
    _same(stream.frame(1), table.frame(1))
    for f in range(5):
        ids_s, ids_t = stream.frame(f, with_ids=True).track_id, table.frame(f, with_ids=True).track_id
        np.testing.assert_array_equal(ids_s, ids_t)
