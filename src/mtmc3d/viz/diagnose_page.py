"""The HTML page of ``mtmc3d diagnose``: the report tables and four plots, one self-contained file.

The page is made by :func:`mtmc3d.viz.report.write_report` (its CSS, tables and base64-embedded images) in a
temporary folder and then copied atomically to the requested path, so any file name works and no PNG is
left beside it. Plots are drawn with the Agg-backed :class:`matplotlib.figure.Figure` and saved with
:func:`mtmc3d.viz.plots.save_figure` (no run-dependent metadata): the same diagnosis gives the same bytes.

Plots: centre-error histogram per class; GT objects by number of predicted ids (stacked bars per class); yaw
error of moving vs still GT objects (box plots per class); per-track ground speed over frames with the
class's maximum speed and the teleports marked.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mtmc3d.io.atomic import atomic_write
from mtmc3d.viz.plots import save_figure

if TYPE_CHECKING:
    from mtmc3d.eval.diagnose import ClassDiagnosis, Diagnosis

_MOVING, _STILL, _BAR = "#0072B2", "#E69F00", ("#009E73", "#F0E442", "#E69F00", "#D55E00")


def _grid(n: int) -> tuple[int, int]:
    cols = min(3, max(n, 1))
    return (n + cols - 1) // cols or 1, cols


def _panels(parts: list[ClassDiagnosis], height: float = 2.3):
    from matplotlib.figure import Figure

    rows, cols = _grid(len(parts))
    fig = Figure(figsize=(3.6 * cols, height * rows + 0.5), dpi=100)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax in axes[len(parts):]:
        ax.set_visible(False)
    return fig, axes[:len(parts)]


def centre_error_hist(parts: list[ClassDiagnosis], gate: float, path: str | Path) -> Path:
    """One histogram of matched-row centre errors per class (0 .. gate metres, 20 bins)."""
    fig, axes = _panels(parts)
    bins = np.linspace(0.0, gate, 21)
    for ax, d in zip(axes, parts, strict=True):
        ax.hist(np.minimum(d.centre_error, gate), bins=bins, color=_MOVING)
        med = float(np.median(d.centre_error)) if d.centre_error.size else float("nan")
        if math.isfinite(med):
            ax.axvline(med, color="k", linewidth=0.8, linestyle="--")
        ax.set_title(f"{d.name}: {d.centre_error.size} rows, median {med:.2f} m", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("centre error (m)", fontsize=7)
    fig.suptitle("centre error of matched rows", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def ids_per_object_bars(parts: list[ClassDiagnosis], path: str | Path) -> Path:
    """Stacked bars per class: GT objects matched to 1, 2, 3 or 4+ predicted ids."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(4.5, 1.0 + 0.9 * len(parts)), 3.2), dpi=100)
    ax = fig.subplots()
    x = np.arange(len(parts))
    bottom = np.zeros(len(parts))
    for k, label in enumerate(("1 id", "2 ids", "3 ids", "4+ ids")):
        n = np.array([np.sum(d.ids_per_object == k + 1) if k < 3 else np.sum(d.ids_per_object >= 4)
                      for d in parts], dtype=float)
        ax.bar(x, n, bottom=bottom, color=_BAR[k], label=label)
        bottom += n
    ax.set_xticks(x)
    ax.set_xticklabels([d.name for d in parts], fontsize=8, rotation=15 if len(parts) > 4 else 0)
    ax.set_ylabel("GT objects", fontsize=8)
    ax.tick_params(axis="y", labelsize=7)
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.legend(fontsize=7, frameon=False, ncols=4, loc="upper left", bbox_to_anchor=(0, -0.15))
    ax.set_title("predicted ids per GT object", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def yaw_moving_still(parts: list[ClassDiagnosis], threshold: float, path: str | Path) -> Path:
    """Box plots per class of the yaw error (deg, modulo 180) of matched rows, moving vs still GT objects."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(5.0, 1.2 + 1.1 * len(parts)), 3.4), dpi=100)
    ax = fig.subplots()
    for off, moving, colour in ((-0.18, True, _MOVING), (0.18, False, _STILL)):
        data = [d.yaw_error[d.gt_moving == moving] for d in parts]
        pos = [i + off for i, a in enumerate(data) if a.size]
        if pos:
            bp = ax.boxplot([a for a in data if a.size], positions=pos, widths=0.3, patch_artist=True,
                            showfliers=False, medianprops={"color": "k"})
            for box in bp["boxes"]:
                box.set_facecolor(colour)
    ax.axhline(threshold, color="#D55E00", linestyle="--", linewidth=0.8)
    ax.set_xticks(np.arange(len(parts)))
    ax.set_xticklabels([d.name for d in parts], fontsize=8, rotation=15 if len(parts) > 4 else 0)
    ax.set_xlim(-0.6, len(parts) - 0.4)
    ax.set_ylim(0, 92)
    ax.set_ylabel("yaw error (deg, mod 180)", fontsize=8)
    ax.tick_params(axis="y", labelsize=7)
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color=_MOVING, label="moving GT"), Patch(color=_STILL, label="still GT")],
              fontsize=7, frameon=False, loc="upper left")
    ax.set_title(f"yaw error, moving vs still (dashed: {threshold:g} deg)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def speed_plot(parts: list[ClassDiagnosis], max_speed: tuple[float, ...], path: str | Path) -> Path:
    """Per class: ground speed of every predicted track over frames (log scale), its max speed, teleports (x)."""
    from mtmc3d.viz.common import id_colours

    fig, axes = _panels(parts, height=2.6)
    for ax, d in zip(axes, parts, strict=True):
        ids = np.unique(d.speed_id)
        colours = id_colours(ids) / 255.0
        for tid, col in zip(ids, colours, strict=True):
            sel = d.speed_id == tid
            ax.plot(d.speed_frame[sel], np.maximum(d.speed[sel], 1e-2), linewidth=0.6, color=col)
        vmax = max_speed[d.class_id]
        ax.axhline(vmax, color="k", linestyle="--", linewidth=0.8)
        if d.teleport_jump.size:
            key = d.speed_id * (1 << 32) + d.speed_frame
            tp = np.isin(key, d.teleport_id * (1 << 32) + d.teleport_frame)
            ax.scatter(d.speed_frame[tp], d.speed[tp], marker="x", color="#D55E00", s=18, zorder=3)
        ax.set_yscale("log")
        ax.set_ylim(1e-2 * 0.8, max(10 * vmax, float(d.speed.max(initial=0.0)) * 1.5))
        ax.set_title(f"{d.name}: {ids.size} tracks, {d.teleport_jump.size} teleport(s) (x)", fontsize=8)
        ax.set_xlabel("frame", fontsize=7)
        ax.set_ylabel("speed (m/s)", fontsize=7)
        ax.tick_params(labelsize=7)
    fig.suptitle("ground speed of each predicted track (dashed: class max speed)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def _rows(summaries: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[dict[str, Any]]]:
    ident, rows, errs = [], [], []
    for s in summaries:
        ipo, tel = s["ids_per_object"], s["teleports"]
        big = tel["largest"]
        ident.append({"class": s["class"], "GT objects": s["gt_objects"], "pred ids": s["pred_ids"],
                      "ids / object": ipo["mean"], "max ids": ipo["max"], "objects counted": ipo["objects"],
                      "id switches": s["id_switches"], "fragments": s["fragments"], "teleports": tel["events"],
                      "ids with teleport": tel["ids"],
                      "largest jump (m)": big["jump_m"] if big else None,
                      "at": f"{big['class']} {big['object_id']}, frames {big['prev_frame']}->{big['frame']}"
                      if big else ""})
        m, f = s["missed"], s["false"]
        rows.append({"class": s["class"], "GT rows": s["gt_rows"], "matched": s["matched_rows"],
                     "missed": m["total"], "invisible": m["invisible"], "confirmation delay": m["confirmation_delay"],
                     "no track": m["no_track"], "pred rows": s["pred_rows"], "false": f["total"],
                     "duplicate": f["duplicate"], "no object": f["no_object"]})
        y = s["yaw_error_deg"]
        errs.append({"class": s["class"], "centre p50": s["centre_error_m"]["p50"],
                     "centre p90": s["centre_error_m"]["p90"], "size L1 p50": s["size_error_m"]["l1"]["p50"],
                     "size L1 p90": s["size_error_m"]["l1"]["p90"], "yaw p50": y["all"]["p50"],
                     "yaw p90": y["all"]["p90"], "yaw moving p50": y["moving"]["p50"],
                     "moving > thr (%)": _pct(y["moving"]["gross_fraction"]), "yaw still p50": y["still"]["p50"],
                     "still > thr (%)": _pct(y["still"]["gross_fraction"])})
    return ident, rows, errs


def _pct(x: float | None) -> float | None:
    return None if x is None else 100.0 * x


def write_diagnose_page(path: str | os.PathLike[str], diag: Diagnosis, *, title: str = "mtmc3d diagnose",
                        subtitle: str = "") -> Path:
    """Write the self-contained HTML page of ``diag`` to ``path`` (atomically) and return the path."""
    from mtmc3d.viz.report import Section, write_report

    cfg = diag.config
    data = diag.to_json()
    summaries = [*data["classes"], data["overall"]]
    ident, rows, errs = _rows(summaries)
    parts = [d for d in diag.per_class.values()]
    target = Path(path)
    with tempfile.TemporaryDirectory(prefix=".diagnose-", dir=target.parent if target.parent.exists() else None) \
            as tmp:
        out = Path(tmp)
        if parts:
            figs_id = [("GT objects by the number of predicted ids matched to them",
                        ids_per_object_bars(parts, out / "ids_per_object.png"), "wide"),
                       ("ground speed per predicted track; x = teleport",
                        speed_plot(parts, cfg.max_speed, out / "speed.png"), "wide")]
            figs_err = [("centre error histogram per class", centre_error_hist(parts, cfg.max_distance,
                                                                              out / "centre_error.png"), "wide"),
                        ("yaw error of moving vs still GT objects",
                         yaw_moving_still(parts, cfg.yaw_threshold, out / "yaw.png"), "wide")]
        else:
            figs_id = figs_err = []
        gate = f"{cfg.max_distance:g} m ({'x, y, z' if cfg.dims == 3 else 'x, y'})"
        sections = [
            Section("Identity", text=(
                f"Matching: CLEAR MOT's per-frame Hungarian on centre distance within {gate}, keeping previous "
                f"matches. 'ids / object' counts the distinct predicted ids matched to each GT object matched in "
                f"at least {cfg.min_matched_frames} frames. A teleport is a jump between consecutive appearances "
                f"of a predicted id faster than the class's maximum speed "
                f"({', '.join(f'{v:g}' for v in cfg.max_speed)} m/s by class id"
                f"{f', plus {cfg.teleport_slack:g} m slack' if cfg.teleport_slack else ''})."),
                rows=ident, images=figs_id),
            Section("Missed and false rows", text=(
                "Missed GT rows: 'invisible' = no camera has a visible 2D box for it; 'confirmation delay' = "
                f"missed within {cfg.confirmation_frames} frames of becoming visible; 'no track' = the rest. "
                "False predicted rows: 'duplicate' = within the gate of a GT object already matched to another "
                "prediction; 'no object' = the rest."), rows=rows),
            Section("Errors", text=(
                f"Over matched rows: centre error (m), size error (L1 of w, l, h, m), yaw error modulo 180 deg. "
                f"Moving = GT ground speed over +-{cfg.speed_window} frames above {cfg.moving_speed:g} m/s; "
                f"'> thr' = share of yaw errors above {cfg.yaw_threshold:g} deg."), rows=errs, images=figs_err),
        ]
        report = write_report(out, title=title, subtitle=subtitle, extra_sections=sections, charts=False)
        text = report.read_text(encoding="utf-8")
    with atomic_write(target, encoding="utf-8") as fh:
        fh.write(text)
    return target
