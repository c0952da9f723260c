"""The static warehouse: floor, outer walls with doors, shelving blocks, navigation grid and camera rig.

World frame: metres, z up, floor at z = 0, the room spans ``[0, room_x] x [0, room_y]``. Walls are boxes just
outside the room with gaps for the doors; the floor plane continues outside (agents enter from there).
Static geometry is a struct of arrays of axis-aligned boxes (``centre (N, 3)``, ``half (N, 3)``, ``kind (N,)``:
0 wall, 1 shelf) so the renderer can ray-cast it in one vectorised pass per box.

Cameras are mounted 3-10 m high (``camera_height_min..max``) along the walls and on poles in the aisles,
pitched down towards targets scattered around the room centre so that views overlap; K is a pinhole with the
principal point at the image centre and the focal length of the drawn horizontal field of view.
Map (map.png): top-down drawing with ``px = (x + tx) * s``, ``py = H_map - (y + ty) * s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from mtmc3d.core.types import BoolArray, FloatArray
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.calibration import MapInfo
from mtmc3d.sim.config import SimConfig

WALL, SHELF = 0, 1
OUTSIDE_MARGIN = 3.0  # metres of floor modelled outside the walls (navigation only)
MAP_SCALE = 20.0  # map.png pixels per metre
MIN_PITCH_DEG = 15.0  # cameras look down at least this much


def camera_id(i: int) -> str:
    """AIC25 camera ids: ``Camera``, ``Camera_01``, ``Camera_02``, ..."""
    return "Camera" if i == 0 else f"Camera_{i:02d}"


@dataclass(frozen=True, eq=False)
class World:
    """Static scene. ``boxes_*`` are axis-aligned static boxes; ``doors`` (D, 2) door centres on the walls,
    ``door_out`` (D, 2) points outside each door, ``door_in`` (D, 2) points inside each door."""

    room: tuple[float, float]
    wall_height: float
    shelf_level: float
    boxes_centre: FloatArray
    boxes_half: FloatArray
    boxes_kind: npt.NDArray[np.int64]
    doors: FloatArray
    door_out: FloatArray
    door_in: FloatArray
    nav_origin: tuple[float, float]
    nav_res: float
    obstacle_dist: FloatArray  # (GX, GY) distance (m) from each nav cell centre to the nearest obstacle cell

    @property
    def num_boxes(self) -> int:
        return int(self.boxes_centre.shape[0])

    # ------------------------------------------------------------------------------------------ navigation
    def cell_of(self, xy: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """(N, 2) world xy -> (N, 2) integer nav-grid indices (clipped to the grid)."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ij = np.floor((p - np.asarray(self.nav_origin)) / self.nav_res).astype(np.int64)
        return np.clip(ij, 0, np.array(self.obstacle_dist.shape) - 1)

    def cell_centre(self, ij: npt.ArrayLike) -> FloatArray:
        ij = np.asarray(ij, dtype=np.float64).reshape(-1, 2)
        return np.asarray(self.nav_origin) + (ij + 0.5) * self.nav_res

    def clearance(self, xy: npt.ArrayLike) -> FloatArray:
        """(N,) distance (m) from points to the nearest obstacle, at nav-grid resolution."""
        ij = self.cell_of(xy)
        return self.obstacle_dist[ij[:, 0], ij[:, 1]]

    def inside_room(self, xy: npt.ArrayLike, margin: float = 0.0) -> BoolArray:
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return ((p[:, 0] >= margin) & (p[:, 0] <= self.room[0] - margin)
                & (p[:, 1] >= margin) & (p[:, 1] <= self.room[1] - margin))

    def map_info(self) -> MapInfo:
        return MapInfo(scale=MAP_SCALE, tx=OUTSIDE_MARGIN, ty=OUTSIDE_MARGIN)

    def map_size(self) -> tuple[int, int]:
        """(width, height) of map.png in pixels."""
        return (int(round((self.room[0] + 2 * OUTSIDE_MARGIN) * MAP_SCALE)),
                int(round((self.room[1] + 2 * OUTSIDE_MARGIN) * MAP_SCALE)))


