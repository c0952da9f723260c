"""The official AIC25 protocol: aggregation, frame window, bad input, and a TrackEval cross-check."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.eval.aic25 import HEADLINE, evaluate_aic25, load_ground_truth_table
from mtmc3d.eval.config import EvalConfig
from mtmc3d.geometry.boxes import iou_3d_arrays
from mtmc3d.io.submission import BoxTable, write_submission


def scene(rng: np.random.Generator, scene_id: int, frames: int, objects: int, classes=(0, 1)) -> BoxTable:
    """Objects walking on a 10 m floor, one class per object (cycled from ``classes``)."""
    start = rng.uniform(0, 10, (objects, 2))
    vel = rng.normal(0, 0.05, (objects, 2))
    f = np.arange(frames)
    xy = (start[None] + vel[None] * f[:, None, None]).reshape(-1, 2)
    size = np.array([0.6, 0.5, 1.8]) * rng.uniform(0.8, 1.2, (objects, 3))
    cls = np.array([classes[i % len(classes)] for i in range(objects)])
    n = frames * objects
    return BoxTable(np.full(n, scene_id), np.tile(cls, frames), np.tile(np.arange(1, objects + 1), frames),
                    np.repeat(f, objects), np.c_[xy, np.tile(size[:, 2] / 2, frames)], np.tile(size, (frames, 1)),
                    np.tile(rng.uniform(-np.pi, np.pi, objects), frames))


def perturb(t: BoxTable, rng: np.random.Generator, sigma: float) -> BoxTable:
    noise = rng.normal(0, sigma, t.centre.shape) * [1, 1, 0.2]
    return BoxTable(t.scene_id, t.class_id, t.object_id, t.frame, t.centre + noise, t.size, t.yaw)


@pytest.fixture()
def gt() -> BoxTable:
    rng = np.random.default_rng(5)
    return BoxTable.concat([scene(rng, 1, 30, 6), scene(rng, 2, 20, 3, classes=(0, 2))])


def test_prediction_equal_to_gt_scores_100(gt):
    r = evaluate_aic25(gt, gt)
    for k in ("HOTA", "DetA", "AssA", "LocA", "DetRe", "DetPr", "AssRe", "AssPr", "MOTA", "MOTP", "IDF1"):
        assert r.final[k] == pytest.approx(1.0), k
    assert r.headline() == "HOTA=100.00 DetA=100.00 AssA=100.00 LocA=100.00"
    assert r.scene_weights == {1: 180, 2: 60}


def test_degrades_monotonically_with_noise(gt):
    rng = np.random.default_rng(0)
    scores = [evaluate_aic25(gt, perturb(gt, rng, s), config=EvalConfig(extra_metrics=False)).final
              for s in (0.0, 0.03, 0.08, 0.15, 0.3)]
    for k in HEADLINE:
        vals = [s[k] for s in scores]
        assert all(a > b for a, b in itertools.pairwise(vals)), (k, vals)


def test_aggregation_class_mean_and_scene_weights(gt):
    rng = np.random.default_rng(1)
    pred = perturb(gt, rng, 0.1)
    r = evaluate_aic25(gt, pred)
    for s, v in r.per_scene.items():
        classes = [c for (sc, c) in r.per_class if sc == s]
        assert v["HOTA"] == pytest.approx(np.mean([r.per_class[(s, c)]["HOTA"] for c in classes]))
    w = r.scene_weights
    expect = (w[1] * r.per_scene[1]["HOTA"] + w[2] * r.per_scene[2]["HOTA"]) / (w[1] + w[2])
    assert r.final["HOTA"] == pytest.approx(expect)


def test_class_without_prediction_is_skipped_not_zero(gt):
    pred = gt[gt.class_id != 2]
    r = evaluate_aic25(gt, pred)
    assert (2, 2, "no prediction") in r.skipped
    assert r.per_scene[2]["HOTA"] == pytest.approx(1.0)
    # but the scene weight still counts all its GT rows
    assert r.scene_weights[2] == 60


def test_frame_window(gt):
    late = gt[gt.frame >= 10]
    shifted = BoxTable(late.scene_id, late.class_id, late.object_id + 100, late.frame, late.centre, late.size,
                       late.yaw)
    pred = BoxTable.concat([gt[gt.frame < 10], shifted])
    full = evaluate_aic25(gt, pred).final["HOTA"]
    early = evaluate_aic25(gt, pred, max_frame=10)
    assert early.final["HOTA"] == pytest.approx(1.0)
    assert full < 1.0
    assert early.scene_weights == {1: 60, 2: 30}


def test_location_metric_hand_value():
    one = BoxTable([0], [0], [1], [0], [[0.0, 0.0, 0.9]], [[0.6, 0.5, 1.8]], [0.0])
    moved = BoxTable([0], [0], [1], [0], [[1.0, 0.0, 0.9]], [[0.6, 0.5, 1.8]], [0.0])
    r = evaluate_aic25(one, moved, metric="location")
    # LocA is 0.5 where the pair is a TP (alpha <= 0.5) and TrackEval's 1e-10 / 1e-10 = 1 elsewhere
    assert r.final["LocA"] == pytest.approx((10 * 0.5 + 9 * 1.0) / 19)
    assert r.final["DetA"] == pytest.approx(10 / 19)  # TP for alpha <= 0.5
    assert evaluate_aic25(one, moved).final["HOTA"] == 0.0  # disjoint boxes in 3D IoU


def test_duplicate_object_id_in_frame_is_reported(gt):
    dup = BoxTable.concat([gt, gt[[3]]])
    with pytest.raises(SceneFormatError, match=r"prediction: scene 1, class .*row 3 \(frame 0, object 4\), "
                                               r"row 240"):
        evaluate_aic25(gt, dup)
    with pytest.warns(UserWarning, match="skipping a class"):
        r = evaluate_aic25(gt, dup, config=EvalConfig(on_duplicate="skip"))
    bad_class = int(gt.class_id[3])
    assert (1, bad_class) not in r.per_class and any(s[:2] == (1, bad_class) for s in r.skipped)
    assert r.per_scene[1]["HOTA"] == pytest.approx(1.0)  # the other class of scene 1 only


@pytest.mark.parametrize("field,value,message", [
    ("centre", np.nan, "centre is NaN"),
    ("size", -1.0, "negative size"),
    ("class_id", 6, "class id outside"),
    ("yaw", np.inf, "yaw is NaN"),
])
def test_bad_values_raise_with_row(gt, field, value, message):
    arrays = {k: getattr(gt, k).copy() for k in ("scene_id", "class_id", "object_id", "frame", "centre", "size",
                                                 "yaw")}
    arrays[field][7] = value
    with pytest.raises(SceneFormatError, match=f"prediction: row 7 .*{message}"):
        evaluate_aic25(gt, BoxTable(**arrays))


@pytest.mark.parametrize("pred_kind", ["empty", "other scene"])
def test_empty_prediction_gives_zeros_with_warning(gt, pred_kind):
    pred = BoxTable.empty() if pred_kind == "empty" else BoxTable(
        [9], [0], [1], [0], [[0, 0, 1]], [[1, 1, 1]], [0])
    with pytest.warns(UserWarning, match="every score is 0"):
        r = evaluate_aic25(gt, pred)
    assert all(r.final[k] == 0.0 for k in HEADLINE)
    assert r.headline() == "HOTA=0.00 DetA=0.00 AssA=0.00 LocA=0.00"


def test_empty_ground_truth_and_prediction():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = evaluate_aic25(BoxTable.empty(), BoxTable.empty())
    assert r.final["HOTA"] == 0.0 and r.per_scene == {}


def test_json_has_every_number(gt, tmp_path):
    r = evaluate_aic25(gt, perturb(gt, np.random.default_rng(2), 0.1))
    r.write_json(tmp_path / "out.json")
    import json

    d = json.loads((tmp_path / "out.json").read_text())
    assert d["final"]["HOTA"] == pytest.approx(100 * r.final["HOTA"])
    assert {"1", "2"} == set(d["per_scene"])
    assert len(d["per_class"]) == len(r.per_class)
    assert len(d["alphas"]) == 19 and d["alphas"][0] == 0.05 and d["alphas"][-1] == 0.95
    first = d["curves"][0]
    key = (first["scene_id"], first["class_id"])
    assert np.mean(first["HOTA"]) == pytest.approx(100 * r.per_class[key]["HOTA"])


def test_gt_from_text_file(gt, tmp_path):
    write_submission(tmp_path / "gt.txt", gt)
    t = load_ground_truth_table(tmp_path / "gt.txt", scene_id=2)
    assert set(t.scene_id.tolist()) == {2} and len(t) == 60
    with pytest.raises(SceneFormatError, match="scene id"):
        load_ground_truth_table(tmp_path / "ground_truth.json")


@pytest.mark.parametrize("metric", ["iou", "location"])
def test_matches_trackeval_protocol(gt, metric):
    """Per (scene, class): TrackEval's HOTA on dense per-frame similarity matrices, then the protocol's means."""
    trackeval = pytest.importorskip("trackeval")
    rng = np.random.default_rng(3)
    pred = perturb(gt, rng, 0.12)
    pred = BoxTable(pred.scene_id, pred.class_id, pred.object_id + 10 * (pred.frame // 12), pred.frame,
                    pred.centre, pred.size, pred.yaw)
    pred = pred[rng.random(len(pred)) < 0.85]
    cfg = EvalConfig(round_decimals=-1, metric=metric)
    r = evaluate_aic25(gt, pred, config=cfg)
    euclid = trackeval.datasets._base_dataset._BaseDataset._calculate_euclidean_similarity
    for (s, c), v in r.per_class.items():
        g = gt[(gt.scene_id == s) & (gt.class_id == c)]
        p = pred[(pred.scene_id == s) & (pred.class_id == c)]
        ug, up = np.unique(g.object_id), np.unique(p.object_id)
        frames = range(int(max(g.frame.max(), p.frame.max())) + 1)
        data = {"gt_ids": [], "tracker_ids": [], "similarity_scores": []}
        for f in frames:
            gm, pm = g.frame == f, p.frame == f
            data["gt_ids"].append(np.searchsorted(ug, g.object_id[gm]))
            data["tracker_ids"].append(np.searchsorted(up, p.object_id[pm]))
            if metric == "iou":
                sim = iou_3d_arrays(g.centre[gm], g.size[gm], g.yaw[gm], p.centre[pm], p.size[pm], p.yaw[pm])
            else:
                sim = euclid(g.centre[gm], p.centre[pm], zero_distance=2.0)
            data["similarity_scores"].append(sim)
        data.update(num_timesteps=len(frames), num_gt_ids=ug.size, num_tracker_ids=up.size,
                    num_gt_dets=len(g), num_tracker_dets=len(p), seq="s")
        ref = trackeval.metrics.HOTA().eval_sequence(data)
        for k in HEADLINE:
            assert v[k] == pytest.approx(float(np.mean(ref[k])), abs=1e-9), (s, c, k)
        assert r.curves[(s, c)]["AssA"] == pytest.approx(list(ref["AssA"]), abs=1e-9)
        clr = trackeval.metrics.CLEAR({"PRINT_CONFIG": False}).eval_sequence(data)
        assert v["MOTA"] == pytest.approx(float(clr["MOTA"]), abs=1e-9)
        idn = trackeval.metrics.Identity({"PRINT_CONFIG": False}).eval_sequence(data)
        assert v["IDF1"] == pytest.approx(float(idn["IDF1"]), abs=1e-9)
