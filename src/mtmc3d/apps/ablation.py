"""The paper's ablation (Table 2) as plain config variants of one pipeline.

Each row is a set of ``--set`` overrides on top of the user's configuration, so any row can be rerun with
``mtmc3d track --set ...``:

=========================  ================================================================
Baseline                   mtmc.temporal=hungarian, lift.mode=baseline (fixed class-size boxes)
+ MOT ID Consistency       mtmc.temporal=consistency+split, lift.mode=baseline
+ Late 3D Aggregation      mtmc.temporal=consistency+split, lift.mode=late, lift.yaw_refine=false
+ Yaw Refinement           mtmc.temporal=consistency+split, lift.mode=late, lift.yaw_refine=true
=========================  ================================================================

each on top of the ``paper`` preset (:data:`mtmc3d.config.PRESETS`); :data:`BEYOND_ROWS` then switch on the
default system's components one by one, and :data:`REFINE_ROWS` the offline pass's steps (``mtmc3d refine``) on
the default's output: an offline row tracks once (with evidence) and refines; its ``seconds`` are the
refinement's. Online rows that agree on the 2D front (detections and single-camera tracking) are tracked in
shared passes (:mod:`mtmc3d.pipeline.shared`): the front and the depth decoding once per frame for all of
them, the rest per row, each row's submission the same bytes as tracking it alone.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mtmc3d.config import PRESETS, PipelineConfig
from mtmc3d.eval.scoring import processed_window, score_submission


@dataclass(frozen=True)
class AblationRow:
    name: str
    overrides: dict[str, Any]
    offline: bool = False  # the row refines the online run (``mtmc3d refine`` with its refine.* overrides)

    @property
    def slug(self) -> str:
        return "".join(c if c.isalnum() else "_" for c in self.name.lower()).strip("_").replace("__", "_")


def _paper(**row: Any) -> dict[str, Any]:
    """A row of the paper's ablation: the ``paper`` preset plus the row's switches."""
    return {**PRESETS["paper"], **{k.replace("__", "."): v for k, v in row.items()}}


TABLE2_ROWS: tuple[AblationRow, ...] = (
    AblationRow("Baseline", _paper(mtmc__temporal="hungarian", lift__mode="baseline")),
    AblationRow("+ MOT ID Consistency", _paper(mtmc__temporal="consistency+split", lift__mode="baseline")),
    AblationRow("+ Late 3D Aggregation", _paper(mtmc__temporal="consistency+split", lift__mode="late",
                                                lift__yaw_refine=False)),
    AblationRow("+ Yaw Refinement", _paper(mtmc__temporal="consistency+split", lift__mode="late",
                                           lift__yaw_refine=True)),
)


def _beyond(*steps: tuple[str, tuple[str, ...]]) -> tuple[AblationRow, ...]:
    """Cumulative rows beyond the paper: each ``(name, keys)`` step takes the default's values of its ``keys``
    (the components beyond the paper) on top of the paper's full system and of the steps before it."""
    full = dict(TABLE2_ROWS[-1].overrides)
    rows = []
    for name, keys in steps:
        for k in keys:
            full.pop(k)
        rows.append(AblationRow(name, dict(full)))
    return tuple(rows)


#: Beyond the paper, cumulative: each row switches one more of the default's components on, the last row
#: is the default system (docs/benchmarks.md measures each).
BEYOND_ROWS: tuple[AblationRow, ...] = _beyond(
    ("+ surface centre, rigid sizes", ("lift.xy_centre", "lift.rigid_size_cv")),
    ("+ footprint yaw when still", ("lift.static_yaw",)),
    ("+ 2D-box yaw, held yaw", ("lift.silhouette_max_error", "lift.still_yaw_hold")),
    ("+ depth positions", ("mtmc.position", "mtmc.same_place_distance")),
    ("+ line-fit heading", ("lift.yaw_window",)),
    ("+ same-class fusion", ("lift.fusion_classes",)),
    ("+ border-cut views", ("lift.observe_truncated",)),
    ("+ box-edge position check", ("lift.observe_box_edges",)),
    ("+ height-scaled sizes", ("lift.size_from_height",)),
    ("+ cluster near the track", ("lift.cluster_anchor",)),
    ("+ far clusters not used", ("lift.far_cluster_fallback",)),
    ("+ track state", ("state.enabled",)),
    ("+ unfitted boxes from the filter", ("state.unfitted_noise",)),
    ("+ far face of bottom-cut low objects", ("lift.fit_bottom_cut",)),
    ("+ border-cut views in the box fit", ("lift.fit_truncated",)),
    ("+ surface depth learned on the scene", ("lift.surface_depth",)),
    ("+ output speed bound", ("state.speed_cap",)),
    ("+ still walkers' yaw from their spread", ("lift.principal_yaw_ratio",)),
    ("+ heading refitted between samples", ("lift.yaw_refit",)),
    ("+ moving vehicles' yaw from their footprint", ("lift.moving_footprint_tol",)),
    ("+ moving low vehicles' yaw from their spread", ("lift.moving_axis_lag",)),
    ("+ left-out views rejoin their track", ("mtmc.rejoin_frames",)),
    ("+ heading from the fitted centres too", ("lift.yaw_second",)),
    ("+ lost tracks re-matched within their class", ("mtmc.lost_same_class",)),
    ("+ measured heights where footprints do not scale", ("lift.height_measured",)),
    ("+ depth masks from the dominant near peak", ("lift.mode_fraction",)),
    ("+ merged views stay with their track", ("mtmc.keys_stay",)),
    ("+ lost tracks' radius at their class's top speed", ("mtmc.lost_radius_top_speed",)),
    ("+ ReID views at the same place cluster", ("mtmc.same_place_appearance",)),
    ("+ no coasting of tracks whose views another holds", ("state.coast_absorbed",)),
    ("+ hidden bottoms placed from the top edge", ("lift.observe_edge_fallback",)),
    ("+ one camera's two detections never fused", ("lift.fusion_apart",)),
    ("+ lost tracks re-matched at their place (classic descriptor)", ("mtmc.lost_same_place",)),
    ("+ 2D-box yaw scored at the box fitted at each yaw", ("lift.silhouette_refit",)),
    ("+ 2D-box yaw held unless clearly beaten", ("lift.silhouette_hysteresis",)),
    ("+ rare legged classes' surface depth pooled (default)", ("lift.surface_depth_pooled",)),
)

