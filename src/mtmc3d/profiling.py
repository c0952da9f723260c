"""Per-stage wall-clock timings and event counters, collected always (cheap: two perf_counter calls a stage)."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field


@dataclass
class StageTimer:
    """Accumulates seconds and calls per named stage, plus free-form counters (warnings, fallbacks, ...).

    A name with a dot (``lift.dbscan``) is a sub-stage: its time is part of its parent's (``lift``) and is
    not added again to :attr:`total`.
    """

    seconds: dict[str, float] = field(default_factory=dict)
    calls: dict[str, int] = field(default_factory=dict)
    counters: Counter[str] = field(default_factory=Counter)
    _open: list[str] = field(default_factory=list, repr=False, compare=False)  # stages being timed, innermost last

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        self._open.append(name)
        try:
            yield
        finally:
            self._open.pop()
            self.add(name, time.perf_counter() - t0)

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
