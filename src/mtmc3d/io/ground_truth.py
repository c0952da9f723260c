"""AIC25 ``ground_truth.json``: streaming reader and writer.

Layout: ``{"<frame>": [{"object type": "Person", "object id": 7, "3d location": [x, y, z],
"3d bounding box scale": [w, l, h], "3d bounding box rotation": [pitch, roll, yaw],
"2d bounding box visible": {"<cam>": [xmin, ymin, xmax, ymax]}}, ...], ...}``.

Real files are 30-500 MB. :func:`iter_ground_truth` parses one frame's list at a time from a bounded text
buffer (``json.JSONDecoder.raw_decode`` on chunks), converts it to arrays and drops the Python objects, so
peak memory is the compact arrays plus one chunk, never the whole document as dicts.
"""

from __future__ import annotations

import codecs
import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import CLASS_NAMES, Boxes3D, class_id
from mtmc3d.io.atomic import atomic_write

CHUNK_BYTES = 4 << 20
INT64_MAX = (1 << 63) - 1
# Largest box side accepted, in metres: beyond it a value is a unit or typing error, not an object.
MAX_BOX_SIZE_M = 1e3
_WS = " \t\r\n"


@dataclass(frozen=True, eq=False)
class GTFrame:
    """Ground truth of one frame: 3D boxes (``track_id`` = object id) and per-camera visible 2D boxes."""

    boxes: Boxes3D
    visible: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def visible_in(self, camera: str) -> tuple[np.ndarray, np.ndarray]:
        """``(object_ids (M,), xyxy (M, 4))`` of the objects visible in ``camera`` (empty arrays if none)."""
        return self.visible.get(camera, (np.zeros(0, dtype=np.int64), np.zeros((0, 4))))


def _vec(path: Path, frame: int, oid: Any, obj: dict[str, Any], key: str, n: int) -> list[float]:
    v = obj.get(key)
    if not isinstance(v, list) or len(v) != n:
        raise SceneFormatError(f"{path}: frame {frame}: object {oid}: field {key!r}: expected a list of {n} numbers")
    try:
        out = [float(x) for x in v]
    except (TypeError, ValueError, OverflowError):
        raise SceneFormatError(f"{path}: frame {frame}: object {oid}: field {key!r}: non-numeric value") from None
    if not all(np.isfinite(out)):
        raise SceneFormatError(f"{path}: frame {frame}: object {oid}: field {key!r}: NaN or infinite value")
    return out


def parse_frame(path: Path, frame: int, objects: Any) -> GTFrame:
    """Convert one frame's list of object dicts to a :class:`GTFrame`, validating every field."""
    if not isinstance(objects, list):
        raise SceneFormatError(f"{path}: frame {frame}: expected a list of objects")
    n = len(objects)
    centre = np.zeros((n, 3))
    size = np.zeros((n, 3))
    yaw = np.zeros(n)
    cls = np.zeros(n, dtype=np.int64)
    ids = np.zeros(n, dtype=np.int64)
    vis: dict[str, tuple[list[int], list[list[float]]]] = {}
    for i, obj in enumerate(objects):
        if not isinstance(obj, dict):
            raise SceneFormatError(f"{path}: frame {frame}: object #{i}: expected an object")
        oid = obj.get("object id")
        try:
            if isinstance(oid, bool) or not isinstance(oid, (int, float, str)):
                raise TypeError
            as_int = int(oid)
            if float(oid) != as_int or not -INT64_MAX <= as_int <= INT64_MAX:
                raise ValueError
            ids[i] = as_int
        except (TypeError, ValueError, OverflowError):
            raise SceneFormatError(f"{path}: frame {frame}: object #{i}: field 'object id': "
                                   f"expected an integer, got {oid!r}") from None
        name = obj.get("object type")
        try:
            cls[i] = class_id(str(name)) if name is not None else -1
        except KeyError:
            raise SceneFormatError(f"{path}: frame {frame}: object {oid}: field 'object type': unknown class "
                                   f"{name!r} (expected one of {', '.join(CLASS_NAMES)})") from None
        if name is None:
            raise SceneFormatError(f"{path}: frame {frame}: object {oid}: field 'object type' is missing")
        centre[i] = _vec(path, frame, oid, obj, "3d location", 3)
        size[i] = _vec(path, frame, oid, obj, "3d bounding box scale", 3)
        if np.any(size[i] < 0):
            raise SceneFormatError(f"{path}: frame {frame}: object {oid}: field '3d bounding box scale': "
                                   f"negative size {size[i].tolist()}")
        if np.any(size[i] > MAX_BOX_SIZE_M):
            raise SceneFormatError(f"{path}: frame {frame}: object {oid}: field '3d bounding box scale': "
                                   f"size {size[i].tolist()} larger than {MAX_BOX_SIZE_M:g} m")
        rot = obj.get("3d bounding box rotation", [0.0, 0.0, 0.0])
        yaw[i] = _vec(path, frame, oid, {"r": rot}, "r", 3)[2] if rot is not None else 0.0
        v2d = obj.get("2d bounding box visible") or {}
        if not isinstance(v2d, dict):
            raise SceneFormatError(f"{path}: frame {frame}: object {oid}: field '2d bounding box visible': "
                                   "expected an object camera -> box")
        for cam, box in v2d.items():
            b = _vec(path, frame, oid, {"b": box}, "b", 4)
            lst = vis.setdefault(str(cam), ([], []))
            lst[0].append(int(ids[i]))
            lst[1].append(b)
    visible = {cam: (np.asarray(v[0], dtype=np.int64), np.asarray(v[1], dtype=np.float64).reshape(-1, 4))
               for cam, v in vis.items()}
    boxes = Boxes3D(centre=centre, size=size, yaw=yaw, class_id=cls, score=np.ones(n), track_id=ids)
    return GTFrame(boxes=boxes, visible=visible)


