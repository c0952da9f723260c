"""Drawing settings of the viewers and the report (config section ``viz``).

Nothing here changes a tracking result; the fields only decide what a picture shows and how. They are
declared with :func:`mtmc3d.core.params.param` like every stage's settings so that ``--set viz.key=value``
and the default-config printer treat them the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

from mtmc3d.core.params import param, validate


@dataclass(frozen=True, kw_only=True)
class VizConfig:
    """Settings of :mod:`mtmc3d.viz` (section ``viz``)."""

    # ------------------------------------------------------------------------------------------- overlays
    near_plane_m: float = param(0.05, "camera-frame depth (metres) below which a box edge is cut: the part of an "
                                "edge nearer than this (or behind the camera) is not drawn; larger hides more "
                                "of boxes that pass beside the camera", lo=0.0, lo_open=True)
    line_px: int = param(2, "thickness in pixels of predicted box edges on camera frames and bird's-eye videos",
                         lo=1, hi=20)
    gt_line_px: int = param(1, "thickness in pixels of ground-truth box edges (drawn white, under predictions)",
                            lo=1, hi=20)
    font_scale: float = param(0.45, "OpenCV font scale of the id / class labels; 0 hides the labels", lo=0.0)
    canvas_grey: int = param(96, "grey level (0-255) of the canvas drawn when a camera has no video", lo=0, hi=255)

    # ------------------------------------------------------------------------------------------- bird's eye
    trail_frames: int = param(60, "bird's-eye video: frames of past trajectory drawn behind each object", lo=0)
    max_gap_frames: int = param(15, "trajectory lines are broken where an id is missing for more than this "
                                "many frames (otherwise a re-found id draws a straight jump)", lo=1)
    px_per_m: float = param(20.0, "bird's-eye video scale in pixels per metre when the scene has no map.png",
                            lo=1.0, hi=500.0)
    max_video_width: int = param(1280, "bird's-eye video: the map is scaled down to at most this width (pixels); "
                                 "smaller files, less detail", lo=64)
    min_video_width: int = param(640, "bird's-eye video: a smaller map or floor is scaled up to this width "
                                 "(pixels) so that labels stay legible", lo=64)
    margin_m: float = param(2.0, "world-axes plots: margin in metres around the objects and cameras", lo=0.0)
    frustum_range_m: float = param(12.0, "cameras' floor field of view is drawn out to this distance (metres) "
                                   "from the camera", lo=0.0)
    fill_alpha: float = param(0.35, "opacity of the filled box footprints in bird's-eye views", lo=0.0, hi=1.0)
    panel_inches: float = param(6.0, "matplotlib figures: width of one bird's-eye panel in inches", lo=1.0, hi=40.0)
    dpi: int = param(110, "matplotlib figures: dots per inch of the saved PNG", lo=30, hi=600)

    # ------------------------------------------------------------------------------------------- videos
    video_codec: str = param("auto", "mp4 videos of render / bev: 'h264' (browsers play it; needs imageio-ffmpeg "
                             "or an ffmpeg with libx264), 'mp4v' (OpenCV's MPEG-4 Part 2, no extra dependency), "
                             "'auto' = h264 when an encoder is found, else mp4v with a warning",
                             choices=("auto", "h264", "mp4v"))
    preview_frames: int = param(90, "report: frames of the animated bird's-eye preview (evenly spaced over the "
                                "run; 0 = no preview)", lo=0, hi=2000)
    preview_width: int = param(480, "report: width in pixels of the animated bird's-eye preview", lo=64, hi=4096)

    def __post_init__(self) -> None:
        validate(self, "viz")
