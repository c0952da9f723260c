"""Configuration of the evaluation (config section ``eval``). Defaults are the official AIC25 protocol."""

from __future__ import annotations

from dataclasses import dataclass

from mtmc3d.core.params import param, validate


@dataclass(frozen=True, kw_only=True)
class EvalConfig:
    """Settings of :func:`mtmc3d.eval.aic25.evaluate_aic25` and :mod:`mtmc3d.eval.eval2d`."""

    min_frame: int = param(0, "first evaluated frame (0-based, inclusive); the official server uses 0", lo=0)
    max_frame: int = param(9000, "evaluated frames are min_frame <= f < max_frame; the official server keeps "
                           "the first 9000 frames of every scene", lo=1)
    metric: str = param("iou", "'iou' = exact rotated 3D IoU (the official metric); 'location' = centre "
                        "distance similarity max(0, 1 - d / location_zero_distance)",
                        choices=("iou", "location"))
    location_zero_distance: float = param(2.0, "metres at which the location similarity reaches 0 (TrackEval's "
                                          "MOT15-3D default: similarity 0.5 at 1 m); larger forgives more "
                                          "position error", lo=0.0, lo_open=True)
    location_dims: int = param(3, "coordinates used by the location distance: 3 = (x, y, z) centres, "
                               "2 = ground-plane (x, y) only", choices=(2, 3))
    round_decimals: int = param(5, "round predictions and GT to this many decimals before scoring, as the "
                                "official scorer does when it rewrites rows with '%.5f'; -1 keeps full "
                                "precision", lo=-1, hi=12)
    clear_threshold: float = param(0.5, "similarity a pair needs to be a CLEAR (MOTA/MOTP) match; TrackEval's "
                                   "default", lo=0.0, hi=1.0, lo_open=True)
    identity_threshold: float = param(0.5, "similarity a pair needs to count for IDF1; TrackEval's default",
                                      lo=0.0, hi=1.0, lo_open=True)
    on_duplicate: str = param("error", "a (scene, class) with an object id twice in one frame: 'error' raises "
                              "naming the rows; 'skip' leaves that class out of its scene's mean with a "
                              "warning, which is what the official server's failed TrackEval run amounts to",
                              choices=("error", "skip"))
    extra_metrics: bool = param(True, "also compute CLEAR (MOTA, MOTP, IDSW) and Identity (IDF1) per "
                                "sequence; off saves about a third of the evaluation time")

    def __post_init__(self) -> None:
        validate(self, "eval")
        if self.max_frame <= self.min_frame:
            from mtmc3d.core.errors import ConfigError

            raise ConfigError(f"config eval.max_frame: {self.max_frame} must be > eval.min_frame "
                              f"({self.min_frame})")