# ---------------------------------------------------------------------------------------------- building
def _walls(cfg: SimConfig, rng: np.random.Generator) -> tuple[list[tuple[float, ...]], FloatArray, FloatArray]:
    """Wall boxes (x0, y0, x1, y1) with door gaps; returns (boxes, door centres (D, 2), outward normals)."""
    X, Y, th = cfg.room_x, cfg.room_y, cfg.wall_thickness
    sides = [((0.0, 0.0), (X, 0.0), (0.0, -1.0)), ((X, 0.0), (X, Y), (1.0, 0.0)),
             ((X, Y), (0.0, Y), (0.0, 1.0)), ((0.0, Y), (0.0, 0.0), (-1.0, 0.0))]
    doors_on: dict[int, list[float]] = {s: [] for s in range(4)}
    side_order = rng.permutation(4)
    for k in range(cfg.num_doors):
        s = int(side_order[k % 4])
        length = X if s % 2 == 0 else Y
        lo, hi = cfg.door_width, length - cfg.door_width
        for _ in range(20):
            pos = float(rng.uniform(lo, hi))
            if all(abs(pos - q) > 1.5 * cfg.door_width for q in doors_on[s]):
                doors_on[s].append(pos)
                break
    boxes: list[tuple[float, ...]] = []
    centres, normals = [], []
    for s, (a, b, n) in enumerate(sides):
        length = X if s % 2 == 0 else Y
        d = (np.array(b) - np.array(a)) / length
        cuts = sorted(doors_on[s])
        segs, start = [], -th
        for pos in cuts:
            segs.append((start, pos - cfg.door_width / 2))
            start = pos + cfg.door_width / 2
            centres.append(np.array(a) + d * pos)
            normals.append(np.array(n))
        segs.append((start, length + th))
        for s0, s1 in segs:
            p0 = np.array(a) + d * s0
            p1 = np.array(a) + d * s1 + np.array(n) * th
            boxes.append((min(p0[0], p1[0]), min(p0[1], p1[1]), max(p0[0], p1[0]), max(p0[1], p1[1])))
    return boxes, np.array(centres).reshape(-1, 2), np.array(normals).reshape(-1, 2)


def _shelves(cfg: SimConfig, rng: np.random.Generator) -> list[tuple[float, float, float, float, float]]:
    """Shelving blocks (x0, y0, x1, y1, height): rows along x separated by aisles, split by cross aisles."""
    m = cfg.wall_clearance
    out = []
    y = m
    while y + cfg.shelf_depth <= cfg.room_y - m:
        x = m
        while x + 1.0 <= cfg.room_x - m:
            x1 = min(x + cfg.shelf_length, cfg.room_x - m)
            if rng.random() >= cfg.shelf_drop_fraction:
                h = float(rng.uniform(cfg.shelf_height_min, cfg.shelf_height_max))
                out.append((x, y, x1, y + cfg.shelf_depth, h))
            x = x1 + cfg.cross_aisle_width
        y += cfg.shelf_depth + cfg.aisle_width
    return out


def build_world(cfg: SimConfig, rng: np.random.Generator) -> World:
    """Lay out walls, doors and shelves and compute the navigation grid's obstacle distance map."""
    walls, doors, normals = _walls(cfg, rng)
    shelves = _shelves(cfg, rng)
    c, h, k = [], [], []
    for x0, y0, x1, y1 in walls:
        c.append(((x0 + x1) / 2, (y0 + y1) / 2, cfg.wall_height / 2))
        h.append(((x1 - x0) / 2, (y1 - y0) / 2, cfg.wall_height / 2))
        k.append(WALL)
    for x0, y0, x1, y1, hh in shelves:
        c.append(((x0 + x1) / 2, (y0 + y1) / 2, hh / 2))
        h.append(((x1 - x0) / 2, (y1 - y0) / 2, hh / 2))
        k.append(SHELF)
    centre = np.array(c, dtype=np.float64).reshape(-1, 3)
    half = np.array(h, dtype=np.float64).reshape(-1, 3)
    res = cfg.nav_resolution
    origin = (-OUTSIDE_MARGIN, -OUTSIDE_MARGIN)
    gx = int(np.ceil((cfg.room_x + 2 * OUTSIDE_MARGIN) / res))
    gy = int(np.ceil((cfg.room_y + 2 * OUTSIDE_MARGIN) / res))
    xs = origin[0] + (np.arange(gx) + 0.5) * res
    ys = origin[1] + (np.arange(gy) + 0.5) * res
    occ = np.zeros((gx, gy), dtype=bool)
    for cc, hh in zip(centre, half, strict=True):
        ix = (xs >= cc[0] - hh[0] - res / 2) & (xs <= cc[0] + hh[0] + res / 2)
        iy = (ys >= cc[1] - hh[1] - res / 2) & (ys <= cc[1] + hh[1] + res / 2)
        occ[np.ix_(ix, iy)] = True
    # the border of the modelled outside strip is an obstacle too (agents may not walk away)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    dist = ndimage.distance_transform_edt(~occ) * res
    door_out = doors + normals * (OUTSIDE_MARGIN * 0.6)
    door_in = doors - normals * 1.0
    return World(room=(cfg.room_x, cfg.room_y), wall_height=cfg.wall_height,
                 shelf_level=cfg.shelf_level_height, boxes_centre=centre,
                 boxes_half=half, boxes_kind=np.array(k, dtype=np.int64), doors=doors, door_out=door_out,
                 door_in=door_in, nav_origin=origin, nav_res=res, obstacle_dist=dist)


