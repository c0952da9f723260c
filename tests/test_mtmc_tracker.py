"""MultiCameraTracker end to end on tiny generated scenes, input validation and the output writers."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import Detections
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.motdet import TrackWriter, read_tracks
from mtmc3d.lift.baseline import baseline_boxes
from mtmc3d.lift.priors import ClassPriors
from mtmc3d.mtmc import MTMCConfig, MultiCameraTracker, global_id_detections

DIM = 16


def cameras(n: int = 4) -> list[Camera]:
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return [Camera.look_at(f"Camera_{i:02d}", [12 * np.cos(a), 12 * np.sin(a), 7], [0, 0, 0], width=1280, height=720)
            for i, a in enumerate(angles)]


def scene(n_obj: int, n_frames: int, seed: int, *, noise: float = 0.1, emb_noise: float = 0.05,
          with_emb: bool = True, cams: list[Camera] | None = None, switch_at: int | None = None):
    """Objects walking straight lines; per frame per camera Detections with perfect local ids (+ one switch).

    Returns ``(cameras, frames)`` with frames a list of ``(tracked, gt)`` where ``gt[cam]`` is the object id of
    each row.
    """
    rng = np.random.default_rng(seed)
    cams = cameras() if cams is None else cams
    start = rng.uniform(-5, 5, (n_obj, 2))
    vel = rng.uniform(-0.03, 0.03, (n_obj, 2))
    app = rng.normal(size=(n_obj, DIM))
    app /= np.linalg.norm(app, axis=1, keepdims=True)
    frames = []
    for f in range(n_frames):
        pos = start + f * vel
        tracked, gt = {}, {}
        for ci, cam in enumerate(cams):
            uv = cam.project_ground(pos + rng.normal(scale=noise, size=pos.shape))
            vis = np.flatnonzero(cam.in_image(uv))
            uv = uv[vis]
            xyxy = np.column_stack([uv[:, 0] - 15, uv[:, 1] - 90, uv[:, 0] + 15, uv[:, 1]])
            e = app[vis] + emb_noise * rng.normal(size=(vis.size, DIM))
            e /= np.linalg.norm(e, axis=1, keepdims=True)
            local = vis + 100 * ci
            if switch_at is not None and f >= switch_at and ci == 0:
                local = np.where(vis == 0, 999, local)  # camera 0 re-labels object 0 from switch_at on
            tracked[cam.id] = Detections(xyxy=xyxy, score=np.full(vis.size, 0.8), class_id=np.zeros(vis.size, int),
                                         embedding=e if with_emb else None, track_id=local)
            gt[cam.id] = vis
        frames.append((tracked, gt))
    return cams, frames


def run(config: MTMCConfig, cams, frames):
    tr = MultiCameraTracker(config, cams)
    return [tr.update(f, tracked) for f, (tracked, _) in enumerate(frames)]


def check_identities(outs, frames) -> dict[int, set[int]]:
    """Every frame: ids unique per camera and per output; returns gid -> set of GT objects it covered."""
    cover: dict[int, set[int]] = {}
    for out, (tracked, gt) in zip(outs, frames, strict=True):
        assert np.unique(out.track_id).size == out.track_id.size
        for cam, g in out.global_ids.items():
            assert g.shape == (len(tracked[cam]),)
            v = g[g >= 0]
            assert np.unique(v).size == v.size, f"frame {out.frame} {cam}: a global id twice"
            for gid, obj in zip(v.tolist(), gt[cam][g >= 0].tolist(), strict=True):
                cover.setdefault(gid, set()).add(obj)
        for i in range(len(out)):
            mem = out.members(i)
            assert mem and all(out.global_ids[c][r] == out.track_id[i] for c, r in mem)
        assert sum(int((g >= 0).sum()) for g in out.global_ids.values()) == out.member_row.size
    return cover


@pytest.mark.parametrize("temporal", ["hungarian", "consistency", "consistency+split"])
@pytest.mark.parametrize("with_emb", [True, False])
def test_separated_objects_get_one_id_each(temporal, with_emb):
    cams, frames = scene(4, 25, seed=1, with_emb=with_emb)
    outs = run(MTMCConfig(temporal=temporal, confirm_hits=3), cams, frames)
    cover = check_identities(outs, frames)
    assert all(len(objs) == 1 for objs in cover.values())
    assert len(outs[-1]) == 4 and sorted(cover) == [1, 2, 3, 4]
    assert np.all(np.isfinite(outs[-1].xy)) and np.allclose(outs[-1].score, 0.8)


# not slow-marked (0.2 s a case): these two guard every MTMC change in the quick loop too
@pytest.mark.parametrize("temporal", ["hungarian", "consistency", "consistency+split"])
@pytest.mark.parametrize("seed", [3, 4])
def test_crowded_noisy_scene_never_duplicates_ids(temporal, seed):
    cams, frames = scene(12, 30, seed=seed, noise=0.4, emb_noise=0.3)
    outs = run(MTMCConfig(temporal=temporal), cams, frames)
    check_identities(outs, frames)


def test_single_camera_id_switch_keeps_the_global_id():
    cams, frames = scene(3, 30, seed=5, switch_at=15)
    outs = run(MTMCConfig(confirm_hits=3), cams, frames)
    cover = check_identities(outs, frames)
    assert all(len(objs) == 1 for objs in cover.values())
    obj0 = {gid for gid, objs in cover.items() if objs == {0}}
    assert len(obj0) == 1  # the re-labelled local track joined the same global track


def test_determinism():
    cams, frames = scene(6, 20, seed=7, noise=0.3, emb_noise=0.2)
    a, b = run(MTMCConfig(), cams, frames), run(MTMCConfig(), cams, frames)
    for x, y in zip(a, b, strict=True):
        assert x.track_id.tolist() == y.track_id.tolist() and np.array_equal(x.xy, y.xy)
        assert all(np.array_equal(x.global_ids[c], y.global_ids[c]) for c in x.global_ids)


def test_empty_inputs():
    tr = MultiCameraTracker(None, cameras(2))
    out = tr.update(0, {})
    assert len(out) == 0 and out.global_ids == {}
    out = tr.update(1, {"Camera_00": Detections.empty(with_track_id=True), "Camera_01": Detections.empty()})
    assert out.global_ids["Camera_00"].shape == (0,) and len(out) == 0


def test_rows_without_local_id_or_ground_point_get_minus_one():
    cam = [Camera.look_at("Camera_00", [12, 0, 2], [0, 0, 1.5], width=1280, height=720)]
    tr = MultiCameraTracker(MTMCConfig(confirm_hits=1), cam)
    uv = cam[0].project_ground([[0.0, 0.0]])[0]
    xyxy = np.array([[uv[0] - 10, uv[1] - 50, uv[0] + 10, uv[1]], [100, 0, 120, 1], [uv[0] - 10, 0, uv[0] + 10, 50]])
    d = Detections(xyxy=xyxy, score=np.ones(3), class_id=np.zeros(3, int), track_id=np.array([1, 2, -1]))
    out = tr.update(0, {"Camera_00": d})
    assert out.global_ids["Camera_00"].tolist() == [1, -1, -1]  # row 1's foot point is above the horizon
    assert np.isnan(out.foot_xy["Camera_00"][1]).all()


@pytest.mark.parametrize("bad,match", [
    (lambda d: {"Camera_99": d}, "unknown camera"),
    (lambda d: {"Camera_00": d.with_(track_id=None)}, "track_id"),
    (lambda d: {"Camera_00": d.with_(track_id=np.array([4, 4]))}, "local id 4"),
    (lambda d: {"Camera_00": d.with_(class_id=np.array([0, 9]))}, "class id 9"),
])
def test_bad_input_names_camera_and_field(bad, match):
    tr = MultiCameraTracker(None, cameras(2))
    d = Detections(xyxy=np.array([[600, 300, 620, 400], [700, 300, 720, 400]], float), score=np.ones(2),
                   class_id=np.zeros(2, int), track_id=np.array([1, 2]))
    with pytest.raises(SceneFormatError, match=match):
        tr.update(0, bad(d))


def test_embedding_dimensions_must_agree_and_frames_increase():
    tr = MultiCameraTracker(None, cameras(2))
    mk = lambda dim: Detections(xyxy=np.array([[600, 300, 620, 400]], float), score=np.ones(1),  # noqa: E731
                                class_id=np.zeros(1, int), embedding=np.ones((1, dim)), track_id=np.array([1]))
    with pytest.raises(SceneFormatError, match="dimension"):
        tr.update(0, {"Camera_00": mk(4), "Camera_01": mk(8)})
    tr.update(1, {"Camera_00": mk(4)})
    with pytest.raises(SceneFormatError, match="frames must increase"):
        tr.update(1, {"Camera_00": mk(4)})


def test_outputs_round_trip(tmp_path):
    cams, frames = scene(3, 12, seed=2)
    tr = MultiCameraTracker(MTMCConfig(confirm_hits=2), cams)
    cam = cams[0].id
    outs = []
    with TrackWriter(tmp_path / "mot" / f"{cam}.txt") as w:
        for f, (tracked, _) in enumerate(frames):
            out = tr.update(f, tracked)
            w.write(f, global_id_detections(out, cam, tracked[cam]))
            outs.append(out)
    t = read_tracks(tmp_path / "mot" / f"{cam}.txt")
    first = outs[-1].global_ids[cam]
    assert sorted(set(t.frame(11, with_ids=True).track_id.tolist())) == sorted(set(first[first >= 0].tolist()))
    assert len(global_id_detections(outs[-1], "Camera_99", tracked[cam])) == 0
    last = outs[-1]
    b = baseline_boxes(last.track_id, last.class_id, last.xy, last.score, ClassPriors.default())
    assert b.track_id.tolist() == last.track_id.tolist() and np.allclose(b.centre[:, :2], last.xy)
    assert np.allclose(b.size, ClassPriors.default().size[last.class_id])
    assert np.allclose(b.centre[:, 2], b.size[:, 2] / 2)


def crossing(n_frames: int = 60, seed: int = 0):
    """Two people of similar look (cosine distance 0.1) crossing at the origin at frame 30, three cameras."""
    rng = np.random.default_rng(seed)
    cams = cameras(3)
    a = rng.normal(size=DIM)
    a /= np.linalg.norm(a)
    o = rng.normal(size=DIM)
    o -= (o @ a) * a
    o /= np.linalg.norm(o)
    app = np.stack([a, 0.9 * a + np.sqrt(1 - 0.9**2) * o])
    frames = []
    for f in range(n_frames):
        s = (f - 30) * 0.05
        pos = np.array([[s, 0.0], [0.0, s]])
        tracked, gt = {}, {}
        for ci, cam in enumerate(cams):
            uv = cam.project_ground(pos + rng.normal(scale=0.15, size=pos.shape))
            e = app + 0.03 * rng.normal(size=app.shape)
            e /= np.linalg.norm(e, axis=1, keepdims=True)
            xyxy = np.column_stack([uv[:, 0] - 15, uv[:, 1] - 90, uv[:, 0] + 15, uv[:, 1]])
            tracked[cam.id] = Detections(xyxy=xyxy, score=np.full(2, 0.8), class_id=np.zeros(2, int), embedding=e,
                                         track_id=np.array([10, 20]) + ci)
            gt[cam.id] = np.array([0, 1])
        frames.append((tracked, gt))
    return cams, frames


def impure_rows(outs, frames) -> int:
    """Rows whose global id belongs (by majority) to the other object."""
    owner: dict[int, list[int]] = {}
    for out, (_, gt) in zip(outs, frames, strict=True):
        for cam, g in out.global_ids.items():
            for gid, obj in zip(g[g >= 0].tolist(), gt[cam][g >= 0].tolist(), strict=True):
                owner.setdefault(gid, []).append(obj)
    return sum(len(v) - max(v.count(0), v.count(1)) for v in owner.values())


@pytest.mark.parametrize("seed", range(3))
def test_local_ids_keep_look_alikes_apart_through_a_crossing(seed):
    """With consistent local ids, MOT ID consistency never mixes the two; the baseline (location + appearance
    only) is no better (on these seeds it gives some rows the other person's id)."""
    cams, frames = crossing(seed=seed)
    res = {t: run(MTMCConfig(temporal=t, confirm_hits=3), cams, frames)
           for t in ("hungarian", "consistency", "consistency+split")}
    for outs in res.values():
        check_identities(outs, frames)
    for t in ("consistency", "consistency+split"):
        assert impure_rows(res[t], frames) == 0
        for cam in (c.id for c in cams):  # one global id each, from confirmation to the end
            assert res[t][-1].global_ids[cam].tolist() == res[t][5].global_ids[cam].tolist()
    assert impure_rows(res["hungarian"], frames) >= impure_rows(res["consistency"], frames)
