"""Quantiles of fixed-bin histograms: the per-class speed and residual histograms that the priors and the
offline pass learn in bounded memory (a count per bin instead of every sample). O(bins) per quantile."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def quantile_edge(counts: npt.ArrayLike, q: float, bin_width: float) -> float:
    """The upper edge of the bin that holds the ``q`` quantile of a histogram ``counts`` (B,) whose bin k spans
    ``[k, k + 1) * bin_width``: an upper bound of that quantile within one bin. ``counts`` must not be empty
    of samples."""
    cum = np.cumsum(np.asarray(counts))
    return float((np.searchsorted(cum, q * cum[-1]) + 1) * bin_width)


__all__ = ["quantile_edge"]
