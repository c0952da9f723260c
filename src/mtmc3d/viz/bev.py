"""Bird's-eye views of 3D tracks: matplotlib figures (GT vs prediction) and per-frame OpenCV videos.

Coordinates: figures are always on world axes in metres (x right, y up), with ``map.png`` drawn underneath
when the scene has it and the calibration gives the map transform (:class:`mtmc3d.io.calibration.MapInfo`:
the image spans x in [-tx, W/s - tx], y in [-ty, H/s - ty]). Videos are drawn in map pixels
(``px = (x + tx) s``, ``py = H_map - (y + ty) s``), or on a white canvas with a 1 m grid at
``VizConfig.px_per_m`` without a map.

What is drawn: one trajectory line per (class, object id) in the id's colour (:func:`mtmc3d.viz.common.id_colours`),
broken where the id is missing for more than ``max_gap_frames``; the rotated footprints of the boxes of one
frame (filled, with a tick from the centre to the +X face showing the yaw, and the id); optionally the
cameras (a triangle at the centre and the floor area seen within ``frustum_range_m``). With ground truth,
figures colour the prediction by the GT object each row matches (:func:`mtmc3d.eval.diagnose.row_events`,
the matching of ``mtmc3d diagnose``; grey = unmatched), so a prediction in its object's colour is right and a
colour change along one track is that track taking over another object; id switches are marked with a red
cross and teleports with a magenta arrow from the track's previous position.

Cost: trajectories are one ``LineCollection`` of one polyline per track run (built with one lexsort,
O(N log N) for N rows), or of one segment per row pair when coloured by match; the match is the diagnose
matching, O(N log N) plus small Hungarians. Videos draw O(ids alive) polylines per frame (speed:
benchmarks/bench_viz.py, docs/benchmarks/viz.md).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import FloatArray
from mtmc3d.geometry.boxes import corners_bev
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.submission import BoxTable
from mtmc3d.viz.common import FrameIndex, frame_range, id_colours
from mtmc3d.viz.config import VizConfig
from mtmc3d.viz.plots import save_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mtmc3d.io.scene import Scene

LAYOUTS = ("side", "overlay")


# ------------------------------------------------------------------------------------------------ geometry
def _consecutive(table: BoxTable, max_gap: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.bool_]]:
    """``(order, ok)``: rows sorted by (class, id, frame), and for each sorted row after the first whether it
    continues the previous one (same class and id, at most ``max_gap`` frames later)."""
    order = np.lexsort((table.frame, table.object_id, table.class_id))
    c, i, f = table.class_id[order], table.object_id[order], table.frame[order]
    return order, (c[1:] == c[:-1]) & (i[1:] == i[:-1]) & (f[1:] - f[:-1] <= max_gap)


def trajectory_segments(table: BoxTable, max_gap: int) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """Consecutive-position segments of every (class, id) track.

    Returns ``(segments (S, 2, 2) world xy, object_id (S,))``: one segment between each pair of rows of the
    same (class, object id) that follow each other in frame order with a frame gap of at most ``max_gap``.
    Segment k ends at row ``order[1:][ok][k]`` of :func:`_consecutive`.
    """
    if len(table) < 2:
        return np.zeros((0, 2, 2)), np.zeros(0, np.int64)
    order, ok = _consecutive(table, max_gap)
    xy = table.centre[order, :2]
    seg = np.stack([xy[:-1][ok], xy[1:][ok]], axis=1)
    return seg, table.object_id[order][1:][ok]


def trajectory_runs(table: BoxTable, max_gap: int) -> tuple[list[FloatArray], npt.NDArray[np.int64]]:
    """The same tracks as :func:`trajectory_segments` as polylines: one (n_i, 2) world-xy array per run of
    consecutive rows (n_i >= 2) of one (class, id), and the run's object id. One path per run instead of one
    per segment keeps matplotlib fast on long sequences."""
    if len(table) < 2:
        return [], np.zeros(0, np.int64)
    order, ok = _consecutive(table, max_gap)
    starts = np.flatnonzero(np.concatenate([[True], ~ok]))
    ends = np.append(starts[1:], len(order))
    long_ = ends - starts >= 2
    xy = table.centre[order, :2]
    return [xy[a:b] for a, b in zip(starts[long_], ends[long_], strict=True)], table.object_id[order][starts[long_]]


def camera_floor_fov(camera: Camera, range_m: float, samples_per_side: int = 12) -> FloatArray:
    """(K, 2) world polygon of the floor (z = 0) seen by ``camera`` within ``range_m`` metres of it.

    Rays through the image border that meet the floor farther than ``range_m`` (or never) are cut at that
    horizontal distance. K = 4 * samples_per_side.
    """
    w, h = camera.width, camera.height
    s = np.linspace(0.0, 1.0, samples_per_side, endpoint=False)
    zero, one = np.zeros_like(s), np.ones_like(s)
    border = np.concatenate([np.stack([s * w, zero], 1), np.stack([one * w, s * h], 1),
                             np.stack([(1 - s) * w, one * h], 1), np.stack([zero, (1 - s) * h], 1)])
    d = camera.rays(border) @ camera.R  # world directions (R^T d, row-wise)
    c = camera.centre
    horiz = np.linalg.norm(d[:, :2], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(d[:, 2] < 0, -c[2] / d[:, 2], np.inf)
        t_range = np.where(horiz > 1e-12, range_m / horiz, np.inf)
    t = np.minimum(t_floor, t_range)
    t = np.where(np.isfinite(t), t, 0.0)
    return c[:2] + t[:, None] * d[:, :2]


@dataclass(frozen=True)
class _MapFrame:
    """World metres -> map pixels of a (possibly rescaled) map image."""

    image: npt.NDArray[np.uint8]
    map_info: Any
    map_height: int
    factor: float = 1.0

    def __call__(self, xy: npt.ArrayLike) -> FloatArray:
        px = self.map_info.world_to_map(np.asarray(xy, dtype=np.float64).reshape(-1, 2), self.map_height)
        return px * self.factor


def _map_frame(scene: Scene | None) -> _MapFrame | None:
    if scene is None or scene.map_info is None:
        return None
    img = scene.read_map()
    if img is None:
        return None
    return _MapFrame(img, scene.map_info, img.shape[0])


def _world_bounds(tables: list[BoxTable], cameras: list[Camera], margin: float) -> tuple[float, float, float, float]:
    pts = [t.centre[:, :2] for t in tables if len(t)] + [c.centre[None, :2] for c in cameras]
    if not pts:
        return -margin - 1, margin + 1, -margin - 1, margin + 1
    p = np.concatenate(pts)
    lo, hi = p.min(0) - margin, p.max(0) + margin
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def map_extent(mf: _MapFrame) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) world metres covered by the map image (its left, right, bottom and top edges)."""
    h, w = mf.image.shape[:2]
    (x0, y1), (x1, y0) = mf.map_info.map_to_world(np.array([[0.0, 0.0], [w, h]]), mf.map_height)
    return float(x0), float(x1), float(y0), float(y1)


