"""Spatial association: constrained agglomerative clustering, per-class metrics, foot points."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform

from mtmc3d.core.errors import ConfigError, SceneFormatError
from mtmc3d.core.types import Detections, class_id
from mtmc3d.geometry.camera import Camera
from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.footpoint import foot_pixels, ground_points
from mtmc3d.mtmc.observations import Observations
from mtmc3d.mtmc.spatial import cluster, constrained_agglomerative, pair_distances


def partition(labels: np.ndarray) -> set[frozenset[int]]:
    return {frozenset(np.flatnonzero(labels == k).tolist()) for k in np.unique(labels)}


def obs_of(rows: list[tuple[int, int, tuple[float, float], np.ndarray | None]], cls: int = 0) -> Observations:
    """Observations from ``(camera, local id, (x, y), embedding or None)``."""
    n = len(rows)
    if n == 0:
        return Observations.empty()
    has = np.array([r[3] is not None for r in rows])
    emb = None
    if has.any():
        dim = next(r[3] for r in rows if r[3] is not None).shape[0]
        emb = np.stack([np.zeros(dim, np.float32) if r[3] is None else r[3] for r in rows]).astype(np.float32)
    return Observations(camera=np.array([r[0] for r in rows]), row=np.arange(n),
                        local_id=np.array([r[1] for r in rows]),
                        class_id=np.full(n, cls), score=np.ones(n), xy=np.array([r[2] for r in rows], float),
                        embedding=emb, has_embedding=has)


def unit(*v: float) -> np.ndarray:
    a = np.array(v, dtype=np.float32)
    return a / np.linalg.norm(a)


# ------------------------------------------------------------------------------------------------ clustering
@pytest.mark.parametrize("method", ["complete", "average", "single"])
@pytest.mark.parametrize("seed", range(6))
def test_unconstrained_clustering_equals_scipy(method, seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 25))
    pts = rng.uniform(0, 10, (n, 2))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    cut = float(rng.uniform(0.5, 4.0))
    ours = constrained_agglomerative(d, np.eye(n, dtype=bool), cut, method)
    ref = fcluster(linkage(squareform(d, checks=False), method=method), t=cut, criterion="distance")
    assert partition(ours) == partition(ref)


@pytest.mark.parametrize("method", ["complete", "average", "single"])
@pytest.mark.parametrize("seed", range(6))
def test_cannot_link_constraints_are_exact(method, seed):
    rng = np.random.default_rng(100 + seed)
    n = 30
    pts = rng.uniform(0, 4, (n, 2))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    cam = rng.integers(0, 5, n)
    forb = cam[:, None] == cam[None, :]
    lab = constrained_agglomerative(d, forb, 3.0, method)
    for k in np.unique(lab):
        members = np.flatnonzero(lab == k)
        assert len(set(cam[members].tolist())) == members.size
        if method == "complete":
            assert d[np.ix_(members, members)].max() <= 3.0
    # maximal: every pair of clusters is either constrained apart or farther than the cut under the linkage
    link = {"complete": np.max, "average": np.mean, "single": np.min}[method]
    ks = np.unique(lab)
    for i in ks:
        for j in ks[ks > i]:
            a, b = np.flatnonzero(lab == i), np.flatnonzero(lab == j)
            assert forb[np.ix_(a, b)].any() or link(d[np.ix_(a, b)]) > 3.0


@pytest.mark.parametrize("n", [0, 1])
def test_clustering_trivial_sizes(n):
    lab = constrained_agglomerative(np.zeros((n, n)), np.eye(n, dtype=bool), 1.0, "complete")
    assert lab.tolist() == list(range(n))


def test_labels_are_numbered_by_first_member():
    d = np.array([[0, 5, 0.1], [5, 0, 5], [0.1, 5, 0]], dtype=float)
    assert constrained_agglomerative(d, np.eye(3, dtype=bool), 1.0, "complete").tolist() == [0, 1, 0]


# ------------------------------------------------------------------------------------------------ metrics
def test_same_camera_never_clustered_even_when_identical():
    e = unit(1, 0, 0)
    cl = cluster(obs_of([(0, 1, (0, 0), e), (0, 2, (0, 0), e), (1, 3, (0, 0), e)]), MTMCConfig())
    assert len(cl) == 2 and cl.size.tolist() == [2, 1]


def test_pedestrians_cluster_by_appearance_under_the_ground_constraint():
    a, b = unit(1, 0, 0), unit(0, 1, 0)
    rows = [(0, 1, (0, 0), a), (1, 1, (0.5, 0), a), (2, 1, (0.2, 0), b),   # b is near but looks different
            (3, 1, (5, 0), a)]                                              # a-look-alike, 5 m away
    cl = cluster(obs_of(rows), MTMCConfig())
    assert partition(cl.label) == {frozenset({0, 1}), frozenset({2}), frozenset({3})}
    assert np.allclose(cl.centroid[0], [0.25, 0])
    assert np.allclose(cl.embedding[0], a)


def test_other_classes_cluster_by_ground_distance_and_appearance_constraint():
    fork = class_id("Forklift")
    a, b = unit(1, 0, 0), unit(0, 1, 0)
    c = MTMCConfig()
    rows = [(0, 1, (0, 0), a), (1, 1, (1.5, 0), a), (2, 1, (0.5, 0), b), (3, 1, (9, 0), a)]
    cl = cluster(obs_of(rows, cls=fork), c)
    # 1.5 m <= ground_cut[Forklift] = 2 m; the differently looking one is cut off by max_appearance_distance
    assert partition(cl.label) == {frozenset({0, 1}), frozenset({2}), frozenset({3})}
    assert cl.class_id.tolist() == [fork] * 3


def test_missing_embeddings_fall_back_to_ground_distance():
    rows = [(0, 1, (0, 0), None), (1, 1, (0.5, 0), None), (2, 1, (3.0, 0), None)]
    cl = cluster(obs_of(rows), MTMCConfig())
    assert partition(cl.label) == {frozenset({0, 1}), frozenset({2})}
    assert cl.embedding is None and not cl.has_embedding.any()
    d, _forb, cut = pair_distances(obs_of(rows), 0, MTMCConfig())
    assert cut == MTMCConfig().appearance_cut
    assert d[0, 1] == pytest.approx(0.5 * MTMCConfig().appearance_cut / MTMCConfig().ground_cut[0])


def test_mixed_embeddings_cluster_consistently():
    a = unit(1, 0, 0)
    rows = [(0, 1, (0, 0), a), (1, 1, (0.3, 0), None), (2, 1, (0.1, 0), a)]
    cl = cluster(obs_of(rows), MTMCConfig())
    assert len(cl) == 1 and cl.has_embedding.tolist() == [True]


def test_classes_are_clustered_separately():
    e = unit(1, 0, 0)
    o1 = obs_of([(0, 1, (0, 0), e)], cls=0)
    o2 = obs_of([(1, 2, (0, 0), e)], cls=class_id("NovaCarter"))
    obs = Observations(*(np.concatenate([getattr(o1, f), getattr(o2, f)]) for f in
                         ("camera", "row", "local_id", "class_id", "score", "xy", "embedding", "has_embedding")))
    cl = cluster(obs, MTMCConfig())
    assert len(cl) == 2 and sorted(cl.class_id.tolist()) == [0, 2]


def test_empty_frame():
    cl = cluster(Observations.empty(), MTMCConfig())
    assert len(cl) == 0 and cl.label.shape == (0,)


# ------------------------------------------------------------------------------------------------ config
@pytest.mark.parametrize("kw", [dict(temporal="greedy"), dict(appearance_cut=0.0), dict(confirm_hits=0),
                                dict(ground_cut=(1.0,) * 5), dict(ankle_indices=(10,)),
                                dict(ground_cut=(5.0,) * 6), dict(linkage="ward"),
                                dict(lost_cascade_seconds=(1.0, 0.5)), dict(lost_cascade_seconds=(-1.0,))])
def test_bad_config_is_rejected(kw):
    with pytest.raises(ConfigError):
        MTMCConfig(**kw)


def test_default_config_is_the_paper_setting():
    c = MTMCConfig()
    assert c.temporal == "consistency+split" and c.split and c.ankle_indices == (10, 11)
    assert not MTMCConfig(temporal="consistency").split


# ------------------------------------------------------------------------------------------------ foot points
def dets_with_kpts(kpt_conf: tuple[float, float] | None, cls: int = 0, ankle_xy=((48, 95), (52, 96))) -> Detections:
    xyxy = np.array([[40.0, 0.0, 60.0, 100.0]])
    kp = None
    if kpt_conf is not None:
        kp = np.zeros((1, 14, 3), np.float32)
        kp[0, 10] = (*ankle_xy[0], kpt_conf[0])
        kp[0, 11] = (*ankle_xy[1], kpt_conf[1])
    return Detections(xyxy=xyxy, score=np.ones(1), class_id=np.array([cls]), keypoints=kp, track_id=np.array([1]))


@pytest.mark.parametrize("conf,cls,want,used", [
    (None, 0, (50, 100), False),           # no keypoints: bottom centre
    ((0.9, 0.9), 0, (50, 95.5), True),      # both ankles
    ((0.9, 0.1), 0, (48, 95), True),        # one confident ankle
    ((0.2, 0.1), 0, (50, 100), False),      # not confident
    ((0.9, 0.9), 1, (50, 100), False),      # forklift: never ankles
    ((0.9, 0.9), 5, (50, 95.5), True),      # AgilityDigit has legs
])
def test_foot_pixel_choice(conf, cls, want, used):
    uv, u = foot_pixels(dets_with_kpts(conf, cls), MTMCConfig())
    assert np.allclose(uv[0], want) and bool(u[0]) is used


def test_ankles_outside_the_box_and_min_count():
    uv, u = foot_pixels(dets_with_kpts((0.9, 0.9), ankle_xy=((48, 95), (300, 96))), MTMCConfig())
    assert np.allclose(uv[0], (48, 95))
    uv, u = foot_pixels(dets_with_kpts((0.9, 0.1)), MTMCConfig(ankle_min_count=2))
    assert not u[0] and np.allclose(uv[0], (50, 100))


def test_ankle_indices_beyond_keypoints_raise():
    with pytest.raises(SceneFormatError, match="ankle index"):
        foot_pixels(dets_with_kpts((0.9, 0.9)), MTMCConfig(ankle_indices=(10, 20)), camera="Camera_01")


def test_ground_points_invert_the_projection():
    cam = Camera.look_at("Camera", [8, -3, 5], [0, 0, 0], width=1280, height=720)
    xy = np.array([[0.0, 0.0], [1.5, -0.5], [-2.0, 1.0]])
    uv = cam.project_ground(xy)
    d = Detections(xyxy=np.column_stack([uv[:, 0] - 10, uv[:, 1] - 80, uv[:, 0] + 10, uv[:, 1]]),
                   score=np.ones(3), class_id=np.array([1, 1, 1]), track_id=np.arange(3))
    got, used = ground_points(d, cam, MTMCConfig())
    assert np.allclose(got, xy, atol=1e-6) and not used.any()
    empty, _ = ground_points(Detections.empty(with_track_id=True), cam, MTMCConfig())
    assert empty.shape == (0, 2)


@pytest.mark.parametrize("same_place", [0.0, 0.3])
def test_views_at_the_same_place_cluster_whatever_their_appearance(same_place):
    """Two cameras' views of one person 0.1 m apart whose (weak) descriptors disagree: with
    ``same_place_distance`` they are one cluster; with 0 (paper) appearance keeps them apart."""
    a, b, c = unit(1, 0, 0), unit(0, 1, 0), unit(0, 0, 1)
    rows = [(0, 1, (0.0, 0.0), a), (1, 1, (0.1, 0.0), b), (2, 1, (0.8, 0.0), c)]
    cl = cluster(obs_of(rows), MTMCConfig(same_place_distance=same_place))
    if same_place:
        assert partition(cl.label) == {frozenset({0, 1}), frozenset({2})}  # 0.7 m away: appearance decides
    else:
        assert partition(cl.label) == {frozenset({0}), frozenset({1}), frozenset({2})}
