"""Many-scene execution: one online pipeline per scene, on a process pool or a dask.distributed cluster.

The cross-camera association is sequential in time, so a **scene is the unit of work**. Each scene's
submission is written atomically to ``OUT_DIR/scenes/<name>.txt`` followed by a small JSON status file
``OUT_DIR/scenes/<name>.json`` (state, config hash, input fingerprint, output size + sha256, timings, or the
error). A re-run skips a scene whose status says ``done`` with the same config hash and input fingerprint and
whose output still has the recorded size and digest, so an interrupted batch resumes where it stopped. A
scene that fails is reported with its error (type, message, traceback tail); the other scenes still finish.
The per-scene files are then concatenated into ``OUT_DIR/track1.txt`` in (scene id, name) order — the bytes
do not depend on the executor or the completion order — and scored with :mod:`mtmc3d.eval.aic25` when the
scenes have ground truth.

Executors (:mod:`mtmc3d.batch.executors`): ``local`` = a ``spawn`` process pool, ``dask`` = dask.distributed on a
``LocalCluster`` or an existing scheduler. With a remote scheduler every worker must see the same paths
(shared file system) and have mtmc3d installed. One batch at a time per ``OUT_DIR``.

Cost: the parent only stats input files, hashes outputs (sha256, O(bytes)) and concatenates them; all tracking
runs in the workers, each limited to ``blas_threads`` BLAS/OpenMP threads so that N workers use N cores.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mtmc3d.batch.tasks import (
    OnResult,
    SceneFn,
    SceneResult,
    SceneTask,
    config_files,
    config_hash,
    inputs_hash,
    is_complete,
)
from mtmc3d.config import PipelineConfig
from mtmc3d.core.errors import ConfigError, Mtmc3dError
from mtmc3d.io.atomic import atomic_write

EXECUTORS = ("local", "dask")


@dataclass(frozen=True)
class BatchResult:
    scenes: list[SceneResult]  # in merge order: (scene id, name)
    submission: Path | None  # OUT_DIR/track1.txt (scenes that finished), None when none did
    evaluation: Any = None  # the mtmc3d.eval.aic25 result when ground truth exists
    seconds: float = 0.0
    evaluation_error: str | None = None  # why scoring failed (bad GT file, ...); the outputs are still written

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.scenes)

    @property
    def failed(self) -> list[SceneResult]:
        return [s for s in self.scenes if s.state == "failed"]


def expand_scenes(paths: Iterable[str | Path]) -> list[Path]:
    """Scene folders from arguments: a folder with calibration.json, or a folder of such folders."""
    out: list[Path] = []
    for a in paths:
        p = Path(a)
        if p.is_dir() and not (p / "calibration.json").is_file():
            kids = sorted(c for c in p.iterdir() if (c / "calibration.json").is_file())
            if kids:
                out.extend(kids)
                continue
        out.append(p)
    return out


def plan_tasks(scene_dirs: Sequence[str | Path], detections_root: str | Path | None, out_dir: str | Path,
               config: PipelineConfig, priors: Any = None, frames: tuple[int, int] | None = None,
               blas_threads: int = 1) -> list[SceneTask]:
    """One task per scene, in merge order (scene id, name); duplicate names or scene ids are an error."""
    from mtmc3d.io.sceneid import scene_id_of

    scenes_dir = Path(out_dir).resolve() / "scenes"
    files = config_files(config)  # read once for all scenes
    tasks: list[SceneTask] = []
    for sd in scene_dirs:
        root = Path(sd).resolve()
        name = root.name
        det = (Path(detections_root).resolve() / name) if detections_root is not None else None
        sid = scene_id_of(root, None)
        tasks.append(SceneTask(
            name=name, scene_dir=str(root), detections=str(det) if det is not None else None, scene_id=sid,
            output=str(scenes_dir / f"{name}.txt"), status=str(scenes_dir / f"{name}.json"), config=config,
            priors=priors, frames=frames, config_hash=config_hash(config, priors, frames, sid, files),
            inputs_hash=inputs_hash(root, det), blas_threads=blas_threads))
    for attr in ("name", "scene_id"):
        seen: dict[Any, str] = {}
        for t in tasks:
            v = getattr(t, attr)
            if v in seen:
                raise ConfigError(f"batch: scenes {seen[v]} and {t.scene_dir} have the same {attr.replace('_', ' ')} "
                                  f"{v!r}; every scene of a submission needs its own")
            seen[v] = t.scene_dir
    return sorted(tasks, key=lambda t: (t.scene_id, t.name))
# ---------------------------------------------------------------------------------------------- the batch
def run_batch(scene_dirs: Sequence[str | Path], detections_root: str | Path | None, out_dir: str | Path, *,
              executor: str = "local", address: str | None = None, workers: int | None = None,
              config: PipelineConfig | None = None, priors: Any = None,
              overrides: Mapping[str, Any] | Iterable[str] = (), frames: tuple[int, int] | range | None = None,
              force: bool = False, evaluate: bool = True, blas_threads: int = 1, timeout: float | None = None,
              on_result: OnResult | None = None, on_plan: Callable[[list[SceneTask], list[SceneTask]], None] | None
              = None, scene_fn: SceneFn | None = None) -> BatchResult:
    """Track many scenes into one AIC25 submission ``OUT_DIR/track1.txt`` (see the module docstring).

    Args:
        scene_dirs: scene folders (AIC25 layout); the scene id is the number ending the folder name.
        detections_root: ``DIR/<scene name>/<cam>.txt`` per scene, or None for ``SCENE/detections``.
        executor: ``"local"`` (process pool) or ``"dask"`` (LocalCluster, or the scheduler at ``address``).
        workers: processes (default: CPU count, at most the number of scenes to run).
        force: recompute every scene even when its output is current.
        timeout: seconds to wait for all scenes (None = no limit); scenes unfinished by then fail with a
            timeout error (their workers are stopped) and the finished ones are still merged.
        on_result: called in the parent with each scene's result as it arrives (skipped ones first).
        on_plan: called with ``(all tasks, tasks to run)`` before anything runs.
        scene_fn: per-scene function (a picklable top-level callable ``task -> {"frames", "rows", "timings"}``
            that writes ``task.output``); default :func:`track_task`.
    """
    if executor not in EXECUTORS:
        raise ConfigError(f"batch: unknown executor {executor!r} (expected one of {', '.join(EXECUTORS)})")
    if workers is not None and workers < 1:
        raise ConfigError(f"batch: --workers {workers}: expected at least 1")
    if not scene_dirs:
        raise ConfigError("batch: no scenes given")
    t0 = time.perf_counter()
    cfg = (config or PipelineConfig()).with_overrides(overrides)
    fr = (frames.start, frames.stop) if isinstance(frames, range) else frames
    out = Path(out_dir)
    try:
        (out / "scenes").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"batch -o {out}: cannot create the output folder ({exc.strerror})") from None
    with output_lock(out):
        return _run_locked(tasks=plan_tasks(scene_dirs, detections_root, out, cfg, priors, fr, blas_threads),
                           out=out, executor=executor, address=address, workers=workers, force=force,
                           evaluate=evaluate, timeout=timeout, on_result=on_result, on_plan=on_plan,
                           scene_fn=scene_fn, t0=t0)
LOCK_NAME = ".mtmc3d-batch.lock"


@contextlib.contextmanager
def output_lock(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``OUT_DIR/.mtmc3d-batch.lock`` (``flock``, non-blocking): a second batch into
    the same folder fails at once with a clear message instead of deleting or merging the first one's files.
    The lock goes with the process (also on SIGKILL); the empty lock file stays."""
    import fcntl

    path = out / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise ConfigError(f"batch -o {out}: cannot create the lock file {path} ({exc.strerror})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError(f"batch -o {out}: another batch is writing into this folder (it holds {path}); "
                              "wait for it or use another output folder") from None
        yield
    finally:
        os.close(fd)  # releases the lock


