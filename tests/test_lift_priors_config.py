"""LiftConfig declarations, ClassPriors (defaults, JSON round trip, learning from GT) and `mtmc3d priors`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mtmc3d.cli import main
from mtmc3d.core.angles import wrap_angle
from mtmc3d.core.errors import ConfigError, SceneFormatError
from mtmc3d.core.types import CLASSES, NUM_CLASSES, Boxes3D
from mtmc3d.lift.config import LiftConfig
from mtmc3d.lift.priors import (
    DEFAULT_HEADING_AXIS,
    ClassPriors,
    consistent_default_axis,
    learn_priors,
    learn_priors_from_frames,
)


def test_config_defaults_are_the_papers():
    c = LiftConfig()
    assert (c.mode, c.yaw_refine, c.segmenter) == ("late", True, "depth")
    assert (c.min_samples, c.alpha_lower, c.alpha_upper, c.percentile_low, c.percentile_high) == (50, 0.7, 1.5, 5, 95)
    assert (c.fusion_ioa, c.yaw_interval, c.yaw_min_displacement, c.erosion_kernel) == (0.1, 10, 0.15, 3)
    assert len(c.eps) == NUM_CLASSES
    vol = np.array([cl.volume for cl in CLASSES])
    # larger eps for smaller classes: eps is non-increasing in class volume
    order = np.argsort(vol)
    assert np.all(np.diff(np.array(c.eps)[order]) <= 0)


@pytest.mark.parametrize("kw, match", [
    ({"mode": "early"}, "lift.mode"), ({"segmenter": "magic"}, "lift.segmenter"), ({"min_samples": 0}, "min_samples"),
    ({"eps": (0.1, 0.2)}, "lift.eps"), ({"eps": (0.1, 0.2, 0.3, 0.1, 0.1, -1.0)}, r"lift.eps\[5\]"),
    ({"fusion_ioa": 1.5}, "fusion_ioa"), ({"alpha_upper": 0.5}, "alpha_upper"), ({"erosion_kernel": 0}, "erosion"),
])
def test_config_rejects_bad_values(kw, match):
    with pytest.raises(ConfigError, match=match):
        LiftConfig(**kw)


def test_default_priors_and_json_round_trip(tmp_path):
    d = ClassPriors.default()
    np.testing.assert_allclose(d.size[1], CLASSES[1].size)
    assert d.volume[3] == pytest.approx(1.43 * 0.65 * 0.21)
    path = tmp_path / "p.json"
    d.save(path)
    back = ClassPriors.load(path)
    np.testing.assert_array_equal(back.size, d.size)
    assert back.heading_axis == d.heading_axis
    # missing classes keep defaults; broken files raise naming the file
    path.write_text(json.dumps({"format": "mtmc3d-priors/1", "classes": {"Forklift": {
        "size": [1, 2, 3], "volume": 6.0, "yaw_offset": 1.2, "heading_axis": "y"}}}))
    p = ClassPriors.load(path)
    assert p.size[1].tolist() == [1, 2, 3] and p.heading_axis[1] == "y" and p.size[0].tolist() == d.size[0].tolist()
    for bad in ("{", json.dumps({"format": "x"}), json.dumps({"format": "mtmc3d-priors/1", "classes": {"Cat": {}}}),
                json.dumps({"format": "mtmc3d-priors/1", "classes": {"Person": {"size": [1, 2]}}}),
                json.dumps({"format": "mtmc3d-priors/1", "classes": {"Person": {"size": [1, 2, -3], "volume": 1}}})):
        path.write_text(bad)
        with pytest.raises(SceneFormatError, match="p.json"):
            ClassPriors.load(path)


def _gt_frames(n_frames: int = 60) -> list[tuple[int, Boxes3D]]:
    """A forklift (offset -pi/2: heading along local Y) driving a circle, a person (offset 0) walking along
    +y, a transporter standing still (no heading samples)."""
    frames = []
    for f in range(n_frames):
        a = 0.02 * f
        fx, fy = 5 * np.cos(a), 5 * np.sin(a)
        heading_f = a + np.pi / 2
        frames.append((f, Boxes3D(
            centre=[[fx, fy, 1.3], [0.0, 0.04 * f, 0.9], [3.0, 3.0, 0.1]],
            size=[[1.2, 2.0, 2.6], [0.6 + 0.002 * f, 0.5, 1.8], [1.4, 0.7, 0.2]],
            yaw=[wrap_angle(heading_f - np.pi / 2 + np.pi * (f % 2)), np.pi / 2, 0.3],  # forklift yaw +-pi noise
            class_id=[1, 0, 3], track_id=[10, 11, 12])))
    return frames


def test_learn_priors_from_frames():
    p = learn_priors_from_frames(_gt_frames())
    assert p.samples[1] == 60 and p.samples[2] == 0
    np.testing.assert_allclose(p.size[1], [1.2, 2.0, 2.6])
    assert p.size[0, 0] == pytest.approx(0.6 + 0.002 * 29.5)
    assert p.volume[3] == pytest.approx(1.4 * 0.7 * 0.2)
    assert abs(wrap_angle(2 * (p.yaw_offset[1] + np.pi / 2))) < 0.05  # -pi/2 modulo pi
    assert p.heading_axis[1] == "y" and p.heading_axis[0] == "x"
    assert abs(p.yaw_offset[0]) < 1e-9
    assert p.heading_samples[3] == 0 and p.yaw_offset[3] == 0.0  # never moved: the table's axis (x)
    np.testing.assert_allclose(p.size[2], CLASSES[2].size)  # absent class: default
    empty = learn_priors_from_frames([])
    np.testing.assert_array_equal(empty.size, ClassPriors.default().size)


def test_learn_priors_from_files_and_cli(tmp_path, capsys):
    from mtmc3d.io.ground_truth import GTFrame, write_ground_truth

    gt = tmp_path / "scene" / "ground_truth.json"
    gt.parent.mkdir()
    write_ground_truth(gt, ((f, GTFrame(b)) for f, b in _gt_frames()))
    p = learn_priors([gt])
    ref = learn_priors_from_frames(_gt_frames())
    np.testing.assert_allclose(p.size, ref.size, atol=1e-3)
    np.testing.assert_allclose(p.yaw_offset, ref.yaw_offset, atol=1e-3)
    # the same file twice: ids kept apart, so the sample counts double and the means stay
    p2 = learn_priors([gt, gt])
    assert p2.samples[1] == 120 and p2.heading_samples[1] == 2 * p.heading_samples[1]
    out = tmp_path / "priors.json"
    assert main(["priors", str(gt.parent), "-o", str(out)]) == 0
    assert "Forklift" in capsys.readouterr().out
    np.testing.assert_allclose(ClassPriors.load(out).size, p.size)
    assert main(["priors", str(tmp_path / "missing.json"), "-o", str(out)]) == 2


def test_default_offsets_are_consistent_with_the_default_sizes():
    """The built-in heading axis of each class puts the table's sides along the direction of travel as the
    table does (Forklift: long side l along the heading -> offset -pi/2; Transporter: long side w -> 0)."""
    d = ClassPriors.default()
    assert d.heading_axis[1] == "y" and d.yaw_offset[1] == pytest.approx(-np.pi / 2)
    assert d.heading_axis[3] == "x" and d.yaw_offset[3] == 0.0


@pytest.mark.parametrize("size_forklift, axis", [
    ([1.2, 2.0, 2.6], "y"),   # the table's order (w < l): heading along l = local Y
    ([2.0, 1.2, 2.6], "x"),   # transposed (GT with heading along local X): heading along w = local X
    ([1.5, 1.45, 2.6], "y"),  # nearly square: keep the table's axis
])
def test_learned_sizes_without_headings_get_a_consistent_axis(size_forklift, axis):
    """A class whose GT never moves keeps a default offset, which must agree with its learned (w, l):
    else the class-mean box is 90 degrees off (footprint transposed)."""
    frames = [(f, Boxes3D(centre=[[1.0, 2.0, 1.3]], size=[size_forklift], yaw=[0.4], class_id=[1], track_id=[5]))
              for f in range(30)]
    p = learn_priors_from_frames(frames)
    assert p.heading_samples[1] == 0 and p.heading_axis[1] == axis
    assert p.yaw_offset[1] == pytest.approx(0.0 if axis == "x" else -np.pi / 2)
    assert consistent_default_axis(ClassPriors.default().size) == DEFAULT_HEADING_AXIS


def test_loading_a_file_with_unlearned_offsets_rederives_them(tmp_path):
    """Files written before the consistent defaults carry offset 0 for classes without heading samples."""
    path = tmp_path / "old.json"
    old = ClassPriors.default().to_json()
    for rec in old["classes"].values():
        rec["yaw_offset"], rec["heading_axis"] = 0.0, "x"
    old["classes"]["Person"].update(yaw_offset=1.5, heading_axis="y", heading_samples=40)  # learned: kept
    path.write_text(json.dumps(old))
    p = ClassPriors.load(path)
    assert p.yaw_offset[0] == 1.5
    assert p.heading_axis[1] == "y" and p.yaw_offset[1] == pytest.approx(-np.pi / 2)
    assert p.heading_axis[3] == "x"


def test_size_spread_is_learned_saved_and_marks_rigid_classes(tmp_path):
    from mtmc3d.core.types import Boxes3D
    from mtmc3d.lift.priors import ClassPriors, learn_priors_from_frames

    frames = []
    for f in range(3):  # persons vary in height, forklifts do not
        frames.append((f, Boxes3D(centre=[[0, 0, 1], [5, 5, 1]], size=[[0.6, 0.5, 1.6 + 0.2 * f], [1.2, 2.0, 2.5]],
                                  yaw=[0, 0], class_id=[0, 1], track_id=[1, 2])))
    p = learn_priors_from_frames(frames)
    np.testing.assert_allclose(p.size_std[1], 0.0, atol=1e-6)
    assert p.size_std[0, 2] == pytest.approx(np.std([1.6, 1.8, 2.0]))
    assert p.rigid(0.05).tolist() == [False, True, False, False, False, False]  # unseen classes: unknown
    p.save(tmp_path / "p.json")
    q = ClassPriors.load(tmp_path / "p.json")
    np.testing.assert_allclose(q.size_std[:2], p.size_std[:2], atol=1e-12)
    assert np.all(np.isnan(q.size_std[2:])) and q.rigid(0.05).tolist() == p.rigid(0.05).tolist()
    assert not ClassPriors.default().rigid(1.0).any()


def test_shape_ratios_are_learned_saved_and_mark_height_scaled_classes(tmp_path):
    from mtmc3d.core.types import Boxes3D
    from mtmc3d.lift.priors import ClassPriors, learn_priors_from_frames

    frames = []
    for f in range(4):  # persons scale with their height, NovaCarters' height varies alone, forklifts fixed
        h = 1.6 + 0.1 * f
        frames.append((f, Boxes3D(centre=[[0, 0, 1], [5, 5, 1], [9, 9, 0.2]],
                                  size=[[0.32 * h, 0.25 * h, h], [1.2, 2.0, 2.5], [0.7, 0.45, 0.4 + 0.05 * f]],
                                  yaw=[0, 0, 0], class_id=[0, 1, 2], track_id=[1, 2, 3])))
    p = learn_priors_from_frames(frames)
    np.testing.assert_allclose(p.shape_ratio[0], [0.32, 0.25], atol=1e-9)
    np.testing.assert_allclose(p.shape_ratio_std[0], 0.0, atol=1e-7)
    assert p.height_scaled().tolist() == [True, False, False, False, False, False]
    p.save(tmp_path / "p.json")
    q = ClassPriors.load(tmp_path / "p.json")
    np.testing.assert_allclose(q.shape_ratio[:3], p.shape_ratio[:3], atol=1e-12)
    assert q.height_scaled().tolist() == p.height_scaled().tolist()
    assert not ClassPriors.default().height_scaled().any()
    doc = json.loads((tmp_path / "p.json").read_text())
    del doc["classes"]["Person"]["shape_ratio"], doc["classes"]["Person"]["shape_ratio_std"]
    (tmp_path / "old.json").write_text(json.dumps(doc))  # a file written before the ratios were: unknown
    assert not ClassPriors.load(tmp_path / "old.json").height_scaled()[0]


def test_edge_offsets_round_trip_and_may_be_negative(tmp_path):
    from dataclasses import replace

    from mtmc3d.lift.priors import ClassPriors

    edge = np.full((NUM_CLASSES, 2), np.nan)
    edge[1] = (0.8, -0.7)
    p = replace(ClassPriors.default(), edge_offset=edge)
    p.save(tmp_path / "p.json")
    q = ClassPriors.load(tmp_path / "p.json")
    np.testing.assert_allclose(q.edge_offset[1], [0.8, -0.7])
    assert np.isnan(q.edge_offset[[0, 2, 3, 4, 5]]).all()
    edge[2] = (0.3, np.nan)  # a foot offset learned, no top (every top cut): the foot one is kept
    replace(ClassPriors.default(), edge_offset=edge).save(tmp_path / "half.json")
    half = ClassPriors.load(tmp_path / "half.json")
    assert half.edge_offset[2, 0] == pytest.approx(0.3) and np.isnan(half.edge_offset[2, 1])
    with pytest.raises(ValueError, match="edge_offset"):
        replace(ClassPriors.default(), edge_offset=np.zeros((2, 2)))


def test_turn_rate_is_learned_from_objects_turning_in_place_and_round_trips(tmp_path):
    from dataclasses import replace

    frames = []
    for f in range(40):  # a person turning in place at 0.1 rad/frame for 20 frames, then walking; a still box
        yaw = 0.1 * min(f, 20)
        y = 0.0 if f <= 20 else 0.05 * (f - 20)
        frames.append((f, Boxes3D(centre=[[0.0, y, 0.9], [3.0, 3.0, 0.1]], size=[[0.6, 0.5, 1.8], [1.4, 0.7, 0.2]],
                                  yaw=[wrap_angle(yaw + np.pi * (f % 2)), 0.3],  # +-pi flips are no turn
                                  class_id=[0, 3], track_id=[1, 2])))
    p = learn_priors_from_frames(frames)
    assert p.turn_rate[0] == pytest.approx(0.1)
    assert np.isnan(p.turn_rate[[1, 2, 3, 4, 5]]).all()  # the box never turned; absent classes: unknown
    p.save(tmp_path / "p.json")
    q = ClassPriors.load(tmp_path / "p.json")
    assert q.turn_rate[0] == pytest.approx(0.1) and np.isnan(q.turn_rate[3])
    assert np.isnan(ClassPriors.default().turn_rate).all()
    with pytest.raises(ValueError, match="turn_rate"):
        replace(ClassPriors.default(), turn_rate=np.full(NUM_CLASSES, -1.0))


def test_top_speed_is_a_high_quantile_of_the_training_speeds(tmp_path):
    p = learn_priors_from_frames(_gt_frames(), fps=30.0)
    assert p.max_speed[0] == pytest.approx(0.04 * 30, abs=0.011)  # the person walks 0.04 m per frame
    assert p.max_speed[3] == pytest.approx(0.01)  # the still transporter: the first bin
    assert np.isnan(p.max_speed[2])
    p.save(tmp_path / "p.json")
    assert ClassPriors.load(tmp_path / "p.json").max_speed[0] == pytest.approx(p.max_speed[0])


def test_quantile_edge_is_the_upper_edge_of_the_quantile_bin():
    from mtmc3d.core.histograms import quantile_edge

    counts = np.array([0, 5, 3, 0, 2])  # 10 samples in bins of width 0.5
    assert quantile_edge(counts, 0.5, 0.5) == 1.0  # the 5th sample lies in bin 1, [0.5, 1.0)
    assert quantile_edge(counts, 0.6, 0.5) == 1.5
    assert quantile_edge(counts, 0.999, 0.5) == 2.5


def test_half_turn_wrap_is_modulo_pi():
    from mtmc3d.core.angles import wrap_half_turn

    got = wrap_half_turn([0.0, np.pi / 2, -np.pi / 2, 3.0, -3.0, 2 * np.pi + 0.1])
    np.testing.assert_allclose(got, [0.0, -np.pi / 2, -np.pi / 2, 3.0 - np.pi, np.pi - 3.0, 0.1], atol=1e-12)


def test_default_rigid_bound_keeps_people_of_a_uniform_training_scene_non_rigid():
    """People of a training scene whose sizes happen to vary little (4-5 %, own scene 7's) are not boxed at
    the prior size; robots whose sizes vary by about 1 % (our simulator's) are."""
    from mtmc3d.lift.config import LiftConfig
    from mtmc3d.lift.priors import ClassPriors

    p = ClassPriors.default()
    std = np.zeros_like(p.size)
    std[0] = 0.045 * p.size[0]                # people: 4.5 % in every dimension
    std[1:] = 0.01 * p.size[1:]               # robot classes and forklifts: 1 %
    q = ClassPriors(size=p.size, volume=p.volume, yaw_offset=p.yaw_offset, heading_axis=p.heading_axis,
                    samples=np.full(p.size.shape[0], 100), heading_samples=p.heading_samples, size_std=std)
    assert q.rigid(LiftConfig().rigid_size_cv).tolist() == [False, True, True, True, True, True]
