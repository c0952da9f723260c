"""Motion of all agents over the sequence (the model is described in :mod:`mtmc3d.sim.agents`).

:func:`simulate` steps a :class:`Crowd` frame by frame; each step runs named stages in a fixed order (the order
and the random draws are part of the determinism contract): ``_spawn`` (followers with their leaders, late
entrants at a door), ``_start_leaving``, ``_walk`` (leaders and single agents along their paths, with
interactions), ``_follow`` (pair followers), ``_commit`` (collision check, arrivals, replanning) and the heading
update. Positions are the box centres on the floor (metres), headings in radians from world x.

Cost: O(T N^2) for the pairwise interaction terms plus one Dijkstra per path (grid of ~10^4 cells).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mtmc3d.core.types import CLASSES, BoolArray, FloatArray
from mtmc3d.sim.agents import NAV_MARGIN, Agents, Trajectories, wrap
from mtmc3d.sim.config import SimConfig
from mtmc3d.sim.navigation import Planner
from mtmc3d.sim.world import World

INACTIVE, MOVING, IDLE, GONE, FOLLOW = 0, 1, 2, 3, 4  # agent modes
LIVE = (MOVING, IDLE, FOLLOW)
STUCK_SECONDS = 3.0      # replan after being blocked this long
FOLLOW_TAU = 0.5         # s: time constant with which a pair's follower closes the gap to its place
SIDESTEP_SPEED = 0.4     # m/s: lateral speed when stepping aside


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


def _set_path(st: _State, path: FloatArray, wmax: float) -> None:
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
    """Step all agents through ``cfg.num_frames`` frames."""
    T, N = cfg.num_frames, len(agents)
    out = Trajectories(np.zeros((T, N, 2)), np.zeros((T, N)), np.zeros((T, N), dtype=bool), np.zeros((T, N)),
                       np.zeros((T, N)))
    if N == 0:
        return out
    crowd = Crowd(cfg, world, agents, rng)
    for f in range(T):
        active = crowd.step(f)
        out.xy[f], out.heading[f], out.active[f] = crowd.pos, crowd.head, active
        out.speed[f], out.phase[f] = crowd.v, crowd.phase
    return out


class Crowd:
    """State of all N agents (struct of arrays + one :class:`_State` per agent) and the per-frame stages."""

    def __init__(self, cfg: SimConfig, world: World, agents: Agents, rng: np.random.Generator):
        T, N = cfg.num_frames, len(agents)
        self.cfg, self.world, self.agents, self.rng, self.N = cfg, world, agents, rng, N
        self.dt = 1.0 / cfg.fps
        planners = {r: Planner(world, r) for r in sorted(set(np.round(agents.nav_radius, 2).tolist()))}
        self.plan = [planners[round(float(r), 2)] for r in agents.nav_radius]
        cls = agents.class_id.tolist()
        self.ped = np.array([CLASSES[c].pedestrian for c in cls])
        self.rad = agents.radius
        self.wmax = np.array([cfg.yaw_rate[c] for c in cls])
        self.amax = np.array([cfg.accel[c] for c in cls])
        late = rng.random(N) < cfg.late_enter_fraction
        leave = rng.random(N) < cfg.early_leave_fraction
        self.enter_f = np.where(late, rng.integers(1, max(2, T // 2), N), 0)
        self.leave_f = np.where(leave, np.maximum(rng.integers(max(1, T // 6), max(2, T // 2), N),
                                                  self.enter_f + T // 4), T + 1)
        self.pos, self.head, self.v = np.zeros((N, 2)), rng.uniform(-np.pi, np.pi, N), np.zeros(N)
        self.phase = rng.uniform(0, 2 * np.pi, N)
        self.states = [_State(INACTIVE, door=int(rng.integers(len(world.doors)))) for _ in range(N)]
        # walking pairs: a follower keeps beside (or behind) its leader; both walk at the slower one's pace
        self.mate = np.full(N, -1)
        persons = rng.permutation(np.flatnonzero(agents.class_id == 0))
        self.vmax = agents.speed.copy()
        for k in range(int(round(cfg.pair_fraction * len(persons) / 2))):
            lead, fol = int(persons[2 * k]), int(persons[2 * k + 1])
            self.mate[fol] = lead
            late[fol], self.enter_f[fol], self.leave_f[fol] = late[lead], self.enter_f[lead], T + 1
            self.vmax[lead] = self.vmax[fol] = min(self.vmax[lead], self.vmax[fol])
        self.fvel = np.zeros((N, 2))  # followers' velocity (m/s)
        self.partners = np.zeros((N, N), dtype=bool)
        fols = np.flatnonzero(self.mate >= 0)
        self.partners[fols, self.mate[fols]] = self.partners[self.mate[fols], fols] = True
        self.idle_lo, self.idle_hi = int(cfg.idle_min_s * cfg.fps), int(cfg.idle_max_s * cfg.fps)
        self._place_initial(late)

    # ------------------------------------------------------------------------------------------ planning
    def _start(self, i: int, path: FloatArray) -> None:
        _set_path(self.states[i], path, float(self.wmax[i]))
        self.states[i].mode = MOVING
        # keep only the part of the current velocity along the new direction
        self.v[i] *= max(0.0, math.cos(float(wrap(_point(self.states[i], 0.0)[1] - self.head[i]))))

    def _meeting_goal(self, i: int) -> FloatArray | None:
        """The position of another walking person (a head-on encounter in the aisles), if one is free."""
        others = [j for j in range(self.N) if j != i and self.ped[j] and self.states[j].mode == MOVING]
        if not self.ped[i] or not others or self.rng.random() >= self.cfg.meet_prob:
            return None
        p = self.pos[others[int(self.rng.integers(len(others)))]]
        ok = float(self.world.clearance(p[None])[0]) >= self.plan[i].clearance and self.world.inside_room(p[None])[0]
        return p if ok else None

    def _new_goal(self, i: int) -> None:
        for k in range(20):
            meet = self._meeting_goal(i) if k == 0 else None
            goal = meet if meet is not None else self.plan[i].random_goal(self.rng)
            if np.hypot(*(goal - self.pos[i])) > 3.0:
                path = self.plan[i].path(self.pos[i].copy(), goal)
                if path is not None and len(path) >= 2:
                    self._start(i, path)
                    return
        self.states[i].mode, self.states[i].idle_left = IDLE, int(self.cfg.fps)  # nowhere to go: wait a second

    def _go_out(self, i: int) -> None:
        path = self.plan[i].path(self.pos[i].copy(), self.world.door_out[self.states[i].door])
        if path is not None and len(path) >= 2:
            self._start(i, path)

    def _replan(self, i: int) -> None:
        if self.states[i].leaving:
            self.states[i].door = (self.states[i].door + 1) % len(self.world.doors)
            self._go_out(i)
        else:
            self._new_goal(i)

    def _beside(self, i: int, lp: FloatArray, lh: float) -> FloatArray:
        """Where follower i wants to be: left of its leader at (lp, lh), or behind it where that is blocked."""
        c = lp + self.cfg.pair_spacing * np.array([-math.sin(lh), math.cos(lh)])
        if self.world.clearance(c[None])[0] < self.agents.nav_radius[i] - NAV_MARGIN:
            c = lp - (self.cfg.pair_spacing + 0.2) * np.array([math.cos(lh), math.sin(lh)])
        return c

    def _place_initial(self, late: BoolArray) -> None:
        """Agents present from the start, at random free spots not overlapping each other."""
        for i in np.flatnonzero(~late & (self.mate < 0)).tolist():
            for _ in range(200):
                p = self.plan[i].random_goal(self.rng)
                placed = [j for j in range(i) if self.states[j].mode != INACTIVE]
                if all(np.hypot(*(p - self.pos[j])) > self.rad[i] + self.rad[j] + 0.5 for j in placed):
                    break
            self.pos[i] = p
            self._new_goal(i)
            if self.states[i].path is not None:
                self.head[i] = _point(self.states[i], 0.05)[1]

    # ------------------------------------------------------------------------------------------ stages
    def step(self, f: int) -> BoolArray:
        """Advance to frame ``f``; returns the (N,) mask of agents present in it."""
        active = self._spawn(f)
        self._start_leaving(f, active)
        # interactions are judged along the intended direction (path tangent), not the momentary facing
        course = self.head.copy()
        for i in np.flatnonzero(active).tolist():
            if self.states[i].mode == MOVING:
                course[i] = _point(self.states[i], self.states[i].s)[1]
        factor, side = _interactions(self.pos, course, self.v, self.rad, active, self.cfg.personal_space,
                                     self.partners)
        new, new_s, want_h = self.pos.copy(), np.zeros(self.N), self.head.copy()
        self._walk(f, active, factor, side, new, new_s, want_h)
        self._follow(active, new, want_h)
        self._commit(active, new, new_s, factor)
        dt, wmax = self.dt, self.wmax
        err = wrap(want_h - self.head)
        self.head = np.where(active, wrap(self.head + np.clip(err, -wmax * dt, wmax * dt)), self.head)
        stride = np.maximum(0.8 * self.agents.size[:, 2], 0.3)
        self.phase = self.phase + np.where(active, 2 * np.pi * self.v * dt / stride, 0.0)
        return active

    def _spawn(self, f: int) -> BoolArray:
        st, mate, pos, head = self.states, self.mate, self.pos, self.head
        for i in np.flatnonzero(mate >= 0).tolist():  # followers appear with their leader
            if st[i].mode == INACTIVE and st[int(mate[i])].mode in LIVE:
                L = int(mate[i])
                pos[i], head[i], st[i].mode = self._beside(i, pos[L], float(head[L])), head[L], FOLLOW
        active = np.array([s.mode in LIVE for s in st])
        for i in np.flatnonzero(~active & (self.enter_f <= f) & (mate < 0)).tolist():  # late entrants: a door
            d = self.world.door_out[st[i].door]
            free = np.all(np.hypot(*(pos[active] - d).T) > self.rad[i] + self.rad[active] + 1.0)
            if st[i].mode == INACTIVE and free:
                pos[i] = d
                self._new_goal(i)
                if st[i].path is not None:
                    head[i] = _point(st[i], 0.05)[1]
                active[i] = st[i].mode in LIVE
        return active

    def _start_leaving(self, f: int, active: BoolArray) -> None:
        for i in np.flatnonzero(active & (self.leave_f <= f)).tolist():  # leavers walk out of the nearest door
            st = self.states[i]
            if not st.leaving:
                st.leaving = True
                st.door = int(np.argmin(np.hypot(*(self.world.door_out - self.pos[i]).T)))
                self._go_out(i)

    def _walk(self, f: int, active: BoolArray, factor: FloatArray, side: FloatArray, new: FloatArray,
              new_s: FloatArray, want_h: FloatArray) -> None:
        """Leaders and single agents: idle, or advance along the path (with sidesteps)."""
        dt, v, pos, head, vmax, amax = self.dt, self.v, self.pos, self.head, self.vmax, self.amax
        for i in np.flatnonzero(active & (self.mate < 0)).tolist():
            st = self.states[i]
            if st.mode == IDLE:
                v[i] = 0.0
                st.idle_left -= 1
                if self.ped[i]:
                    want_h[i] = head[i] + 0.5 * math.sin(0.8 * f * dt + 1.7 * i) * dt * 2  # look around
                if st.idle_left <= 0:
                    self._go_out(i) if st.leaving else self._new_goal(i)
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
            room = max(0.0, float(self.world.clearance(p[None])[0]) - self.agents.nav_radius[i] + NAV_MARGIN)
            lat_t = side[i] * min(0.6, room) if factor[i] < 1.0 and self.ped[i] else 0.0  # vehicles do not crab
            st.lat += float(np.clip(lat_t - st.lat, -SIDESTEP_SPEED * dt, SIDESTEP_SPEED * dt))
            st.lat = float(np.clip(st.lat, -room, room))
            # move towards the offset path point no faster than walking + sidestepping (continuous motion)
            delta = p + st.lat * np.array([-math.sin(tangent), math.cos(tangent)]) - pos[i]
            step = float(np.hypot(*delta))
            lim = (v[i] + SIDESTEP_SPEED) * dt
            new[i] = pos[i] + (delta if step <= lim else delta * (lim / step))
            # face the direction of travel (including sidesteps); the path tangent when (nearly) standing
            want_h[i] = math.atan2(delta[1], delta[0]) if v[i] > 0.3 * vmax[i] else tangent

    def _follow(self, active: BoolArray, new: FloatArray, want_h: FloatArray) -> None:
        """Pair followers: move towards the place beside the leader; walk out alone when it has left."""
        dt, v, fvel, mate = self.dt, self.v, self.fvel, self.mate
        for i in np.flatnonzero(active & (mate >= 0)).tolist():
            L = int(mate[i])
            if self.states[L].mode not in LIVE:  # the leader has gone: walk out alone
                mate[i], self.partners[i, L], self.partners[L, i] = -1, False, False
                st = self.states[i]
                st.leaving, st.door = True, int(np.argmin(np.hypot(*(self.world.door_out - self.pos[i]).T)))
                self._go_out(i)
                continue
            if self.states[L].mode == IDLE:  # stand with the leader
                v[i], want_h[i], fvel[i] = 0.0, self.head[i], 0.0
                continue
            # velocity towards the place beside the leader: proportional, speed and acceleration bounded
            want = (self._beside(i, new[L], float(want_h[L])) - self.pos[i]) / FOLLOW_TAU
            top = max(self.vmax[i], v[L]) * 1.2 + SIDESTEP_SPEED
            want *= min(1.0, top / max(float(np.hypot(*want)), 1e-9))
            dv = want - fvel[i]
            fvel[i] += dv * min(1.0, 2 * self.amax[i] * dt / max(float(np.hypot(*dv)), 1e-9))
            new[i] = self.pos[i] + fvel[i] * dt
            v[i] = float(np.hypot(*fvel[i]))
            want_h[i] = math.atan2(fvel[i, 1], fvel[i, 0]) if v[i] > 0.3 * self.vmax[i] else self.head[L]

    def _commit(self, active: BoolArray, new: FloatArray, new_s: FloatArray, factor: FloatArray) -> None:
        """Take the moves that do not run into another body; handle arrivals, idling and replanning."""
        cfg, pos, v, fvel, N = self.cfg, self.pos, self.v, self.fvel, self.N
        blocked = _blocked(new, pos, self.rad, active)
        for i in np.flatnonzero(active).tolist():
            st = self.states[i]
            if st.mode == FOLLOW:
                if blocked[i]:  # slide around the body in the way instead of pushing into it
                    others = np.flatnonzero(active & (np.arange(N) != i))
                    j = int(others[np.argmin(np.hypot(*(pos[others] - pos[i]).T))])
                    u = (pos[j] - pos[i]) / max(float(np.hypot(*(pos[j] - pos[i]))), 1e-9)
                    fvel[i] -= max(0.0, float(fvel[i] @ u)) * u
                    slide = pos[i] + fvel[i] * self.dt
                    if _blocked(np.where(np.arange(N)[:, None] == i, slide, pos), pos, self.rad, active)[i]:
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
                    self._replan(i)
                continue
            st.stuck = st.stuck + 1 if v[i] < 0.02 and factor[i] < 0.05 else 0
            pos[i], st.s = new[i], new_s[i]
            assert st.cum is not None
            if st.s >= st.cum[-1] - 1e-6:  # arrived
                if st.leaving:
                    st.mode, active[i] = GONE, False
                elif self.rng.random() < cfg.idle_prob and self.idle_hi > 0:
                    st.mode, st.idle_left = IDLE, int(self.rng.integers(self.idle_lo, self.idle_hi + 1))
                else:
                    self._new_goal(i)
            elif st.stuck > STUCK_SECONDS * cfg.fps:
                self._replan(i)


def _interactions(pos: FloatArray, head: FloatArray, v: FloatArray, rad: FloatArray, active: BoolArray,
                  space: float, partners: BoolArray) -> tuple[FloatArray, FloatArray]:
    """Per agent: speed factor in [0, 1] from the nearest agent ahead, and the side (+1 left, -1 right) to
    sidestep to (away from that agent; to the right when it is straight ahead). Partners ignore each other."""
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


def _blocked(new: FloatArray, old: FloatArray, rad: FloatArray, active: BoolArray) -> BoolArray:
    """Agents whose move would overlap another body (against the others' previous positions) and brings them
    closer to it."""
    n = len(new)
    d_new = np.hypot(*(new[:, None, :] - old[None, :, :]).transpose(2, 0, 1))
    d_old = np.hypot(*(old[:, None, :] - old[None, :, :]).transpose(2, 0, 1))
    lim = rad[:, None] + rad[None, :]
    bad = (d_new < lim) & (d_new < d_old) & active[None, :] & ~np.eye(n, dtype=bool)
    return bad.any(axis=1)
