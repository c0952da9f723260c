"""Configuration of the single-camera tracking stage (config section ``sct``).

Defaults are the published values of the reference implementations:

* OC-SORT (Cao et al., CVPR 2023, ``noahcao/OC_SORT``): ``det_thresh`` 0.6 (``--track_thresh``),
  ``max_age`` 30, ``min_hits`` 3, ``iou_threshold`` 0.3, ``delta_t`` 3, ``inertia`` 0.2 (the weight of
  the velocity-direction-consistency term), ``asso_func`` "iou", BYTE low-score stage off (``--use_byte``).
* Deep OC-SORT (Maggiolino et al., ICIP 2023, ``GerardMaggiolino/Deep-OC-SORT``, "best paper ablations"
  command for MOT17): ``w_association_emb`` 0.75, ``aw_param`` 0.5, ``alpha_fixed_emb`` 0.95.
* The box Kalman filter of SORT (Bewley et al. 2016) as used by both: ``P0 = diag(10, 10, 10, 10, 1e4, 1e4,
  1e4)``, ``Q = diag(1, 1, 1, 1, 0.01, 0.01, 1e-4)``, ``R = diag(1, 1, 10, 10)`` over the state
  ``(cx, cy, s = area, r = aspect, vx, vy, vs)``.
"""

from __future__ import annotations

from dataclasses import dataclass

from mtmc3d.core.params import param, validate

ASSO_FUNCS = ("iou", "giou", "diou", "ciou")


