"""Configuration of the 2D multi-camera tracking stage (config section ``mtmc``).

The paper (section "Enhanced 2D Multi-Camera Tracking") fixes the structure -- per-class agglomerative
clustering under maximum-distance and same-camera constraints, then MOT-ID-consistency temporal association
with Tentative / Confirmed / Lost tracks -- but not the numbers. The defaults below are our choices for
ReID embeddings whose cosine distance between views of one object is mostly below ~0.3 and ground points
accurate to ~0.5 m; each docstring says what raising the value trades off. Distances are in metres on the
ground plane (world frame), appearance distances are cosine distances ``1 - cos`` in [0, 2], times in frames
unless a name says seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

from mtmc3d.core.params import param, validate


@dataclass(frozen=True, kw_only=True)
class MTMCConfig:
    """Settings of :class:`mtmc3d.mtmc.MultiCameraTracker` (section ``mtmc``)."""

    # ------------------------------------------------------------------------------------------ switches
    temporal: str = param("consistency+split",
                          "temporal association: 'hungarian' = the baseline after Nota's AIC24 online tracker "
                          "(Hungarian on combined appearance + ground distance), 'consistency' = MOT ID "
                          "consistency matching, 'consistency+split' = plus track splitting (paper, Table 1)",
                          choices=("hungarian", "consistency", "consistency+split"))

    position: str = param("depth", "where an observation is on the floor: 'foot' = the foot point through the "
                          "ground homography (paper); 'depth' = from the row's own depth points before "
                          "association (the lift stage's masks, mtmc3d.lift.Lifter.observe), the foot point "
                          "where it has none", choices=("foot", "depth"))

    # ------------------------------------------------------------------------------------------ foot point
    ankle_indices: tuple = param((10, 11), "keypoint indices of the two ankles (CrowdPose 14-point layout: "
                                 "10 = left ankle, 11 = right ankle)", advanced=True)
    ankle_min_confidence: float = param(0.5, "an ankle keypoint is used for the foot point of a pedestrian "
                                        "class only when its confidence is at least this; raising it falls back "
                                        "to the box bottom-centre more often", lo=0.0, hi=1.0, advanced=True)
    ankle_min_count: int = param(1, "confident ankles needed to use them (their mean) as the foot point; 2 "
                                 "demands both legs visible", lo=1, hi=2, advanced=True)
    ankle_box_margin: float = param(0.1, "a confident ankle must lie inside its box grown by this fraction of "
                                    "the box size on every side (rejects keypoints of a neighbour)", lo=0.0, hi=1.0,
                                    advanced=True)

    # ------------------------------------------------------------------------------------------ spatial
    linkage: str = param("complete", "agglomerative linkage: 'complete' (cluster diameter <= cut), 'average' or "
                         "'single' (chaining); the cannot-link constraints are exact for all three",
                         choices=("complete", "average", "single"))
    pedestrian_metric: str = param("cosine", "distance used to cluster pedestrian classes: 'cosine' ReID "
                                   "distance (paper) or 'ground' distance; pedestrian pairs without embeddings "
                                   "always use the ground distance rescaled by appearance_cut / ground_cut",
                                   choices=("cosine", "ground"))
    appearance_cut: float = param(0.3, "clustering cut on the cosine distance (pedestrian classes): higher "
                                  "merges views with poorer ReID agreement but also different people",
                                  lo=0.0, hi=2.0, lo_open=True)
    max_appearance_distance: float = param(0.5, "constraint: two detections whose embeddings differ by more than "
                                           "this cosine distance are never clustered (all classes, when both "
                                           "have embeddings)", lo=0.0, hi=2.0, lo_open=True)
    same_place_distance: float = param(0.3, "detections of one class whose floor positions lie closer than this (m) "
                                       "are clustered by that distance alone: appearance neither forbids nor "
                                       "outweighs it (depth positions place a view within about 0.1 m; a weak "
                                       "descriptor differs most across viewpoints); 0 = appearance decides "
                                       "(paper)", lo=0.0, hi=5.0)
    same_place_appearance: str = param("any", "the appearance sources same_place_distance applies to: 'any' "
                                       "(a ReID model's embeddings too: two views of one person 0.2 m apart "
                                       "whose embeddings differ by 0.3-0.5 across viewpoints cluster) or "
                                       "'classic' (only the colour-histogram descriptor, which differs most "
                                       "across viewpoints; ReID embeddings always decide)",
                                       choices=("classic", "any"))
    ground_cut: tuple = param((1.0, 2.0, 1.0, 1.5, 1.0, 1.0), "per class, clustering cut on the ground distance "
                              "(m) for classes clustered by location; larger tolerates worse foot points (big "
                              "vehicles) but merges neighbours", lo=0.0, lo_open=True, per_class=True)
    max_ground_distance: tuple = param((1.5, 3.0, 1.5, 2.0, 1.5, 1.5), "per class, constraint: detections whose "
                                       "ground points are farther apart than this (m) are never clustered",
                                       lo=0.0, lo_open=True, per_class=True)

    # ------------------------------------------------------------------------------------------ track states
    confirm_hits: int = param(5, "consecutive matches a tentative track needs to be confirmed (and output); "
                              "higher suppresses more false clusters but delays new objects", lo=1, hi=1000)
    max_lost_frames: int = param(9000, "a lost track is deleted after this many frames without a match "
                                 "(bounds memory; longer allows later re-identification)", lo=0)
    max_lost_tracks: int = param(1000, "at most this many lost tracks are kept (the longest-lost are dropped "
                                 "first)", lo=0, advanced=True)
    appearance_momentum: float = param(0.9, "EMA weight of a track's old embedding when a new cluster "
                                       "embedding arrives; higher is steadier, slower to adapt", lo=0.0, hi=1.0)
    gallery_size: int = param(30, "recent cluster embeddings kept per track for re-identifying lost tracks "
                              "(min distance over the gallery)", lo=1, hi=1000, advanced=True)
    gallery_interval: int = param(10, "add a cluster embedding to the gallery every this many matches "
                                  "(spreads the gallery over time)", lo=1, advanced=True)

    # ------------------------------------------------------------------------------------------ consistency
    consistency_max_distance: float = param(3.0, "stage 1 / 3: a cluster whose centroid is farther than this "
                                            "(m) from the track's last position cannot take its id even with "
                                            "local-id overlap (guards against far single-camera id switches)",
                                            lo=0.0, lo_open=True)
    consistency_max_appearance_distance: float = param(2.0, "stage 1 / 3: with embeddings on both sides, a "
                                                       "cluster whose mean embedding is farther than this cosine "
                                                       "distance from the track's cannot take its id by local-id "
                                                       "overlap (a single-camera id switch to another object); "
                                                       "2 = never (paper, and the default; 0.4 measured +0.8 to "
                                                       "-0.8 HOTA on simulated scenes, 0 on the foreign one)",
                                                       lo=0.0, hi=2.0, lo_open=True)
    motion: bool = param(False, "global tracks keep a floor velocity (a constant-velocity filter on their "
                         "positions): stage 1 / 3 gate a cluster on the track's predicted position with a per-class "
                         "radius (motion_gate, max_speed) instead of consistency_max_distance from the last one")
    velocity_gain: float = param(0.3, "with motion: weight of a new position difference in the velocity estimate "
                                 "(higher follows turns faster, noisier)", lo=0.0, hi=1.0, lo_open=True)
    motion_gate: tuple = param((1.0, 1.5, 1.0, 1.0, 1.0, 1.0), "with motion: per class, how far (m) a cluster may be "
                               "from the track's predicted position to continue it", lo=0.0, lo_open=True,
                               per_class=True)
    max_speed: tuple = param((3.0, 4.0, 3.0, 3.0, 2.0, 2.0), "with motion: per class, top speed (m/s): caps the "
                             "velocity estimate and grows the gate by this per second without a match", lo=0.0,
                             lo_open=True, per_class=True)
    split_margin: float = param(0.0, "track splitting: an unexpected element takes over from the competing old "
                                "local id of its camera when its cosine similarity to the expected elements "
                                "exceeds the old one's by more than this; higher keeps old mappings more",
                                lo=-2.0, hi=2.0)
    keys_stay: bool = param(True, "stage 1 / 3: an element of a matched cluster whose (camera, local id) another "
                            "candidate track held at t-1 stays with that track (within its gate) instead of "
                            "joining the cluster's track: MOT ID consistency over a spatial merge, so that a "
                            "cluster that merges two objects (two parked look-alike robots 1.5 m apart) does not "
                            "hand one object's views to the other's track; False = the cluster's track takes "
                            "them (paper)")

    rejoin_frames: int = param(10, "a view left out of a confirmed track's cluster (its appearance too far from "
                               "the other views') joins the track anyway when its (camera, local id) was with "
                               "the track within this many frames, its camera is not in the track's match yet "
                               "and it lies within ground_cut of the match: MOT ID consistency across views "
                               "whose appearance differs (an occluded view); 0 = off (paper)", lo=0)

    # ------------------------------------------------------------------------------------------ lost tracks
    lost_max_appearance_distance: float = param(0.3, "stage 2: highest cosine distance (cluster to the track's "
                                                "gallery) at which a lost track can be re-matched",
                                                lo=0.0, hi=2.0, lo_open=True)
    lost_same_place: float = param(0.5, "stage 2, with the classic descriptor: a cluster within this distance "
                                   "(m) of a lost track's last position is matched on that distance (in "
                                   "appearance units, as without embeddings), not on appearance: an object one "
                                   "camera lost and another picks up where it was has another colour histogram "
                                   "from there; ReID embeddings always decide (they tell a neighbour 0.5 m away "
                                   "from the object); 0 = appearance decides (paper)", lo=0.0)
    lost_cascade_seconds: tuple = param((0.0, 1.0, 10.0), "stage 2 matching cascade (our addition, as in "
                                        "DeepSORT): lost tracks are matched in levels of time since their last "
                                        "match split at these seconds (0 = seen in the previous frame), most "
                                        "recent first; () = one Hungarian over all lost tracks")
    lost_same_class: bool = param(True, "stage 2: a lost track is re-matched only to a cluster of its own "
                                  "class (clusters are per class); False = any class within the radius (paper; "
                                  "a lost robot can take a passing vehicle's cluster where the classic "
                                  "descriptor finds them alike)")
    lost_radius_base: float = param(1.0, "stage 2: admissible radius (m) around a lost track's last position "
                                    "right after it was lost", lo=0.0, lo_open=True)
    lost_radius_growth: float = param(1.0, "stage 2: growth of that radius in m per second lost (about a "
                                      "walking speed)", lo=0.0)
    lost_radius_top_speed: bool = param(True, "stage 2: the radius grows at most at the track's class's top speed "
                                        "learned from a training scene's ground truth (priors max_speed; "
                                        "classes it does not know grow at lost_radius_growth): a slow robot "
                                        "lost for a second is not re-matched to a look-alike 2 m away; False = "
                                        "lost_radius_growth for every class (paper)")
    lost_radius_max: float = param(10.0, "stage 2: the radius never exceeds this (m)", lo=0.0, lo_open=True)
    reactivate_hits_base: int = param(1, "consecutive stage-2 matches a lost track needs to be re-activated "
                                      "right after it was lost", lo=1)
    reactivate_hits_growth: float = param(1.0, "extra consecutive matches needed per second lost (rounded "
                                          "down); higher demands more evidence for long-lost tracks but delays "
                                          "every re-activation after a single-camera track break", lo=0.0)
    reactivate_hits_max: int = param(10, "the required consecutive matches never exceed this", lo=1)

    # ------------------------------------------------------------------------------------------ hungarian baseline
    hungarian_appearance_weight: float = param(0.5, "baseline: weight of the cosine distance in the combined "
                                               "cost (the rest is the ground distance / hungarian_distance_scale, "
                                               "clipped to 1); without embeddings the ground term alone is used",
                                               lo=0.0, hi=1.0, advanced=True)
    hungarian_normalisation: str = param("fixed", "baseline: 'fixed' = cosine distance and ground distance / "
                                         "hungarian_distance_scale; 'minmax' = each term min-max normalised over "
                                         "the frame's cost matrix (as Nota's AIC24 code)",
                                         choices=("fixed", "minmax"), advanced=True)
    hungarian_distance_scale: float = param(1.0, "baseline: ground distance (m) that counts as cost 1",
                                            lo=0.0, lo_open=True, advanced=True)
    hungarian_max_distance: float = param(1.0, "baseline: confirmed track and cluster farther apart than this "
                                          "(m) cannot match (Nota: 1 m)", lo=0.0, lo_open=True, advanced=True)
    hungarian_tentative_max_distance: float = param(1.5, "baseline: the same gate for tentative tracks (Nota: "
                                                    "1.5 m)", lo=0.0, lo_open=True, advanced=True)
    hungarian_max_cost: float = param(0.8, "baseline: highest combined cost of an accepted match",
                                      lo=0.0, lo_open=True, advanced=True)

    def __post_init__(self) -> None:
        validate(self, "mtmc")
        from mtmc3d.core.errors import ConfigError

        idx = self.ankle_indices
        if not (isinstance(idx, tuple) and len(idx) == 2 and all(isinstance(i, int) and i >= 0 for i in idx)):
            raise ConfigError(f"config mtmc.ankle_indices: expected two non-negative keypoint indices, got {idx!r}")
        cas = self.lost_cascade_seconds
        if not all(isinstance(b, (int, float)) and not isinstance(b, bool) and b >= 0 for b in cas) or \
                list(cas) != sorted(cas):
            raise ConfigError(f"config mtmc.lost_cascade_seconds: expected increasing non-negative seconds, "
                              f"got {cas!r}")
        for i, (cut, hard) in enumerate(zip(self.ground_cut, self.max_ground_distance, strict=True)):
            if cut > hard:
                raise ConfigError(f"config mtmc.ground_cut[{i}]: {cut} exceeds mtmc.max_ground_distance[{i}] = "
                                  f"{hard} (the constraint would be tighter than the cut)")

    @property
    def split(self) -> bool:
        """Whether track splitting is on."""
        return self.temporal == "consistency+split"