def _iter_raw(path: Path) -> Iterator[tuple[str, Any]]:
    """Yield ``(key, value)`` of the top-level JSON object one at a time from a bounded buffer."""
    dec = json.JSONDecoder()
    udec = codecs.getincrementaldecoder("utf-8")(errors="strict")
    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise SceneFormatError(f"{path}: cannot read ground truth ({exc.strerror})") from None
    with fh:
        buf = ""
        eof = False
        chunk = CHUNK_BYTES

        def more() -> bool:
            nonlocal buf, eof, chunk
            if eof:
                return False
            data = fh.read(chunk)
            try:
                if not data:
                    eof = True
                    buf += udec.decode(b"", final=True)
                    return False
                buf += udec.decode(data)
            except UnicodeDecodeError as exc:
                raise SceneFormatError(f"{path}: not UTF-8 text ({exc})") from None
            return True

        pos = 0

        def skip_ws() -> None:
            nonlocal pos
            while True:
                while pos < len(buf) and buf[pos] in _WS:
                    pos += 1
                if pos < len(buf) or not more():
                    return

        def decode() -> Any:
            nonlocal pos, buf, chunk
            while True:
                try:
                    value, end = dec.raw_decode(buf, pos)
                    # a number at the very end of the buffer may continue in the next chunk
                    if end < len(buf) or eof:
                        pos = end
                        return value
                except RecursionError:
                    raise SceneFormatError(f"{path}: malformed JSON (nested too deeply near character "
                                           f"{pos})") from None
                except json.JSONDecodeError as exc:
                    if eof:
                        raise SceneFormatError(f"{path}: malformed JSON ({exc.msg} near character "
                                               f"{exc.pos})") from None
                except ValueError as exc:  # an integer of more than 4300 digits (int's conversion limit)
                    raise SceneFormatError(f"{path}: malformed JSON near character {pos} ({exc})") from None
                buf = buf[pos:]
                pos = 0
                chunk = min(chunk * 2, 1 << 30)
                more()

        skip_ws()
        if pos >= len(buf) or buf[pos] != "{":
            raise SceneFormatError(f"{path}: malformed JSON (expected an object frame -> list of objects)")
        pos += 1
        first = True
        while True:
            skip_ws()
            if pos >= len(buf):
                raise SceneFormatError(f"{path}: malformed JSON (unexpected end of file)")
            if buf[pos] == "}":
                pos += 1
                skip_ws()
                if pos < len(buf):
                    raise SceneFormatError(f"{path}: malformed JSON (extra data after the top-level object)")
                return
            if not first:
                if buf[pos] != ",":
                    raise SceneFormatError(f"{path}: malformed JSON (expected ',' between frames)")
                pos += 1
                skip_ws()
            first = False
            key = decode()
            if not isinstance(key, str):
                raise SceneFormatError(f"{path}: malformed JSON (frame keys must be strings)")
            skip_ws()
            if pos >= len(buf) or buf[pos] != ":":
                raise SceneFormatError(f"{path}: malformed JSON (expected ':' after frame {key!r})")
            pos += 1
            skip_ws()
            value = decode()
            yield key, value
            if pos > chunk:  # drop what has been consumed
                buf = buf[pos:]
                pos = 0


