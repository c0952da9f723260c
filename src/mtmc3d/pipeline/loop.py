"""The online loop: per-camera perception -> single-camera tracking -> multi-camera association -> 3D boxes.

Causal and bounded: :meth:`Pipeline.step` for frame t uses only inputs of frames <= t, and every stage keeps
bounded state (trackers expire tracks; depth, masks and video are read one frame at a time; the submission
is streamed to disk). The Python API and the ``track`` command share this class::

    pipe = Pipeline(config, Scene.open("scene"), detections="scene/detections", scene_id=15)
    summary = pipe.run(out="track1.txt")          # or: for f in range(n): boxes = pipe.step(f).boxes

Per-stage wall-clock time and counters are collected in :attr:`Pipeline.timer`. With ``run.decode_ahead`` a
worker thread prepares frame t+1 (detection rows, video appearance, depth under all its detection boxes) while
frame t is tracked; its time is in :attr:`Pipeline.ahead_timer` (off by default: docs/benchmarks/scale.md
has its measurements).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mtmc3d.config import PipelineConfig
from mtmc3d.core.errors import DepthFileError, SceneFormatError
from mtmc3d.core.progress import make_bar
from mtmc3d.core.timing import StageTimer
from mtmc3d.core.types import Boxes3D, Detections
from mtmc3d.io.depth import DepthReader, RegionBuffer
from mtmc3d.io.inflate import resolve
from mtmc3d.io.motdet import TrackWriter
from mtmc3d.io.scene import Scene
from mtmc3d.io.submission import SubmissionWriter
from mtmc3d.lift import Lifter
from mtmc3d.lift.segment import PerceptionSegmenter
from mtmc3d.mtmc import MTMCFrame, MultiCameraTracker
from mtmc3d.mtmc.output import global_id_detections
from mtmc3d.pipeline.depth import FrameDepth
from mtmc3d.pipeline.sources import SceneSources, build_sources
from mtmc3d.sct import make_tracker
from mtmc3d.state import TrackStates
from mtmc3d.state.visibility import seen_through


@dataclass(frozen=True, eq=False)
class FrameOutput:
    """What one online step produced."""

    frame: int
    boxes: Boxes3D  # world-frame 3D boxes with global ids
    tracked: dict[str, Detections]  # per camera: the single-camera tracker's output rows (local ids)
    global_ids: dict[str, np.ndarray]  # per camera: global id of each tracked row (-1 = none)
    mtmc: MTMCFrame  # the multi-camera stage's output: tracks, member views, per-camera global ids


@dataclass(frozen=True, eq=False)
class Front2D:
    """The 2D part of one online step (:meth:`Pipeline.front`), the same for every pipeline whose
    front-determining config sections agree (:func:`mtmc3d.pipeline.shared.front_key`)."""

    frame: int
    detections: dict[str, Detections]  # per camera: the perception's rows
    tracked: dict[str, Detections]  # per camera: the single-camera tracker's output rows (local ids)
    depth: Any = None  # the frame's depth source decoded ahead (run.decode_ahead), or None


@dataclass(frozen=True)
class RunSummary:
    frames: int
    rows: int
    seconds: float
    output: Path | None
    timings: dict[str, Any]
    inputs: dict[str, Any] = field(default_factory=dict)  # what the run used: scene id, cameras, sources


def _views_per_key(mf: MTMCFrame, tracked: Mapping[str, Detections]) -> dict[tuple[str, int], int]:
    """``(camera, local id) -> number of cameras`` of the output track each tracked row belongs to."""
    n = np.bincount(mf.member_track, minlength=len(mf))
    out: dict[tuple[str, int], int] = {}
    for t, c, r in zip(mf.member_track.tolist(), mf.member_camera.tolist(), mf.member_row.tolist(), strict=True):
        cam = mf.camera_ids[c]
        out[(cam, int(tracked[cam].track_id[r]))] = int(n[t])
    return out


class Pipeline:
    """One scene's online tracker (see module docstring)."""

    def __init__(self, config: PipelineConfig, scene: Scene, detections: str | Path | None = None, *,
                 scene_id: int = 0, priors: Any = None, sources: Any = None,
                 depth_readers: Callable[[str], Any] | None = None):
        """``sources`` / ``depth_readers`` replace the scene's files (the push API, :mod:`mtmc3d.pipeline.live`):
        an object with :class:`~mtmc3d.pipeline.sources.SceneSources`' ``frame`` / ``image`` / ``close`` and
        ``camera -> DepthReader-like or None``."""
        self.config = config
        self.scene = scene
        self.scene_id = int(scene_id)
        self.timer = StageTimer()
        self.camera_ids = scene.camera_ids
        if sources is not None:
            self.sources = sources
        else:
            det_dir = Path(detections) if detections is not None else scene.detections_dir()
            with self.timer.stage("open_inputs"):
                self.sources = build_sources(config.perception, scene, det_dir, kernels=config.lift.kernels)
        self._depth_readers = depth_readers
        self.trackers = {cam: make_tracker(config.sct, camera=cam) for cam in self.camera_ids}
        segmenter = None
        if config.lift.mode == "late" and config.lift.segmenter == "sam":
            from mtmc3d.perception.sam import SamSegmenter

            segmenter = PerceptionSegmenter(SamSegmenter.from_config(config.perception))
        mask_paths = None
        if config.lift.mode == "late" and config.lift.segmenter == "oracle":
            mask_paths = {cam: scene.masks_path(cam) for cam in self.camera_ids}
            missing = [p for p in mask_paths.values() if not p.is_file()]
            if missing:
                raise SceneFormatError(f"{missing[0]}: lift.segmenter = 'oracle' needs instance masks "
                                       "(`mtmc3d sim --masks` writes them)")
        # priors=None: the Lifter loads lift.priors_path, or uses the built-in priors
        self.lifter = Lifter(config.lift, scene.cameras, priors, segmenter=segmenter, mask_paths=mask_paths,
                             timer=self.timer, on_bad_depth=config.run.on_bad_depth)
        self.priors = self.lifter.priors
        self.mtmc = MultiCameraTracker(config.mtmc, scene.cameras, appearance=self.sources.embed_mode,
                                       top_speed=self.priors.max_speed)
        self.states = None
        sc = config.state
        if sc.enabled == "on" or (sc.enabled == "auto" and self.priors.unseen_fraction > sc.auto_unseen_fraction):
            fps = float(np.median([c.fps for c in scene.cameras.values()]))
            self.states = TrackStates(config.state, fps, rigid=self.lifter.rigid, max_speed=self.priors.max_speed)
        self.inflate_backend = resolve(config.run.inflate)[0]  # a backend that is not installed fails here
        self._depth: dict[str, Any] = {}
        self._depth_buffers: dict[tuple[str, int], RegionBuffer] = {}  # (camera, slot) -> reused region frame
        self._depth_slot = 0  # the slot of the worker's last source (run.decode_ahead): 1 or 2
        self._depth_bad: dict[str, DepthFileError] = {}
        self._pool = ThreadPoolExecutor(config.run.camera_workers) if config.run.camera_workers > 1 else None
        self._depth_pool: ThreadPoolExecutor | None = None  # run.depth_threads, made on first use
        self._ahead_pool: ThreadPoolExecutor | None = None  # run.decode_ahead, made on first use
        self._ahead: tuple[int, Future[tuple[dict[str, Detections], FrameDepth | None]]] | None = None
        self.ahead_timer = StageTimer()  # the worker's time (merged into the summary's timings by run)
        self._last_frame = -1  # of back
        self._last_front = -1
        self._views: dict[tuple[str, int], int] = {}  # (camera, local id) -> cameras of its object, last frame

    # ------------------------------------------------------------------------------------------ inputs
    def frame_count(self) -> int:
        """Frames to process: the last frame with any detection + 1, capped by ``run.max_frame``."""
        return min(self.sources.frame_count(), self.config.run.max_frame)

    def _map(self, fn: Callable[[str], Any]) -> dict[str, Any]:
        if self._pool is None:
            return {cam: fn(cam) for cam in self.camera_ids}
        return dict(zip(self.camera_ids, self._pool.map(fn, self.camera_ids), strict=True))

    def _depth_reader(self, cam: str) -> Any:
        if cam in self._depth_bad:  # a file that does not open is not reopened every frame (on_bad_depth=skip)
            bad = self._depth_bad[cam]
            raise DepthFileError(str(bad), bad.reason)
        if cam not in self._depth and self._depth_readers is not None:
            self._depth[cam] = self._depth_readers(cam)
        if cam not in self._depth:
            p = self.scene.depth_path(cam)
            try:
                run = self.config.run
                self._depth[cam] = (DepthReader(p, cam, inflate=run.inflate, kernels=self.config.lift.kernels)
                                    if p.is_file() else None)
            except DepthFileError as exc:
                self._depth_bad[cam] = exc
                raise
            if self._depth[cam] is None:
                self.timer.counters["camera_without_depth"] += 1
        return self._depth[cam]

    def depth_source(self, frame: int, boxes: Mapping[str, Detections] | None = None) -> FrameDepth:
        """``source(cam, roi=None) -> float32 metres (NaN invalid) or None`` for this frame (lazy, per camera).

        With ``boxes`` (camera -> this frame's tracked boxes) a whole-frame request decodes only the depth
        chunks that the boxes touch and is NaN elsewhere (``DepthReader.read_regions``): the lift stage reads
        depth only inside tracked boxes, so its output is unchanged (``run.depth_regions``).
        """
        return FrameDepth(frame, self._depth_reader, self.timer, boxes)

    def _ahead_slot(self) -> int:
        """(main thread) The buffer slot of the next source the worker fills (``run.decode_ahead``): 1 and 2 in
        turn, since the source it filled before is in use meanwhile; the main thread's own sources (slot 0)
        are used one at a time."""
        self._depth_slot = 2 if self._depth_slot == 1 else 1
        return self._depth_slot

    def _frame_source(self, frame: int, boxes: Mapping[str, Detections] | None, slot: int) -> FrameDepth:
        """:meth:`depth_source` for this pipeline's own steps, whose region reads reuse the frames of buffer
        ``slot`` (0, or :meth:`_ahead_slot` for the worker's), one per camera."""
        if "depth_source" in self.__dict__:  # replaced on the instance (tests, callers): theirs, as it is
            return self.depth_source(frame, boxes)
        bufs = self._depth_buffers

        def buffer(cam: str) -> RegionBuffer:
            key = (cam, slot)
            if key not in bufs:  # made on first use by this thread (the worker or the main thread)
                bufs[key] = RegionBuffer()
            return bufs[key]

        return FrameDepth(frame, self._depth_reader, self.timer, boxes, buffers=buffer)

    # ------------------------------------------------------------------------------------------ ahead
    @property
    def decodes_ahead(self) -> bool:
        """Whether frame t+1's inputs are prepared on a worker during frame t (``run.decode_ahead``): with
        detection files (a model detector and SAM masks read the sources on the main thread) and the real
        depth source (not one handed in by a caller)."""
        cfg = self.config
        return (cfg.run.decode_ahead and isinstance(self.sources, SceneSources) and self.sources.detector is None
                and cfg.lift.segmenter != "sam" and "depth_source" not in self.__dict__)

    def _prepare(self, frame: int, slot: int) -> tuple[dict[str, Detections], FrameDepth | None]:
        """(worker thread) Frame ``frame``'s detections (with appearance from the video when configured) and,
        for late aggregation, its depth decoded under all its detection boxes: every box the tracker will
        output is one of them, so the chunks the lift stage reads are among those decoded."""
        t = self.ahead_timer
        with t.stage("ahead"):
            with t.stage("ahead.perception"):
                dets = self.sources.frame(frame)
            if self.config.lift.mode != "late":
                return dets, None
            src = self._frame_source(frame, dets if self.config.run.depth_regions else None, slot)
            src.preload(sorted(c for c, d in dets.items() if len(d)), None, t, "ahead.depth")
        return dets, src

    def _submit_ahead(self, frame: int) -> None:
        if self._ahead_pool is None:
            self._ahead_pool = ThreadPoolExecutor(1, thread_name_prefix="mtmc3d-ahead")
            for cam in self.camera_ids:  # readers are opened here, on the main thread, once
                try:
                    self._depth_reader(cam)
                except DepthFileError:
                    pass  # raised again where the Lifter asks for the camera's depth
        self._ahead = (frame, self._ahead_pool.submit(self._prepare, frame, self._ahead_slot()))

    def _take_ahead(self, frame: int) -> tuple[dict[str, Detections], FrameDepth | None] | None:
        """What the worker prepared for ``frame`` (waiting for it), or None when it prepared another frame."""
        if self._ahead is None:
            return None
        f, fut = self._ahead
        self._ahead = None
        with self.timer.stage("wait_ahead"):
            res = fut.result()  # the worker's exception, if any, is raised here: as if read on this thread
        return res if f == frame else None

    def _frame_depth(self, frame: int, tracked: Mapping[str, Detections], used: list[str],
                     ready: FrameDepth | None = None) -> FrameDepth:
        """The frame's depth source for the cameras ``used``: the one decoded ahead (``ready``), else with
        ``run.depth_threads = 2`` they are decoded before the Lifter starts, on two threads
        (:mod:`mtmc3d.pipeline.depth`)."""
        if ready is not None:
            return ready
        src = self._frame_source(frame, tracked if self.config.run.depth_regions else None, 0)
        if self.config.run.depth_threads > 1 and self.config.lift.mode == "late" and isinstance(src, FrameDepth):
            if self._depth_pool is None:
                self._depth_pool = ThreadPoolExecutor(1, thread_name_prefix="mtmc3d-depth")
            src.preload(used, self._depth_pool)
        return src

    def _absent(self, depth: FrameDepth) -> Callable[[Boxes3D], np.ndarray] | None:
        """The track-state stage's test of predicted boxes against the frame's depth (coast_see_through)."""
        sc = self.config.state
        if not sc.coast_see_through:
            return None
        def roi_depth(cam: str, roi: tuple[int, int, int, int]) -> Any:
            try:
                return depth(cam, roi)
            except DepthFileError:  # counted by the lift stage of this frame; no see-through evidence here
                if self.config.run.on_bad_depth != "skip":
                    raise
                return None

        return lambda boxes: seen_through(boxes, self.scene.cameras, roi_depth, margin=sc.see_through_margin)

    def mask_source(self, frame: int) -> Callable[[str], Any] | None:
        """Auxiliary segmenter input: the camera image for ``lift.segmenter = 'sam'``, else None."""
        if self.config.lift.segmenter != "sam":
            return None
        return lambda cam: self.sources.image(cam, frame)

    # ------------------------------------------------------------------------------------------ the step
    def step(self, frame: int, next_frame: int | None = None) -> FrameOutput:
        """Process frame ``frame`` (must be called with increasing frames). ``next_frame``: the frame the
        next call will process, whose inputs are then prepared on a worker meanwhile (``run.decode_ahead``)."""
        front = self.front(frame, next_frame)
        return self.back(front.frame, front.tracked, front.depth)

    def front(self, frame: int, next_frame: int | None = None, *, timer: StageTimer | None = None) -> Front2D:
        """The 2D part of :meth:`step`: the frame's detections (perception) and each camera's single-camera
        tracking. It depends only on the ``perception``, ``sct`` and ``run`` sections and ``lift.kernels``
        (the classic descriptor's kernels), so pipelines whose configs agree on them can share it
        (:mod:`mtmc3d.pipeline.shared`). ``timer``: where its stages are timed (default :attr:`timer`)."""
        if frame <= self._last_front:
            raise ValueError(f"Pipeline.step: frame {frame} after frame {self._last_front} (online, increasing)")
        self._last_front = frame
        t = timer if timer is not None else self.timer
        ahead = self._take_ahead(frame)
        ready = None
        if ahead is not None:
            dets, ready = ahead
        else:
            with t.stage("perception"):
                dets = self.sources.frame(frame, self._map)
        if next_frame is not None and next_frame > frame and self.decodes_ahead:
            self._submit_ahead(next_frame)
        with t.stage("sct"):
            tracked = self._map(lambda cam: self.trackers[cam].update(dets[cam]))
        return Front2D(frame=frame, detections=dets, tracked=tracked, depth=ready)

    def back(self, frame: int, tracked: Mapping[str, Detections], depth_ready: Any = None) -> FrameOutput:
        """The rest of :meth:`step` on the frame's tracked boxes (:meth:`front`): depth positions, multi-camera
        association, 3D boxes, track state. ``depth_ready``: the frame's depth source
        (``source(cam, roi=None)``, as :meth:`depth_source`'s) when another reader prepared it, else None (this
        pipeline reads its own). Inputs are not modified (a front's output can feed several pipelines)."""
        if frame <= self._last_frame:
            raise ValueError(f"Pipeline.step: frame {frame} after frame {self._last_frame} (online, increasing)")
        self._last_frame = frame
        t = self.timer
        ready = depth_ready
        tracked = dict(tracked)
        depth, positions = None, None
        if self.config.mtmc.position == "depth" and self.config.lift.mode == "late":
            with t.stage("observe"):
                depth = self._frame_depth(frame, tracked, sorted(c for c, d in tracked.items() if len(d)), ready)
                positions = self.lifter.observe(frame, tracked, depth, self.mask_source(frame), self._views)
        with t.stage("mtmc"):
            mf = self.mtmc.update(frame, tracked, positions)
            if positions is not None:
                self._views = _views_per_key(mf, tracked)
        with t.stage("lift"):
            if depth is None:
                used = sorted({mf.camera_ids[c] for c in np.unique(mf.member_camera).tolist()})
                depth = self._frame_depth(frame, tracked, used, ready)
            boxes = self.lifter.update(frame, mf, tracked, depth, self.mask_source(frame))
        if self.states is not None:
            with t.stage("state"):
                boxes = self.states.update(frame, boxes, self._absent(depth),
                                           fitted=np.isin(boxes.track_id, self.lifter.fitted_ids),
                                           absorbed=mf.absorbed)
        if self.config.run.min_score_out > 0 and len(boxes):
            boxes = boxes[boxes.score >= self.config.run.min_score_out]
        return FrameOutput(frame=frame, boxes=boxes, tracked=tracked, global_ids=dict(mf.global_ids), mtmc=mf)

    # ------------------------------------------------------------------------------------------ the loop
    def run(self, out: str | Path | None = None, frames: Iterable[int] | None = None, *,
            progress: bool | None = None, on_frame: Callable[[FrameOutput], None] | None = None) -> RunSummary:
        """Run over ``frames`` (default: all), streaming boxes to the submission file ``out``."""
        import time

        frame_list = clip_frames(frames, self.frame_count())  # a range stays lazy: --frames 0:100000000
        writer = SubmissionWriter(out, self.scene_id) if out is not None else None
        bar = make_bar(total=len(frame_list), desc=f"track {self.scene.root.name}", enabled=progress)
        t0, c0 = time.perf_counter(), time.process_time()
        ok = False
        try:
            with _blas_limit(self.config.run.blas_threads):
                for k, f in enumerate(frame_list):
                    res = self.step(f, frame_list[k + 1] if k + 1 < len(frame_list) else None)
                    if writer is not None:
                        writer.write(f, res.boxes)
                    if on_frame is not None:
                        on_frame(res)
                    bar.update(1)
                    if k % 10 == 0:
                        el = time.perf_counter() - t0
                        bar.set_postfix(fps=f"{(k + 1) / max(el, 1e-9):.1f}", tracks=len(res.boxes))
            ok = True
        finally:
            bar.close()
            if writer is not None:
                writer.close(ok=ok)
        return self.summary(len(frame_list), writer.rows if writer else 0, time.perf_counter() - t0,
                            Path(out) if out is not None else None, time.process_time() - c0)

    def summary(self, frames: int, rows: int, seconds: float, out: Path | None, cpu_seconds: float) -> RunSummary:
        """The :class:`RunSummary` of a finished run over ``frames`` frames (counters and timings collected)."""
        self.timer.counters.update({f"lift_{k}": v for k, v in self.lifter.warnings.items()})
        if self.states is not None:
            self.timer.counters["state_coasted"] = self.states.coasted
            self.timer.counters["state_seen_gone"] = self.states.seen_gone
            self.timer.counters["state_absorbed"] = self.states.absorbed
        self._drop_ahead()
        src = getattr(self.sources, "timer", None)  # video decoding and appearance: on the worker if it ran
        if src is not None:
            dest, prefix = ((self.ahead_timer, "ahead.") if self._ahead_pool is not None
                            else (self.timer, "perception."))
            for k, v in src.seconds.items():
                dest.add(prefix + k, v, src.calls.get(k, 0))
            src.seconds.clear()
            src.calls.clear()
        timings = self.timer.as_dict(frames)
        timings["worker"] = self.ahead_timer.as_dict(frames)  # in parallel with the stages above
        timings["cpu_seconds"] = cpu_seconds  # all threads of the process
        return RunSummary(frames=frames, rows=rows, seconds=seconds, output=out, timings=timings,
                          inputs=self.describe_inputs())

    def describe_inputs(self) -> dict[str, Any]:
        """The scene id and the input sources chosen (``perception.*`` = auto resolves to one of them)."""
        return {"scene_id": self.scene_id, "cameras": len(self.camera_ids),
                "detections": "files" if self.sources.detector is None else "yolo",
                "embeddings": self.sources.embed_mode, "keypoints": self.sources.pose_mode,
                "segmenter": self.config.lift.segmenter if self.config.lift.mode == "late" else "-",
                "lift": self.config.lift.mode, "temporal": self.config.mtmc.temporal,
                "track_state": "on" if self.states is not None else "off", "inflate": self.inflate_backend}

    def _drop_ahead(self) -> None:
        """Wait for (and discard) work prepared for a frame that will not be processed."""
        if self._ahead is not None:
            _, fut = self._ahead
            self._ahead = None
            fut.cancel()
            try:
                fut.result()
            except BaseException:  # the frame is not processed: its errors do not matter
                pass

    def close(self) -> None:
        self._drop_ahead()
        if self._ahead_pool is not None:  # before the sources and readers it uses are closed
            self._ahead_pool.shutdown()
            self._ahead_pool = None
        if self._depth_pool is not None:  # before the readers it uses are closed
            self._depth_pool.shutdown()
            self._depth_pool = None
        for r in self._depth.values():
            if r is not None:
                r.close()
        self.lifter.close()
        self.sources.close()
        if self._pool is not None:
            self._pool.shutdown()

    def __enter__(self) -> Pipeline:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def clip_frames(frames: Iterable[int] | None, n: int) -> Sequence[int]:
    """The frames of ``frames`` (all when None) inside ``0 <= f < n``, in their order; a range is clipped
    as a range (no list of a huge request is ever made)."""
    if frames is None:
        return range(max(n, 0))
    if isinstance(frames, range) and frames.step > 0:
        step = frames.step
        first = max(0, -(-(0 - frames.start) // step))  # index of the first element >= 0
        stop = max(0, -(-(n - frames.start) // step))  # index of the first element >= n
        return frames[first:stop]
    return [int(f) for f in frames if 0 <= f < n]


def _blas_limit(threads: int) -> Any:
    """A context limiting BLAS / OpenMP to ``threads`` threads (threadpoolctl); ``0``: the libraries' default.
    The tracker's matrix products are small: more threads only spin on the cores the tracker's own threads
    use."""
    if threads <= 0:
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=threads)


def track_scene(config: PipelineConfig, scene_dir: str | Path, out: str | Path, *,
                detections: str | Path | None = None, scene_id: int = 0, priors: Any = None,
                frames: Iterable[int] | None = None, progress: bool | None = None,
                extra_outputs: Mapping[str, Path] | None = None, file_format: str = "mtmc3d") -> RunSummary:
    """Open a scene, run the pipeline over it and write the submission ``out`` (the ``track`` command's core);
    ``extra_outputs`` (``sct`` / ``mtmc`` -> folder) are written in the 2D layout ``file_format``, and
    ``extra_outputs["evidence"]`` (a file) gets the per-track evidence of the offline pass
    (:mod:`mtmc3d.refine.evidence`)."""
    scene = Scene.open(scene_dir)
    with Pipeline(config, scene, detections, scene_id=scene_id, priors=priors) as pipe:
        hooks = _OutputHooks(pipe, extra_outputs or {}, file_format)
        try:
            summary = pipe.run(out, frames, progress=progress, on_frame=hooks if hooks.active else None)
        except BaseException:
            hooks.close(ok=False)
            raise
        hooks.close()
    return summary


class _OutputHooks:
    """Optional per-camera outputs of the intermediate stages (``--sct-out``, ``--mtmc-out``), streamed to disk."""

    def __init__(self, pipe: Pipeline, outputs: Mapping[str, Path], file_format: str = "mtmc3d"):
        self.writers: dict[str, dict[str, TrackWriter]] = {
            kind: {cam: TrackWriter(Path(folder) / f"{cam}.txt", file_format) for cam in pipe.camera_ids}
            for kind, folder in outputs.items() if kind in ("sct", "mtmc")}
        self.evidence = None
        if outputs.get("evidence") is not None:
            from mtmc3d.refine.evidence import EvidenceWriter

            self.evidence = EvidenceWriter(outputs["evidence"], pipe.camera_ids)
        self.active = bool(self.writers) or self.evidence is not None

    def __call__(self, res: FrameOutput) -> None:
        if self.evidence is not None:
            self.evidence(res)
        for cam, d in res.tracked.items():
            if "sct" in self.writers:
                self.writers["sct"][cam].write(res.frame, d)
            if "mtmc" in self.writers:
                self.writers["mtmc"][cam].write(res.frame, global_id_detections(res.mtmc, cam, d))

    def close(self, ok: bool = True) -> None:
        if self.evidence is not None:
            self.evidence.close(ok=ok)
        for per_cam in self.writers.values():
            for w in per_cam.values():
                w.close(ok=ok)
