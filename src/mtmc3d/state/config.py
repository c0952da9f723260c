"""Configuration of the 3D track state stage (config section ``state``).

Not in the paper, whose boxes are re-estimated from scratch every frame; ``enabled = "off"`` (the ``paper``
preset) reproduces that. Times are in seconds (turned into frames with the cameras' fps), distances in
metres, per-class tuples in class-id order (Person, Forklift, NovaCarter, Transporter, FourierGR1T2,
AgilityDigit).
"""

from __future__ import annotations

from dataclasses import dataclass

from mtmc3d.core.params import param, validate


@dataclass(frozen=True, kw_only=True)
class StateConfig:
    """Settings of :class:`mtmc3d.state.TrackStates` (section ``state``)."""

    enabled: str = param("on", "keep one 3D state per global track (motion, size, yaw) that owns its output box "
                         "and coasts it through short misses: 'on', 'off' (the paper's per-frame boxes), or 'auto' "
                         "= on when the class priors were learned from a ground truth that keeps objects no camera "
                         "sees (more than auto_unseen_fraction of its rows; then boxes for unseen objects score)",
                         choices=("off", "on", "auto"))
    auto_unseen_fraction: float = param(0.01, "with enabled = 'auto': the share of unseen training GT rows above "
                                        "which the stage runs", lo=0.0, hi=1.0)
    smooth: bool = param(False, "output the filtered centre of a constant-velocity Kalman filter on the floor "
                         "plane instead of the frame's fitted centre (less jitter, a little lag)")
    speed_cap: float = param(3.0, "an output centre moves at most this many times its class's top speed (the "
                             "priors' max_speed, learned by `mtmc3d priors`) from the track's previous output; "
                             "0 = no bound", lo=0.0)
    acceleration: tuple = param((2.0, 1.0, 1.0, 1.0, 2.0, 2.0), "per class, the filter's acceleration noise "
                                "(m/s^2): higher follows turns faster but smooths less", lo=0.0, lo_open=True,
                                per_class=True)
    measurement_noise: tuple = param((0.05, 0.15, 0.08, 0.1, 0.05, 0.05), "per class, the standard deviation "
                                     "(m) of a fitted box centre: higher smooths more", lo=0.0, lo_open=True,
                                     per_class=True)
    coast_seconds: tuple = param((1.0, 1.0, 1.0, 1.0, 1.0, 1.0), "per class, a track that every camera misses "
                                 "keeps its predicted box for at most this long (0 = never coast)", lo=0.0,
                                 per_class=True)
    coast_min_frames: int = param(10, "a track must have been output on at least this many frames before it "
                                  "may coast (young tracks are often false)", lo=1)
    coast_max_speed: float = param(1.5, "while coasting the predicted centre moves at most this fast (m/s); "
                                   "the filter's velocity decays towards 0", lo=0.0)
    coast_velocity_decay: float = param(0.9, "factor on the velocity per coasted frame (1 = constant "
                                        "velocity, 0 = stop where last seen)", lo=0.0, hi=1.0)
    coast_see_through: bool = param(True, "stop coasting a track when a camera whose view holds its predicted box "
                                    "measures depth beyond the box (it sees the background: the object left)")
    see_through_interval: int = param(5, "with coast_see_through: a coasting track is tested on its first coasted "
                                      "frame and then every this many frames (each test reads depth in every "
                                      "camera whose view holds the box; it rarely fires); 1 = every frame",
                                      lo=1)
    see_through_margin: float = param(0.3, "metres beyond a predicted box's far side at which measured depth "
                                      "counts as background; higher tolerates worse predictions", lo=0.0)
    coast_absorbed: bool = param(True, "a track none of whose views the frame gives it, but one of whose last "
                                 "views another output track holds now, does not coast (its object is observed "
                                 "under that id: a coasted box would be a second one) and must be output "
                                 "coast_min_frames again before it may coast; False = it coasts")
    coast_score: float = param(0.5, "score of a coasted box, times the track's last score", lo=0.0, hi=1.0)
    coast_max_ioa: float = param(0.1, "a coasted box that overlaps an observed box of the frame by more than "
                                 "this 3D IoA is not output (it would duplicate that object)", lo=0.0, hi=1.0)
    unfitted_noise: float = param(10.0, "a box the lift could not fit to a point cloud (placed at the association's "
                                  "position at the prior size) enters the filter with this many times the "
                                  "class's measurement noise, and its output centre is the filtered one (the "
                                  "fitted boxes before it weigh more); 1 = as a fitted box, centre as "
                                  "measured", lo=1.0)
    size_momentum: float = param(0.5, "EMA weight of a track's old size for classes not boxed at the prior size "
                                 "(0 = the frame's fit)", lo=0.0, hi=1.0, hi_open=True)
    yaw_still_speed: float = param(0.0, "below this filtered speed (m/s) a track counts as still: its yaw is the "
                                   "running mean (modulo pi) of its recent yaws instead of the frame's", lo=0.0)
    yaw_momentum: float = param(0.9, "EMA weight (doubled-angle) of the still-yaw mean", lo=0.0, hi=1.0,
                                hi_open=True)
    max_tracks: int = param(10000, "at most this many track states are kept (the longest unseen are dropped)",
                            lo=1, advanced=True)

    def __post_init__(self) -> None:
        validate(self, "state")
