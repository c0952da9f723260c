"""Ray casting primitives against hand-computed hits, projected rectangles, depth quantisation and noise."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mtmc3d.geometry.camera import Camera
from mtmc3d.sim.bodies import BOX, CAP, VCAP, Prim
from mtmc3d.sim.render import Rays, depth_to_mm, intersect, project_rect

# camera at (0, -10, 1) looking along +y, horizontal: the image centre ray is the world +y axis at z = 1
CAM = Camera.look_at("Camera", [0.0, -10.0, 1.0], [0.0, 0.0, 1.0], width=65, height=33, hfov_deg=60.0)
RAYS = Rays.of(CAM)
C = (16, 32)  # the pixel whose centre lies on the optical axis: (row 16, col 32) -> (32.5, 16.5)


def _centre_depth(prim: Prim) -> float:
    t = intersect(prim, RAYS.origin, RAYS.dx, RAYS.dy, RAYS.dz)
    return float(t[C])


@pytest.mark.parametrize("prim,expected", [
    (Prim(BOX, (0.0, 0.0, 1.0, 0.0, 0.5, 0.5, 0.5), (0, 0, 0)), 9.5),            # face at y = -0.5
    (Prim(BOX, (0.0, 0.0, 1.0, math.pi / 4, 0.5, 0.5, 0.5), (0, 0, 0)), 10 - 0.5 * math.sqrt(2)),  # edge on
    (Prim(VCAP, (0.0, 2.0, 0.0, 0.3, 0.3, 1.0, 1.0, 0.3), (0, 0, 0)), 11.7),    # sphere r 0.3 at (0, 2, 1)
    (Prim(VCAP, (0.0, 0.0, 0.0, 0.2, 0.4, 0.0, 2.0, 0.1), (0, 0, 0)), 9.6),     # elliptic: b = 0.4 along y
    (Prim(VCAP, (0.0, 0.0, math.pi / 2, 0.2, 0.4, 0.0, 2.0, 0.1), (0, 0, 0)), 9.8),  # rotated: a along y
    (Prim(CAP, (0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.25), (0, 0, 0)), 9.75),          # vertical round capsule
    (Prim(CAP, (-1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.25), (0, 0, 0)), 10.75),        # horizontal capsule
    (Prim(BOX, (0.0, -12.0, 1.0, 0.0, 0.5, 0.5, 0.5), (0, 0, 0)), math.inf),     # behind the camera
    (Prim(BOX, (3.0, 0.0, 1.0, 0.0, 0.5, 0.5, 0.5), (0, 0, 0)), math.inf),       # off the ray
])
def test_centre_ray_hits(prim: Prim, expected: float) -> None:
    assert _centre_depth(prim) == pytest.approx(expected, abs=1e-4)


@pytest.mark.parametrize("prim", [
    Prim(BOX, (0.5, 0.0, 1.2, 0.4, 0.6, 0.3, 0.9), (0, 0, 0)),
    Prim(VCAP, (-0.5, -3.0, 1.0, 0.3, 0.2, 0.4, 1.4, 0.2), (0, 0, 0)),
    Prim(CAP, (-1.0, -2.0, 0.3, 0.8, -1.0, 1.7, 0.15), (0, 0, 0)),
    Prim(BOX, (0.0, -10.0, 1.0, 0.0, 0.4, 0.4, 0.4), (0, 0, 0)),                 # camera centre inside: no hit
    Prim(BOX, (0.0, -9.6, 1.0, 0.3, 3.0, 0.5, 2.0), (0, 0, 0)),                  # straddles the near plane
])
def test_hits_lie_inside_projected_rect(prim: Prim) -> None:
    t = intersect(prim, RAYS.origin, RAYS.dx, RAYS.dy, RAYS.dz)
    rows, cols = np.nonzero(np.isfinite(t))
    r = project_rect(CAM, prim.corners())
    if len(rows) == 0:
        return
    assert r is not None
    assert rows.min() >= r[0] and rows.max() < r[1] and cols.min() >= r[2] and cols.max() < r[3]


def test_float32_boxes_match_float64() -> None:
    prim = Prim(BOX, (0.2, 0.0, 1.1, 0.7, 0.6, 0.3, 0.9), (0, 0, 0))
    t64 = intersect(prim, RAYS.origin, RAYS.dx, RAYS.dy, RAYS.dz)
    t32 = intersect(prim, RAYS.origin, *RAYS.f32)
    ok = np.isfinite(t64) & np.isfinite(t32)
    assert ok.sum() > 20
    np.testing.assert_allclose(t32[ok], t64[ok], atol=1e-4)


@pytest.mark.parametrize("metres,mm", [([0.0], [0]), ([np.inf], [0]), ([1.2344], [1234]), ([1.2346], [1235]),
                                       ([65.0], [65000]), ([66.0], [0]), ([], [])])
def test_depth_to_mm(metres: list, mm: list) -> None:
    out = depth_to_mm(np.array(metres, dtype=np.float32), 65.0)
    assert out.dtype == np.uint16 and out.tolist() == mm


def test_depth_noise_and_holes(tmp_path: Path) -> None:
    from mtmc3d.io.depth import DepthReader
    from mtmc3d.sim.generate import generate_scene, preset_config

    base = {"num_cameras": 1, "num_frames": 2, "width": 320, "height": 180, "video": False, "detections": False,
            "masks": False}
    clean = generate_scene(tmp_path / "a", preset_config("tiny", **base))
    noisy = generate_scene(tmp_path / "b", preset_config("tiny", **base, depth_noise=0.01,
                                                          depth_hole_fraction=0.05, depth_hole_size=4))
    with DepthReader(clean / "depth_maps" / "Camera.h5") as a, DepthReader(noisy / "depth_maps" / "Camera.h5") as b:
        za, zb = a.read_raw(1).astype(float), b.read_raw(1).astype(float)
    both = (za > 0) & (zb > 0)
    rel = zb[both] / za[both] - 1
    assert 0.007 < rel.std() < 0.013
    holes = (za > 0) & (zb == 0)
    assert 0.02 < holes.mean() < 0.08


@pytest.mark.parametrize("shape", [(1, 1), (37, 300), (256, 256), (300, 513)])
def test_static_chunk_writers_round_trip(tmp_path: Path, shape: tuple[int, int]) -> None:
    from mtmc3d.io.depth import DepthReader
    from mtmc3d.io.masks import MaskReader
    from mtmc3d.sim.h5chunks import StaticChunkDepthWriter, StaticChunkMaskWriter

    rng = np.random.default_rng(0)
    ref = rng.integers(0, 65535, shape).astype(np.uint16)
    frames = [ref, ref.copy(), rng.integers(0, 65535, shape).astype(np.uint16)]
    frames[1][: shape[0] // 2, : shape[1] // 3] = 7  # partly changed
    with StaticChunkDepthWriter(tmp_path / "d.h5", level=1, chunk=128, reference=ref) as w:
        for f, a in enumerate(frames):
            w.write(f, a)
    masks = [np.zeros(shape, np.uint16), (frames[2] % 5).astype(np.uint16)]
    with StaticChunkMaskWriter(tmp_path / "m.h5", level=1, chunk=128, shape=shape) as w:
        for f, a in enumerate(masks):
            w.write(f, a)
    with DepthReader(tmp_path / "d.h5") as r:
        assert r.frames == [0, 1, 2]
        for f, a in enumerate(frames):
            np.testing.assert_array_equal(r.read_raw(f), a)
        np.testing.assert_array_equal(r.read_raw(1, roi=(2, 1, 40, 30)), frames[1][1:30, 2:40])
    with MaskReader(tmp_path / "m.h5") as r:
        for f, a in enumerate(masks):
            np.testing.assert_array_equal(r.read(f), a)
