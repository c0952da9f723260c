"""Vectorised ray casting of the warehouse: z-depth, instance map and shaded RGB per camera and frame.

Rays go through pixel centres: pixel (row, col) is the ray of image point ``(u, v) = (col + 0.5, row + 0.5)``,
parametrised by its camera-frame direction ``((u - cx) / fx, (v - cy) / fy, 1)``, so the ray parameter of a hit
*is* its z-depth along the optical axis (the AIC25 ``distance_to_image_plane``).

* Static scene (floor plane, walls, shelves): cast once per camera over the whole image.
* Per frame: each agent's primitives (:mod:`mtmc3d.sim.bodies`) are cast only over the pixels of their projected
  bounding rectangle, into a per-agent buffer (its *amodal* silhouette), which is then z-tested against the
  frame buffer (static scene + agents drawn so far). No per-pixel Python loops.

Outputs per frame (:class:`FrameRender`): depth float32 metres (inf = no surface), instance map uint16 (object
id + 1, 0 = background), RGB uint8 with Lambert shading (fixed light) and per-identity colours / stripes, and per
agent visible / amodal pixel counts and boxes (``[x1, y1, x2, y2]`` pixel edges: x2 = last column + 1).

Cost: static pass O(H W (1 + #boxes in view)); per frame O(sum of primitive rectangle areas) plus two
full-frame buffer copies. Measured (1920x1080, 20 agents): see docs/benchmarks/sim.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from mtmc3d.geometry.camera import Camera
from mtmc3d.sim.bodies import BOX, CAP, VCAP, Prim
from mtmc3d.sim.world import WALL, World

F64 = npt.NDArray[np.float64]

NEAR = 0.05                               # metres: hits closer than this are ignored
LIGHT = np.array([0.35, 0.25, 1.0]) / np.linalg.norm([0.35, 0.25, 1.0])
AMBIENT, DIFFUSE = 0.45, 0.6
STRIPE = 0.07                              # metres: period / 2 of the stripe texture
FLOOR_RGB, OUTSIDE_RGB = np.array([150.0, 150.0, 142.0]), np.array([95.0, 98.0, 100.0])
WALL_RGB, SHELF_RGB = np.array([190.0, 186.0, 172.0]), np.array([215.0, 110.0, 30.0])


@dataclass(frozen=True, eq=False)
class Rays:
    """World-frame ray directions ``dx, dy, dz`` (H, W) of one camera from ``origin`` (3,); unit camera z."""

    origin: F64
    dx: F64
    dy: F64
    dz: F64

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

    def rect(self, r: tuple[int, int, int, int]) -> tuple[F64, F64, F64]:
        r0, r1, c0, c1 = r
        return self.dx[r0:r1, c0:c1], self.dy[r0:r1, c0:c1], self.dz[r0:r1, c0:c1]


# ---------------------------------------------------------------------------------------------- intersections
def intersect(prim: Prim, o: F64, dx: npt.NDArray[np.floating], dy: npt.NDArray[np.floating],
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


def normals(prim: Prim, px: F64, py: F64, pz: F64) -> tuple[F64, F64, F64]:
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


def _box(p: tuple[float, ...], o: F64, dx: npt.NDArray[np.floating], dy: npt.NDArray[np.floating],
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


def _vcap(p: tuple[float, ...], o: F64, dx: F64, dy: F64, dz: F64) -> F64:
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


def _cap(p: tuple[float, ...], o: F64, dx: F64, dy: F64, dz: F64) -> F64:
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


def shade(colour: F64, nx: F64, ny: F64, nz: F64) -> F64:
    """Lambert shading (fixed light) of base colour(s) (..., 3) with unit normals; returns float RGB."""
    lam = AMBIENT + DIFFUSE * np.clip(nx * LIGHT[0] + ny * LIGHT[1] + nz * LIGHT[2], 0.0, 1.0)
    return colour * lam[..., None]


# ---------------------------------------------------------------------------------------------- rectangles
_EDGES = np.array([(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1])


def project_rect(cam: Camera, corners: F64) -> tuple[int, int, int, int] | None:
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


# ---------------------------------------------------------------------------------------------- static scene
def render_static(cam: Camera, rays: Rays, world: World) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    """Depth (H, W) float32 metres (inf = none) and RGB (H, W, 3) uint8 of floor, walls and shelves."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return _render_static(cam, rays, world)


