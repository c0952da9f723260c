"""The HTML report: self-contained, every referenced file exists, escaped text, deterministic, charts."""

from __future__ import annotations

import base64
import struct
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest

from mtmc3d.viz.plots import per_class_bars, rows_bars, timings_bars
from mtmc3d.viz.report import Section, scene_figures, write_report

ROWS = [{"name": "Baseline", "HOTA": 0.41, "DetA": 0.5, "AssA": 0.34, "LocA": 0.8},
        {"name": "+ Yaw Refinement", "HOTA": 0.54, "DetA": 0.62, "AssA": 0.47, "LocA": 0.84,
         "submission": "rows/yaw.txt"}]
PER_CLASS = {"Person": {"HOTA": 0.6, "DetA": 0.6, "AssA": 0.6, "LocA": 0.85},
             "Forklift": {"HOTA": 0.4, "DetA": 0.5, "AssA": float("nan"), "LocA": 0.7}}
TIMINGS = {"sct": 0.4, "mtmc": 0.8, "lift": 3.1}


class Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[tuple[str, str]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("src", "href") and v is not None:
                self.refs.append((tag, v))

    def handle_data(self, data):
        self.text.append(data)


def parse(path: Path) -> Refs:
    p = Refs()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def png(path: Path, w: int, h: int) -> Path:
    img = np.zeros((h, w, 3), np.uint8)
    img[:, : w // 2] = (0, 128, 255)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img)
    return path


def check_refs(report: Path) -> list[bytes]:
    """Every src / href resolves: a data: PNG, an in-page anchor, or a file that exists. Returns image bytes."""
    images = []
    for tag, ref in parse(report).refs:
        if ref.startswith("#"):
            continue
        if ref.startswith("data:"):
            head, _, payload = ref.partition(",")
            assert head in ("data:image/png;base64", "data:image/webp;base64")
            data = base64.b64decode(payload)
            assert data[:8] == b"\x89PNG\r\n\x1a\n" or (data[:4] == b"RIFF" and data[8:12] == b"WEBP")
            images.append(data)
            continue
        assert "://" not in ref and not ref.startswith("/"), ref  # relative only
        target = report.parent / ref
        assert target.is_file(), ref
        if tag == "img":
            images.append(target.read_bytes())
    return images


@pytest.mark.slow
@pytest.mark.parametrize("embed", [True, False])
def test_full_report(tmp_path, embed):
    out = tmp_path / "out"
    inside = png(out / "bev.png", 700, 300)
    outside = png(tmp_path / "elsewhere" / "cam.png", 160, 90)
    (out / "track1.txt").parent.mkdir(exist_ok=True)
    (out / "track1.txt").write_text("0 0 1 0 1 1 1 1 1 1 0\n")
    report = write_report(out, title="demo <scene & co>", subtitle="3 cameras", metrics_rows=ROWS,
                          per_class=PER_CLASS, timings=TIMINGS,
                          images=[("bird's eye", inside, "wide"), ("camera", outside)],
                          extra_sections=[Section("Config", text="one\n\ntwo <b>", pre="[sct]\nx = 1",
                                                  rows=[{"k": "a", "v": 1}])],
                          links=[("submission", out / "track1.txt")], embed_images=embed)
    assert report == out / "report.html" and report.stat().st_size > 0
    html_text = report.read_text(encoding="utf-8")
    assert html_text.startswith("<!DOCTYPE html>") and "<style>" in html_text
    assert "<script" not in html_text and "&lt;scene &amp; co&gt;" in html_text and "two &lt;b&gt;" in html_text
    images = check_refs(report)
    assert len(images) == 2 + 3  # two given figures + metric-rows, per-class and timing charts
    for name in ("metrics.png", "per_class.png", "timings.png"):
        assert (out / name).stat().st_size > 0
    if not embed:
        assert (out / "report_files" / "cam.png").is_file()
    text = " ".join(parse(report).text)
    for word in ("Baseline", "+ Yaw Refinement", "Person", "Forklift", "lift", "0.540", "rows/yaw.txt"):
        assert word in text
    assert '<td class="best">0.540</td>' in html_text  # best HOTA row is highlighted
    assert html_text.count('<figure class="wide">') == 1 + 3 and html_text.count("<figure>") == 1
    assert not list(out.glob(".*.tmp"))  # atomic write leaves no temporary file


@pytest.mark.slow
def test_report_is_deterministic(tmp_path):
    kw = dict(title="t", metrics_rows=ROWS, per_class=PER_CLASS, timings=TIMINGS)
    a = write_report(tmp_path / "a", **kw).read_text()
    b = write_report(tmp_path / "b", **kw).read_text()
    assert a == b


def test_empty_report(tmp_path):
    report = write_report(tmp_path, title="nothing")
    assert "Nothing to report" in report.read_text() and check_refs(report) == []


def test_missing_files_are_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="gone.png"):
        write_report(tmp_path, title="t", images=[("x", tmp_path / "gone.png")])
    with pytest.raises(FileNotFoundError, match="gone.mp4"):
        write_report(tmp_path, title="t", links=[("x", tmp_path / "gone.mp4")])
    assert not (tmp_path / "report.html").exists()


def test_timings_with_columns_and_charts(tmp_path):
    report = write_report(tmp_path, title="t", timings={"sct": {"seconds": 1.5, "ms_per_frame": 3.0}})
    text = report.read_text()
    assert "ms_per_frame" in text and "3.000" in text and not (tmp_path / "timings.png").exists()


@pytest.mark.parametrize("make", [
    lambda p: per_class_bars(PER_CLASS, p),
    lambda p: per_class_bars({}, p),
    lambda p: rows_bars(ROWS, p),
    lambda p: timings_bars(TIMINGS, p),
    lambda p: timings_bars({}, p),
])
def test_charts(tmp_path, make):
    path = make(tmp_path / "c.png")
    head = path.read_bytes()[:24]
    w, h = struct.unpack(">II", head[16:24])
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and w > 100 and h > 100


def test_bad_layout_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="layout"):
        write_report(tmp_path, title="t", images=[("x", png(tmp_path / "a.png", 10, 10), "huge")])


