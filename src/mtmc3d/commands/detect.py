"""``mtmc3d detect SCENE --detector yolo.onnx [--reid reid.onnx] [--pose pose.onnx] -o DETS_DIR``.

Runs ONNX models over a scene's videos and writes, per camera, the detection files that ``mtmc3d track``
reads (docs/formats.md): ``DETS_DIR/<cam>.txt`` (``frame,-1,left,top,width,height,score,class_id``,
frame 1-based), plus ``<cam>.emb.npy`` (with ``--reid``, or ``--classic`` for the colour-histogram
appearance) and ``<cam>.kpt.npy`` (with ``--pose``; CrowdPose-14 keypoints), row-aligned with the text.

Every camera's video is decoded once, sequentially; the cameras of a frame go through the detector in one
batch when the model has a dynamic batch axis. Per-camera embeddings and keypoints are spooled to temporary
files while the videos are read, so memory stays bounded by one camera's side arrays at write time.
Model thresholds and the class map come from the ``perception`` config section (``--config``, ``--set``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from mtmc3d.commands.common import add_format_argument, add_out_argument, add_progress_argument

HELP = "run ONNX detector / ReID / pose models over a scene's videos"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="scene folder (AIC25 layout, videos/<cam>.mp4)")
    p.add_argument("--detector", required=True, metavar="ONNX", help="Ultralytics YOLO detect export (.onnx)")
    p.add_argument("--reid", metavar="ONNX", help="ReID model (.onnx): writes <cam>.emb.npy")
    p.add_argument("--classic", action="store_true",
                   help="without --reid: write the classic colour-histogram appearance as <cam>.emb.npy")
    p.add_argument("--pose", metavar="ONNX", help="YOLO-pose export (.onnx): writes <cam>.kpt.npy")
    add_out_argument(p, metavar="DETS_DIR", help="folder for the per-camera files")
    p.add_argument("--cameras", nargs="+", default=None, help="only these camera ids (default: all)")
    p.add_argument("--frames", metavar="A:B", help="process frames A <= f < B only")
    p.add_argument("--config", metavar="FILE", help="TOML configuration (section [perception] is used)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override a perception key, e.g. --set det_conf=0.3 or perception.det_class_map=[...]")
    add_progress_argument(p)
    add_format_argument(p, "detection files")


class _Spool:
    """One camera's output rows: boxes in memory (small), embeddings / keypoints appended to raw files."""

    def __init__(self, tmp: Path, cam: str) -> None:
        self.frames: list[int] = []
        self.dets: list[Any] = []
        self.paths = {"embedding": tmp / f"{cam}.emb.raw", "keypoints": tmp / f"{cam}.kpt.raw"}
        self.files = {k: open(p, "wb") for k, p in self.paths.items()}
        self.shapes: dict[str, tuple[int, ...]] = {}
        self.rows = 0

    def add(self, frame: int, dets: Any) -> None:
        for attr in ("embedding", "keypoints"):
            arr = getattr(dets, attr)
            if arr is not None and len(arr):
                self.shapes.setdefault(attr, arr.shape[1:])
                self.files[attr].write(np.ascontiguousarray(arr, dtype=np.float32).tobytes())
        self.frames.append(frame)
        self.dets.append(dets.with_(embedding=None, keypoints=None))
        self.rows += len(dets)

    def finish(self, txt: Path, embeddings: bool, keypoints: bool, kpt_dims: tuple[int, ...],
               file_format: str = "mtmc3d") -> None:
        from mtmc3d.io.motdet import write_detections

        for f in self.files.values():
            f.close()
        side: dict[str, np.ndarray | None] = {"embedding": None, "keypoints": None}
        for attr, want in (("embedding", embeddings), ("keypoints", keypoints)):
            if want:
                shape = self.shapes.get(attr, kpt_dims if attr == "keypoints" else (0,))
                if self.rows and int(np.prod(shape)) > 0:
                    side[attr] = np.memmap(self.paths[attr], dtype=np.float32, mode="r", shape=(self.rows, *shape))
                else:
                    side[attr] = np.zeros((self.rows, *shape), dtype=np.float32)
        pairs = []
        start = 0
        for f, d in zip(self.frames, self.dets, strict=True):
            n = len(d)
            kw = {k: v[start:start + n] for k, v in side.items() if v is not None}
            pairs.append((f, d.with_(**kw) if kw else d))
            start += n
        write_detections(txt, pairs, embeddings=embeddings, keypoints=keypoints, fmt=file_format)


