"""mp4 writers: H.264 through ffmpeg (imageio-ffmpeg or one on PATH) decodes, is deterministic and is what the
viewers write by default; without an encoder 'auto' falls back to mp4v with a warning and 'h264' is an error."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from mtmc3d.core.errors import ConfigError
from mtmc3d.io import video
from mtmc3d.io.video import H264Writer, VideoReader, VideoWriter, find_ffmpeg, open_video_writer

FFMPEG = find_ffmpeg()
needs_h264 = pytest.mark.skipif(FFMPEG is None, reason="no ffmpeg with libx264 (pip install 'mtmc3d[video]')")


def _frames(n: int, w: int, h: int) -> list[np.ndarray]:
    """A bright square moving right over a dark gradient, one frame per step."""
    base = np.tile(np.linspace(20, 80, w, dtype=np.uint8)[None, :, None], (h, 1, 3))
    out = []
    for k in range(n):
        f = base.copy()
        f[h // 4: h // 4 + 12, 4 * k: 4 * k + 12] = (250, 40, 40)
        out.append(f)
    return out


def _fourcc(path: Path) -> str:
    cap = cv2.VideoCapture(str(path))
    try:
        code = int(cap.get(cv2.CAP_PROP_FOURCC))
    finally:
        cap.release()
    return "".join(chr((code >> (8 * k)) & 0xFF) for k in range(4)).lower()


@needs_h264
def test_h264_file_decodes_to_the_frames_written(tmp_path: Path):
    frames = _frames(12, 96, 64)
    with open_video_writer(tmp_path / "v.mp4", 10.0, (96, 64), "h264") as w:
        assert isinstance(w, H264Writer)
        for f in frames:
            w.write(f)
    data = (tmp_path / "v.mp4").read_bytes()
    assert data[4:8] == b"ftyp" and b"avc1" in data[:4096]  # an H.264 mp4, moov first (+faststart)
    assert data.find(b"moov") < data.find(b"mdat")
    assert _fourcc(tmp_path / "v.mp4") in ("avc1", "h264")
    with VideoReader(tmp_path / "v.mp4") as r:
        assert r.frame_count == 12 and r.size == (96, 64) and abs(r.fps - 10.0) < 1e-6
        for k, want in enumerate(frames):  # lossy, but each frame is the one written
            got = r.read(k).astype(int)
            assert np.abs(got - want).mean() < 6
            assert np.abs(got[16:28, 4 * k: 4 * k + 12] - (250, 40, 40)).mean() < 30
    assert list(tmp_path.iterdir()) == [tmp_path / "v.mp4"]  # no temporary or log file left


@needs_h264
def test_h264_is_deterministic_and_pads_odd_sizes(tmp_path: Path):
    for name in ("a.mp4", "b.mp4"):
        with H264Writer(tmp_path / name, 30.0, (95, 63), FFMPEG) as w:  # type: ignore[arg-type]
            for f in _frames(5, 95, 63):
                w.write(f)
    assert (tmp_path / "a.mp4").read_bytes() == (tmp_path / "b.mp4").read_bytes()
    with VideoReader(tmp_path / "a.mp4") as r:
        assert r.frame_count == 5 and r.size == (96, 64)


@needs_h264
def test_h264_write_error_leaves_no_file(tmp_path: Path):
    with pytest.raises(ValueError, match="writer expects"):
        with H264Writer(tmp_path / "v.mp4", 30.0, (32, 32), FFMPEG) as w:  # type: ignore[arg-type]
            w.write(np.zeros((32, 32, 3), np.uint8))
            w.write(np.zeros((16, 32, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []


@needs_h264
def test_viewers_write_h264_by_default(tmp_path: Path):
    from mtmc3d.io.ground_truth import read_ground_truth
    from mtmc3d.io.scene import Scene
    from mtmc3d.viz.bev import bev_video
    from scene_factory import make_scene

    root = make_scene(tmp_path / "scene", frames=6)
    gt = read_ground_truth(root / "ground_truth.json").to_table(0)
    out = bev_video(Scene.open(root), gt, tmp_path / "bev.mp4", gt=gt)
    assert _fourcc(out) in ("avc1", "h264")
    with VideoReader(out) as r:
        assert r.frame_count == 6


def test_without_an_encoder_auto_falls_back_to_mp4v_and_h264_is_an_error(tmp_path: Path, monkeypatch):
    monkeypatch.setattr(video, "find_ffmpeg", lambda: None)
    with pytest.warns(UserWarning, match="mtmc3d\\[video\\]"):
        w = open_video_writer(tmp_path / "a.mp4", 30.0, (32, 32))
    with w:
        assert isinstance(w, VideoWriter)
        w.write(np.zeros((32, 32, 3), np.uint8))
    assert _fourcc(tmp_path / "a.mp4") in ("mp4v", "fmp4")  # MPEG-4 Part 2, as OpenCV reports it
    with pytest.raises(ConfigError, match="H.264 needs an ffmpeg"):
        open_video_writer(tmp_path / "b.mp4", 30.0, (32, 32), "h264")
    with pytest.raises(ConfigError, match="codec"):
        open_video_writer(tmp_path / "c.mp4", 30.0, (32, 32), "divx")
    assert not (tmp_path / "b.mp4").exists() and not (tmp_path / "c.mp4").exists()