_REFINE_STEPS = ("merge", "split", "relink", "smooth", "smooth_yaw", "size", "fill", "head", "hold_unseen",
                 "view_bias", "turns", "turn_held_tail", "yaw_lag", "unseen_moves")


def _offline(*steps: str) -> dict[str, Any]:
    """The default online system refined offline with ``steps`` of :data:`_REFINE_STEPS` on, the others off."""
    return {f"refine.{k}": k in steps for k in _REFINE_STEPS}


def _cumulative(*names: tuple[str, tuple[str, ...]]) -> tuple[AblationRow, ...]:
    rows, on = [], []
    for name, steps in names:
        on += steps
        rows.append(AblationRow(name, _offline(*on), offline=True))
    return tuple(rows)


#: The offline pass (:mod:`mtmc3d.refine`) after the online default, cumulative: each row refines the default
#: system's output with one more step; the last row is ``track --offline``'s default.
REFINE_ROWS: tuple[AblationRow, ...] = _cumulative(
    ("+ offline: alternating ids merged", ("merge",)),
    ("+ relinked across gaps", ("relink",)),
    ("+ smoothed centre and yaw", ("smooth", "smooth_yaw")),
    ("+ one size per track", ("size",)),
    ("+ short gaps filled", ("fill",)),
    ("+ confirmation delay", ("head",)),
    ("+ unseen still held", ("hold_unseen",)),
    ("+ one-camera view bias (offline)", ("view_bias",)),
    ("+ turns in place at stops", ("turns",)),
    ("+ stops told then held turned on", ("turn_held_tail",)),
    ("+ the motion heading's lag taken out", ("yaw_lag",)),
    ("+ moves into / out of the views carried on unseen", ("unseen_moves",)),
)

#: Offline steps that are not in the default, each on top of the offline default (``mtmc3d.refine`` docs).
REFINE_OPTIONAL_ROWS: tuple[AblationRow, ...] = (
    AblationRow("offline + tracks split at jumps", {**_offline(*(s for s in _REFINE_STEPS if s != "split")),
                                                    "refine.split": True}, offline=True),
)

METRICS = ("HOTA", "DetA", "AssA", "LocA")


def _track_rows(cfgs: list[PipelineConfig], scene_dir: str | Path, subs: list[Path], kwargs: dict[str, Any],
                scoring: dict[str, Any]) -> list[tuple[Any, dict[str, float]]]:
    """Online rows sharing their front, in one pass, each then scored (``scoring``: ``gt``, ``scene_id``,
    ``metric``, ``frames``): ``(summary, metrics 0-100)`` per row. A top-level function: it runs in a worker
    process with ``workers`` > 1, where the scoring runs in parallel too."""
    from mtmc3d.pipeline.shared import track_scene_shared

    out = []
    for sub, summary in zip(subs, track_scene_shared(cfgs, scene_dir, subs, **kwargs), strict=True):
        out.append((summary, _score(sub, summary, **scoring)))
    return out


def _score(sub: Path, summary: Any, *, gt: Path, scene_id: int, metric: str, frames: Any) -> dict[str, float]:
    res = score_submission(gt, sub, scene_id=scene_id, metric=metric, frames=processed_window(frames, summary.frames))
    return {m: 100.0 * float(res.final[m]) for m in METRICS}