@dataclass(frozen=True, kw_only=True)
class SCTConfig:
    """Settings of the per-camera tracker built by :func:`mtmc3d.sct.make_tracker` (section ``sct``)."""

    # ------------------------------------------------------------------------------------------- method
    method: str = param("deepocsort", "'deepocsort' = OC-SORT + Dynamic Appearance + Adaptive Weighting (the "
                        "paper's tracker); 'ocsort' = motion only (OCM, ORU, OCR); 'sort' = plain SORT baseline "
                        "(IoU + Kalman, no OC additions, no appearance)",
                        choices=("deepocsort", "ocsort", "sort"))

    # ------------------------------------------------------------------------------------------- lifecycle
    det_thresh: float = param(0.6, "detections scoring above this are associated in the first stage and may "
                              "start tracks; raising it drops false positives and weak true detections",
                              lo=0.0, hi=1.0, hi_open=True)
    max_age: int = param(30, "frames a track survives without a match; larger bridges longer occlusions but "
                         "keeps ghosts that may steal later detections", lo=0)
    min_hits: int = param(3, "consecutive matches (after the spawning frame) before a track is output; larger "
                          "suppresses short false tracks and delays every new id", lo=0)
    output_confirmed: bool = param(True, "once a track has been output, output it on every frame it is matched "
                                   "(a ByteTrack-style confirmed state; our default, measured +10 HOTA in 2D and "
                                   "+10 3D HOTA on simulated scenes, docs/benchmarks.md); the references (False) "
                                   "wait for min_hits consecutive matches again after every miss, which drops "
                                   "the first frames after each gap")
    output_warmup: bool = param(True, "as the references: during the first min_hits frames of a sequence every "
                                "matched or new track is output (so objects present at frame 0 are not lost)",
                                advanced=True)

    # ------------------------------------------------------------------------------------------- association
    iou_threshold: float = param(0.3, "a match is accepted only if the similarity (asso_func) of the track's "
                                 "box and the detection reaches this; higher is stricter (more id breaks, "
                                 "fewer swaps)", lo=0.0, hi=1.0)
    asso_func: str = param("iou", "box similarity of the BYTE and OCR stages: 'iou', or the (x + 1) / 2 rescaled "
                           "'giou', 'diou', 'ciou' (these reward near misses, useful at low frame rates); the "
                           "first stage always uses IoU, as the references", choices=ASSO_FUNCS)
    delta_t: int = param(3, "OCM: the track's direction is measured from its observation delta_t frames back "
                         "(or the oldest within that window); larger is smoother, slower to turn", lo=1, hi=50)
    inertia: float = param(0.2, "OCM: weight of the velocity-direction-consistency term (x detection score) "
                           "in the first-stage cost; 0 = no direction term", lo=0.0)
    use_byte: bool = param(False, "second (BYTE) stage: match still-unmatched tracks to low-score detections "
                           "(low_det_thresh < score <= det_thresh) by IoU; they never start tracks")
    score_check_detections: int = param(500, "after this many usable detections of a camera, warn once if fewer "
                                        "than score_check_fraction of them scored above det_thresh (a detector "
                                        "whose scores live on another scale starts no tracks: the output would "
                                        "be silently empty); 0 = no check", lo=0, advanced=True)
    score_check_fraction: float = param(0.05, "share of detections above det_thresh below which that warning "
                                        "is given", lo=0.0, hi=1.0, advanced=True)
    low_det_thresh: float = param(0.1, "lower score bound of the BYTE stage (reference: 0.1)", lo=0.0, hi=1.0)
    use_ocr: bool = param(True, "OCR: match leftover detections to the *last observation* of leftover tracks "
                          "(recovers objects that stopped or were briefly occluded); ocsort / deepocsort only")
    use_oru: bool = param(True, "ORU: when a lost track is re-observed, re-run the Kalman filter over a virtual "
                          "linear trajectory across the gap (fixes the velocity drift of occlusion)")

    # ------------------------------------------------------------------------------------------- appearance
    embedding_off: bool = param(False, "deepocsort without the appearance term (equals ocsort)")
    w_association_emb: float = param(0.75, "base weight of the appearance similarity (cosine) in the first-stage "
                                     "cost; larger trusts ReID over motion", lo=0.0)
    aw_off: bool = param(False, "disable Adaptive Weighting (the appearance weight stays w_association_emb)")
    aw_param: float = param(0.5, "Adaptive Weighting: cap of the top-1 minus top-2 similarity gap; each of the "
                            "row (track) and column (detection) gaps adds half of it to the weight", lo=0.0)
    alpha_fixed_emb: float = param(0.95, "Dynamic Appearance: EMA factor of the track embedding for a detection "
                                   "at score 1; it rises linearly to 1 (no update) at score det_thresh, so weak "
                                   "detections barely change the track's appearance", lo=0.0, hi=1.0)

    # ------------------------------------------------------------------------------------------- input checks
    degenerate_boxes: str = param("skip", "zero-area or inverted boxes (x2 <= x1 or y2 <= y1): 'skip' = never "
                                  "matched nor output; 'error' = raise SceneFormatError",
                                  choices=("skip", "error"), advanced=True)

    # ------------------------------------------------------------------------------------------- Kalman filter
    kf_p0_pos: float = param(10.0, "initial variance of cx, cy, s, r (SORT: 10)", lo=0.0, lo_open=True, advanced=True)
    kf_p0_vel: float = param(10000.0, "initial variance of the unobserved velocities (SORT: 1e4); large = the "
                             "first matches set the velocity", lo=0.0, lo_open=True, advanced=True)
    kf_q_pos: float = param(1.0, "process noise of cx, cy, s, r per frame (SORT: 1)", lo=0.0, advanced=True)
    kf_q_vel: float = param(0.01, "process noise of vx, vy per frame (SORT: 0.01); larger follows accelerations "
                            "faster and predicts worse through occlusion", lo=0.0, advanced=True)
    kf_q_area_vel: float = param(0.0001, "process noise of the area velocity vs (SORT: 1e-4)", lo=0.0, advanced=True)
    kf_r_pos: float = param(1.0, "measurement noise of cx, cy (SORT: 1)", lo=0.0, lo_open=True, advanced=True)
    kf_r_shape: float = param(10.0, "measurement noise of s, r (SORT: 10)", lo=0.0, lo_open=True, advanced=True)

    def __post_init__(self) -> None:
        validate(self, "sct")
        if self.use_byte and self.low_det_thresh >= self.det_thresh:
            from mtmc3d.core.errors import ConfigError

            raise ConfigError(f"config sct.low_det_thresh: {self.low_det_thresh} must be below "
                              f"sct.det_thresh ({self.det_thresh}) when use_byte is on")
