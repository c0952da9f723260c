"""Configuration of the late 3D aggregation stage (config section ``lift``).

Defaults are the paper's values where the paper gives one (DBSCAN ``min_samples = 50``, volume gate
``[0.7, 1.5]`` x class mean, percentiles 5 / 95, fusion IoA threshold 0.1, yaw every 10 frames with a
0.15 m minimum displacement, 3x3 erosion); the others (per-class ``eps``, depth segmentation, point
budgets) are our choices, documented with what raising them trades off.
"""

from __future__ import annotations

from dataclasses import dataclass

from mtmc3d.core.params import param, validate


@dataclass(frozen=True, kw_only=True)
class LiftConfig:
    """Settings of :class:`mtmc3d.lift.Lifter` (section ``lift``)."""

    # ------------------------------------------------------------------------------------------- switches
    mode: str = param("late", "'late' = masks + depth -> point cloud -> DBSCAN box (paper section 3.3); "
                      "'baseline' = fixed class-mean box at the track's ground point (Table 2 rows 1-2)",
                      choices=("baseline", "late"))
    yaw_refine: bool = param(True, "estimate yaw from the track's motion every yaw_interval frames; "
                             "off = every box keeps default_yaw")
    segmenter: str = param("depth", "object masks: 'depth' (foreground depth mode inside each box, no model), "
                           "'oracle' (simulator instance maps masks/<cam>.h5), 'box' (whole box, ablation), "
                           "'sam' (a perception Segmenter passed to the Lifter)",
                           choices=("depth", "oracle", "box", "sam"))
    fusion: bool = param(True, "fuse overlapping boxes of different ids (paper's 6-step IoA fusion)")
    fusion_classes: str = param("same", "which overlapping boxes fusion merges: 'any' classes (paper) or only "
                                "boxes of the 'same' class (another class's box beside a big one is another "
                                "object, not a duplicate)", choices=("any", "same"))

    # ------------------------------------------------------------------------------------------- masks
    erosion_kernel: int = param(3, "side of the square kernel eroding each camera's union of masks (paper: 3); "
                                "larger drops more boundary pixels (mixed depth) but thins small objects; "
                                "1 = no erosion", lo=1, hi=15)
    floor_height: float = param(0.04, "depth segmenter: pixels whose world height is below this (m) are floor; "
                                "raising it removes more floor but cuts the bottom of low robots",
                                lo=0.0, hi=0.5)
    depth_bin: float = param(0.2, "depth segmenter: histogram bin (m) for the foreground depth mode; larger is "
                             "more robust to sparse masks, smaller separates objects close in depth",
                             lo=0.01, hi=2.0, advanced=True)
    mode_fraction: float = param(0.9, "depth segmenter: the foreground mode is the nearest histogram peak "
                                 "holding at least this fraction of the largest bin; lower prefers nearer "
                                 "(possibly occluding) surfaces: at 0.3 (paper preset) a person in front "
                                 "covering a quarter of a box took the box's mask", lo=0.0, hi=1.0, lo_open=True)
    mode_samples: int = param(2000, "depth segmenter: the depth histogram of a larger crop is taken on a pixel "
                              "grid of about this many samples; more is slower, fewer is noisier", lo=50, advanced=True)
    depth_window_factor: float = param(1.0, "depth segmenter: keep depths within mode +- (factor x class "
                                       "horizontal diagonal + depth_bin); larger keeps more of deep objects "
                                       "and more background", lo=0.05, hi=5.0)

    # ------------------------------------------------------------------------------------------- depth -> points
    depth_min: float = param(0.1, "depths (m) below this are invalid (0 = no surface)", lo=0.0)
    depth_max: float = param(80.0, "depths (m) above this are invalid (sky, far walls)", lo=0.0, lo_open=True)
    pixel_centre: float = param(0.5, "image coordinate of the centre of pixel column/row 0 (0.5 when the image "
                                "spans [0, W] x [0, H] as in Camera.project)", lo=0.0, hi=1.0, advanced=True)
    pixel_stride: int = param(1, "take every n-th masked pixel row and column (weights n^2 keep DBSCAN "
                              "densities); larger is faster and coarser", lo=1, hi=32, advanced=True)
    mask_max_pixels: int = param(2000, "per box, masks are computed on every s-th pixel row and column, s the "
                                 "smallest step leaving at most this many samples (a boundary band thinner "
                                 "than a sample is then not eroded); 0 = full resolution. Larger is slower "
                                 "and keeps finer boundaries", lo=0, advanced=True)
    max_pixels_per_view: int = param(800, "per object and camera, the stride is raised until at most this many "
                                     "masked pixels remain (bounds cost for near, large objects); 0 = no cap",
                                     lo=0, advanced=True)
    max_pixels_per_object: int = param(2400, "per object, the per-view pixel cap is lowered to this total divided "
                                       "by the number of cameras seeing it (bounds cost with many cameras); "
                                       "0 = no total cap", lo=0, advanced=True)
    max_spacing_factor: float = param(0.5, "the per-view pixel cap never spaces an object's points more than this "
                                      "x eps apart (at its median depth), so that DBSCAN neighbourhoods stay "
                                      "connected; smaller keeps more points", lo=0.05, hi=2.0, advanced=True)
    voxel_size: float = param(0.1, "DBSCAN runs on voxels of this side (m), one point per voxel weighted by "
                              "its pixel count; the box is then measured on the pixels' points of the chosen "
                              "voxels. Larger is faster and blurs the cluster boundary; keep below eps",
                              lo=0.0, lo_open=True, hi=1.0, advanced=True)

    # ------------------------------------------------------------------------------------------- DBSCAN + fit
    min_samples: int = param(50, "DBSCAN core-point weight (paper: 50 for all classes), in pixels of a "
                             "reference_resolution image; higher rejects more sparse noise and more of sparse "
                             "(far, occluded) objects", lo=1)
    reference_resolution: tuple = param((1920, 1080), "image size (W, H) that min_samples counts pixels of (the "
                                        "paper's AIC25 videos): a pixel of a W' x H' camera weighs "
                                        "(W H) / (W' H'), so the density threshold means the same surface area at "
                                        "any resolution; (0, 0) = raw pixel counts", lo=0, advanced=True)
    eps: tuple[float, ...] = param((0.2, 0.15, 0.25, 0.25, 0.2, 0.2),
                                   "DBSCAN radius (m) per class, larger for smaller classes (sparser, more "
                                   "fragmented clouds); larger joins fragments and nearby clutter",
                                   per_class=True, lo=0.0, lo_open=True)
    threads: int = param(2, "threads of the DBSCAN stage: with 2, the k-d tree queries of half of the objects run "
                         "in a helper thread (they release the GIL); results do not depend on it", lo=1, hi=2,
                         advanced=True)
    kernels: str = param("auto", "DBSCAN implementation: 'numba' = compiled kernel (mtmc3d[fast]; ~2x faster, "
                         "same partition), 'numpy' = k-d tree pairs + vectorised union-find, 'auto' = numba when "
                         "installed; the depth reader's chunk conversion, the classic descriptor and the observe "
                         "side's mask samples and single-view positions follow it (same bits either way)",
                         choices=("auto", "numba", "numpy"), advanced=True)
    cluster_anchor: float = param(1.0, "DBSCAN: of an object's clusters, those whose centre lies within this many "
                                  "footprint diagonals (prior w, l) of the track's multi-camera position come "
                                  "first, the largest of them (a box's cloud can hold more of an occluder or of "
                                  "the background than of the object); 0 = the largest cluster (paper)", lo=0.0)
    far_cluster_fallback: bool = param(True, "with cluster_anchor: a cluster farther than that from its track's "
                                       "multi-camera position is not used (the box goes to that position at the "
                                       "prior size: the cloud found an occluder or the background), unless "
                                       "another track of the class lies that near it (then it is that object's "
                                       "cloud and fusion merges the two); False = every cluster is used")
    min_points: int = param(20, "an object needs at least this many world points (before voxels) to be fitted; "
                            "fewer -> baseline box with a warning", lo=1)
    percentile_low: float = param(5.0, "lower percentile of the cluster along each box axis (paper: 5)",
                                  lo=0.0, hi=50.0)
    percentile_high: float = param(95.0, "upper percentile of the cluster along each box axis (paper: 95)",
                                   lo=50.0, hi=100.0)
    height_percentile: float = param(100.0, "box height = this percentile of the cluster's z (paper: max)",
                                     lo=50.0, hi=100.0)
    xy_centre: str = param("surface", "box xy centre: 'mean' of the cluster (paper), 'midrange' of the "
                           "percentiles along the box axes, or 'surface': the midrange where the cloud spans the "
                           "box's side, else the side's half beyond the face the cameras see "
                           "(mtmc3d.lift.boxfit.surface_centres)", choices=("mean", "midrange", "surface"))
    observe_range_factor: float = param(1.3, "Lifter.observe (mtmc.position = 'depth'): a row's depth position "
                                        "is dropped (the foot point is used) when the class's prior box placed "
                                        "there projects this many times smaller than the detected box (occlusion "
                                        "only shrinks boxes, so a smaller projection means the mask found the "
                                        "background); higher trusts depth more", lo=1.0, advanced=True)
    observe_foot_factor: float = param(0.65, "Lifter.observe: a row's depth position farther from its box's "
                                       "bottom-centre floor point (with observe_box_edges: from both of the "
                                       "centres its box edges give) than this times the class's footprint diagonal "
                                       "(prior w, l) is dropped: the mask found an occluder or a neighbour (a "
                                       "foot point errs by about half the footprint, so big classes get more "
                                       "room); higher trusts depth more", lo=0.0, lo_open=True, advanced=True)
    observe_box_edges: bool = param(True, "Lifter.observe: the foot-point check measures from where the box's "
                                    "edges put the object's centre, and either edge may vouch for a depth "
                                    "position: the bottom edge's floor point or the top edge's point at the "
                                    "class's height, each moved along the line of sight by the offset the "
                                    "priors learned from the training GT's unoccluded edges (edge_offset; "
                                    "else half the class's mean side); the top is rarely hidden from a camera "
                                    "above the objects, so it vouches where an occluder hides the bottom "
                                    "(mtmc3d.lift.edges); False = the bottom-centre floor point alone")
    observe_edge_fallback: bool = param(True, "Lifter.observe, with observe_box_edges: a row whose depth position "
                                        "is rejected while its box's two edges disagree (their centres farther "
                                        "apart than the check's room: one edge is hidden) goes to its top edge's "
                                        "centre where that is the nearer one to the depth position (an occluder "
                                        "in front hides the bottom edge, whose floor point then lies far beyond "
                                        "the object), not to the bottom's floor point; False = the floor point")
    observe_truncated: bool = param(True, "Lifter.observe: a row whose box is cut by the left or right image "
                                    "border is placed across the line of sight from its visible end plus half "
                                    "the class's mean side (the object goes on beyond the border), not at the "
                                    "midrange of its visible points")
    fit_bottom_cut: bool = param(True, "box fit and Lifter.observe: a view of a low rigid class (no taller than "
                                 "long: the camera sees its top) whose box touches the bottom image border shows "
                                 "the object's far part, its near part lying below the image: its points mark "
                                 "the far face, so the centre is half a side in front of them instead of beyond "
                                 "(a view's points mark its near face otherwise); only where the near top edge "
                                 "is below the image too (bottom_cut_tolerance)")
    bottom_cut_tolerance: float = param(0.1, "with fit_bottom_cut: a bottom-cut view shows the far part only when "
                                        "its nearest points lie within this (m) of where the image's bottom row "
                                        "meets the class's top height (the near top edge is below the image)",
                                        lo=0.0, advanced=True)
    fit_truncated: bool = param(True, "box fit: a view whose box touches the left or right image border counts the "
                                "object as going on beyond that side (lift.boxfit.surface_centres), as "
                                "observe_truncated does for the depth positions; False = the cameras' "
                                "directions alone decide which face the points mark")
    surface_depth: bool = param(True, "learn on the scene, per class, how deep inside its box the surface a "
                                "depth camera sees lies (a person's body does not fill its box), from pairs of "
                                "views of one track (mtmc3d.lift.surface; their depth positions, so only with "
                                "mtmc.position = depth), and put the box faces that far beyond the points in the "
                                "surface centre; False = the points mark the faces")
    surface_depth_pooled: bool = param(True, "with surface_depth: a legged class (person, humanoid robots) with "
                                       "fewer than 200 pair estimates of its own takes the legged classes' pooled "
                                       "median (the humanoids are seldom seen by two cameras at once; their bodies "
                                       "fill their boxes as little as a person's); False = 0 until it has its own")
    surface_min_angle: float = param(60.0, "surface_depth learns from pairs of views of one track whose lines of "
                                     "sight differ by at least this (degrees)", lo=0.0, hi=180.0, advanced=True)
    rigid_size_cv: float = param(0.02, "classes whose training boxes vary in size by at most this coefficient of "
                                 "variation (std / mean, every dimension; from the priors) take the prior size "
                                 "instead of the fitted one; 0 = never (paper); needs priors learned by "
                                 "`mtmc3d priors`", lo=0.0, hi=1.0)
    size_from_height: bool = param(True, "classes whose training boxes' footprint scales with their height (priors "
                                   "shape_ratio: people) and that are not rigid are sized from the cluster's "
                                   "measured height times the learned w / h and l / h, where that height lies "
                                   "within size_height_sigmas standard deviations of the class's mean (else the "
                                   "prior); False = the volume-gated fitted size (paper)")
    height_measured: bool = param(True, "classes neither rigid nor height-scaled take the cluster's measured "
                                  "height where it lies within size_height_sigmas of the class's learned "
                                  "heights (their footprint as before: the gated fit or the prior); False = the "
                                  "gated fit's or the prior's height (paper)")
    size_height_sigmas: float = param(3.0, "with size_from_height / height_measured: the measured heights "
                                      "accepted, in training standard deviations about the class's mean height",
                                      lo=0.0,
                                      advanced=True)
    alpha_lower: float = param(0.7, "if the fitted volume < alpha_lower x class mean volume, use the class "
                               "mean size (paper: 0.7)", lo=0.0)
    alpha_upper: float = param(1.5, "if the fitted volume > alpha_upper x class mean volume, use the class "
                               "mean size (paper: 1.5)", lo=1.0)

    # ------------------------------------------------------------------------------------------- fusion
    fusion_apart: bool = param(True, "fusion never merges the boxes of two tracks that both hold a detection of "
                               "one camera in the frame (one camera's two detections are two objects: people "
                               "standing close overlap in 3D); False = any overlapping pair (paper)")
    fusion_ioa: float = param(0.1, "boxes whose 3D IoA (intersection / smaller volume) with a larger box "
                              "exceeds this are fused into it (paper: 0.1)", lo=0.0, hi=1.0)

    # ------------------------------------------------------------------------------------------- yaw
    yaw_interval: int = param(10, "frames between yaw samples (paper: 10)", lo=1)
    yaw_window: int = param(30, "frames of positions the heading is fitted over: <= yaw_interval = the "
                            "two-point heading over the interval (paper); larger = a least-squares line through "
                            "every position of the window, updated only where its velocity stands out from the "
                            "fit's own residual noise (yaw_min_z) (mtmc3d.lift.yaw)", lo=0)
    yaw_refit: int = param(2, "with yaw_window: the line-fit heading is also refitted every this many frames "
                           "between the yaw_interval samples (which alone decide whether the track counts as "
                           "moving); 0 = at the samples only (paper; a heading up to yaw_interval frames old)", lo=0)
    yaw_curvature: bool = param(False, "with yaw_window: the heading is that of a quadratic fit's velocity at the "
                                "newest position where that velocity passes yaw_min_z (a line over the window "
                                "gives the heading of its middle, half a window behind a turning object's); "
                                "else the line's (mtmc3d.lift.yaw). Off: measured +0.2 / +0.6 on the foreign "
                                "pair, -0.8..+0.1 on our simulator's scenes (docs/benchmarks/world.md)")
    yaw_curvature_z: float = param(5.0, "with yaw_curvature: the path bends where its quadratic term exceeds this "
                                   "many standard errors (lower bends more often; 3 / 5 / 8 / 12 measured)", lo=0.0,
                                   advanced=True)
    yaw_min_z: float = param(6.0, "with yaw_window: the fitted speed must exceed this many standard errors of "
                             "the velocity (the heading's standard error below about 1 / this rad)", lo=0.0)
    yaw_min_displacement: float = param(0.15, "yaw is updated only when the target moved more than this (m) "
                                        "over the interval (paper: 0.15); held otherwise", lo=0.0)
    yaw_source: str = param("box", "positions the heading is measured from: 'box' = the fitted box centres "
                            "(paper: the target's world coordinates), 'ground' = the track's ground point "
                            "from the multi-camera stage", choices=("box", "ground"))
    yaw_second: str = param("fitted", "with yaw_source 'box' and a line-fit heading (yaw_window > yaw_interval): "
                            "'fitted' = the fitted boxes' centres (after their extents) are a second position "
                            "series: where the cluster centres moved, the heading comes from the series whose "
                            "line is the more significant (a cluster centre that jumps between two parts of a "
                            "border-cut view fails the test; the fitted centre follows the box's faces); "
                            "'off' = the cluster centres alone", choices=("off", "fitted"))
    default_yaw: float = param(0.0, "yaw (rad) of a box before its track has moved (and with yaw_refine off)",
                               lo=-3.1416, hi=3.1416)
    static_yaw: str = param("stopped", "with yaw_refine, the yaw of a box whose track has no motion heading yet "
                            "(or whose class has no heading learned in the priors): 'default' = default_yaw "
                            "(or heading + default offset); 'footprint' = from the object's 2D boxes where its "
                            "class is box-shaped (silhouette_max_error) and two cameras see it, else from the "
                            "cloud's footprint matched to the class prior's w / l (mtmc3d.lift.footprint); "
                            "an undecided frame keeps the track's last decided yaw; 'stopped' = the same also "
                            "for a track that did not move over its last yaw interval (objects that turn in "
                            "place)", choices=("default", "footprint", "stopped"))
    silhouette_max_error: float = param(10.0, "with static_yaw 'footprint' / 'stopped': classes whose silhouette "
                                        "yaw (mtmc3d.lift.boxyaw) erred by at most this (median degrees) on the "
                                        "training GT (priors box_yaw_error) take their still yaw from their 2D "
                                        "boxes in two or more cameras; 0 = never (footprint only)", lo=0.0,
                                        hi=90.0)
    silhouette_refit: bool = param(True, "with silhouette_max_error: each candidate yaw of the silhouette is scored "
                                   "at the centre of the box fitted to the cloud at that yaw (a box fitted to a "
                                   "partial cloud moves with its yaw); False = every candidate at the centre "
                                   "fitted at the frame's first yaw (a border-cut still forklift's yaw and "
                                   "centre then chased each other round a 7-frame cycle)")
    silhouette_hysteresis: float = param(0.02, "with silhouette_max_error: a still track's yaw decided within the "
                                         "last 5 frames stays unless the best candidate's silhouette costs at least "
                                         "this much less per view (the side costs' unit: box heights; the yaw is "
                                         "decided at all only when it costs 0.01 per view below the median "
                                         "candidate) than the candidate nearest it: the jittering boxes of a "
                                         "still forklift flipped its yaw between two near-equal candidates; "
                                         "0 = every frame's best", lo=0.0)
    principal_yaw_ratio: float = param(1.25, "with static_yaw 'footprint' / 'stopped': a still object whose cloud no "
                                       "rectangle fits (a blob: mtmc3d.lift.footprint.principal_axes) and spreads "
                                       "at least this many times wider along one axis than across takes its yaw "
                                       "from that axis, put along the box side the class's moving walkers show "
                                       "(lift.principal_min_samples); walkers only (pedestrian classes: vehicles are "
                                       "boxes); 0 = off (paper)", lo=0.0)
    principal_sample_interval: int = param(10, "with principal_yaw_ratio: moving objects' clouds are sampled every "
                                           "this many frames", lo=1, advanced=True)
    principal_min_height: float = param(0.5, "with principal_yaw_ratio: only cloud points above this fraction of "
                                        "the class's prior height count (a walker's legs spread along its stride "
                                        "while it moves, not while it stands)", lo=0.0, hi=1.0)
    principal_min_samples: int = param(20, "with principal_yaw_ratio: samples of moving walkers a class needs "
                                       "before they decide along which side of the box the axis lies (until "
                                       "then: the long side)", lo=1)
    principal_min_agreement: float = param(0.4, "with principal_yaw_ratio: how clearly those samples must show "
                                           "which side of the box the axis lies along (the size of the mean "
                                           "cosine of the doubled angle from the long side: +1 all along it, -1 "
                                           "all across; below this the class takes no principal-axis yaw)",
                                           lo=0.0, hi=1.0)
    moving_footprint_tol: float = param(45.0, "moving objects of box-shaped (non-pedestrian, elongated) classes take "
                                        "the yaw of their cloud's footprint where it lies within this many degrees "
                                        "of the motion heading (modulo 180: a box is symmetric), on the heading's "
                                        "side; 0 = the motion heading alone (paper)", lo=0.0, hi=90.0)
    moving_axis_lag: int = param(12, "with moving_footprint_tol: a moving vehicle whose footprint is undecided (a "
                                 "low box seen from above fills its rectangle) takes its cloud's principal axis "
                                 "instead, put along the box side its class's moving clouds show, where that axis "
                                 "changed less than the motion heading over this many frames on the class's "
                                 "tracks (mtmc3d.lift.footprint.Steadiness; a blob by lift.principal_yaw_ratio); "
                                 "0 = off", lo=0)
    moving_axis_min_samples: int = param(10, "with moving_axis_lag: changes a class needs before the steadier of "
                                         "the two is taken", lo=1, advanced=True)
    still_yaw_hold: bool = param(True, "a still track whose yaw estimate is undecided on a frame keeps its last "
                                 "decided one (False: default_yaw / the stale heading)")
    footprint_interval: int = param(3, "with static_yaw 'footprint' / 'stopped': a track's footprint yaw is "
                                    "estimated every this many frames and held in between (1 = every frame: "
                                    "~1 ms per still object per frame)", lo=1, advanced=True)
    yaw_forget_frames: int = param(300, "a track unseen for this many frames loses its yaw state (bounds "
                                   "memory)", lo=1, advanced=True)

    # ------------------------------------------------------------------------------------------- priors
    priors_path: str = param("", "ClassPriors JSON (mtmc3d priors GT... -o priors.json); '' = built-in "
                             "defaults from mtmc3d.core.types.CLASSES")

    def __post_init__(self) -> None:
        rr = tuple(self.reference_resolution)
        if len(rr) != 2 or any(not isinstance(v, int) or v < 0 for v in rr) or (0 in rr and rr != (0, 0)):
            from mtmc3d.core.errors import ConfigError

            raise ConfigError(f"config lift.reference_resolution: expected (W, H) positive integers or (0, 0), "
                              f"got {self.reference_resolution!r}")
        validate(self, "lift")
