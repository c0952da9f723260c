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

The motion itself is stepped by :mod:`mtmc3d.sim.motion`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import CLASSES, FloatArray
from mtmc3d.sim.config import SimConfig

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
