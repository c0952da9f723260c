"""Push API for live deployments: per camera and frame, push detections (with embeddings and keypoints) and
depth held in memory, then step the frame and get its 3D boxes back. No scene folder, no files.

::

    live = LivePipeline(load_config(), "calibration.json")       # or a Scene, or {camera id: Camera}
    for images, depths in stream:                                   # one entry per camera and frame
        for cam, result in detector(images).items():
            live.push(cam, detections_from_ultralytics(result), depth=depths[cam])
        out = live.step()                                           # FrameOutput: out.boxes (Boxes3D)

The stages are those of :class:`~mtmc3d.pipeline.Pipeline` (the same class runs behind this one, fed by an
in-memory source instead of ``<cam>.txt`` files and ``depth_maps/<cam>.h5``), so a stream pushed frame by
frame gives the boxes the folder-driven ``track`` gives on the same inputs. A camera not pushed in a frame
has no detections (and no depth) in it. Depth is ``(H, W)`` per camera at the calibration's resolution:
uint16 millimetres (the AIC25 convention, 0 = no surface) or float metres (NaN or <= 0 = no surface).
Embeddings ``(N, D)`` and keypoints ``(N, K, 3)`` (CrowdPose-14 order) ride on the
:class:`~mtmc3d.core.types.Detections`, or are given to :meth:`LivePipeline.push` beside them.

Converters: :func:`detections_from_numpy` (boxes, scores, classes as arrays) and
:func:`detections_from_ultralytics` (an Ultralytics ``Results``, read by duck typing: ``boxes.xyxy``,
``boxes.conf``, ``boxes.cls``, ``names`` and optionally ``keypoints.data``; torch tensors or numpy arrays;
ultralytics is not a dependency).

Cost: as :meth:`Pipeline.step`; pushing validates the arrays and converts depth to float32 metres once per
camera and frame (one pass over the depth map). Memory: the inputs of one frame.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.config import PipelineConfig
from mtmc3d.core.errors import ConfigError, SceneFormatError
from mtmc3d.core.types import NUM_CLASSES, Detections
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.depth import Roi, mm_to_metres
from mtmc3d.io.scene import Scene, camera_sort_key
from mtmc3d.pipeline import FrameOutput, Pipeline


class _PushedDepth:
    """One camera's pushed depth of the current frame, read like a :class:`~mtmc3d.io.depth.DepthReader`."""

    def __init__(self) -> None:
        self.frame: int | None = None
        self.metres: npt.NDArray[np.float32] | None = None

    def __contains__(self, frame: int) -> bool:
        return self.metres is not None and frame == self.frame

    def read(self, frame: int, roi: Roi | None = None) -> npt.NDArray[np.float32]:
        assert self.metres is not None and frame == self.frame
        if roi is None:
            return self.metres
        h, w = self.metres.shape
        x1, y1, x2, y2 = (int(v) for v in roi)
        return self.metres[max(0, min(y1, h)):max(0, min(y2, h)), max(0, min(x1, w)):max(0, min(x2, w))]

    def read_regions(self, frame: int, boxes: Any) -> npt.NDArray[np.float32]:
        """The whole frame (already in memory; equal to :meth:`read` inside every box, as the file reader's)."""
        return self.read(frame)

    def close(self) -> None:
        self.metres = None


class _PushedSources:
    """What :class:`Pipeline` asks of its sources, served from the frame's pushed inputs."""

    detector = None
    embed_mode = "pushed"
    pose_mode = "pushed"

    def __init__(self, cameras: Sequence[str]) -> None:
        self.cams = list(cameras)
        self.dets: dict[str, Detections] = {}
        self.images: dict[str, np.ndarray] = {}

    def frame(self, frame: int, map_cameras: Any = None) -> dict[str, Detections]:
        return {c: self.dets.get(c, Detections.empty()) for c in self.cams}

    def image(self, cam: str, frame: int) -> np.ndarray:
        if cam not in self.images:
            raise SceneFormatError(f"camera {cam}: frame {frame}: lift.segmenter = 'sam' needs the camera image "
                                   "(LivePipeline.push(..., image=BGR array))")
        return self.images[cam]

    def frame_count(self) -> int:
        return 0  # a live stream has no known length

    def clear(self) -> None:
        self.dets.clear()
        self.images.clear()

    def close(self) -> None:
        self.clear()


def _as_scene(cameras: Scene | Mapping[str, Camera] | str | Path) -> Scene:
    if isinstance(cameras, Scene):
        return cameras
    if isinstance(cameras, (str, Path)):
        p = Path(cameras)
        if p.is_dir():
            return Scene.open(p)
        from mtmc3d.io.calibration import read_calibration

        if not p.is_file():
            raise SceneFormatError(f"{p}: calibration file not found")
        c = read_calibration(p)
        cams = {k: c.cameras[k] for k in sorted(c.cameras, key=camera_sort_key)}
        return Scene(root=p.parent, cameras=cams, map_info=c.map_info, calibration_warnings=list(c.warnings))
    cams = dict(cameras)
    bad = [k for k, v in cams.items() if not isinstance(v, Camera)]
    if bad:
        raise TypeError(f"LivePipeline: cameras must map camera ids to mtmc3d Camera objects ({bad[0]!r} does not)")
    return Scene(root=Path("."), cameras={k: cams[k] for k in sorted(cams, key=camera_sort_key)}, map_info=None)


