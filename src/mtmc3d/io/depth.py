"""AIC25 depth maps: ``depth_maps/<cam>.h5``, one dataset per frame at the root.

Dataset name ``distance_to_image_plane_{frame:05d}.png``, a decoded uint16 (H, W) array of z-depth along the
optical axis in millimetres (0 = no surface), usually gzip-compressed. Real files are 5-13 GB per camera, so
the reader opens the file once and reads one frame (or one region of a frame: only the HDF5 chunks that
overlap it are decompressed) at a time. Output of :meth:`DepthReader.read` is float32 metres with NaN where
the depth is invalid.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.errors import SceneFormatError
from mtmc3d.io.atomic import atomic_path

DEPTH_NAME = "distance_to_image_plane_{frame:05d}.png"
_DEPTH_RE = re.compile(r"^distance_to_image_plane_(\d+)\.png$")

Roi = tuple[int, int, int, int]  # x1, y1, x2, y2 in pixels, half-open, clipped to the image


def depth_dataset_name(frame: int) -> str:
    return DEPTH_NAME.format(frame=frame)


class DepthReader:
    """Frame-by-frame reader of one camera's depth file. Use as a context manager or call :meth:`close`."""

    def __init__(self, path: str | Path, camera: str | None = None):
        import h5py

        self.path = Path(path)
        self.camera = camera
        try:
            self._f: Any = h5py.File(self.path, "r")
        except (OSError, ValueError) as exc:
            raise SceneFormatError(f"{self.path}: cannot open depth file as HDF5 ({exc})") from None
        frames = []
        for name in self._f.keys():
            m = _DEPTH_RE.match(name)
            if m:
                frames.append(int(m.group(1)))
        self._frames = sorted(frames)
        self._shape: tuple[int, int] | None = None

    @property
    def frames(self) -> list[int]:
        """Sorted frame numbers that have a depth dataset."""
        return list(self._frames)

    def __contains__(self, frame: int) -> bool:
        return depth_dataset_name(frame) in self._f

    def _dataset(self, frame: int) -> Any:
        name = depth_dataset_name(frame)
        try:
            ds = self._f[name]
        except KeyError:
            raise SceneFormatError(f"{self.path}: frame {frame}: dataset {name!r} not found") from None
        if ds.ndim != 2 or ds.dtype.kind not in "uif":
            raise SceneFormatError(f"{self.path}: frame {frame}: dataset {name!r}: expected a 2-D numeric array, "
                                   f"got shape {ds.shape} dtype {ds.dtype}")
        return ds

    def shape(self, frame: int) -> tuple[int, int]:
        return tuple(self._dataset(frame).shape)  # type: ignore[return-value]

    def read_raw(self, frame: int, roi: Roi | None = None) -> npt.NDArray[Any]:
        """The stored array (uint16 millimetres) for ``frame``, optionally only the region ``roi``."""
        ds = self._dataset(frame)
        try:
            if roi is None:
                return ds[()]
            h, w = ds.shape
            x1, y1, x2, y2 = (int(v) for v in roi)
            x1, x2 = max(0, min(x1, w)), max(0, min(x2, w))
            y1, y2 = max(0, min(y1, h)), max(0, min(y2, h))
            return ds[y1:y2, x1:x2]
        except OSError as exc:
            raise SceneFormatError(f"{self.path}: frame {frame}: cannot decode depth ({exc})") from None

    def read(self, frame: int, roi: Roi | None = None) -> npt.NDArray[np.float32]:
        """Depth of ``frame`` in metres (float32, NaN = invalid / no surface), optionally a region."""
        return mm_to_metres(self.read_raw(frame, roi))

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> DepthReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def mm_to_metres(raw: npt.NDArray[Any]) -> npt.NDArray[np.float32]:
    """uint16 millimetres -> float32 metres with 0 (and non-finite) -> NaN."""
    out = raw.astype(np.float32) * np.float32(1e-3)
    out[~(out > 0)] = np.nan
    return out


class DepthWriter:
    """Writes an AIC25 depth file, one frame at a time; the file appears atomically on :meth:`close`."""

    def __init__(self, path: str | Path, *, compression: str | None = "gzip", level: int = 4,
                 chunk: int = 256):
        import h5py

        self.path = Path(path)
        self._ctx = atomic_path(self.path)
        self._tmp = self._ctx.__enter__()
        self._f: Any = h5py.File(self._tmp, "w", libver="earliest", track_order=False)
        self._compression = compression
        self._level = level
        self._chunk = chunk

    def write(self, frame: int, depth_mm: npt.NDArray[Any]) -> None:
        arr = np.asarray(depth_mm)
        if arr.ndim != 2:
            raise ValueError(f"depth frame {frame}: expected (H, W), got {arr.shape}")
        arr = arr.astype(np.uint16, copy=False)
        h, w = arr.shape
        kw: dict[str, Any] = {"chunks": (min(h, self._chunk), min(w, self._chunk)), "track_times": False}
        if self._compression:
            kw["compression"] = self._compression
            if self._compression == "gzip":
                kw["compression_opts"] = self._level
        self._f.create_dataset(depth_dataset_name(frame), data=arr, **kw)

    def close(self, ok: bool = True) -> None:
        self._f.close()
        if ok:
            self._ctx.__exit__(None, None, None)
        else:
            err = RuntimeError("depth writer aborted")
            try:
                self._ctx.__exit__(type(err), err, None)
            except RuntimeError:
                pass

    def __enter__(self) -> DepthWriter:
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self.close(ok=exc_type is None)