def _perception_config(args: argparse.Namespace) -> Any:
    from mtmc3d.config import load_config

    sets = [s if "." in s.partition("=")[0] else "perception." + s for s in args.overrides]
    pc = load_config(args.config, sets).perception
    return dataclasses.replace(pc, detector="yolo", detector_model=args.detector, reid_model=args.reid or "",
                               pose_model=args.pose or "")


def run(args: argparse.Namespace) -> int:
    from mtmc3d.commands.common import parse_frames
    from mtmc3d.core.errors import SceneFormatError
    from mtmc3d.core.progress import make_bar
    from mtmc3d.io.scene import Scene
    from mtmc3d.io.video import VideoReader
    from mtmc3d.perception.protocols import NUM_KEYPOINTS
    from mtmc3d.perception.yolo import YoloDetector

    config = _perception_config(args)
    scene = Scene.open(args.scene)
    cams = args.cameras or scene.camera_ids
    unknown = [c for c in cams if c not in scene.cameras]
    if unknown:
        raise SceneFormatError(f"{args.scene}: unknown camera(s) {', '.join(unknown)} "
                               f"(cameras: {', '.join(scene.camera_ids)})")
    detector = YoloDetector(args.detector, config)
    embedder: Any = None
    if args.reid:
        from mtmc3d.perception.reid import OnnxEmbedder

        embedder = OnnxEmbedder(args.reid, config)
    elif args.classic:
        from mtmc3d.perception.classic import ClassicAppearance

        embedder = ClassicAppearance(config)
    pose: Any = None
    if args.pose:
        from mtmc3d.perception.pose import YoloPoseEstimator

        pose = YoloPoseEstimator(args.pose, config)

    videos = {c: VideoReader(scene.video_path(c)) for c in cams}
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        counts = {c: v.frame_count for c, v in videos.items()}
        n_frames = min(counts.values()) if counts else 0
        if len(set(counts.values())) > 1:
            print(f"mtmc3d detect: videos have different lengths ({counts}); using the first {n_frames} frames",
                  file=sys.stderr)
        frames = parse_frames(args.frames) or range(n_frames)
        frames = range(frames.start, min(frames.stop, n_frames))
        with tempfile.TemporaryDirectory(prefix=".detect-", dir=out_dir) as tmp:
            spools = {c: _Spool(Path(tmp), c) for c in cams}
            bar = make_bar(total=len(frames), desc="detect", enabled=args.progress)
            total = 0
            for f in frames:
                images = {c: np.ascontiguousarray(videos[c].read(f)[..., ::-1]) for c in cams}  # RGB -> BGR
                dets = detector.detect(f, images)
                for c in cams:
                    d = dets[c]
                    if embedder is not None:
                        d = d.with_(embedding=embedder.embed(c, f, images[c], d))
                    if pose is not None:
                        d = d.with_(keypoints=pose.estimate(c, f, images[c], d))
                    spools[c].add(f, d)
                    total += len(d)
                bar.update(1)
                bar.set_postfix(dets=total)
            bar.close()
            for c in cams:
                spools[c].finish(out_dir / f"{c}.txt", embeddings=embedder is not None, keypoints=pose is not None,
                                 kpt_dims=(NUM_KEYPOINTS, 3), file_format=args.file_format)
    finally:
        for v in videos.values():
            v.close()
    side = " + ".join(s for s, on in (("embeddings", embedder is not None), ("keypoints", pose is not None)) if on)
    print(f"detected {sum(s.rows for s in spools.values())} boxes in {len(frames)} frames x {len(cams)} cameras"
          f"{' with ' + side if side else ''} -> {out_dir}")
    for c in cams:
        print(f"  {c}: {spools[c].rows} rows")
    return 0
