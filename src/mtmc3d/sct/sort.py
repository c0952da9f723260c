"""SORT (Bewley et al. 2016), the plain baseline of the tracking benchmarks.

SORT is the loop of :class:`mtmc3d.sct.ocsort.OCSortTracker` with every OC-SORT / Deep OC-SORT addition
off: the same constant-velocity box Kalman filter, one Hungarian stage on the IoU of *predicted* boxes
accepted at ``iou_threshold``, tracks spawned from unmatched detections above ``det_thresh``, output after
``min_hits`` consecutive matches, deleted after ``max_age`` misses. No direction term (OCM), no re-update
after occlusion (ORU: a lost track's filter coasts on its last velocity), no recovery on last observations
(OCR), no BYTE stage, no appearance. It shares the ``sct`` lifecycle fields, so a benchmark comparing
``method = sort | ocsort | deepocsort`` isolates the additions (the SORT paper's own ``max_age`` is 1).
"""

from __future__ import annotations

from mtmc3d.sct.config import SCTConfig
from mtmc3d.sct.ocsort import CMCHook, Features, OCSortTracker

SORT_FEATURES = Features(ocm=False, oru=False, ocr=False, byte=False, appearance=False)


def make_sort(config: SCTConfig, *, camera: str | None = None, cmc: CMCHook | None = None) -> OCSortTracker:
    """A SORT tracker using ``config``'s lifecycle, threshold and Kalman fields (``method`` is ignored)."""
    return OCSortTracker(config, features=SORT_FEATURES, camera=camera, cmc=cmc)
