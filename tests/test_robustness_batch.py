"""Batch faults (issue 18): resume sees edits of files named by the config, one batch per output folder,
no worker outlives its parent."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from mtmc3d.config import PipelineConfig
from mtmc3d.errors import ConfigError
from mtmc3d.runner import LOCK_NAME, config_hash, output_lock, plan_tasks, run_batch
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
    from mtmc3d.executors import die_with_parent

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
