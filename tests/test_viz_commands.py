"""``mtmc3d render`` and ``mtmc3d bev`` on a tiny hand-built scene (no video: grey canvas)."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.cli import main
from mtmc3d.commands.render import parse_frames
from mtmc3d.core.errors import ConfigError
from mtmc3d.io.ground_truth import read_ground_truth
from mtmc3d.io.submission import BoxTable, write_submission
from mtmc3d.io.video import VideoReader
from scene_factory import make_scene


@pytest.fixture()
def scene(tmp_path):
    root = make_scene(tmp_path / "scene", frames=8, width=160, height=90)
    gt = read_ground_truth(root / "ground_truth.json").to_table(4)
    other = BoxTable(np.full(len(gt), 9), gt.class_id, gt.object_id, gt.frame, gt.centre, gt.size, gt.yaw)
    write_submission(tmp_path / "pred.txt", gt)
    write_submission(tmp_path / "two_scenes.txt", BoxTable.concat([gt, other]))
    return root, tmp_path


@pytest.mark.parametrize("text, expected", [(None, (None, None)), ("2:5", (2, 5)), (":5", (None, 5)),
                                            ("3:", (3, None)), (":", (None, None))])
def test_parse_frames(text, expected):
    assert parse_frames(text) == expected


@pytest.mark.parametrize("text", ["5", "a:b", "5:2", "-1:3", "1:2:3"])
def test_parse_frames_rejects(text):
    with pytest.raises(ConfigError, match="--frames"):
        parse_frames(text)


def test_render_mp4_and_png(scene, capsys):
    root, tmp = scene
    assert main(["render", str(root), "--pred", str(tmp / "pred.txt"), "--camera", "Camera_01", "--gt",
                 "--frames", "2:6", "-o", str(tmp / "r.mp4")]) == 0
    with VideoReader(tmp / "r.mp4") as r:
        assert r.frame_count == 4 and r.size == (160, 90)
    assert main(["render", str(root), "--pred", str(tmp / "pred.txt"), "--camera", "Camera", "--frame", "3",
                 "-o", str(tmp / "r.png")]) == 0
    import cv2

    img = cv2.imread(str(tmp / "r.png"))
    assert img.shape == (90, 160, 3)
    assert "wrote" in capsys.readouterr().out


@pytest.mark.slow
def test_bev_png_and_mp4(scene):
    root, tmp = scene
    assert main(["bev", str(root), "--pred", str(tmp / "two_scenes.txt"), "--scene-id", "4", "--gt",
                 "--frame", "3", "--set", "viz.dpi=40", "-o", str(tmp / "b.png")]) == 0
    assert (tmp / "b.png").stat().st_size > 0
    assert main(["bev", str(root), "--gt", "--layout", "overlay", "--no-cameras", "-o", str(tmp / "g.png")]) == 0
    assert main(["bev", str(root), "--pred", str(tmp / "pred.txt"), "--frames", "1:5", "-o",
                 str(tmp / "b.mp4")]) == 0
    with VideoReader(tmp / "b.mp4") as r:
        assert r.frame_count == 4


@pytest.mark.parametrize("argv, message", [
    (["bev", "{root}", "-o", "{tmp}/x.png"], "nothing to draw"),
    (["bev", "{root}", "--gt", "-o", "{tmp}/x.gif"], ".png or .mp4"),
    (["bev", "{root}", "--pred", "{tmp}/two_scenes.txt", "-o", "{tmp}/x.png"], "--scene-id"),
    (["render", "{root}", "--gt", "--camera", "Camera_07", "-o", "{tmp}/x.mp4"], "Camera_07"),
    (["render", "{root}", "--gt", "--camera", "Camera", "--set", "viz.nope=1", "-o", "{tmp}/x.mp4"], "viz.nope"),
    (["render", "{root}", "--pred", "{tmp}/missing.txt", "--camera", "Camera", "-o", "{tmp}/x.mp4"], "missing.txt"),
])
def test_errors_name_the_problem(scene, capsys, argv, message):
    root, tmp = scene
    assert main([a.format(root=root, tmp=tmp) for a in argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp / "x.png").exists() and not (tmp / "x.mp4").exists()