def _run_locked(*, tasks: list[SceneTask], out: Path, executor: str, address: str | None, workers: int | None,
                force: bool, evaluate: bool, timeout: float | None, on_result: OnResult | None,
                on_plan: Callable[[list[SceneTask], list[SceneTask]], None] | None, scene_fn: SceneFn | None,
                t0: float) -> BatchResult:
    report = on_result or (lambda r: None)
    results: dict[str, SceneResult] = {}
    todo: list[SceneTask] = []
    for t in tasks:
        done = None if force else is_complete(t)
        if done is None:
            todo.append(t)
        else:
            results[t.name] = done
    if on_plan is not None:
        on_plan(tasks, todo)
    for t in tasks:
        if t.name in results:
            report(results[t.name])
    if todo:
        from mtmc3d.batch.executors import run_dask, run_local

        n = max(1, min(workers or os.cpu_count() or 1, len(todo)))
        if executor == "local":
            ran = run_local(todo, n, scene_fn, report, timeout)
        else:
            ran = run_dask(todo, n, address, scene_fn, report, timeout)
        results.update({r.name: r for r in ran})
    ordered = [results[t.name] for t in tasks]
    sub = merge_outputs([r for r in ordered if r.ok], out / "track1.txt")
    if sub is None:
        (out / "track1.txt").unlink(missing_ok=True)  # never leave a stale submission of an earlier run
    (out / "eval.json").unlink(missing_ok=True)
    evaluation, eval_error = None, None
    if evaluate and sub is not None:
        try:
            evaluation = evaluate_batch(tasks, ordered, sub, out / "eval.json")
        except Mtmc3dError as exc:  # a malformed ground truth must not hide the tracking results
            eval_error = str(exc)
    return BatchResult(scenes=ordered, submission=sub, evaluation=evaluation, seconds=time.perf_counter() - t0,
                       evaluation_error=eval_error)


