"""The offline pass's identity steps (issue 19, round 2): ids alternating frame by frame and duplicate tracks on
one object merged; tracks cut where they jump onto another object."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtmc3d.io.submission import BoxTable, read_submission, write_submission
from mtmc3d.refine.config import RefineConfig
from mtmc3d.refine.merge import PathStats, Reassignment, fetch, overlapping_pairs
from mtmc3d.refine.refiner import refine_submission
from mtmc3d.refine.store import Track
from scene_factory import three_cameras

NOISE = 0.03


def _table(rows: list[tuple[int, int, float, float]], seed: int = 0) -> BoxTable:
    """rows of (object id, frame, x, y) -> person boxes of scene 5 with centre noise of NOISE metres."""
    a = np.array(rows, dtype=np.float64).reshape(-1, 4)
    n = len(a)
    rng = np.random.default_rng(seed)
    xy = a[:, 2:4] + rng.normal(size=(n, 2)) * NOISE
    centre = np.column_stack([xy, np.full(n, 0.9)])
    return BoxTable(np.full(n, 5), np.zeros(n, int), a[:, 0].astype(int), a[:, 1].astype(int), centre,
                    np.tile([0.6, 0.46, 1.8], (n, 1)), np.zeros(n)).sorted()


def _walker(frames: range, x0: float, vx: float, y: float) -> dict[int, tuple[float, float]]:
    return {f: (x0 + vx * (f - frames.start) / 30.0, y) for f in frames}


@pytest.fixture
def cams():
    return {c.id: c for c in three_cameras()}


def _scene(tmp_path: Path) -> Path:
    """Person P walks 0..119 on y = 4 under id 1, except frames 40..70 where ids 1 and 2 alternate on it (2 on the
    odd frames); id 2 then follows someone else 71..119 at y = 5.6..6.6 (the online run kept the id).
    Person Q (id 3) walks 0..119 on y = 4.8, 0.8 m beside P (a distinct object: nothing of it may move).
    Id 4 duplicates id 1 on frames 90..109 (0.05 m off). Four still corner objects give the floor's hull."""
    p = _walker(range(0, 120), 2.0, 0.6, 4.0)
    rows = []
    for f, (x, y) in p.items():
        alt = 40 <= f <= 70 and f % 2 == 1
        rows.append((2 if alt else 1, f, x, y))
    off = _walker(range(71, 120), p[71][0], 0.3, 4.0)
    rows += [(2, f, x, 5.6 + 1.0 * (f - 71) / 48) for f, (x, _) in off.items()]
    rows += [(3, f, x, 4.8) for f, (x, _) in _walker(range(0, 120), 2.0, 0.6, 4.8).items()]
    rows += [(4, f, p[f][0] + 0.05, p[f][1]) for f in range(90, 110)]
    for k, (x, y) in enumerate([(0, 0), (10, 0), (10, 8), (0, 8)]):
        rows += [(10 + k, f, x, y) for f in range(120)]
    sub = tmp_path / "sub.txt"
    write_submission(sub, _table(rows))
    return sub


def test_alternating_ids_and_duplicates_are_merged(tmp_path: Path, cams) -> None:
    sub = _scene(tmp_path)
    cfg = RefineConfig(relink=False, head=False, fill=False, hold_unseen=False)
    out = tmp_path / "m.txt"
    s = refine_submission(sub, out, cameras=cams, config=cfg)
    t = read_submission(out)
    one = t.frame[t.object_id == 1]
    # P is id 1 on every frame; id 2 keeps only its own walk off; Q untouched; the duplicate id 4 is gone
    assert one.tolist() == list(range(120))
    assert t.frame[t.object_id == 2].min() == 71
    assert len(t.frame[t.object_id == 3]) == 120
    assert 4 not in set(t.object_id.tolist())
    assert s.merged_rows == 15 and s.duplicate_rows == 20 and s.emptied == 1 and s.cuts == 0
    assert 0.05 < s.learned["merge_bound"][0] <= 0.23 + 1e-9  # min(2 x residual spread, half the 0.46 m side)
    # switched off, the ids alternate as the online run wrote them
    s = refine_submission(sub, out, cameras=cams, config=RefineConfig(merge=False, relink=False, head=False,
                                                                      fill=False, hold_unseen=False))
    t = read_submission(out)
    assert s.merged_rows == 0 and len(t.frame[t.object_id == 1]) == 120 - 15
    # deterministic
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    refine_submission(sub, a, cameras=cams, config=cfg)
    refine_submission(sub, b, cameras=cams, config=cfg)
    assert a.read_bytes() == b.read_bytes()


