"""The per-frame depth source of the lift stage: depth maps read from the scene's files.

The Lifter asks for one camera's depth at a time. With the frame's tracked boxes, a whole-frame request
decodes only the depth chunks the boxes touch (NaN elsewhere, :meth:`mtmc3d.io.depth.DepthReader.read_regions`);
the lift stage reads depth only inside tracked boxes, so its output is unchanged (``run.depth_regions``).

With a thread pool (``run.depth_threads = 2``), :meth:`FrameDepth.preload` decodes the cameras the Lifter
will ask for before the lift stage starts, split over two threads: region reads inflate raw chunks with
zlib, which releases the GIL, so two decoding threads run in parallel. Decoding *during* the lift stage in a
helper thread does not pay: the lift stage is GIL-bound numpy work (docs/benchmarks/scale.md). Preloading
holds the frame's decoded cameras at once (one float32 frame per camera: 8 MiB at 1920x1080), memory linear
in cameras. Results do not depend on it.

The pipeline hands each frame's source a reusable frame per camera (:class:`~mtmc3d.io.depth.RegionBuffer`;
with ``run.decode_ahead`` the worker fills two in turn, since frame t+1 is decoded while frame t is in use): a
region read then sets back to NaN only what the previous frame held, not the whole frame.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import Executor
from typing import Any

from mtmc3d.core.timing import StageTimer
from mtmc3d.core.types import Detections
from mtmc3d.io.depth import ChunkCache, DepthReader, RegionBuffer

Reader = Callable[[str], Any]  # camera -> DepthReader or None


class FrameDepth:
    """``source(cam, roi=None) -> (H, W) float32 metres (NaN invalid) or None`` for one frame.

    Args:
        frame: AIC frame number.
        reader: camera -> its ``DepthReader`` (None when the camera has no depth file).
        timer: the time spent reading is added to a ``depth_read`` sub-stage of the stage it happens in
            (``observe.depth_read``, ``lift.depth_read``: :meth:`StageTimer.child`); frames without depth are
            counted in ``depth_frame_missing``.
        boxes: camera -> this frame's tracked boxes (region reads), or None for whole frames.
        buffers: camera -> the :class:`~mtmc3d.io.depth.RegionBuffer` its region reads reuse (the arrays of an
            earlier frame's source with the same buffers are overwritten), or None for new arrays.
    """

    def __init__(self, frame: int, reader: Reader, timer: StageTimer, boxes: Mapping[str, Detections] | None = None,
                 buffers: Callable[[str], RegionBuffer] | None = None):
        self.frame = frame
        self._reader = reader
        self._timer = timer
        self._boxes = boxes
        self._buffers = buffers
        self._ready: dict[str, tuple[Any, BaseException | None]] = {}

    def _decode(self, cam: str, roi: tuple[int, int, int, int] | None = None) -> Any:
        """The depth (None when the camera or frame has none); safe to call from any thread (no shared state)."""
        r = self._reader(cam)
        if r is None or self.frame not in r:
            return None
        if roi is None and self._boxes is not None and cam in self._boxes:
            xyxy = self._boxes[cam].xyxy
            if self._buffers is not None and isinstance(r, DepthReader):
                return r.read_regions(self.frame, xyxy, into=self._buffers(cam))
            return r.read_regions(self.frame, xyxy)  # a reader handed in by a caller (the push API's)
        return r.read(self.frame, roi)

    def _held(self, cam: str) -> tuple[Any, BaseException | None]:
        try:
            return self._decode(cam), None
        except Exception as exc:  # kept and raised when the Lifter asks for this camera, as without preloading
            return None, exc

    def preload(self, cameras: Iterable[str], pool: Executor | None, timer: StageTimer | None = None,
                stage: str | None = None) -> None:
        """Decode these cameras now: every other one on a thread of ``pool``, the rest on this thread (all of
        them here when ``pool`` is None); the time goes to ``stage`` of ``timer`` (default: this source's timer,
        a ``depth_read`` sub-stage of the stage being timed).
        ``reader`` is called from this thread for every camera."""
        cams = []
        for c in cameras:
            try:
                if self._reader(c) is not None:
                    cams.append(c)
            except Exception as exc:  # e.g. a corrupt file: raised when the Lifter asks for this camera
                self._ready[c] = (None, exc)
        with (timer or self._timer).stage(stage or self._timer.child("depth_read")):
            if pool is None:
                self._ready.update({c: self._held(c) for c in cams})
                return
            theirs = pool.submit(lambda: {c: self._held(c) for c in cams[1::2]})
            mine = {c: self._held(c) for c in cams[::2]}
            self._ready.update(mine)
            self._ready.update(theirs.result())

    def __call__(self, cam: str, roi: tuple[int, int, int, int] | None = None) -> Any:
        held = self._ready.pop(cam, None)  # a region request drops the preloaded frame too
        if held is not None and roi is None:
            out, exc = held
            if exc is not None:
                raise exc
        else:
            with self._timer.stage(self._timer.child("depth_read")):
                out = self._decode(cam, roi)
        if out is None:
            self._timer.counters["depth_frame_missing"] += 1
        return out


class SharedFrameDepth:
    """One frame's depth decoded once for several pipelines that share their front (the same tracked boxes,
    the same readers: :mod:`mtmc3d.pipeline.shared`).

    A whole-frame (region) request of a camera is decoded on the first request (or by :meth:`preload`) and the
    same array is handed to every pipeline: the stages read it, never write it. A region of interest (the
    track state's see-through test) is read through a per-camera :class:`~mtmc3d.io.depth.ChunkCache`, so each
    storage chunk is decoded once for all pipelines and the values are exactly :meth:`DepthReader.read`'s.
    :meth:`view` gives one pipeline its ``source(cam, roi=None)``: what it is the first to ask for is decoded
    then, timed on its timer (a ``depth_read`` sub-stage of its stage, as when it runs alone), and its
    missing frames are counted there.
    """

    def __init__(self, frame: int, reader: Reader, timer: StageTimer, boxes: Mapping[str, Detections] | None = None,
                 buffers: Callable[[str], RegionBuffer] | None = None):
        self.frame = frame
        self._reader = reader
        self._source = FrameDepth(frame, reader, timer, boxes, buffers)
        self._whole: dict[str, tuple[Any, BaseException | None]] = {}
        self._rois: dict[str, ChunkCache] = {}

    def preload(self, cameras: Iterable[str], pool: Executor | None) -> None:
        """Decode the whole-frame requests of these cameras now (:meth:`FrameDepth.preload`, timed on the
        ``timer`` given at construction)."""
        src = self._source
        src.preload([c for c in cameras if c not in self._whole], pool)
        self._whole.update(src._ready)
        src._ready.clear()

    def whole(self, cam: str, timer: StageTimer) -> Any:
        """The camera's whole-frame request (decoded once), or None without depth."""
        if cam not in self._whole:
            with timer.stage(timer.child("depth_read")):
                self._whole[cam] = self._source._held(cam)
        out, exc = self._whole[cam]
        if exc is not None:
            raise exc
        return out

    def roi(self, cam: str, roi: tuple[int, int, int, int], timer: StageTimer) -> Any:
        """The region ``roi`` of the camera's depth (exactly a direct read's values), or None without depth."""
        with timer.stage(timer.child("depth_read")):
            r = self._reader(cam)
            if r is None or self.frame not in r:
                return None
            if not isinstance(r, DepthReader):  # a reader handed in by a caller
                return r.read(self.frame, roi)
            cache = self._rois.get(cam)
            if cache is None:
                cache = self._rois[cam] = ChunkCache(r, self.frame)
            return cache.read(roi)

    def view(self, timer: StageTimer) -> Callable[[str, tuple[int, int, int, int] | None], Any]:
        """One pipeline's ``source(cam, roi=None)`` of this frame (decoding and missing frames on ``timer``)."""

        def source(cam: str, roi: tuple[int, int, int, int] | None = None) -> Any:
            out = self.whole(cam, timer) if roi is None else self.roi(cam, roi, timer)
            if out is None:
                timer.counters["depth_frame_missing"] += 1
            return out

        return source
