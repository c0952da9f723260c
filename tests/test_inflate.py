"""Inflate backends (:mod:`mtmc3d.io.inflate`): the same bytes as zlib, the fallback when packages are missing,
and depth reads / tracking outputs that do not depend on the backend."""

from __future__ import annotations

import sys
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mtmc3d.core.errors import ConfigError
from mtmc3d.io import inflate
from mtmc3d.io.depth import DepthReader, chunk_rects

INSTALLED = inflate.available()


def _payloads() -> dict[str, bytes]:
    rng = np.random.default_rng(1)
    smooth = (np.arange(64 * 80, dtype=np.uint16) // 7).tobytes()
    noisy = rng.integers(0, 3000, 64 * 80).astype(np.uint16).tobytes()
    return {"empty": b"", "smooth": smooth, "noisy": noisy, "zeros": bytes(40000)}


@pytest.mark.parametrize("backend", inflate.BACKENDS)
@pytest.mark.parametrize("level", [1, 4, 9])
def test_backend_returns_zlibs_bytes(backend: str, level: int) -> None:
    if backend not in INSTALLED:
        pytest.skip(f"{backend} not installed")
    name, fn = inflate.resolve(backend)
    assert name == backend
    for key, data in _payloads().items():
        assert fn(zlib.compress(data, level), len(data)) == data, key


@pytest.mark.parametrize("backend", inflate.BACKENDS)
def test_backend_rejects_a_corrupt_stream(backend: str) -> None:
    if backend not in INSTALLED:
        pytest.skip(f"{backend} not installed")
    _, fn = inflate.resolve(backend)
    bad = bytearray(zlib.compress(_payloads()["noisy"]))
    bad[len(bad) // 2] ^= 0xFF
    bad[-1] ^= 0xFF  # the adler32 check fails even where the damaged stream still inflates
    with pytest.raises(inflate.INFLATE_ERRORS):
        fn(bytes(bad), 64 * 80 * 2)


def test_auto_falls_back_to_zlib_without_the_packages(monkeypatch: pytest.MonkeyPatch) -> None:
    for mod in ("zlib_ng", "deflate", "isal"):
        monkeypatch.setitem(sys.modules, mod, None)  # import raises ImportError
    assert inflate.available() == ["zlib"]
    name, fn = inflate.resolve("auto")
    assert name == "zlib"
    data = _payloads()["noisy"]
    assert fn(zlib.compress(data), len(data)) == data
    with pytest.raises(ConfigError, match="pip install zlib-ng"):
        inflate.resolve("zlib-ng")


def test_auto_picks_by_ratio_else_the_first_installed_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ConfigError, match="expected one of"):
        inflate.resolve("gzip")
    if not {"zlib-ng", "libdeflate"} <= set(INSTALLED):
        assert inflate.resolve("auto")[0] == INSTALLED[0]
        return
    assert inflate.resolve("auto")[0] == "zlib-ng/libdeflate"
    monkeypatch.setitem(sys.modules, "deflate", None)  # without libdeflate: the first installed alone
    assert inflate.resolve("auto")[0] == "zlib-ng"


@pytest.mark.skipif(not {"zlib-ng", "libdeflate"} <= set(INSTALLED), reason="zlib-ng and libdeflate needed")
def test_auto_sends_each_stream_by_its_size(monkeypatch: pytest.MonkeyPatch) -> None:
    """Streams longer than LIBDEFLATE_ABOVE of the chunk go to libdeflate, shorter ones to zlib-ng; the bytes
    are zlib's either way."""
    seen: list[str] = []

    def recording(name: str, make: Callable[[], inflate.Inflate]) -> Callable[[], inflate.Inflate]:
        def made() -> inflate.Inflate:
            fn = make()
            return lambda data, size: (seen.append(name), fn(data, size))[1]
        return made

    monkeypatch.setattr(inflate, "_zlib_ng", recording("zlib-ng", inflate._zlib_ng))
    monkeypatch.setattr(inflate, "_libdeflate", recording("libdeflate", inflate._libdeflate))
    _, fn = inflate.resolve("auto")
    payloads = _payloads()
    for key, want in (("smooth", "zlib-ng"), ("zeros", "zlib-ng"), ("noisy", "libdeflate")):
        data = payloads[key]
        stream = zlib.compress(data, 4)
        assert (len(stream) > inflate.LIBDEFLATE_ABOVE * len(data)) == (want == "libdeflate")
        seen.clear()
        assert fn(stream, len(data)) == data
        assert seen == [want], key


def _depth_files(tmp: Path) -> dict[str, Path]:
    """One frame per filter pipeline the raw-chunk path decodes (deflate, shuffle + deflate), with realistic
    sensor depth and a chunk that was never written."""
    import h5py

    from mtmc3d.io.depth import depth_dataset_name
    from mtmc3d.sim.sensor import sensor_depth, texture_field

    rng = np.random.default_rng(5)
    clean = np.broadcast_to(np.linspace(2000, 30000, 150, dtype=np.float64), (100, 150)).round().astype(np.uint16)
    frame = sensor_depth(clean.copy(), rng, noise=0.002, quant_rel=0.001, texture=texture_field((100, 150), 2.0, rng))
    frame[rng.random(frame.shape) < 0.05] = 0
    out = {}
    for key, kw in (("gzip", {"compression": "gzip"}), ("shuffle", {"compression": "gzip", "shuffle": True})):
        p = tmp / f"{key}.h5"
        with h5py.File(p, "w") as f:
            ds = f.create_dataset(depth_dataset_name(0), shape=frame.shape, dtype=np.uint16, chunks=(32, 32), **kw)
            ds[:, :100] = frame[:, :100]  # the last column of chunks stays unallocated (fill value 0)
        out[key] = p
    return out


@pytest.mark.parametrize("kind", ["gzip", "shuffle"])
def test_region_reads_do_not_depend_on_the_backend(tmp_path: Path, kind: str) -> None:
    path = _depth_files(tmp_path)[kind]
    boxes = np.array([[3.2, 4.7, 20.1, 30.0], [30.5, 30.5, 149.0, 65.2], [0.0, 80.0, 150.0, 100.0]])
    with DepthReader(path) as r:
        full = r.read(0)  # h5py's own decoding
        ref = r.read_regions(0, boxes)
        cov = np.zeros(full.shape, dtype=bool)
        for x0, y0, x1, y1 in chunk_rects(boxes, full.shape, r._dataset(0).chunks).tolist():
            cov[y0:y1, x0:x1] = True
    got = ~np.isnan(ref)
    assert np.isfinite(full[cov]).mean() > 0.5 and got.sum() > 2000  # the test reads real values, not only NaN
    np.testing.assert_array_equal(ref[got], full[got])
    assert np.isnan(ref[~cov]).all()
    for backend in INSTALLED:
        with DepthReader(path, inflate=backend) as r:
            assert r.inflate_backend == backend
            part = r.read_regions(0, boxes)
        np.testing.assert_array_equal(part.view(np.uint32), ref.view(np.uint32))


@pytest.mark.slow
def test_tracking_output_does_not_depend_on_the_backend(tmp_path: Path) -> None:
    """A tiny simulated scene with AIC25-like sensor depth (texture, noise, quantisation), tracked with every
    installed backend and with plain zlib: the same submission bytes."""
    from mtmc3d.config import PipelineConfig
    from mtmc3d.pipeline import track_scene
    from mtmc3d.sim.generate import generate_scene, preset_config

    scene = generate_scene(tmp_path / "scene_004", preset_config(
        "tiny", num_frames=6, video=False, masks=False, keypoints=False, seed=4, depth_noise=0.002,
        depth_quant_rel=0.001, depth_texture_mm=2.0))
    out = {}
    for backend in ["zlib", *INSTALLED]:
        path = tmp_path / f"{backend}.txt"
        s = track_scene(PipelineConfig().with_overrides({"run.inflate": backend}), scene, path, scene_id=4,
                        progress=False)
        assert s.inputs["inflate"] == backend
        out[backend] = path.read_bytes()
    assert out["zlib"] and all(v == out["zlib"] for v in out.values())
