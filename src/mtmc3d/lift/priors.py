"""Per-class box priors: mean size and volume, and the offset between motion heading and box yaw.

Each asset class has its own local frame: the AIC25 box convention puts ``w`` along the object's local X
and ``l`` along local Y, and yaw rotates local X onto the world. A moving object's heading (direction of
motion) lies along local X for some classes and along local Y for others (public team priors give
Forklift w 1.16 < l 2.02 but Transporter w 1.43 > l 0.65). Yaw refinement therefore uses
``yaw = heading + yaw_offset[class]``.

A cuboid is unchanged by a rotation of pi about Z, so the offset only matters modulo pi for boxes and the
metric (rotated 3D IoU); :func:`learn_priors` estimates it modulo pi (doubled-angle circular mean of
``gt_yaw - motion_heading``) and records whether the heading lies along local X (offset ~ 0) or local Y
(offset ~ +-pi/2).

JSON layout (``save`` / ``load``)::

    {"format": "mtmc3d-priors/1", "unseen_fraction": f, "unseen_move_seconds": s,
     "classes": {"Person": {"size": [w, l, h], "volume": v,
     "yaw_offset": rad, "heading_axis": "x"|"y", "samples": n, "heading_samples": m,
     "size_std": [sw, sl, sh], "box_yaw_error": deg, "shape_ratio": [w/h, l/h], "shape_ratio_std": [s, s],
     "edge_offset": [foot, top], "turn_rate": rad, "max_speed": m/s}, ...}}
    (size_std and the fields after it optional: absent = unknown)

The shape ratios say whether a class's footprint scales with its height (people: a taller person is wider):
where the ratios ``w / h`` and ``l / h`` vary less over the training boxes than ``w`` and ``l`` themselves
(:meth:`ClassPriors.height_scaled`), the lift sizes a box from its measured height, which the cameras see
best (the top of an object is rarely hidden from cameras above it).

The turn rate is how fast an object of the class turns in place: objects stop and turn towards where they go
next (in both the AIC25-format generators we know of, at a constant rate per class); the offline pass models a
stop's yaw with it (:mod:`mtmc3d.refine.turns`). The top speed (a high quantile of the ground truth's speeds)
bounds how far an output box may move between frames (:mod:`mtmc3d.state`).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.histograms import quantile_edge
from mtmc3d.core.types import CLASS_NAMES, CLASSES, NUM_CLASSES, Boxes3D
from mtmc3d.io.atomic import atomic_write

FORMAT = "mtmc3d-priors/1"

# Heading axis of each class in the convention of the size table mtmc3d.core.types.CLASSES (public team priors:
# a Forklift's long side l = 2.02 m lies along its direction of travel, a Transporter's long side w = 1.43 m
# along it). Used for classes the training GT gives no heading for. What matters for the boxes and the metric
# is that the default offset is consistent with the default (w, l): box (w, l, yaw) and (l, w, yaw + pi/2)
# have the same footprint, so a consistent pair is right whichever convention the scene's GT uses.
DEFAULT_HEADING_AXIS: tuple[str, ...] = ("y", "y", "x", "x", "y", "y")
SPEED_BIN = 0.01     # m/s per bin of the learned speed histograms
SPEED_BINS = 2000    # up to 20 m/s


def axis_offsets(axes: Iterable[str]) -> npt.NDArray[np.float64]:
    """(C,) yaw offsets of heading axes: 0 for ``"x"`` (heading along local X), -pi/2 for ``"y"``."""
    return np.array([-np.pi / 2 if a == "y" else 0.0 for a in axes], dtype=np.float64)


def consistent_default_axis(size: npt.ArrayLike, min_ratio: float = 1.15) -> tuple[str, ...]:
    """Default heading axes for classes whose sizes ``(C, 3)`` may have been learned without any heading
    sample: the table's axis (:data:`DEFAULT_HEADING_AXIS`), swapped when the learned footprint is clearly
    transposed against the table's (the longer of w / l differs and the ratio of the sides exceeds
    ``min_ratio`` in both), so that the default box keeps the table's shape relative to the heading."""
    size = np.asarray(size, dtype=np.float64).reshape(NUM_CLASSES, 3)
    table = np.array([c.size for c in CLASSES], dtype=np.float64)
    out = []
    for c in range(NUM_CLASSES):
        a = DEFAULT_HEADING_AXIS[c]
        t_long_x, s_long_x = table[c, 0] > table[c, 1], size[c, 0] > size[c, 1]
        t_ratio = max(table[c, 0], table[c, 1]) / min(table[c, 0], table[c, 1])
        s_ratio = max(size[c, 0], size[c, 1]) / min(size[c, 0], size[c, 1])
        if t_long_x != s_long_x and t_ratio > min_ratio and s_ratio > min_ratio:
            a = "x" if a == "y" else "y"
        out.append(a)
    return tuple(out)


