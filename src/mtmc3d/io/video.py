"""Video frames: reading through OpenCV (sequential and random access) and mp4 writers.

Frames are (H, W, 3) uint8 **RGB** arrays (OpenCV's BGR is converted at this boundary). Random access seeks
only when the requested frame is not the next one, so a sequential pass decodes each frame once.

FFmpeg (``av_log``) and OpenCV's C++ logger write straight to file descriptor 2 ("moov atom not found" on a
truncated file), past Python's ``sys.stderr``: opening a file runs with that descriptor pointed at ``os.devnull``
(:func:`native_stderr_quiet`), and a failure is raised as a :class:`SceneFormatError` instead.

Writers (:func:`open_video_writer`): ``codec="h264"`` pipes raw frames into an ``ffmpeg`` process encoding
H.264 (libx264, yuv420p, ``+faststart``), the mp4 every browser plays; the executable comes from the optional
``imageio-ffmpeg`` package (``pip install 'mtmc3d[video]'``, a static ffmpeg with libx264) or else an
``ffmpeg`` on PATH. It runs single-threaded with bit-exact flags and no metadata, so the same frames give the
same bytes. ``codec="mp4v"`` is OpenCV's own MPEG-4 Part 2 writer (no extra dependency, fast; browsers do not
play it; the simulator writes its scene videos this way). ``"auto"`` (the viewers' default) is H.264 when an
encoder is found, else mp4v with a warning that says how to get H.264.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import ConfigError, SceneFormatError
from mtmc3d.io.atomic import AtomicOutput, atomic_path

# Descriptor 2 is process-wide: two threads swapping it at once could restore each other's /dev/null.
_FD2_LOCK = threading.Lock()


@contextlib.contextmanager
def native_stderr_quiet() -> Iterator[None]:
    """Point file descriptor 2 at ``os.devnull`` for the block (process-wide, so one thread at a time and the
    block kept short), so that native libraries cannot print; ``sys.stderr`` is flushed first, restored after."""
    with _FD2_LOCK:
        try:
            sys.stderr.flush()
            saved = os.dup(2)
        except (OSError, ValueError):  # no descriptor 2 (embedded interpreter): nothing to silence
            yield
            return
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 2)
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            os.close(null)


class VideoReader:
    def __init__(self, path: str | Path):
        import cv2

        self.path = Path(path)
        if not self.path.is_file():
            raise SceneFormatError(f"{self.path}: video file not found")
        with native_stderr_quiet():
            self._cap: Any = cv2.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            raise SceneFormatError(f"{self.path}: cannot open video")
        self._next = 0

    @property
    def frame_count(self) -> int:
        import cv2

        return int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))

    @property
    def fps(self) -> float:
        import cv2

        return float(self._cap.get(cv2.CAP_PROP_FPS))

    @property
    def size(self) -> tuple[int, int]:
        import cv2

        return int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))

    def read(self, frame: int) -> npt.NDArray[np.uint8]:
        """Frame ``frame`` (0-based) as RGB uint8."""
        import cv2

        return cv2.cvtColor(self.read_bgr(frame), cv2.COLOR_BGR2RGB)

    def read_bgr(self, frame: int) -> npt.NDArray[np.uint8]:
        """Frame ``frame`` (0-based) as OpenCV's BGR uint8, as decoded (no colour conversion: the perception
        backends take BGR)."""
        import cv2

        if frame != self._next:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, frame)
        ok, img = self._cap.read()
        if not ok:
            raise SceneFormatError(f"{self.path}: frame {frame}: cannot decode (video has {self.frame_count} frames)")
        self._next = frame + 1
        return img

    def __iter__(self) -> Iterator[npt.NDArray[np.uint8]]:
        for f in range(self.frame_count):
            yield self.read(f)

    def close(self) -> None:
        self._cap.release()

    def __enter__(self) -> VideoReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class VideoWriter(AtomicOutput):
    """mp4 (``mp4v``) writer of RGB frames; the file appears atomically on :meth:`close`."""

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int], fourcc: str = "mp4v"):
        import cv2

        self._atomic = atomic_path(Path(path))
        tmp = self._atomic.__enter__()
        self._w: Any = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*fourcc), float(fps), tuple(size))
        if not self._w.isOpened():
            raise SceneFormatError(f"{path}: cannot open video writer ({fourcc})")
        self.size = tuple(size)

    def write(self, rgb: npt.NDArray[np.uint8]) -> None:
        import cv2

        if rgb.shape[1::-1] != self.size:
            raise ValueError(f"video frame of size {rgb.shape[1::-1]}, writer expects {self.size}")
        self._w.write(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))

    def _release(self) -> None:
        self._w.release()


CODECS = ("auto", "h264", "mp4v")


def find_ffmpeg() -> str | None:
    """Path of an ffmpeg executable with the libx264 encoder: imageio-ffmpeg's, else one on PATH; or None."""
    candidates = []
    try:
        import imageio_ffmpeg

        candidates.append(imageio_ffmpeg.get_ffmpeg_exe())
    except (ImportError, RuntimeError):
        pass
    if (on_path := shutil.which("ffmpeg")) is not None:
        candidates.append(on_path)
    for exe in candidates:
        try:
            out = subprocess.run([exe, "-hide_banner", "-encoders"], capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.SubprocessError):
            continue
        if out.returncode == 0 and "libx264" in out.stdout:
            return exe
    return None


