"""Spatial data association: cluster the observations of one frame into entities G_1..G_K.

Per class (paper, "Spatial Data Association"):

* distance: cosine distance ``1 - e_i . e_j`` of ReID embeddings for pedestrian classes
  (``pedestrian_metric = "cosine"``), Euclidean ground-plane distance for the other classes;
* constraints (cannot-link): ground distance above ``max_ground_distance[class]``, cosine distance above
  ``max_appearance_distance`` (when both rows have embeddings), and the same camera;
* agglomerative clustering with ``linkage`` up to the cut (``appearance_cut`` or ``ground_cut[class]``).

The constrained clustering is our own: the greedy merge loop (Lance-Williams updates of the linkage
distances) never merges two clusters that contain a cannot-link pair, for every linkage -- exact, not a
"large distance" approximation. It equals scipy's ``linkage`` + ``fcluster(criterion="distance")`` when there
are no constraints (tested). Because a merge at height <= cut needs at least one admissible pair with
distance <= cut, the problem first splits into the connected components of that graph and each component is
clustered alone.

Missing embeddings (explicit fall-back): a pedestrian pair without two embeddings is compared by ground
distance rescaled by ``appearance_cut / ground_cut[class]`` (so that the two cuts coincide) and the
appearance constraint is skipped for it.

Cost: O(N^2) for the distance matrices of N observations per class, plus O(c^3) worst case per component of
c observations (c is about the number of cameras seeing one object; a component that is an admissible clique
is one cluster without the loop). Speed: benchmarks/bench_mtmc.py, docs/benchmarks/mtmc.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import BoolArray, FloatArray, IntArray, is_pedestrian
from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.observations import Observations


@dataclass(frozen=True, eq=False)
class Clusters:
    """K clusters over N observations.

    Attributes:
        label: (N,) cluster index of each observation in ``0..K-1`` (clusters numbered by their first member).
        class_id: (K,) class of each cluster (clustering is per class).
        centroid: (K, 2) mean ground point of the members, world metres.
        embedding: (K, D) float32 mean member embedding, L2-normalised (zero rows where ``has_embedding`` is
            False); ``None`` when the observations have no embeddings.
        has_embedding: (K,) bool, at least one member had an embedding.
        size: (K,) number of members.
    """

    label: IntArray
    class_id: IntArray
    centroid: FloatArray
    embedding: npt.NDArray[np.float32] | None
    has_embedding: BoolArray
    size: IntArray

    def __len__(self) -> int:
        return int(self.size.shape[0])

    def members(self, k: int) -> IntArray:
        """Observation indices of cluster ``k``."""
        return np.flatnonzero(self.label == k)

    def groups(self) -> list[IntArray]:
        """Observation indices of every cluster, ``groups()[k] == members(k)``."""
        if len(self) == 0:
            return []
        order = np.argsort(self.label, kind="stable")
        return np.split(order, np.cumsum(self.size)[:-1])


def summarise(obs: Observations, label: IntArray, k: int | None = None) -> Clusters:
    """Centroid, mean embedding and class of each cluster of a labelling ``label`` (N,) in ``0..K-1``."""
    k = int(label.max()) + 1 if k is None else int(k)
    if len(obs) == 0 or k == 0:
        d = None if obs.embedding is None else np.zeros((0, obs.embedding.shape[1]), dtype=np.float32)
        return Clusters(np.zeros(len(obs), dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 2)), d,
                        np.zeros(0, dtype=bool), np.zeros(0, dtype=np.int64))
    size = np.bincount(label, minlength=k)
    centroid = np.stack([np.bincount(label, obs.xy[:, 0], k), np.bincount(label, obs.xy[:, 1], k)], axis=1)
    centroid /= np.maximum(size, 1)[:, None]
    cls = np.zeros(k, dtype=np.int64)
    cls[label[::-1]] = obs.class_id[::-1]  # the first member's class (all members share it)
    emb = None
    has = np.zeros(k, dtype=bool)
    if obs.embedding is not None:
        emb = np.zeros((k, obs.embedding.shape[1]), dtype=np.float64)
        sel = np.flatnonzero(obs.has_embedding)
        if sel.size:
            order = sel[np.argsort(label[sel], kind="stable")]
            lab = label[order]
            starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
            emb[lab[starts]] = np.add.reduceat(obs.embedding[order].astype(np.float64), starts, axis=0)
        norm = np.linalg.norm(emb, axis=1, keepdims=True)
        has = norm[:, 0] > 0
        np.divide(emb, norm, out=emb, where=norm > 0)
        emb = emb.astype(np.float32)
    return Clusters(label.astype(np.int64), cls, centroid, emb, has, size.astype(np.int64))


def pair_distances(obs: Observations, class_id: int, config: MTMCConfig) -> tuple[FloatArray, BoolArray, float]:
    """Distance matrix, cannot-link mask and cut for the observations of one class.

    Returns:
        ``(D (n, n), forbidden (n, n) bool, cut)``; D is in cosine units for the cosine metric, else metres.
    """
    dx = obs.xy[:, None, 0] - obs.xy[None, :, 0]
    dy = obs.xy[:, None, 1] - obs.xy[None, :, 1]
    ground = np.sqrt(dx * dx + dy * dy)
    forbidden = (obs.camera[:, None] == obs.camera[None, :]) | (ground > config.max_ground_distance[class_id])
    both = np.zeros_like(forbidden)
    app = None
    if obs.embedding is not None and np.any(obs.has_embedding):
        # appearance speaks for the pairs not at the same place (mtmc.same_place_distance)
        both = obs.has_embedding[:, None] & obs.has_embedding[None, :] & (ground >= config.same_place_distance)
        e = obs.embedding
        app = np.clip(1.0 - e @ e.T, 0.0, 2.0).astype(np.float64)
        forbidden |= both & (app > config.max_appearance_distance)
    ground_cut = config.ground_cut[class_id]
    if bool(is_pedestrian([class_id])[0]) and config.pedestrian_metric == "cosine":
        cut = config.appearance_cut
        scaled = ground * (cut / ground_cut)
        dist = scaled if app is None else np.where(both, app, scaled)
    else:
        cut, dist = ground_cut, ground
    np.fill_diagonal(forbidden, True)
    return dist, forbidden, float(cut)


def constrained_agglomerative(dist: FloatArray, forbidden: BoolArray, cut: float, linkage: str) -> IntArray:
    """Agglomerative clustering of n items with cannot-link constraints, merged while the linkage <= cut.

    Args:
        dist: (n, n) symmetric distances (finite).
        forbidden: (n, n) symmetric bool, True = the two items may never share a cluster (diagonal ignored).
        cut: merge height limit (inclusive).
        linkage: "complete", "average" or "single".

    Returns:
        (n,) labels ``0..K-1`` numbered by each cluster's first item.
    """
    n = dist.shape[0]
    labels = np.arange(n, dtype=np.int64)
    if n <= 1:
        return labels
    forb = forbidden.copy()
    np.fill_diagonal(forb, True)
    adj = (dist <= cut) & ~forb
    comp = connected_components(adj)
    # an admissible clique (no forbidden pair, every distance within the cut) is one cluster under every
    # linkage, labelled by its lowest item (the component's label): found for all components at once
    same = comp[:, None] == comp[None, :]
    size = np.bincount(comp, minlength=n)
    n_forb = np.bincount(comp, weights=np.count_nonzero(forb & same, axis=1), minlength=n)  # diagonal included
    with np.errstate(invalid="ignore"):
        far = ~(np.where(same, dist, -np.inf).max(axis=1) <= cut)  # (NaN counts as beyond the cut)
    n_far = np.bincount(comp, weights=far, minlength=n)
    clique = (size >= 2) & (n_forb == size) & (n_far == 0)
    labels = np.where(clique[comp], comp, labels)
    for c in np.flatnonzero((size >= 2) & ~clique).tolist():
        idx = np.flatnonzero(comp == c)
        d_sub, f_sub = dist[np.ix_(idx, idx)], forb[np.ix_(idx, idx)]
        sub = _merge_loop(d_sub.astype(np.float64), f_sub, cut, linkage)
        labels[idx] = idx[sub]
    # renumber 0..K-1 in order of first appearance
    _, first, inv = np.unique(labels, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))
    return order[inv].astype(np.int64)


def connected_components(adj: BoolArray) -> IntArray:
    """(n,) component label (the smallest member index) of each node of a symmetric dense (n, n) graph.

    Min-label propagation with pointer jumping: O(n^2) per round, rounds ~ log of the component diameter.
    (scipy's csgraph costs more in sparse-matrix set-up than this for the n <= a few hundred seen here.)
    """
    n = adj.shape[0]
    lab = np.arange(n)
    while True:
        nb = np.where(adj, lab[None, :], n).min(axis=1)
        new = np.minimum(lab, nb)
        new = new[new]
        if np.array_equal(new, lab):
            return lab
        lab = new


def _merge_loop(d: FloatArray, forb: BoolArray, cut: float, linkage: str) -> IntArray:
    """Greedy merges on one component; returns for each item the index of its cluster's representative."""
    n = d.shape[0]
    rep = np.arange(n)
    size = np.ones(n)
    alive = np.ones(n, dtype=bool)
    m = np.where(forb, np.inf, d)
    while True:
        flat = int(np.argmin(m))
        i, j = divmod(flat, n)
        if not m[i, j] <= cut:
            break
        if j < i:
            i, j = j, i
        if linkage == "complete":
            new = np.maximum(d[i], d[j])
        elif linkage == "single":
            new = np.minimum(d[i], d[j])
        else:
            new = (size[i] * d[i] + size[j] * d[j]) / (size[i] + size[j])
        f = forb[i] | forb[j]
        d[i, :] = new
        d[:, i] = new
        forb[i, :] = f
        forb[:, i] = f
        size[i] += size[j]
        rep[rep == j] = i
        alive[j] = False
        row = np.where(f | ~alive, np.inf, new)
        m[i, :] = row
        m[:, i] = row
        m[i, i] = np.inf
        m[j, :] = np.inf
        m[:, j] = np.inf
    return rep


def cluster(obs: Observations, config: MTMCConfig) -> Clusters:
    """Spatial association of one frame: per-class constrained clustering of the observations."""
    n = len(obs)
    label = np.full(n, -1, dtype=np.int64)
    offset = 0
    for c in np.unique(obs.class_id):
        idx = np.flatnonzero(obs.class_id == c)
        sub = obs.select(idx)
        dist, forb, cut = pair_distances(sub, int(c), config)
        lab = constrained_agglomerative(dist, forb, cut, config.linkage)
        label[idx] = lab + offset
        offset += int(lab.max()) + 1
    if n:
        _, first, inv = np.unique(label, return_index=True, return_inverse=True)
        label = np.argsort(np.argsort(first))[inv].astype(np.int64)
    return summarise(obs, label, offset)
