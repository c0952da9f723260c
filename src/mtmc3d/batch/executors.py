"""Where the scenes of a batch run: a local ``spawn`` process pool or a dask.distributed cluster.

Both take the tasks to run and report each :class:`~mtmc3d.batch.runner.SceneResult` through ``on_result`` as it
arrives; a scene's error never stops the others.

- :func:`run_local`: :class:`concurrent.futures.ProcessPoolExecutor` (``spawn``). A worker that dies (killed
  for memory, a crash in native code) breaks the pool; the unfinished scenes are then re-run one process per
  scene, so the one that kills its process is identified and fails alone. On Ctrl-C or timeout the workers
  are stopped at once (finished scenes are kept for the re-run).
- :func:`run_dask`: a :class:`distributed.Client` on ``LocalCluster(n_workers, threads_per_worker=1,
  processes=True)`` or on the scheduler at ``address``; client and cluster are closed in ``finally``.

No process of ours outlives the batch process, whether it is stopped (SIGTERM, Ctrl-C) or killed (SIGKILL):
pool workers arm a parent-death signal (:func:`die_with_parent`) and exit once the scene has unwound
(:func:`execute_in_pool`); LocalCluster workers get a plugin that polls the parent pid (:func:`watch_parent`).
multiprocessing's resource tracker ends when the last of them has. A worker stopped mid-scene leaves no file:
its submission and status are written by :func:`~mtmc3d.io.atomic.atomic_write`, nameless until complete.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable
from typing import Any

from mtmc3d.batch.tasks import OnResult, SceneFn, SceneResult, SceneTask, execute_scene, failed_result
from mtmc3d.core.errors import ConfigError


def run_local(tasks: list[SceneTask], workers: int, scene_fn: SceneFn | None, on_result: OnResult,
              timeout: float | None) -> list[SceneResult]:
    """Run ``tasks`` on ``workers`` spawned processes (see module docstring)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context("spawn")
    results: list[SceneResult] = []
    broken: list[SceneTask] = []
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=die_with_parent,
                               initargs=(os.getpid(),))
    futs = {pool.submit(execute_in_pool, t, scene_fn): t for t in tasks}
    pending = set(futs)
    try:
        for fut in as_completed(futs, timeout=timeout):
            pending.discard(fut)
            task = futs[fut]
            try:
                res = fut.result()
            except BrokenProcessPool:
                broken.append(task)
                continue
            except Exception as exc:  # e.g. the task could not be pickled
                res = failed_result(task, exc, "could not run the scene in a worker process")
            results.append(res)
            on_result(res)
    except KeyboardInterrupt:  # stop now, like the workers would on Ctrl-C; finished scenes are kept
        _terminate(pool)
        raise
    except TimeoutError as exc:
        _terminate(pool)
        for fut in sorted(pending, key=lambda f: futs[f].name):
            res = failed_result(futs[fut], exc, f"the batch timed out after {timeout} s")
            results.append(res)
            on_result(res)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    if broken:  # a worker died: re-run the unfinished scenes one process each, so the culprit fails alone
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(workers) as threads:
            for res in threads.map(lambda t: _run_isolated(t, scene_fn, ctx, timeout), broken):
                results.append(res)
                on_result(res)
    return results


def execute_in_pool(task: SceneTask, scene_fn: SceneFn | None) -> SceneResult:
    """:func:`~mtmc3d.batch.runner.execute_scene` in a pool worker. The ``SystemExit`` that SIGTERM raises there (the
    batch stops, or its parent died: see :func:`die_with_parent`) ends the process once the scene's ``with``
    blocks have unwound; the pool would otherwise return it as the task's result and start the next queued
    scene in the same worker, and the batch would wait for that scene before it could stop."""
    try:
        return execute_scene(task, scene_fn)
    except SystemExit as exc:
        os._exit(exc.code if isinstance(exc.code, int) else 1)


# Seconds between two checks of the watchdog thread of a worker whose platform has no parent-death signal.
PARENT_POLL_S = 1.0


