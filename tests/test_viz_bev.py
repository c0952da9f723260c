"""Bird's-eye views: trajectory segments, camera fields of view, PNG figures on map / world axes, videos."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from mtmc3d.geometry.camera import Camera
from mtmc3d.io.calibration import MapInfo
from mtmc3d.io.ground_truth import read_ground_truth
from mtmc3d.io.scene import Scene
from mtmc3d.io.submission import BoxTable
from mtmc3d.io.video import VideoReader
from mtmc3d.viz.bev import (
    bev_figure,
    bev_video,
    camera_floor_fov,
    draw_bev_frame,
    save_bev_png,
    trajectory_runs,
    trajectory_segments,
    video_canvas,
)
from mtmc3d.viz.common import id_colours
from mtmc3d.viz.config import VizConfig
from scene_factory import make_scene


def rows(spec) -> BoxTable:
    """spec: list of (class, id, frame, x, y)."""
    a = np.array(spec, float).reshape(-1, 5)
    n = len(a)
    return BoxTable(np.zeros(n, int), a[:, 0].astype(int), a[:, 1].astype(int), a[:, 2].astype(int),
                    np.column_stack([a[:, 3], a[:, 4], np.full(n, 0.9)]), np.tile([0.6, 0.5, 1.8], (n, 1)),
                    np.zeros(n))


@pytest.mark.parametrize("spec, max_gap, expected", [
    ([], 5, []),
    ([(0, 1, 0, 0, 0)], 5, []),
    ([(0, 1, 1, 1, 0), (0, 1, 0, 0, 0), (0, 1, 2, 2, 0)], 5, [((0, 0), (1, 0), 1), ((1, 0), (2, 0), 1)]),
    ([(0, 1, 0, 0, 0), (0, 1, 10, 5, 0)], 5, []),  # gap of 10 frames > 5: no jump drawn
    ([(0, 1, 0, 0, 0), (1, 1, 1, 3, 3)], 5, []),  # same id, other class: another track
    ([(0, 2, 0, 0, 0), (0, 1, 0, 9, 9), (0, 2, 1, 0, 1), (0, 1, 1, 9, 8)], 5,
     [((9, 9), (9, 8), 1), ((0, 0), (0, 1), 2)]),
])
def test_trajectory_segments(spec, max_gap, expected):
    seg, ids = trajectory_segments(rows(spec), max_gap)
    assert seg.shape == (len(expected), 2, 2) and ids.shape == (len(expected),)
    got = sorted((tuple(s[0]), tuple(s[1]), int(i)) for s, i in zip(seg.tolist(), ids.tolist(), strict=True))
    assert got == sorted(expected)


def test_camera_floor_fov_is_within_range_and_contains_the_view_centre():
    cam = Camera.look_at("Camera", (0.0, 0.0, 4.0), (6.0, 0.0, 0.0), width=160, height=90)
    fov = camera_floor_fov(cam, range_m=10.0)
    assert fov.shape == (48, 2)
    assert (np.linalg.norm(fov - cam.centre[:2], axis=1) <= 10.0 + 1e-9).all()
    assert MplPath(fov).contains_point((6.0, 0.0)) and not MplPath(fov).contains_point((-3.0, 0.0))


def test_id_colours_are_deterministic_and_distinct():
    a = id_colours(np.arange(-1, 50))
    assert a.dtype == np.uint8 and a.shape == (51, 3)
    assert np.array_equal(a, id_colours(np.arange(-1, 50)))
    assert (a[0] == 160).all()
    assert len({tuple(c) for c in a[1:].tolist()}) == 50
    assert np.array_equal(id_colours([7]), id_colours(np.array([3, 7]))[1:])


def png_size(path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


@pytest.fixture()
def scene_pair(tmp_path):
    root = make_scene(tmp_path / "scene", frames=12)
    gt = read_ground_truth(root / "ground_truth.json").to_table(3)
    rng = np.random.default_rng(5)
    pred = BoxTable(gt.scene_id, gt.class_id, gt.object_id + 20, gt.frame,
                    gt.centre + rng.normal(0, 0.1, gt.centre.shape), gt.size, gt.yaw)
    return root, gt, pred


@pytest.mark.slow
@pytest.mark.parametrize("with_map", [False, True])
@pytest.mark.parametrize("layout, with_gt, panels", [("side", True, 2), ("side", False, 1), ("overlay", True, 1)])
def test_bev_png(scene_pair, tmp_path, with_map, layout, with_gt, panels):
    root, gt, pred = scene_pair
    if with_map:
        cv2.imwrite(str(root / "map.png"), np.full((240, 320, 3), 200, np.uint8))
    scene = Scene.open(root)
    cfg = VizConfig(panel_inches=3.0, dpi=50)
    out = save_bev_png(tmp_path / "bev.png", scene, pred, gt if with_gt else None, layout=layout, frame=5,
                       config=cfg)
    w, _ = png_size(out)
    assert w == panels * 3 * 50


@pytest.mark.slow
def test_bev_png_is_deterministic_and_handles_empty_tables(scene_pair, tmp_path):
    root, gt, pred = scene_pair
    scene = Scene.open(root)
    cfg = VizConfig(panel_inches=3.0, dpi=50)
    a = save_bev_png(tmp_path / "a.png", scene, pred, gt, config=cfg).read_bytes()
    b = save_bev_png(tmp_path / "b.png", scene, pred, gt, config=cfg).read_bytes()
    assert a == b
    save_bev_png(tmp_path / "empty.png", scene, BoxTable.empty(), BoxTable.empty(), config=cfg)
    save_bev_png(tmp_path / "none.png", None, BoxTable.empty(), config=cfg)
    fig = bev_figure(None, None, gt)  # GT alone
    assert len(fig.axes) == 1 and fig.axes[0].get_title().startswith("ground truth: 3 ids")


def test_bev_figure_axes_are_world_metres_over_the_map(scene_pair):
    root, _, pred = scene_pair
    cv2.imwrite(str(root / "map.png"), np.full((240, 320, 3), 200, np.uint8))
    scene = Scene.open(root)
    assert scene.map_info == MapInfo(scale=20.0, tx=1.0, ty=1.0)
    ax = bev_figure(scene, pred, None).axes[0]
    assert ax.get_xlabel() == "world x (m)" and ax.get_ylabel() == "world y (m)"
    # the map (320 x 240 px at 20 px/m, origin 1 m inside) spans x -1..15 m, y -1..11 m
    assert np.allclose(ax.images[0].get_extent(), (-1.0, 15.0, -1.0, 11.0))
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert x0 <= -1.0 and x1 >= 15.0 and y0 <= -1.0 and y1 >= 11.0  # the whole map, grown for the cameras
    assert y1 > y0  # y up


def test_draw_bev_frame_places_footprints_by_world_to_map(scene_pair):
    root, _, _ = scene_pair
    cv2.imwrite(str(root / "map.png"), np.full((240, 320, 3), 255, np.uint8))
    scene = Scene.open(root)
    cfg = VizConfig(fill_alpha=1.0, font_scale=0.0, min_video_width=320, max_video_width=320)
    t = BoxTable(np.zeros(1, int), np.ones(1, int), np.array([4]), np.array([0]), np.array([[5.0, 4.0, 1.2]]),
                 np.array([[2.0, 3.0, 2.4]]), np.zeros(1))
    canvas = video_canvas(scene, [t], cfg, cameras=False)
    img = draw_bev_frame(canvas, t, 0, None, cfg)
    assert img.shape == (240, 320, 3)
    # world (5, 4) -> map px ((5 + 1) * 20, 240 - (4 + 1) * 20) = (120, 140); look 10 px left of the heading tick
    assert np.abs(img[140 + 10, 120 - 10].astype(int) - id_colours([4])[0]).max() <= 2
    # the footprint spans w = 2 m (40 px) along x and l = 3 m (60 px) along y
    assert (img[140, 120 - 15] != 255).any() and (img[140, 120 - 25] == 255).all()
    assert (img[140 + 25, 120 - 10] != 255).any() and (img[140 + 35, 120 - 10] == 255).all()


@pytest.mark.slow
@pytest.mark.parametrize("with_map", [False, True])
def test_bev_video(scene_pair, tmp_path, with_map):
    root, gt, pred = scene_pair
    if with_map:
        cv2.imwrite(str(root / "map.png"), np.full((161, 321, 3), 220, np.uint8))  # odd size: padded to even
    scene = Scene.open(root)
    out = bev_video(scene, pred, tmp_path / "v" / "bev.mp4", gt=gt, config=VizConfig(min_video_width=321))
    assert out.stat().st_size > 0
    with VideoReader(out) as r:
        assert r.frame_count == 12
        w, h = r.size
        assert w % 2 == 0 and h % 2 == 0
        if with_map:
            assert (w, h) == (322, 162)


def test_bev_video_without_frames_fails_clearly(tmp_path):
    from mtmc3d.core.errors import SceneFormatError

    with pytest.raises(SceneFormatError, match="no frames"):
        bev_video(None, BoxTable.empty(), tmp_path / "x.mp4")
    assert not (tmp_path / "x.mp4").exists()


@pytest.mark.parametrize("spec, max_gap, expected", [
    ([], 5, []),
    ([(0, 1, 0, 0, 0)], 5, []),
    ([(0, 1, 1, 1, 0), (0, 1, 0, 0, 0), (0, 1, 2, 2, 0)], 5, [([(0, 0), (1, 0), (2, 0)], 1)]),
    ([(0, 1, 0, 0, 0), (0, 1, 1, 1, 0), (0, 1, 10, 5, 0), (0, 1, 11, 6, 0), (0, 1, 20, 7, 7)], 5,
     [([(0, 0), (1, 0)], 1), ([(5, 0), (6, 0)], 1)]),  # split at the gaps, a lone last row is dropped
    ([(0, 2, 0, 0, 0), (0, 1, 0, 9, 9), (0, 2, 1, 0, 1), (0, 1, 1, 9, 8)], 5,
     [([(9, 9), (9, 8)], 1), ([(0, 0), (0, 1)], 2)]),
])
def test_trajectory_runs(spec, max_gap, expected):
    runs, ids = trajectory_runs(rows(spec), max_gap)
    got = sorted(([tuple(p) for p in r.tolist()], int(i)) for r, i in zip(runs, ids.tolist(), strict=True))
    assert got == sorted(expected)


def test_bev_figure_footprints_are_at_the_world_corners(scene_pair):
    from matplotlib.collections import PolyCollection

    from mtmc3d.geometry.boxes import corners_bev

    root, gt, _ = scene_pair
    cv2.imwrite(str(root / "map.png"), np.full((240, 320, 3), 200, np.uint8))
    scene = Scene.open(root)
    ax = bev_figure(scene, gt, None, frame=4, cameras=False).axes[0]
    polys = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(polys) == 1
    got = np.array([p.vertices[:4] for p in polys[0].get_paths()])
    rows4 = gt[gt.frame == 4]
    want = corners_bev(rows4.centre[:, :2], rows4.size[:, :2], rows4.yaw).reshape(-1, 4, 2)
    assert got.shape == want.shape and np.allclose(got, want)


def _switch_and_teleport() -> tuple[BoxTable, BoxTable]:
    """GT objects 1 (x = 0) and 2 (x = 5) over frames 0-9. Prediction: id 10 on object 1 for frames 0-4, id 11
    on it for 5-9 (an id switch at frame 5), id 20 on object 2 for frames 0-4 that jumps to x = 40 at frame 5."""
    gt = rows([(0, 1, f, 0.0, 0.0) for f in range(10)] + [(0, 2, f, 5.0, 0.0) for f in range(10)])
    pred = rows([(0, 10 if f < 5 else 11, f, 0.0, 0.05) for f in range(10)]
                + [(0, 20, f, 5.0 if f < 5 else 40.0, 0.0) for f in range(6)])
    return gt, pred


def test_row_events_match_switches_and_teleports():
    from mtmc3d.eval.diagnose import row_events

    gt, pred = _switch_and_teleport()
    ev = row_events(gt, pred)
    assert ev.gt_object.tolist() == [1] * 10 + [2] * 5 + [-1]
    assert ev.switch_rows.tolist() == [5]  # id 11's first row
    assert ev.teleport_rows.tolist() == [15] and ev.teleport_from.tolist() == [14]


def test_bev_prediction_is_coloured_by_matched_gt_object_with_events_marked():
    from matplotlib.collections import LineCollection, PathCollection

    gt, pred = _switch_and_teleport()
    fig = bev_figure(None, pred, gt, frame=4, cameras=False)
    ax_pred = fig.axes[1]
    lines = next(c for c in ax_pred.collections if isinstance(c, LineCollection))
    colours = np.round(lines.get_colors()[:, :3] * 255).astype(int)
    want = id_colours([1] * 8 + [2] * 4 + [-1]).astype(int)  # per segment: its later row's GT object
    assert np.abs(np.sort(colours, axis=0) - np.sort(want, axis=0)).max() <= 1
    crosses = [c for c in ax_pred.collections if isinstance(c, PathCollection)]
    assert len(crosses) == 1 and np.allclose(crosses[0].get_offsets(), [[0.0, 0.05]])
    arrows = [t for t in ax_pred.texts if getattr(t, "arrow_patch", None) is not None]
    assert len(arrows) == 1 and np.allclose(arrows[0].xy, (40.0, 0.0))
    assert "1 id switch" in ax_pred.get_title() and "1 teleport" in ax_pred.get_title()
    own = bev_figure(None, pred, gt, frame=4, cameras=False, match=False).axes[1]  # by its own ids
    assert "switch" not in own.get_title()