class H264Writer(AtomicOutput):
    """H.264 mp4 writer of RGB frames through an ffmpeg process; the file appears atomically on :meth:`close`."""

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int], ffmpeg: str):
        self.path = Path(path)
        self.size = tuple(size)
        self._atomic = atomic_path(self.path)
        tmp = self._atomic.__enter__()
        w, h = self.size
        cmd = [ffmpeg, "-hide_banner", "-loglevel", "error", "-nostdin", "-y",
               "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", f"{float(fps):g}", "-i", "pipe:0",
               "-an", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264", "-preset", "veryfast",
               "-crf", "23", "-pix_fmt", "yuv420p", "-threads", "1", "-movflags", "+faststart",
               "-map_metadata", "-1", "-fflags", "+bitexact", "-flags:v", "+bitexact", "-f", "mp4", str(tmp)]
        self._err = tempfile.TemporaryFile()  # ffmpeg's messages (a file: a pipe could fill up and block it)
        try:
            self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._err)
        except OSError as exc:
            self._err.close()
            self._atomic.__exit__(type(exc), exc, exc.__traceback__)
            raise

    def write(self, rgb: npt.NDArray[np.uint8]) -> None:
        if rgb.shape[1::-1] != self.size or rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"video frame of size {rgb.shape[1::-1]}, writer expects {self.size}")
        try:
            self._proc.stdin.write(np.ascontiguousarray(rgb, dtype=np.uint8).tobytes())  # type: ignore[union-attr]
        except BrokenPipeError:
            raise OSError(f"{self.path}: ffmpeg stopped: {self._log()}") from None

    def _log(self) -> str:
        self._err.seek(0)
        return " ".join(self._err.read().decode("utf-8", "replace").split())[-500:] or "no message"

    def close(self, ok: bool = True) -> None:
        if not ok:
            self._proc.kill()
        super().close(ok)

    def _release(self) -> None:
        try:
            try:
                self._proc.stdin.close()  # type: ignore[union-attr]
            except BrokenPipeError:
                pass
            code = self._proc.wait()
            if code != 0 and code != -9:
                raise OSError(f"{self.path}: ffmpeg failed (exit {code}): {self._log()}")
        finally:
            self._err.close()


def open_video_writer(path: str | Path, fps: float, size: tuple[int, int], codec: str = "auto"
                      ) -> VideoWriter | H264Writer:
    """An mp4 writer of RGB frames with ``codec`` ``"auto" | "h264" | "mp4v"`` (see the module docstring)."""
    if codec not in CODECS:
        raise ConfigError(f"video codec {codec!r}: expected one of {', '.join(CODECS)}")
    if codec == "mp4v":
        return VideoWriter(path, fps, size)
    ffmpeg = find_ffmpeg()
    if ffmpeg is None:
        hint = "pip install 'mtmc3d[video]' (imageio-ffmpeg) or install ffmpeg with libx264"
        if codec == "h264":
            raise ConfigError(f"{path}: H.264 needs an ffmpeg with libx264: {hint}")
        warnings.warn(f"{path}: written as MPEG-4 Part 2 (mp4v), which browsers do not play; for H.264: {hint}",
                      stacklevel=2)
        return VideoWriter(path, fps, size)
    return H264Writer(path, fps, size, ffmpeg)