def die_with_parent(parent: int) -> None:
    """Worker initializer: the worker ends when the batch process ``parent`` dies (even by SIGKILL), instead
    of tracking queued scenes into the output folder for good.

    On Linux the kernel sends SIGTERM on the parent's death (``prctl(PR_SET_PDEATHSIG)``), which the handler
    installed here turns into ``SystemExit`` so that the worker's atomic writers remove their temporary files;
    elsewhere a daemon thread polls the parent pid every :data:`PARENT_POLL_S` s.
    """
    import signal
    import sys

    def _stop(signum: int, frame: Any) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _stop)
    armed = False
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(1, int(signal.SIGTERM), 0, 0, 0) == 0  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            armed = False
    if not armed:
        watch_parent(parent, lambda: os.kill(os.getpid(), signal.SIGTERM))
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(128 + int(signal.SIGTERM))


def watch_parent(parent: int, on_death: Callable[[], object]) -> None:
    """Call ``on_death`` from a daemon thread once this process's parent is no longer ``parent`` (it died and
    the process was re-parented); checked every :data:`PARENT_POLL_S` s."""
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        on_death()

    threading.Thread(target=watch, name="mtmc3d-parent-watch", daemon=True).start()


def _exit_now() -> None:
    os._exit(128 + 15)  # as if killed by SIGTERM; atomic_write's files have no name yet, so nothing is left


def _parent_watch_plugin(parent: int) -> Any:
    """A dask WorkerPlugin that ends each worker process of our LocalCluster (also one the nanny restarts)
    when the batch process ``parent`` dies, by SIGKILL too. distributed's own worker processes watch a pipe
    from their nanny for the same purpose; this does not depend on that internal."""
    from distributed import WorkerPlugin

    class ParentWatch(WorkerPlugin):
        name = "mtmc3d-parent-watch"

        def setup(self, worker: Any) -> None:
            if os.getppid() == parent:  # a worker process of our LocalCluster (not one of a remote cluster)
                watch_parent(parent, _exit_now)

    return ParentWatch()


def _terminate(pool: Any) -> None:
    """Stop a process pool's workers now (after a timeout: running scenes would otherwise be waited for)."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def _run_isolated(task: SceneTask, scene_fn: SceneFn | None, ctx: Any, timeout: float | None) -> SceneResult:
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    with ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=die_with_parent,
                             initargs=(os.getpid(),)) as pool:
        try:
            return pool.submit(execute_in_pool, task, scene_fn).result(timeout=timeout)
        except BrokenProcessPool as exc:
            return failed_result(task, exc, "the worker process died while tracking this scene (out of memory or a "
                                      "crash in native code)")


def run_dask(tasks: list[SceneTask], workers: int, address: str | None, scene_fn: SceneFn | None,
             on_result: OnResult, timeout: float | None, connect_timeout: float = 60.0) -> list[SceneResult]:
    """Run ``tasks`` on dask.distributed: a LocalCluster of ``workers`` processes, or the scheduler at
    ``address`` (``workers`` ignored); waits at most ``connect_timeout`` s for the cluster."""
    try:
        import logging

        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ConfigError("batch --executor dask needs dask.distributed: pip install 'mtmc3d[dask]'") from None

    cluster = None
    client = None
    results: list[SceneResult] = []
    try:
        if address:
            client = Client(address, timeout=connect_timeout)
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR)
            client = Client(cluster, timeout=connect_timeout)
            client.register_plugin(_parent_watch_plugin(os.getpid()))
        client.wait_for_workers(1, timeout=connect_timeout)
        run = uuid.uuid4().hex[:8]
        futs = [client.submit(execute_scene, t, scene_fn, key=f"mtmc3d-scene-{t.name}-{t.config_hash[:12]}-{run}",
                              pure=False, retries=0) for t in tasks]
        keyed = {f.key: t for f, t in zip(futs, tasks, strict=True)}
        pending = dict(keyed)
        try:
            for fut in as_completed(futs, timeout=timeout):
                task = pending.pop(fut.key)
                try:
                    res = fut.result()
                except Exception as exc:  # KilledWorker, a lost worker, an unpicklable task
                    res = failed_result(task, exc, "the dask worker could not run this scene")
                results.append(res)
                on_result(res)
        except TimeoutError as exc:
            client.cancel([f for f in futs if f.key in pending])
            for task in sorted(pending.values(), key=lambda t: t.name):
                res = failed_result(task, exc, f"the batch timed out after {timeout} s")
                results.append(res)
                on_result(res)
    finally:
        if client is not None:
            client.close(timeout=30)
        if cluster is not None:
            cluster.close(timeout=30)
    return results
