"""How long objects keep moving while no camera sees them, learned from a training scene's ground truth.

Where a ground-truth convention keeps objects that no camera sees (AIC25: every object in the room on every
frame), an object often comes into the cameras' views already moving, or moves on after leaving them, and the
ground truth has its boxes there. The offline pass carries a track that starts or ends moving on along its
line for as long as such moves last (``refine.unseen_moves``, :mod:`mtmc3d.refine.refiner`); this module
measures that length on a training scene.

Per object, frame by frame: the run of consecutive moving frames (a step above ``min_speed``) directly before
the first frame on which a camera sees it (an *entry*, counted when the object was in the ground truth unseen
before), and the run directly after the last frame on which a camera sees it (an *exit*, counted when the
object stays unseen to its last ground-truth frame). Runs of zero (the object was still when it came into or
left the views) are not counted; the estimate is the median of the others, in seconds, entries and exits
together (a move's length does not depend on where the views end). Objects of all classes together: a
training scene has a handful of such moves.

Cost: O(rows) over the ground truth, O(objects) memory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass
class _Object:
    frame: int
    x: float
    y: float
    seen: bool = False        # seen on some frame so far
    run: int = 0              # consecutive moving frames: before the first sighting, or since the last one
    open: bool = True         # after a sighting: still in the run of moves directly after it
    unseen_start: bool = False  # in the ground truth unseen before its first sighting


class UnseenMoves:
    """Accumulates entry and exit move runs over ground-truth frames (module docstring)."""

    def __init__(self, *, min_speed: float = 0.1, fps: float = 30.0):
        self.min_speed = float(min_speed)
        self.fps = float(fps)
        self._objects: dict[int, _Object] = {}
        self._runs: list[int] = []

    def add(self, frame: int, object_id: npt.NDArray[np.int64], xy: npt.NDArray[np.float64],
            seen: npt.NDArray[np.bool_]) -> None:
        """One ground-truth frame: the objects' ids, floor positions (n, 2) and whether a camera sees each."""
        for oid, (x, y), s in zip(object_id.tolist(), np.asarray(xy, dtype=np.float64).tolist(),
                                  np.asarray(seen, dtype=bool).tolist(), strict=True):
            o = self._objects.get(oid)
            if o is None:
                self._objects[oid] = _Object(frame, x, y, seen=s, unseen_start=not s, open=s)
                continue
            step = np.hypot(x - o.x, y - o.y) / max(frame - o.frame, 1) * self.fps
            moving = frame - o.frame == 1 and step > self.min_speed
            o.frame, o.x, o.y = frame, x, y
            if s:
                if not o.seen and o.unseen_start and o.run > 0:
                    self._runs.append(o.run)  # an entry
                o.seen, o.run, o.open = True, 0, True
            elif not o.seen:
                o.run = o.run + 1 if moving else 0
            elif o.open:
                if moving:
                    o.run += 1
                else:
                    o.open = False

    def seconds(self) -> float:
        """Median length (s) of the entry and exit moves seen so far (the exits of objects unseen since their
        last sighting counted now); NaN without any."""
        runs = self._runs + [o.run for o in self._objects.values() if o.seen and o.run > 0]
        return float(np.median(runs)) / self.fps if runs else float("nan")
