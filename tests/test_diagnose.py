"""mtmc3d diagnose on tiny hand-built sequences whose figures are counted by hand (see each test's comment)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mtmc3d.cli import main
from mtmc3d.core.errors import ConfigError, SceneFormatError
from mtmc3d.core.types import Boxes3D
from mtmc3d.eval.diagnose import DiagnoseConfig, _yaw_error_deg, diagnose
from mtmc3d.io.ground_truth import GTFrame, write_ground_truth
from mtmc3d.io.submission import BoxTable, write_submission

PERSON, FORKLIFT = 0, 1
SIZE = (0.6, 0.46, 1.9)


def table(rows: list[tuple], scene: int = 1) -> BoxTable:
    """Rows ``(frame, class, id, x, y[, yaw[, size]])`` -> BoxTable (z = 0.95, default size)."""
    if not rows:
        return BoxTable.empty()
    f = np.array([r[0] for r in rows])
    c = np.array([r[1] for r in rows])
    i = np.array([r[2] for r in rows])
    centre = np.array([[r[3], r[4], 0.95] for r in rows], dtype=float)
    yaw = np.array([r[5] if len(r) > 5 else 0.0 for r in rows], dtype=float)
    size = np.array([r[6] if len(r) > 6 else SIZE for r in rows], dtype=float)
    return BoxTable(np.full(len(rows), scene), c, i, f, centre, size, yaw)


def walk(oid: int, frames, cls: int = PERSON, x0: float = 0.0, step: float = 0.05, y: float = 0.0, **kw) -> list:
    """An object moving along x by ``step`` metres per frame (0.05 m/frame = 1.5 m/s at 30 fps)."""
    yaw = kw.get("yaw", 0.0)
    return [(f, cls, oid, x0 + step * f, y, yaw) for f in frames]


def run(gt_rows, pred_rows, visible=None, **cfg):
    gt = table(gt_rows)
    vis = np.ones(len(gt), dtype=bool) if visible is None else np.asarray(visible)
    d = diagnose(gt, vis, table(pred_rows), DiagnoseConfig(**cfg))
    return d, d.to_json()


def test_perfect_prediction():
    # one person, 20 frames, predicted exactly under another id: 1 id per object, nothing missed or false
    gt = walk(1, range(20))
    d, j = run(gt, [(f, c, 7, x, y, yaw) for f, c, _, x, y, yaw in gt])
    s = j["classes"][0]
    assert s["class"] == "Person" and s["gt_objects"] == 1 and s["pred_ids"] == 1
    assert s["matched_rows"] == 20 and s["id_switches"] == 0 and s["fragments"] == 0
    assert s["ids_per_object"] == {"objects": 1, "mean": 1.0, "max": 1, "histogram": {"1": 1}}
    assert s["missed"]["total"] == 0 and s["false"]["total"] == 0
    assert s["centre_error_m"] == {"p50": 0.0, "p90": 0.0}
    assert s["teleports"] == {"events": 0, "ids": 0, "largest": None}
    assert j["overall"]["matched_rows"] == 20 and d.overall.ids_per_object.tolist() == [1]


def test_id_switch():
    # frames 0-9 predicted as id 7, frames 10-19 as id 8: one switch, two ids for the object, no fragment
    gt = walk(1, range(20))
    pred = [(f, c, 7 if f < 10 else 8, x, y) for f, c, _, x, y, _ in gt]
    _, j = run(gt, pred)
    s = j["overall"]
    assert s["id_switches"] == 1 and s["fragments"] == 0 and s["pred_ids"] == 2
    assert s["ids_per_object"]["mean"] == 2.0 and s["ids_per_object"]["histogram"] == {"2": 1}


def test_duplicate_track_keeps_the_previous_match():
    # id 7 follows 0.3 m off the object in frames 0-9; from frame 5 id 8 sits exactly on it. CLEAR keeps id 7
    # (continuation), so no switch, and id 8's 5 rows are false 'duplicate' rows (within the gate of a GT
    # object already matched to another prediction).
    gt = walk(1, range(10))
    pred = [(f, c, 7, x, y + 0.3) for f, c, _, x, y, _ in gt] + [(f, c, 8, x, y) for f, c, _, x, y, _ in gt if f >= 5]
    _, j = run(gt, pred, min_matched_frames=5)
    s = j["overall"]
    assert s["id_switches"] == 0 and s["matched_rows"] == 10
    assert s["false"] == {"total": 5, "duplicate": 5, "no_object": 0}
    assert s["ids_per_object"]["mean"] == 1.0
    assert s["centre_error_m"]["p50"] == pytest.approx(0.3)


def test_fragment_and_no_track_misses():
    # GT visible in frames 0-29, predicted in 0-9 and 15-29: one fragment; frames 10-14 are missed more than
    # 10 frames after the object became visible: 5 'no_track' misses
    gt = walk(1, range(30))
    pred = [(f, c, 7, x, y) for f, c, _, x, y, _ in gt if not 10 <= f < 15]
    _, j = run(gt, pred)
    s = j["overall"]
    assert s["fragments"] == 1 and s["id_switches"] == 0
    assert s["missed"] == {"total": 5, "invisible": 0, "confirmation_delay": 0, "no_track": 5}


def test_missed_rows_by_cause():
    # object 1, frames 0-29: invisible 0-4 and 20-22; predicted in 8-16 and 26-29 (K = 10).
    # missed: 0-4, 20-22 invisible (8); onsets at 5 and 23 -> 5, 6, 7, 23, 24, 25 confirmation delay (6);
    # 17, 18, 19 are 12-14 frames after the onset -> no_track (3). Matched runs 8-16, 26-29: 1 fragment.
    # object 2 (Forklift), visible in frames 0-4 and 10-14 (absent in between), never predicted, K = 3:
    # onsets 0 and 10 -> 0, 1, 2, 10, 11, 12 delay (6), 3, 4, 13, 14 no_track (4).
    gt1 = walk(1, range(30))
    vis1 = [not (f < 5 or 20 <= f <= 22) for f in range(30)]
    pred = [(f, c, 7, x, y) for f, c, _, x, y, _ in gt1 if 8 <= f <= 16 or f >= 26]
    _, j = run(gt1, pred, visible=vis1)
    s = j["overall"]
    assert s["missed"] == {"total": 17, "invisible": 8, "confirmation_delay": 6, "no_track": 3}
    assert s["matched_rows"] == 13 and s["fragments"] == 1

    gt2 = walk(2, [*range(5), *range(10, 15)], cls=FORKLIFT, y=5.0)
    _, j = run(gt2, [], confirmation_frames=3)
    assert j["overall"]["missed"] == {"total": 10, "invisible": 0, "confirmation_delay": 6, "no_track": 4}
    assert j["overall"]["false"]["total"] == 0


def test_teleports():
    # Forklift id 3 (max 4 m/s = 0.133 m per frame at 30 fps): x = 0, 0.1 at frame 1 (3 m/s: ok), 1.1 at frame 3
    # (1 m in 2 frames = 15 m/s: teleport), 1.3 at frame 6 (0.2 m in 3 frames = 2 m/s: ok), 2.0 at frame 8
    # (0.7 m in 2 frames = 10.5 m/s: teleport). No GT: all 6 rows (with a person) are 'no_object' false rows.
    pred = [(0, FORKLIFT, 3, 0.0, 0.0), (1, FORKLIFT, 3, 0.1, 0.0), (3, FORKLIFT, 3, 1.1, 0.0),
            (6, FORKLIFT, 3, 1.3, 0.0), (8, FORKLIFT, 3, 2.0, 0.0), (8, PERSON, 3, 9.0, 9.0)]
    d, j = run([], pred)
    t = j["classes"][1]["teleports"]
    assert t["events"] == 2 and t["ids"] == 1
    assert t["largest"] == {"jump_m": pytest.approx(1.0), "class": "Forklift", "object_id": 3, "frame": 3,
                            "prev_frame": 1}
    assert j["overall"]["false"] == {"total": 6, "duplicate": 0, "no_object": 6}
    assert np.allclose(d.per_class[FORKLIFT].speed, [3.0, 15.0, 2.0, 10.5])
    # a 0.6 m slack beyond max_speed * dt (0.267 m over 2 frames): only the 1 m jump is left
    _, j = run([], pred, teleport_slack=0.6)
    assert j["overall"]["teleports"]["events"] == 1
    # a per-class max speed of 20 m/s: no teleport
    _, j = run([], pred, max_speed=(3.0, 20.0, 3.0, 3.0, 2.0, 2.0))
    assert j["overall"]["teleports"]["events"] == 0


@pytest.mark.parametrize(("pred", "gt", "deg"), [
    (0.0, 0.0, 0.0), (math.pi, 0.0, 0.0), (math.pi + 0.1, 0.0, math.degrees(0.1)), (math.pi / 2, 0.0, 90.0),
    (3.0, -3.0, math.degrees(2 * math.pi - 6.0)), (-0.2, 0.2, math.degrees(0.4)),
])
def test_yaw_error_modulo_180(pred, gt, deg):
    assert _yaw_error_deg(np.array([pred]), np.array([gt]))[0] == pytest.approx(deg)


def test_yaw_moving_vs_still_and_size_error():
    # object 1 walks at 1.5 m/s (moving) and is predicted with yaw + pi (error 0); object 2 stands still and is
    # predicted 45 deg off (gross); sizes off by (0.1, 0.2, 0) -> L1 0.3 m
    gt = walk(1, range(20)) + [(f, PERSON, 2, 5.0, 5.0, 0.0) for f in range(20)]
    big = (0.7, 0.66, 1.9)
    pred = [(f, PERSON, 7, x, y, math.pi, big) for f, _, _, x, y, _ in walk(1, range(20))]
    pred += [(f, PERSON, 8, 5.0, 5.0, math.pi / 4) for f in range(20)]
    _, j = run(gt, pred)
    y = j["overall"]["yaw_error_deg"]
    assert y["moving"]["rows"] == 20 and y["still"]["rows"] == 20
    assert y["moving"]["p90"] == pytest.approx(0.0, abs=1e-9) and y["moving"]["gross_fraction"] == 0.0
    assert y["still"]["p50"] == pytest.approx(45.0) and y["still"]["gross_fraction"] == 1.0
    assert j["overall"]["size_error_m"]["l1"]["p90"] == pytest.approx(0.3)


def test_gate():
    # a prediction 1.2 m away never matches with the 1 m gate; with a 1.5 m gate it does
    gt = walk(1, range(5))
    pred = [(f, c, 7, x, y + 1.2) for f, c, _, x, y, _ in gt]
    _, j = run(gt, pred, min_matched_frames=1)
    assert j["overall"]["matched_rows"] == 0 and j["overall"]["false"]["no_object"] == 5
    _, j = run(gt, pred, min_matched_frames=1, max_distance=1.5)
    assert j["overall"]["matched_rows"] == 5


def test_empty():
    d, j = run([], [])
    assert d.per_class == {} and j["classes"] == []
    o = j["overall"]
    assert o["gt_rows"] == o["pred_rows"] == o["matched_rows"] == 0
    assert o["missed"]["total"] == o["false"]["total"] == o["teleports"]["events"] == 0
    assert o["centre_error_m"] == {"p50": None, "p90": None} and o["ids_per_object"]["mean"] is None
    json.dumps(j, allow_nan=False)


def test_repeated_id_in_a_frame_is_an_error():
    pred = [(3, PERSON, 7, 0.0, 0.0), (3, PERSON, 7, 1.0, 0.0)]
    with pytest.raises(SceneFormatError, match=r"sub.txt: frame 3: field 'object id': Person 7"):
        diagnose(BoxTable.empty(), np.zeros(0, bool), table(pred), pred_source="sub.txt")


# --------------------------------------------------------------------------------------------------------------
# the command
# --------------------------------------------------------------------------------------------------------------


def _write_scene(tmp_path):
    """GT: a person (id 1) walking over frames 0-19, invisible in frames 0-1; prediction: id 7 from frame 5."""
    frames = []
    for f in range(20):
        boxes = Boxes3D(centre=np.array([[0.05 * f, 0.0, 0.95]]), size=np.array([SIZE]), yaw=np.zeros(1),
                        class_id=np.array([PERSON]), track_id=np.array([1]))
        vis = {} if f < 2 else {"Camera": (np.array([1]), np.array([[10.0, 10.0, 50.0, 120.0]]))}
        frames.append((f, GTFrame(boxes=boxes, visible=vis)))
    gt = tmp_path / "ground_truth.json"
    write_ground_truth(gt, frames)
    pred = tmp_path / "sub.txt"
    write_submission(pred, table(walk(7, range(5, 20)), scene=4))
    return gt, pred


def test_cli_writes_json_and_html(tmp_path, capsys):
    gt, pred = _write_scene(tmp_path)
    out_json, out_html = tmp_path / "d.json", tmp_path / "page.html"
    assert main(["diagnose", "--gt", str(gt), "--pred", str(pred), "--json", str(out_json),
                 "--html", str(out_html), "--max-speed", "Person=2"]) == 0
    text = capsys.readouterr().out
    assert "Person" in text and "conf delay" in text and "no teleports" in text
    j = json.loads(out_json.read_text())
    assert j["scene_id"] == 4 and j["config"]["max_speed"][0] == 2.0
    # missed frames 0-4: 0, 1 invisible; 2, 3, 4 within 10 frames of the onset at frame 2
    assert j["overall"]["missed"] == {"total": 5, "invisible": 2, "confirmation_delay": 3, "no_track": 0}
    assert j["overall"]["ids_per_object"]["mean"] == 1.0
    page = out_html.read_text()
    assert page.count("data:image/png;base64,") == 4 and "Missed and false rows" in page
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.json", "ground_truth.json", "page.html", "sub.txt"]


def test_cli_errors(tmp_path, capsys):
    gt, pred = _write_scene(tmp_path)
    two = tmp_path / "two.txt"
    write_submission(two, BoxTable.concat([table(walk(7, range(3)), scene=4), table(walk(7, range(3)), scene=5)]))
    assert main(["diagnose", "--gt", str(gt), "--pred", str(two)]) == 2
    assert "several scenes (4, 5); choose one with --scene-id" in capsys.readouterr().err
    assert main(["diagnose", "--gt", str(gt), "--pred", str(two), "--scene-id", "6"]) == 2
    assert "no rows of scene 6; scene ids present: 4, 5" in capsys.readouterr().err
    assert main(["diagnose", "--gt", str(gt), "--pred", str(two), "--scene-id", "5"]) == 0
    capsys.readouterr()
    bad = tmp_path / "bad.json"
    bad.write_text('{"0": [{"object type": "Person", "object id": 1, "3d location": [0, 0]}]}')
    assert main(["diagnose", "--gt", str(bad), "--pred", str(pred)]) == 2
    err = capsys.readouterr().err
    assert "bad.json: frame 0: object 1: field '3d location'" in err and "Traceback" not in err
    with pytest.raises(ConfigError, match="--max-speed 'Walker=3'"):
        from mtmc3d.commands.diagnose import parse_max_speed

        parse_max_speed(["Walker=3"])
