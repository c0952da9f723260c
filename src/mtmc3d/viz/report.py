"""The HTML report of a run: metrics table, per-class scores, stage timings, figures, extra sections.

``report.html`` is one self-contained file: inline CSS, no scripts, no web fonts, and every image embedded as
a base64 ``data:`` URI (by default). Embedding was chosen over relative links because the report is the
artefact a user opens, moves, attaches to an issue or downloads from CI: a single file cannot lose its
images, and the figures of a demo run are small (tens to a few hundred kB each; base64 adds a third).
``embed_images=False`` instead copies each image into ``<out_dir>/report_files/`` (unless it already lies
inside ``out_dir``) and links it by a relative path, for reports with many or large pictures. Links to other
files (videos, submissions) are always relative to the report folder and must exist.

The output is deterministic (no timestamps; the PNGs this module draws carry no run-dependent metadata) and
written atomically.
"""

from __future__ import annotations

import base64
import html
import math
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mtmc3d.io.atomic import atomic_write

HIGHER_IS_BETTER = ("HOTA", "DetA", "AssA", "LocA", "DetRe", "DetPr", "AssRe", "AssPr", "MOTA", "IDF1")
#: an image entry: (caption, path) or (caption, path, "wide" | "tile")
ImageSpec = tuple[Any, ...]
_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".svg": "image/svg+xml",
         ".gif": "image/gif", ".webp": "image/webp"}

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;margin:0;color:#1d232a;
background:#f5f6f8;line-height:1.45}
main{max-width:1180px;margin:0 auto;padding:24px 28px 48px}
header{background:#1f3a5f;color:#fff;padding:22px 28px}
header h1{margin:0 auto;max-width:1180px;font-size:1.6em;font-weight:600}
header p{margin:6px auto 0;max-width:1180px;opacity:.85}
nav{font-size:.9em;margin:0 0 12px}nav a{margin-right:14px;color:#1f3a5f}
section{background:#fff;border-radius:8px;box-shadow:0 1px 3px rgba(0,0,0,.08);padding:16px 22px;margin:18px 0}
h2{font-size:1.2em;margin:4px 0 12px;color:#1f3a5f}
table{border-collapse:collapse;font-size:.92em;margin:6px 0 10px}
th,td{padding:5px 12px;border-bottom:1px solid #e3e6ea;text-align:right;white-space:nowrap}
th{background:#eef1f5;font-weight:600}th:first-child,td:first-child{text-align:left}
.tables{overflow-x:auto}
td.text{text-align:left;white-space:normal;min-width:12em;font-family:ui-monospace,monospace;font-size:.9em}
td.short{white-space:nowrap}
td.best{font-weight:700;color:#0b6b3a}
.gallery{display:grid;grid-template-columns:repeat(auto-fill,minmax(460px,1fr));gap:14px 18px}
figure{margin:10px 0 8px}figure.wide{grid-column:1/-1}
figure img{width:100%;height:auto;border:1px solid #e3e6ea;border-radius:4px}
figure.wide img{width:auto;max-width:100%}
figcaption{font-size:.88em;color:#55606c;margin-top:4px}
pre{background:#f1f3f6;padding:10px 12px;border-radius:6px;overflow-x:auto;font-size:.85em}
.muted{color:#6b7580;font-size:.9em}footer{color:#8a939c;font-size:.8em;text-align:center;margin-top:30px}
"""


@dataclass(frozen=True)
class Section:
    """An extra report section. Everything given is shown, in the order text, table, preformatted, images."""

    title: str
    text: str = ""  #: plain text, paragraphs separated by blank lines (escaped, never raw HTML)
    rows: Sequence[Mapping[str, Any]] = ()  #: a table, one dict per row (keys = columns)
    pre: str = ""  #: preformatted text (a command line, a config file)
    images: Sequence[ImageSpec] = field(default_factory=tuple)  #: (caption, path[, "wide" | "tile"])


class _Percent(float):
    """A share in percent: printed with one decimal."""


def _fmt(v: Any, decimals: int | None = None) -> str:
    """One value as text; ``decimals`` is its column's (see :func:`_column_decimals`), None = by magnitude."""
    if isinstance(v, _Percent):
        return f"{float(v):.1f}" if math.isfinite(v) else "–"
    if isinstance(v, bool) or v is None:
        return "–" if v is None else str(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        if decimals is None:
            decimals = 3 if abs(v) < 10 else 2
        return f"{v:.{decimals}f}"
    return str(v)


def _column_decimals(values: Sequence[Any]) -> int | None:
    """One number format per column: the decimals of its largest finite float (3 below 10, else 2), so that
    0.453 and 6.353 or 1.67 and 86.67 line up; None for a column without floats."""
    floats = [abs(float(v)) for v in values if isinstance(v, float) and not isinstance(v, _Percent)
              and math.isfinite(v)]
    if not floats:
        return None
    return 3 if max(floats) < 10 else 2


SHORT_TEXT = 40  # table text cells of at most this many characters do not wrap


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _table(rows: Sequence[Mapping[str, Any]], first: str | None = None, highlight: Sequence[str] = (),
           indent: Sequence[int] = ()) -> str:
    """An HTML table of dict rows; the best (max) value of each column in ``highlight`` is bold; numbers of a
    column share one format; ``indent`` (one level per row) indents the first column (nested rows)."""
    if not rows:
        return '<p class="muted">(no rows)</p>'
    cols: list[str] = [first] if first else []
    for r in rows:
        cols.extend(k for k in r if k not in cols)
    best: dict[str, float] = {}
    if len(rows) > 1:
        for c in cols:
            if str(c).split(" ")[0] in highlight:  # "HOTA (location)" is a HOTA column too
                vals = [float(r[c]) for r in rows if _is_number(r.get(c)) and math.isfinite(float(r[c]))]
                if vals:
                    best[c] = max(vals)
    decimals = {c: _column_decimals([r.get(c) for r in rows]) for c in cols}
    out = ['<div class="tables"><table><thead><tr>', *(f"<th>{html.escape(str(c))}</th>" for c in cols),
           "</tr></thead><tbody>"]
    for k, r in enumerate(rows):
        out.append("<tr>")
        for c in cols:
            v = r.get(c)
            text = _fmt(v, decimals[c])
            cls = []
            if not _is_number(v) and c != cols[0]:
                cls.append("text")
                if len(text) <= SHORT_TEXT:  # a short text stays on one line
                    cls.append("short")
            if c in best and _is_number(v) and float(v) == best[c]:
                cls.append("best")
            attr = f' class="{" ".join(cls)}"' if cls else ""
            level = indent[k] if k < len(indent) and c == cols[0] else 0
            if level:
                attr += f' style="padding-left:{12 + 18 * level}px"'
            out.append(f"<td{attr}>{html.escape(text)}</td>")
        out.append("</tr>")
    out.append("</tbody></table></div>")  # wide tables scroll inside their section
    return "".join(out)


def _paragraphs(text: str) -> str:
    parts = [p.strip() for p in text.split("\n\n") if p.strip()]
    return "".join(f"<p>{html.escape(p).replace(chr(10), '<br>')}</p>" for p in parts)


class _Images:
    """Turns image paths into ``src`` values: data URIs, or relative paths of files under the report folder."""

    def __init__(self, out_dir: Path, embed: bool):
        self.out_dir = out_dir
        self.embed = embed

    def src(self, path: str | os.PathLike[str]) -> str:
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"report image {p}: file not found")
        if self.embed:
            mime = _MIME.get(p.suffix.lower(), "application/octet-stream")
            return f"data:{mime};base64,{base64.b64encode(p.read_bytes()).decode('ascii')}"
        out = self.out_dir.resolve()
        rp = p.resolve()
        if not rp.is_relative_to(out):
            dest = out / "report_files" / p.name
            dest.parent.mkdir(parents=True, exist_ok=True)
            if not dest.exists() or dest.read_bytes() != p.read_bytes():
                shutil.copyfile(p, dest)
            rp = dest
        return rp.relative_to(out).as_posix()

    def figures(self, images: Sequence[ImageSpec], wide: bool = False) -> str:
        """A gallery. An image is a tile (scaled to a column of a two-column grid: camera frames) unless its
        entry has a third element ``"wide"`` (a row of its own at natural size, up to the page width:
        bird's-eye plots, charts) or ``wide`` is set for all."""
        out = []
        for spec in images:
            caption, path = spec[0], spec[1]
            layout = spec[2] if len(spec) > 2 else ("wide" if wide else "tile")  # type: ignore[misc]
            if layout not in ("wide", "tile"):
                raise ValueError(f"report image {path}: layout {layout!r}, expected 'wide' or 'tile'")
            cap = html.escape(str(caption))
            cls = ' class="wide"' if layout == "wide" else ""
            out.append(f'<figure{cls}><img src="{html.escape(self.src(path), quote=True)}" alt="{cap}">'
                       f"<figcaption>{cap}</figcaption></figure>")
        return f'<div class="gallery">{"".join(out)}</div>'


def _parent(stage: str, names: Sequence[str]) -> str | None:
    """The nearest enclosing stage of ``stage`` among ``names`` (``a.b.c`` -> ``a.b``, else ``a``), or None."""
    parts = stage.split(".")
    for k in range(len(parts) - 1, 0, -1):
        if (p := ".".join(parts[:k])) in names:
            return p
    return None


def nest_stages(names: Sequence[str]) -> list[tuple[str, int]]:
    """``(stage, depth)`` in display order: each stage followed by its sub-stages (``parent.child`` names whose
    parent is present), recursively; otherwise in the given order. A dotted name without its parent is a
    top-level stage."""
    kids: dict[str | None, list[str]] = {}
    for n in names:
        kids.setdefault(_parent(n, names), []).append(n)
    out: list[tuple[str, int]] = []

    def walk(parent: str | None, depth: int) -> None:
        for n in kids.get(parent, []):
            out.append((n, depth))
            walk(n, depth + 1)

    walk(None, 0)
    return out


def _timings_rows(timings: Mapping[str, Any]) -> tuple[list[dict[str, Any]], list[int]]:
    """stage -> seconds, or stage -> {column: value} -> (table rows, indent level per row).

    Plain seconds are nested (:func:`nest_stages`: sub-stages under their parent, shown by their own name),
    with the share of the total (the sum of the top-level stages; sub-stages are inside their parent) and of
    the parent, and a total row at the end.
    """
    if not all(_is_number(v) for v in timings.values()):
        rows = []
        for stage, v in timings.items():
            row: dict[str, Any] = {"stage": stage}
            row.update(v if isinstance(v, Mapping) else {"seconds": v})
            rows.append(row)
        return rows, [0] * len(rows)
    names = list(timings)
    order = nest_stages(names)
    total = sum(float(timings[n]) for n, d in order if d == 0)
    rows, levels = [], []
    for stage, depth in order:
        v = float(timings[stage])
        parent = _parent(stage, names)
        of_parent = float(timings[parent]) if parent is not None else float("nan")
        rows.append({"stage": stage[len(parent) + 1:] if parent else stage, "seconds": v,
                     "share of total (%)": _Percent(100.0 * v / total if total > 0 else float("nan")),
                     "share of parent (%)": _Percent(100.0 * v / of_parent if of_parent > 0 else float("nan"))})
        levels.append(depth)
    if len(rows) > 1:
        rows.append({"stage": "total", "seconds": total, "share of total (%)": _Percent(100.0 if total > 0 else "nan"),
                     "share of parent (%)": _Percent("nan")})
        levels.append(0)
    return rows, levels


def write_report(out_dir: str | os.PathLike[str], *, title: str,
                 metrics_rows: Sequence[Mapping[str, Any]] = (),
                 per_class: Mapping[str, Mapping[str, Any]] | None = None,
                 timings: Mapping[str, Any] | None = None,
                 images: Sequence[ImageSpec] = (),
                 extra_sections: Sequence[Section] = (),
                 links: Sequence[tuple[str, str | os.PathLike[str]]] = (),
                 subtitle: str = "", embed_images: bool = True, charts: bool = True,
                 metrics: Sequence[str] = ("HOTA", "DetA", "AssA", "LocA"),
                 alpha_curves: tuple[Sequence[float], Mapping[str, Mapping[str, Sequence[float]]]] | None = None
                 ) -> Path:
    """Write ``<out_dir>/report.html`` and return its path.

    Args:
        title, subtitle: page heading (plain text).
        metrics_rows: one dict per run / ablation row: ``name`` plus metric values (any further keys become
            columns; the best value of each ``HIGHER_IS_BETTER`` column is bold).
        per_class: class name -> {metric: value}; shown as a table and (``charts``) a bar chart
            ``per_class.png`` written into ``out_dir``.
        timings: stage -> seconds (a share column and a total row are added; ``parent.child`` names are
            sub-stages, not added to the total), or stage -> {column: value} (e.g. ``seconds``,
            ``ms_per_frame``); with plain seconds and ``charts`` also a bar chart ``timings.png``.
        images: (caption, path) or (caption, path, "wide" | "tile") figures shown in the "Figures" section, in
            order; tiles (default) share a two-column grid, "wide" ones get a row at natural size.
        extra_sections: further :class:`Section` s after the figures.
        links: (label, path) of other outputs (videos, submission files) linked relative to the report.
        embed_images: embed images as base64 (default, see module docstring) or link copies in the folder.
        charts: draw the per-class, metric-row and timing charts.
        metrics: metric columns charted for ``metrics_rows`` / ``per_class``.
        alpha_curves: ``(alphas, class name -> {"HOTA" | "DetA" | "AssA": one value per alpha})`` (the eval
            JSON's ``alphas`` / ``curves``): a HOTA(alpha) chart ``hota_alpha.png`` after the per-class table.
    """
    from mtmc3d import __version__
    from mtmc3d.viz import plots

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    imgs = _Images(out, embed_images)
    body: list[tuple[str, str, str]] = []  # (anchor, heading, html)
    if metrics_rows:
        part = _table(metrics_rows, "name", HIGHER_IS_BETTER)
        if charts and len(metrics_rows) > 1:
            chart = plots.rows_bars(metrics_rows, out / "metrics.png", metrics=metrics)
            part += imgs.figures([("scores per row", chart)], wide=True)
        body.append(("metrics", "Metrics", part))
    if per_class:
        rows = [{"class": c, **dict(v)} for c, v in per_class.items()]
        part = _table(rows, "class")
        if charts:
            part += imgs.figures([("scores per class",
                                   plots.per_class_bars(per_class, out / "per_class.png", metrics=metrics))],
                                 wide=True)
        body.append(("per-class", "Per-class scores", part))
    if alpha_curves is not None and alpha_curves[1]:
        chart = plots.alpha_curves(alpha_curves[0], alpha_curves[1], out / "hota_alpha.png")
        body.append(("hota-alpha", "HOTA(alpha)", _paragraphs(
            "HOTA at each localisation threshold alpha (a match needs similarity >= alpha); the reported HOTA is "
            "the mean over the 19 alphas (in brackets). A curve that falls early means boxes are found but "
            "placed loosely (LocA); a low start means detection or association fails even for loose matches.")
            + imgs.figures([("HOTA(alpha) per class and mean; DetA / AssA of the mean dashed", chart)], wide=True)))
    if images:
        body.append(("figures", "Figures", imgs.figures(images)))
    if timings:
        trows, levels = _timings_rows(timings)
        part = _table(trows, "stage", indent=levels)
        if charts and all(_is_number(v) for v in timings.values()) and len(timings) > 1:
            nested = {n: timings[n] for n, _ in nest_stages(list(timings))}
            part += imgs.figures([("wall time per stage (sub-stages lighter, under their parent)",
                                   plots.timings_bars(nested, out / "timings.png"))], wide=True)
        body.append(("timings", "Stage timings", part))
    for k, sec in enumerate(extra_sections):
        part = _paragraphs(sec.text) if sec.text else ""
        if sec.rows:
            part += _table(list(sec.rows))
        if sec.pre:
            part += f"<pre>{html.escape(sec.pre)}</pre>"
        if sec.images:
            part += imgs.figures(sec.images)
        body.append((f"section-{k + 1}", sec.title, part))
    if links:
        items = []
        for label, path in links:
            p = Path(path)
            if not p.exists():
                raise FileNotFoundError(f"report link {p}: file not found")
            rel = Path(os.path.relpath(p.resolve(), out.resolve())).as_posix()
            items.append(f'<li><a href="{html.escape(rel, quote=True)}">{html.escape(str(label))}</a> '
                         f'<span class="muted">{html.escape(rel)}</span></li>')
        body.append(("files", "Files", f"<ul>{''.join(items)}</ul>"))

    t = html.escape(title)
    page = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">', f"<title>{t}</title>",
            f"<style>{_CSS}</style></head><body>", f"<header><h1>{t}</h1>"]
    if subtitle:
        page.append(f"<p>{html.escape(subtitle)}</p>")
    page.append("</header><main>")
    if len(body) > 1:
        page.append("<nav>" + "".join(f'<a href="#{a}">{html.escape(h)}</a>' for a, h, _ in body) + "</nav>")
    if not body:
        page.append('<section><p class="muted">Nothing to report.</p></section>')
    for anchor, heading, part in body:
        page.append(f'<section id="{anchor}"><h2>{html.escape(heading)}</h2>{part}</section>')
    page.append(f"<footer>mtmc3d {html.escape(__version__)}</footer></main></body></html>\n")
    target = out / "report.html"
    with atomic_write(target, encoding="utf-8") as fh:
        fh.write("\n".join(page))
    return target


def scene_figures(out_dir: str | os.PathLike[str], scene: Any, pred: Any, gt: Any = None, *,
                  frame: int | None = None, max_cameras: int | None = None, config: Any = None
                  ) -> list[ImageSpec]:
    """The standard pictures of a run, written as PNGs into ``out_dir``, ready for ``write_report(images=...)``.

    A bird's-eye plot (GT and prediction side by side when ``gt`` is given, the prediction coloured by the GT
    object it matches, id switches and teleports marked), an animated bird's-eye preview of the whole run
    (``bev_preview.webp``, :func:`mtmc3d.viz.bev.bev_preview`) and, for every camera in the calibration's order
    (the first ``max_cameras`` when given), the camera frame with the projected predicted boxes (and GT boxes
    in white). ``frame`` defaults to the frame with the most GT boxes (or predicted boxes without GT).

    Args:
        scene: a :class:`mtmc3d.io.scene.Scene`; pred, gt: :class:`~mtmc3d.io.submission.BoxTable` s of it.
    Returns:
        ``[(caption, path, layout), ...]`` (the bird's-eye plot "wide", camera frames "tile").
    """
    import cv2
    import numpy as np

    from mtmc3d.io.atomic import atomic_path
    from mtmc3d.viz.bev import bev_preview, save_bev_png
    from mtmc3d.viz.overlay import snapshot

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ref = gt if gt is not None and len(gt) else pred
    if frame is None and len(ref):
        frames, counts = np.unique(ref.frame, return_counts=True)
        busiest = frames[counts == counts.max()]
        frame = int(busiest[len(busiest) // 2])  # the middle one of the busiest frames
    caption = "bird's-eye view: ground truth (left) and prediction (right)" if gt is not None \
        else "bird's-eye view of the predicted tracks"
    figs: list[ImageSpec] = [(f"{caption}; box footprints at frame {frame}" if frame is not None else caption,
                              save_bev_png(out / "bev.png", scene, pred, gt, frame=frame, config=config), "wide")]
    preview = bev_preview(scene, pred, out / "bev_preview.webp", gt=gt, config=config)
    if preview is not None:
        figs.append(("bird's-eye view over the whole run (animated; prediction in id colours, ground truth as "
                     "black outlines)", preview, "wide"))
    if frame is None:
        return figs
    cams = list(scene.cameras)[:max_cameras] if max_cameras is not None else list(scene.cameras)
    for cid in cams:
        img = snapshot(scene, pred[pred.frame == frame], cid, frame, gt=gt, config=config)
        path = out / f"frame_{frame:05d}_{cid}.png"
        with atomic_path(path) as tmp:
            cv2.imwrite(str(tmp), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        gt_note = ", ground truth in white" if gt is not None else ""
        figs.append((f"{cid}, frame {frame}: predicted boxes with ids{gt_note}", path, "tile"))
    return figs
