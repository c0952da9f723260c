"""Baseline temporal association after Nota's AIC24 online multi-camera tracker (the paper's Table 1 baseline).

Clusters are matched to tracks by the Hungarian algorithm on a combined cost

    cost = w * cos_dist(track EMA embedding, cluster embedding) + (1 - w) * min(d / s, 1)

with ``w = hungarian_appearance_weight``, ``s = hungarian_distance_scale`` and d the ground distance between
the track's last position and the cluster centroid; pairs with ``d`` above ``hungarian_max_distance``
(confirmed tracks) or ``hungarian_tentative_max_distance`` (tentative tracks) are inadmissible and a match
needs ``cost <= hungarian_max_cost``. Without embeddings on either side the ground term alone is used
(explicit fall-back). ``hungarian_normalisation = "minmax"`` normalises each term by its min and max over
the cost matrix of the frame as Nota's code does; the default ``"fixed"`` uses the scale ``s`` so that a cost
means the same in every frame (then ``hungarian_max_cost`` is a real threshold).

The track states are the same as in :mod:`mtmc3d.mtmc.temporal` -- confirmed, then lost (the same stage 2:
appearance within a growing radius, growing number of consecutive matches to re-activate), then tentative
(confirmed after ``confirm_hits`` consecutive matches, removed otherwise), then spawning -- so that the
comparison of Table 1 isolates the matching of confirmed and tentative tracks. Local ids are ignored.

Cost: O(T x K x D) for the cost matrix plus the Hungarian on T x K; about the same as the consistency stage.
"""

from __future__ import annotations

import numpy as np

from mtmc3d.core.types import FloatArray, IntArray
from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.observations import Observations
from mtmc3d.mtmc.spatial import Clusters
from mtmc3d.mtmc.temporal import INADMISSIBLE, StagedAssociator, assign_admissible, pool_clusters
from mtmc3d.mtmc.tracks import Track


def _minmax(x: FloatArray) -> FloatArray:
    span = float(x.max() - x.min()) if x.size else 0.0
    return (x - x.min()) / span if span > 0 else np.zeros_like(x)


def combined_cost(tracks: list[Track], clusters: Clusters, config: MTMCConfig, max_distance: float) -> FloatArray:
    """(T, K) baseline cost of tracks (rows) against clusters (columns); inadmissible pairs are INADMISSIBLE."""
    if not tracks or len(clusters) == 0:
        return np.zeros((len(tracks), len(clusters)))
    txy = np.stack([t.xy for t in tracks])
    dist = np.linalg.norm(txy[:, None, :] - clusters.centroid[None, :, :], axis=2)
    minmax = config.hungarian_normalisation == "minmax"
    ground = _minmax(dist) if minmax else np.minimum(dist / config.hungarian_distance_scale, 1.0)
    w = config.hungarian_appearance_weight
    app = np.full(dist.shape, np.nan)
    if clusters.embedding is not None:
        ce = clusters.embedding.astype(np.float64)
        for i, t in enumerate(tracks):
            if t.embedding is not None:
                app[i] = np.where(clusters.has_embedding, np.clip(1.0 - ce @ t.embedding.astype(np.float64), 0, 2),
                                  np.nan)
    ok = np.isfinite(app)
    if minmax and ok.any():
        app[ok] = _minmax(app[ok])
    cost = np.where(ok, w * np.where(ok, app, 0.0) + (1.0 - w) * ground, ground)
    bad = (dist > max_distance) | (cost > config.hungarian_max_cost)
    return np.where(bad, INADMISSIBLE, cost)


def hungarian_match(tracks: list[Track], obs: Observations, groups: list[IntArray], config: MTMCConfig,
                    max_distance: float) -> tuple[list[tuple[Track, IntArray]], list[IntArray], list[int]]:
    """Returns ``(matches, leftover groups, unmatched track indices)``."""
    if not tracks or not groups:
        return [], list(groups), list(range(len(tracks)))
    return assign_admissible(combined_cost(tracks, pool_clusters(obs, groups), config, max_distance), tracks, groups)


class HungarianAssociator(StagedAssociator):
    """The baseline temporal association (``mtmc.temporal = "hungarian"``)."""

    def match(self, tracks: list[Track], obs: Observations, groups: list[IntArray], tentative: bool
              ) -> tuple[list[tuple[Track, IntArray]], list[IntArray], list[int]]:
        gate = self.config.hungarian_tentative_max_distance if tentative else self.config.hungarian_max_distance
        return hungarian_match(tracks, obs, groups, self.config, gate)
