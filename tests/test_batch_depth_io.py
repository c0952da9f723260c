"""Region reads of depth files (``DepthReader.read_regions`` / ``chunk_rects`` / ``chunk_parts``): exact inside
the boxes, each overlapping storage chunk decoded once, nothing outside them, the same arrays when a buffer is
reused frame after frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtmc3d.io.depth import DepthReader, DepthWriter, RegionBuffer, chunk_parts, chunk_rects

H, W, CHUNK = 100, 150, 32

BOXES = {
    "empty": np.zeros((0, 4)),
    "one box inside a chunk": np.array([[3.2, 4.7, 20.1, 30.0]]),
    "box across chunk edges": np.array([[30.5, 30.5, 70.0, 65.2]]),
    "two boxes sharing chunks": np.array([[0.0, 0.0, 40.0, 10.0], [35.0, 5.0, 60.0, 20.0]]),
    "box clipped by the image": np.array([[140.0, 90.0, 400.0, 300.0]]),
    "outside and non-finite boxes": np.array([[-50.0, -50.0, -1.0, -1.0], [np.nan, 0, 10, 10], [5, 5, 5, 9]]),
    "whole frame": np.array([[0.0, 0.0, W, H]]),
}


@pytest.fixture(scope="module")
def depth_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 20000, (H, W)).astype(np.uint16)
    frame[rng.random((H, W)) < 0.1] = 0  # invalid pixels -> NaN
    out = {}
    for comp in ("gzip", None):
        p = tmp_path_factory.mktemp("depth") / f"{comp}.h5"
        with DepthWriter(p, compression=comp, chunk=CHUNK) as w:
            w.write(0, frame)
        out[str(comp)] = p
    # files the raw-chunk path must leave to h5py (or handle chunk by chunk): other filters, other dtypes,
    # never-written chunks (read as the fill value 0 -> NaN)
    import h5py

    from mtmc3d.io.depth import depth_dataset_name

    name = depth_dataset_name(0)
    for key, kw, data in (("shuffle", {"compression": "gzip", "shuffle": True}, frame),
                          ("bigendian", {"compression": "gzip"}, frame.astype(">u2")),
                          ("partial", {"compression": "gzip"}, None)):
        p = tmp_path_factory.mktemp("depth") / f"{key}.h5"
        with h5py.File(p, "w") as f:
            ds = f.create_dataset(name, shape=(H, W), dtype=np.uint16 if data is None else data.dtype,
                                  chunks=(CHUNK, CHUNK), **kw)
            if data is None:
                ds[:40, :70] = frame[:40, :70]
            else:
                ds[...] = data
        out[key] = p
    return out


def _covered(rects: np.ndarray) -> np.ndarray:
    m = np.zeros((H, W), dtype=np.int64)
    for x0, y0, x1, y1 in rects.tolist():
        m[y0:y1, x0:x1] += 1
    return m


@pytest.mark.parametrize("case", list(BOXES))
def test_chunk_rects_cover_each_needed_chunk_once(case: str) -> None:
    boxes = BOXES[case]
    rects = chunk_rects(boxes, (H, W), (CHUNK, CHUNK))
    cov = _covered(rects)
    assert cov.max(initial=0) <= 1  # no pixel (so no chunk) read twice
    for x0, y0, x1, y1 in boxes[np.all(np.isfinite(boxes), axis=1)].tolist():
        xa, ya = max(0, int(np.floor(x0))), max(0, int(np.floor(y0)))
        xb, yb = min(W, int(np.ceil(x1))), min(H, int(np.ceil(y1)))
        if xb > xa and yb > ya:
            assert cov[ya:yb, xa:xb].all()
            # whole chunks: the rectangles are unions of chunk cells
            cy, cx = ya // CHUNK * CHUNK, xa // CHUNK * CHUNK
            assert cov[cy:min(H, cy + CHUNK), cx:min(W, cx + CHUNK)].all()
    for x0, y0, x1, y1 in rects.tolist():  # rectangles lie on the chunk grid
        assert x0 % CHUNK == 0 and y0 % CHUNK == 0 and (x1 % CHUNK == 0 or x1 == W) and (y1 % CHUNK == 0 or y1 == H)
    if case == "empty" or case.startswith("outside"):
        assert len(rects) == 0  # nothing to read


def _inside(boxes: np.ndarray) -> np.ndarray:
    """(H, W) pixels inside any finite box, outward-rounded and clipped."""
    m = np.zeros((H, W), dtype=bool)
    for x0, y0, x1, y1 in boxes[np.all(np.isfinite(boxes), axis=1)].tolist():
        m[max(0, int(np.floor(y0))):max(0, int(np.ceil(y1))), max(0, int(np.floor(x0))):max(0, int(np.ceil(x1)))] = True
    return m


@pytest.mark.parametrize("case", list(BOXES))
def test_chunk_parts_bound_the_boxes_inside_each_needed_chunk(case: str) -> None:
    boxes = BOXES[case]
    parts = chunk_parts(boxes, (H, W), (CHUNK, CHUNK))
    inside = _inside(boxes)
    need = _covered(chunk_rects(boxes, (H, W), (CHUNK, CHUNK))) > 0
    seen = np.zeros((H, W), dtype=bool)
    assert len({(cy, cx) for cy, cx, *_ in parts.tolist()}) == len(parts)  # each chunk once
    for cy, cx, x0, y0, x1, y1 in parts.tolist():
        cx0, cy0 = cx * CHUNK, cy * CHUNK
        assert cx0 <= x0 < x1 <= min(W, cx0 + CHUNK) and cy0 <= y0 < y1 <= min(H, cy0 + CHUNK)
        cell = inside[cy0:cy0 + CHUNK, cx0:cx0 + CHUNK]
        rows, cols = np.flatnonzero(cell.any(axis=1)), np.flatnonzero(cell.any(axis=0))
        # the tight bounding rectangle of the boxes' pixels in the chunk
        assert (x0, y0, x1, y1) == (cx0 + cols[0], cy0 + rows[0], cx0 + cols[-1] + 1, cy0 + rows[-1] + 1)
        seen[y0:y1, x0:x1] = True
    assert not (inside & ~seen).any() and not (seen & ~need).any()


@pytest.mark.parametrize("comp", ["gzip", "None", "shuffle", "bigendian", "partial"])
@pytest.mark.parametrize("case", list(BOXES))
def test_read_regions_equals_full_read_inside_the_boxes(depth_files: dict[str, Path], comp: str, case: str) -> None:
    boxes = BOXES[case]
    with DepthReader(depth_files[comp]) as r:
        full = r.read(0)
        part = r.read_regions(0, boxes)
        chunks = r._dataset(0).chunks
    assert part.shape == full.shape and part.dtype == np.float32
    inside = _inside(boxes)
    np.testing.assert_array_equal(part[inside], full[inside])
    assert np.isfinite(full[inside]).sum() >= 0.8 * inside.sum() or comp == "partial"  # real values compared
    cov = _covered(chunk_rects(boxes, (H, W), chunks)) > 0
    assert np.isnan(part[~cov]).all()  # nothing outside the needed chunks
    got = ~np.isnan(part)
    np.testing.assert_array_equal(part[got], full[got])  # what is decoded near the boxes is the depth too


@pytest.mark.parametrize("kernels", ["numpy", "auto"])
def test_a_reused_buffer_gives_the_arrays_of_new_ones(tmp_path: Path, kernels: str) -> None:
    """Frames with boxes moving, growing, vanishing and coming back, read into one buffer: each array equals
    (bit for bit, NaN included) the one read into a new frame, so nothing of an earlier frame is left."""
    rng = np.random.default_rng(3)
    path = tmp_path / "moving.h5"
    frames = []
    with DepthWriter(path, chunk=CHUNK) as w:
        for f in range(7):
            d = rng.integers(1, 20000, (H, W)).astype(np.uint16)
            d[rng.random((H, W)) < 0.1] = 0
            w.write(f, d)
            frames.append(d)
    seq = [BOXES["whole frame"], np.array([[3.0, 4.0, 60.0, 50.0], [100.0, 70.0, 149.0, 99.0]]),
           np.array([[10.0, 9.0, 70.0, 55.0]]), np.zeros((0, 4)), np.array([[40.0, 40.0, 41.0, 41.0]]),
           np.array([[0.0, 0.0, 150.0, 20.0], [33.0, 0.0, 34.0, 100.0]]), BOXES["box clipped by the image"]]
    buf = RegionBuffer()
    with DepthReader(path, kernels=kernels) as r:
        for f, boxes in enumerate(seq):
            fresh = r.read_regions(f, boxes)
            reused = r.read_regions(f, boxes, into=buf)
            np.testing.assert_array_equal(reused.view(np.uint32), fresh.view(np.uint32))
        assert reused is r.read_regions(0, seq[0], into=buf)  # the same array, reused


@pytest.mark.slow
def test_pipeline_output_does_not_depend_on_region_reads(tmp_path: Path) -> None:
    from mtmc3d.config import PipelineConfig
    from mtmc3d.pipeline import track_scene
    from mtmc3d.sim.generate import generate_scene, preset_config

    scene = generate_scene(tmp_path / "scene_007", preset_config("tiny", num_frames=8, video=False, masks=False,
                                                                 keypoints=False, seed=7))
    out = {}
    for regions in (True, False):
        cfg = PipelineConfig().with_overrides({"run.depth_regions": regions})
        s = track_scene(cfg, scene, tmp_path / f"{regions}.txt", scene_id=7, progress=False)
        out[regions] = ((tmp_path / f"{regions}.txt").read_bytes(), s.timings["counters"])
    assert out[True][0] and out[True] == out[False]


@pytest.mark.slow
def test_pipeline_output_does_not_depend_on_threads_or_kernels(tmp_path: Path) -> None:
    """run.camera_workers, run.depth_threads, lift.threads and (with numba) lift.kernels change only who
    computes, never the submission bytes (the tiny preset's pixel weights are integers, so the densities are
    exact in both). Neither does the detection reader: the same rows with the frames in reverse order are read
    whole instead of streamed, with the same result."""
    from mtmc3d.config import PipelineConfig
    from mtmc3d.lift.kernels import HAVE_NUMBA
    from mtmc3d.pipeline import track_scene
    from mtmc3d.sim.generate import generate_scene, preset_config

    scene = generate_scene(tmp_path / "scene_003", preset_config("tiny", num_frames=8, video=False, masks=False,
                                                                 keypoints=False, seed=3))
    variants: list[dict[str, object]] = [{"lift.threads": 1, "run.camera_workers": 1, "lift.kernels": "numpy",
                                          "run.depth_threads": 1},
                                         {"lift.threads": 2, "run.camera_workers": 2, "lift.kernels": "numpy"}]
    if HAVE_NUMBA:
        variants += [{"lift.threads": 1, "lift.kernels": "numba"}, {"lift.threads": 2, "lift.kernels": "numba"}]
    out = []
    for over in variants:
        path = tmp_path / f"{len(out)}.txt"
        track_scene(PipelineConfig().with_overrides(over), scene, path, scene_id=3, progress=False)
        out.append(path.read_bytes())
    assert out[0] and all(o == out[0] for o in out)
    # frames in reverse order (rows of a frame kept together and in order), side files permuted alike
    from mtmc3d.io.detstream import DetectionStream, open_detections
    from mtmc3d.io.motdet import DetectionTable

    det = scene / "detections"
    for txt in sorted(det.glob("*.txt")):
        assert isinstance(open_detections(txt), DetectionStream)
        lines = txt.read_text().splitlines()
        frames = np.array([int(line.split(",", 1)[0]) for line in lines])
        order = np.argsort(-frames, kind="stable")
        txt.write_text("".join(lines[k] + "\n" for k in order))
        for side in (txt.with_name(txt.stem + ".emb.npy"), txt.with_name(txt.stem + ".kpt.npy")):
            if side.exists():
                np.save(side, np.load(side)[order])
        assert isinstance(open_detections(txt), DetectionTable)
    path = tmp_path / "reversed.txt"
    track_scene(PipelineConfig(), scene, path, scene_id=3, progress=False)
    assert path.read_bytes() == out[0]


def test_frame_depth_preload_equals_reads_on_request(depth_files: dict[str, Path]) -> None:
    """Preloaded cameras (split over two threads) give what a request would; a failing camera's error is
    raised when it is asked for, a camera without depth gives None, other cameras are read on request."""
    from concurrent.futures import ThreadPoolExecutor

    from mtmc3d.core.timing import StageTimer
    from mtmc3d.core.types import Detections
    from mtmc3d.pipeline.depth import FrameDepth

    readers = {c: DepthReader(depth_files["gzip"]) for c in ("a", "b", "c", "d")}

    class Broken:
        def __contains__(self, frame: int) -> bool:
            return True

        def read_regions(self, frame: int, boxes: np.ndarray) -> np.ndarray:
            raise OSError("broken file")

    def reader(cam: str) -> object:
        if cam == "corrupt":
            raise ValueError("cannot open depth file as HDF5")
        return Broken() if cam == "c" else None if cam == "none" else readers[cam]

    box = np.array([[3.0, 4.0, 60.0, 50.0]])
    boxes = {c: Detections(xyxy=box, score=np.ones(1), class_id=np.zeros(1, np.int64))
             for c in ("a", "b", "c", "d", "none", "corrupt")}
    timer = StageTimer()
    with ThreadPoolExecutor(1) as pool:
        src = FrameDepth(0, reader, timer, boxes)
        src.preload(["a", "b", "c", "none", "corrupt"], pool)  # a file that cannot be opened: no error yet
    for cam in ("a", "b", "d"):  # d was not preloaded: read on request
        np.testing.assert_array_equal(src(cam), readers[cam].read_regions(0, box))
    with pytest.raises(OSError, match="broken"):
        src("c")
    with pytest.raises(ValueError, match="cannot open"):
        src("corrupt")
    assert src("none") is None and timer.counters["depth_frame_missing"] == 1
    assert timer.seconds["depth_read"] > 0  # read outside any timed stage: a stage of its own
    with timer.stage("lift"):
        FrameDepth(0, reader, timer, boxes)("a")
    assert timer.seconds["lift.depth_read"] > 0
    for r in readers.values():
        r.close()
