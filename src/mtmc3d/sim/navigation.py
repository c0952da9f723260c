"""Navigation on the warehouse floor: shortest paths on an obstacle-clearance grid, pruned and smoothed.

The grid (``World.obstacle_dist``, cell ``nav_resolution``) is 8-connected over the cells whose clearance to
walls / shelves is at least the agent's navigation radius; edge costs grow near obstacles so paths keep to the
middle of aisles. A path is pruned to line-of-sight waypoints and its corners are cut (Chaikin) where the
cut stays clear, giving smooth, obstacle-free polylines.

Cost: one Dijkstra over ~10^4 cells per path.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from mtmc3d.core.types import FloatArray
from mtmc3d.sim.world import World

CORNER_CUT = 0.6  # metres: longest corner cut of the smoothing


class Planner:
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
        return self._smooth(self._prune(pts))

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

    def _smooth(self, pts: FloatArray, rounds: int = 4) -> FloatArray:
        """Cut corners (Chaikin) where the cut segments stay clear of obstacles."""
        for _ in range(rounds):
            if len(pts) < 3:
                return pts
            out = [pts[0]]
            for k in range(1, len(pts) - 1):
                a, b, c = pts[k - 1], pts[k], pts[k + 1]
                la, lc = float(np.linalg.norm(b - a)), float(np.linalg.norm(c - b))
                da, dc = min(CORNER_CUT, 0.25 * la), min(CORNER_CUT, 0.25 * lc)
                p = b + (a - b) * (da / max(la, 1e-9))
                q = b + (c - b) * (dc / max(lc, 1e-9))
                if self._visible(p, q):
                    out += [p, q]
                else:
                    out.append(b)
            out.append(pts[-1])
            pts = np.array(out)
        return pts
