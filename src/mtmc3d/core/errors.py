"""The package's exception types.

Every error caused by bad input is a :class:`Mtmc3dError`; its message names the file, the camera or
frame and the field involved, so that a user can find the offending record without a debugger.
"""

from __future__ import annotations


class Mtmc3dError(Exception):
    """Base class of every error this package raises on purpose."""


class SceneFormatError(Mtmc3dError, ValueError):
    """An input file (scene, calibration, ground truth, depth, detections, submission) is malformed."""


class ConfigError(Mtmc3dError, ValueError):
    """A configuration key is unknown or a value is out of range."""


class ModelError(Mtmc3dError, ValueError):
    """A model file is missing or does not have the expected inputs / outputs."""


def where(path: object = None, *, camera: str | None = None, frame: int | None = None,
          line: int | None = None, field: str | None = None) -> str:
    """Format a location prefix such as ``'calibration.json: camera Camera_01: field intrinsicMatrix'``."""
    parts: list[str] = []
    if path is not None:
        parts.append(str(path))
    if line is not None:
        parts.append(f"line {line}")
    if camera is not None:
        parts.append(f"camera {camera}")
    if frame is not None:
        parts.append(f"frame {frame}")
    if field is not None:
        parts.append(f"field {field!r}")
    return ": ".join(parts)


class DepthFileError(SceneFormatError):
    """A depth file cannot be used: not HDF5, truncated, a chunk that does not decode, or a frame dataset
    that is not a 2-D integer array of millimetres (a float array is usually metres).

    Distinct from a frame that is legitimately absent from a readable file (the depth reader then reports
    "no depth", a counted warning): this error stops the run, naming the file, frame and reason, unless
    ``run.on_bad_depth = "skip"`` (then the views that lose depth are counted per camera and ``reason``).

    ``reason`` is a short key for counters: ``not_hdf5`` (the file does not open as HDF5: not HDF5, truncated),
    ``corrupt`` (a listing, dataset header or chunk that does not decode), ``not_dataset``, ``not_2d``,
    ``float_depth`` (floating point, usually metres), ``wrong_dtype``.
    """

    def __init__(self, message: str, reason: str = "unreadable"):
        super().__init__(message)
        self.reason = reason
