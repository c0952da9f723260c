"""``mtmc3d render SCENE --pred track1.txt --camera ID -o out.mp4``: projected 3D boxes over a camera's video.

With ``-o out.png`` one frame (``--frame F``, default the first rendered frame) is written as a picture
instead. ``--gt`` also draws the scene's ground truth (thin white boxes). Without a video file the boxes are
drawn on a grey canvas of the calibrated image size.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from mtmc3d.commands.common import add_out_argument, scene_id_arg

if TYPE_CHECKING:
    from mtmc3d.viz.config import VizConfig

HELP = "draw projected 3D boxes over a camera's video"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def parse_frames(text: str | None, what: str = "--frames") -> tuple[int | None, int | None]:
    """``"A:B"`` -> ``(A, B)``, the half-open frame range A <= f < B; either side may be empty."""
    from mtmc3d.core.errors import ConfigError

    if text is None:
        return None, None
    parts = text.split(":")
    if len(parts) != 2:
        raise ConfigError(f"{what} {text!r}: expected A:B (frames A <= f < B, either side may be empty)")
    try:
        a = int(parts[0]) if parts[0].strip() else None
        b = int(parts[1]) if parts[1].strip() else None
    except ValueError:
        raise ConfigError(f"{what} {text!r}: A and B must be integers") from None
    if (a is not None and a < 0) or (b is not None and a is not None and b <= a):
        raise ConfigError(f"{what} {text!r}: need 0 <= A < B")
    return a, b


def add_common(p: argparse.ArgumentParser, out_help: str = "output file") -> None:
    p.add_argument("scene", help="scene folder (AIC25 layout)")
    p.add_argument("--pred", help="prediction / submission file (scene_id class_id object_id frame x y z w l h yaw)")
    p.add_argument("--gt", action="store_true", help="also draw the scene's ground_truth.json")
    p.add_argument("--scene-id", type=scene_id_arg, default=None,
                   help="rows of this scene id of --pred (needed when the file holds several scenes)")
    p.add_argument("--frames", default=None, metavar="A:B", help="only frames A <= f < B")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="viz.KEY=VALUE",
                   help="drawing setting (see mtmc3d.viz.config.VizConfig), repeatable")
    add_out_argument(p, metavar="FILE", help=out_help)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_common(p, "output .mp4 video, or .png / .jpg for the single frame --frame")
    p.add_argument("--camera", required=True, help="camera id, e.g. Camera_01")
    p.add_argument("--frame", type=int, default=None, help="with -o X.png: the frame to draw")


def viz_config(overrides: list[str]) -> VizConfig:
    """A :class:`VizConfig` with ``viz.key=value`` overrides (values parsed as int, float, bool or text)."""
    import dataclasses

    from mtmc3d.core.errors import ConfigError
    from mtmc3d.viz.config import VizConfig

    names = {f.name: f for f in dataclasses.fields(VizConfig)}
    kw: dict[str, object] = {}
    for item in overrides:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if key.startswith("viz."):
            key = key[4:]
        if not sep or key not in names:
            raise ConfigError(f"--set {item!r}: unknown key (expected viz.KEY=VALUE with KEY one of "
                              f"{', '.join(names)})")
        default = names[key].default
        try:
            value: object = (raw.strip().lower() in ("1", "true", "yes", "on")) if isinstance(default, bool) \
                else type(default)(raw)
        except ValueError:
            raise ConfigError(f"--set {item!r}: expected a {type(default).__name__}") from None
        kw[key] = value
    return VizConfig(**kw)


def load_tables(args: argparse.Namespace):  # -> (scene, pred, gt, scene_id)
    """Open the scene and read --pred (one scene's rows) and, with --gt, the ground truth as BoxTables."""
    import warnings

    import numpy as np

    from mtmc3d.core.errors import ConfigError, SceneFormatError
    from mtmc3d.io.scene import Scene
    from mtmc3d.io.submission import BoxTable, read_submission
    from mtmc3d.viz.common import select_scene

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = Scene.open(args.scene)
    if args.pred is None and not args.gt:
        raise ConfigError("nothing to draw: give --pred FILE and/or --gt")
    pred = None
    scene_id = args.scene_id
    if args.pred is not None:
        pred = select_scene(read_submission(args.pred), scene_id, args.pred)
        if scene_id is None and len(pred):
            scene_id = int(pred.scene_id[0])
    gt = None
    if args.gt:
        if not scene.has_gt:
            raise SceneFormatError(f"{scene.gt_path}: --gt given but the scene has no ground truth")
        from mtmc3d.io.ground_truth import read_ground_truth

        gt = read_ground_truth(scene.gt_path).to_table(scene_id if scene_id is not None else 0)
    a, b = parse_frames(args.frames)

    def cut(t: BoxTable | None) -> BoxTable | None:
        if t is None:
            return None
        keep = np.ones(len(t), bool)
        if a is not None:
            keep &= t.frame >= a
        if b is not None:
            keep &= t.frame < b
        return t[keep]

    return scene, cut(pred), cut(gt), (a, b)


def run(args: argparse.Namespace) -> int:
    import cv2

    from mtmc3d.core.errors import ConfigError
    from mtmc3d.io.atomic import atomic_path
    from mtmc3d.io.submission import BoxTable
    from mtmc3d.io.video import VideoReader
    from mtmc3d.viz.common import frame_range
    from mtmc3d.viz.overlay import render_video, snapshot

    cfg = viz_config(args.overrides)
    scene, pred, gt, (a, b) = load_tables(args)
    if args.camera not in scene.cameras:
        raise ConfigError(f"--camera {args.camera}: not in {scene.root / 'calibration.json'} "
                          f"(cameras: {', '.join(scene.camera_ids)})")
    pred = pred if pred is not None else BoxTable.empty()
    out = Path(args.out)
    vpath = scene.video_path(args.camera)
    n_video = None
    if vpath.is_file():
        with VideoReader(vpath) as r:
            n_video = r.frame_count
    if out.suffix.lower() in IMAGE_SUFFIXES:
        frame = args.frame if args.frame is not None else (a if a is not None else 0)
        img = snapshot(scene, pred, args.camera, frame, gt=gt, config=cfg)
        with atomic_path(out) as tmp:
            if not cv2.imwrite(str(tmp), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
                raise ConfigError(f"-o {out}: cannot write an image of this type")
        print(f"wrote {out} (camera {args.camera}, frame {frame})")
        return 0
    if n_video is not None:
        lo, hi = a or 0, min(b, n_video) if b is not None else n_video
    else:
        rng = frame_range(pred, gt)
        lo, hi = a or 0, b if b is not None else (rng[1] + 1 if rng else 0)
    frames = range(lo, hi)
    render_video(scene, pred, args.camera, out, frames=frames, gt=gt, config=cfg)
    src = "video" if n_video is not None else "grey canvas (no video)"
    print(f"wrote {out} (camera {args.camera}, frames {lo}..{hi - 1}, {len(pred)} predicted boxes, on {src})")
    return 0
