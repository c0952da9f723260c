"""Configuration of the synthetic scene generator (section ``sim``).

One frozen keyword-only dataclass; every number that shapes the generated world, motion, renders or simulated
perception is a named field. Presets (``tiny``, ``default``, ``bench``) live in :mod:`mtmc3d.sim.generate`.
Units: metres, seconds, radians unless a field says otherwise; image sizes in pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

from mtmc3d.core.errors import ConfigError
from mtmc3d.core.params import param, validate
from mtmc3d.core.types import NUM_CLASSES

DET_NOISE_LEVELS = ("none", "easy", "medium", "hard")


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    # ------------------------------------------------------------------------------------------- sequence
    seed: int = param(3, "Master seed: the same seed and config give byte-identical scene files.", lo=0)
    num_cameras: int = param(6, "Number of cameras (ids Camera, Camera_01, ...).", lo=1, hi=99)
    num_frames: int = param(900, "Number of frames of every camera.", lo=1)
    width: int = param(1920, "Image width in pixels.", lo=32, hi=8192)
    height: int = param(1080, "Image height in pixels.", lo=32, hi=8192)
    fps: float = param(30.0, "Frame rate; motion is integrated with dt = 1 / fps.", lo=1.0, hi=240.0)
    num_agents: int = param(20, "Total number of identities (split over classes by class_weights).", lo=0)
    class_counts: tuple = param((), "Explicit agents per class (6 ints, class-id order); empty = use "
                                "num_agents and class_weights.")
    class_weights: tuple = param((0.55, 0.1, 0.1, 0.1, 0.075, 0.075),
                                 "Share of each class when class_counts is empty.", lo=0.0, per_class=True)
    # ------------------------------------------------------------------------------------------- world
    room_x: float = param(30.0, "Warehouse floor extent along world x (metres).", lo=8.0, hi=500.0)
    room_y: float = param(20.0, "Warehouse floor extent along world y (metres).", lo=8.0, hi=500.0)
    wall_height: float = param(9.0, "Height of the outer walls.", lo=2.0)
    wall_thickness: float = param(0.3, "Thickness of the outer walls.", lo=0.05)
    num_doors: int = param(2, "Door openings in the outer walls through which agents enter and leave.", lo=1)
    door_width: float = param(3.0, "Width of a door opening.", lo=1.0)
    shelf_depth: float = param(1.2, "Depth (short side) of a shelving block.", lo=0.3)
    shelf_length: float = param(6.0, "Length (long side) of a shelving block.", lo=1.0)
    shelf_height_min: float = param(2.0, "Lowest shelving block height.", lo=0.5)
    shelf_height_max: float = param(4.0, "Highest shelving block height.", lo=0.5)
    shelf_level_height: float = param(0.9, "Vertical spacing of shelf levels (texture only).", lo=0.2)
    aisle_width: float = param(2.6, "Free width between shelf rows; narrower aisles give closer passes.", lo=1.0)
    cross_aisle_width: float = param(2.5, "Free width between blocks of one row.", lo=1.0)
    wall_clearance: float = param(3.0, "Free margin between the walls and the shelving area.", lo=1.0)
    shelf_drop_fraction: float = param(0.25, "Fraction of shelf blocks left out (open floor areas).",
                                       lo=0.0, hi=1.0)
    # ------------------------------------------------------------------------------------------- cameras
    camera_height_min: float = param(4.0, "Lowest camera mounting height.", lo=0.5)
    camera_height_max: float = param(9.0, "Highest camera mounting height.", lo=0.5)
    hfov_min_deg: float = param(60.0, "Narrowest horizontal field of view (degrees).", lo=10.0, hi=150.0)
    hfov_max_deg: float = param(90.0, "Widest horizontal field of view (degrees).", lo=10.0, hi=150.0)
    inner_camera_fraction: float = param(0.25, "Fraction of cameras mounted inside the room (on poles in "
                                         "aisles) rather than along the walls.", lo=0.0, hi=1.0)
    roll_jitter_deg: float = param(1.5, "Std of the cameras' roll about their optical axis (degrees); real mounts "
                                   "are never perfectly level.", lo=0.0, hi=30.0)
    colour_jitter: float = param(0.06, "Std of each camera's per-channel colour gain (white balance / exposure "
                                 "differ between cameras).", lo=0.0, hi=0.5)
    principal_jitter: float = param(0.01, "Std of the principal point's offset from the image centre, as a "
                                    "fraction of the image size.", lo=0.0, hi=0.2)
    target_spread: float = param(0.3, "Look-at targets are drawn within this fraction of the room extent "
                                 "around its centre; smaller = more overlap between views.", lo=0.0, hi=0.5)
    # ------------------------------------------------------------------------------------------- agents
    size_jitter: tuple = param((0.06, 0.01, 0.0, 0.0, 0.01, 0.01), "Relative std of each identity's size "
                               "around the class size (persons vary most).", lo=0.0, hi=0.3, per_class=True)
    speed: tuple = param((1.3, 2.0, 1.0, 0.9, 0.8, 0.9), "Preferred speed per class (m/s).", lo=0.05,
                         per_class=True)
    speed_jitter: float = param(0.15, "Relative std of each identity's preferred speed.", lo=0.0, hi=0.5)
    yaw_rate: tuple = param((3.0, 0.9, 2.0, 1.5, 2.0, 2.0), "Maximum turning rate per class (rad/s).",
                            lo=0.05, per_class=True)
    accel: tuple = param((1.5, 1.0, 1.0, 0.8, 1.0, 1.0), "Maximum acceleration per class (m/s^2).", lo=0.05,
                         per_class=True)
    heading_axis: tuple = param(("y", "y", "x", "x", "y", "y"), "Box axis the heading (front) points along: "
                                "'x' = local X (w), 'y' = local Y (l). yaw = heading for 'x', heading - pi/2 "
                                "for 'y'.", choices=("x", "y"), per_class=True)
    idle_prob: float = param(0.35, "Probability of idling on reaching a waypoint.", lo=0.0, hi=1.0)
    idle_min_s: float = param(1.0, "Shortest idle (seconds).", lo=0.0)
    idle_max_s: float = param(6.0, "Longest idle (seconds).", lo=0.0)
    late_enter_fraction: float = param(0.25, "Fraction of identities that enter through a door mid-sequence.",
                                       lo=0.0, hi=1.0)
    early_leave_fraction: float = param(0.25, "Fraction of identities that leave through a door mid-sequence.",
                                        lo=0.0, hi=1.0)
    meet_prob: float = param(0.35, "Probability that a person's next goal is where another walking person is "
                             "(head-on encounters and close passes in the aisles).", lo=0.0, hi=1.0)
    pair_fraction: float = param(0.25, "Fraction of persons walking in twos, side by side (hard cases for "
                                 "association).", lo=0.0, hi=1.0)
    pair_spacing: float = param(0.7, "Centre distance between the two persons of a walking pair (metres).",
                                lo=0.3, hi=3.0)
    personal_space: float = param(0.5, "Gap (beyond both bodies) at which agents start to slow and sidestep; "
                                  "smaller = closer passes.", lo=0.0)
    lookalike_fraction: float = param(0.4, "Fraction of persons dressed in one of the shared uniforms.",
                                      lo=0.0, hi=1.0)
    num_uniforms: int = param(2, "Number of distinct uniforms (look-alike groups).", lo=1)
    nav_resolution: float = param(0.25, "Cell size of the navigation grid.", lo=0.05, hi=2.0)
    # ------------------------------------------------------------------------------------------- renders
    masks: bool = param(False, "Also write masks/<cam>.h5 instance maps (object id + 1).")
    video: bool = param(True, "Write videos/<cam>.mp4 (RGB).")
    depth_gzip_level: int = param(1, "gzip level of depth and mask datasets (fixed for reproducibility).",
                                  lo=0, hi=9)
    depth_noise: float = param(0.0, "Std of multiplicative depth noise (0.01 = 1 %).", lo=0.0, hi=0.5)
    depth_quant_rel: float = param(0.0, "Depth quantisation: levels (1 + this) apart, steps of about this times the "
                                   "depth, as a disparity sensor (mtmc3d.sim.sensor); bounds the bits noise adds.",
                                   lo=0.0, hi=0.1)
    depth_texture_mm: float = param(0.0, "Static per-camera surface relief added to the depth, uniform in +-this "
                                    "many mm. With depth_noise 0.002 and depth_quant_rel 0.001, texture 2 gives "
                                    "depth files of AIC25's size per frame (mtmc3d.sim.sensor.AIC25_LIKE).",
                                    lo=0.0, hi=1000.0)
    depth_hole_fraction: float = param(0.0, "Expected fraction of pixels inside missing-depth holes.",
                                       lo=0.0, hi=0.5)
    depth_hole_size: int = param(12, "Side of a square missing-depth hole (pixels).", lo=1)
    max_depth: float = param(65.0, "Surfaces farther than this (metres) are stored as 0 (no depth).",
                             lo=1.0, hi=65.535)
    gt_min_visible_pixels: int = param(40, "Objects with fewer visible pixels in a camera get no 2D box there.",
                                       lo=1)
    gt_require_visible: bool = param(True, "List an object in a frame's ground truth only when it is visible "
                                     "in at least one camera.")
    workers: int = param(1, "Processes rendering cameras in parallel (output does not depend on it).", lo=1)
    # ------------------------------------------------------------------------------------------- perception
    det_noise: str = param("medium", "Simulated detector quality (see mtmc3d.sim.perception).",
                           choices=DET_NOISE_LEVELS)
    detections: bool = param(True, "Write detections/<cam>.txt from the simulated detector.")
    embeddings: bool = param(False, "Also write detections/<cam>.emb.npy simulated ReID embeddings.")
    keypoints: bool = param(False, "Also write detections/<cam>.kpt.npy simulated 14-point keypoints.")
    embedding_dim: int = param(64, "Embedding dimension D.", lo=2)
    emb_noise: float = param(0.05, "Per-dimension std of embedding noise on an unoccluded view.", lo=0.0)
    emb_occlusion_noise: float = param(0.12, "Extra per-dimension embedding noise at full occlusion.", lo=0.0)
    lookalike_spread: float = param(0.35, "Distance in latent space between members of one uniform "
                                    "(relative to random identities ~1.4); smaller = harder.", lo=0.0)
    kpt_noise: float = param(0.015, "Keypoint position noise std as a fraction of the box height.", lo=0.0)

    def __post_init__(self) -> None:
        validate(self, "sim")
        if self.class_counts and len(self.class_counts) != NUM_CLASSES:
            raise ConfigError(f"config sim.class_counts: expected {NUM_CLASSES} counts, got {self.class_counts!r}")
        if any((not isinstance(c, int)) or c < 0 for c in self.class_counts):
            raise ConfigError(f"config sim.class_counts: counts must be non-negative integers: "
                              f"{self.class_counts!r}")
        for lo, hi in (("camera_height_min", "camera_height_max"), ("hfov_min_deg", "hfov_max_deg"),
                       ("shelf_height_min", "shelf_height_max"), ("idle_min_s", "idle_max_s")):
            if getattr(self, lo) > getattr(self, hi):
                raise ConfigError(f"config sim.{lo} ({getattr(self, lo)}) exceeds sim.{hi} ({getattr(self, hi)})")

    def counts(self) -> tuple[int, ...]:
        """Agents per class (class-id order): class_counts, else num_agents split by largest remainder."""
        if self.class_counts:
            return tuple(int(c) for c in self.class_counts)
        w = [float(x) for x in self.class_weights]
        total = sum(w)
        if total <= 0 or self.num_agents == 0:
            return (0,) * NUM_CLASSES
        quota = [self.num_agents * x / total for x in w]
        base = [int(q) for q in quota]
        order = sorted(range(NUM_CLASSES), key=lambda i: (-(quota[i] - base[i]), i))
        for i in order[: self.num_agents - sum(base)]:
            base[i] += 1
        return tuple(base)