def iter_ground_truth(path: str | Path) -> Iterator[tuple[int, GTFrame]]:
    """Yield ``(frame, GTFrame)`` in file order, one frame in memory at a time."""
    path = Path(path)
    for key, value in _iter_raw(path):
        try:
            frame = int(key)
        except ValueError:
            raise SceneFormatError(f"{path}: frame key {key[:40]!r} is not an integer") from None
        if not 0 <= frame <= INT64_MAX:
            raise SceneFormatError(f"{path}: frame key {key[:40]!r}: expected 0 <= frame < 2^63")
        yield frame, parse_frame(path, frame, value)


class GroundTruth:
    """All frames of a ground_truth.json as compact per-frame arrays."""

    def __init__(self, frames: dict[int, GTFrame], path: Path | None = None):
        self._frames = dict(sorted(frames.items()))
        self.path = path

    @property
    def frames(self) -> list[int]:
        return list(self._frames)

    def __getitem__(self, frame: int) -> GTFrame:
        return self._frames.get(frame) or GTFrame(boxes=Boxes3D.empty())

    def __contains__(self, frame: int) -> bool:
        return frame in self._frames

    def __len__(self) -> int:
        return len(self._frames)

    def items(self) -> Iterator[tuple[int, GTFrame]]:
        return iter(self._frames.items())

    @property
    def num_rows(self) -> int:
        return sum(len(f.boxes) for f in self._frames.values())

    def to_table(self, scene_id: int) -> Any:
        """All 3D boxes as a :class:`~mtmc3d.io.submission.BoxTable` with the given scene id."""
        from mtmc3d.io.submission import BoxTable

        parts = [BoxTable.from_boxes(scene_id, f, fr.boxes) for f, fr in self._frames.items()]
        return BoxTable.concat(parts) if parts else BoxTable.empty()


def read_ground_truth(path: str | Path) -> GroundTruth:
    """Read a whole ground_truth.json (streamed; see module docstring)."""
    path = Path(path)
    frames: dict[int, GTFrame] = {}
    for f, fr in iter_ground_truth(path):
        if f in frames:
            raise SceneFormatError(f"{path}: frame {f}: appears twice")
        frames[f] = fr
    return GroundTruth(frames, path)


def _frame_json(fr: GTFrame) -> list[dict[str, Any]]:
    b = fr.boxes
    vis_by_id: dict[int, dict[str, list[float]]] = {}
    for cam, (ids, xyxy) in fr.visible.items():
        for oid, box in zip(ids.tolist(), xyxy.tolist(), strict=True):
            vis_by_id.setdefault(int(oid), {})[cam] = [round(v, 2) for v in box]
    out = []
    for i in range(len(b)):
        oid = int(b.track_id[i])
        out.append({
            "object type": CLASS_NAMES[int(b.class_id[i])],
            "object id": oid,
            "3d location": [round(float(v), 4) for v in b.centre[i]],
            "3d bounding box scale": [round(float(v), 4) for v in b.size[i]],
            "3d bounding box rotation": [0.0, 0.0, round(float(b.yaw[i]), 5)],
            "2d bounding box visible": vis_by_id.get(oid, {}),
        })
    return out


def write_ground_truth(path: str | Path, frames: Iterable[tuple[int, GTFrame]]) -> None:
    """Stream frames to an AIC25 ground_truth.json, atomically (the target appears only when complete)."""
    with atomic_write(path) as fh:
        fh.write("{")
        for k, (f, fr) in enumerate(frames):
            if k:
                fh.write(",\n")
            fh.write(json.dumps(str(int(f))))
            fh.write(": ")
            fh.write(json.dumps(_frame_json(fr), separators=(",", ":")))
        fh.write("}\n")
