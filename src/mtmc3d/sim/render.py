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

Cost: static pass O(H W (1 + #boxes in view)); per frame O(sum of the
primitives' rectangle areas): the frame buffers persist and only the previous frame's agent rectangles are
restored from the static scene (speed: docs/benchmarks/sim.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import FloatArray
from mtmc3d.geometry.camera import Camera
from mtmc3d.sim.bodies import BOX, Prim
from mtmc3d.sim.raycast import NEAR, STRIPE, Rays, intersect, normals, project_rect, shade
from mtmc3d.sim.world import WALL, World

__all__ = ["CameraRenderer", "FrameRender", "Rays", "depth_to_mm", "intersect", "project_rect", "render_static"]

FLOOR_RGB, OUTSIDE_RGB = np.array([150.0, 150.0, 142.0]), np.array([95.0, 98.0, 100.0])
WALL_RGB, SHELF_RGB = np.array([190.0, 186.0, 172.0]), np.array([215.0, 110.0, 30.0])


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


def _shelf_texture(k: int, px: FloatArray, py: FloatArray, pz: FloatArray, level_h: float) -> FloatArray:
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
    visible_xyxy: FloatArray
    amodal_xyxy: FloatArray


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

    def _cast_agent(self, prims: list[Prim], R: tuple[int, int, int, int]) -> tuple[FloatArray, FloatArray]:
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

    def render(self, agents: list[tuple[int, list[Prim], FloatArray]]) -> FrameRender:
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
