"""Opening the per-frame HDF5 files (depth maps, instance masks) for reading with bounded memory.

AIC25 depth files hold one dataset per frame. HDF5 caches the object headers of the datasets it has opened
in a per-file metadata cache that adapts up to 32 MiB by default, so reading thousands of frames grows the
resident memory by tens of MiB per camera file without the cap below (docs/benchmarks/scale.md). Every frame's
dataset is opened once per run, so a small cache loses nothing.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

METADATA_CACHE_BYTES = 1 << 20  # per open file


def open_read(path: str | Path) -> Any:
    """``h5py.File(path, "r")`` with its metadata cache capped at :data:`METADATA_CACHE_BYTES`."""
    import h5py

    f = h5py.File(path, "r")
    try:
        cfg = f.id.get_mdc_config()
        cfg.set_initial_size = True
        cfg.initial_size = METADATA_CACHE_BYTES
        cfg.max_size = METADATA_CACHE_BYTES
        cfg.min_size = min(cfg.min_size, METADATA_CACHE_BYTES)
        f.id.set_mdc_config(cfg)
    except Exception:  # the cap is an optimisation: an HDF5 build that refuses it still reads the file
        pass
    return f
