"""The per-frame depth source of the lift stage: depth maps read from the scene's files.

The Lifter asks for one camera's depth at a time. With the frame's tracked boxes, a whole-frame request
decodes only the depth chunks the boxes touch (NaN elsewhere, :meth:`mtmc3d.io.depth.DepthReader.read_regions`);
the lift stage reads depth only inside tracked boxes, so its output is unchanged (``run.depth_regions``).

Decoding ahead in a helper thread was measured and does not pay: although zlib releases the GIL, the
per-chunk h5py and numpy calls need it, and the lift stage's GIL-bound work slowed by as much as the decode
overlapped (8 x 1080p cameras: 74 ms/frame sequential, 82 ms/frame with a helper thread;
docs/benchmarks/scale.md).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from mtmc3d.profiling import StageTimer
from mtmc3d.types import Detections

Reader = Callable[[str], Any]  # camera -> DepthReader or None


class FrameDepth:
    """``source(cam, roi=None) -> (H, W) float32 metres (NaN invalid) or None`` for one frame.

    Args:
        frame: AIC frame number.
        reader: camera -> its ``DepthReader`` (None when the camera has no depth file).
        timer: the time spent reading is added to its ``lift.depth_read`` stage; frames without depth are
            counted in ``depth_frame_missing``.
        boxes: camera -> this frame's tracked boxes (region reads), or None for whole frames.
    """

    def __init__(self, frame: int, reader: Reader, timer: StageTimer, boxes: Mapping[str, Detections] | None = None):
        self.frame = frame
        self._reader = reader
        self._timer = timer
        self._boxes = boxes

    def __call__(self, cam: str, roi: tuple[int, int, int, int] | None = None) -> Any:
        r = self._reader(cam)
        if r is None or self.frame not in r:
            self._timer.counters["depth_frame_missing"] += 1
            return None
        with self._timer.stage("lift.depth_read"):
            if roi is None and self._boxes is not None and cam in self._boxes:
                return r.read_regions(self.frame, self._boxes[cam].xyxy)
            return r.read(self.frame, roi)
