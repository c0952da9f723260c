"""Ray casting primitives: camera rays, first hits with boxes / capsules, normals, shading, image rectangles.

Rays go through pixel centres: pixel (row, col) is the ray of image point ``(u, v) = (col + 0.5, row + 0.5)``,
parametrised by its camera-frame direction ``((u - cx) / fx, (v - cy) / fy, 1)``, so the ray parameter of a hit
*is* its z-depth along the optical axis (the AIC25 ``distance_to_image_plane``). All functions are vectorised
over the rays of an image rectangle; cost O(pixels) with ~20-40 array operations per primitive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import FloatArray
from mtmc3d.geometry.camera import Camera
from mtmc3d.sim.bodies import BOX, CAP, VCAP, Prim

NEAR = 0.05                               # metres: hits closer than this are ignored
LIGHT = np.array([0.35, 0.25, 1.0]) / np.linalg.norm([0.35, 0.25, 1.0])
AMBIENT, DIFFUSE = 0.45, 0.6
STRIPE = 0.07                              # metres: period / 2 of the stripe texture


@dataclass(frozen=True, eq=False)
class Rays:
    """World-frame ray directions ``dx, dy, dz`` (H, W) of one camera from ``origin`` (3,); unit camera z."""

    origin: FloatArray
    dx: FloatArray
    dy: FloatArray
    dz: FloatArray

    @cached_property
    def f32(self) -> tuple[npt.NDArray[np.float32], ...]:
        """float32 copies of (dx, dy, dz) for the box slabs (half the memory traffic)."""
        return tuple(a.astype(np.float32) for a in (self.dx, self.dy, self.dz))

    def rect32(self, r: tuple[int, int, int, int]) -> tuple[npt.NDArray[np.float32], ...]:
        r0, r1, c0, c1 = r
        return tuple(a[r0:r1, c0:c1] for a in self.f32)

    @classmethod
    def of(cls, cam: Camera) -> Rays:
        u = (np.arange(cam.width) + 0.5 - cam.cx) / cam.fx
        v = (np.arange(cam.height) + 0.5 - cam.cy) / cam.fy
        Rt = cam.R.T  # camera -> world
        d = [Rt[k, 0] * u[None, :] + Rt[k, 1] * v[:, None] + Rt[k, 2] for k in range(3)]
        return cls(cam.centre.astype(np.float64), *(np.ascontiguousarray(x) for x in d))

    def rect(self, r: tuple[int, int, int, int]) -> tuple[FloatArray, FloatArray, FloatArray]:
        r0, r1, c0, c1 = r
        return self.dx[r0:r1, c0:c1], self.dy[r0:r1, c0:c1], self.dz[r0:r1, c0:c1]


# ---------------------------------------------------------------------------------------------- intersections
def intersect(prim: Prim, o: FloatArray, dx: npt.NDArray[np.floating], dy: npt.NDArray[np.floating],
              dz: npt.NDArray[np.floating]) -> npt.NDArray[np.floating]:
    """z-depth t of the first hit of rays ``o + t d`` with a primitive, shaped like ``dx``; inf where the ray
    misses. Boxes are cast in the precision of the rays given (float32 is exact enough for slabs); capsules
    always in float64 (their quadratics cancel)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if prim.kind == BOX:
            return _box(prim.p, o, dx, dy, dz)
        dx, dy, dz = (np.asarray(a, dtype=np.float64) for a in (dx, dy, dz))
        if prim.kind == VCAP:
            return _vcap(prim.p, o, dx, dy, dz)
        return _cap(prim.p, o, dx, dy, dz)


