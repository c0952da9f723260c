"""Small matplotlib charts for the report: per-class scores, metric rows (e.g. the ablation), stage timings.

All figures are made with the Agg-backed :class:`matplotlib.figure.Figure` (no pyplot, no display) and saved
atomically without run-dependent metadata, so the same numbers give byte-identical PNGs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mtmc3d.io.atomic import atomic_path

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_METRICS = ("HOTA", "DetA", "AssA", "LocA")
#: fixed bar colours per metric position (colour-blind-safe Okabe-Ito palette)
_PALETTE = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000")


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Save a matplotlib figure as PNG at ``path``, atomically, without metadata that changes between runs."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    return path


def _number(v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x


def grouped_bars(groups: Sequence[str], values: Mapping[str, Sequence[float]], path: str | Path, *,
                 title: str = "", ylabel: str = "score", dpi: int = 110) -> Path:
    """Grouped bar chart: one group per entry of ``groups``, one bar per key of ``values`` (len(groups) each);
    more than 8 groups are drawn as horizontal bars, one row per group.

    Missing values (NaN) leave a gap. Bars are labelled with their value. Returns ``path``.
    """
    from matplotlib.figure import Figure

    names = list(values)
    data = np.array([[_number(v) for v in values[k]] for k in names], dtype=np.float64).reshape(len(names), -1)
    n_g = len(groups)
    across = n_g > 8  # many groups (a long ablation): one row per group, read top to bottom
    per_group = 0.35 + 0.28 * max(len(names), 1)
    if across:
        fig = Figure(figsize=(7.5, max(3.0, 0.9 + n_g * per_group * 0.55)), dpi=dpi)
    else:
        fig = Figure(figsize=(max(4.0, 1.1 + n_g * per_group), 3.4), dpi=dpi)
    ax = fig.subplots()
    width = 0.8 / max(len(names), 1)
    x = np.arange(n_g)
    for k, name in enumerate(names):
        pos = x - 0.4 + width * (k + 0.5)
        val = np.nan_to_num(data[k], nan=0.0)
        colour = _PALETTE[k % len(_PALETTE)]
        bars = (ax.barh(pos, val, width, label=name, color=colour) if across
                else ax.bar(pos, val, width, label=name, color=colour))
        for b, v in zip(bars, data[k], strict=True):
            if not np.isfinite(v):
                continue
            if across:
                ax.annotate(_fmt(v), (b.get_width(), b.get_y() + b.get_height() / 2), xytext=(2, 0),
                            textcoords="offset points", ha="left", va="center", fontsize=6)
            else:
                ax.annotate(_fmt(v), (b.get_x() + b.get_width() / 2, b.get_height()), xytext=(0, 2),
                            textcoords="offset points", ha="center", va="bottom", fontsize=6)
    finite = data[np.isfinite(data)]
    top = float(finite.max()) if finite.size else 1.0
    # scores are fractions (<= 1) or percentages (<= 100): show the whole scale, with room for the labels
    full = 1.0 if top <= 1.0 else 100.0 if top <= 100.0 else top
    if across:
        ax.set_yticks(x)
        ax.set_yticklabels(list(groups), fontsize=8)
        ax.invert_yaxis()
        ax.set_xlim(0, full * 1.12)
        ax.set_xlabel(ylabel, fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(True, axis="x", linewidth=0.3, alpha=0.6)
    else:
        ax.set_xticks(x)
        ax.set_xticklabels(list(groups), fontsize=8, rotation=15 if n_g > 4 else 0)
        ax.set_ylim(0, full * 1.12)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(True, axis="y", linewidth=0.3, alpha=0.6)
    ax.set_axisbelow(True)
    if names:
        ax.legend(fontsize=7, ncols=min(len(names), 4), loc="upper right", frameon=False)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def _fmt(v: float) -> str:
    return f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}"


def per_class_bars(per_class: Mapping[str, Mapping[str, Any]], path: str | Path, *,
                   metrics: Sequence[str] = DEFAULT_METRICS, title: str = "per-class scores") -> Path:
    """Bar chart of ``per_class`` (class name -> {metric: value}): a group per class, a bar per metric."""
    classes = list(per_class)
    metrics = [m for m in metrics if any(m in per_class[c] for c in classes)] or list(metrics)
    return grouped_bars(classes, {m: [per_class[c].get(m, float("nan")) for c in classes] for m in metrics},
                        path, title=title)


def rows_bars(rows: Sequence[Mapping[str, Any]], path: str | Path, *, metrics: Sequence[str] = DEFAULT_METRICS,
              title: str = "") -> Path:
    """Chart of metric rows (each a dict with ``name`` and metric values), e.g. the ablation table: grouped
    bars for up to 8 rows, a dot plot (:func:`rows_dots`) for more."""
    names = [str(r.get("name", i)) for i, r in enumerate(rows)]
    metrics = [m for m in metrics if any(m in r for r in rows)] or list(metrics)
    values = {m: [r.get(m, float("nan")) for r in rows] for m in metrics}
    if len(names) > 8:
        return rows_dots(names, values, path, title=title)
    return grouped_bars(names, values, path, title=title)


_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def rows_dots(names: Sequence[str], values: Mapping[str, Sequence[float]], path: str | Path, *, title: str = "",
              dpi: int = 110) -> Path:
    """Dot plot of many metric rows read top to bottom (an ablation path): one line per row, one marker per
    metric (colour and shape), the markers of each metric joined from row to row so that each step's change
    shows as a kink; the x axis spans the values, not 0-100, and each row's first metric is written beside it.
    O(rows x metrics) drawing."""
    from matplotlib.figure import Figure

    keys = list(values)
    data = np.array([[_number(v) for v in values[k]] for k in keys], dtype=np.float64).reshape(len(keys), -1)
    n = len(names)
    fig = Figure(figsize=(8.0, max(3.0, 1.2 + 0.24 * n)), dpi=dpi)
    ax = fig.subplots()
    y = np.arange(n)
    for k, key in enumerate(keys):
        colour = _PALETTE[k % len(_PALETTE)]
        ax.plot(data[k], y, color=colour, linewidth=0.8, alpha=0.6, zorder=1)
        ax.scatter(data[k], y, color=colour, marker=_MARKERS[k % len(_MARKERS)], s=18, zorder=2, label=key)
    if len(keys):  # the first metric's value of each row in a column right of the plot
        for i in y:
            v = data[0, i]
            if np.isfinite(v):
                ax.annotate(f"{v:.2f}", (1.01, i), xycoords=("axes fraction", "data"), va="center",
                            fontsize=7, color=_PALETTE[0])
    finite = data[np.isfinite(data)]
    if finite.size:
        lo, hi = float(finite.min()), float(finite.max())
        pad = max(2.0, 0.05 * (hi - lo))
        ax.set_xlim(lo - 2 * pad, hi + pad)
    ax.set_yticks(y)
    ax.set_yticklabels(list(names), fontsize=7)
    ax.set_ylim(n - 0.5, -0.5)
    ax.set_xlabel("score", fontsize=8)
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(axis="x", color="#eeeeee", linewidth=0.6)
    ax.grid(axis="y", color="#dddddd", linewidth=0.6)  # a line per row, at its tick
    ax.set_axisbelow(True)
    ax.legend(fontsize=7, ncol=len(keys), loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    if title:
        ax.set_title(title, fontsize=9, pad=18)
    fig.tight_layout()
    return save_figure(fig, path)


def timings_bars(timings: Mapping[str, float], path: str | Path, *, unit: str = "s",
                 title: str = "time per stage") -> Path:
    """Horizontal bar chart of ``timings`` (stage -> value in ``unit``), stages in the given order; sub-stages
    (``parent.child`` names) in a lighter colour."""
    from matplotlib.figure import Figure

    stages = list(timings)
    vals = np.array([_number(timings[s]) for s in stages], dtype=np.float64)
    fig = Figure(figsize=(6.0, 0.9 + 0.3 * max(len(stages), 1)), dpi=110)
    ax = fig.subplots()
    y = np.arange(len(stages))
    sub = np.array(["." in s for s in stages], dtype=bool)  # "parent.child": a sub-stage, lighter colour
    ax.barh(y, np.nan_to_num(vals, nan=0.0), color=np.where(sub, _PALETTE[4], _PALETTE[0]).tolist())
    ax.set_yticks(y)
    ax.set_yticklabels(stages, fontsize=8)
    ax.invert_yaxis()
    for yi, v in zip(y, vals, strict=True):
        if np.isfinite(v):
            ax.annotate(f"{v:.3g} {unit}", (v, yi), xytext=(3, 0), textcoords="offset points", va="center",
                        fontsize=7)
    finite = vals[np.isfinite(vals)]
    ax.set_xlim(0, (float(finite.max()) if finite.size and finite.max() > 0 else 1.0) * 1.25)
    ax.set_xlabel(unit, fontsize=8)
    ax.tick_params(axis="x", labelsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def alpha_curves(alphas: Sequence[float], curves: Mapping[str, Mapping[str, Sequence[float]]], path: str | Path, *,
                 title: str = "HOTA over the localisation threshold alpha") -> Path:
    """HOTA(alpha) per class (thin lines, one colour each) and their mean (thick), with the mean's DetA(alpha)
    and AssA(alpha) dashed: ``curves`` is class name -> {"HOTA" | "DetA" | "AssA": one value per alpha}, in
    percent (as the eval JSON) or fractions. The alpha-average of each curve is the reported score."""
    from matplotlib.figure import Figure

    a = np.asarray(alphas, dtype=np.float64)
    fig = Figure(figsize=(6.4, 3.6), dpi=110)
    ax = fig.subplots()
    hota = []
    for k, (name, cv) in enumerate(curves.items()):
        y = np.array([_number(v) for v in cv.get("HOTA", [])], dtype=np.float64)
        if y.shape != a.shape:
            raise ValueError(f"HOTA(alpha) curve of {name}: {y.size} values for {a.size} alphas")
        hota.append(y)
        ax.plot(a, y, color=_PALETTE[(k + 4) % len(_PALETTE)], linewidth=1.0, alpha=0.8,
                label=f"{name} ({np.nanmean(y):.1f})")
    if hota:
        mean = {f: np.nanmean(np.array([[_number(v) for v in cv.get(f, [np.nan] * a.size)] for cv in curves.values()],
                                       dtype=np.float64), axis=0) for f in ("HOTA", "DetA", "AssA")}
        ax.plot(a, mean["HOTA"], color="black", linewidth=2.2, label=f"mean HOTA ({np.nanmean(mean['HOTA']):.1f})")
        ax.plot(a, mean["DetA"], color=_PALETTE[0], linewidth=1.4, linestyle="--", label="mean DetA")
        ax.plot(a, mean["AssA"], color=_PALETTE[2], linewidth=1.4, linestyle="--", label="mean AssA")
    top = max([float(np.nanmax(y)) for y in hota if np.isfinite(y).any()] + [0.0])
    ax.set_ylim(0, 1.02 if top <= 1.0 else 102)
    ax.set_xlim(float(a.min()) if a.size else 0, float(a.max()) if a.size else 1)
    ax.set_xlabel("alpha (similarity threshold of a match)", fontsize=8)
    ax.set_ylabel("score", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, linewidth=0.3, alpha=0.6)
    ax.legend(fontsize=6.5, loc="lower left", frameon=False, ncols=2)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
