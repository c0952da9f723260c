"""The start extension checked against the scene's detections (mtmc3d.refine.support)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtmc3d.cli import main
from mtmc3d.core.errors import SceneFormatError
from mtmc3d.io.submission import read_submission, write_submission
from mtmc3d.refine.config import RefineConfig
from mtmc3d.refine.refiner import refine_submission
from mtmc3d.refine.support import DetectionSupport, projected_xyxy, supported_start
from scene_factory import three_cameras
from test_refine import _parked, _table, _walk

SIZE = np.array([0.6, 0.46, 1.8])


def _det_rows(cam, frame: int, x: float, y: float, cls: int) -> str:
    box, ok = projected_xyxy(cam, np.array([[x, y, 0.9]]), SIZE[None], np.zeros(1))
    assert ok[0]
    l, t, r, b = box[0]
    return f"{frame + 1},-1,{l:.2f},{t:.2f},{r - l:.2f},{b - t:.2f},0.9,{cls}\n"  # MOT frames are 1-based


def _scene(tmp_path: Path) -> tuple[dict, Path, Path]:
    """A person (id 1) walking from frame 20, seen by the detector from frame 14 (frame 13 missed, 12 seen
    again); a false track (id 2) standing from frame 40, with a detection of another class on frame 39 and
    one of its own class on frame 35; four parked tracks from frame 0."""
    cams = {c.id: c for c in three_cameras()}
    rows = _walk(1, range(20, 80), 3.0, 0.6) + _walk(2, range(40, 80), 6.0, 0.0, 5.0)
    rows += _parked(range(0, 80))
    sub = tmp_path / "sub.txt"
    write_submission(sub, _table(rows))
    dets = tmp_path / "detections"
    dets.mkdir()
    for cam in cams.values():
        text = "".join(_det_rows(cam, f, 3.0 + 0.6 * (f - 20) / 30.0, 4.0, 0) for f in (12, 14, 15, 16, 17, 18, 19))
        text += _det_rows(cam, 39, 6.0, 5.0, 1) + _det_rows(cam, 35, 6.0, 5.0, 0)
        (dets / f"{cam.id}.txt").write_text(text)
    return cams, sub, dets


def test_false_start_cut_and_true_start_kept(tmp_path: Path) -> None:
    cams, sub, dets = _scene(tmp_path)
    out = tmp_path / "o.txt"
    cfg = RefineConfig(relink=False, head_support=True)
    s = refine_submission(sub, out, cameras=cams, config=cfg, head_frames=8, unseen_fraction=0.0, detections=dets)
    t = read_submission(out)
    assert t.frame[t.object_id == 1].min() == 14  # supported back to 14; the missed frame 13 ends it
    assert t.frame[t.object_id == 2].min() == 40  # no detection of its class next to its start: not extended
    assert s.head_rows == 6 and s.head_cut_rows == 2 + 8
    # without the detections (or with the switch off) both are extended by the full delay
    for kw in ({"detections": None}, {"config": RefineConfig(relink=False, head_support=False)}):
        args = {"config": cfg, "detections": dets, **kw}
        s = refine_submission(sub, out, cameras=cams, head_frames=8, unseen_fraction=0.0, **args)
        t = read_submission(out)
        assert t.frame[t.object_id == 1].min() == 12 and t.frame[t.object_id == 2].min() == 32
        assert s.head_rows == 16 and s.head_cut_rows == 0


def test_support_keeps_only_the_frames_asked_for(tmp_path: Path) -> None:
    cams, _, dets = _scene(tmp_path)
    frames = np.zeros(100, dtype=bool)
    frames[14:20] = True
    sup = DetectionSupport(dets, cams, frames, iou=0.3)
    assert sup.kept_rows == 6 * len(cams)
    assert sup.cameras_of(0) == list(cams) and sup.cameras_of(0b101) == ["Camera", "Camera_02"]
    f = np.arange(12, 20)
    x = 3.0 + 0.6 * (f - 20) / 30.0
    ok = sup.supported(f, np.column_stack([x, np.full(8, 4.0), np.full(8, 0.9)]), np.tile(SIZE, (8, 1)),
                       np.zeros(8), 0, ["Camera_01"])
    assert ok.tolist() == [False, False, True, True, True, True, True, True]  # frame 12 was not kept
    assert supported_start(ok) == 6 and supported_start(np.array([True, False])) == 0
    assert supported_start(np.ones(3, bool)) == 3 and supported_start(np.zeros(0, bool)) == 0


def test_bad_detection_file_is_named(tmp_path: Path) -> None:
    cams, _, dets = _scene(tmp_path)
    (dets / "Camera_01.txt").write_text("1,-1,10,10,5,5,0.9,0\n2,-1,10,x,5,5,0.9,0\n")
    with pytest.raises(SceneFormatError, match=r"Camera_01.txt: line 2"):
        DetectionSupport(dets, cams, np.ones(10, bool))
    with pytest.raises(SceneFormatError, match="no detection file"):
        DetectionSupport(tmp_path, cams, np.ones(10, bool))


def test_refine_command_detections(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from scene_factory import make_scene

    scene = make_scene(tmp_path / "Warehouse_005", frames=3)
    _, sub, dets = _scene(tmp_path)
    out = tmp_path / "r.txt"
    assert main(["refine", str(sub), "--scene", str(scene), "-o", str(out), "--detections", str(dets)]) == 0
    assert f"detections {dets}" in capsys.readouterr().out
    assert main(["refine", str(sub), "--scene", str(scene), "-o", str(out), "--detections",
                 str(tmp_path / "nope")]) == 2
    assert "--detections" in capsys.readouterr().err
