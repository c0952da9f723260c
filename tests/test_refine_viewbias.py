"""The offline pass's view bias (mtmc3d.refine.viewbias): one-camera boxes pulled along the camera's ray are
learned from the rows of several cameras around them and moved back."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mtmc3d.io.submission import BoxTable, read_submission, write_submission
from mtmc3d.refine.config import RefineConfig
from mtmc3d.refine.refiner import refine_submission
from mtmc3d.refine.store import Track
from mtmc3d.refine.viewbias import BIN, ViewBias
from scene_factory import three_cameras

BIAS = 0.12  # metres, away from the camera


@pytest.fixture
def cams():
    return {c.id: c for c in three_cameras()}


def _truth(n: int, x0: float = 3.0, y: float = 4.0, vx: float = 0.6) -> np.ndarray:
    return np.column_stack([x0 + vx * np.arange(n) / 30.0, np.full(n, y)])


def _biased(cams, truth: np.ndarray, single: np.ndarray, bias: float = BIAS) -> np.ndarray:
    """Floor positions: the truth, moved ``bias`` along the ray from camera 0 on the ``single`` rows."""
    c0 = np.asarray(cams["Camera"].centre)[:2]
    xy = truth.copy()
    ray = truth[single] - c0
    xy[single] += bias * ray / np.linalg.norm(ray, axis=1, keepdims=True)
    return xy


def _track(xy: np.ndarray, single: np.ndarray, cls: int = 0, observed: np.ndarray | None = None) -> Track:
    n = xy.shape[0]
    obs = np.ones(n, dtype=bool) if observed is None else observed
    views = np.where(single, 1, 2)
    mask = np.where(single, 0b001, 0b011)
    return Track(1, cls, np.arange(n), np.column_stack([xy, np.full(n, 0.9)]), np.tile([0.6, 0.46, 1.8], (n, 1)),
                 np.zeros(n), obs, views.astype(np.int64), mask.astype(np.int64), np.ones(n))


def _blocks(n: int, period: int = 10, single_len: int = 4) -> np.ndarray:
    """Rows of one camera alone in blocks of ``single_len`` every ``period`` frames."""
    return (np.arange(n) % period) >= period - single_len


@pytest.mark.parametrize("case, expect", [
    ("blocks", BIAS),            # bracketed one-camera rows: their bias is learned
    ("empty", 0.0),              # a track without rows
    ("no_multi", 0.0),           # one camera alone throughout: nothing to compare with
    ("far_apart", 0.0),          # one-camera runs longer than the window: no reference
    ("coasted", 0.0),            # the one-camera rows were coasted, not observed
    ("few", 0.0),                # fewer rows than min_samples
])
def test_bias_is_learned_and_moved_back(cams, case: str, expect: float) -> None:
    n = {"empty": 0, "few": 20}.get(case, 200)
    single = {"no_multi": np.ones(n, bool), "far_apart": (np.arange(n) // 50) % 2 == 1}.get(case, _blocks(n))
    truth = _truth(n)
    xy = _biased(cams, truth, single)
    obs = ~single if case == "coasted" else None
    vb = ViewBias(cams, ("Camera", "Camera_01", "Camera_02"), window=10)
    t = _track(xy, single, observed=obs)
    vb.add(t)
    b = vb.bias()
    assert b[0] == pytest.approx(expect, abs=BIN) and np.all(b[1:] == 0)
    fixed = vb.apply(t)
    if expect:
        assert np.allclose(fixed.centre[:, :2], truth, atol=2 * BIN)
        assert np.array_equal(fixed.centre[~single], t.centre[~single])  # rows of several cameras untouched
    else:
        assert np.array_equal(fixed.centre, t.centre)


def test_rows_without_a_ray_do_not_count(cams) -> None:
    """Rows of a camera the calibration lacks, or with a NaN centre, add nothing to the histogram (they would
    land in the 0 m or the -1 m bin); a track of an unknown class is skipped."""
    n = 200
    single = _blocks(n)
    xy = _biased(cams, _truth(n), single)
    xy[single & (np.arange(n) % 20 < 10)] = np.nan
    vb = ViewBias({k: v for k, v in cams.items() if k != "Camera"}, ("Camera", "Camera_01", "Camera_02"),
                  window=10)
    vb.add(_track(xy, single))
    assert vb.hist.sum() == 0
    full = ViewBias(cams, ("Camera", "Camera_01", "Camera_02"), window=10)
    full.add(_track(xy, single))
    assert 0 < full.hist.sum() < int(single.sum())  # the NaN rows are left out
    full.add(_track(xy, single, cls=-1))
    assert full.hist[5].sum() == 0


def _write(tmp_path: Path, cams, xy: np.ndarray, single: np.ndarray) -> tuple[Path, Path]:
    n = xy.shape[0]
    table = BoxTable(np.full(n, 5), np.zeros(n, int), np.ones(n, int), np.arange(n),
                     np.column_stack([xy, np.full(n, 0.9)]), np.tile([0.6, 0.46, 1.8], (n, 1)), np.zeros(n))
    sub = tmp_path / "sub.txt"
    write_submission(sub, table)
    ev = tmp_path / "sub.txt.evidence"
    lines = ["# mtmc3d evidence 1 cameras=Camera,Camera_01,Camera_02"]
    lines += [f"{f} 1 0 1 {1 if s else 2} {1 if s else 3} 0.9" for f, s in zip(range(n), single, strict=True)]
    ev.write_text("\n".join(lines) + "\n")
    return sub, ev


def test_refine_takes_the_view_bias_out(tmp_path: Path, cams) -> None:
    n = 240
    single = _blocks(n, 12, 5)
    truth = _truth(n)
    sub, ev = _write(tmp_path, cams, _biased(cams, truth, single), single)
    base = RefineConfig(smooth=False, smooth_yaw=False, head=False, fill=False, merge=False, relink=False)
    errs = {}
    for on in (False, True):
        out = tmp_path / f"out{on}.txt"
        cfg = dataclasses.replace(base, view_bias=on)
        s = refine_submission(sub, out, cameras=cams, config=cfg, evidence=ev)
        t = read_submission(out).sorted()
        errs[on] = np.linalg.norm(t.centre[:, :2] - truth[t.frame], axis=1).max()
        assert s.learned["view_bias"][0] == pytest.approx(BIAS if on else 0.0, abs=BIN)
    assert errs[False] > 0.9 * BIAS and errs[True] < 2 * BIN
    # same input, same bytes
    again = tmp_path / "again.txt"
    refine_submission(sub, again, cameras=cams, config=RefineConfig(), evidence=ev)
    once = tmp_path / "once.txt"
    refine_submission(sub, once, cameras=cams, config=RefineConfig(), evidence=ev)
    assert again.read_bytes() == once.read_bytes()
