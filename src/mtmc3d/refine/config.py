"""Configuration of the offline refinement (config section ``refine``, :mod:`mtmc3d.refine`).

Not part of the online system: ``mtmc3d refine`` and ``mtmc3d track --offline`` read it. Each step has an
on/off switch (an ablation row each, :data:`mtmc3d.apps.ablation.REFINE_ROWS`); the numbers that decide are either
learned from the online output itself (speeds, noise levels, appearance thresholds, entry/exit zones) or
are the quantiles and factors below that say how those learned values are used.
"""

from __future__ import annotations

from dataclasses import dataclass

from mtmc3d.core.params import param, validate


@dataclass(frozen=True, kw_only=True)
class RefineConfig:
    """Settings of :func:`mtmc3d.refine.refine_submission` (section ``refine``)."""

    view_bias: bool = param(True, "before every other step, move each box one camera alone placed back along that "
                            "camera's viewing ray by its class's bias, learned as the median difference of such rows "
                            "from the rows of several cameras around them in the same track (needs the evidence's "
                            "camera masks; mtmc3d.refine.viewbias)")
    view_bias_window_seconds: float = param(1.0, "view_bias: a one-camera row counts towards the bias only between "
                                            "two rows of several cameras at most this many seconds apart (the line "
                                            "between them is its reference); longer takes more rows, and curved "
                                            "paths with them", lo=0.0, lo_open=True)
    merge: bool = param(True, "resolve tracks on one object at the same time: a track's observed rows that lie on "
                        "another track's smoothed path where that one has no observed row (ids alternating frame by "
                        "frame) move to it, rows duplicating it are dropped; the distance bound learned per class "
                        "(mtmc3d.refine.merge)")
    split: bool = param(False, "cut each track where it jumps onto another object (three consecutive observed "
                        "rows say so, the pieces on both sides hold at least merge_window_seconds of rows), so that "
                        "relinking can give a piece to the track it continues; pieces left alone are joined back. "
                        "Off by default: it helps the foreign scene and costs our own scene 8 "
                        "(docs/benchmarks/refine.md)")
    jump_factor: float = param(4.0, "split: a jump exceeds the class's speed bound by this many merge bounds",
                               lo=0.0)
    split_strict: bool = param(True, "split: the two sides of a cut may link only to each other (or stay apart)")
    relink: bool = param(True, "join tracklets of one class across gaps into one id (appearance, kinematic "
                         "feasibility of the gap, entry/exit zones; never two tracklets that share a frame)")
    smooth: bool = param(True, "fixed-interval smoothing of each track's centre (constant-velocity model), "
                         "noise levels learned per class from the output")
    smooth_yaw: bool = param(True, "fixed-interval smoothing of each track's yaw (doubled angle, modulo pi; "
                             "random-walk model, noise learned per class from the output)")
    yaw_lag: bool = param(True, "each moving frame takes its track's yaw of L frames later: the online motion "
                          "heading is a line fitted to past positions, behind the object in every turn; L is "
                          "learned from the output as the shift that best aligns the smoothed yaws with the "
                          "smoothed velocity's heading (mtmc3d.refine.yawlag)")
    yaw_lag_max_seconds: float = param(1.0, "yaw_lag: the longest shift considered (s)", lo=0.0, advanced=True)
    turns: bool = param(True, "rebuild the yaw of each stop between two moves as a turn in place from the arrival "
                        "to the departure heading at the class's learned turn rate, and give a track's held yaw "
                        "before its first move the departure heading (mtmc3d.refine.turns; needs priors "
                        "learned by `mtmc3d priors`)")
    unbounded_online: bool = param(True, "track --offline and the ablation's offline rows run their online pass "
                                   "without the output speed bound (state.speed_cap = 0): the offline smoother "
                                   "rejects jumps itself and follows the measured boxes better than the bounded "
                                   "ones, which lag after a jump")
    turn_start: bool = param(True, "turns: a track's held yaw before its first move takes the departure heading")
    turn_held_tail: bool = param(True, "turns: a stop whose online yaw changed and then stayed held to its end (a "
                                 "camera told the orientation, then none did) turns from the last told yaw to the "
                                 "departure heading over the held frames")
    turn_heading_seconds: float = param(1.0, "turns: the arrival / departure headings around a stop are those of "
                                        "the moves' last / first this many seconds (a move's first half second "
                                        "can point anywhere while it accelerates)", lo=0.0, lo_open=True,
                                        advanced=True)
    turn_move_seconds: float = param(0.5, "turns: a move lasts at least this long (s; shorter ones are jitter of a "
                                     "still track)", lo=0.0, advanced=True)
    turn_move_distance: float = param(0.3, "turns: a move covers at least this distance (m)", lo=0.0,
                                      advanced=True)
    size: bool = param(True, "one robust size per track (the median of its observed sizes): the AIC25 ground "
                       "truth keeps one size per object")
    fill: bool = param(True, "fill the frames missing inside a track (after relinking) with the smoothed "
                       "state, where the object was visible to a camera or the ground truth keeps unseen "
                       "objects; trim track ends held only by coasting")
    head: bool = param(True, "resolve the online confirmation delay: extend each track's first frames "
                       "backwards by the frames the online system held it back")
    head_support: bool = param(False, "head: with the scene's detections (the scene's detections/ folder, or for "
                               "track --offline the folder the online run read; refine --detections DIR turns this "
                               "on), keep a frame of the start extension only where a camera that saw the track at "
                               "its start has a detection of its class overlapping its projected box, stopping at "
                               "the first frame without one (mtmc3d.refine.support). Off by default: within +-0.3 "
                               "HOTA, slightly negative on two of five inputs (docs/benchmarks/refine.md)")
    head_iou: float = param(0.3, "head_support: the smallest IoU of a detection with the extension's projected box "
                            "that supports a frame", lo=0.0, hi=1.0)
    hold_unseen: bool = param(True, "where the ground truth keeps objects no camera sees (the priors' "
                              "unseen_fraction above unseen_fraction): a still track whose start or end lies "
                              "inside the floor (not at an entry/exit zone) is held in place to the sequence "
                              "start / end")
    unseen_moves: bool = param(True, "where the ground truth keeps objects no camera sees: a track that starts / "
                               "ends moving is carried on beyond its first / last frame along the straight line "
                               "of its smoothed path near that end (unseen_move_window, unseen_move_skip), for the "
                               "priors' unseen_move_seconds (how long training GT objects kept moving while no "
                               "camera saw them) and only while its box centre lies outside every camera's view")
    unseen_move_window: float = param(2.0, "unseen_moves: seconds of the track's smoothed path near its start / end "
                                      "that the line it is carried on along is fitted to", lo=0.0, lo_open=True)
    unseen_move_skip: float = param(1.0, "unseen_moves: the line's fit leaves out the track's first / last this "
                                    "many seconds (an object entering or leaving a view is seen in part)", lo=0.0)
    merge_window_seconds: float = param(0.5, "merge: a row moves to a track only on frames within this many seconds "
                                        "of one of its observed rows (its path there interpolates a short gap)",
                                        lo=0.0)
    max_gap_seconds: float = param(10.0, "longest gap (s) across which two tracklets may be relinked; longer "
                                   "considers more pairs (O(T^2) at worst) and risks more wrong joins", lo=0.0)
    speed_quantile: float = param(0.99, "per class, the quantile of the output's smoothed speeds that bounds "
                                  "how far an object can have moved in a gap; higher allows longer jumps", lo=0.5,
                                  hi=1.0)
    gap_slack: float = param(0.5, "metres added to the speed bound of a gap (the position error at both ends)",
                             lo=0.0)
    appearance_quantile: float = param(0.05, "a relink's appearance distance must be below this quantile of "
                                       "the distances between tracklets that share frames (certainly different "
                                       "objects); lower is stricter", lo=0.0, hi=1.0)
    zone_radius: float = param(1.5, "metres: a track start / end within this distance of the outermost starts "
                               "and ends of the scene's tracks is at an entry / exit zone", lo=0.0)
    fill_seconds: float = param(0.2, "where the ground truth drops objects no camera sees: the longest gap (s) "
                                "filled (a longer one is an occlusion the ground truth leaves out); gaps are "
                                "filled whatever their length where it keeps them", lo=0.0)
    min_track_frames: int = param(5, "a track output on fewer frames than this, that relinking did not join, is "
                                  "dropped (too little evidence)", lo=0)
    unseen_fraction: float = param(0.01, "hold_unseen runs when the priors' unseen_fraction is above this", lo=0.0,
                                   hi=1.0)
    still_speed: float = param(0.2, "m/s: a track end whose smoothed speed is below this counts as still", lo=0.0)
    head_frames: int = param(-1, "frames a track start is extended backwards; -1 = the online configuration's "
                             "confirmation delay (sct.min_hits + mtmc.confirm_hits)", lo=-1)

    def __post_init__(self) -> None:
        validate(self, "refine")
