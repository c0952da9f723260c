"""Batch faults (issue 18): resume sees edits of files named by the config, one batch per output folder,
no child process outlives the batch (SIGTERM or SIGKILL, local pool or dask) and nothing half-written stays."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from mtmc3d.batch.runner import LOCK_NAME, output_lock, plan_tasks, run_batch
from mtmc3d.batch.tasks import config_hash
from mtmc3d.config import PipelineConfig
from mtmc3d.core.errors import ConfigError
from scene_factory import make_scene


def test_config_hash_follows_the_contents_of_files_named_by_the_config(tmp_path: Path):
    priors = tmp_path / "priors.json"
    priors.write_text(json.dumps({"a": 1}))
    cfg = PipelineConfig().with_overrides({"lift.priors_path": str(priors)})
    h1 = config_hash(cfg, None, None, 1)
    assert h1 == config_hash(cfg, None, None, 1)
    priors.write_text(json.dumps({"a": 2}))  # same path, same size, new content
    assert config_hash(cfg, None, None, 1) != h1
    scene = make_scene(tmp_path / "scene_001", frames=1)
    before = plan_tasks([scene], None, tmp_path / "out", cfg)[0].config_hash
    priors.write_text(json.dumps({"a": 3}))
    assert plan_tasks([scene], None, tmp_path / "out", cfg)[0].config_hash != before


def test_a_second_batch_into_the_same_folder_fails_at_once(tmp_path: Path):
    out = tmp_path / "out"
    out.mkdir()
    scene = make_scene(tmp_path / "scene_001", frames=1)
    with output_lock(out):  # another run holds the folder
        with pytest.raises(ConfigError, match="another batch is writing into this folder"):
            run_batch([scene], None, out, workers=1, evaluate=False)
    assert (out / LOCK_NAME).exists() and not (out / "track1.txt").exists()
    with output_lock(out):  # released: can be taken again
        pass


def test_batch_output_into_a_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    from mtmc3d.cli import main

    scene = make_scene(tmp_path / "scene_001", frames=1)
    (tmp_path / "file").write_text("x")
    assert main(["batch", str(scene), "-o", str(tmp_path / "file" / "out"), "--no-eval"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err and "-o" in err


_PARENT = textwrap.dedent("""
    import os, sys, time
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing
    from mtmc3d.batch.executors import die_with_parent

    def child_pid():
        return os.getpid()

    if __name__ == "__main__":
        ctx = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(1, mp_context=ctx, initializer=die_with_parent, initargs=(os.getpid(),))
        print(pool.submit(child_pid).result(), flush=True)
        time.sleep(600)
""")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (dead, not yet reaped by init) counts as gone
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (OSError, IndexError):
        return True


@pytest.mark.slow
@pytest.mark.skipif(sys.platform != "linux", reason="uses /proc")
def test_pool_worker_dies_when_the_parent_is_killed(tmp_path: Path):
    script = tmp_path / "parent.py"
    script.write_text(_PARENT)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parents[1] / "src"), str(tmp_path)]))
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env,
                              cwd=tmp_path)
    try:
        worker = int(parent.stdout.readline())
        assert _alive(worker)
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 60  # a wait for an event, not a timing assertion
        while _alive(worker) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _alive(worker)
    finally:
        parent.kill()


# A batch whose scenes each write part of their submission through atomic_write, say so (a file named by the
# worker's pid in $MTMC3D_TEST_READY), then wait: the test signals the batch process while every worker is mid-write.
_BATCH = textwrap.dedent("""
    import os, sys, time
    from pathlib import Path

    from mtmc3d.io.atomic import atomic_write

    def half_written(task):
        with atomic_write(task.output) as fh:
            fh.write("1 0 1 0 0 0 1 1 1 0\\n")
            fh.flush()
            Path(os.environ["MTMC3D_TEST_READY"], str(os.getpid())).touch()  # "I am mid-write"
            time.sleep(600)
        return {"frames": 0, "rows": 0, "timings": {}}

    if __name__ == "__main__":
        import batch_parent
        from mtmc3d.cli import _sigterm_unwinds
        from mtmc3d.batch.runner import run_batch

        scenes, out, executor = [Path(p) for p in sys.argv[3:]], Path(sys.argv[1]), sys.argv[2]
        with _sigterm_unwinds():  # as the command line does: SIGTERM unwinds like Ctrl-C
            run_batch(scenes, None, out, executor=executor, workers=2, evaluate=False,
                      scene_fn=batch_parent.half_written)
