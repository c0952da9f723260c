"""The per-frame time budget and the test-run estimate of ``track --profile`` (mtmc3d.core.timing)."""

from __future__ import annotations

import pytest

from mtmc3d.core.timing import budget, estimate_run


@pytest.mark.parametrize("timings, expected", [
    ({}, []),
    ({"ms_per_frame": {"perception": 2.0, "perception.video": 1.5, "sct": 3.0, "lift": 10.0, "lift.depth_read": 4.0},
      "worker": {"ms_per_frame": {}}},
     [("perception (detections + below)", "main", 2.0), ("  of which decode video", "main", 1.5),
      ("decode depth", "main", 4.0),
      ("single-camera tracking", "main", 3.0), ("3D boxes (lift, without depth)", "main", 6.0)]),
    ({"ms_per_frame": {"sct": 3.0, "wait_ahead": 0.5, "lift": 8.0},
      "worker": {"ms_per_frame": {"ahead": 9.0, "ahead.perception": 5.0, "ahead.video": 4.0, "ahead.depth": 4.0}}},
     [("perception (detections + below)", "worker", 5.0), ("  of which decode video", "worker", 4.0),
      ("decode depth ahead", "worker", 4.0), ("single-camera tracking", "main", 3.0),
      ("3D boxes (lift, without depth)", "main", 8.0), ("waiting for the worker", "main", 0.5)]),
    ({"ms_per_frame": {"observe": 9.0, "observe.depth_read": 4.0, "lift": 6.0, "lift.depth_read": 1.0}},
     [("decode depth", "main", 5.0), ("depth positions (observe, without depth)", "main", 5.0),
      ("3D boxes (lift, without depth)", "main", 5.0)]),
])
def test_budget_lists_each_item_once_where_it_ran(timings: dict, expected: list) -> None:
    assert budget(timings) == expected


def test_estimate_run_by_hand() -> None:
    # 6 cameras at 50 ms wall / 80 ms CPU per frame -> 12 cameras x 9000 frames: 900 s wall, 1440 s CPU a scene
    got = {c.machines: c for c in estimate_run(50.0, 80.0, 6, cores=2, machines=(1, 12, 23))}
    assert got[1].scenes_per_machine == 23 and got[1].hours == pytest.approx(12 * 1440 / 3600)  # 12 waves
    assert got[12].scenes_per_machine == 2 and got[12].hours == pytest.approx(1440 / 3600)  # one wave of 2
    assert got[23].scenes_per_machine == 1 and got[23].hours == pytest.approx(900 / 3600)  # alone, wall speed
    assert estimate_run(50.0, 80.0, 6, scenes=0, machines=(1,))[0].hours == 0
    # measured on a loaded machine (wall > CPU): a scene alone costs at most its CPU time
    assert estimate_run(200.0, 80.0, 6, machines=(23,))[0].hours == pytest.approx(1440 / 3600)
