"""Deep OC-SORT's appearance parts (Maggiolino et al. 2023): embedding checks, Dynamic Appearance.

Deep OC-SORT = OC-SORT + an appearance term in the first association stage. Its two mechanisms:

* **Dynamic Appearance** (:func:`dynamic_alpha`, :func:`ema_update`): a track's embedding is an EMA of its
  matched detections' embeddings whose factor depends on the detection confidence,
  ``alpha = af + (1 - af) * (1 - trust)`` with ``trust = (score - det_thresh) / (1 - det_thresh)``: a
  detection at score 1 moves the track embedding by ``1 - af``; one at ``det_thresh`` leaves it unchanged
  (occluded, low-confidence boxes carry mixed appearance). ``trust`` is clipped to [0, 1] so that BYTE-stage
  detections (below ``det_thresh``, not part of Deep OC-SORT) never extrapolate the EMA.
* **Adaptive Weighting** (:func:`mtmc3d.sct.association.adaptive_appearance`): the appearance weight of a
  (track, detection) pair grows with how discriminative its row and column are.

The tracker itself is :class:`mtmc3d.sct.ocsort.OCSortTracker` with the ``appearance`` feature on (CMC is the
optional ``cmc`` hook of that class; static cameras need none). When a frame's detections carry no embeddings,
the appearance term is skipped for that frame — Deep OC-SORT degrades to OC-SORT explicitly, and the tracker
logs one note per instance — and tracks spawned in such frames have no appearance until a later match brings
one.

Complexity: O(N D) per frame for the checks and O(M D) for the EMA of M matched tracks.
"""

from __future__ import annotations

import numpy as np

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import Detections, FloatArray


def prepare_embeddings(dets: Detections, expected_dim: int | None, where: str) -> FloatArray | None:
    """Check and L2-normalise a frame's embeddings; ``None`` if the frame has none.

    Raises :class:`SceneFormatError` (prefixed with ``where``) if the row count differs from the detections,
    the dimension differs from earlier frames, or a row is non-finite or all zero.
    """
    e = dets.embedding
    if e is None:
        return None
    if e.ndim != 2 or e.shape[0] != len(dets):
        raise SceneFormatError(f"{where}: field 'embedding': {e.shape[0] if e.ndim else 0} rows for "
                               f"{len(dets)} detections (must be row-aligned)")
    if expected_dim is not None and e.shape[1] != expected_dim and len(dets):
        raise SceneFormatError(f"{where}: field 'embedding': dimension {e.shape[1]}, earlier frames had "
                               f"{expected_dim}")
    out = e.astype(np.float64)
    if not len(dets):
        return out
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():
        raise SceneFormatError(f"{where}: field 'embedding': NaN or infinite values in rows "
                               f"{np.flatnonzero(bad).tolist()[:10]}")
    norm = np.sqrt((out ** 2).sum(axis=1))
    if (norm == 0).any():
        raise SceneFormatError(f"{where}: field 'embedding': all-zero rows {np.flatnonzero(norm == 0).tolist()[:10]}"
                               " (an embedding must have a direction)")
    return out / norm[:, None]


def dynamic_alpha(score: FloatArray, det_thresh: float, alpha_fixed: float) -> FloatArray:
    """(M,) EMA factors of Dynamic Appearance in ``[alpha_fixed, 1]`` for detection scores (M,)."""
    trust = np.minimum(np.maximum((score - det_thresh) / (1.0 - det_thresh), 0.0), 1.0)
    return alpha_fixed + (1.0 - alpha_fixed) * (1.0 - trust)


def ema_update(track_emb: FloatArray, det_emb: FloatArray, alpha: FloatArray) -> FloatArray:
    """(M, D) new unit track embeddings ``normalise(alpha * track + (1 - alpha) * det)``.

    If the mix is exactly zero (opposite vectors at alpha = 0.5) the detection's embedding is taken."""
    mixed = alpha[:, None] * track_emb + (1.0 - alpha)[:, None] * det_emb
    norm = np.sqrt((mixed ** 2).sum(axis=1, keepdims=True))
    return np.where(norm > 0, mixed / np.where(norm > 0, norm, 1.0), det_emb)