def _shares(configs: list[PipelineConfig], workers: int) -> list[list[int]]:
    """Indices of ``configs`` in shared passes: each :func:`~mtmc3d.pipeline.shared.front_key` group split
    over ``workers`` passes (every ``workers``-th row of the group: the rows' costs vary along the table), so
    that every worker runs one pass of each group."""
    from mtmc3d.pipeline.shared import group_by_front

    out = []
    for group in group_by_front(configs):
        out += [part for part in (group[i::max(workers, 1)] for i in range(max(workers, 1))) if part]
    return out


def run_ablation(config: PipelineConfig, scene_dir: str | Path, out_dir: str | Path, *,
                 detections: str | Path | None = None, scene_id: int = 0, priors: Any = None,
                 frames: Any = None, rows: tuple[AblationRow, ...] = TABLE2_ROWS, metric: str = "iou",
                 progress: bool | None = None, workers: int = 1,
                 on_row: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Track the scene once per row and score each submission against the scene's ground truth.

    Online rows whose configurations agree on what the 2D front depends on (detections and single-camera
    tracking: :func:`mtmc3d.pipeline.shared.front_key`) run together in one shared pass
    (:mod:`mtmc3d.pipeline.shared`: the front and the depth decoding once per frame, the rest per row); each
    row's submission is the same bytes as tracking it alone. With ``workers`` > 1 each group's rows are split
    over that many processes, one shared pass each, which then scores its rows there (progress bars are off
    then; with one worker there is one bar per pass); rows are reported (``on_row``) in order, offline rows
    tracked, refined and scored after their online run in this process.

    Returns one dict per row: ``name``, the metrics (0-100), ``submission`` (path), ``overrides``, ``seconds``
    (an online row's own stages plus its pass's shared front and depth decoding, about what it takes alone;
    an offline row's refinement) and ``timings``.
    """
    from concurrent.futures import Future, ProcessPoolExecutor
    from multiprocessing import get_context

    from mtmc3d.pipeline import track_scene

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gt = Path(scene_dir) / "ground_truth.json"
    results = []
    online: dict[str, tuple[Path, Path, Any]] = {}  # offline rows: one online run per online configuration
    kwargs = {"detections": detections, "scene_id": scene_id, "priors": priors, "frames": frames,
              "progress": progress if workers <= 1 else False}
    live = [k for k, row in enumerate(rows) if not row.offline]
    cfgs = {k: config.with_overrides(rows[k].overrides) for k in live}
    passes = [[live[i] for i in part] for part in _shares([cfgs[k] for k in live], workers)]
    pass_of = {k: (p, i) for p, part in enumerate(passes) for i, k in enumerate(part)}
    done: dict[int, list[Any]] = {}  # pass -> its rows' (summary, metrics)

    scoring = {"gt": gt, "scene_id": scene_id, "metric": metric, "frames": frames}

    def pass_args(p: int) -> tuple[Any, ...]:
        return ([cfgs[k] for k in passes[p]], scene_dir, [out / f"{rows[k].slug}.txt" for k in passes[p]], kwargs,
                scoring)

    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) if workers > 1 else None
    try:
        pending: dict[int, Future[Any]] = {}
        if pool is not None:
            for p in range(len(passes)):
                pending[p] = pool.submit(_track_rows, *pass_args(p))
        for k, row in enumerate(rows):
            cfg = config.with_overrides(row.overrides)
            sub = out / f"{row.slug}.txt"
            if row.offline:
                from mtmc3d.refine.refiner import online_config, refine_from_pipeline_config

                key = repr(dataclasses.replace(cfg, refine=config.refine))
                if key not in online:
                    base = out / f"{row.slug}.online.txt"
                    ev = base.with_name(base.name + ".evidence")
                    s0 = track_scene(online_config(cfg), scene_dir, base, extra_outputs={"evidence": ev}, **kwargs)
                    online[key] = (base, ev, s0)
                base, ev, summary = online[key]
                rs = refine_from_pipeline_config(base, sub, scene_dir, cfg, evidence=ev, priors=priors)
                summary = dataclasses.replace(summary, seconds=rs.seconds)
                metrics = _score(sub, summary, **scoring)
            else:
                p, i = pass_of[k]
                if p not in done:
                    done[p] = pending.pop(p).result() if p in pending else _track_rows(*pass_args(p))
                summary, metrics = done[p][i]
            entry: dict[str, Any] = {"name": row.name}
            entry.update(metrics)
            entry.update({"submission": str(sub), "overrides": dict(row.overrides), "seconds": summary.seconds,
                          "timings": summary.timings})
            results.append(entry)
            if on_row is not None:
                on_row(entry)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    return results


def format_table(rows: list[dict[str, Any]]) -> str:
    width = max([30, *(len(r["name"]) for r in rows)])  # the names in one column, however long
    lines = [f"{'Method':<{width}} " + " ".join(f"{m:>7}" for m in METRICS)]
    for r in rows:
        lines.append(f"{r['name']:<{width}} " + " ".join(f"{r[m]:>7.2f}" for m in METRICS))
    return "\n".join(lines)
