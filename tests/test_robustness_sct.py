"""``sct`` jumps over empty stretches while no track is alive (issue 18): same output as feeding every
empty frame, and a row at frame 5,000,000 does not mean 5,000,000 tracker updates."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtmc3d.commands.sct import track_file
from mtmc3d.io.motdet import read_detections, read_tracks
from mtmc3d.sct import SCTConfig, make_tracker


def _write(path: Path, frames: list[int]) -> Path:
    lines = []
    for f in frames:  # two persons walking right, 1-based frames
        for k in range(2):
            lines.append(f"{f + 1},-1,{50 + 3 * f % 400 + 200 * k},100,40,100,0.9,0")
    path.write_text("\n".join(lines) + "\n")
    return path


def _naive(txt: Path, cfg: SCTConfig) -> list[tuple[int, list[int]]]:
    table = read_detections(txt, kpt=False)
    tr = make_tracker(cfg, camera="Camera")
    out = []
    for f in range(max(table.frames) + 1):
        t = tr.update(table.frame(f))
        if len(t):
            out.append((f, t.track_id.tolist()))
    return out


@pytest.mark.parametrize("frames", [
    [],
    list(range(10)),
    list(range(10)) + list(range(200, 215)),  # a gap longer than max_age: all tracks die, then a jump
    list(range(5)) + list(range(20, 30)),  # a gap shorter than max_age: tracks stay alive, no jump
    [0, 3, 80, 81, 82, 400],
])
def test_jumping_over_empty_frames_changes_nothing(tmp_path: Path, frames: list[int]):
    cfg = SCTConfig(method="ocsort")
    txt = _write(tmp_path / "Camera.txt", frames)
    out = tmp_path / "out.txt"
    n_frames, rows, _ = track_file(txt, out, cfg, embeddings=False, camera="Camera", progress=False)
    assert n_frames == (max(frames) + 1 if frames else 0) and rows == 2 * len(frames)
    if not frames:
        assert out.read_text() == ""
        return
    tracks = read_tracks(out)
    got = [(f, sorted(tracks.frame(f, with_ids=True).track_id.tolist())) for f in tracks.frames]
    assert got == [(f, sorted(ids)) for f, ids in _naive(txt, cfg)]


def test_far_frame_does_not_loop_over_millions_of_frames(tmp_path: Path, monkeypatch):
    import mtmc3d.sct as sct

    calls = {"update": 0}
    real = sct.make_tracker

    def counting(*a, **k):
        tr = real(*a, **k)
        upd = tr.update

        def update(d):
            calls["update"] += 1
            return upd(d)

        tr.update = update
        return tr

    monkeypatch.setattr(sct, "make_tracker", counting)
    txt = _write(tmp_path / "Camera.txt", [0, 1, 2, 5_000_000])
    n_frames, _, _ = track_file(txt, tmp_path / "o.txt", SCTConfig(method="ocsort"), embeddings=False,
                                camera="Camera", progress=False)
    assert n_frames == 5_000_001
    assert calls["update"] < 1000
    assert np.isfinite(read_detections(tmp_path / "o.txt", kpt=False).xyxy).all()
