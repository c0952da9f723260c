"""Several pipelines of one scene in lock-step over a shared 2D front and shared depth decoding.

The ablation tracks one scene with many configurations that differ only after single-camera tracking. The
2D front of a step (:meth:`Pipeline.front`: detections and each camera's SCT) depends only on the
``perception``, ``sct`` and ``run`` sections and on ``lift.kernels`` (the classic descriptor's kernels):
:func:`front_key`. :func:`run_shared` runs pipelines whose keys are equal frame by frame: the front once
(on the first pipeline, whose sources all of them use), then :meth:`Pipeline.back` of every pipeline on the
same tracked boxes, each writing its own submission. The frame's depth is one
:class:`~mtmc3d.pipeline.depth.SharedFrameDepth` for all of them: the region reads under the tracked boxes
(the same for every pipeline of the group) are decoded once, before the pipelines' stages when one of them
aggregates late, and the track states' region-of-interest reads share one decode per storage chunk. Every
pipeline's output is the same as when it runs alone (the stages do not modify their inputs).

Cost per frame: one front + the sum of the pipelines' own stages + one depth decode, instead of N fronts
and N depth decodes. Memory: N pipelines' state at once (bounded, as each pipeline's is).

``seconds`` of a summary: the pipeline's own stages (wall time, including the depth it was the first to ask
for) plus the whole shared part (the front and the depth decoded before the stages), i.e. about what the
pipeline would take alone; the sum over a group's pipelines counts the shared part once per pipeline. Its
timings hold the shared part's stages too (``perception``, ``sct``, ``shared_depth``), ``cpu_seconds`` is
the whole pass's, and ``timings["shared"]`` says with how many pipelines and how long the shared part took.
``run.decode_ahead`` is not used here (the front reads in lock-step; the output does not depend on it).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from mtmc3d.config import PipelineConfig
from mtmc3d.core.progress import make_bar
from mtmc3d.core.timing import StageTimer
from mtmc3d.io.depth import RegionBuffer
from mtmc3d.io.scene import Scene
from mtmc3d.io.submission import SubmissionWriter
from mtmc3d.pipeline.depth import SharedFrameDepth
from mtmc3d.pipeline.loop import Pipeline, RunSummary, _blas_limit, clip_frames


def front_key(config: PipelineConfig) -> str:
    """What :meth:`Pipeline.front` and the depth readers depend on: pipelines with equal keys may share
    them. The sections themselves (frozen dataclasses), not a list of row names."""
    return repr((config.perception, config.sct, config.run, config.lift.kernels))


def group_by_front(configs: Sequence[PipelineConfig]) -> list[list[int]]:
    """Indices of ``configs`` grouped by :func:`front_key`, groups in order of their first member."""
    groups: dict[str, list[int]] = {}
    for k, cfg in enumerate(configs):
        groups.setdefault(front_key(cfg), []).append(k)
    return list(groups.values())


def track_scene_shared(configs: Sequence[PipelineConfig], scene_dir: str | Path, outs: Sequence[str | Path], *,
                       detections: str | Path | None = None, scene_id: int = 0, priors: Any = None,
                       frames: Iterable[int] | None = None, progress: bool | None = None) -> list[RunSummary]:
    """:func:`mtmc3d.pipeline.track_scene` for every config (submission ``outs[k]``), one shared pass per
    :func:`front_key` group; the summaries in the configs' order."""
    if len(configs) != len(outs):
        raise ValueError(f"track_scene_shared: {len(configs)} configs but {len(outs)} outputs")
    scene = Scene.open(scene_dir)
    if frames is not None and not isinstance(frames, range):
        frames = list(frames)  # every group's pass reads them (a generator would be used up by the first)
    summaries: list[RunSummary | None] = [None] * len(configs)
    for group in group_by_front(configs):
        pipes: list[Pipeline] = []
        try:
            for k in group:
                sources = pipes[0].sources if pipes else None  # the first pipeline's, which reads the front
                pipes.append(Pipeline(configs[k], scene, detections, scene_id=scene_id, priors=priors,
                                      sources=sources))
            got = run_shared(pipes, [outs[k] for k in group], frames, progress=progress)
        finally:
            for p in reversed(pipes):  # the sources' owner last
                p.close()
        for k, s in zip(group, got, strict=True):
            summaries[k] = s
    return [s for s in summaries if s is not None]


