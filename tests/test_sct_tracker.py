"""Tracker behaviour on tiny hand-built sequences: crossings, occlusion, stationary targets, appearance,
per-class association, id numbering, provenance, bad input, determinism, the SCTConfig contract."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from mtmc3d.core.errors import ConfigError, SceneFormatError
from mtmc3d.core.types import Detections
from mtmc3d.sct import SCTConfig, make_tracker

METHODS = ("sort", "ocsort", "deepocsort")
EMB = np.eye(3, 16, dtype=np.float32)       # one distinct appearance per object


def box(cx: float, cy: float, w: float = 40.0, h: float = 100.0) -> list[float]:
    return [cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]


def frame(boxes, gids, *, score=0.9, cls=None, emb=True) -> tuple[Detections, list[int]]:
    n = len(boxes)
    d = Detections(xyxy=np.array(boxes, float).reshape(n, 4), score=np.full(n, score, float),
                   class_id=np.zeros(n, np.int64) if cls is None else np.asarray(cls, np.int64),
                   embedding=EMB[list(gids)] if emb else None)
    return d, list(gids)


def run(tracker, frames) -> list[dict[int, int]]:
    """Per frame: {object id: track id} of the output rows (object id via det_index provenance)."""
    out = []
    for d, gids in frames:
        o = tracker.update(d)
        out.append({gids[int(i)]: int(t) for i, t in zip(o.det_index, o.track_id, strict=True)})
    return out


def ids_of(out, gid) -> list[int]:
    return sorted({o[gid] for o in out if gid in o})


def crossing():
    return [frame([box(100 + 4 * f, 200), box(340 - 4 * f, 205)], [0, 1]) for f in range(60)]


def occluded(stop: bool):
    frames, x = [], 100.0
    for f in range(80):
        if f < 30 or not stop:
            x += 3
        frames.append(frame([], []) if 30 <= f < 50 else frame([box(x, 200)], [0]))
    return frames


def bounce():
    """Two look-alike-by-motion targets approach, overlap fully, then both reverse: motion says 'continue'."""
    frames, xa, xb = [], 100.0, 300.0
    for f in range(80):
        v = 4 if f < 25 else -4
        xa, xb = xa + v, xb - v
        frames.append(frame([box(xa, 200), box(xb, 200)], [0, 1]))
    return frames


@pytest.mark.parametrize("method", METHODS)
def test_crossing_targets_keep_ids(method):
    out = run(make_tracker(SCTConfig(method=method)), crossing())
    assert ids_of(out, 0) == [1] and ids_of(out, 1) == [2]


@pytest.mark.parametrize("method", ["ocsort", "deepocsort"])
@pytest.mark.parametrize("stop", [False, True])
def test_target_occluded_20_frames_keeps_id(method, stop):
    out = run(make_tracker(SCTConfig(method=method)), occluded(stop))
    assert ids_of(out, 0) == [1]
    assert all(o.get(0) == 1 for o in out[53:])     # output again once its hit streak reaches min_hits


def test_sort_loses_a_target_that_stopped_while_occluded():
    """The same sequence that OC-SORT keeps (OCR on the last observation): SORT's coasted prediction has left."""
    out = run(make_tracker(SCTConfig(method="sort")), occluded(stop=True))
    assert len(ids_of(out, 0)) == 2


@pytest.mark.parametrize("method", METHODS)
def test_stationary_noisy_target_never_switches(method):
    rng = np.random.default_rng(7)
    frames = [frame([box(200 + rng.normal(0, 2), 200 + rng.normal(0, 2), 40 + rng.normal(0, 2),
                         100 + rng.normal(0, 3))], [0]) for _ in range(300)]
    out = run(make_tracker(SCTConfig(method=method)), frames)
    assert ids_of(out, 0) == [1] and all(0 in o for o in out)


@pytest.mark.slow
def test_appearance_resolves_a_crossing_that_motion_gets_wrong():
    ocs = run(make_tracker(SCTConfig(method="ocsort")), bounce())
    deep = run(make_tracker(SCTConfig(method="deepocsort")), bounce())
    assert len(ids_of(ocs, 0)) == 2                        # motion alone swaps the two
    assert ids_of(deep, 0) == [1] and ids_of(deep, 1) == [2]