""")


def _descendants(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids = [int(k) for k in (task / "children").read_text().split()]
        except OSError:
            continue
        for k in kids:
            out |= {k} | _descendants(k)
    return out


def _read_lines(stream, n: int, deadline: float) -> list[str]:
    """``n`` lines of a child's stdout, waiting at most until ``deadline`` (an event wait, not a timing test)."""
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(stream, selectors.EVENT_READ)
    lines: list[str] = []
    while len(lines) < n and time.monotonic() < deadline:
        if sel.select(timeout=1.0):
            line = stream.readline()
            if not line:
                break  # the batch process ended early
            lines.append(line)
    return lines


@pytest.mark.slow
@pytest.mark.skipif(sys.platform != "linux", reason="uses /proc")
@pytest.mark.parametrize("executor", ["local", "dask"])
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGKILL"])
def test_no_child_outlives_a_signalled_batch_and_nothing_half_written_stays(tmp_path: Path, executor: str,
                                                                           sig: str):
    import signal

    if executor == "dask":
        pytest.importorskip("distributed")
    (tmp_path / "batch_parent.py").write_text(_BATCH)
    scenes = [make_scene(tmp_path / f"scene_00{k}", frames=1) for k in (1, 2, 3)]
    out = tmp_path / "out"
    ready = tmp_path / "ready"
    ready.mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parents[1] / "src"), str(tmp_path)]),
               MTMC3D_TEST_READY=str(ready))
    log = (tmp_path / "parent.log").open("w")
    parent = subprocess.Popen([sys.executable, str(tmp_path / "batch_parent.py"), str(out), executor,
                               *map(str, scenes)], stdout=log, stderr=subprocess.STDOUT, env=env, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 180  # waits for events, never a timing assertion
        while len(list(ready.iterdir())) < 2 and parent.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        workers = {int(p.name) for p in ready.iterdir()}
        assert len(workers) == 2, (tmp_path / "parent.log").read_text()
        children = _descendants(parent.pid)
        assert workers <= children and all(_alive(c) for c in workers)
        assert not [p for p in (out / "scenes").iterdir() if p.name.endswith(".tmp")]  # nameless while written
        parent.send_signal(getattr(signal, sig))
        parent.wait(timeout=120)
        deadline = time.monotonic() + 60  # a wait for an event, not a timing assertion
        while any(_alive(c) for c in children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [c for c in children if _alive(c)]  # workers, resource tracker, everything
        left = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
        assert left == [LOCK_NAME]  # no scene output, no status, no hidden temporary file
    finally:
        parent.kill()
        parent.wait()
        log.close()


def test_atomic_write_leaves_nothing_when_the_writer_is_killed(tmp_path: Path):
    script = textwrap.dedent("""
        import sys, time
        from mtmc3d.io.atomic import atomic_write
        with atomic_write(sys.argv[1]) as fh:
            fh.write("half")
            fh.flush()
            print("writing", flush=True)
            time.sleep(600)
    """)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1] / "src"))
    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", script, str(out / "t.txt")], stdout=subprocess.PIPE, text=True,
                            env=env)
    try:
        assert _read_lines(proc.stdout, 1, time.monotonic() + 60) == ["writing\n"]
        proc.kill()
        proc.wait()
    finally:
        proc.kill()
    assert list(out.iterdir()) == []
