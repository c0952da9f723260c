"""Scoring one submission file against a scene's ground truth with the official protocol, optionally on the
window of frames a ``--frames`` run processed (the ground truth outside it would count as misses)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def score_submission(gt_path: str | Path, pred_path: str | Path, *, scene_id: int, metric: str = "iou",
                     frames: range | None = None) -> Any:
    """Official AIC25 scores (:class:`mtmc3d.eval.aic25.Aic25Result`) of a submission against a scene's GT.

    ``frames``: score only this window (the frames a ``--frames`` run processed; the ground truth outside it
    would count as misses); None scores the protocol's whole window.
    """
    from mtmc3d.eval.aic25 import evaluate_aic25, load_ground_truth_table
    from mtmc3d.io.submission import read_submission

    gt = load_ground_truth_table(gt_path, scene_id)
    return evaluate_aic25(gt, read_submission(pred_path), config=window_config(frames, metric))


def window_config(frames: range | None, metric: str = "iou") -> Any:
    """The :class:`mtmc3d.eval.config.EvalConfig` scoring ``frames`` only (all frames when None)."""
    from mtmc3d.eval.config import EvalConfig

    cfg = EvalConfig(metric=metric)
    if frames is None or frames.start >= cfg.max_frame:
        return cfg
    return EvalConfig(metric=metric, min_frame=frames.start, max_frame=min(frames.stop, cfg.max_frame))


def processed_window(frames: range | None, processed: int) -> range | None:
    """The frames a ``--frames`` run processed (``processed`` frames from its start), which its score covers;
    None (every frame) without ``--frames``."""
    if frames is None:
        return None
    return range(frames.start, frames.start + max(processed, 1))