def test_deepocsort_without_embeddings_is_ocsort(caplog):
    frames = [frame(d.xyxy.tolist(), g, emb=False) for d, g in bounce()]
    with caplog.at_level(logging.INFO, logger="mtmc3d.sct"):
        deep = run(make_tracker(SCTConfig(method="deepocsort"), camera="Camera_03"), frames)
    ocs = run(make_tracker(SCTConfig(method="ocsort")), frames)
    assert deep == ocs
    notes = [r for r in caplog.records if "no embeddings" in r.getMessage()]
    assert len(notes) == 1 and "Camera_03" in notes[0].getMessage()
    off = run(make_tracker(SCTConfig(method="deepocsort", embedding_off=True)), bounce())
    assert off == run(make_tracker(SCTConfig(method="ocsort")), bounce())


def test_per_class_association():
    """Two objects of different classes at the same place get separate tracks; a class change is a new track."""
    frames = [frame([box(200, 200), box(202, 201)], [0, 1], cls=[0, 3]) for _ in range(10)]
    frames += [frame([box(200, 200)], [0], cls=[2]) for _ in range(5)]
    tr = make_tracker(SCTConfig(min_hits=1))
    out = run(tr, frames)
    assert ids_of(out[:10], 0) == [1] and ids_of(out[:10], 1) == [2]
    assert ids_of(out[11:], 0) == [3]


def test_ids_start_at_one_are_contiguous_and_per_instance():
    cfg = SCTConfig()
    a, b = make_tracker(cfg), make_tracker(cfg)
    rng = np.random.default_rng(3)
    seen = set()
    for f in range(40):
        # a steady target plus a one-frame false positive now and then (never output: no gaps in ids)
        boxes, gids = [box(100 + 2 * f, 200)], [0]
        if f % 7 == 3:
            boxes.append(box(rng.uniform(400, 600), 300))
            gids.append(1)
        o = a.update(frame(boxes, gids)[0])
        seen |= set(o.track_id.tolist())
    assert seen == {1}
    assert b.update(frame([box(10, 10)], [0])[0]).track_id.tolist() == [1]


def test_output_rows_are_input_rows_with_provenance():
    tr = make_tracker(SCTConfig(min_hits=0))
    d = Detections(xyxy=np.array([box(300, 200), box(100, 200), box(500, 200)]), score=np.array([0.9, 0.3, 0.8]),
                   class_id=np.zeros(3, np.int64), det_index=np.array([17, 4, 9]),
                   embedding=EMB[[0, 1, 2]], keypoints=np.ones((3, 2, 3), np.float32))
    o = tr.update(d)
    assert o.det_index.tolist() == [17, 9]          # the 0.3 row is below det_thresh; input order kept
    assert np.array_equal(o.xyxy, d.xyxy[[0, 2]]) and np.array_equal(o.embedding, d.embedding[[0, 2]])
    assert o.keypoints.shape == (2, 2, 3) and o.score.tolist() == [0.9, 0.8]
    assert np.array_equal(d.det_index, [17, 4, 9]) and d.track_id is None     # input untouched


@pytest.mark.parametrize("method", METHODS)
def test_empty_frames_and_empty_sequence(method):
    tr = make_tracker(SCTConfig(method=method))
    for _ in range(3):
        o = tr.update(Detections.empty())
        assert len(o) == 0 and o.track_id is not None and o.track_id.dtype == np.int64
    o = tr.update(Detections.empty(embedding_dim=16))
    assert len(o) == 0 and o.embedding.shape == (0, 16)
    assert tr.frame_count == 4 and tr.num_tracks == 0


def test_min_hits_and_max_age():
    cfg = SCTConfig(min_hits=3, max_age=5, output_warmup=False)
    tr = make_tracker(cfg)
    got = [len(tr.update(frame([box(100 + f, 200)], [0])[0])) for f in range(6)]
    assert got == [0, 0, 0, 1, 1, 1]                # spawn + 3 consecutive matches
    for _ in range(6):
        tr.update(Detections.empty())
    assert tr.num_tracks == 0                       # deleted after max_age misses
    warm = make_tracker(SCTConfig(min_hits=3))
    assert len(warm.update(frame([box(1, 1)], [0])[0])) == 1   # warm-up: first frames are output


def test_output_confirmed_outputs_a_refound_track_at_once():
    def seq():
        for f in range(20):
            yield frame([] if f == 10 else [box(100 + 2 * f, 200)], [] if f == 10 else [0])

    ref = run(make_tracker(SCTConfig(output_warmup=False, output_confirmed=False)), seq())
    conf = run(make_tracker(SCTConfig(output_warmup=False, output_confirmed=True)), seq())
    assert [0 in o for o in ref[11:15]] == [False, False, True, True]     # min_hits again after the miss
    assert all(o.get(0) == 1 for o in conf[11:]) and ids_of(ref, 0) == [1]
    assert [0 in o for o in conf[:4]] == [False, False, False, True]      # first confirmation unchanged