@dataclass(frozen=True, eq=False)
class ClassPriors:
    """Per-class priors, arrays indexed by class id.

    Attributes:
        size: (C, 3) mean ``(w, l, h)`` in metres.
        volume: (C,) mean box volume in m^3 (mean of per-box volumes, not the volume of the mean size).
        yaw_offset: (C,) radians, ``yaw = heading + yaw_offset`` (meaningful modulo pi).
        heading_axis: (C,) ``"x"`` or ``"y"``: the local axis along which a moving object's heading lies.
        samples: (C,) number of boxes the sizes were learned from (0 = built-in default).
        heading_samples: (C,) number of motion samples the offset was learned from (0 = default 0 rad).
        size_std: (C, 3) standard deviation of ``(w, l, h)`` over the class's boxes (m); NaN = unknown
            (built-in priors, or a file written before it was recorded).
        unseen_fraction: share of the training GT's rows that no camera sees (no visible 2D box): whether
            the GT convention keeps objects that nobody sees (then an output for them can score); NaN =
            unknown.
        box_yaw_error: (C,) median error (degrees, modulo 180) of the silhouette yaw
            (:mod:`mtmc3d.lift.boxyaw`) on the training GT's objects seen by two or more cameras: small for
            box-shaped classes whose visible 2D boxes are the projections of their 3D boxes; NaN = unknown.
        shape_ratio: (C, 2) mean of ``w / h`` and ``l / h`` over the class's boxes; NaN = unknown.
        shape_ratio_std: (C, 2) their standard deviations; NaN = unknown.
        edge_offset: (C, 2) median along-ray offsets (m) from a visible 2D box's foot point and top point to
            the object's centre on the training GT (:class:`mtmc3d.lift.edges.EdgeOffsets`); NaN = unknown.
        turn_rate: (C,) median yaw change per frame (rad) of the training GT's objects while they stand still
            and turn (:func:`learn_priors_from_frames`); NaN = unknown.
        max_speed: (C,) the 99.9th percentile of the training GT's per-frame speeds (m/s); NaN = unknown.
        unseen_move_seconds: median length (s) of the moves the training GT's objects made while no camera saw
            them, right before coming into or after leaving the views (:mod:`mtmc3d.lift.unseen`); 0 = the GT
            keeps unseen objects but none moved unseen; NaN = a GT without unseen rows, or a file written before
            the field existed.
    """

    size: npt.NDArray[np.float64]
    volume: npt.NDArray[np.float64]
    yaw_offset: npt.NDArray[np.float64]
    heading_axis: tuple[str, ...]
    samples: npt.NDArray[np.int64]
    heading_samples: npt.NDArray[np.int64]
    size_std: npt.NDArray[np.float64] = None  # type: ignore[assignment]  # None -> all NaN (unknown)
    unseen_fraction: float = float("nan")
    box_yaw_error: npt.NDArray[np.float64] = None  # type: ignore[assignment]  # None -> all NaN (unknown)
    shape_ratio: npt.NDArray[np.float64] = None  # type: ignore[assignment]  # None -> all NaN (unknown)
    shape_ratio_std: npt.NDArray[np.float64] = None  # type: ignore[assignment]  # None -> all NaN (unknown)
    edge_offset: npt.NDArray[np.float64] = None  # type: ignore[assignment]  # None -> all NaN (unknown)
    turn_rate: npt.NDArray[np.float64] = None  # type: ignore[assignment]  # None -> all NaN (unknown)
    max_speed: npt.NDArray[np.float64] = None  # type: ignore[assignment]  # None -> all NaN (unknown)
    unseen_move_seconds: float = float("nan")

    def __post_init__(self) -> None:
        # the optional per-class fields: None = unknown (all NaN); NaN entries = unknown for that class
        for name, shape, nonneg in (("size_std", (NUM_CLASSES, 3), True), ("box_yaw_error", (NUM_CLASSES,), True),
                                    ("shape_ratio", (NUM_CLASSES, 2), True),
                                    ("shape_ratio_std", (NUM_CLASSES, 2), True),
                                    ("edge_offset", (NUM_CLASSES, 2), False),
                                    ("turn_rate", (NUM_CLASSES,), True), ("max_speed", (NUM_CLASSES,), True)):
            val = getattr(self, name)
            arr = np.full(shape, np.nan) if val is None else np.asarray(val, dtype=np.float64)
            if arr.shape != shape or (nonneg and np.any(arr < 0)):
                raise ValueError(f"ClassPriors.{name}: expected shape {shape}"
                                 + (" of values >= 0 or NaN" if nonneg else ""))
            object.__setattr__(self, name, arr)
        for name, shape in (("size", (NUM_CLASSES, 3)), ("volume", (NUM_CLASSES,)),
                            ("yaw_offset", (NUM_CLASSES,)), ("samples", (NUM_CLASSES,)),
                            ("heading_samples", (NUM_CLASSES,))):
            arr = np.asarray(getattr(self, name), dtype=np.int64 if "samples" in name else np.float64)
            if arr.shape != shape:
                raise ValueError(f"ClassPriors.{name}: expected shape {shape}, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"ClassPriors.{name}: non-finite values")
            object.__setattr__(self, name, arr)
        if np.any(self.size <= 0) or np.any(self.volume <= 0):
            raise ValueError("ClassPriors: sizes and volumes must be positive")
        axes = tuple(self.heading_axis)
        if len(axes) != NUM_CLASSES or any(a not in ("x", "y") for a in axes):
            raise ValueError(f"ClassPriors.heading_axis: expected {NUM_CLASSES} of 'x'/'y', got {axes!r}")
        object.__setattr__(self, "heading_axis", axes)

    def rigid(self, max_cv: float) -> npt.NDArray[np.bool_]:
        """(C,) classes whose learned sizes vary by at most ``max_cv`` (std / mean, every dimension) over the
        training boxes: their boxes are taken at the prior size. False where the spread is unknown, and for
        every class when ``max_cv <= 0`` (``lift.rigid_size_cv = 0``: never)."""
        if max_cv <= 0:
            return np.zeros(NUM_CLASSES, dtype=bool)
        with np.errstate(invalid="ignore"):
            cv = self.size_std / self.size
        return (self.samples > 0) & np.all(np.isfinite(cv), axis=1) & np.all(cv <= max_cv, axis=1)

    def height_scaled(self) -> npt.NDArray[np.bool_]:
        """(C,) classes whose footprint scales with their height on the training boxes: the spread of
        ``w / h`` and ``l / h`` is smaller (relative to their means) than that of ``w`` and ``l``. False where
        either spread is unknown (built-in priors, older files) or zero (a single size: nothing to scale)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio_cv = self.shape_ratio_std / self.shape_ratio
            size_cv = self.size_std[:, :2] / self.size[:, :2]
            return np.all(np.isfinite(ratio_cv) & np.isfinite(size_cv) & (size_cv > 0) & (ratio_cv < size_cv),
                          axis=1)

    @classmethod
    def default(cls) -> ClassPriors:
        """Built-in priors: sizes of :data:`mtmc3d.core.types.CLASSES` with the heading axes of that table
        (:data:`DEFAULT_HEADING_AXIS`: offset 0 for ``"x"``, -pi/2 for ``"y"``)."""
        size = np.array([c.size for c in CLASSES], dtype=np.float64)
        return cls(size=size, volume=np.prod(size, axis=1), yaw_offset=axis_offsets(DEFAULT_HEADING_AXIS),
                   heading_axis=DEFAULT_HEADING_AXIS, samples=np.zeros(NUM_CLASSES, dtype=np.int64),
                   heading_samples=np.zeros(NUM_CLASSES, dtype=np.int64))

    # ------------------------------------------------------------------------------------------- JSON
    def to_json(self) -> dict[str, object]:
        extra = {name: float(v) for name, v in (("unseen_fraction", self.unseen_fraction),
                                                ("unseen_move_seconds", self.unseen_move_seconds)) if np.isfinite(v)}
        return {"format": FORMAT, **extra, "classes": {
            CLASS_NAMES[c]: {"size": [float(v) for v in self.size[c]], "volume": float(self.volume[c]),
                             "yaw_offset": float(self.yaw_offset[c]), "heading_axis": self.heading_axis[c],
                             "samples": int(self.samples[c]), "heading_samples": int(self.heading_samples[c]),
                             **({"size_std": [float(v) for v in self.size_std[c]]}
                                if np.all(np.isfinite(self.size_std[c])) else {}),
                             **({"box_yaw_error": float(self.box_yaw_error[c])}
                                if np.isfinite(self.box_yaw_error[c]) else {}),
                             **({"shape_ratio": [float(v) for v in self.shape_ratio[c]],
                                 "shape_ratio_std": [float(v) for v in self.shape_ratio_std[c]]}
                                if np.all(np.isfinite(self.shape_ratio[c]))
                                and np.all(np.isfinite(self.shape_ratio_std[c])) else {}),
                             **({"edge_offset": [float(v) if np.isfinite(v) else None for v in self.edge_offset[c]]}
                                if np.any(np.isfinite(self.edge_offset[c])) else {}),
                             **({"turn_rate": float(self.turn_rate[c])} if np.isfinite(self.turn_rate[c]) else {}),
                             **({"max_speed": float(self.max_speed[c])} if np.isfinite(self.max_speed[c]) else {})}
            for c in range(NUM_CLASSES)}}

    def save(self, path: str | Path) -> None:
        """Write the priors as JSON (atomically)."""
        with atomic_write(path) as fh:
            json.dump(self.to_json(), fh, indent=2)
            fh.write("\n")

    @classmethod
    def load(cls, path: str | Path) -> ClassPriors:
        """Read a priors JSON; classes missing from the file keep the built-in defaults. A class recorded with
        ``heading_samples: 0`` (offset not learned) gets the default offset consistent with its size
        (:func:`consistent_default_axis`), also in files written before that default existed."""
        path = Path(path)
        try:
            doc = json.loads(path.read_text())
        except OSError as exc:
            why = "no such file (write one with `mtmc3d priors`)" if isinstance(exc, FileNotFoundError) else \
                " ".join(str(exc.strerror or exc).split()).lower()
            raise SceneFormatError(f"{path}: cannot read the priors: {why}") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise SceneFormatError(f"{path}: not a priors JSON file: {exc}") from None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("classes"), dict):
            raise SceneFormatError(f"{path}: field 'format': expected {FORMAT!r} with a 'classes' object")
        d = cls.default()
        size, volume, offset = d.size.copy(), d.volume.copy(), d.yaw_offset.copy()
        axis, samples, hs = list(d.heading_axis), d.samples.copy(), d.heading_samples.copy()
        std, bye = d.size_std.copy(), d.box_yaw_error.copy()
        ratio, ratio_std, edge = d.shape_ratio.copy(), d.shape_ratio_std.copy(), d.edge_offset.copy()
        turn, top = d.turn_rate.copy(), d.max_speed.copy()
        defaulted: list[int] = []
        for name, rec in doc["classes"].items():
            if name not in CLASS_NAMES:
                raise SceneFormatError(f"{path}: classes: unknown class {name!r}")
            c = CLASS_NAMES.index(name)
            try:
                size[c] = np.asarray(rec["size"], dtype=np.float64).reshape(3)
                volume[c] = float(rec["volume"])
                offset[c] = float(rec.get("yaw_offset", 0.0))
                axis[c] = str(rec.get("heading_axis", "x"))
                samples[c] = int(rec.get("samples", 0))
                hs[c] = int(rec.get("heading_samples", 0))
                if "size_std" in rec:
                    std[c] = np.asarray(rec["size_std"], dtype=np.float64).reshape(3)
                if "box_yaw_error" in rec:
                    bye[c] = float(rec["box_yaw_error"])
                if "shape_ratio" in rec:
                    ratio[c] = np.asarray(rec["shape_ratio"], dtype=np.float64).reshape(2)
                    ratio_std[c] = np.asarray(rec["shape_ratio_std"], dtype=np.float64).reshape(2)
                if "edge_offset" in rec:
                    edge[c] = np.array([np.nan if v is None else v for v in rec["edge_offset"]],
                                       dtype=np.float64).reshape(2)
                if "turn_rate" in rec:
                    turn[c] = float(rec["turn_rate"])
                if "max_speed" in rec:
                    top[c] = float(rec["max_speed"])
            except (KeyError, TypeError, ValueError) as exc:
                raise SceneFormatError(f"{path}: classes: {name}: bad or missing field ({exc})") from None
            if "heading_samples" in rec and hs[c] == 0:
                defaulted.append(c)  # the offset written was a default, not learned: re-derive it
        if defaulted:
            try:
                fix = consistent_default_axis(size)
            except (ValueError, ZeroDivisionError) as exc:
                raise SceneFormatError(f"{path}: classes: bad size ({exc})") from None
            for c in defaulted:
                axis[c] = fix[c]
                offset[c] = axis_offsets(fix)[c]
        try:
            unseen = float(doc.get("unseen_fraction", float("nan")))
            moves = float(doc.get("unseen_move_seconds", float("nan")))
            return cls(size=size, volume=volume, yaw_offset=offset, heading_axis=tuple(axis), samples=samples,
                       heading_samples=hs, size_std=std, unseen_fraction=unseen, box_yaw_error=bye,
                       shape_ratio=ratio, shape_ratio_std=ratio_std, edge_offset=edge, turn_rate=turn,
                       max_speed=top, unseen_move_seconds=moves)
        except (TypeError, ValueError) as exc:
            raise SceneFormatError(f"{path}: {exc}") from None


# ----------------------------------------------------------------------------------------------- learning
def learn_priors_from_frames(frames: Iterable[tuple[int, Boxes3D]], *, interval: int = 10,
                             min_displacement: float = 0.15, still_step: float = 0.002,
                             min_turn: float = 1e-3, fps: float = 30.0) -> ClassPriors:
    """Learn priors from ground-truth frames ``(frame, Boxes3D with track_id = object id)``.

    Sizes and volumes are means over every GT box of the class, with their standard deviations, and so are the
    shape ratios ``w / h`` and ``l / h``. The heading-to-yaw offset compares each
    object's GT yaw (mean modulo pi of its yaw at both ends) with its motion direction between frames
    ``f - interval`` and ``f`` (only when it moved more than ``min_displacement`` metres); the offset is the
    doubled-angle circular mean of the differences (modulo pi). The turn rate is the median of the yaw changes
    (modulo pi) between consecutive frames on which the object moved at most ``still_step`` metres and turned
    by more than ``min_turn`` radians (turning in place). The top speed is the 99.9th percentile of the speeds
    between consecutive frames (``fps`` frames per second; a histogram of :data:`SPEED_BIN` m/s bins).
    Frames must come in increasing order. Classes without boxes keep the built-in defaults; a class with
    boxes but no heading sample gets the table's heading axis (swapped if its learned w / l are transposed
    against the table, :func:`consistent_default_axis`). Memory: one
    position per object per ``interval``-frame window.
    """
    d = ClassPriors.default()
    size_sum = np.zeros((NUM_CLASSES, 3))
    size_sq = np.zeros((NUM_CLASSES, 3))
    ratio_sum = np.zeros((NUM_CLASSES, 2))
    ratio_sq = np.zeros((NUM_CLASSES, 2))
    ratio_n = np.zeros(NUM_CLASSES, dtype=np.int64)
    vol_sum = np.zeros(NUM_CLASSES)
    count = np.zeros(NUM_CLASSES, dtype=np.int64)
    dbl = np.zeros((NUM_CLASSES, 2))  # sum of (cos 2 delta, sin 2 delta)
    hcount = np.zeros(NUM_CLASSES, dtype=np.int64)
    anchor: dict[int, tuple[int, float, float, float]] = {}  # object id -> (frame, x, y, yaw)
    last: dict[int, tuple[int, float, float, float]] = {}    # object id -> its previous frame's (frame, x, y, yaw)
    turns: list[list[float]] = [[] for _ in range(NUM_CLASSES)]
    speeds = np.zeros((NUM_CLASSES, SPEED_BINS), dtype=np.int64)
    for frame, boxes in frames:
        if len(boxes) == 0:
            continue
        cls = boxes.class_id
        ok = (cls >= 0) & (cls < NUM_CLASSES)
        np.add.at(size_sum, cls[ok], boxes.size[ok])
        np.add.at(size_sq, cls[ok], boxes.size[ok] ** 2)
        tall = ok & (boxes.size[:, 2] > 0)  # the ratios of boxes with a height
        r = boxes.size[tall, :2] / boxes.size[tall, 2:3]
        np.add.at(ratio_sum, cls[tall], r)
        np.add.at(ratio_sq, cls[tall], r ** 2)
        np.add.at(ratio_n, cls[tall], 1)
        np.add.at(vol_sum, cls[ok], boxes.volume[ok])
        np.add.at(count, cls[ok], 1)
        for i in np.flatnonzero(ok):
            oid = int(boxes.track_id[i])
            x, y, yaw = float(boxes.centre[i, 0]), float(boxes.centre[i, 1]), float(boxes.yaw[i])
            before = last.get(oid)
            last[oid] = (frame, x, y, yaw)
            if before is not None and frame - before[0] == 1:
                step = float(np.hypot(x - before[1], y - before[2]))
                speeds[int(cls[i]), min(int(step * fps / SPEED_BIN), SPEED_BINS - 1)] += 1
                turn = abs((yaw - before[3] + np.pi / 2) % np.pi - np.pi / 2)
                if step <= still_step and turn > min_turn:
                    turns[int(cls[i])].append(turn)
            prev = anchor.get(oid)
            if prev is None or frame - prev[0] > 2 * interval:
                anchor[oid] = (frame, x, y, yaw)
                continue
            if frame - prev[0] < interval:
                continue
            dx, dy = x - prev[1], y - prev[2]
            anchor[oid] = (frame, x, y, yaw)
            if np.hypot(dx, dy) <= min_displacement:
                continue
            # the chord's direction is the heading at mid-interval: compare with the mean (mod pi) GT yaw
            yaw_mid = 0.5 * np.arctan2(np.sin(2 * yaw) + np.sin(2 * prev[3]), np.cos(2 * yaw) + np.cos(2 * prev[3]))
            delta = yaw_mid - np.arctan2(dy, dx)
            c = int(cls[i])
            dbl[c] += (np.cos(2 * delta), np.sin(2 * delta))
            hcount[c] += 1
    size, volume = d.size.copy(), d.volume.copy()
    have = count > 0
    size[have] = size_sum[have] / count[have, None]
    volume[have] = vol_sum[have] / count[have]
    std = np.full((NUM_CLASSES, 3), np.nan)
    std[have] = np.sqrt(np.maximum(size_sq[have] / count[have, None] - size[have] ** 2, 0.0))
    ratio = np.full((NUM_CLASSES, 2), np.nan)
    ratio_std = np.full((NUM_CLASSES, 2), np.nan)
    rh = ratio_n > 0
    ratio[rh] = ratio_sum[rh] / ratio_n[rh, None]
    ratio_std[rh] = np.sqrt(np.maximum(ratio_sq[rh] / ratio_n[rh, None] - ratio[rh] ** 2, 0.0))
    offset = axis_offsets(consistent_default_axis(size))
    hv = hcount > 0
    offset[hv] = 0.5 * np.arctan2(dbl[hv, 1], dbl[hv, 0])  # in (-pi/2, pi/2]
    axis = tuple("y" if abs(o) > np.pi / 4 else "x" for o in offset)
    turn_rate = np.array([np.median(t) if t else np.nan for t in turns], dtype=np.float64)
    top = np.array([round(quantile_edge(speeds[c], 0.999, SPEED_BIN), 6) if speeds[c].any() else np.nan
                    for c in range(NUM_CLASSES)], dtype=np.float64)
    return ClassPriors(size=size, volume=volume, yaw_offset=offset, heading_axis=axis, samples=count,
                       heading_samples=hcount, size_std=std, shape_ratio=ratio, shape_ratio_std=ratio_std,
                       turn_rate=turn_rate, max_speed=top)


def learn_priors(gt_paths: Iterable[str | Path], *, interval: int = 10,
                 min_displacement: float = 0.15, box_yaw_every: int = 5) -> ClassPriors:
    """Learn priors from one or more ``ground_truth.json`` files (streamed frame by frame).

    Object ids of different files are kept apart, so the same id in two scenes is not one object. Where a
    ``calibration.json`` lies beside a GT file, every ``box_yaw_every``-th frame of it also measures the
    silhouette yaw per class (:class:`mtmc3d.lift.boxyaw.SilhouetteErrors`, ``box_yaw_error``) and the box
    edges' offsets to the centres (:class:`mtmc3d.lift.edges.EdgeOffsets`, ``edge_offset``).
    """
    from mtmc3d.io.calibration import read_calibration
    from mtmc3d.io.ground_truth import iter_ground_truth
    from mtmc3d.lift.boxyaw import SilhouetteErrors
    from mtmc3d.lift.edges import EdgeOffsets
    from mtmc3d.lift.unseen import UnseenMoves

    rows = [0, 0]  # GT rows, rows no camera sees
    silhouettes = SilhouetteErrors(NUM_CLASSES)
    edges = EdgeOffsets(NUM_CLASSES)
    paths = [Path(p) for p in gt_paths]
    calib = [p.parent / "calibration.json" for p in paths if (p.parent / "calibration.json").is_file()]
    fps = float(np.median([c.fps for c in read_calibration(calib[0]).cameras.values()])) if calib else 30.0
    moves = UnseenMoves(fps=fps)

    def frames() -> Iterable[tuple[int, Boxes3D]]:
        for k, path in enumerate(paths):
            offset = (k + 1) << 40  # separate id spaces per file
            calib = Path(path).parent / "calibration.json"
            cameras = read_calibration(calib).cameras if calib.is_file() and box_yaw_every > 0 else None
            for frame, gt in iter_ground_truth(path):
                b = gt.boxes
                seen = np.concatenate([ids for ids, _ in gt.visible.values()]) if gt.visible else np.zeros(0)
                rows[0] += len(b)
                unseen = ~np.isin(b.track_id, seen)
                rows[1] += int(np.count_nonzero(unseen))
                moves.add(frame, b.track_id + offset, b.centre[:, :2], ~unseen)
                if cameras is not None and frame % box_yaw_every == 0:
                    silhouettes.add(b, gt.visible, cameras)
                    edges.add(b, gt.visible, cameras)
                yield frame, b.with_(track_id=b.track_id + offset)

    pri = learn_priors_from_frames(frames(), interval=interval, min_displacement=min_displacement, fps=fps)
    bye = silhouettes.median()  # NaN for classes without samples (no calibration beside the GT: all)
    move_s = moves.seconds()  # learned: 0 where unseen rows exist but no object moved unseen; NaN = no unseen rows
    if not np.isfinite(move_s) and rows[1]:
        move_s = 0.0
    return replace(pri, unseen_fraction=rows[1] / rows[0] if rows[0] else float("nan"), box_yaw_error=bye,
                   edge_offset=edges.median(), unseen_move_seconds=move_s)