def test_fetch_prefers_the_better_evidenced_row() -> None:
    def track(i: int, frames: list[int], x: float, observed: bool) -> Track:
        n = len(frames)
        return Track(i, 0, np.asarray(frames), np.tile([x, 0.0, 0.9], (n, 1)), np.ones((n, 3)), np.zeros(n),
                     np.full(n, observed), np.ones(n, np.int64), np.zeros(n, np.int64), np.ones(n))

    tracks = {1: track(1, [0, 1, 2], 1.0, False), 2: track(2, [1, 2, 3], 2.0, True)}
    re = Reassignment()
    re.move(2, np.array([1, 3]), 1, "merged")
    t = fetch(tracks.__getitem__, [1], re, 0)
    # frame 1: 2's observed row replaces 1's coasted one; frame 2 stays 1's (2's row there was not moved)
    assert t.frame.tolist() == [0, 1, 2, 3] and t.centre[:, 0].tolist() == [1.0, 2.0, 1.0, 2.0]
    rest = fetch(tracks.__getitem__, [2], re, 0)
    assert rest.frame.tolist() == [2]


def test_pairs_and_bounds() -> None:
    cls = np.array([0, 0, 1, 0])
    first, last = np.array([0, 50, 0, 200]), np.array([100, 150, 100, 300])
    lo = np.array([[0, 0], [0.5, 0], [0, 0], [0, 0]], float)
    hi = lo + 1.0
    a, b = overlapping_pairs(cls, first, last, lo, hi, np.full(6, 0.2), 10)
    assert list(zip(a.tolist(), b.tolist(), strict=True)) == [(0, 1)]  # 2 is another class, 3 starts after both end
    st = PathStats()
    st.add(0, np.full(100, 0.05), np.tile([0.6, 0.46, 1.8], (10, 1)))
    st.add(1, np.full(100, 0.5), np.tile([1.2, 2.0, 2.5], (10, 1)))
    bd = st.bounds()
    assert bd[0] == pytest.approx(0.11, abs=0.011) and bd[1] == pytest.approx(0.6)  # capped at half of 1.2 m
    assert bd[2] == 0.0


def test_jumps_need_agreeing_rows_on_both_sides() -> None:
    from mtmc3d.refine.refiner import jumps

    f = np.arange(20)
    xy = np.zeros((20, 2))
    xy[10:, 0] = 2.0          # the track lands on another object 2 m away at frame 10 and stays there
    xy[4, 1] = 3.0            # a single outlying row at frame 4: no jump
    assert jumps(f, xy, 0.05, 0.5).tolist() == [10]
    assert jumps(f, xy, 0.05, 2.5).size == 0        # within the bound
    assert jumps(f[:3], xy[:3], 0.05, 0.5).size == 0


def test_split_cuts_a_swap_and_rejoins_what_nothing_else_takes(tmp_path: Path, cams) -> None:
    # id 1 follows P (y 4) for 0..59, then swaps onto R (y 6) for 60..119; id 2 follows R 0..57 and ends (P is
    # lost). After the cut, 1's second piece continues 2 (R): relinked
    rows = []
    for f in range(120):
        x = 2.0 + 0.6 * f / 30.0
        rows.append((1, f, x, 4.0 if f < 60 else 6.0))
        if f < 58:
            rows.append((2, f, x, 6.0))
    for k, (x, y) in enumerate([(0, 0), (10, 0), (10, 8), (0, 8)]):
        rows += [(10 + k, f, x, y) for f in range(120)]
    sub = tmp_path / "sub.txt"
    write_submission(sub, _table(rows))
    out = tmp_path / "o.txt"
    base = dict(head=False, fill=False, hold_unseen=False, merge=False)
    s = refine_submission(sub, out, cameras=cams, config=RefineConfig(split=True, split_strict=False, **base))
    t = read_submission(out)
    assert s.cuts == 1 and s.links == 1
    assert t.frame[t.object_id == 1].max() == 59                     # P's id ends where the swap was
    r = t.object_id == 2
    assert t.frame[r].min() == 0 and t.frame[r].max() == 119         # R keeps one id throughout
    # strict (the default): a cut end links only to its own other side, so here the two sides are joined back
    s = refine_submission(sub, out, cameras=cams, config=RefineConfig(split=True, **base))
    t = read_submission(out)
    assert s.links == 0 and s.rejoined == 1 and t.frame[t.object_id == 1].max() == 119
    # without the other track to continue, the two pieces are joined back
    rows = [r_ for r_ in rows if r_[0] != 2]
    write_submission(sub, _table(rows))
    s = refine_submission(sub, out, cameras=cams, config=RefineConfig(split=True, **base))
    assert s.cuts == 1 and s.rejoined == 1
    assert read_submission(out).frame[read_submission(out).object_id == 1].tolist() == list(range(120))