def test_byte_stage_keeps_a_track_through_low_scores():
    def seq():
        for f in range(30):
            yield frame([box(100 + 2 * f, 200)], [0], score=0.3 if 10 <= f < 20 else 0.9)

    plain = run(make_tracker(SCTConfig(method="ocsort")), seq())
    byte = run(make_tracker(SCTConfig(method="ocsort", use_byte=True)), seq())
    assert all(0 not in o for o in plain[10:20])
    assert all(o.get(0) == 1 for o in byte[3:])


def test_track_embedding_is_the_dynamic_appearance_ema():
    cfg = SCTConfig(min_hits=0)
    tr = make_tracker(cfg)
    e0 = np.zeros((1, 4), np.float32)
    e0[0, 0] = 1
    e1 = np.zeros((1, 4), np.float32)
    e1[0, 1] = 2                                    # not unit: the tracker normalises
    tr.update(Detections(xyxy=[box(100, 100)], score=[0.9], class_id=[0], embedding=e0))
    tr.update(Detections(xyxy=[box(101, 100)], score=[0.8], class_id=[0], embedding=e1))
    alpha = 0.95 + 0.05 * (1 - (0.8 - 0.6) / 0.4)
    want = np.array([alpha, 1 - alpha, 0, 0])
    assert np.allclose(tr.track_embedding([1]), [want / np.linalg.norm(want)])
    with pytest.raises(KeyError):
        tr.track_embedding([2])
    assert make_tracker(SCTConfig(method="ocsort", min_hits=0)).track_embedding([]).shape == (0, 0)


def test_camera_motion_hook_compensates_a_shaking_camera():
    """The camera jumps 40 px left / right every frame; the hook reports it and the track survives."""
    offsets = [0.0]
    for f in range(1, 40):
        offsets.append(offsets[-1] + (40.0 if f % 2 else -40.0))

    def affine(i):
        return None if i == 0 else np.array([[1.0, 0.0, offsets[i] - offsets[i - 1]], [0.0, 1.0, 0.0]])

    def frames():
        for f in range(40):
            yield frame([box(300 + 2 * f + offsets[f], 200)], [0])

    with_hook = run(make_tracker(SCTConfig(method="ocsort"), cmc=affine), frames())
    assert ids_of(with_hook, 0) == [1] and all(0 in o for o in with_hook)
    without = run(make_tracker(SCTConfig(method="ocsort")), frames())
    assert len(ids_of(without, 0)) > 1


def test_deterministic():
    rng = np.random.default_rng(11)
    seq = [frame([box(100 + 3 * f + rng.normal(0, 3), 200), box(400 - 3 * f, 210 + rng.normal(0, 3))], [0, 1])
           for f in range(50)]
    a = run(make_tracker(SCTConfig()), seq)
    b = run(make_tracker(SCTConfig()), seq)
    assert a == b


# ------------------------------------------------------------------------------------------------ bad input
def test_nan_score_raises_naming_camera_frame_field():
    tr = make_tracker(SCTConfig(), camera="Camera_07")
    tr.update(frame([box(1, 1)], [0])[0])
    d = Detections(xyxy=[box(1, 1), box(50, 50)], score=[0.9, np.nan], class_id=[0, 0])
    with pytest.raises(SceneFormatError, match=r"camera Camera_07: frame 1: field 'score'.*rows \[1\]"):
        tr.update(d)


def test_nan_box_raises():
    d = Detections(xyxy=[[0, 0, np.nan, 10]], score=[0.9], class_id=[0])
    with pytest.raises(SceneFormatError, match="xyxy"):
        make_tracker().update(d)


@pytest.mark.parametrize("bad", [[10, 10, 10, 50], [10, 10, 5, 50], [0, 50, 10, 40]])
def test_degenerate_boxes_skipped_or_raise(bad):
    d = Detections(xyxy=[bad, box(200, 200)], score=[0.9, 0.9], class_id=[0, 0], det_index=[0, 1])
    o = make_tracker(SCTConfig()).update(d)
    assert o.det_index.tolist() == [1]
    with pytest.raises(SceneFormatError, match="zero-area or inverted"):
        make_tracker(SCTConfig(degenerate_boxes="error")).update(d)


