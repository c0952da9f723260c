"""Instance masks: ``masks/<cam>.h5`` with one dataset per frame, ``instance_{frame:05d}``.

Each dataset is an (H, W) integer array holding ``object id + 1`` per pixel (0 = background): the oracle a
strong box-prompted segmenter approximates. Written by the simulator, read by the ``oracle`` segmenter.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.io.atomic import AtomicOutput, atomic_path

MASK_NAME = "instance_{frame:05d}"


class MaskReader:
    def __init__(self, path: str | Path):
        from mtmc3d.io.hdf5 import open_read

        self.path = Path(path)
        try:
            self._f: Any = open_read(self.path)
        except (OSError, ValueError) as exc:
            raise SceneFormatError(f"{self.path}: cannot open mask file as HDF5 ({exc})") from None

    def read(self, frame: int, roi: tuple[int, int, int, int] | None = None) -> npt.NDArray[np.int64]:
        """Instance map (object id + 1, 0 = background) of ``frame``, optionally a region x1, y1, x2, y2."""
        name = MASK_NAME.format(frame=frame)
        try:
            ds = self._f[name]
        except KeyError:
            raise SceneFormatError(f"{self.path}: frame {frame}: dataset {name!r} not found") from None
        if roi is None:
            return ds[()].astype(np.int64)
        h, w = ds.shape
        x1, y1, x2, y2 = (int(v) for v in roi)
        return ds[max(0, y1):max(0, min(y2, h)), max(0, x1):max(0, min(x2, w))].astype(np.int64)

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> MaskReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class MaskWriter(AtomicOutput):
    def __init__(self, path: str | Path, level: int = 4):
        import h5py

        self._atomic = atomic_path(path)
        self._f: Any = h5py.File(self._atomic.__enter__(), "w", libver="earliest", track_order=False)
        self._level = level

    def write(self, frame: int, instance: npt.NDArray[Any]) -> None:
        arr = np.asarray(instance).astype(np.uint16, copy=False)
        h, w = arr.shape
        self._f.create_dataset(MASK_NAME.format(frame=frame), data=arr, compression="gzip",
                               compression_opts=self._level, chunks=(min(h, 256), min(w, 256)), track_times=False)

    def _release(self) -> None:
        self._f.close()
