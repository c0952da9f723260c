"""Body shapes of the six classes as ray-castable primitives, and the 3D keypoints of legged agents.

Shapes are built in the agent's *heading frame* (forward f along the heading, left s = f rotated +90 deg, z up,
origin at the box centre on the floor) and live inside the ground-truth box; the box dimension along the
heading is ``l`` when the class's ``heading_axis`` is ``'y'`` and ``w`` when it is ``'x'``.

* Person, FourierGR1T2, AgilityDigit: a stick body that does **not** fill its box: elliptic torso capsule, head
  ellipsoid, two leg and two arm capsules swinging with the gait phase (amplitude grows with speed).
* Forklift: chassis, mast, forks, overhead guard on four posts (9 boxes). NovaCarter: body, sensor mast,
  wheel base. Transporter: flat deck on a base. Vehicles and robots fill their box closely.

Primitive kinds (``Prim.kind``) and parameters (world frame, metres):

* ``BOX``: ``(cx, cy, cz, yaw, hx, hy, hz)``: box rotated by yaw about z, half extents along its axes.
* ``VCAP``: ``(cx, cy, yaw, a, b, z0, z1, c)``: vertical elliptic capsule: cross-section ellipse with semi-axes a
  (along the yaw axis) and b, cap centres at heights z0 <= z1, caps are ellipsoids with vertical semi-axis c.
* ``CAP``: ``(ax, ay, az, bx, by, bz, r)``: round capsule of radius r around the segment a-b.

Keypoints: 14 points in the CrowdPose order ``KEYPOINT_NAMES`` (left = the agent's own left): 0 left_shoulder,
1 right_shoulder, 2 left_elbow, 3 right_elbow, 4 left_wrist, 5 right_wrist, 6 left_hip, 7 right_hip, 8 left_knee,
9 right_knee, 10 left_ankle, 11 right_ankle, 12 head (top), 13 neck. Ankles sit on the feet (the bottom ends of
the leg capsules, ``r_leg`` above the floor); knees halfway along the straight legs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import FloatArray

BOX, VCAP, CAP = 0, 1, 2
KEYPOINT_NAMES = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
                  "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "head", "neck")
NUM_KEYPOINTS = len(KEYPOINT_NAMES)
LEFT_ANKLE, RIGHT_ANKLE = 10, 11


@dataclass(frozen=True)
class Prim:
    """One primitive: ``kind`` (BOX / VCAP / CAP), ``p`` parameters (see module docstring), ``colour`` RGB 0-255,
    ``stripes`` horizontal band texture."""

    kind: int
    p: tuple[float, ...]
    colour: tuple[float, float, float]
    stripes: bool = False

    def corners(self) -> FloatArray:
        """(8, 3) world corners of a box enclosing the primitive (for its projected image rectangle)."""
        p = self.p
        if self.kind == CAP:
            a, b, r = np.array(p[0:3]), np.array(p[3:6]), p[6]
            lo, hi = np.minimum(a, b) - r, np.maximum(a, b) + r
            return _aabb_corners(lo, hi)
        if self.kind == BOX:
            c, yaw, h = np.array(p[0:3]), p[3], np.array(p[4:7])
        else:
            c = np.array([p[0], p[1], 0.5 * (p[5] + p[6])])
            yaw, h = p[2], np.array([p[3], p[4], 0.5 * (p[6] - p[5]) + p[7]])
        s = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64) * h
        cy, sn = math.cos(yaw), math.sin(yaw)
        return c + np.column_stack([cy * s[:, 0] - sn * s[:, 1], sn * s[:, 0] + cy * s[:, 1], s[:, 2]])


def _aabb_corners(lo: FloatArray, hi: FloatArray) -> FloatArray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


@dataclass(frozen=True)
class Pose:
    """One agent in one frame: box centre on the floor ``(x, y)``, ``heading`` (rad), ``dims`` = (forward size,
    lateral size, height), gait ``phase`` (rad), ``swing`` in [0, 1] (0 = standing)."""

    x: float
    y: float
    heading: float
    dims: tuple[float, float, float]
    phase: float
    swing: float


def _to_world(pose: Pose, f: float, s: float, z: float) -> tuple[float, float, float]:
    c, n = math.cos(pose.heading), math.sin(pose.heading)
    return (pose.x + f * c - s * n, pose.y + f * n + s * c, z)


def _box(pose: Pose, f0: float, f1: float, s0: float, s1: float, z0: float, z1: float,
         colour: tuple[float, float, float]) -> Prim:
    cx, cy, _ = _to_world(pose, 0.5 * (f0 + f1), 0.5 * (s0 + s1), 0.0)
    return Prim(BOX, (cx, cy, 0.5 * (z0 + z1), pose.heading, 0.5 * (f1 - f0), 0.5 * (s1 - s0), 0.5 * (z1 - z0)),
                colour)


def _skeleton(pose: Pose) -> dict[str, float]:
    F, S, h = pose.dims
    r_leg, r_arm = 0.042 * h, 0.032 * h
    a_t = max(0.06, 0.5 * S - 2 * r_arm - 0.02)
    b_t = max(0.05, min(0.5 * F * 0.65, 0.75 * a_t))
    amp = max(0.0, min(0.5 * F - r_leg - 0.01, 0.22 * h)) * pose.swing
    return {"h": h, "r_leg": r_leg, "r_arm": r_arm, "a_t": a_t, "b_t": b_t, "amp": amp,
            "hip_z": 0.52 * h, "hip_s": 0.55 * a_t, "ankle_z": r_leg + 0.004, "sh_z": 0.80 * h,
            "sh_s": a_t + 0.8 * r_arm, "wr_z": 0.47 * h, "wr_s": a_t + r_arm + 0.01, "r_head": 0.065 * h}


def keypoints_3d(pose: Pose) -> FloatArray:
    """(14, 3) world keypoints of a legged agent (CrowdPose order, see module docstring)."""
    k = _skeleton(pose)
    sw = k["amp"] * math.sin(pose.phase)
    pts = np.zeros((NUM_KEYPOINTS, 3))
    for side, sgn in ((0, 1.0), (1, -1.0)):  # left = +s
        leg_f = sw * sgn
        arm_f = -0.6 * sw * sgn
        sh = _to_world(pose, 0.0, sgn * k["sh_s"], k["sh_z"])
        wr = _to_world(pose, arm_f, sgn * k["wr_s"], k["wr_z"])
        hip = _to_world(pose, 0.0, sgn * k["hip_s"], k["hip_z"])
        ank = _to_world(pose, leg_f, sgn * k["hip_s"], k["ankle_z"])
        pts[0 + side], pts[4 + side], pts[6 + side], pts[10 + side] = sh, wr, hip, ank
        pts[2 + side] = 0.5 * (np.array(sh) + np.array(wr))
        pts[8 + side] = 0.5 * (np.array(hip) + np.array(ank))
    pts[12] = _to_world(pose, 0.0, 0.0, k["h"] - 0.3 * k["r_head"])
    pts[13] = _to_world(pose, 0.0, 0.0, k["h"] - 2.0 * k["r_head"])
    return pts


def _legged(pose: Pose, colours: npt.NDArray[np.uint8], stripes: bool) -> list[Prim]:
    k = _skeleton(pose)
    top, bottom, head = (tuple(float(v) for v in colours[i]) for i in range(3))
    kp = keypoints_3d(pose)
    prims = [
        Prim(VCAP, (pose.x, pose.y, pose.heading, k["b_t"], k["a_t"], 0.56 * k["h"], 0.79 * k["h"], 0.08 * k["h"]),
             top, stripes),  # type: ignore[arg-type]
        Prim(VCAP, (pose.x, pose.y, pose.heading, 0.9 * k["r_head"], 0.85 * k["r_head"], k["h"] - k["r_head"],
                    k["h"] - k["r_head"], k["r_head"]), head),  # type: ignore[arg-type]
    ]
    for side in (0, 1):
        hip, ank = kp[6 + side], kp[10 + side]
        prims.append(Prim(CAP, (*hip, *ank, k["r_leg"]), bottom))  # type: ignore[arg-type]
        sh, wr = kp[0 + side], kp[4 + side]
        prims.append(Prim(CAP, (*sh, *wr, k["r_arm"]), top))  # type: ignore[arg-type]
    return prims


def _forklift(pose: Pose, col: npt.NDArray[np.uint8]) -> list[Prim]:
    F, S, h = pose.dims
    body, dark, grey = (tuple(float(v) for v in col[i]) for i in range(3))
    hf, hs = 0.5 * F, 0.5 * S
    out = [_box(pose, -hf, 0.22 * F, -0.98 * hs, 0.98 * hs, 0.06, 0.42 * h, body),       # chassis
           _box(pose, 0.22 * F, 0.30 * F, -0.76 * hs, 0.76 * hs, 0.03, h, dark),          # mast
           _box(pose, -0.32 * F, 0.20 * F, -hs, hs, 0.80 * h, 0.84 * h, body)]            # overhead guard
    for f0 in (-0.32 * F, 0.15 * F):                                                      # posts
        for s0, s1 in ((0.84 * hs, hs), (-hs, -0.84 * hs)):
            out.append(_box(pose, f0, f0 + 0.05 * F, s0, s1, 0.42 * h, 0.80 * h, grey))
    for s0, s1 in ((0.24 * hs, 0.5 * hs), (-0.5 * hs, -0.24 * hs)):                      # forks
        out.append(_box(pose, 0.30 * F, hf, s0, s1, 0.02, 0.06 * h, grey))
    return out


def _carter(pose: Pose, col: npt.NDArray[np.uint8]) -> list[Prim]:
    F, S, h = pose.dims
    body, accent, dark = (tuple(float(v) for v in col[i]) for i in range(3))
    return [_box(pose, -0.5 * F, 0.5 * F, -0.5 * S, 0.5 * S, 0.07, 0.8 * h, body),
            _box(pose, 0.05 * F, 0.35 * F, -0.25 * S, 0.25 * S, 0.8 * h, h, accent),
            _box(pose, -0.35 * F, 0.35 * F, -0.45 * S, 0.45 * S, 0.0, 0.08, dark)]


def _transporter(pose: Pose, col: npt.NDArray[np.uint8]) -> list[Prim]:
    F, S, h = pose.dims
    body, accent, dark = (tuple(float(v) for v in col[i]) for i in range(3))
    return [_box(pose, -0.5 * F, 0.5 * F, -0.5 * S, 0.5 * S, 0.045, h, body),
            _box(pose, -0.46 * F, 0.46 * F, -0.46 * S, 0.46 * S, 0.0, 0.05, dark),
            _box(pose, 0.42 * F, 0.5 * F, -0.3 * S, 0.3 * S, 0.6 * h, h, accent)]


def body_prims(class_id: int, pose: Pose, colours: npt.NDArray[np.uint8], stripes: bool = False) -> list[Prim]:
    """Primitives of one agent (class id of the AIC25 table) in world coordinates."""
    if class_id in (0, 4, 5):
        return _legged(pose, colours, stripes)
    if class_id == 1:
        return _forklift(pose, colours)
    if class_id == 2:
        return _carter(pose, colours)
    return _transporter(pose, colours)
