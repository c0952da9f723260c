"""Projected 3D box overlays: hand-computed edge pixels, near-plane and image clipping, videos, snapshots."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.geometry.boxes import corners_3d
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.calibration import write_calibration
from mtmc3d.io.scene import Scene
from mtmc3d.io.submission import BoxTable
from mtmc3d.io.video import VideoReader, VideoWriter
from mtmc3d.viz.common import BOX_EDGES, id_colours
from mtmc3d.viz.config import VizConfig
from mtmc3d.viz.overlay import clip_segments_to_rect, draw_boxes, project_box_edges, render_video, snapshot

W, H = 200, 100


def front_camera() -> Camera:
    """At (0, -10, 1) looking along +y: f = 100 px (90 deg hfov), image x = world x, image y = -world z."""
    return Camera.look_at("Camera", (0.0, -10.0, 1.0), (0.0, 0.0, 1.0), width=W, height=H, hfov_deg=90.0)


def table(centres, sizes, yaws, ids=None, classes=None, frame=0) -> BoxTable:
    c = np.asarray(centres, float).reshape(-1, 3)
    n = len(c)
    ids = np.arange(1, n + 1) if ids is None else np.asarray(ids)
    classes = np.zeros(n, int) if classes is None else np.asarray(classes)
    return BoxTable(np.zeros(n, int), classes, ids, np.full(n, frame), c, np.asarray(sizes, float).reshape(-1, 3),
                    np.asarray(yaws, float).reshape(-1))


def test_box_corners_follow_the_box_convention():
    # w = 2 along local X, l = 4 along local Y; yaw 90 deg turns local X onto world +y
    c = corners_3d([[1.0, 2.0, 1.5]], [[2.0, 4.0, 3.0]], [np.pi / 2])[0]
    assert c.shape == (8, 3)
    assert np.allclose(np.sort(np.unique(np.round(c[:, 0], 9))), [-1.0, 3.0])  # l = 4 now spans world x
    assert np.allclose(np.sort(np.unique(np.round(c[:, 1], 9))), [1.0, 3.0])  # w = 2 spans world y
    assert np.allclose(c[:4, 2], 0.0) and np.allclose(c[4:, 2], 3.0)
    assert np.allclose(c[:4, :2], c[4:, :2])
    # the 12 edges all have the length of one box dimension
    lengths = np.sort(np.linalg.norm(c[BOX_EDGES[:, 0]] - c[BOX_EDGES[:, 1]], axis=1))
    assert np.allclose(lengths, [2] * 4 + [3] * 4 + [4] * 4)


def test_projected_corners_are_the_hand_computed_pixels():
    cam = front_camera()
    seg, vis, depth = project_box_edges(cam, [[0.0, 0.0, 1.0]], [[2.0, 2.0, 2.0]], [0.0])
    assert seg.shape == (1, 12, 2, 2) and vis.all() and np.allclose(depth, 10.0)
    a, b = 100 / 9, 100 / 11  # front face (y = -1) at depth 9, back face at depth 11
    expected = {(100 + sx * a, 50 + sy * a) for sx in (-1, 1) for sy in (-1, 1)}
    expected |= {(100 + sx * b, 50 + sy * b) for sx in (-1, 1) for sy in (-1, 1)}
    got = seg.reshape(-1, 2)
    for p in got:
        assert min(np.hypot(p[0] - e[0], p[1] - e[1]) for e in expected) < 1e-9
    assert len({tuple(np.round(p, 6)) for p in got}) == 8


def test_edges_are_drawn_where_expected_and_nowhere_else():
    cam = front_camera()
    img = np.zeros((H, W, 3), np.uint8)
    t = table([[0.0, 0.0, 1.0]], [[2.0, 2.0, 2.0]], [0.0], ids=[7])
    out = draw_boxes(img, cam, t, config=VizConfig(font_scale=0.0, line_px=1))
    colour = id_colours([7])[0]
    a = 100 / 9
    on_edges = [(100, 50 + a), (100, 50 - a), (100 - a, 50), (100 + a, 50),  # front face mid-edges
                (100, 50 + 100 / 11), (100 - 100 / 11, 50)]  # back face mid-edges
    for u, v in on_edges:
        patch = out[int(round(v)) - 1:int(round(v)) + 2, int(round(u)) - 1:int(round(u)) + 2].reshape(-1, 3)
        assert (np.abs(patch.astype(int) - colour).sum(1) < 60).any(), (u, v)
    assert not out[45:56, 95:106].any()  # the middle of the box is not on any edge
    assert not out[:30].any() and not out[72:].any() and not out[:, :80].any()  # nothing far from the box
    assert not img.any()  # the input is not modified


def test_labels_name_the_id_and_class():
    cam = front_camera()
    out = draw_boxes(np.zeros((H, W, 3), np.uint8), cam, table([[0.0, 0.0, 1.0]], [[2.0, 2.0, 2.0]], [0.0],
                                                               classes=[1]))
    assert out[:36].any()  # the label sits above the box top (v = 38.9)


def test_box_around_the_camera_is_cut_at_the_near_plane_and_clipped_to_the_image():
    cam = Camera.look_at("Camera", (0.0, 0.0, 1.0), (0.0, 5.0, 1.0), width=W, height=H, hfov_deg=90.0)
    # x in [-0.5, 0.5], y in [-1, 1] (the camera sits inside the box), z in [0.75, 1.25]
    seg, vis, _ = project_box_edges(cam, [[0.0, 0.0, 1.0]], [[1.0, 2.0, 0.5]], [0.0], near=0.05)
    corners = corners_3d([[0.0, 0.0, 1.0]], [[1.0, 2.0, 0.5]], [0.0])[0]
    y0 = corners[BOX_EDGES[:, 0], 1]
    y1 = corners[BOX_EDGES[:, 1], 1]
    assert not vis[0][(y0 < 0) & (y1 < 0)].any()  # edges wholly behind the camera are dropped
    assert vis[0][(y0 > 0) & (y1 > 0)].all()  # the face in front (depth 1) is drawn
    pts = seg[0][vis[0]].reshape(-1, 2)
    assert (pts >= -1e-9).all() and (pts[:, 0] <= W + 1e-9).all() and (pts[:, 1] <= H + 1e-9).all()
    # the edge from the top-right front corner (u, v) = (150, 25) towards the camera leaves the image at (200, 0)
    k = np.flatnonzero((corners[BOX_EDGES[:, 0], 0] > 0) & (corners[BOX_EDGES[:, 0], 2] > 1) & (y0 != y1))[0]
    ends = {tuple(np.round(p, 6)) for p in seg[0, k]}
    assert vis[0, k] and ends == {(150.0, 25.0), (200.0, 0.0)}
    draw_boxes(np.zeros((H, W, 3), np.uint8), cam, table([[0.0, 0.0, 1.0]], [[1.0, 2.0, 0.5]], [0.0]))


def test_box_behind_the_camera_draws_nothing():
    cam = front_camera()
    out = draw_boxes(np.zeros((H, W, 3), np.uint8), cam, table([[0.0, -15.0, 1.0]], [[1.0, 1.0, 1.0]], [0.3]))
    assert not out.any()


@pytest.mark.parametrize("a, b, keep, ca, cb", [
    ((10, 10), (20, 20), True, (10, 10), (20, 20)),  # inside
    ((-10, 50), (300, 50), True, (0, 50), (200, 50)),  # across
    ((-10, -10), (-5, 150), False, None, None),  # left of the image
    ((50, 120), (150, 120), False, None, None),  # parallel, below
    ((50, 50), (50, 50), True, (50, 50), (50, 50)),  # a point inside
    ((np.nan, 0), (10, 10), False, None, None),  # not finite
])
def test_clip_segments_to_rect(a, b, keep, ca, cb):
    pa, pb, k = clip_segments_to_rect(np.array([a], float), np.array([b], float), W, H)
    assert bool(k[0]) == keep
    if keep:
        assert np.allclose(pa[0], ca) and np.allclose(pb[0], cb)


def test_clip_segments_empty():
    pa, pb, k = clip_segments_to_rect(np.zeros((0, 2)), np.zeros((0, 2)), W, H)
    assert pa.shape == (0, 2) and pb.shape == (0, 2) and k.shape == (0,)


def test_empty_table_leaves_the_frame_unchanged():
    img = np.full((H, W, 3), 40, np.uint8)
    assert np.array_equal(draw_boxes(img, front_camera(), BoxTable.empty()), img)


def test_frame_size_must_match_the_calibration():
    from mtmc3d.core.errors import SceneFormatError

    with pytest.raises(SceneFormatError, match="Camera"):
        draw_boxes(np.zeros((10, 10, 3), np.uint8), front_camera(), BoxTable.empty())


def make_scene(tmp_path, video_frames: int | None):
    cam = front_camera()
    write_calibration(tmp_path / "calibration.json", [cam])
    if video_frames:
        with VideoWriter(tmp_path / "videos" / "Camera.mp4", 10.0, (W, H)) as vw:
            for f in range(video_frames):
                vw.write(np.full((H, W, 3), 20 + 10 * f, np.uint8))
    return Scene.open(tmp_path)


def moving_table(frames: int) -> BoxTable:
    f = np.arange(frames)
    n = len(f)
    return BoxTable(np.zeros(n, int), np.zeros(n, int), np.ones(n, int), f,
                    np.column_stack([0.2 * f - 1, np.zeros(n), np.ones(n)]), np.tile([0.6, 0.5, 1.8], (n, 1)),
                    np.zeros(n))


def test_render_video_over_a_video(tmp_path):
    scene = make_scene(tmp_path, video_frames=6)
    t = moving_table(4)  # boxes on frames 0..3 only
    out = render_video(scene, t, "Camera", tmp_path / "out" / "render.mp4")
    assert out.is_file() and out.stat().st_size > 0
    with VideoReader(out) as r:
        assert r.frame_count == 6 and r.size == (W, H)
        frames = [r.read(f) for f in range(6)]
    plain = np.full((H, W, 3), 20 + 10 * 5, np.uint8)
    assert np.abs(frames[5].astype(int) - plain).max() < 25  # no box on the last frame
    assert np.abs(frames[2].astype(int) - frames[2][5, 5].astype(int)).max() > 100  # a box on frame 2


def test_render_video_and_snapshot_without_video(tmp_path):
    scene = make_scene(tmp_path, video_frames=None)
    t = moving_table(3)
    out = render_video(scene, t, "Camera", tmp_path / "render.mp4", frames=[1, 2])
    with VideoReader(out) as r:
        assert r.frame_count == 2 and r.size == (W, H)
    cfg = VizConfig(canvas_grey=77)
    img = snapshot(scene, t, "Camera", 1, gt=t, config=cfg)
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    assert (img[0, 0] == 77).all() and (img != 77).any()
    with pytest.raises(Exception, match="Camera_09"):
        snapshot(scene, t, "Camera_09", 0)


def test_snapshot_reads_the_video_frame(tmp_path):
    scene = make_scene(tmp_path, video_frames=3)
    img = snapshot(scene, BoxTable.empty(), "Camera", 2)
    assert abs(int(img[3, 3].mean()) - 40) < 10