# ---------------------------------------------------------------------------------------------- cameras
def place_cameras(cfg: SimConfig, world: World, rng: np.random.Generator) -> list[Camera]:
    """Camera rig: wall-mounted cameras spread evenly around the perimeter plus pole cameras in free aisles.

    Every camera looks at a target drawn near the room centre (``target_spread``), so views overlap.
    """
    X, Y = world.room
    n = cfg.num_cameras
    n_inner = int(round(cfg.inner_camera_fraction * n)) if n > 2 else 0
    n_wall = n - n_inner
    perimeter = 2 * (X + Y)
    offset = rng.uniform(0, perimeter)
    positions = []
    for i in range(n_wall):
        s = (offset + perimeter * (i + rng.uniform(-0.15, 0.15)) / max(n_wall, 1)) % perimeter
        inset = 0.4
        if s < X:
            p = (s, inset)
        elif s < X + Y:
            p = (X - inset, s - X)
        elif s < 2 * X + Y:
            p = (X - (s - X - Y), Y - inset)
        else:
            p = (inset, Y - (s - 2 * X - Y))
        positions.append((np.clip(p[0], inset, X - inset), np.clip(p[1], inset, Y - inset)))
    free = np.argwhere(world.obstacle_dist >= 1.0)
    free_xy = world.cell_centre(free)
    free_xy = free_xy[world.inside_room(free_xy, margin=2.0)]
    for _ in range(n_inner):
        positions.append(tuple(free_xy[rng.integers(len(free_xy))]))
    cams = []
    for i, (px, py) in enumerate(positions):
        z = rng.uniform(cfg.camera_height_min, cfg.camera_height_max)
        target = np.array([X / 2 + rng.uniform(-1, 1) * cfg.target_spread * X,
                           Y / 2 + rng.uniform(-1, 1) * cfg.target_spread * Y, 0.0])
        pos = np.array([px, py, z])
        # keep the optical axis pitched down by at least MIN_PITCH_DEG (pull far targets closer)
        vec = target[:2] - pos[:2]
        horiz = float(np.linalg.norm(vec))
        max_horiz = z / np.tan(np.deg2rad(MIN_PITCH_DEG))
        if horiz > max_horiz:
            target[:2] = pos[:2] + vec * (max_horiz / horiz)
        elif horiz < 0.5:  # nearly straight down: tilt towards the room centre
            target[:2] = pos[:2] + 0.5 * (np.array([X / 2, Y / 2]) - pos[:2] + 1e-3)
        hfov = rng.uniform(cfg.hfov_min_deg, cfg.hfov_max_deg)
        cam = Camera.look_at(camera_id(i), pos, target, width=cfg.width, height=cfg.height, hfov_deg=float(hfov),
                             fps=cfg.fps)
        roll = np.deg2rad(cfg.roll_jitter_deg) * float(np.clip(rng.standard_normal(), -3, 3))
        c, s = np.cos(roll), np.sin(roll)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ cam.R  # roll about the optical axis
        K = cam.K.copy()
        K[0, 2] += cfg.principal_jitter * cfg.width * float(np.clip(rng.standard_normal(), -3, 3))
        K[1, 2] += cfg.principal_jitter * cfg.height * float(np.clip(rng.standard_normal(), -3, 3))
        cams.append(Camera(id=cam.id, K=K, R=R, t=R @ -pos, width=cfg.width, height=cfg.height, fps=cfg.fps))
    return cams


def draw_map(world: World) -> npt.NDArray[np.uint8]:
    """Top-down RGB map (H, W, 3): floor light grey, outside white, walls black, shelves brown."""
    w, h = world.map_size()
    mi = world.map_info()
    img = np.full((h, w, 3), 255, dtype=np.uint8)
    room = mi.world_to_map(np.array([[0.0, 0.0], world.room]), h)
    img[int(room[1, 1]):int(room[0, 1]), int(room[0, 0]):int(room[1, 0])] = (225, 225, 220)
    for c, hh, k in zip(world.boxes_centre, world.boxes_half, world.boxes_kind, strict=True):
        q = mi.world_to_map(np.array([c[:2] - hh[:2], c[:2] + hh[:2]]), h)
        x0, x1 = int(np.floor(q[0, 0])), int(np.ceil(q[1, 0]))
        y0, y1 = int(np.floor(q[1, 1])), int(np.ceil(q[0, 1]))
        img[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)] = (30, 30, 30) if k == WALL else (150, 100, 60)
    return img