@pytest.mark.slow
def test_scene_figures_feed_the_report(tmp_path):
    from PIL import Image

    from mtmc3d.io.ground_truth import read_ground_truth
    from mtmc3d.io.scene import Scene
    from scene_factory import make_scene

    root = make_scene(tmp_path / "scene", frames=6, width=160, height=90)
    scene = Scene.open(root)
    gt = read_ground_truth(scene.gt_path).to_table(0)
    figs = scene_figures(tmp_path / "out", scene, gt, gt)
    assert [f[2] for f in figs] == ["wide", "wide", "tile", "tile", "tile"]
    assert "frame 3" in figs[0][0]  # every frame has 3 GT boxes: the middle of the busiest frames
    # every camera, in the calibration's order (not only those that see most)
    assert [f[0].split(",")[0] for f in figs[2:]] == list(scene.cameras) == ["Camera", "Camera_01", "Camera_02"]
    for _, path, _ in figs:
        assert path.parent == tmp_path / "out" and path.stat().st_size > 0
    assert cv2.imread(str(figs[2][1])).shape == (90, 160, 3)
    with Image.open(figs[1][1]) as anim:  # the animated bird's-eye preview: one picture per frame
        assert anim.format == "WEBP" and anim.n_frames == 6 and anim.is_animated
    assert [f[2] for f in scene_figures(tmp_path / "two", scene, gt, gt, max_cameras=2)].count("tile") == 2
    report = write_report(tmp_path / "out", title="t", images=figs)
    assert len(check_refs(report)) == 5


def test_numbers_of_a_column_share_one_format(tmp_path):
    rows = [{"name": "a", "MOTA": 1.6667, "seconds": 0.4531, "GT rows": 60},
            {"name": "b", "MOTA": 86.666, "seconds": 6.3529, "GT rows": 13}]
    text = write_report(tmp_path, title="t", metrics_rows=rows, charts=False).read_text()
    for cell in (">1.67<", ">86.67<", ">0.453<", ">6.353<", ">60<", ">13<"):
        assert cell in text, cell
    assert ">1.667<" not in text


def test_timings_are_nested_under_their_parent_with_shares(tmp_path):
    from mtmc3d.viz.report import nest_stages

    timings = {"sct": 1.0, "observe.depth_read": 0.5, "lift.dbscan": 1.5, "lift": 3.0, "observe": 2.0,
               "lift.dbscan.grid": 0.3, "orphan.part": 0.2}
    assert nest_stages(list(timings)) == [("sct", 0), ("lift", 0), ("lift.dbscan", 1), ("lift.dbscan.grid", 2),
                                          ("observe", 0), ("observe.depth_read", 1), ("orphan.part", 0)]
    text = write_report(tmp_path, title="t", timings=timings, charts=False).read_text()
    body = text[text.index("<tbody>", text.index('id="timings"')):]
    stages = [c.split(">")[-1] for c in body.split("</td>")[::4]][:8]
    assert stages == ["sct", "lift", "dbscan", "grid", "observe", "depth_read", "orphan.part", "total"]
    # total = 1 + 3 + 2 + 0.2 (an orphan sub-stage has no parent to be inside): 6.2 s
    assert "<td>total</td><td>6.200</td><td>100.0</td>" in text
    assert 'padding-left:30px">dbscan</td><td>1.500</td><td>24.2</td><td>50.0</td>' in text  # of total, of lift
    assert 'padding-left:48px">grid</td><td>0.300</td><td>4.8</td><td>20.0</td>' in text  # of dbscan