class LivePipeline:
    """The online tracker fed in memory, frame by frame (see module docstring).

    Args:
        config: the pipeline configuration (:func:`mtmc3d.load_config`); default = the built-in defaults.
        cameras: a :class:`~mtmc3d.io.scene.Scene`, a scene folder, a ``calibration.json`` path, or
            ``{camera id: Camera}``.
        scene_id: the scene id of the boxes (AIC25 submission rows).
        priors: :class:`~mtmc3d.lift.priors.ClassPriors` (default: ``lift.priors_path`` or the built-in ones).
    """

    def __init__(self, config: PipelineConfig | None = None,
                 cameras: Scene | Mapping[str, Camera] | str | Path | None = None, *,
                 scene_id: int = 0, priors: Any = None) -> None:
        if cameras is None:
            raise TypeError("LivePipeline needs the cameras: a calibration.json path, a Scene or {id: Camera}")
        config = config or PipelineConfig()
        if config.lift.mode == "late" and config.lift.segmenter == "oracle":
            raise ConfigError("config lift.segmenter = 'oracle' reads the simulator's mask files; the push API "
                              "has none (use 'depth' or 'sam')")
        scene = _as_scene(cameras)
        self._sources = _PushedSources(scene.camera_ids)
        self._depth = {cam: _PushedDepth() for cam in scene.camera_ids}
        self.pipeline = Pipeline(config, scene, scene_id=scene_id, priors=priors, sources=self._sources,
                                 depth_readers=self._depth.get)
        self.frame = 0  # the frame the next step() processes

    @property
    def camera_ids(self) -> list[str]:
        return self.pipeline.camera_ids

    @property
    def cameras(self) -> dict[str, Camera]:
        return self.pipeline.scene.cameras

    def push(self, camera: str, detections: Detections | None = None, *, depth: npt.ArrayLike | None = None,
             embeddings: npt.ArrayLike | None = None, keypoints: npt.ArrayLike | None = None,
             image: npt.ArrayLike | None = None) -> None:
        """Inputs of ``camera`` for the frame the next :meth:`step` processes (once per camera and frame).

        ``embeddings`` (N, D) / ``keypoints`` (N, K, 3) replace those on ``detections``; ``depth`` is (H, W)
        uint16 millimetres or float metres; ``image`` (H, W, 3) BGR is needed only by ``lift.segmenter = 'sam'``.
        """
        at = f"camera {camera}: frame {self.frame}"
        if camera not in self._depth:
            raise SceneFormatError(f"{at}: not a camera of the calibration (cameras: {', '.join(self.camera_ids)})")
        if camera in self._sources.dets:
            raise SceneFormatError(f"{at}: pushed twice before step()")
        d = detections if detections is not None else Detections.empty()
        try:
            if embeddings is not None:
                d = d.with_(embedding=embeddings)
            if keypoints is not None:
                d = d.with_(keypoints=keypoints)
        except ValueError as exc:
            raise SceneFormatError(f"{at}: {exc}") from None
        if len(d):
            bad = (d.class_id < 0) | (d.class_id >= NUM_CLASSES)
            if bad.any():
                raise SceneFormatError(f"{at}: field 'class_id': {int(d.class_id[bad][0])} is not an AIC25 class id "
                                       f"(0..{NUM_CLASSES - 1}; map the detector's classes, e.g. class_map=)")
            if not (np.isfinite(d.xyxy).all() and np.isfinite(d.score).all()):
                raise SceneFormatError(f"{at}: field 'xyxy' / 'score': NaN or infinite values")
        cam = self.cameras[camera]
        if depth is not None:
            arr = np.asarray(depth)
            if arr.shape != (cam.height, cam.width):
                raise SceneFormatError(f"{at}: field 'depth': shape {arr.shape}, the calibration says "
                                       f"{(cam.height, cam.width)} (H, W)")
            if arr.dtype.kind in "iu":
                metres = mm_to_metres(arr)
            elif arr.dtype.kind == "f":
                metres = arr.astype(np.float32, copy=True)
                np.copyto(metres, np.float32(np.nan), where=~(metres > 0) | ~np.isfinite(metres))
            else:
                raise SceneFormatError(f"{at}: field 'depth': dtype {arr.dtype}, expected uint16 mm or float metres")
            self._depth[camera].frame, self._depth[camera].metres = self.frame, metres
        if image is not None:
            img = np.asarray(image)
            if img.shape != (cam.height, cam.width, 3):
                raise SceneFormatError(f"{at}: field 'image': shape {img.shape}, expected {(cam.height, cam.width, 3)}")
            self._sources.images[camera] = np.ascontiguousarray(img, dtype=np.uint8)
        self._sources.dets[camera] = d

    def step(self) -> FrameOutput:
        """Process the frame pushed since the last step (cameras not pushed are empty); the next frame follows."""
        try:
            return self.pipeline.step(self.frame)
        finally:
            self._sources.clear()
            for r in self._depth.values():
                r.close()
            self.frame += 1

    def close(self) -> None:
        self.pipeline.close()

    def __enter__(self) -> LivePipeline:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------------- converters
