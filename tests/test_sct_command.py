"""``mtmc3d sct DETS_DIR -o TRACKS_DIR``: files in, MOT track files out, errors named."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.cli import main
from mtmc3d.core.types import Detections
from mtmc3d.io.motdet import read_tracks, write_detections


def _write_camera(path, n_frames=30, gap=(), with_emb=True):
    per_frame = []
    e = np.eye(2, 8, dtype=np.float32)
    for f in range(n_frames):
        if f in gap:
            continue
        xy = np.array([[10 + 3 * f, 10, 50 + 3 * f, 110], [300 - 3 * f, 20, 340 - 3 * f, 120]], float)
        per_frame.append((f, Detections(xyxy=xy, score=np.array([0.9, 0.8]), class_id=np.array([0, 1]),
                                        embedding=e if with_emb else None)))
    write_detections(path, per_frame)


def test_tracks_every_camera_file(tmp_path, capsys):
    d = tmp_path / "dets"
    d.mkdir()
    _write_camera(d / "Camera.txt")
    _write_camera(d / "Camera_01.txt", gap=range(10, 14))
    (d / "Camera_02.txt").write_text("")            # a camera without detections
    rc = main(["sct", str(d), "-o", str(tmp_path / "tracks"), "--embeddings"])
    assert rc == 0
    t = read_tracks(tmp_path / "tracks" / "Camera.txt")
    assert len(t) == 60 and sorted(set(t.ids.tolist())) == [1, 2]
    assert t.frames == list(range(30))
    f0 = t.frame(0, with_ids=True)
    assert np.allclose(f0.xyxy, [[10, 10, 50, 110], [300, 20, 340, 120]]) and f0.track_id.tolist() == [1, 2]
    t1 = read_tracks(tmp_path / "tracks" / "Camera_01.txt")
    assert sorted(set(t1.ids.tolist())) == [1, 2] and 11 not in t1.frames
    assert (tmp_path / "tracks" / "Camera_02.txt").read_text() == ""
    assert "Camera_01: 30 frames" in capsys.readouterr().out


def test_set_and_method_and_note(tmp_path, capsys):
    d = tmp_path / "dets"
    d.mkdir()
    _write_camera(d / "Camera.txt", with_emb=False)
    assert main(["sct", str(d), "-o", str(tmp_path / "a")]) == 0
    assert "runs as OC-SORT" in capsys.readouterr().err
    assert main(["sct", str(d), "-o", str(tmp_path / "b"), "--set", "min_hits=10", "--set", "output_warmup=false",
                 "--method", "sort"]) == 0
    t = read_tracks(tmp_path / "b" / "Camera.txt")
    assert t.frames[0] == 10                      # spawn at 0, output after 10 consecutive matches


@pytest.mark.parametrize("argv_tail,message", [
    (["--embeddings"], "emb.npy"),
    (["--set", "sct.nope=1"], "unknown config key sct.nope"),
    (["--set", "max_age=-3"], "sct.max_age"),
    (["--cameras", "Camera_09"], "Camera_09"),
])
def test_errors_are_named(tmp_path, capsys, argv_tail, message):
    d = tmp_path / "dets"
    d.mkdir()
    _write_camera(d / "Camera.txt", with_emb=False)
    assert main(["sct", str(d), "-o", str(tmp_path / "t"), *argv_tail]) == 2
    assert message in capsys.readouterr().err


def test_empty_folder_and_misaligned_embeddings(tmp_path, capsys):
    d = tmp_path / "dets"
    d.mkdir()
    assert main(["sct", str(d), "-o", str(tmp_path / "t")]) == 2
    assert "no <cam>.txt" in capsys.readouterr().err
    _write_camera(d / "Camera.txt")
    np.save(d / "Camera.emb.npy", np.ones((5, 8), np.float32))
    assert main(["sct", str(d), "-o", str(tmp_path / "t"), "--embeddings"]) == 2
    assert "row-aligned" in capsys.readouterr().err
