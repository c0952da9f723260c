"""Per-stage wall-clock timings and event counters, collected always (cheap: two perf_counter calls a stage).

Also the per-frame time budget of a run (:func:`budget`, printed by ``mtmc3d track --profile``) and the
estimated cost of a whole test run from it (:func:`estimate_run`: 23 AIC25 scenes on one machine or N).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any


@dataclass
class StageTimer:
    """Accumulates seconds and calls per named stage, plus free-form counters (warnings, fallbacks, ...).

    A name with a dot (``lift.dbscan``) is a sub-stage: its time is part of its parent's (``lift``) and is
    not added again to :attr:`total`. ``clock`` is wall time by default (benchmarks pass
    ``time.process_time``).
    """

    seconds: dict[str, float] = field(default_factory=dict)
    calls: dict[str, int] = field(default_factory=dict)
    counters: Counter[str] = field(default_factory=Counter)
    clock: Callable[[], float] = field(default=time.perf_counter, repr=False, compare=False)
    _open: list[str] = field(default_factory=list, repr=False, compare=False)  # stages being timed, innermost last

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = self.clock()
        self._open.append(name)
        try:
            yield
        finally:
            self._open.pop()
            self.add(name, self.clock() - t0)

    def child(self, name: str) -> str:
        """``name`` as a sub-stage of the innermost stage being timed (``observe.depth_read`` inside
        ``observe``), or ``name`` itself outside every stage: for work done from several stages, so that a
        sub-stage's time is always part of its parent's."""
        return f"{self._open[-1]}.{name}" if self._open else name

    def add(self, name: str, seconds: float, calls: int = 1) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds
        self.calls[name] = self.calls.get(name, 0) + calls

    def merge(self, other: StageTimer) -> None:
        for k, v in other.seconds.items():
            self.add(k, v, other.calls.get(k, 0))
        self.counters.update(other.counters)

    @property
    def total(self) -> float:
        return sum(v for k, v in self.seconds.items() if "." not in k)

    def table(self, frames: int) -> str:
        """A text table: stage, total seconds, ms per frame, share of the total."""
        total = max(self.total, 1e-12)
        rows = [f"{'stage':<22} {'seconds':>9} {'ms/frame':>9} {'share':>7}"]
        top = sorted((k for k in self.seconds if "." not in k), key=lambda k: -self.seconds[k])
        subs = [k for k in self.seconds if "." in k]
        for name in top + sorted(k for k in subs if k.split(".")[0] not in top):
            for k in [name, *sorted((k for k in subs if k.split(".")[0] == name), key=lambda k: -self.seconds[k])]:
                s = self.seconds[k]
                label = k if k == name else "  " + k
                rows.append(f"{label:<22} {s:>9.2f} {1000 * s / max(frames, 1):>9.2f} {100 * s / total:>6.1f}%")
        rows.append(f"{'total':<22} {self.total:>9.2f} {1000 * self.total / max(frames, 1):>9.2f}")
        if self.counters:
            rows.append("counters: " + ", ".join(f"{k}={v}" for k, v in sorted(self.counters.items())))
        return "\n".join(rows)

    def as_dict(self, frames: int) -> dict[str, object]:
        return {"frames": frames, "seconds": dict(self.seconds), "calls": dict(self.calls),
                "ms_per_frame": {k: 1000 * v / max(frames, 1) for k, v in self.seconds.items()},
                "counters": dict(self.counters)}


# ---------------------------------------------------------------------------------------------- budgets
#: (label, stage keys) of the per-frame time budget, by the work they measure; keys of the worker thread
#: (``run.decode_ahead``) start with ``ahead.``. The first matching key of each list is counted; ``*.x`` sums
#: the sub-stages ``x`` of every stage. A stage is counted without its depth decoding (``<stage>.depth_read``).
BUDGET: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("perception (detections + below)", ("perception", "ahead.perception")),
    ("  of which decode video", ("perception.video", "ahead.video")),
    ("  of which appearance descriptor", ("perception.appearance", "ahead.appearance")),
    ("decode depth", ("*.depth_read",)),
    ("decode depth ahead", ("ahead.depth",)),
    ("single-camera tracking", ("sct",)),
    ("depth positions (observe, without depth)", ("observe",)),
    ("multi-camera association", ("mtmc",)),
    ("3D boxes (lift, without depth)", ("lift",)),
    ("track state", ("state",)),
    ("waiting for the worker", ("wait_ahead",)),
)


def budget(timings: dict[str, Any]) -> list[tuple[str, str, float]]:
    """``(label, thread, ms per frame)`` of a run's ``timings`` (``RunSummary.timings``): where each frame's
    time went, the worker's items marked ``worker`` (they overlap the main thread's)."""
    main = timings.get("ms_per_frame", {})
    worker = timings.get("worker", {}).get("ms_per_frame", {})
    rows = []
    for label, keys in BUDGET:
        for k in keys:
            src, thread = (worker, "worker") if k.startswith("ahead") else (main, "main")
            if k.startswith("*."):
                parts = [v for name, v in src.items() if name.endswith(k[1:]) and name.count(".") == 1]
                if parts:
                    rows.append((label, thread, sum(parts)))
                    break
            elif k in src:
                rows.append((label, thread, src[k] - src.get(f"{k}.depth_read", 0.0)))
                break
    return rows


@dataclass(frozen=True)
class RunCost:
    """Estimated wall time of a test run, from one measured scene (see :func:`estimate_run`)."""

    machines: int
    hours: float
    scenes_per_machine: int
    note: str


def estimate_run(wall_ms: float, cpu_ms: float, cameras: int, *, scenes: int = 23, scene_cameras: int = 12,
                 frames: int = 9000, cores: int = 2, machines: tuple[int, ...] = (1, 2, 4, 8, 12, 23)
                 ) -> list[RunCost]:
    """The cost of tracking ``scenes`` scenes of ``scene_cameras`` cameras x ``frames`` frames (the AIC25 test
    set: 23 scenes, up to 12 cameras, 9000 frames) from one measured run: ``wall_ms`` and ``cpu_ms`` (all
    threads) per frame with ``cameras`` cameras.

    Model: the cost per frame is linear in the cameras (measured: docs/benchmarks/scale.md, cost curves), so a
    scene takes ``frames * ms * scene_cameras / cameras``. A scene is the unit of work (``mtmc3d batch``, local
    or dask, one process per core). A machine with at least ``cores`` scenes runs them in waves of ``cores``
    processes of one core each (a scene then costs its CPU time); a machine with fewer scenes runs each alone
    at the measured wall speed (its threads use the idle cores), or at its CPU time when that is less (a
    measurement on a loaded machine). Cluster start-up and file transfer are not
    counted (a shared file system; dask adds ~2 s per batch here).
    """
    scale = frames * scene_cameras / max(cameras, 1) / 1000.0  # ms per frame -> seconds per scene
    wall_scene, cpu_scene = wall_ms * scale, cpu_ms * scale
    out = []
    for n in machines:
        per = -(-scenes // n)
        if per >= cores:
            secs = -(-per // cores) * cpu_scene
            note = f"{-(-per // cores)} waves of {cores} processes"
        else:  # the measured wall time, unless a loaded machine made it longer than the CPU time
            secs = min(wall_scene, cpu_scene) if per else 0.0
            note = "one scene per machine, alone" if per else "nothing to do"
        out.append(RunCost(machines=n, hours=secs / 3600, scenes_per_machine=per, note=note))
    return out
