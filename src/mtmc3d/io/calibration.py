"""AIC25 ``calibration.json``: reader and writer.

Layout (docs/formats.md)::

    {"calibrationType": "cartesian",
     "sensors": [{"type": "camera", "id": "Camera_01",
                  "coordinates": {"x": .., "y": ..}, "scaleFactor": s,
                  "translationToGlobalCoordinates": {"x": tx, "y": ty},
                  "attributes": [{"name": "fps", "value": "30"}, {"name": "frameWidth", "value": "1920"}, ...],
                  "intrinsicMatrix": 3x3 K, "extrinsicMatrix": 3x4 [R|t] WORLD->CAMERA,
                  "cameraMatrix": 3x4 K[R|t], "homography": 3x3 ground (x, y, 1) -> image}]}

Attribute values are strings; extra keys are tolerated. Sensors whose type is not ``camera`` are skipped.
Inconsistencies that do not prevent use (cameraMatrix != K[R|t], homography disagreeing with K[R|t] on the
floor, missing frame size) are collected as warnings naming the camera and the size of the error.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.atomic import atomic_write

# Relative tolerance on cameraMatrix vs K[R|t] and pixel tolerance on the homography before a warning.
CAMERA_MATRIX_RTOL = 1e-3
HOMOGRAPHY_TOL_PX = 2.0


@dataclass(frozen=True)
class MapInfo:
    """World -> map.png pixels: ``px = (x + tx) * scale``, ``py = map_height - (y + ty) * scale``."""

    scale: float
    tx: float
    ty: float

    def world_to_map(self, xy: np.ndarray, map_height: int) -> np.ndarray:
        """(N, 2) world metres -> (N, 2) map pixels."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.stack([(xy[:, 0] + self.tx) * self.scale, map_height - (xy[:, 1] + self.ty) * self.scale], axis=1)

    def map_to_world(self, px: np.ndarray, map_height: int) -> np.ndarray:
        """(N, 2) map pixels -> (N, 2) world metres."""
        px = np.asarray(px, dtype=np.float64).reshape(-1, 2)
        return np.stack([px[:, 0] / self.scale - self.tx, (map_height - px[:, 1]) / self.scale - self.ty], axis=1)