def test_embedding_problems_raise():
    with pytest.raises(ValueError, match="rows"):
        Detections(xyxy=[box(1, 1)], score=[0.9], class_id=[0], embedding=np.ones((2, 4), np.float32))
    tr = make_tracker()
    tr.update(Detections(xyxy=[box(1, 1)], score=[0.9], class_id=[0], embedding=np.ones((1, 4), np.float32)))
    with pytest.raises(SceneFormatError, match="dimension 8"):
        tr.update(Detections(xyxy=[box(1, 1)], score=[0.9], class_id=[0], embedding=np.ones((1, 8), np.float32)))
    for e in (np.zeros((1, 4), np.float32), np.full((1, 4), np.nan, np.float32)):
        with pytest.raises(SceneFormatError, match="embedding"):
            make_tracker().update(Detections(xyxy=[box(1, 1)], score=[0.9], class_id=[0], embedding=e))


@pytest.mark.parametrize("kw", [{"method": "bytetrack"}, {"det_thresh": 1.0}, {"max_age": -1}, {"delta_t": 0},
                                {"asso_func": "l2"}, {"use_byte": True, "low_det_thresh": 0.7}])
def test_config_rejects_bad_values(kw):
    with pytest.raises(ConfigError):
        SCTConfig(**kw)


def test_config_published_defaults():
    c = SCTConfig()
    assert (c.method, c.det_thresh, c.max_age, c.min_hits, c.iou_threshold, c.delta_t, c.inertia,
            c.asso_func, c.use_byte) == ("deepocsort", 0.6, 30, 3, 0.3, 3, 0.2, "iou", False)
    assert (c.w_association_emb, c.alpha_fixed_emb, c.aw_param) == (0.75, 0.95, 0.5)


@pytest.mark.parametrize("asso", ["iou", "giou", "diou", "ciou"])
def test_every_asso_func_tracks_the_occluded_stop(asso):
    out = run(make_tracker(SCTConfig(method="ocsort", asso_func=asso)), occluded(stop=True))
    assert ids_of(out, 0) == [1]


@pytest.mark.parametrize("method", METHODS)
def test_random_clutter_keeps_the_contract(method):
    """Random boxes of several classes, some frames empty: every output row is an input row of its frame,
    ids are unique within a frame, never change class, and ids are 1..K without gaps."""
    rng = np.random.default_rng(42)
    tr = make_tracker(SCTConfig(method=method, use_byte=True))
    cls_of: dict[int, int] = {}
    for f in range(60):
        n = 0 if f % 9 == 4 else int(rng.integers(0, 15))
        xy = rng.uniform(0, 300, (n, 2))
        d = Detections(xyxy=np.column_stack([xy, xy + rng.uniform(5, 60, (n, 2))]), score=rng.uniform(0, 1, n),
                       class_id=rng.integers(0, 3, n), det_index=1000 * f + np.arange(n),
                       embedding=rng.normal(size=(n, 8)).astype(np.float32))
        o = tr.update(d)
        assert np.isin(o.det_index, d.det_index).all()
        assert len(set(o.track_id.tolist())) == len(o)
        rows = np.searchsorted(d.det_index, o.det_index)
        assert np.array_equal(o.xyxy, d.xyxy[rows]) and np.array_equal(o.class_id, d.class_id[rows])
        for t, c in zip(o.track_id.tolist(), o.class_id.tolist(), strict=True):
            assert cls_of.setdefault(t, c) == c
    assert sorted(cls_of) == list(range(1, len(cls_of) + 1))


def test_frames_with_and_without_embeddings_mix():
    """A track spawned in a frame without embeddings has no appearance (NaN) until a match brings one."""
    tr = make_tracker(SCTConfig(min_hits=0))
    o = tr.update(frame([box(100, 200)], [0], emb=False)[0])
    assert o.track_id.tolist() == [1] and np.isnan(tr.track_embedding([1])).all()
    assert tr.track_embedding([1]).shape == (1, 0)
    tr.update(frame([box(102, 200), box(400, 200)], [0, 1])[0])
    e = tr.track_embedding([1, 2])
    assert np.allclose(e, EMB[[0, 1]])
    tr.update(frame([box(104, 200), box(402, 200)], [0, 1], emb=False)[0])
    assert np.allclose(tr.track_embedding([1, 2]), EMB[[0, 1]])     # no embedding: no EMA update
