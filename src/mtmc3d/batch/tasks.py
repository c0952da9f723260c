"""One scene of a batch: the task a worker runs (:class:`SceneTask`), its result and status file, and the hashes
that decide whether a finished scene can be skipped on a re-run.

Each scene's submission is written atomically to ``OUT_DIR/scenes/<name>.txt`` followed by a small JSON status
file ``OUT_DIR/scenes/<name>.json`` (state, config hash, input fingerprint, output size + sha256, timings, or the
error). A scene is complete when its status says ``done`` with the same config hash and input fingerprint and its
output still has the recorded size and digest (:func:`is_complete`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mtmc3d.config import PipelineConfig
from mtmc3d.core.errors import ConfigError
from mtmc3d.io.atomic import atomic_write

STATUS_FORMAT = "mtmc3d-batch-scene-1"
TRACEBACK_LINES = 12  # lines of the traceback tail kept in a failed scene's status


@dataclass(frozen=True)
class SceneTask:
    """Everything a worker needs to track one scene (picklable; paths absolute)."""

    name: str
    scene_dir: str
    detections: str | None
    scene_id: int
    output: str
    status: str
    config: PipelineConfig
    priors: Any
    frames: tuple[int, int] | None
    config_hash: str
    inputs_hash: str
    blas_threads: int = 1


@dataclass(frozen=True)
class SceneError:
    type: str
    message: str
    traceback: str

    @classmethod
    def of(cls, exc: BaseException) -> SceneError:
        tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)).rstrip().splitlines()
        return cls(type=type(exc).__name__, message=str(exc), traceback="\n".join(tb[-TRACEBACK_LINES:]))


@dataclass(frozen=True)
class SceneResult:
    """Outcome of one scene: ``state`` is ``done`` (computed now), ``skipped`` (up to date) or ``failed``."""

    name: str
    scene_id: int
    state: str
    output: Path
    frames: int = 0
    rows: int = 0
    seconds: float = 0.0
    error: SceneError | None = None
    timings: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.state in ("done", "skipped")
SceneFn = Callable[[SceneTask], Mapping[str, Any]]
OnResult = Callable[[SceneResult], None]
# ---------------------------------------------------------------------------------------------- worker side
def track_task(task: SceneTask) -> dict[str, Any]:
    """The default per-scene function: the online pipeline over the scene, submission to ``task.output``."""
    from mtmc3d.pipeline import track_scene

    frames = range(*task.frames) if task.frames is not None else None
    s = track_scene(task.config, task.scene_dir, task.output, detections=task.detections, scene_id=task.scene_id,
                    priors=task.priors, frames=frames, progress=False)
    return {"frames": s.frames, "rows": s.rows, "timings": s.timings}


def execute_scene(task: SceneTask, scene_fn: SceneFn | None = None) -> SceneResult:
    """Run one scene in a worker; never raises for an error of the scene (it is returned and recorded)."""
    fn = scene_fn or track_task
    status = Path(task.status)
    status.unlink(missing_ok=True)
    for tmp in status.parent.glob(f".{Path(task.output).name}.*.tmp"):  # left by a killed earlier run
        tmp.unlink(missing_ok=True)
    t0 = time.perf_counter()
    try:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=task.blas_threads):
            info = dict(fn(task))
        size, digest = file_digest(task.output)
    except Exception as exc:  # a scene's failure is data, not a crash of the batch
        err = SceneError.of(exc)
        res = SceneResult(task.name, task.scene_id, "failed", Path(task.output), seconds=time.perf_counter() - t0,
                          error=err)
        _write_status(task, res, {"error": dataclasses.asdict(err)})
        return res
    res = SceneResult(task.name, task.scene_id, "done", Path(task.output), frames=int(info.get("frames", 0)),
                      rows=int(info.get("rows", 0)), seconds=time.perf_counter() - t0,
                      timings=dict(info.get("timings", {})))
    _write_status(task, res, {"output_bytes": size, "output_sha256": digest})
    return res


def _write_status(task: SceneTask, res: SceneResult, extra: Mapping[str, Any]) -> None:
    doc = {"format": STATUS_FORMAT, "state": res.state, "scene": task.name, "scene_dir": task.scene_dir,
           "scene_id": task.scene_id, "config_hash": task.config_hash, "inputs_hash": task.inputs_hash,
           "frames": res.frames, "rows": res.rows, "seconds": round(res.seconds, 3), **extra,
           "timings": res.timings}
    try:
        with atomic_write(task.status) as fh:
            json.dump(doc, fh, indent=1, default=str)
            fh.write("\n")
    except OSError:
        if res.state == "done":
            raise


def file_digest(path: str | Path) -> tuple[int, str]:
    """``(size in bytes, sha256 hex)`` of a file, read in 1 MiB blocks."""
    h = hashlib.sha256()
    n = 0
    with open(path, "rb") as fh:
        while block := fh.read(1 << 20):
            h.update(block)
            n += len(block)
    return n, h.hexdigest()
# ---------------------------------------------------------------------------------------------- planning
def config_files(config: PipelineConfig) -> dict[str, tuple[int, str]]:
    """``section.key -> (size, sha256)`` of every file a configuration value names (``lift.priors_path``,
    the perception model paths, ...): any non-empty string value that is an existing file. Editing such a
    file in place changes the config hash, so a resumed batch re-runs the scenes it affects."""
    out: dict[str, tuple[int, str]] = {}
    for section, values in config.as_dict().items():
        for key, v in values.items():
            if isinstance(v, str) and v and "\0" not in v and Path(v).is_file():
                try:
                    out[f"{section}.{key}"] = file_digest(v)
                except OSError as exc:
                    raise ConfigError(f"{section}.{key} = {v!r}: cannot read ({exc.strerror})") from None
    return out


def config_hash(config: PipelineConfig, priors: Any, frames: tuple[int, int] | None, scene_id: int,
                files: Mapping[str, tuple[int, str]] | None = None) -> str:
    """sha256 of everything besides the scene's input files that decides a scene's output: the config, the
    contents of the files its values name (``files``, default :func:`config_files`), priors, frames, id."""
    from mtmc3d import __version__

    files = config_files(config) if files is None else files
    doc = {"version": __version__, "config": config.as_dict(), "frames": frames, "scene_id": scene_id,
           "priors": priors.to_json() if priors is not None else None,
           "config_files": {k: list(v) for k, v in sorted(files.items())}}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=repr).encode()).hexdigest()
NOT_INPUTS = ("ground_truth.json", "map.png")  # scene files that do not change the tracking output


def inputs_hash(scene_dir: Path, detections: Path | None) -> str:
    """Fingerprint (name, size, mtime) of the files the tracking reads: a changed input re-runs the scene.

    Ground truth and the map are not inputs of the tracker (a corrected GT re-scores, it does not re-track).
    """
    entries: list[tuple[str, int, int]] = []
    dirs = [(scene_dir, "scene/")] + [(scene_dir / d, f"scene/{d}/") for d in ("depth_maps", "masks", "videos")]
    dirs.append((detections if detections is not None else scene_dir / "detections", "detections/"))
    for d, prefix in dirs:
        if not d.is_dir():
            continue
        for p in sorted(d.iterdir()):
            if p.is_file() and not (prefix == "scene/" and p.name in NOT_INPUTS):
                st = p.stat()
                entries.append((prefix + p.name, st.st_size, st.st_mtime_ns))
    return hashlib.sha256(json.dumps(entries).encode()).hexdigest()


def is_complete(task: SceneTask) -> SceneResult | None:
    """The recorded result when the scene's output and status are complete and current, else None."""
    try:
        doc = json.loads(Path(task.status).read_text(encoding="utf-8"))
        if (doc.get("format") != STATUS_FORMAT or doc.get("state") != "done"
                or doc.get("config_hash") != task.config_hash or doc.get("inputs_hash") != task.inputs_hash):
            return None
        if os.path.getsize(task.output) != doc["output_bytes"] or file_digest(task.output)[1] != doc["output_sha256"]:
            return None
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return SceneResult(task.name, task.scene_id, "skipped", Path(task.output), frames=int(doc.get("frames", 0)),
                       rows=int(doc.get("rows", 0)), seconds=0.0, timings=doc.get("timings", {}))


def failed_result(task: SceneTask, exc: BaseException, why: str = "") -> SceneResult:
    err = SceneError.of(exc)
    if why:
        err = dataclasses.replace(err, message=f"{why}: {err.message}" if err.message else why)
    res = SceneResult(task.name, task.scene_id, "failed", Path(task.output), error=err)
    _write_status(task, res, {"error": dataclasses.asdict(err)})
    return res
