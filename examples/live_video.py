"""Run the push API (mtmc3d.LivePipeline) on frames of a video, as a live deployment would.

For each frame of each camera, a detector gives boxes (here an Ultralytics YOLO model when ultralytics is
installed and --yolo names a model file, else the scene's own detection files stand in for the detector),
depth comes from the camera's depth source (here the scene's depth maps), and the frame's 3D boxes come back
at once. Usage, on the demo scene (``mtmc3d demo`` or ``mtmc3d sim``)::

    python examples/live_video.py SCENE [--frames 100] [--yolo yolo11n.pt] [-o boxes.txt]

Nothing is downloaded: --yolo must be a local model file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mtmc3d import LivePipeline, Scene, SubmissionWriter, detections_from_numpy, load_config, read_detections
from mtmc3d.io.depth import DepthReader
from mtmc3d.io.video import VideoReader


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", type=Path, help="scene folder with calibration.json, videos/ and depth_maps/")
    ap.add_argument("--frames", type=int, default=100, help="frames to run (default 100)")
    ap.add_argument("--yolo", help="local Ultralytics model file (.pt / .onnx); needs `pip install ultralytics`")
    ap.add_argument("-o", "--out", type=Path, help="also write the boxes as an AIC25 submission file")
    args = ap.parse_args()

    scene = Scene.open(args.scene)
    cams = scene.camera_ids
    videos = {c: VideoReader(scene.video_path(c)) for c in cams}
    depth = {c: DepthReader(scene.depth_path(c), c) for c in cams if scene.depth_path(c).is_file()}
    if args.yolo:
        from ultralytics import YOLO  # optional: only this example uses it

        from mtmc3d import detections_from_ultralytics

        model = YOLO(args.yolo)

        def detect(cam: str, frame: int, rgb: np.ndarray):
            return detections_from_ultralytics(model(rgb[..., ::-1], verbose=False)[0])  # Ultralytics takes BGR
    else:
        files = {c: read_detections(scene.detections_dir() / f"{c}.txt") for c in cams}

        def detect(cam: str, frame: int, rgb: np.ndarray):
            d = files[cam].frame(frame)  # what a detector + ReID + pose model would give for this image
            return detections_from_numpy(d.xyxy, d.score, d.class_id, embeddings=d.embedding,
                                         keypoints=d.keypoints)

    n = min([args.frames, *(v.frame_count for v in videos.values())])
    writer = SubmissionWriter(args.out, 0) if args.out else None
    with LivePipeline(load_config(), scene) as live:
        for f in range(n):
            for cam in cams:
                rgb = videos[cam].read(f)
                dep = depth[cam].read_raw(f) if cam in depth and f in depth[cam] else None
                live.push(cam, detect(cam, f, rgb), depth=dep)
            out = live.step()
            if writer is not None:
                writer.write(f, out.boxes)
            if f % 10 == 0 or f == n - 1:
                ids = ", ".join(str(i) for i in out.boxes.track_id.tolist()[:8])
                print(f"frame {f}: {len(out.boxes)} objects  ids {ids}{' ...' if len(out.boxes) > 8 else ''}")
    if writer is not None:
        writer.close()
        print(f"wrote {args.out}")
    for r in [*videos.values(), *depth.values()]:
        r.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