def detections_from_numpy(boxes: npt.ArrayLike, scores: npt.ArrayLike, class_ids: npt.ArrayLike, *,
                          box_format: str = "xyxy", embeddings: npt.ArrayLike | None = None,
                          keypoints: npt.ArrayLike | None = None,
                          class_map: Mapping[int, int] | None = None) -> Detections:
    """:class:`Detections` from arrays: boxes (N, 4) in pixels (``xyxy`` or ``xywh`` = left, top, width,
    height), scores (N,), class ids (N,), optional embeddings (N, D) and keypoints (N, K, 3).

    ``class_map`` (detector class -> AIC25 class id) maps the classes and drops rows of unmapped classes;
    without it, the class ids must be AIC25 ids already.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if box_format == "xywh":
        b = np.column_stack([b[:, :2], b[:, :2] + b[:, 2:]])
    elif box_format != "xyxy":
        raise ValueError(f"box_format {box_format!r}: expected 'xyxy' or 'xywh'")
    cls = np.asarray(class_ids).reshape(-1)
    if cls.size and np.any(cls != np.round(cls)):
        raise ValueError("class_ids: expected integers")
    cls = cls.astype(np.int64)
    keep = np.ones(len(cls), dtype=bool)
    if class_map is not None:
        mapped = np.array([class_map.get(int(c), -1) for c in cls.tolist()], dtype=np.int64)
        keep, cls = mapped >= 0, mapped
    d = Detections(xyxy=b, score=np.asarray(scores, dtype=np.float64).reshape(-1), class_id=cls,
                   embedding=None if embeddings is None else np.asarray(embeddings, dtype=np.float32),
                   keypoints=None if keypoints is None else np.asarray(keypoints, dtype=np.float32))
    return d if keep.all() else d[keep].with_(det_index=np.arange(int(keep.sum())))


def _numpy(x: Any) -> np.ndarray:
    """A torch tensor (on any device) or array-like as a numpy array."""
    if hasattr(x, "detach"):
        x = x.detach()
    if hasattr(x, "cpu"):
        x = x.cpu()
    if hasattr(x, "numpy"):
        x = x.numpy()
    return np.asarray(x)


def detections_from_ultralytics(result: Any, *, class_map: Sequence[str] = (),
                                embeddings: npt.ArrayLike | None = None) -> Detections:
    """:class:`Detections` from one Ultralytics ``Results`` (``model(image)[0]``; detect or pose models).

    Classes map as :attr:`PerceptionConfig.det_class_map <mtmc3d.perception.config.PerceptionConfig>`:
    ``class_map`` entries ``'MODEL=AIC'`` (model class index or name = AIC25 class), or by name when empty
    (``person`` -> Person, names equal to an AIC25 class name); rows of unmapped classes are dropped. Pose
    keypoints (``keypoints.data``, COCO-17 or CrowdPose-14) become the CrowdPose-14 keypoints.
    """
    from mtmc3d.perception.pose import coco17_to_crowdpose14
    from mtmc3d.perception.yolo import resolve_class_map

    boxes = getattr(result, "boxes", None)
    if boxes is None:
        raise TypeError("detections_from_ultralytics: expected an Ultralytics Results with .boxes (a detect or "
                        f"pose model's output), got {type(result).__name__}")
    xyxy = _numpy(boxes.xyxy).reshape(-1, 4)
    names = getattr(result, "names", None) or {}
    names = dict(enumerate(names)) if isinstance(names, (list, tuple)) else {int(k): str(v) for k, v in names.items()}
    cls = _numpy(boxes.cls).reshape(-1).astype(np.int64)
    num = max([len(names), int(cls.max()) + 1 if cls.size else 0])
    table = resolve_class_map(list(class_map), names, num, "the Ultralytics model")
    kp = None
    kobj = getattr(result, "keypoints", None)
    if kobj is not None and getattr(kobj, "data", None) is not None:
        k = _numpy(kobj.data).astype(np.float32)
        if k.ndim == 3 and k.shape[0] == len(xyxy):
            if k.shape[2] == 2:
                k = np.concatenate([k, np.ones((*k.shape[:2], 1), np.float32)], axis=2)
            if k.shape[1] not in (17, 14):
                raise ValueError(f"detections_from_ultralytics: {k.shape[1]} keypoints per box; expected COCO-17 "
                                 "or CrowdPose-14")
            kp = coco17_to_crowdpose14(k) if k.shape[1] == 17 else k
    return detections_from_numpy(xyxy, _numpy(boxes.conf), cls, embeddings=embeddings, keypoints=kp,
                                 class_map={i: int(c) for i, c in enumerate(table.tolist()) if c >= 0})
