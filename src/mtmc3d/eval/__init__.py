"""Evaluation: TrackEval-exact HOTA / CLEAR / Identity engines, the official AIC25 protocol, 2D evaluation.

- :func:`mtmc3d.eval.aic25.evaluate_aic25` (``gt: BoxTable, pred: BoxTable -> Aic25Result``): the number
  the AIC25 leaderboard prints; ``metric="location"`` for the centre-distance variant.
- :func:`mtmc3d.eval.eval2d.evaluate_2d`: per-camera, combined and multi-camera 2D HOTA.
- :func:`mtmc3d.eval.hota.hota_sequence`, :func:`mtmc3d.eval.clear.clear_sequence`,
  :func:`mtmc3d.eval.identity.identity_sequence` on a :class:`mtmc3d.eval.sequence.Sequence` (flat arrays of
  per-frame ids and sparse similarities; ``Sequence.from_dense`` takes TrackEval-style per-frame lists).
"""