def run_shared(pipes: Sequence[Pipeline], outs: Sequence[str | Path | None], frames: Iterable[int] | None = None, *,
               progress: bool | None = None) -> list[RunSummary]:
    """Run ``pipes`` (equal :func:`front_key`, all on ``pipes[0]``'s sources) in lock-step over ``frames``
    (default: all), streaming each one's boxes to ``outs[k]`` (None: not written). See the module docstring."""
    if not pipes:
        return []
    keys = {front_key(p.config) for p in pipes}
    if len(keys) != 1 or any(p.sources is not pipes[0].sources for p in pipes):
        raise ValueError("run_shared: the pipelines must have equal front keys and share the first one's sources")
    lead = pipes[0]
    run = lead.config.run
    frame_list = clip_frames(frames, lead.frame_count())
    late = [p.config.lift.mode == "late" for p in pipes]
    front = StageTimer()  # the shared part's stages
    buffers: dict[str, RegionBuffer] = {}
    own = [0.0] * len(pipes)  # each pipeline's own stages, wall seconds
    writers: list[SubmissionWriter | None] = []
    pool = bar = None
    t0, c0 = time.perf_counter(), time.process_time()
    ok = False
    try:
        for p, o in zip(pipes, outs, strict=True):  # inside the try: a writer that fails to open drops the others
            writers.append(SubmissionWriter(o, p.scene_id) if o is not None else None)
        if run.depth_threads > 1 and any(late):
            pool = ThreadPoolExecutor(1, thread_name_prefix="mtmc3d-depth")
        bar = make_bar(total=len(frame_list), desc=f"track {lead.scene.root.name} x{len(pipes)}", enabled=progress)
        with _blas_limit(run.blas_threads):
            for k, f in enumerate(frame_list):
                res = lead.front(f, timer=front)
                tracked = res.tracked
                depth = SharedFrameDepth(f, lead._depth_reader, front, tracked if run.depth_regions else None,
                                         buffers=lambda cam: buffers.setdefault(cam, RegionBuffer()))
                if any(late):  # every camera with boxes: the depth positions' (the lift stage's are among them)
                    with front.stage("shared_depth"):
                        depth.preload(sorted(c for c, d in tracked.items() if len(d)), pool)
                n_out = 0
                for i, p in enumerate(pipes):
                    t1 = time.perf_counter()
                    out = p.back(f, tracked, depth.view(p.timer))
                    if writers[i] is not None:
                        writers[i].write(f, out.boxes)  # type: ignore[union-attr]
                    own[i] += time.perf_counter() - t1
                    n_out += len(out.boxes)
                bar.update(1)
                if k % 10 == 0:
                    el = time.perf_counter() - t0
                    bar.set_postfix(fps=f"{(k + 1) / max(el, 1e-9):.1f}", tracks=n_out)
        ok = True
    finally:
        if bar is not None:
            bar.close()
        if pool is not None:
            pool.shutdown()
        _close_all(writers, ok)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    src = getattr(lead.sources, "timer", None)  # video decoding and appearance: part of the front's perception
    if src is not None:
        for name, v in src.seconds.items():
            front.add("perception." + name, v, src.calls.get(name, 0))
        src.seconds.clear()
        src.calls.clear()
    shared_s = wall - sum(own)  # the front, the depth decoded before the stages, the loop itself
    out_summaries = []
    for p, w, o, s_own in zip(pipes, writers, outs, own, strict=True):
        p.timer.merge(front)
        s = p.summary(len(frame_list), w.rows if w is not None else 0, s_own + shared_s,
                      Path(o) if o is not None else None, cpu)
        s.timings["shared"] = {"pipelines": len(pipes), "shared_seconds": shared_s, "own_seconds": s_own,
                               "wall_seconds": wall}
        out_summaries.append(s)
    return out_summaries


def _close_all(writers: Sequence[SubmissionWriter | None], ok: bool) -> None:
    """Close every writer (``ok``: keep its file, else drop it), each even when closing an earlier one failed;
    the first failure is raised after all were closed."""
    err: BaseException | None = None
    for w in writers:
        if w is None:
            continue
        try:
            w.close(ok=ok)
        except BaseException as exc:  # re-raised below, once all are closed
            err = err or exc
    if err is not None:
        raise err