def _render_static(cam: Camera, rays: Rays, world: World) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    o = rays.origin
    tf = -o[2] / rays.dz
    depth = np.where((rays.dz < 0) & (tf > NEAR), tf, np.inf)
    fx, fy = o[0] + depth * rays.dx, o[1] + depth * rays.dy
    inside = (fx >= 0) & (fx <= world.room[0]) & (fy >= 0) & (fy <= world.room[1])
    tile = ((np.floor(fx) * 7 + np.floor(fy) * 13) % 5)[..., None] * 3.0
    rgb = np.where(inside[..., None], FLOOR_RGB, OUTSIDE_RGB) + np.where(np.isfinite(depth), 1.0, 0.0)[..., None] * tile
    line = (np.abs(fx - np.round(fx / 2) * 2) < 0.03) | (np.abs(fy - np.round(fy / 2) * 2) < 0.03)
    rgb = np.where((line & inside)[..., None], rgb * 0.8, rgb)
    rgb = shade(rgb, np.zeros_like(fx), np.zeros_like(fx), np.ones_like(fx))
    rgb[~np.isfinite(depth)] = (20.0, 20.0, 25.0)
    for k in range(world.num_boxes):
        c, h = world.boxes_centre[k], world.boxes_half[k]
        prim = Prim(BOX, (*c, 0.0, *h), (0.0, 0.0, 0.0))
        r = project_rect(cam, prim.corners())
        if r is None:
            continue
        r0, r1, c0, c1 = r
        rdx, rdy, rdz = rays.rect(r)
        t = intersect(prim, o, rdx, rdy, rdz)
        sub_d, sub_c = depth[r0:r1, c0:c1], rgb[r0:r1, c0:c1]
        win = t < sub_d
        if not win.any():
            continue
        tw = t[win]
        px, py, pz = o[0] + tw * rdx[win], o[1] + tw * rdy[win], o[2] + tw * rdz[win]
        if world.boxes_kind[k] == WALL:
            base = np.where((pz < 1.0)[:, None], WALL_RGB * 0.7, WALL_RGB)
        else:
            base = _shelf_texture(k, px, py, pz, world.shelf_level)
        sub_d[win] = tw
        sub_c[win] = shade(base, *normals(prim, px, py, pz))
    return depth.astype(np.float32), np.clip(rgb, 0, 255).astype(np.uint8)


def _shelf_texture(k: int, px: F64, py: F64, pz: F64, level_h: float) -> F64:
    """Orange beams every shelf level, cardboard boxes of varying shades between them."""
    level = np.floor(pz / level_h)
    cell = np.floor((px + py) / 0.8)
    hsh = (level * 31 + cell * 17 + k * 7) % 9
    card = np.stack([150 + 8 * hsh, 110 + 5 * hsh, 70 + 3 * hsh], axis=-1)
    beam = (pz - level * level_h) < 0.08
    return np.where(beam[..., None], SHELF_RGB, card)


# ---------------------------------------------------------------------------------------------- frames
@dataclass(frozen=True, eq=False)
class FrameRender:
    """One camera frame. ``depth`` (H, W) float32 metres (inf = none); ``depth_mm`` (H, W) uint16 millimetres
    (0 = none or beyond max_depth); ``instance`` (H, W) uint16 object id + 1; ``rgb`` (H, W, 3) uint8. The image
    arrays are the renderer's buffers: valid until its next :meth:`CameraRenderer.render` call (copy to keep).
    Per rendered agent (M rows, object ids ``ids``): ``visible_px`` / ``amodal_px`` pixel counts (amodal = the
    agent alone, ignoring occluders), ``visible_xyxy`` / ``amodal_xyxy`` (M, 4) pixel-edge boxes (NaN when no
    visible pixel)."""

    depth: npt.NDArray[np.float32]
    depth_mm: npt.NDArray[np.uint16]
    instance: npt.NDArray[np.uint16]
    rgb: npt.NDArray[np.uint8]
    ids: npt.NDArray[np.int64]
    visible_px: npt.NDArray[np.int64]
    amodal_px: npt.NDArray[np.int64]
    visible_xyxy: F64
    amodal_xyxy: F64


def _bbox(mask: npt.NDArray[np.bool_], r0: int, c0: int) -> tuple[float, float, float, float]:
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        return (np.nan, np.nan, np.nan, np.nan)
    return (float(c0 + cols[0]), float(r0 + rows[0]), float(c0 + cols[-1] + 1), float(r0 + rows[-1] + 1))