# ------------------------------------------------------------------------------------------------ figures
def _draw_panel(ax: Any, table: BoxTable, frame: int | None, cfg: VizConfig, *, dashed: bool = False,
                mono: tuple[float, float, float] | None = None, labels: bool = True,
                colour_ids: npt.NDArray[np.int64] | None = None) -> None:
    """Trajectories and the footprints at ``frame`` of ``table``, in world metres. ``colour_ids`` (one per row)
    picks each row's colour instead of its own id (the GT object it matches; -1 grey)."""
    from matplotlib.collections import LineCollection, PolyCollection

    if colour_ids is not None:  # one segment per row pair, coloured by the later row's match
        seg, _ = trajectory_segments(table, cfg.max_gap_frames)
        if len(seg):
            order, ok = _consecutive(table, cfg.max_gap_frames)
            ax.add_collection(LineCollection(seg, colors=id_colours(colour_ids[order][1:][ok]) / 255.0,
                                             linewidths=1.3, alpha=0.9, zorder=2))
    else:
        runs, ids = trajectory_runs(table, cfg.max_gap_frames)
        if runs:
            colours = np.tile(mono, (len(ids), 1)) if mono is not None else id_colours(ids) / 255.0
            ax.add_collection(LineCollection(runs, colors=colours, linewidths=0.9 if dashed else 1.3,
                                             linestyles="--" if dashed else "-", alpha=0.9, zorder=2))
    if frame is None:
        return
    at = table.frame == frame
    rows = table[at]
    if not len(rows):
        return
    poly = corners_bev(rows.centre[:, :2], rows.size[:, :2], rows.yaw).reshape(-1, 4, 2)
    if mono is not None:
        colours = np.tile(mono, (len(rows), 1))
    else:
        colours = id_colours(rows.object_id if colour_ids is None else colour_ids[at]) / 255.0
    face = np.concatenate([colours, np.full((len(rows), 1), 0.0 if dashed else cfg.fill_alpha)], axis=1)
    ax.add_collection(PolyCollection(poly, facecolors=face, edgecolors=colours, linewidths=1.0,
                                     linestyles="--" if dashed else "-", zorder=3))
    c = rows.centre[:, :2]
    front = c + (rows.size[:, 0] / 2)[:, None] * np.stack([np.cos(rows.yaw), np.sin(rows.yaw)], axis=1)
    ax.add_collection(LineCollection(np.stack([c, front], axis=1), colors=colours, linewidths=1.0, zorder=4))
    if labels:
        for (x, y), oid in zip(c.tolist(), rows.object_id.tolist(), strict=True):
            ax.annotate(str(oid), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=6, zorder=5)


