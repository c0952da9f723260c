"""Agents: identities (class, size, appearance, look-alike group) and their motion over the whole sequence.

Motion model (per frame, dt = 1 / fps, all agents stepped together):

* paths: obstacle-free smoothed polylines (:mod:`mtmc3d.sim.navigation`), so agents never cross shelves / walls;
* following: the agent advances along its path at speed ``speed`` per class x identity jitter, accelerations
  bounded by ``accel``, braking before corners so that the heading (which turns at most ``yaw_rate``) keeps up
  and before the goal; it turns on the spot to face a new path before walking off; heading = direction of
  travel;
* idling: on reaching a goal an agent idles with probability ``idle_prob`` for U(idle_min_s, idle_max_s);
  persons look around while idling;
* goals: random free floor points, or (``meet_prob``) where another walking person is, so people meet head-on;
* interactions: an agent slows down, and a legged one sidesteps (within the free space beside its path), when
  another is ahead within ``personal_space`` (people pass each other closely in aisles); a move that would overlap
  another body is not taken; an agent blocked for 3 s chooses a new goal (a leaver: another door);
* walking pairs: ``pair_fraction`` of the persons walk in twos, the follower ``pair_spacing`` to the left of its
  leader (single file behind it where the aisle is too narrow), standing with it when it idles;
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

from mtmc3d.sim.config import SimConfig
from mtmc3d.sim.navigation import Planner
from mtmc3d.sim.world import World
from mtmc3d.types import CLASSES

FloatArray = npt.NDArray[np.float64]

INACTIVE, MOVING, IDLE, GONE, FOLLOW = 0, 1, 2, 3, 4
LIVE = (MOVING, IDLE, FOLLOW)
STUCK_SECONDS = 3.0      # replan after being blocked this long
FOLLOW_TAU = 0.5         # s: time constant with which a pair's follower closes the gap to its place
SIDESTEP_SPEED = 0.4     # m/s: lateral speed when stepping aside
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
    radius = 0.5 * np.maximum(w, l_) * np.where(ped, 0.85, 1.0)  # vehicles: their half-length
    nav_radius = np.where(ped, radius, 0.5 * np.minimum(w, l_) + 0.2) + NAV_MARGIN
    return Agents(class_id=cls, size=size, speed=speed, colours=colours, pattern=pattern, group=group,
                  radius=radius, nav_radius=nav_radius)


def _random_colour(rng: np.random.Generator, dark: bool = False) -> npt.NDArray[np.uint8]:
    import colorsys

    h, s = rng.random(), rng.uniform(0.3, 0.9)
    v = rng.uniform(0.15, 0.5) if dark else rng.uniform(0.35, 0.95)
    return (np.array(colorsys.hsv_to_rgb(h, s, v)) * 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------- motion
@dataclass
class _State:
    """Motion state of one agent: mode, current path (K, 2) with arc lengths (K,) and per-vertex speed limits,
    progress ``s`` along it, lateral offset ``lat`` (m, + = left of the path), counters."""

    mode: int
    path: FloatArray | None = None
    cum: FloatArray | None = None
    vlim: FloatArray | None = None
    s: float = 0.0
    lat: float = 0.0
    idle_left: int = 0
    stuck: int = 0
    leaving: bool = False
    door: int = 0


def _follow(st: _State, path: FloatArray, wmax: float, amax: float) -> None:
    seg = np.diff(path, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    st.path, st.cum, st.s, st.stuck, st.lat = path, np.concatenate([[0.0], np.cumsum(length)]), 0.0, 0, 0.0
    ang = np.arctan2(seg[:, 1], seg[:, 0])
    turn = np.abs(wrap(np.diff(ang))) if len(ang) > 1 else np.zeros(0)
    local = np.minimum(length[:-1], length[1:]) if len(length) > 1 else np.zeros(0)
    # at a vertex the heading changes by `turn` over ~`local` metres: keep the turn rate below wmax
    vl = np.maximum(0.15, wmax * np.maximum(local, 0.05) / np.maximum(turn, 1e-3))
    st.vlim = np.concatenate([[np.inf], vl, [0.0]])


def _point(st: _State, s: float) -> tuple[FloatArray, float]:
    """Path point at arc length s and the tangent direction (rad)."""
    assert st.path is not None and st.cum is not None
    k = int(np.clip(np.searchsorted(st.cum, s, side="right") - 1, 0, len(st.path) - 2))
    a, b = st.path[k], st.path[k + 1]
    seg = float(st.cum[k + 1] - st.cum[k])
    u = 0.0 if seg <= 0 else min(max((s - st.cum[k]) / seg, 0.0), 1.0)
    return a + u * (b - a), math.atan2(b[1] - a[1], b[0] - a[0])


def simulate(cfg: SimConfig, world: World, agents: Agents, rng: np.random.Generator) -> Trajectories:
    """Step all agents through ``cfg.num_frames`` frames (see module docstring for the model)."""
    T, N = cfg.num_frames, len(agents)
    dt = 1.0 / cfg.fps
    out = Trajectories(np.zeros((T, N, 2)), np.zeros((T, N)), np.zeros((T, N), dtype=bool), np.zeros((T, N)),
                       np.zeros((T, N)))
    if N == 0:
        return out
    planners = {r: Planner(world, r) for r in sorted(set(np.round(agents.nav_radius, 2).tolist()))}
    plan = [planners[round(float(r), 2)] for r in agents.nav_radius]
    cls = agents.class_id.tolist()
    ped = np.array([CLASSES[c].pedestrian for c in cls])
    vmax, rad = agents.speed, agents.radius
    wmax = np.array([cfg.yaw_rate[c] for c in cls])
    amax = np.array([cfg.accel[c] for c in cls])
    late = rng.random(N) < cfg.late_enter_fraction
    leave = rng.random(N) < cfg.early_leave_fraction
    enter_f = np.where(late, rng.integers(1, max(2, T // 2), N), 0)
    leave_f = np.where(leave, np.maximum(rng.integers(max(1, T // 6), max(2, T // 2), N), enter_f + T // 4), T + 1)
    pos, head, v = np.zeros((N, 2)), rng.uniform(-np.pi, np.pi, N), np.zeros(N)
    phase = rng.uniform(0, 2 * np.pi, N)
    states = [_State(INACTIVE, door=int(rng.integers(len(world.doors)))) for _ in range(N)]
    # walking pairs: a follower keeps beside (or behind) its leader; both walk at the slower one's pace
    mate = np.full(N, -1)
    persons = rng.permutation(np.flatnonzero(agents.class_id == 0))
    vmax = vmax.copy()
    for k in range(int(round(cfg.pair_fraction * len(persons) / 2))):
        lead, fol = int(persons[2 * k]), int(persons[2 * k + 1])
        mate[fol] = lead
        late[fol], enter_f[fol], leave_f[fol] = late[lead], enter_f[lead], T + 1
        vmax[lead] = vmax[fol] = min(vmax[lead], vmax[fol])
    fvel = np.zeros((N, 2))  # followers' velocity (m/s)
    partners = np.zeros((N, N), dtype=bool)
    fols = np.flatnonzero(mate >= 0)
    partners[fols, mate[fols]] = partners[mate[fols], fols] = True
    idle_lo, idle_hi = int(cfg.idle_min_s * cfg.fps), int(cfg.idle_max_s * cfg.fps)

    def start(i: int, path: FloatArray) -> None:
        _follow(states[i], path, float(wmax[i]), float(amax[i]))
        states[i].mode = MOVING
        # keep only the part of the current velocity along the new direction
        v[i] *= max(0.0, math.cos(float(wrap(_point(states[i], 0.0)[1] - head[i]))))

    def meeting_goal(i: int) -> FloatArray | None:
        """The position of another walking person (a head-on encounter in the aisles), if one is free."""
        others = [j for j in range(N) if j != i and ped[j] and states[j].mode == MOVING]
        if not ped[i] or not others or rng.random() >= cfg.meet_prob:
            return None
        p = pos[others[int(rng.integers(len(others)))]]
        return p if float(world.clearance(p[None])[0]) >= plan[i].clearance and world.inside_room(p[None])[0] \
            else None

    def new_goal(i: int) -> None:
        for k in range(20):
            meet = meeting_goal(i) if k == 0 else None
            goal = meet if meet is not None else plan[i].random_goal(rng)
            if np.hypot(*(goal - pos[i])) > 3.0:
                path = plan[i].path(pos[i].copy(), goal)
                if path is not None and len(path) >= 2:
                    start(i, path)
                    return
        states[i].mode, states[i].idle_left = IDLE, int(cfg.fps)  # nowhere to go: wait a second

    def go_out(i: int) -> None:
        path = plan[i].path(pos[i].copy(), world.door_out[states[i].door])
        if path is not None and len(path) >= 2:
            start(i, path)

    def replan(i: int) -> None:
        if states[i].leaving:
            states[i].door = (states[i].door + 1) % len(world.doors)
            go_out(i)
        else:
            new_goal(i)

    def beside(i: int, lp: FloatArray, lh: float) -> FloatArray:
        """Where follower i wants to be: left of its leader at (lp, lh), or behind it where that is blocked."""
        c = lp + cfg.pair_spacing * np.array([-math.sin(lh), math.cos(lh)])
        if world.clearance(c[None])[0] < agents.nav_radius[i] - NAV_MARGIN:
            c = lp - (cfg.pair_spacing + 0.2) * np.array([math.cos(lh), math.sin(lh)])
        return c

    for i in np.flatnonzero(~late & (mate < 0)).tolist():  # agents present from the start, not overlapping
        for _ in range(200):
            p = plan[i].random_goal(rng)
            placed = [j for j in range(i) if states[j].mode != INACTIVE]
            if all(np.hypot(*(p - pos[j])) > rad[i] + rad[j] + 0.5 for j in placed):
                break
        pos[i] = p
        new_goal(i)
        if states[i].path is not None:
            head[i] = _point(states[i], 0.05)[1]
    for f in range(T):
        for i in np.flatnonzero(mate >= 0).tolist():  # followers appear with their leader
            if states[i].mode == INACTIVE and states[int(mate[i])].mode in LIVE:
                L = int(mate[i])
                pos[i], head[i], states[i].mode = beside(i, pos[L], float(head[L])), head[L], FOLLOW
        active = np.array([s.mode in LIVE for s in states])
        for i in np.flatnonzero(~active & (enter_f <= f) & (mate < 0)).tolist():  # late entrants: at a door
            st = states[i]
            d = world.door_out[st.door]
            if st.mode == INACTIVE and np.all(np.hypot(*(pos[active] - d).T) > rad[i] + rad[active] + 1.0):
                pos[i] = d
                new_goal(i)
                if st.path is not None:
                    head[i] = _point(st, 0.05)[1]
                active[i] = st.mode in LIVE
        for i in np.flatnonzero(active & (leave_f <= f)).tolist():  # leavers walk out of the nearest door
            st = states[i]
            if not st.leaving:
                st.leaving = True
                st.door = int(np.argmin(np.hypot(*(world.door_out - pos[i]).T)))
                go_out(i)
        # interactions are judged along the intended direction (path tangent), not the momentary facing
        course = head.copy()
        for i in np.flatnonzero(active).tolist():
            if states[i].mode == MOVING:
                course[i] = _point(states[i], states[i].s)[1]
        factor, side = _interactions(pos, course, v, rad, active, cfg.personal_space, partners)
        new = pos.copy()
        new_s = np.zeros(N)
        want_h = head.copy()
        for i in np.flatnonzero(active & (mate < 0)).tolist():
            st = states[i]
            if st.mode == IDLE:
                v[i] = 0.0
                st.idle_left -= 1
                if ped[i]:
                    want_h[i] = head[i] + 0.5 * math.sin(0.8 * f * dt + 1.7 * i) * dt * 2  # look around
                if st.idle_left <= 0:
                    go_out(i) if st.leaving else new_goal(i)
                continue
            assert st.cum is not None and st.vlim is not None
            ahead = st.cum > st.s
            allow = np.sqrt(st.vlim[ahead] ** 2 + 2 * amax[i] * (st.cum[ahead] - st.s)).min() if ahead.any() else 0.0
            # face the way before walking off (turn on the spot, then accelerate)
            facing = max(0.0, math.cos(float(wrap(_point(st, st.s)[1] - head[i])))) ** 4
            target = min(vmax[i] * factor[i] * facing, allow)
            v[i] = max(0.0, v[i] + float(np.clip(target - v[i], -2 * amax[i] * dt, amax[i] * dt)))
            new_s[i] = min(st.s + v[i] * dt, float(st.cum[-1]))
            p, tangent = _point(st, new_s[i])
            # sidestep to pass someone ahead, within the free space beside the path
            room = max(0.0, float(world.clearance(p[None])[0]) - agents.nav_radius[i] + NAV_MARGIN)
            lat_t = side[i] * min(0.6, room) if factor[i] < 1.0 and ped[i] else 0.0  # vehicles do not crab
            st.lat += float(np.clip(lat_t - st.lat, -SIDESTEP_SPEED * dt, SIDESTEP_SPEED * dt))
            st.lat = float(np.clip(st.lat, -room, room))
            # move towards the offset path point no faster than walking + sidestepping (continuous motion)
            delta = p + st.lat * np.array([-math.sin(tangent), math.cos(tangent)]) - pos[i]
            step = float(np.hypot(*delta))
            lim = (v[i] + SIDESTEP_SPEED) * dt
            new[i] = pos[i] + (delta if step <= lim else delta * (lim / step))
            # face the direction of travel (including sidesteps); the path tangent when (nearly) standing
            want_h[i] = math.atan2(delta[1], delta[0]) if v[i] > 0.3 * vmax[i] else tangent
        for i in np.flatnonzero(active & (mate >= 0)).tolist():
            L = int(mate[i])
            if states[L].mode not in LIVE:  # the leader has gone: walk out alone
                mate[i], partners[i, L], partners[L, i] = -1, False, False
                st = states[i]
                st.leaving, st.door = True, int(np.argmin(np.hypot(*(world.door_out - pos[i]).T)))
                go_out(i)
                continue
            if states[L].mode == IDLE:  # stand with the leader
                v[i], want_h[i], fvel[i] = 0.0, head[i], 0.0
                continue
            # velocity towards the place beside the leader: proportional, speed and acceleration bounded
            want = (beside(i, new[L], float(want_h[L])) - pos[i]) / FOLLOW_TAU
            top = max(vmax[i], v[L]) * 1.2 + SIDESTEP_SPEED
            want *= min(1.0, top / max(float(np.hypot(*want)), 1e-9))
            dv = want - fvel[i]
            fvel[i] += dv * min(1.0, 2 * amax[i] * dt / max(float(np.hypot(*dv)), 1e-9))
            new[i] = pos[i] + fvel[i] * dt
            v[i] = float(np.hypot(*fvel[i]))
            want_h[i] = math.atan2(fvel[i, 1], fvel[i, 0]) if v[i] > 0.3 * vmax[i] else head[L]
        blocked = _blocked(new, pos, rad, active)
        for i in np.flatnonzero(active).tolist():
            st = states[i]
            if st.mode == FOLLOW:
                if blocked[i]:  # slide around the body in the way instead of pushing into it
                    others = np.flatnonzero(active & (np.arange(N) != i))
                    j = int(others[np.argmin(np.hypot(*(pos[others] - pos[i]).T))])
                    u = (pos[j] - pos[i]) / max(float(np.hypot(*(pos[j] - pos[i]))), 1e-9)
                    fvel[i] -= max(0.0, float(fvel[i] @ u)) * u
                    slide = pos[i] + fvel[i] * dt
                    if _blocked(np.where(np.arange(N)[:, None] == i, slide, pos), pos, rad, active)[i]:
                        fvel[i] = 0.0
                    else:
                        pos[i] = slide
                    v[i] = float(np.hypot(*fvel[i]))
                else:
                    pos[i] = new[i]
                continue
            if st.mode != MOVING:
                continue
            if blocked[i]:
                v[i] = 0.0
                st.stuck += 1
                if st.stuck > STUCK_SECONDS * cfg.fps:  # give way: choose another goal (or door)
                    replan(i)
                continue
            st.stuck = st.stuck + 1 if v[i] < 0.02 and factor[i] < 0.05 else 0
            pos[i], st.s = new[i], new_s[i]
            assert st.cum is not None
            if st.s >= st.cum[-1] - 1e-6:  # arrived
                if st.leaving:
                    st.mode, active[i] = GONE, False
                elif rng.random() < cfg.idle_prob and idle_hi > 0:
                    st.mode, st.idle_left = IDLE, int(rng.integers(idle_lo, idle_hi + 1))
                else:
                    new_goal(i)
            elif st.stuck > STUCK_SECONDS * cfg.fps:
                replan(i)
        err = wrap(want_h - head)
        head = np.where(active, wrap(head + np.clip(err, -wmax * dt, wmax * dt)), head)
        phase = phase + np.where(active, 2 * np.pi * v * dt / np.maximum(0.8 * agents.size[:, 2], 0.3), 0.0)
        out.xy[f], out.heading[f], out.active[f], out.speed[f], out.phase[f] = pos, head, active, v, phase
    return out


def _interactions(pos: FloatArray, head: FloatArray, v: FloatArray, rad: FloatArray,
                  active: npt.NDArray[np.bool_], space: float,
                  partners: npt.NDArray[np.bool_]) -> tuple[FloatArray, FloatArray]:
    """Per agent: speed factor in [0, 1] from the nearest agent ahead, and the side (+1 left, -1 right) to
    sidestep to (away from that agent; to the right when it is straight ahead)."""
    n = len(pos)
    d = pos[None, :, :] - pos[:, None, :]  # (i, j) vector i -> j
    hx, hy = np.cos(head)[:, None], np.sin(head)[:, None]
    fwd = d[..., 0] * hx + d[..., 1] * hy
    lat = hx * d[..., 1] - hy * d[..., 0]  # > 0: j is on i's left
    dist = np.hypot(d[..., 0], d[..., 1])
    gap = dist - rad[:, None] - rad[None, :]
    reach = space + 0.8 * v[:, None]
    ahead = (fwd > 0) & (np.abs(lat) < rad[:, None] + rad[None, :] + 0.25) & active[None, :] & active[:, None]
    ahead &= ~np.eye(n, dtype=bool) & ~partners
    f_ij = np.where(ahead, np.clip((gap - 0.05) / np.maximum(reach, 1e-6), 0.0, 1.0), 1.0)
    j = np.argmin(f_ij, axis=1)
    factor = f_ij[np.arange(n), j]
    side = np.where(lat[np.arange(n), j] > 0.05, -1.0, np.where(lat[np.arange(n), j] < -0.05, 1.0, -1.0))
    return factor, side


def _blocked(new: FloatArray, old: FloatArray, rad: FloatArray, active: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """Agents whose move would overlap another body (against the others' previous positions) and brings them
    closer to it."""
    n = len(new)
    d_new = np.hypot(*(new[:, None, :] - old[None, :, :]).transpose(2, 0, 1))
    d_old = np.hypot(*(old[:, None, :] - old[None, :, :]).transpose(2, 0, 1))
    lim = rad[:, None] + rad[None, :]
    bad = (d_new < lim) & (d_new < d_old) & active[None, :] & ~np.eye(n, dtype=bool)
    return bad.any(axis=1)