def normals(prim: Prim, px: FloatArray, py: FloatArray, pz: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Outward unit normals (world) of a primitive at surface points ``(px, py, pz)`` (1-D arrays)."""
    p = prim.p
    if prim.kind == CAP:
        pa, ba = np.array(p[0:3]), np.array(p[3:6]) - np.array(p[0:3])
        qx, qy, qz = px - pa[0], py - pa[1], pz - pa[2]
        k = np.clip((qx * ba[0] + qy * ba[1] + qz * ba[2]) / float(ba @ ba), 0.0, 1.0)
        nx, ny, nz = qx - k * ba[0], qy - k * ba[1], qz - k * ba[2]
        nlx, nly, nlz = nx, ny, nz
        c, s = 1.0, 0.0
    elif prim.kind == BOX:
        cx, cy, cz, yaw, hx, hy, hz = p
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly, lz = c * (px - cx) + s * (py - cy), -s * (px - cx) + c * (py - cy), pz - cz
        ax, ay, az = np.abs(lx) / hx, np.abs(ly) / hy, np.abs(lz) / hz
        kx = (ax >= ay) & (ax >= az)
        ky = ~kx & (ay >= az)
        kz = ~kx & ~ky
        nlx, nly, nlz = np.where(kx, np.sign(lx), 0.0), np.where(ky, np.sign(ly), 0.0), np.where(kz, np.sign(lz), 0.0)
    else:
        cx, cy, yaw, a, b, z0, z1, cc = p
        c, s = math.cos(yaw), math.sin(yaw)
        X = (c * (px - cx) + s * (py - cy)) / a
        Y = (-s * (px - cx) + c * (py - cy)) / b
        Z = pz / cc
        nlx, nly, nlz = X / a, Y / b, (Z - np.clip(Z, z0 / cc, z1 / cc)) / cc
    norm = np.maximum(np.sqrt(nlx * nlx + nly * nly + nlz * nlz), 1e-12)
    nlx, nly, nlz = nlx / norm, nly / norm, nlz / norm
    return c * nlx - s * nly, s * nlx + c * nly, nlz


def _box(p: tuple[float, ...], o: FloatArray, dx: npt.NDArray[np.floating], dy: npt.NDArray[np.floating],
         dz: npt.NDArray[np.floating]) -> npt.NDArray[np.floating]:
    cx, cy, cz, yaw, hx, hy, hz = p
    c, s = math.cos(yaw), math.sin(yaw)
    ox, oy, oz = o[0] - cx, o[1] - cy, o[2] - cz
    dt = dx.dtype.type
    lo = (dt(c * ox + s * oy), dt(-s * ox + c * oy), dt(oz))
    ld = (dt(c) * dx + dt(s) * dy, dt(-s) * dx + dt(c) * dy, dz)
    tn = tf = None
    for k, h in enumerate((hx, hy, hz)):
        inv = dt(1.0) / ld[k]
        t0, t1 = (dt(-h) - lo[k]) * inv, (dt(h) - lo[k]) * inv
        a, b = np.minimum(t0, t1), np.maximum(t0, t1)
        tn = a if tn is None else np.maximum(tn, a, out=tn)
        tf = b if tf is None else np.minimum(tf, b, out=tf)
    assert tn is not None and tf is not None
    return np.where((tn <= tf) & (tn > NEAR), tn, dt(np.inf))


def _vcap(p: tuple[float, ...], o: FloatArray, dx: FloatArray, dy: FloatArray, dz: FloatArray) -> FloatArray:
    cx, cy, yaw, a, b, z0, z1, cc = p
    c, s = math.cos(yaw), math.sin(yaw)
    ox, oy = o[0] - cx, o[1] - cy
    X, Y, Z = (c * ox + s * oy) / a, (-s * ox + c * oy) / b, o[2] / cc
    DX, DY, DZ = (c * dx + s * dy) / a, (-s * dx + c * dy) / b, dz / cc
    q0, q1 = z0 / cc, z1 / cc
    A = DX * DX + DY * DY
    B = X * DX + Y * DY
    C = X * X + Y * Y - 1.0
    disc = B * B - A * C
    t_cyl = (-B - np.sqrt(disc)) / A
    zc = Z + t_cyl * DZ
    t = np.where((disc >= 0) & (zc >= q0) & (zc <= q1) & (t_cyl > NEAR), t_cyl, np.inf)
    A2 = A + DZ * DZ
    for zs, below in ((q0, True), (q1, False)):
        OZ = Z - zs
        B2 = B + OZ * DZ
        d2 = B2 * B2 - A2 * (C + OZ * OZ)
        ts = (-B2 - np.sqrt(d2)) / A2
        zh = Z + ts * DZ
        ok = (d2 >= 0) & (ts > NEAR) & ((zh <= zs) if below else (zh >= zs))
        t = np.where(ok & (ts < t), ts, t)
    return t


def _cap(p: tuple[float, ...], o: FloatArray, dx: FloatArray, dy: FloatArray, dz: FloatArray) -> FloatArray:
    pa, pb, r = np.array(p[0:3]), np.array(p[3:6]), p[6]
    ln = np.sqrt(dx * dx + dy * dy + dz * dz)
    rx, ry, rz = dx / ln, dy / ln, dz / ln
    ba, oa = pb - pa, o - pa
    baba, baoa, oaoa = float(ba @ ba), float(ba @ oa), float(oa @ oa)
    bard = ba[0] * rx + ba[1] * ry + ba[2] * rz
    rdoa = oa[0] * rx + oa[1] * ry + oa[2] * rz
    A = baba - bard * bard
    B = baba * rdoa - baoa * bard
    C = baba * oaoa - baoa * baoa - r * r * baba
    h = B * B - A * C
    tb = (-B - np.sqrt(h)) / A
    y = baoa + tb * bard
    body = (h >= 0) & (y > 0) & (y < baba)
    below = y <= 0
    oc_x = np.where(below, oa[0], o[0] - pb[0])
    oc_y = np.where(below, oa[1], o[1] - pb[1])
    oc_z = np.where(below, oa[2], o[2] - pb[2])
    b2 = rx * oc_x + ry * oc_y + rz * oc_z
    h2 = b2 * b2 - (oc_x * oc_x + oc_y * oc_y + oc_z * oc_z - r * r)
    tc = -b2 - np.sqrt(h2)
    tu = np.where(body, tb, np.where((h >= 0) & (h2 > 0), tc, np.inf))
    t = tu / ln  # distance along the unit ray -> z-depth
    return np.where(t > NEAR, t, np.inf)


def shade(colour: FloatArray, nx: FloatArray, ny: FloatArray, nz: FloatArray) -> FloatArray:
    """Lambert shading (fixed light) of base colour(s) (..., 3) with unit normals; returns float RGB."""
    lam = AMBIENT + DIFFUSE * np.clip(nx * LIGHT[0] + ny * LIGHT[1] + nz * LIGHT[2], 0.0, 1.0)
    return colour * lam[..., None]


# ---------------------------------------------------------------------------------------------- rectangles
_EDGES = np.array([(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1])


def project_rect(cam: Camera, corners: FloatArray) -> tuple[int, int, int, int] | None:
    """(row0, row1, col0, col1) half-open image rectangle covering the projection of the box with the given
    (8, 3) world corners (indexed so that corners i, j share an edge when i ^ j has one bit set), None when it
    is off-image or behind the camera. A box crossing the near plane is clipped against it."""
    Xc = cam.to_camera(corners)
    z = Xc[:, 2]
    if np.all(z <= NEAR):
        return None
    pts = Xc[z > NEAR]
    if np.any(z <= NEAR):
        a, b = Xc[_EDGES[:, 0]], Xc[_EDGES[:, 1]]
        cross = (a[:, 2] - NEAR) * (b[:, 2] - NEAR) < 0
        s = (NEAR - a[cross, 2]) / (b[cross, 2] - a[cross, 2])
        pts = np.vstack([pts, a[cross] + s[:, None] * (b[cross] - a[cross])])
    u = cam.fx * pts[:, 0] / pts[:, 2] + cam.cx
    v = cam.fy * pts[:, 1] / pts[:, 2] + cam.cy
    c0, c1 = int(max(0, math.floor(u.min()))), int(min(cam.width, math.ceil(u.max()) + 1))
    r0, r1 = int(max(0, math.floor(v.min()))), int(min(cam.height, math.ceil(v.max()) + 1))
    if c0 >= c1 or r0 >= r1:
        return None
    return (r0, r1, c0, c1)
