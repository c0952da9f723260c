"""How long training GT objects keep moving unseen before / after the views (mtmc3d.lift.unseen), learned into
the priors (unseen_move_seconds) and saved."""

from __future__ import annotations

import numpy as np

from mtmc3d.core.types import Boxes3D
from mtmc3d.io.ground_truth import GTFrame, write_ground_truth
from mtmc3d.lift.priors import ClassPriors, learn_priors
from mtmc3d.lift.unseen import UnseenMoves


def _walks(n_frames: int = 200):
    """Per frame (ids, xy, seen): object 1 stands unseen for 50 frames, walks unseen, is seen from frame 80 on;
    object 2 is seen to frame 99, walks on unseen for 60 frames and stands unseen; object 3 is seen on every frame;
    object 4 is unseen, then seen while still (a zero-length entry: not counted)."""
    for f in range(n_frames):
        x1 = 0.03 * min(max(f - 50, 0), 1000)
        x2 = 5.0 + 0.03 * min(max(f - 99, 0), 60)
        ids = np.array([1, 2, 3, 4], dtype=np.int64)
        xy = np.array([[x1, 0.0], [x2, 2.0], [0.03 * f, 4.0], [9.0, 9.0]])
        seen = np.array([f >= 80, f <= 99, True, f >= 20])
        yield f, ids, xy, seen


def test_entry_and_exit_moves_are_counted_and_still_ones_are_not() -> None:
    m = UnseenMoves(fps=30.0)
    assert np.isnan(m.seconds())
    for f, ids, xy, seen in _walks():
        m.add(f, ids, xy, seen)
    # object 1's entry: unseen away from where it stood on frames 51-79; object 4 came into view standing
    assert m._runs == [29]
    assert m.seconds() == np.median([29, 60]) / 30.0  # with object 2's exit: frames 100-159


def test_a_gap_between_sightings_is_no_exit() -> None:
    m = UnseenMoves(fps=30.0)
    for f in range(100):
        m.add(f, np.array([1]), np.array([[0.03 * f, 0.0]]), np.array([not 40 <= f < 60]))
    assert np.isnan(m.seconds())


def test_priors_learn_and_round_trip_the_unseen_moves(tmp_path) -> None:
    def frames():
        for f, ids, xy, seen in _walks():
            n = ids.size
            b = Boxes3D(centre=np.column_stack([xy, np.full(n, 0.9)]), size=np.tile([0.6, 0.46, 1.8], (n, 1)),
                        yaw=np.zeros(n), class_id=np.zeros(n, dtype=np.int64), track_id=ids)
            vis = {"Camera": (ids[seen], np.tile([10.0, 10.0, 20.0, 40.0], (int(seen.sum()), 1)))}
            yield f, GTFrame(b, vis)

    gt = tmp_path / "ground_truth.json"
    write_ground_truth(gt, frames())
    p = learn_priors([gt])
    assert p.unseen_move_seconds == 44.5 / 30 and 0 < p.unseen_fraction < 1
    p.save(tmp_path / "p.json")
    assert ClassPriors.load(tmp_path / "p.json").unseen_move_seconds == 44.5 / 30
    assert np.isnan(ClassPriors.default().unseen_move_seconds)
    assert "unseen_move_seconds" not in ClassPriors.default().to_json()


def test_unseen_rows_without_moves_learn_zero_and_old_files_are_told_to_relearn(tmp_path) -> None:
    import warnings

    import pytest

    from mtmc3d.config import PipelineConfig
    from mtmc3d.refine.refiner import refine_from_pipeline_config

    def frames():  # object 1 seen on every frame, object 2 never: unseen rows, no move into the views
        for f in range(40):
            ids = np.array([1, 2], dtype=np.int64)
            b = Boxes3D(centre=np.array([[1.0, 1.0, 0.9], [5.0, 5.0, 0.9]]), size=np.tile([0.6, 0.46, 1.8], (2, 1)),
                        yaw=np.zeros(2), class_id=np.zeros(2, dtype=np.int64), track_id=ids)
            yield f, GTFrame(b, {"Camera": (ids[:1], np.array([[10.0, 10.0, 20.0, 40.0]]))})

    gt = tmp_path / "ground_truth.json"
    write_ground_truth(gt, frames())
    p = learn_priors([gt])
    assert p.unseen_fraction == 0.5 and p.unseen_move_seconds == 0.0
    # a priors file of before the field (unseen objects kept, no unseen_move_seconds): refine says to re-learn
    from dataclasses import replace

    from scene_factory import make_scene

    root = make_scene(tmp_path / "scene", frames=1)
    sub = tmp_path / "sub.txt"
    sub.write_text("1 0 1 0 1.0 1.0 0.9 0.6 0.46 1.8 0.0\n")
    with pytest.warns(UserWarning, match="re-run `mtmc3d priors`"):
        refine_from_pipeline_config(sub, tmp_path / "r.txt", root, PipelineConfig(),
                                    priors=replace(p, unseen_move_seconds=float("nan")))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        refine_from_pipeline_config(sub, tmp_path / "r.txt", root, PipelineConfig(), priors=p)
