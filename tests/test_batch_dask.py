"""``--executor dask``: a LocalCluster of 2 worker processes gives the same bytes as the local pool.

Every wait has a timeout and the client and cluster are closed in ``finally``, so a broken cluster fails the
test instead of hanging it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mtmc3d.batch.runner import run_batch
from test_batch_scenes import TIMEOUT, copy_detections, corrupt, reference, tiny_scenes  # noqa: F401  (fixtures)

pytestmark = pytest.mark.slow  # the module's scene fixture takes seconds; `pytest -m 'not slow'` skips it

pytest.importorskip("distributed")


def _files(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "scenes").glob("*.txt"))} | {
        "track1.txt": (out / "track1.txt").read_bytes()}


def test_dask_local_cluster_output_is_byte_identical_to_local(tiny_scenes, reference, tmp_path: Path) -> None:  # noqa: F811
    ref_out, ref_res, _ = reference
    seen = []
    res = run_batch(tiny_scenes, None, tmp_path / "dask", executor="dask", workers=2, timeout=TIMEOUT,
                    on_result=seen.append)
    assert [s.state for s in res.scenes] == ["done"] * 3 and len(seen) == 3
    assert _files(tmp_path / "dask") == _files(ref_out)
    assert res.evaluation.final == ref_res.evaluation.final


def test_dask_scheduler_address_isolates_a_corrupt_scene(tiny_scenes, reference, tmp_path: Path) -> None:  # noqa: F811
    import logging

    from distributed import LocalCluster

    ref_out, _, _ = reference
    det = copy_detections(tiny_scenes, tmp_path / "dets")
    bad = corrupt(det, "scene_001")
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR)
    try:
        res = run_batch(tiny_scenes, det, tmp_path / "out", executor="dask", address=cluster.scheduler_address,
                        timeout=TIMEOUT, evaluate=False)
    finally:
        cluster.close(timeout=30)
    assert [s.state for s in res.scenes] == ["failed", "done", "done"]
    err = res.failed[0].error
    assert err.type == "SceneFormatError" and str(bad) in err.message and "line 3" in err.message
    ref = {k: (ref_out / "scenes" / f"scene_00{k}.txt").read_bytes() for k in (2, 3)}
    assert (tmp_path / "out" / "track1.txt").read_bytes() == ref[2] + ref[3]
