"""Video frames through OpenCV: sequential and random access reading, and an mp4 writer.

Frames are returned as (H, W, 3) uint8 **RGB** arrays (OpenCV's BGR is converted at this boundary).
Random access seeks only when the requested frame is not the next one, so a sequential pass decodes each
frame once.

FFmpeg (``av_log``) and OpenCV's C++ logger write straight to file descriptor 2 ("moov atom not found" on a
truncated file), past Python's ``sys.stderr``: opening a file runs with that descriptor pointed at ``os.devnull``
(:func:`native_stderr_quiet`), and a failure is raised as a :class:`SceneFormatError` instead.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.errors import SceneFormatError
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

        if frame != self._next:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, frame)
        ok, img = self._cap.read()
        if not ok:
            raise SceneFormatError(f"{self.path}: frame {frame}: cannot decode (video has {self.frame_count} frames)")
        self._next = frame + 1
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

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
