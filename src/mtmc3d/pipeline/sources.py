"""Per-camera inputs of the online loop: detections with their embeddings and keypoints, frame by frame.

Chooses the backends by ``perception`` config (the only place where a name picks an implementation):

- detections: ``files`` (``DETS/<cam>.txt``, MOT-det, read frame by frame by
  :func:`mtmc3d.io.detstream.open_detections` in memory bounded by a window of frames; files whose frames
  are out of order are read whole) or ``yolo`` (ONNX model on the video);
- embeddings: ``files`` (``<cam>.emb.npy``), ``classic`` (HSV colour histograms of the video crops),
  ``onnx`` (a ReID model on the crops), ``none``; ``auto`` = files when every camera has them, else classic
  when the videos exist, else none;
- keypoints: ``files`` (``<cam>.kpt.npy``), ``onnx`` (YOLO-pose), ``rtmpose`` (RTMPose, top-down on the
  boxes), ``none``; ``auto`` = files when present.

Video frames are decoded only when a backend needs pixels, once per camera and frame, sequentially, in OpenCV's
BGR as decoded (no colour conversion of the frame); :attr:`SceneSources.timer` holds the time of video decoding
(``video``) and of the appearance descriptor (``appearance``). With ``run.decode_ahead`` the pipeline calls
:meth:`SceneSources.frame` for frame t+1 on its worker thread while it tracks frame t (one thread at a time).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.timing import StageTimer
from mtmc3d.core.types import Detections
from mtmc3d.io.detstream import DetectionStream, open_detections
from mtmc3d.io.motdet import DetectionTable, side_paths
from mtmc3d.io.scene import Scene
from mtmc3d.perception.config import PerceptionConfig


def _model(path: str, key: str) -> str:
    if not path:
        from mtmc3d.core.errors import ConfigError

        raise ConfigError(f"config {key}: this backend needs a local ONNX model path (nothing is downloaded)")
    return path


class SceneSources:
    """Detections (+ embeddings, keypoints) of every camera of a scene, one frame at a time."""

    def __init__(self, config: PerceptionConfig, scene: Scene, det_dir: str | Path | None, *,
                 kernels: str = "auto"):
        self.config = config
        self.scene = scene
        self.cams = scene.camera_ids
        self.det_dir = Path(det_dir) if det_dir is not None else None
        self.tables: dict[str, DetectionStream | DetectionTable | None] = {}
        self._videos: dict[str, Any] = {}
        self._image_cache: dict[str, tuple[int, Any]] = {}
        self.detector: Any = None
        self.timer = StageTimer()  # video decoding and appearance (used from one thread at a time)
        if config.detector == "files":
            if self.det_dir is None or not self.det_dir.is_dir():
                raise SceneFormatError(f"{self.det_dir}: detections folder not found (expected <cam>.txt files; "
                                       "`mtmc3d sim` writes them to SCENE/detections, `mtmc3d detect` from video)")
            missing = [c for c in self.cams if not (self.det_dir / f"{c}.txt").is_file()]
            if len(missing) == len(self.cams):
                raise SceneFormatError(f"{self.det_dir}: no detection file for any camera "
                                       f"(expected e.g. {self.cams[0]}.txt)")
            for c in missing:
                warnings.warn(f"{self.det_dir}: no detections for camera {c}; it is treated as empty", stacklevel=2)
            known = set(self.cams)
            unknown = sorted(p.stem for p in self.det_dir.glob("*.txt")
                             if not p.name.startswith(".") and p.stem not in known)
            if unknown:
                warnings.warn(f"{self.det_dir}: detection files for camera(s) {', '.join(unknown)} which "
                              f"calibration.json does not have; they are ignored", stacklevel=2)
            want_emb = config.embedder in ("files", "auto")
            want_kpt = config.pose in ("files", "auto")
            for c in self.cams:
                p = self.det_dir / f"{c}.txt"
                self.tables[c] = open_detections(p, emb=None if want_emb else False,
                                                 kpt=None if want_kpt else False) if p.is_file() else None
        else:
            from mtmc3d.perception.yolo import YoloDetector

            self.detector = YoloDetector(_model(config.detector_model, "perception.detector_model"), config)
        self.embed_mode = self._choose_embedder()
        self.pose_mode = self._choose_pose()
        self.embedder: Any = None
        self.pose: Any = None
        if self.embed_mode == "classic":
            from mtmc3d.perception.classic import ClassicAppearance

            if config.embedder == "auto":
                warnings.warn("no <cam>.emb.npy embeddings: appearance comes from the classic colour-histogram "
                              "descriptor on the video crops, a weaker cue than a ReID model (the mtmc appearance "
                              "thresholds are set for ReID embeddings; see docs/perception.md)", stacklevel=2)

            self.embedder = ClassicAppearance(config, kernels=kernels)  # lift.kernels: numba or numpy twin
        elif self.embed_mode == "onnx":
            from mtmc3d.perception.reid import OnnxEmbedder

            self.embedder = OnnxEmbedder(_model(config.reid_model, "perception.reid_model"), config)
        if self.pose_mode == "onnx":
            from mtmc3d.perception.pose import YoloPoseEstimator

            self.pose = YoloPoseEstimator(_model(config.pose_model, "perception.pose_model"), config)
        elif self.pose_mode == "rtmpose":
            from mtmc3d.perception.rtmpose import RTMPoseEstimator

            self.pose = RTMPoseEstimator(_model(config.pose_model, "perception.pose_model"), config)

    # ------------------------------------------------------------------------------------------ choices
    def _have_files(self, which: int) -> bool:
        tabs = [t for t in self.tables.values() if t is not None]
        if not tabs:
            return False
        return all(t.has_embeddings if which == 0 else t.has_keypoints for t in tabs)

    def _videos_exist(self) -> bool:
        return all(self.scene.video_path(c).is_file() for c in self.cams)

    def _choose_embedder(self) -> str:
        mode = self.config.embedder
        if mode == "auto":
            if self._have_files(0):
                return "files"
            return "classic" if self._videos_exist() else "none"
        if mode == "files" and not self._have_files(0):
            missing = [c for c, t in self.tables.items() if t is None or not t.has_embeddings]
            where = side_paths(self.det_dir / f"{missing[0]}.txt")[0] if self.det_dir and missing else "<cam>.emb.npy"
            raise SceneFormatError(f"perception.embedder = 'files' but {where} is missing")
        if mode in ("classic", "onnx") and not self._videos_exist():
            raise SceneFormatError(f"perception.embedder = {mode!r} needs the videos ({self.scene.root / 'videos'})")
        return mode

    def _choose_pose(self) -> str:
        mode = self.config.pose
        if mode == "auto":
            return "files" if self._have_files(1) else "none"
        if mode == "files" and not self._have_files(1):
            raise SceneFormatError("perception.pose = 'files' but some cameras have no <cam>.kpt.npy")
        return mode

    @property
    def needs_video(self) -> bool:
        return (self.detector is not None or self.embed_mode in ("classic", "onnx")
                or self.pose_mode in ("onnx", "rtmpose"))

    # ------------------------------------------------------------------------------------------ per frame
    def frame_count(self) -> int:
        """One past the last frame with data (detections, or the video length for model detectors)."""
        if self.detector is not None:
            return min(self._video(c).frame_count for c in self.cams)
        last = [t.frames[-1] for t in self.tables.values() if t is not None and t.frames]
        return max(last) + 1 if last else 0

    def _video(self, cam: str) -> Any:
        from mtmc3d.io.video import VideoReader

        if cam not in self._videos:
            self._videos[cam] = VideoReader(self.scene.video_path(cam))
        return self._videos[cam]

    def image(self, cam: str, frame: int) -> Any:
        """BGR frame of a camera (the perception backends' convention), decoded once per frame."""
        cached = self._image_cache.get(cam)
        if cached is not None and cached[0] == frame:
            return cached[1]
        with self.timer.stage("video"):
            img = np.ascontiguousarray(self._video(cam).read_bgr(frame))
        self._image_cache[cam] = (frame, img)
        return img

    def frame(self, frame: int, map_cameras: Any = None) -> dict[str, Detections]:
        """Detections of every camera at ``frame``; a model detector sees all cameras in one batched call.

        ``map_cameras(fn)`` (optional) applies ``fn(cam)`` to every camera, e.g. on a thread pool.
        """
        run = map_cameras or (lambda fn: {c: fn(c) for c in self.cams})
        if self.detector is None:
            return run(lambda cam: self.detections(cam, frame))
        images = run(lambda cam: self.image(cam, frame))
        raw = self.detector.detect(frame, images)
        return run(lambda cam: self.detections(cam, frame, raw[cam]))

    def detections(self, cam: str, frame: int, detected: Detections | None = None) -> Detections:
        """Detections of camera ``cam`` at ``frame`` with embeddings / keypoints as configured."""
        if self.detector is not None:
            dets = detected if detected is not None else self.detector.detect(frame, {cam: self.image(cam, frame)})[cam]
        else:
            t = self.tables.get(cam)
            dets = t.frame(frame) if t is not None else Detections.empty()
            if self.embed_mode != "files" and dets.embedding is not None:
                dets = dets.with_(embedding=None)
            if self.pose_mode != "files" and dets.keypoints is not None:
                dets = dets.with_(keypoints=None)
        if self.embedder is not None and len(dets):
            image = self.image(cam, frame)
            with self.timer.stage("appearance"):
                dets = dets.with_(embedding=self.embedder.embed(cam, frame, image, dets))
        if self.pose is not None and len(dets):
            dets = dets.with_(keypoints=self.pose.estimate(cam, frame, self.image(cam, frame), dets))
        return dets

    def close(self) -> None:
        for v in self._videos.values():
            v.close()
        self._videos.clear()
        self._image_cache.clear()


def build_sources(config: PerceptionConfig, scene: Scene, det_dir: str | Path | None, *,
                  kernels: str = "auto") -> SceneSources:
    return SceneSources(config, scene, det_dir, kernels=kernels)