@dataclass
class Calibration:
    cameras: dict[str, Camera]
    map_info: MapInfo | None
    positions: dict[str, tuple[float, float]] = field(default_factory=dict)
    attributes: dict[str, dict[str, str]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def _matrix(path: Path, cam: str, sensor: dict[str, Any], key: str, shape: tuple[int, int],
            required: bool = True) -> np.ndarray | None:
    if key not in sensor:
        if required:
            raise SceneFormatError(f"{path}: camera {cam}: field {key!r} is missing")
        return None
    try:
        arr = np.asarray(sensor[key], dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise SceneFormatError(f"{path}: camera {cam}: field {key!r} is not a numeric matrix ({exc})") from None
    if arr.shape != shape:
        raise SceneFormatError(f"{path}: camera {cam}: field {key!r}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SceneFormatError(f"{path}: camera {cam}: field {key!r} has non-finite values")
    return arr


def _number(path: Path, cam: str, value: Any, key: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError):
        raise SceneFormatError(f"{path}: camera {cam}: field {key!r}: expected a number, got {value!r}") from None
    if not np.isfinite(out):
        raise SceneFormatError(f"{path}: camera {cam}: field {key!r} is not finite")
    return out


def check_camera_id(path: Path, index: int, cam: Any) -> str:
    """``cam`` when it is a plain file name (it names ``DETS/<id>.txt``, ``depth_maps/<id>.h5`` and the
    per-camera outputs), else :class:`SceneFormatError` naming the file, the sensor index and the field."""
    at = f"{path}: sensors[{index}]: field 'id'"
    if not isinstance(cam, str) or not cam:
        raise SceneFormatError(f"{at} is missing or not a string")
    bad = [c for c in ("/", "\\", "\0") if c in cam]
    if bad or cam in (".", "..") or any(not ch.isprintable() for ch in cam):
        raise SceneFormatError(f"{at}: {cam!r} is not a plain file name (camera ids name files: no path "
                               "separators, no '.' or '..', no control characters)")
    return cam


def read_calibration(path: str | Path) -> Calibration:
    """Read a calibration.json. Raises :class:`SceneFormatError` naming the file, camera and field."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SceneFormatError(f"{path}: cannot read calibration ({exc.strerror})") from None
    try:
        doc = json.loads(raw)
    except RecursionError:
        raise SceneFormatError(f"{path}: malformed JSON (nested too deeply)") from None
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError, an integer of more than 4300 digits
        raise SceneFormatError(f"{path}: malformed JSON ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("sensors"), list):
        raise SceneFormatError(f"{path}: field 'sensors': expected a list of sensors at the top level")
    cams: dict[str, Camera] = {}
    positions: dict[str, tuple[float, float]] = {}
    attrs_all: dict[str, dict[str, str]] = {}
    notes: list[str] = []
    map_info: MapInfo | None = None
    for i, sensor in enumerate(doc["sensors"]):
        if not isinstance(sensor, dict):
            raise SceneFormatError(f"{path}: sensors[{i}]: expected an object")
        if str(sensor.get("type", "camera")).lower() != "camera":
            continue
        cam = check_camera_id(path, i, sensor.get("id"))
        if cam in cams:
            raise SceneFormatError(f"{path}: camera {cam}: duplicate sensor id")
        attrs: dict[str, str] = {}
        if not isinstance(sensor.get("attributes", []) or [], list):
            raise SceneFormatError(f"{path}: camera {cam}: field 'attributes': expected a list of "
                                   "{\"name\", \"value\"} objects")
        for a in sensor.get("attributes", []) or []:
            if isinstance(a, dict) and "name" in a:
                attrs[str(a["name"])] = str(a.get("value", ""))
        attrs_all[cam] = attrs
        K = _matrix(path, cam, sensor, "intrinsicMatrix", (3, 3))
        E = _matrix(path, cam, sensor, "extrinsicMatrix", (3, 4))
        P = _matrix(path, cam, sensor, "cameraMatrix", (3, 4), required=False)
        H = _matrix(path, cam, sensor, "homography", (3, 3), required=False)
        assert K is not None and E is not None
        if "frameWidth" in attrs and "frameHeight" in attrs:
            width = int(_number(path, cam, attrs["frameWidth"], "attributes.frameWidth"))
            height = int(_number(path, cam, attrs["frameHeight"], "attributes.frameHeight"))
        else:
            width, height = round(2 * K[0, 2]), round(2 * K[1, 2])
            notes.append(f"camera {cam}: no frameWidth/frameHeight attributes; assuming {width}x{height} from K")
        fps = _number(path, cam, attrs["fps"], "attributes.fps") if "fps" in attrs else 30.0
        try:
            camera = Camera(id=cam, K=K, R=E[:, :3], t=E[:, 3], width=width, height=height, fps=fps, homography=H)
        except SceneFormatError as exc:
            raise SceneFormatError(f"{path}: {exc}") from None
        errs = camera.consistency_errors(P)
        if errs.get("cameraMatrix", 0.0) > CAMERA_MATRIX_RTOL:
            notes.append(f"camera {cam}: cameraMatrix differs from K[R|t] (relative error {errs['cameraMatrix']:.3g})")
        if errs.get("homography", 0.0) > HOMOGRAPHY_TOL_PX:
            notes.append(f"camera {cam}: homography disagrees with K[R|t] on the floor by up to "
                         f"{errs['homography']:.1f} px")
        cams[cam] = camera
        coords = sensor.get("coordinates")
        if isinstance(coords, dict) and "x" in coords and "y" in coords:
            positions[cam] = (_number(path, cam, coords["x"], "coordinates.x"),
                              _number(path, cam, coords["y"], "coordinates.y"))
        if map_info is None and "scaleFactor" in sensor:
            tr = sensor.get("translationToGlobalCoordinates") or {}
            if not isinstance(tr, dict):
                raise SceneFormatError(f"{path}: camera {cam}: field 'translationToGlobalCoordinates': expected "
                                       "an object {\"x\", \"y\"}")
            map_info = MapInfo(scale=_number(path, cam, sensor["scaleFactor"], "scaleFactor"),
                               tx=_number(path, cam, tr.get("x", 0.0), "translationToGlobalCoordinates.x"),
                               ty=_number(path, cam, tr.get("y", 0.0), "translationToGlobalCoordinates.y"))
    if not cams:
        raise SceneFormatError(f"{path}: field 'sensors': no camera sensors found")
    for n in notes:
        warnings.warn(f"{path}: {n}", stacklevel=2)
    return Calibration(cameras=cams, map_info=map_info, positions=positions, attributes=attrs_all, warnings=notes)


def _r(a: np.ndarray) -> list[Any]:
    return [[float(v) for v in row] for row in np.asarray(a, dtype=np.float64)]


def write_calibration(path: str | Path, cameras: list[Camera] | dict[str, Camera], map_info: MapInfo | None = None,
                      extra_attributes: dict[str, dict[str, str]] | None = None) -> None:
    """Write cameras (and the map transform) as an AIC25 calibration.json, atomically."""
    cams = list(cameras.values()) if isinstance(cameras, dict) else list(cameras)
    mi = map_info or MapInfo(scale=1.0, tx=0.0, ty=0.0)
    sensors = []
    for c in cams:
        attrs = {"fps": f"{c.fps:g}", "frameWidth": str(c.width), "frameHeight": str(c.height)}
        yaw = float(np.degrees(np.arctan2(c.R[2, 1], c.R[2, 0])))  # optical axis heading in the floor plane
        attrs["direction"] = f"{yaw:.2f}"
        attrs.update((extra_attributes or {}).get(c.id, {}))
        sensors.append({
            "type": "camera", "id": c.id,
            "coordinates": {"x": float(c.centre[0]), "y": float(c.centre[1])},
            "scaleFactor": mi.scale,
            "translationToGlobalCoordinates": {"x": mi.tx, "y": mi.ty},
            "attributes": [{"name": k, "value": v} for k, v in attrs.items()],
            "intrinsicMatrix": _r(c.K), "extrinsicMatrix": _r(c.extrinsic), "cameraMatrix": _r(c.P),
            "homography": _r(c.ground_to_image),
        })
    with atomic_write(path) as fh:
        json.dump({"calibrationType": "cartesian", "sensors": sensors}, fh, indent=1)