def _draw_cameras(ax: Any, cameras: list[Camera], cfg: VizConfig) -> None:
    from matplotlib.patches import Polygon

    for cam in cameras:
        if cfg.frustum_range_m > 0:
            fov = camera_floor_fov(cam, cfg.frustum_range_m)
            ax.add_patch(Polygon(fov, closed=True, fill=False, edgecolor=(0.3, 0.3, 0.3), linewidth=0.6,
                                 linestyle=":", zorder=1))
        p = cam.centre[:2]
        ax.plot(p[0], p[1], marker="^", markersize=6, color="black", zorder=6)
        ax.annotate(cam.id, (p[0], p[1]), xytext=(4, -8), textcoords="offset points", fontsize=6, zorder=6,
                    bbox={"boxstyle": "square,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.8})


def _draw_events(ax: Any, pred: BoxTable, events: Any) -> tuple[int, int]:
    """Id switches (red crosses) and teleports (magenta arrows from the previous position); their counts."""
    sw, tt, tf = events.switch_rows, events.teleport_rows, events.teleport_from
    if sw.size:
        xy = pred.centre[sw, :2]
        ax.scatter(xy[:, 0], xy[:, 1], marker="x", s=28, linewidths=1.4, color="#d62728", zorder=7)
    for a, b in zip(pred.centre[tf, :2].tolist(), pred.centre[tt, :2].tolist(), strict=True):
        ax.annotate("", xy=b, xytext=a, zorder=7,
                    arrowprops={"arrowstyle": "->", "color": "#c020c0", "linewidth": 1.0, "shrinkA": 0, "shrinkB": 0})
    return int(sw.size), int(tt.size)


def bev_figure(scene: Scene | None, pred: BoxTable | None, gt: BoxTable | None = None, *, frame: int | None = None,
               layout: str = "side", cameras: bool = True, title: str | None = None,
               config: VizConfig | None = None, match: bool = True, diagnose_config: Any = None) -> Figure:
    """A matplotlib figure (Agg, never shown) of the trajectories of ``pred`` and ``gt``, on world axes in
    metres (map.png underneath when the scene has one).

    Args:
        scene: gives map.png / map transform and cameras; None draws on world axes without cameras.
        pred, gt: boxes of one scene (either may be empty); ``pred=None`` with a ``gt`` draws the GT alone.
        frame: the frame whose footprints are drawn; None = the last frame of ``pred`` and ``gt``.
        layout: ``"side"`` = GT and prediction panels side by side (one panel if ``gt`` is None);
            ``"overlay"`` = one panel, prediction in id colours, GT dashed black.
        match: with ``gt`` and ``layout="side"``, colour the prediction by the GT object each row matches and
            mark id switches and teleports (see the module docstring); False = by its own ids.
        diagnose_config: the :class:`mtmc3d.eval.diagnose.DiagnoseConfig` of that matching (default: its
            defaults at the scene's frame rate).
    """
    from matplotlib.figure import Figure

    if layout not in LAYOUTS:
        raise ValueError(f"bev layout {layout!r}: expected one of {', '.join(LAYOUTS)}")
    cfg = config or VizConfig()
    pred_given = pred is not None
    pred = pred if pred is not None else BoxTable.empty()
    if frame is None:
        rng = frame_range(pred, gt)
        frame = rng[1] if rng else None
    mf = _map_frame(scene)
    cams = list(scene.cameras.values()) if (scene is not None and cameras) else []
    x0, x1, y0, y1 = _world_bounds([t for t in (pred, gt) if t is not None], cams, cfg.margin_m)
    if mf is not None:  # show the whole map, grown to show every box and camera off it
        m = map_extent(mf)
        x0, x1, y0, y1 = min(x0, m[0]), max(x1, m[1]), min(y0, m[2]), max(y1, m[3])
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    panels: list[tuple[str, BoxTable | None, bool]]
    if pred_given is False and gt is not None:
        panels = [("ground truth", gt, False)]
    elif layout == "side" and gt is not None:
        panels = [("ground truth", gt, False), ("prediction", pred, False)]
    elif layout == "side":
        panels = [("prediction", pred, False)]
    else:
        panels = [("prediction (solid) vs ground truth (dashed)", pred, True)]
    events = None
    if match and pred_given and gt is not None and layout == "side" and len(pred):
        from mtmc3d.eval.diagnose import DiagnoseConfig, row_events

        if diagnose_config is None:
            fps = next(iter(scene.cameras.values())).fps if scene is not None and scene.cameras else 30.0
            diagnose_config = DiagnoseConfig(fps=fps)
        events = row_events(gt, pred, diagnose_config)
    w_in = cfg.panel_inches
    height = w_in * float(np.clip(aspect, 0.3, 3.0)) + 0.6 + (0.2 if events is not None else 0.0)
    fig = Figure(figsize=(w_in * len(panels), height), dpi=cfg.dpi)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (name, table, overlay) in zip(axes, panels, strict=True):
        if mf is not None:
            m = map_extent(mf)
            ax.imshow(mf.image, extent=(m[0], m[1], m[2], m[3]), zorder=0, interpolation="bilinear")
        else:
            ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("world x (m)")
        ax.set_ylabel("world y (m)")
        if cams:
            _draw_cameras(ax, cams, cfg)
        if overlay and gt is not None:
            _draw_panel(ax, gt, frame, cfg, dashed=True, mono=(0.0, 0.0, 0.0), labels=False)
        by_match = events is not None and table is pred
        if table is not None:
            _draw_panel(ax, table, frame, cfg, colour_ids=events.gt_object if by_match else None)
        n_ids = 0 if table is None else len(np.unique(np.stack([table.class_id, table.object_id]), axis=1).T)
        head = f"{name}: {n_ids} ids" + (f", boxes at frame {frame}" if frame is not None else "")
        if by_match:
            n_sw, n_tp = _draw_events(ax, pred, events)
            head += (f"\ncoloured by matched GT object (grey: none); {n_sw} id switch(es) (red x), "
                     f"{n_tp} teleport(s) (magenta arrow)")
        ax.set_title(head, fontsize=9 if not by_match else 8)
        ax.tick_params(labelsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def save_bev_png(path: str | Path, scene: Scene | None, pred: BoxTable | None, gt: BoxTable | None = None,
                 **kw: Any) -> Path:
    """:func:`bev_figure` saved as a PNG at ``path`` (keyword arguments as :func:`bev_figure`)."""
    return save_figure(bev_figure(scene, pred, gt, **kw), path)


# ------------------------------------------------------------------------------------------------ videos
_SHIFT = 4  # fractional bits of the fixed-point coordinates handed to OpenCV (1/16 px)


def _fixed(px: FloatArray) -> npt.NDArray[np.int32]:
    return np.round(np.asarray(px) * (1 << _SHIFT)).astype(np.int32)


@dataclass(frozen=True)
class BevCanvas:
    """Background of a bird's-eye video and its world -> pixel transform."""

    image: npt.NDArray[np.uint8]  # (H, W, 3) RGB, even H and W
    to_px: Any


def video_canvas(scene: Scene | None, tables: list[BoxTable], cfg: VizConfig, cameras: bool = True) -> BevCanvas:
    """The background of a bird's-eye video: map.png (rescaled to the width limits of ``cfg``) or a white
    1 m grid around ``tables`` and the cameras; with the cameras and their floor fields of view drawn."""
    import cv2

    mf = _map_frame(scene)
    cams = list(scene.cameras.values()) if scene is not None and cameras else []
    if mf is not None:
        h0, w0 = mf.image.shape[:2]
        k = float(np.clip(1.0, cfg.min_video_width / w0, max(cfg.max_video_width, cfg.min_video_width) / w0))
        size = (max(2, int(round(w0 * k))), max(2, int(round(h0 * k))))
        interp = cv2.INTER_AREA if k < 1 else cv2.INTER_LINEAR
        img = cv2.resize(mf.image, size, interpolation=interp) if k != 1 else mf.image.copy()
        to_px: Any = _MapFrame(img, mf.map_info, h0, size[0] / w0)
    else:
        x0, x1, y0, y1 = _world_bounds(tables, cams, cfg.margin_m)
        s = float(np.clip(cfg.px_per_m, cfg.min_video_width / (x1 - x0),
                          max(cfg.max_video_width, cfg.min_video_width) / (x1 - x0)))
        w, h = max(2, int(np.ceil((x1 - x0) * s))), max(2, int(np.ceil((y1 - y0) * s)))
        img = np.full((h, w, 3), 255, np.uint8)
        for gx in np.arange(np.ceil(x0), x1):
            cv2.line(img, (int(round((gx - x0) * s)), 0), (int(round((gx - x0) * s)), h), (225, 225, 225), 1)
        for gy in np.arange(np.ceil(y0), y1):
            cv2.line(img, (0, int(round((y1 - gy) * s))), (w, int(round((y1 - gy) * s))), (225, 225, 225), 1)

        def to_px(xy: npt.ArrayLike, _x0: float = x0, _y1: float = y1, _s: float = s) -> FloatArray:
            p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
            return np.stack([(p[:, 0] - _x0) * _s, (_y1 - p[:, 1]) * _s], axis=1)
    h, w = img.shape[:2]
    if h % 2 or w % 2:  # most mp4 encoders want even frame sizes
        img = np.pad(img, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
    for cam in cams:
        if cfg.frustum_range_m > 0:
            fov = _fixed(to_px(camera_floor_fov(cam, cfg.frustum_range_m)))
            cv2.polylines(img, [fov], True, (175, 175, 175), 1, cv2.LINE_AA, _SHIFT)
        p = to_px(cam.centre[None, :2])[0]
        tri = _fixed(p + np.array([[0.0, -7.0], [6.0, 5.0], [-6.0, 5.0]]))
        cv2.fillPoly(img, [tri], (0, 0, 0), cv2.LINE_AA, _SHIFT)
        cv2.putText(img, cam.id, (int(p[0]) + 7, int(p[1]) + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1,
                    cv2.LINE_AA)
    return BevCanvas(np.ascontiguousarray(img), to_px)



def draw_bev_frame(canvas: BevCanvas, window: BoxTable, frame: int, gt_rows: BoxTable | None,
                   cfg: VizConfig) -> npt.NDArray[np.uint8]:
    """One video frame: trails of ``window`` (rows up to ``frame``), footprints at ``frame``, GT outlines."""
    import cv2

    img = canvas.image.copy()
    # trails: one polyline per run of consecutive rows of one (class, id)
    seg, ids = trajectory_segments(window, cfg.max_gap_frames)
    if len(seg):
        cols = id_colours(ids)
        pts = _fixed(canvas.to_px(seg.reshape(-1, 2)).reshape(-1, 2, 2))
        uniq, inv = np.unique(ids, return_inverse=True)
        for k in range(len(uniq)):
            sel = inv == k
            cv2.polylines(img, list(pts[sel]), False, tuple(int(c) for c in cols[sel][0]), 1, cv2.LINE_AA, _SHIFT)
    if gt_rows is not None and len(gt_rows):
        poly = canvas.to_px(corners_bev(gt_rows.centre[:, :2], gt_rows.size[:, :2], gt_rows.yaw).reshape(-1, 2))
        cv2.polylines(img, list(_fixed(poly.reshape(-1, 4, 2))), True, (0, 0, 0), cfg.gt_line_px, cv2.LINE_AA,
                      _SHIFT)
    rows = window[window.frame == frame]
    if len(rows):
        poly = canvas.to_px(corners_bev(rows.centre[:, :2], rows.size[:, :2], rows.yaw).reshape(-1, 2))
        poly = _fixed(poly.reshape(-1, 4, 2))
        cols = id_colours(rows.object_id)
        fill = img.copy()
        for p, c in zip(poly, cols, strict=True):
            cv2.fillPoly(fill, [p], tuple(int(v) for v in c), cv2.LINE_AA, _SHIFT)
        img = cv2.addWeighted(fill, cfg.fill_alpha, img, 1.0 - cfg.fill_alpha, 0.0)
        centre = canvas.to_px(rows.centre[:, :2])
        front = canvas.to_px(rows.centre[:, :2] + (rows.size[:, 0] / 2)[:, None]
                             * np.stack([np.cos(rows.yaw), np.sin(rows.yaw)], axis=1))
        for i, c in enumerate(cols):
            colour = tuple(int(v) for v in c)
            cv2.polylines(img, [poly[i]], True, colour, cfg.line_px, cv2.LINE_AA, _SHIFT)
            cv2.line(img, tuple(_fixed(centre[i])), tuple(_fixed(front[i])), colour, 1, cv2.LINE_AA, _SHIFT)
            if cfg.font_scale > 0:
                cv2.putText(img, str(int(rows.object_id[i])), (int(centre[i, 0]) + 4, int(centre[i, 1]) - 4),
                            cv2.FONT_HERSHEY_SIMPLEX, cfg.font_scale * 0.8, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"frame {frame}", (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def bev_video(scene: Scene | None, table: BoxTable, out: str | Path, *, gt: BoxTable | None = None,
              frames: Iterable[int] | None = None, fps: float | None = None, cameras: bool = True,
              config: VizConfig | None = None, show_progress: bool | None = None) -> Path:
    """Write an mp4 bird's-eye video of ``table`` (one scene) drawn per frame onto map.png with OpenCV.

    Each frame shows the last ``trail_frames`` frames of trajectory per id, the filled footprints of the
    frame's boxes with their ids, and (when given) the ground-truth footprints as black outlines.

    Args:
        frames: frame numbers to render, ascending; default every frame from the first to the last of
            ``table`` / ``gt``.
        fps: default the first camera's frame rate (30 without a scene).
        cameras: draw the cameras and their floor fields of view.

    Returns the path written (atomically).
    """
    from mtmc3d.core.progress import progress
    from mtmc3d.io.video import open_video_writer

    cfg = config or VizConfig()
    if frames is None:
        rng = frame_range(table, gt)
        frame_list = list(range(rng[0], rng[1] + 1)) if rng else []
    else:
        frame_list = [int(f) for f in frames]
    if not frame_list:
        raise SceneFormatError(f"bird's-eye video {out}: no frames to render (no boxes and no --frames)")
    if fps is None:
        fps = next(iter(scene.cameras.values())).fps if scene is not None and scene.cameras else 30.0
    canvas = video_canvas(scene, [t for t in (table, gt) if t is not None], cfg, cameras)
    pred_idx = FrameIndex(table)
    gt_idx = FrameIndex(gt) if gt is not None else None
    h, w = canvas.image.shape[:2]
    with open_video_writer(out, fps, (w, h), cfg.video_codec) as writer:
        for f in progress(frame_list, total=len(frame_list), desc="bev", enabled=show_progress):
            window = pred_idx.window(f - cfg.trail_frames, f)
            writer.write(draw_bev_frame(canvas, window, f, gt_idx.rows(f) if gt_idx is not None else None, cfg))
    return Path(out)


def bev_preview(scene: Scene | None, table: BoxTable, out: str | Path, *, gt: BoxTable | None = None,
                cameras: bool = True, config: VizConfig | None = None) -> Path | None:
    """An animated WebP of the bird's-eye video for the report: ``preview_frames`` frames evenly spaced over
    the run, ``preview_width`` pixels wide, played at the scene's speed (at most 20 pictures a second). Needs
    no video encoder (Pillow writes it), so every report can show the motion. None when there is nothing to
    draw or ``preview_frames`` is 0. Deterministic; written atomically."""
    import cv2
    from PIL import Image

    from mtmc3d.io.atomic import atomic_path

    cfg = config or VizConfig()
    rng = frame_range(table, gt)
    if rng is None or cfg.preview_frames <= 0:
        return None
    lo, hi = rng
    step = max(1, -(-(hi - lo + 1) // cfg.preview_frames))
    fps = next(iter(scene.cameras.values())).fps if scene is not None and scene.cameras else 30.0
    canvas = video_canvas(scene, [t for t in (table, gt) if t is not None], cfg, cameras)
    pred_idx, gt_idx = FrameIndex(table), FrameIndex(gt) if gt is not None else None
    h, w = canvas.image.shape[:2]
    size = (cfg.preview_width, max(2, int(round(h * cfg.preview_width / w))))
    pictures = []
    for f in range(lo, hi + 1, step):
        img = draw_bev_frame(canvas, pred_idx.window(f - cfg.trail_frames, f), f,
                             gt_idx.rows(f) if gt_idx is not None else None, cfg)
        pictures.append(Image.fromarray(cv2.resize(img, size, interpolation=cv2.INTER_AREA)))
    duration = max(50, int(round(1000.0 * step / fps)))
    with atomic_path(out) as tmp:
        pictures[0].save(tmp, format="WEBP", save_all=True, append_images=pictures[1:], duration=duration, loop=0,
                         quality=70, method=4)
    return Path(out)