class CameraRenderer:
    """Renders frames of one camera: static scene cast once, agents cast per frame inside their rectangles.

    The frame buffers persist between calls; only the rectangles drawn in the previous frame are restored
    from the static scene, so a frame costs O(agent pixels), not O(H W).
    """

    def __init__(self, cam: Camera, world: World, max_depth: float = 65.0,
                 gain: tuple[float, float, float] = (1.0, 1.0, 1.0)):
        self.cam = cam
        self.max_depth = max_depth
        self.gain = np.asarray(gain, dtype=np.float64)  # per-channel colour response of this camera
        self.rays = Rays.of(cam)
        self.static_depth, rgb = render_static(cam, self.rays, world)
        self.static_rgb = rgb if np.all(self.gain == 1.0) else np.clip(rgb * self.gain, 0, 255).astype(np.uint8)
        self.static_mm = depth_to_mm(self.static_depth, max_depth)
        self._depth = self.static_depth.copy()
        self._mm = self.static_mm.copy()
        self._rgb = self.static_rgb.copy()
        self._inst = np.zeros(self._depth.shape, dtype=np.uint16)
        self._dirty: list[tuple[int, int, int, int]] = []

    def _restore(self) -> None:
        for r0, r1, c0, c1 in self._dirty:
            self._depth[r0:r1, c0:c1] = self.static_depth[r0:r1, c0:c1]
            self._mm[r0:r1, c0:c1] = self.static_mm[r0:r1, c0:c1]
            self._rgb[r0:r1, c0:c1] = self.static_rgb[r0:r1, c0:c1]
            self._inst[r0:r1, c0:c1] = 0
        self._dirty = []

    def _cast_agent(self, prims: list[Prim], R: tuple[int, int, int, int]) -> tuple[F64, F64]:
        """Per-agent z-buffer over rectangle R: (t (h, w) inf = miss, colour (h, w, 3))."""
        cam, rays, o = self.cam, self.rays, self.rays.origin
        r0, r1, c0, c1 = R
        lt = np.full((r1 - r0, c1 - c0), np.inf)
        lc = np.zeros((r1 - r0, c1 - c0, 3))
        for prim in prims:
            pr = project_rect(cam, prim.corners())
            if pr is None:
                continue
            p0, p1 = max(pr[0], r0), min(pr[1], r1)
            q0, q1 = max(pr[2], c0), min(pr[3], c1)
            if p0 >= p1 or q0 >= q1:
                continue
            pr = (p0, p1, q0, q1)
            t = intersect(prim, o, *(rays.rect32(pr) if prim.kind == BOX else rays.rect(pr)))
            sub_t = lt[p0 - r0:p1 - r0, q0 - c0:q1 - c0]
            win = t < sub_t
            if not win.any():
                continue
            tw = t[win].astype(np.float64)
            rdx, rdy, rdz = rays.rect(pr)
            px, py, pz = o[0] + tw * rdx[win], o[1] + tw * rdy[win], o[2] + tw * rdz[win]
            base = np.broadcast_to(np.array(prim.colour, dtype=np.float64), (len(tw), 3))
            if prim.stripes:
                base = np.where((np.floor(pz / STRIPE) % 2 == 1)[:, None], base * 0.6, base)
            sub_t[win] = tw
            lc[p0 - r0:p1 - r0, q0 - c0:q1 - c0][win] = shade(base, *normals(prim, px, py, pz)) * self.gain
        return lt, lc

    def render(self, agents: list[tuple[int, list[Prim], F64]]) -> FrameRender:
        """``agents``: (object id, primitives, (8, 3) corners of its ground-truth box) per present agent."""
        self._restore()
        depth, mm, rgb, inst = self._depth, self._mm, self._rgb, self._inst
        drawn: list[tuple[int, tuple[int, int, int, int]]] = []
        amodal_px, amodal_box = [], []
        for oid, prims, corners in agents:
            R = project_rect(self.cam, corners)
            if R is None:
                continue
            lt, lc = self._cast_agent(prims, R)
            mine = np.isfinite(lt)
            n_am = int(mine.sum())
            if n_am == 0:
                continue
            r0, r1, c0, c1 = R
            self._dirty.append(R)
            gd = depth[r0:r1, c0:c1]
            win = lt < gd
            tw = lt[win]
            gd[win] = tw
            mm[r0:r1, c0:c1][win] = depth_to_mm(tw, self.max_depth)
            inst[r0:r1, c0:c1][win] = oid + 1
            rgb[r0:r1, c0:c1][win] = np.clip(lc[win], 0, 255).astype(np.uint8)
            drawn.append((oid, R))
            amodal_px.append(n_am)
            amodal_box.append(_bbox(mine, r0, c0))
        vis_px, vis_box = [], []
        for oid, (r0, r1, c0, c1) in drawn:
            m = inst[r0:r1, c0:c1] == oid + 1
            vis_px.append(int(m.sum()))
            vis_box.append(_bbox(m, r0, c0))
        m = len(drawn)
        return FrameRender(depth=depth, depth_mm=mm, instance=inst, rgb=rgb,
                           ids=np.array([d[0] for d in drawn], dtype=np.int64),
                           visible_px=np.array(vis_px, dtype=np.int64), amodal_px=np.array(amodal_px, dtype=np.int64),
                           visible_xyxy=np.array(vis_box, dtype=np.float64).reshape(m, 4),
                           amodal_xyxy=np.array(amodal_box, dtype=np.float64).reshape(m, 4))


def depth_to_mm(depth: npt.NDArray[np.float32], max_depth: float) -> npt.NDArray[np.uint16]:
    """float metres (inf = none) -> uint16 millimetres, rounded; 0 beyond ``max_depth`` or where no surface."""
    d = np.asarray(depth, dtype=np.float32)
    with np.errstate(invalid="ignore", over="ignore"):
        mm = np.rint(d * np.float32(1000.0))
        ok = np.isfinite(mm) & (d <= max_depth) & (mm >= 1)
        return np.where(ok, mm, 0).astype(np.uint16)
