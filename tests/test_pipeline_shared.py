"""Pipelines sharing their 2D front and depth decoding (mtmc3d.pipeline.shared) write the same submission
bytes as each one run alone: a baseline row, late rows, depth positions, the track state (whose see-through
region reads go through the shared chunk cache) and the default; configs that differ in what the front depends
on are not shared; the chunk cache's region reads equal direct reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtmc3d.apps.ablation import BEYOND_ROWS, TABLE2_ROWS
from mtmc3d.config import PipelineConfig
from mtmc3d.io import depth as depth_io
from mtmc3d.io.depth import ChunkCache, DepthReader, DepthWriter
from mtmc3d.pipeline import track_scene
from mtmc3d.pipeline.shared import front_key, group_by_front, track_scene_shared

# objects enter and leave within the short scene: tracks coast, and the track state tests their places
SCENE = {"num_frames": 45, "width": 480, "height": 270, "video": False, "seed": 4, "early_leave_fraction": 0.6,
         "late_enter_fraction": 0.3}


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from mtmc3d.sim.generate import generate_scene, preset_config

    return generate_scene(tmp_path_factory.mktemp("shared") / "scene_004", preset_config("tiny", **SCENE))


def _alone_and_shared(scene: Path, tmp_path: Path, cfgs: list[PipelineConfig]) -> tuple[list[bytes], list[bytes]]:
    alone = []
    for k, cfg in enumerate(cfgs):
        track_scene(cfg, scene, tmp_path / f"alone_{k}.txt", scene_id=4, progress=False)
        alone.append((tmp_path / f"alone_{k}.txt").read_bytes())
    outs = [tmp_path / f"shared_{k}.txt" for k in range(len(cfgs))]
    summaries = track_scene_shared(cfgs, scene, outs, scene_id=4, progress=False)
    assert [s.output for s in summaries] == outs
    return alone, [p.read_bytes() for p in outs]


def test_shared_rows_write_the_bytes_of_each_row_alone(scene: Path, tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    rows = (TABLE2_ROWS[0], TABLE2_ROWS[-1], BEYOND_ROWS[3], BEYOND_ROWS[11], BEYOND_ROWS[-1])
    cfgs = [PipelineConfig().with_overrides(r.overrides) for r in rows]
    assert [c.lift.mode for c in cfgs[:2]] == ["baseline", "late"] and cfgs[2].mtmc.position == "depth"
    assert cfgs[3].state.enabled == "on" and cfgs[4] == PipelineConfig()
    assert group_by_front(cfgs) == [[0, 1, 2, 3, 4]]  # the rows change nothing of the front
    rois = []
    read = ChunkCache.read
    monkeypatch.setattr(depth_io.ChunkCache, "read", lambda self, roi: rois.append(roi) or read(self, roi))
    alone, shared = _alone_and_shared(scene, tmp_path, cfgs)
    assert rois  # the track states' see-through reads went through the shared chunks
    assert all(len(b) > 0 for b in alone)
    assert shared == alone


def test_configs_that_differ_in_the_front_are_not_shared(scene: Path, tmp_path: Path) -> None:
    base = PipelineConfig()
    cfgs = [base, base.with_overrides({"sct.det_thresh": 0.5}), base.with_overrides({"lift.yaw_refine": False}),
            base.with_overrides({"perception.embedder": "none"})]
    assert front_key(cfgs[0]) == front_key(cfgs[2]) != front_key(cfgs[1])
    assert group_by_front(cfgs) == [[0, 2], [1], [3]]
    alone, shared = _alone_and_shared(scene, tmp_path, cfgs[:2])
    assert shared == alone and alone[0] != alone[1]  # the SCT setting matters, and each got its own front


def test_every_ablation_row_shares_the_default_front() -> None:
    """Derived from the configs: no online row of the demo's table changes perception, sct or run."""
    base = front_key(PipelineConfig())
    assert all(front_key(PipelineConfig().with_overrides(r.overrides)) == base for r in TABLE2_ROWS + BEYOND_ROWS)


@pytest.mark.parametrize("shape", [(70, 100), (64, 64), (1, 5)])
def test_chunk_cache_reads_equal_direct_reads(tmp_path: Path, shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(1)
    depth = rng.integers(0, 9000, size=shape).astype(np.uint16)
    depth[rng.random(shape) < 0.2] = 0  # invalid pixels: NaN in both
    path = tmp_path / "d.h5"
    with DepthWriter(path, chunk=16) as w:
        w.write(3, depth)
    h, w_ = shape
    rois = [(0, 0, w_, h), (0, 0, 0, 0), (5, 2, 9, 3), (-4, -4, 20, 40), (w_ - 3, h - 2, w_ + 9, h + 9),
            (15, 15, 17, 33), (30, 1, 10, 9)]  # whole, empty, inside a chunk, clipped, across chunks, inverted
    rois += [tuple(int(v) for v in rng.integers(-5, max(h, w_) + 5, size=4)) for _ in range(40)]
    with DepthReader(path) as r:
        cache = ChunkCache(r, 3)
        for roi in rois:
            got, want = cache.read(roi), r.read(3, roi)
            assert got.dtype == want.dtype and got.shape == want.shape, roi
            assert np.array_equal(got, want, equal_nan=True), roi
        assert cache.decoded <= -(-h // 16) * -(-w_ // 16)  # each chunk decoded at most once


def test_a_generator_of_frames_serves_every_group_and_a_failed_writer_leaves_no_file(scene: Path,
                                                                                    tmp_path: Path) -> None:
    """Two front groups read one generator of frames (it is materialised once); a submission that cannot be
    opened fails the pass and leaves none of the pass's files behind."""
    a = PipelineConfig()
    b = a.with_overrides({"sct.det_thresh": 0.5})  # another front: another group
    outs = [tmp_path / "a.txt", tmp_path / "b.txt"]
    got = track_scene_shared([a, b], scene, outs, scene_id=4, progress=False, frames=(f for f in range(20)))
    assert [s.frames for s in got] == [20, 20]
    (tmp_path / "a_file").write_text("not a folder")
    missing = tmp_path / "a_file" / "c.txt"  # its folder cannot be made
    with pytest.raises(OSError):
        track_scene_shared([a, a], scene, [tmp_path / "d.txt", missing], scene_id=4, progress=False,
                           frames=range(5))
    assert not (tmp_path / "d.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "a_file", "b.txt"]
