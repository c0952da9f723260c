"""Agents: identities (class, size, appearance, look-alike group) and their motion over the whole sequence.

Motion model (per frame, dt = 1 / fps, all agents stepped together):

* paths: 8-connected shortest paths on the navigation grid (cells whose clearance to shelves / walls exceeds the
  class's navigation radius), pruned to line-of-sight waypoints, so paths avoid shelves and walls;
* following: steer towards the next waypoint within a lookahead, heading turns at most ``yaw_rate`` (forklifts
  turn only while moving), speed ``speed`` per class x identity jitter, slowed in sharp turns and near the goal,
  accelerations bounded by ``accel``;
* idling: on reaching a goal an agent idles with probability ``idle_prob`` for U(idle_min_s, idle_max_s);
  persons look around while idling;
* interactions: an agent slows down and sidesteps when another is ahead within ``personal_space`` (people pass
  each other closely in aisles), moves that would overlap another body or a shelf are not taken, an agent
  stuck for 3 s chooses a new goal;
* entering / leaving: ``late_enter_fraction`` of the identities appear outside a door mid-sequence and walk in,
  ``early_leave_fraction`` walk out through a door and disappear for good (ids are never reused).

Heading vs. box yaw (AIC25 box convention: w along local X, l along local Y, yaw rotates local X from world X):
``heading_axis[c] == 'x'`` gives yaw = heading, ``'y'`` gives yaw = heading - pi/2 (wrapped to (-pi, pi]).
Defaults: Person, Forklift, FourierGR1T2, AgilityDigit face along local Y (w is their width); NovaCarter and
Transporter drive along local X (w is their length).

Cost: O(T N^2) for the pairwise interaction terms plus one Dijkstra per leg (grid of ~10^4 cells, ~5 ms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from mtmc3d.sim.config import SimConfig
from mtmc3d.sim.world import World
from mtmc3d.types import CLASSES

FloatArray = npt.NDArray[np.float64]

INACTIVE, MOVING, IDLE, GONE = 0, 1, 2, 3
LOOKAHEAD = 0.8          # metres: switch to the next waypoint when this close
ARRIVE_TOL = 0.35        # metres: a goal is reached
STUCK_SECONDS = 3.0      # replan after being blocked this long
NAV_MARGIN = 0.15        # extra clearance (m) kept from shelves / walls beyond the body
UNIFORMS = ((255, 120, 20), (30, 40, 90), (40, 90, 200), (40, 80, 170), (90, 110, 60), (70, 80, 50))
CLASS_COLOURS = {1: ((235, 180, 20), (40, 40, 40), (90, 90, 90)), 2: ((45, 45, 50), (110, 190, 60), (20, 20, 20)),
                 3: ((70, 70, 75), (240, 140, 30), (30, 30, 30)), 4: ((225, 225, 230), (40, 40, 45), (60, 60, 70)),
                 5: ((70, 70, 80), (20, 20, 25), (200, 120, 40))}
SKIN = ((224, 172, 140), (198, 134, 96), (141, 85, 56), (90, 60, 40), (240, 200, 170))


@dataclass(frozen=True, eq=False)
class Agents:
    """Identities, N rows. ``size`` (N, 3) = (w, l, h) metres; ``colours`` (N, 3, 3) uint8 RGB (primary =
    top / body, secondary = bottom / details, tertiary = head / accent); ``pattern`` (N,) 0 plain, 1 stripes;
    ``group`` (N,) look-alike group (-1 = none; persons in one uniform, or robots of one model share it);
    ``radius`` (N,) body radius for collisions; ``nav_radius`` (N,) clearance kept from obstacles."""

    class_id: npt.NDArray[np.int64]
    size: FloatArray
    speed: FloatArray
    colours: npt.NDArray[np.uint8]
    pattern: npt.NDArray[np.int64]
    group: npt.NDArray[np.int64]
    radius: FloatArray
    nav_radius: FloatArray

    def __len__(self) -> int:
        return int(self.class_id.shape[0])


@dataclass(frozen=True, eq=False)
class Trajectories:
    """Motion of all agents: ``xy`` (T, N, 2) floor position of the box centre, ``heading`` (T, N) direction of
    travel / facing (radians from world x), ``active`` (T, N) present in the scene, ``speed`` (T, N) m/s,
    ``phase`` (T, N) gait phase (radians)."""

    xy: FloatArray
    heading: FloatArray
    active: npt.NDArray[np.bool_]
    speed: FloatArray
    phase: FloatArray

    def yaw(self, agents: Agents, heading_axis: tuple[str, ...]) -> FloatArray:
        """(T, N) AIC25 box yaw from heading (see module docstring)."""
        off = np.array([0.0 if heading_axis[c] == "x" else -np.pi / 2 for c in agents.class_id.tolist()])
        return wrap(self.heading + off[None, :])


def wrap(a: npt.ArrayLike) -> FloatArray:
    """Angles wrapped to (-pi, pi]."""
    a = np.asarray(a, dtype=np.float64)
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


# ---------------------------------------------------------------------------------------------- identities
def make_agents(cfg: SimConfig, rng: np.random.Generator) -> Agents:
    counts = cfg.counts()
    cls = np.concatenate([np.full(n, c, dtype=np.int64) for c, n in enumerate(counts)]) if sum(counts) else \
        np.zeros(0, dtype=np.int64)
    cls = cls[rng.permutation(len(cls))]
    n = len(cls)
    base = np.array([CLASSES[c].size for c in cls.tolist()]).reshape(n, 3)
    jit = np.array([cfg.size_jitter[c] for c in cls.tolist()]).reshape(n, 1)
    # persons: height varies most, width / length follow partly
    scale_h = 1.0 + jit[:, 0] * np.clip(rng.standard_normal(n), -2.5, 2.5)
    scale_wl = 1.0 + 0.7 * jit * np.clip(rng.standard_normal((n, 2)), -2.5, 2.5)
    size = base * np.column_stack([scale_wl * ((scale_h[:, None] - 1) * 0.5 + 1), scale_h])
    speed = np.array([cfg.speed[c] for c in cls.tolist()]) * (1 + cfg.speed_jitter * np.clip(
        rng.standard_normal(n), -2, 2))
    speed = np.maximum(speed, 0.2 * np.array([cfg.speed[c] for c in cls.tolist()]))
    colours = np.zeros((n, 3, 3), dtype=np.uint8)
    pattern = np.zeros(n, dtype=np.int64)
    group = np.full(n, -1, dtype=np.int64)
    for i, c in enumerate(cls.tolist()):
        if c == 0:
            if rng.random() < cfg.lookalike_fraction:
                u = int(rng.integers(cfg.num_uniforms))
                top, bottom = UNIFORMS[(2 * u) % len(UNIFORMS)], UNIFORMS[(2 * u + 1) % len(UNIFORMS)]
                var = rng.integers(-6, 7, size=(2, 3))
                colours[i, 0] = np.clip(np.array(top) + var[0], 0, 255)
                colours[i, 1] = np.clip(np.array(bottom) + var[1], 0, 255)
                group[i] = u
            else:
                colours[i, 0] = _random_colour(rng)
                colours[i, 1] = _random_colour(rng, dark=True)
                pattern[i] = int(rng.random() < 0.25)
            colours[i, 2] = SKIN[int(rng.integers(len(SKIN)))]
        else:
            colours[i] = np.clip(np.array(CLASS_COLOURS[c]) + rng.integers(-4, 5, size=(3, 3)), 0, 255)
            group[i] = 100 + c
    w, l_ = size[:, 0], size[:, 1]
    ped = np.array([CLASSES[c].pedestrian for c in cls.tolist()], dtype=bool).reshape(n)
    radius = np.where(ped, 0.5 * np.maximum(w, l_) * 0.85, 0.5 * np.hypot(w, l_) * 0.9)
    nav_radius = np.where(ped, radius, 0.5 * np.minimum(w, l_) + 0.2) + NAV_MARGIN
    return Agents(class_id=cls, size=size, speed=speed, colours=colours, pattern=pattern, group=group,
                  radius=radius, nav_radius=nav_radius)


def _random_colour(rng: np.random.Generator, dark: bool = False) -> npt.NDArray[np.uint8]:
    import colorsys

    h, s = rng.random(), rng.uniform(0.3, 0.9)
    v = rng.uniform(0.15, 0.5) if dark else rng.uniform(0.35, 0.95)
    return (np.array(colorsys.hsv_to_rgb(h, s, v)) * 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------- planning
class _Planner:
    """Shortest paths on the navigation grid for one clearance radius."""

    def __init__(self, world: World, clearance: float):
        self.world = world
        self.clearance = clearance
        free = world.obstacle_dist >= clearance
        gx, gy = free.shape
        self.free = free
        idx = np.arange(gx * gy).reshape(gx, gy)
        rows, cols, wts = [], [], []
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            i0, i1 = max(0, -di), gx - max(0, di)
            j0, j1 = max(0, -dj), gy - max(0, dj)
            ia = idx[i0:i1, j0:j1]
            ib = idx[i0 + di:i1 + di, j0 + dj:j1 + dj]
            ok = free[i0:i1, j0:j1] & free[i0 + di:i1 + di, j0 + dj:j1 + dj]
            # edges near obstacles cost more: paths keep to the middle of aisles
            da = world.obstacle_dist.ravel()[ia[ok]]
            w = math.hypot(di, dj) * world.nav_res * (1.0 + 0.8 * np.exp(-(da - clearance) / 0.6))
            rows.append(ia[ok])
            cols.append(ib[ok])
            wts.append(w)
        r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(wts)
        self.graph = coo_matrix((np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))),
                                shape=(gx * gy, gx * gy)).tocsr()
        self.shape = (gx, gy)

    def random_goal(self, rng: np.random.Generator, inside: bool = True) -> FloatArray:
        cells = np.argwhere(self.world.obstacle_dist >= self.clearance + 0.3)
        xy = self.world.cell_centre(cells)
        if inside:
            xy = xy[self.world.inside_room(xy, margin=0.5)]
        return xy[int(rng.integers(len(xy)))]

    def path(self, start: FloatArray, goal: FloatArray) -> FloatArray | None:
        """(K, 2) waypoints from start to goal (first = start), or None if unreachable."""
        _gx, gy = self.shape
        s = self._nearest_free(start)
        g = self._nearest_free(goal)
        if s is None or g is None:
            return None
        si, gi = s[0] * gy + s[1], g[0] * gy + g[1]
        _, pred = dijkstra(self.graph, directed=False, indices=si, return_predecessors=True)
        if si != gi and pred[gi] < 0:
            return None
        chain = [gi]
        while chain[-1] != si:
            chain.append(int(pred[chain[-1]]))
        chain.reverse()
        cells = np.column_stack([np.array(chain) // gy, np.array(chain) % gy])
        pts = self.world.cell_centre(cells)
        pts = np.vstack([np.asarray(start, dtype=np.float64)[None], pts[1:-1], np.asarray(goal)[None]])
        return self._prune(pts)

    def _nearest_free(self, xy: FloatArray) -> tuple[int, int] | None:
        ij = self.world.cell_of(xy)[0]
        if self.free[ij[0], ij[1]]:
            return int(ij[0]), int(ij[1])
        cand = np.argwhere(self.free)
        if len(cand) == 0:
            return None
        k = int(np.argmin(np.sum((cand - ij) ** 2, axis=1)))
        return int(cand[k, 0]), int(cand[k, 1])

    def _visible(self, a: FloatArray, b: FloatArray) -> bool:
        n = max(2, int(np.linalg.norm(b - a) / (0.5 * self.world.nav_res)) + 1)
        s = np.linspace(0, 1, n)[:, None]
        return bool(np.all(self.world.clearance(a + s * (b - a)) >= self.clearance))

    def _prune(self, pts: FloatArray) -> FloatArray:
        out = [pts[0]]
        i = 0
        while i < len(pts) - 1:
            j = len(pts) - 1
            while j > i + 1 and not self._visible(pts[i], pts[j]):
                j -= 1
            out.append(pts[j])
            i = j
        return np.array(out)


# ---------------------------------------------------------------------------------------------- motion
@dataclass
class _State:
    mode: int
    path: FloatArray | None = None
    seg: int = 0
    idle_left: int = 0
    stuck: int = 0
    leaving: bool = False


def simulate(cfg: SimConfig, world: World, agents: Agents, rng: np.random.Generator) -> Trajectories:
    """Step all agents through ``cfg.num_frames`` frames (see module docstring for the model)."""
    T, N = cfg.num_frames, len(agents)
    dt = 1.0 / cfg.fps
    xy_out = np.zeros((T, N, 2))
    hd_out = np.zeros((T, N))
    act_out = np.zeros((T, N), dtype=bool)
    sp_out = np.zeros((T, N))
    ph_out = np.zeros((T, N))
    if N == 0:
        return Trajectories(xy_out, hd_out, act_out, sp_out, ph_out)
    planners: dict[float, _Planner] = {}
    for r in sorted(set(np.round(agents.nav_radius, 2).tolist())):
        planners[r] = _Planner(world, r)
    planner = [planners[round(float(r), 2)] for r in agents.nav_radius]
    cls = agents.class_id.tolist()
    ped = [CLASSES[c].pedestrian for c in cls]
    vmax = agents.speed
    wmax = np.array([cfg.yaw_rate[c] for c in cls])
    amax = np.array([cfg.accel[c] for c in cls])
    rad = agents.radius
    late = rng.random(N) < cfg.late_enter_fraction
    leave = rng.random(N) < cfg.early_leave_fraction
    enter_f = np.where(late, rng.integers(1, max(2, T // 2), N), 0)
    leave_f = np.where(leave, rng.integers(max(1, T // 3), max(2, (9 * T) // 10), N), T + 1)
    pos = np.zeros((N, 2))
    head = rng.uniform(-np.pi, np.pi, N)
    v = np.zeros(N)
    phase = rng.uniform(0, 2 * np.pi, N)
    states = [_State(INACTIVE) for _ in range(N)]
    # initial placement (agents present from the start), no overlaps
    for i in range(N):
        if late[i]:
            continue
        for _ in range(200):
            p = planner[i].random_goal(rng)
            others = [j for j in range(i) if states[j].mode != INACTIVE]
            if all(np.hypot(*(p - pos[j])) > rad[i] + rad[j] + 0.5 for j in others):
                break
        pos[i] = p
        states[i].mode = MOVING
        _new_goal(i, states, planner, pos, rng, world, leaving=False)
    door_k = rng.integers(len(world.doors), size=N)
    idle_lo, idle_hi = int(cfg.idle_min_s * cfg.fps), int(cfg.idle_max_s * cfg.fps)
    for f in range(T):
        active = np.array([s.mode in (MOVING, IDLE) for s in states])
        # ---------------------------------------------------------------- spawn late entrants at a door
        for i in np.flatnonzero((~active) & (enter_f <= f)).tolist():
            if states[i].mode != INACTIVE:
                continue
            d = world.door_out[door_k[i]]
            if np.all(np.hypot(*(pos[active] - d).T) > rad[i] + rad[active] + 0.3) if active.any() else True:
                pos[i] = d
                head[i] = math.atan2(*(world.door_in[door_k[i]] - d)[::-1])
                states[i].mode = MOVING
                _new_goal(i, states, planner, pos, rng, world, leaving=False)
                active[i] = True
        # ---------------------------------------------------------------- leavers head for a door
        for i in np.flatnonzero(active & (leave_f <= f)).tolist():
            if not states[i].leaving:
                states[i].leaving = True
                states[i].mode = MOVING
                _set_path(i, states, planner, pos, world.door_out[door_k[i]])
        # ---------------------------------------------------------------- desired heading / speed
        want_h = head.copy()
        want_v = np.zeros(N)
        for i in np.flatnonzero(active).tolist():
            st = states[i]
            if st.mode == IDLE:
                st.idle_left -= 1
                if ped[i]:
                    want_h[i] = head[i] + 0.6 * math.sin(0.7 * f * dt + i)  # look around
                if st.idle_left <= 0:
                    st.mode = MOVING
                    _new_goal(i, states, planner, pos, rng, world, leaving=st.leaving)
                continue
            path = st.path
            assert path is not None
            while st.seg < len(path) - 1 and np.hypot(*(path[st.seg] - pos[i])) < LOOKAHEAD:
                st.seg += 1
            tgt = path[st.seg]
            dist_goal = float(np.hypot(*(path[-1] - pos[i])))
            if st.seg == len(path) - 1 and dist_goal < ARRIVE_TOL:
                if st.leaving:
                    st.mode = GONE
                    active[i] = False
                elif rng.random() < cfg.idle_prob and idle_hi > 0:
                    st.mode = IDLE
                    st.idle_left = int(rng.integers(idle_lo, idle_hi + 1))
                else:
                    _new_goal(i, states, planner, pos, rng, world, leaving=False)
                continue
            want_h[i] = math.atan2(tgt[1] - pos[i, 1], tgt[0] - pos[i, 0])
            err = float(wrap(want_h[i] - head[i]))
            want_v[i] = vmax[i] * max(0.0, math.cos(err)) ** 2 * min(1.0, 0.3 + dist_goal / 1.5)
        # ---------------------------------------------------------------- interactions
        factor, bias = _interactions(pos, head, v, rad, active, cfg.personal_space)
        want_h = want_h + bias
        want_v = want_v * factor
        # ---------------------------------------------------------------- integrate
        err = wrap(want_h - head)
        w_eff = np.where(np.array(ped) | (v > 0.3 * vmax) | (want_v > 0), wmax, wmax)
        w_eff = np.where(np.array(cls) == 1, wmax * np.clip(v / np.maximum(vmax, 1e-6) + 0.25, 0, 1), w_eff)
        head = np.where(active, wrap(head + np.clip(err, -w_eff * dt, w_eff * dt)), head)
        v = np.where(active, v + np.clip(want_v - v, -amax * dt, amax * dt), 0.0)
        step = v[:, None] * np.column_stack([np.cos(head), np.sin(head)]) * dt
        new = pos + step
        blocked = _blocked(new, pos, rad, active) | (world.clearance(new) < agents.nav_radius - NAV_MARGIN - 0.1)
        blocked &= active
        new[blocked] = pos[blocked]
        v[blocked] *= 0.5
        pos = np.where(active[:, None], new, pos)
        phase = phase + np.where(active, 2 * np.pi * v * dt / np.maximum(0.8 * agents.size[:, 2], 0.3), 0.0)
        for i in np.flatnonzero(active).tolist():
            st = states[i]
            st.stuck = st.stuck + 1 if (st.mode == MOVING and v[i] < 0.05 * vmax[i]) else 0
            if st.stuck > STUCK_SECONDS * cfg.fps:
                st.stuck = 0
                if st.leaving:
                    door_k[i] = (door_k[i] + 1) % len(world.doors)
                    _set_path(i, states, planner, pos, world.door_out[door_k[i]])
                else:
                    _new_goal(i, states, planner, pos, rng, world, leaving=False)
        xy_out[f] = pos
        hd_out[f] = head
        act_out[f] = active
        sp_out[f] = v
        ph_out[f] = phase
    return Trajectories(xy_out, hd_out, act_out, sp_out, ph_out)


def _set_path(i: int, states: list[_State], planner: list[_Planner], pos: FloatArray, goal: FloatArray) -> bool:
    path = planner[i].path(pos[i].copy(), np.asarray(goal, dtype=np.float64))
    if path is None or len(path) < 2:
        return False
    states[i].path = path
    states[i].seg = 1
    return True


def _new_goal(i: int, states: list[_State], planner: list[_Planner], pos: FloatArray, rng: np.random.Generator,
              world: World, leaving: bool) -> None:
    for _ in range(20):
        goal = planner[i].random_goal(rng)
        if np.hypot(*(goal - pos[i])) > 3.0 and _set_path(i, states, planner, pos, goal):
            return
    # nowhere to go: stand still for a moment
    states[i].mode = IDLE
    states[i].idle_left = 30


def _interactions(pos: FloatArray, head: FloatArray, v: FloatArray, rad: FloatArray,
                  active: npt.NDArray[np.bool_], space: float) -> tuple[FloatArray, FloatArray]:
    """Per agent: speed factor in [0, 1] and heading bias (rad) from the nearest agent ahead."""
    n = len(pos)
    d = pos[None, :, :] - pos[:, None, :]  # (i, j) vector i -> j
    hx, hy = np.cos(head)[:, None], np.sin(head)[:, None]
    fwd = d[..., 0] * hx + d[..., 1] * hy
    lat = hx * d[..., 1] - hy * d[..., 0]  # > 0: j is on i's left
    dist = np.hypot(d[..., 0], d[..., 1])
    gap = dist - rad[:, None] - rad[None, :]
    reach = space + 0.8 * v[:, None]
    ahead = (fwd > 0) & (np.abs(lat) < rad[:, None] + rad[None, :] + 0.25) & active[None, :] & active[:, None]
    ahead &= ~np.eye(n, dtype=bool)
    f_ij = np.where(ahead, np.clip((gap - 0.05) / np.maximum(reach, 1e-6), 0.0, 1.0), 1.0)
    j = np.argmin(f_ij, axis=1)
    factor = f_ij[np.arange(n), j]
    side = np.where(lat[np.arange(n), j] > 0.05, -1.0, np.where(lat[np.arange(n), j] < -0.05, 1.0, -1.0))
    bias = np.where(factor < 1.0, side * 0.6 * (1.0 - factor), 0.0)
    return factor, bias


def _blocked(new: FloatArray, old: FloatArray, rad: FloatArray, active: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """Agents whose move would overlap another body (against the others' previous positions) and brings them
    closer to it."""
    n = len(new)
    d_new = np.hypot(*(new[:, None, :] - old[None, :, :]).transpose(2, 0, 1))
    d_old = np.hypot(*(old[:, None, :] - old[None, :, :]).transpose(2, 0, 1))
    lim = rad[:, None] + rad[None, :]
    bad = (d_new < lim) & (d_new < d_old) & active[None, :] & ~np.eye(n, dtype=bool)
    return bad.any(axis=1)