def merge_outputs(results: Sequence[SceneResult], path: Path) -> Path | None:
    """Concatenate the per-scene submissions (given in merge order) into ``path``, atomically and streaming."""
    if not results:
        return None
    import shutil

    with atomic_write(path, "wb") as dst:
        for r in results:
            with open(r.output, "rb") as src:
                shutil.copyfileobj(src, dst, 1 << 20)
    return path


def evaluate_batch(tasks: Sequence[SceneTask], results: Sequence[SceneResult], submission: Path,
                   json_out: Path | None = None) -> Any:
    """Official AIC25 score (:func:`mtmc3d.eval.aic25.evaluate_aic25`) of the finished scenes that have
    ``ground_truth.json``; None when none has. The scores are also written to ``json_out`` when given.
    Scenes run with ``frames`` are scored on the frames each processed only (ground truth outside is left out).
    """
    import numpy as np

    from mtmc3d.eval.aic25 import evaluate_aic25, load_ground_truth_table
    from mtmc3d.eval.scoring import processed_window
    from mtmc3d.io.submission import BoxTable, read_submission

    by_name = {t.name: t for t in tasks}
    gts = {r.scene_id: Path(by_name[r.name].scene_dir) / "ground_truth.json" for r in results if r.ok}
    gts = {sid: p for sid, p in gts.items() if p.is_file()}
    if not gts:
        return None
    windows = {r.scene_id: processed_window(range(*by_name[r.name].frames), r.frames)
               for r in results if r.ok and by_name[r.name].frames is not None}
    gt = BoxTable.concat([_in_window(load_ground_truth_table(p, sid), windows.get(sid))
                          for sid, p in sorted(gts.items())])
    pred = read_submission(submission)
    pred = pred[np.isin(pred.scene_id, np.array(sorted(gts), dtype=np.int64))]
    for sid, window in windows.items():  # a --frames run is scored on the frames it processed, per scene
        outside = (pred.scene_id == sid) & ((pred.frame < window.start) | (pred.frame >= window.stop))
        pred = pred[~outside]
    res = evaluate_aic25(gt, pred)
    if json_out is not None:
        res.write_json(json_out)
    return res


def _in_window(table: Any, window: range | None) -> Any:
    """The rows of ``table`` whose frame is in ``window`` (all when None)."""
    if window is None:
        return table
    return table[(table.frame >= window.start) & (table.frame < window.stop)]