def test_hota_alpha_curves_section(tmp_path):
    from mtmc3d.viz.plots import alpha_curves

    alphas = [round(0.05 * k, 2) for k in range(1, 20)]
    curves = {"Person": {"HOTA": [90.0 - 4 * k for k in range(19)], "DetA": [95.0] * 19, "AssA": [80.0] * 19},
              "Forklift": {"HOTA": [60.0] * 19, "DetA": [70.0] * 19, "AssA": [50.0] * 19}}
    report = write_report(tmp_path, title="t", alpha_curves=(alphas, curves))
    text = report.read_text()
    assert 'id="hota-alpha"' in text and "HOTA(alpha)" in text and (tmp_path / "hota_alpha.png").stat().st_size
    assert len(check_refs(report)) == 1
    with pytest.raises(ValueError, match="Person: 3 values for 19 alphas"):
        alpha_curves(alphas, {"Person": {"HOTA": [1.0, 2.0, 3.0]}}, tmp_path / "bad.png")


def test_best_values_are_marked_in_metric_columns_only(tmp_path):
    rows = [{"name": "a", "HOTA (location)": 60.0, "seconds": 9.0}, {"name": "b", "HOTA (location)": 50.0,
                                                                      "seconds": 1.0}]
    text = write_report(tmp_path, title="t", metrics_rows=rows, charts=False).read_text()
    assert '<td class="best">60.00</td>' in text and 'class="best">9.000' not in text and "<img" not in text


def test_tables_scroll_and_short_text_cells_stay_on_one_line(tmp_path):
    """Every table sits in a horizontal scroller (a wide one scrolls inside its section instead of squeezing its
    text columns into tall rows); text cells up to SHORT_TEXT characters do not wrap, longer ones do."""
    from mtmc3d.viz.report import SHORT_TEXT

    long = "x" * (SHORT_TEXT + 1)
    rows = [{"class": "Person", "at": "Forklift 9, frames 217->218", "note": long}]
    text = write_report(tmp_path, title="t", extra_sections=[Section("S", rows=rows)], charts=False).read_text()
    assert '<div class="tables"><table>' in text and "</table></div>" in text
    assert text.count("<table>") == text.count('<div class="tables"><table>')
    assert '<td class="text short">Forklift 9, frames 217-&gt;218</td>' in text
    assert f'<td class="text">{long}</td>' in text
    assert ".tables{overflow-x:auto}" in text and "td.short{white-space:nowrap}" in text


def test_timing_shares_count_sub_stages_once(tmp_path):
    text = write_report(tmp_path, title="t", timings={"sct": 1.0, "lift": 3.0, "lift.dbscan": 1.5},
                        charts=False).read_text()
    # total = 4 s (lift.dbscan is inside lift): shares 25 %, 75 %, 37.5 %; a total row of 4 s
    for cell in ("<td>25.0</td>", "<td>75.0</td>", "<td>37.5</td>", "<td>total</td><td>4.000</td><td>100.0</td>",
                 "<td>50.0</td>"):  # dbscan is 50 % of lift
        assert cell in text


def test_long_ablation_is_a_dot_plot_and_deterministic(tmp_path):
    """More than 8 rows: a dot plot (one line per row, its height growing with the rows), the same PNG bytes
    for the same rows; a NaN value leaves a gap instead of failing."""
    from mtmc3d.viz import plots

    rows = [{"name": f"+ step {k}", "HOTA": 40 + k, "DetA": 38 + k, "AssA": 42 + k, "LocA": 75 + 0.1 * k}
            for k in range(20)]
    rows[3]["AssA"] = float("nan")
    a = rows_bars(rows, tmp_path / "a.png")
    b = plots.rows_dots([r["name"] for r in rows], {m: [r[m] for r in rows] for m in ("HOTA", "DetA", "AssA", "LocA")},
                        tmp_path / "b.png")
    assert a.read_bytes() == b.read_bytes()
    assert rows_bars(rows, tmp_path / "c.png").read_bytes() == a.read_bytes()
    w, h = struct.unpack(">II", a.read_bytes()[16:24])
    w5, h5 = struct.unpack(">II", rows_bars(rows[:9], tmp_path / "d.png").read_bytes()[16:24])
    assert h > h5 > 100 and w == w5
