"""run.decode_ahead: frame t+1's detections, video appearance and depth prepared on a worker thread during
frame t give the same submission bytes as preparing them in step (with classic appearance from the video,
with embedding files, with depth positions, and for a frame list with gaps)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mtmc3d.config import PipelineConfig
from mtmc3d.io.scene import Scene
from mtmc3d.pipeline import Pipeline, track_scene
from mtmc3d.sim.generate import generate_scene, preset_config

pytestmark = pytest.mark.slow  # the module's scene fixture takes seconds; `pytest -m 'not slow'` skips it


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return generate_scene(tmp_path_factory.mktemp("ahead") / "scene_005", preset_config(
        "tiny", num_frames=8, video=True, masks=False, keypoints=False, embeddings=True, seed=5,
        depth_texture_mm=2.0, depth_noise=0.002, depth_quant_rel=0.001))


@pytest.mark.parametrize("over", [{"perception.embedder": "classic"}, {"perception.embedder": "files"},
                                  {"perception.embedder": "classic", "mtmc.position": "foot"},
                                  {"perception.embedder": "classic", "run.depth_regions": False}])
def test_output_does_not_depend_on_decoding_ahead(scene: Path, tmp_path: Path, over: dict[str, object]) -> None:
    out = {}
    for ahead in (False, True):
        cfg = PipelineConfig().with_overrides({**over, "run.decode_ahead": ahead})
        path = tmp_path / f"{ahead}.txt"
        s = track_scene(cfg, scene, path, scene_id=5, progress=False, frames=[0, 1, 2, 4, 5, 7])
        out[ahead] = (path.read_bytes(), {k: v for k, v in s.timings["counters"].items()})
        worker = s.timings["worker"]["seconds"]
        assert ("ahead" in worker) == ahead  # the worker did the work, or nobody did
        if over["perception.embedder"] == "classic":  # video decoding and the descriptor are timed where they ran
            assert (("ahead.video" in worker) if ahead else ("perception.video" in s.timings["seconds"]))
    assert out[True][0] and out[True] == out[False]


def test_step_without_next_frame_and_errors_of_the_worker(scene: Path, tmp_path: Path) -> None:
    """step(f) alone never prepares (nor does a run without run.decode_ahead, nor a pipeline fed by other
    sources); a frame prepared but never processed is dropped at close; an error of
    the worker's reading surfaces in the step of its frame."""
    cfg = PipelineConfig().with_overrides({"perception.embedder": "classic", "run.decode_ahead": True})
    with Pipeline(cfg, Scene.open(scene), scene / "detections", scene_id=5) as pipe:
        assert pipe.decodes_ahead
        pipe.step(0)
        assert pipe._ahead is None
        pipe.step(1, next_frame=3)
        assert pipe._ahead is not None and pipe._ahead[0] == 3
        pipe.step(2)  # not the prepared frame: read here, the prepared one dropped
        assert pipe._ahead is None
        pipe.step(3, next_frame=4)
        pipe._ahead[1].result()  # frame 4 is prepared before the video "breaks" (no race with the worker)
        pipe.sources.image = lambda cam, frame: (_ for _ in ()).throw(OSError("video gone"))  # type: ignore
        pipe.step(4, next_frame=5)
        with pytest.raises(OSError, match="video gone"):
            pipe.step(5)
    with Pipeline(PipelineConfig(), Scene.open(scene), scene / "detections", scene_id=5) as pipe:
        assert not pipe.decodes_ahead  # off by default


def test_prepared_frames_not_taken_leave_the_reused_depth_frames_intact(scene: Path) -> None:
    """Steps whose prepared frame is not the one processed next (the worker's depth is dropped, the frame read
    in step): every step's boxes equal those of a pipeline that never decodes ahead. The region reads reuse
    one depth frame per camera and source slot, so a slot handed to the worker while the main thread still
    reads it would change them."""
    import numpy as np

    plan = [(0, 1), (1, 3), (2, 3), (3, 4), (4, 7), (5, 6), (6, 7), (7, None)]
    got = {}
    for ahead in (False, True):
        cfg = PipelineConfig().with_overrides({"perception.embedder": "files", "run.decode_ahead": ahead})
        with Pipeline(cfg, Scene.open(scene), scene / "detections", scene_id=5) as pipe:
            got[ahead] = [pipe.step(f, next_frame=n).boxes for f, n in plan]
    for a, b in zip(got[False], got[True], strict=True):
        assert len(a) > 0 or len(b) == 0
        np.testing.assert_array_equal(a.centre, b.centre)
        np.testing.assert_array_equal(a.size, b.size)
        np.testing.assert_array_equal(a.track_id, b.track_id)


def test_blas_threads_are_limited_during_the_run_and_results_do_not_depend_on_it(scene: Path, tmp_path: Path):
    """run.blas_threads = 1 (default): BLAS runs one thread inside the frame loop and the process's own setting
    is back afterwards; 0 leaves the libraries' default; same submission bytes."""
    from threadpoolctl import threadpool_info

    def blas() -> list[int]:
        return [i["num_threads"] for i in threadpool_info() if i.get("user_api") == "blas"]

    before = blas()
    out, seen = {}, {}
    for n in (1, 0):
        cfg = PipelineConfig().with_overrides({"perception.embedder": "files", "run.blas_threads": n})
        with Pipeline(cfg, Scene.open(scene), scene / "detections", scene_id=5) as pipe:
            path = tmp_path / f"blas{n}.txt"
            pipe.run(path, None, progress=False, on_frame=lambda _res, n=n: seen.setdefault(n, blas()))
        out[n] = path.read_bytes()
        assert blas() == before
    if before:  # a BLAS threadpool threadpoolctl can see
        assert set(seen[1]) == {1} and seen[0] == before
    assert out[1] and out[1] == out[0]
