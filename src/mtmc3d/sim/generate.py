"""Scene generation: world + agents + motion -> per-camera renders and simulated perception, AIC25 layout.

``generate_scene(out_dir, cfg)`` writes (docs/formats.md)::

    calibration.json  ground_truth.json  map.png  depth_maps/<cam>.h5  videos/<cam>.mp4
    [masks/<cam>.h5]  [detections/<cam>.txt  <cam>.emb.npy  <cam>.kpt.npy]

Determinism: independent random streams ``default_rng([seed, stream, ...])`` for the world, cameras, identities,
motion and per camera perception / depth noise, so the files are byte-identical for the same config (the
number of worker processes does not matter). Every file goes through the mtmc3d.io writers (atomic).

Ground truth: every present agent's box (centre at h / 2 above the floor, size (w, l, h), rotation
[0, 0, yaw]); ``2d bounding box visible`` from the instance map (pixel-edge box of the visible pixels) for
cameras where at least ``gt_min_visible_pixels`` pixels show it; with ``gt_require_visible`` an object is listed
in a frame only when some camera sees it.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import CLASSES, Boxes3D, FloatArray
from mtmc3d.geometry.camera import Camera
from mtmc3d.sim.agents import Agents, Trajectories, make_agents
from mtmc3d.sim.bodies import Pose, Prim, body_prims, keypoints_3d
from mtmc3d.sim.config import SimConfig
from mtmc3d.sim.h5chunks import StaticChunkDepthWriter, StaticChunkMaskWriter
from mtmc3d.sim.motion import simulate
from mtmc3d.sim.perception import NOISE_LEVELS, identity_latents, simulate_detections
from mtmc3d.sim.render import CameraRenderer
from mtmc3d.sim.sensor import sensor_depth, texture_field
from mtmc3d.sim.world import World, build_world, draw_map, place_cameras

S_WORLD, S_CAMERAS, S_AGENTS, S_MOTION, S_LATENT, S_DETECT, S_DEPTH, S_COLOUR, S_TEXTURE = range(9)
SWING_SPEED = 1.2  # m/s at which the gait swing is full

PRESETS: dict[str, dict[str, Any]] = {
    "tiny": {"num_cameras": 3, "num_frames": 60, "width": 640, "height": 360, "num_agents": 8,
             "room_x": 16.0, "room_y": 12.0, "wall_clearance": 2.5, "shelf_length": 4.0,
             "gt_min_visible_pixels": 20, "masks": True, "embeddings": True, "keypoints": True,
             "late_enter_fraction": 0.15, "early_leave_fraction": 0.3, "idle_max_s": 1.0,
             # open and well covered: most identities are seen, so the short scene exercises every stage
             "shelf_height_max": 3.0, "shelf_drop_fraction": 0.4, "camera_height_min": 5.5},
    "small": {"num_cameras": 4, "num_frames": 300, "width": 960, "height": 540, "num_agents": 12,
              "room_x": 24.0, "room_y": 16.0, "masks": True, "embeddings": True, "keypoints": True},
    "default": {},
    "bench": {"num_cameras": 8, "num_frames": 900, "width": 1920, "height": 1080, "num_agents": 20},
}


def preset_config(name: str, **overrides: Any) -> SimConfig:
    """A :class:`SimConfig` from a named preset, with field overrides."""
    from mtmc3d.core.errors import ConfigError

    if name not in PRESETS:
        raise ConfigError(f"unknown sim preset {name!r}; expected one of {', '.join(PRESETS)}")
    return SimConfig(**{**PRESETS[name], **overrides})


def rng_for(cfg: SimConfig, *stream: int) -> np.random.Generator:
    return np.random.default_rng([cfg.seed, *stream])


@dataclass(frozen=True, eq=False)
class SceneModel:
    """Everything about a scene except the renders; built deterministically from the config."""

    cfg: SimConfig
    world: World
    cameras: list[Camera]
    agents: Agents
    traj: Trajectories

    @classmethod
    def build(cls, cfg: SimConfig) -> SceneModel:
        world = build_world(cfg, rng_for(cfg, S_WORLD))
        cams = place_cameras(cfg, world, rng_for(cfg, S_CAMERAS))
        agents = make_agents(cfg, rng_for(cfg, S_AGENTS))
        traj = simulate(cfg, world, agents, rng_for(cfg, S_MOTION))
        return cls(cfg, world, cams, agents, traj)

    @cached_property
    def yaw(self) -> FloatArray:
        return self.traj.yaw(self.agents, self.cfg.heading_axis)

    def boxes(self, f: int) -> Boxes3D:
        """Ground-truth boxes of the agents present in frame ``f`` (track_id = object id)."""
        idx = np.flatnonzero(self.traj.active[f])
        size = self.agents.size[idx]
        centre = np.column_stack([self.traj.xy[f, idx], size[:, 2] / 2])
        return Boxes3D(centre=centre, size=size, yaw=self.yaw[f, idx], class_id=self.agents.class_id[idx],
                       track_id=idx.astype(np.int64))

    def pose(self, f: int, i: int) -> Pose:
        w, l_, h = (float(v) for v in self.agents.size[i])
        axis = self.cfg.heading_axis[int(self.agents.class_id[i])]
        dims = (l_, w, h) if axis == "y" else (w, l_, h)
        swing = min(1.0, float(self.traj.speed[f, i]) / SWING_SPEED)
        return Pose(float(self.traj.xy[f, i, 0]), float(self.traj.xy[f, i, 1]), float(self.traj.heading[f, i]),
                    dims, float(self.traj.phase[f, i]), swing)

    def frame_agents(self, f: int) -> list[tuple[int, list[Prim], FloatArray]]:
        """(object id, primitives, (8, 3) GT box corners) of every agent present in frame ``f``."""
        b = self.boxes(f)
        corners = box_corners(b.centre, b.size, b.yaw)
        out = []
        for k, i in enumerate(b.track_id.tolist()):
            prims = body_prims(int(self.agents.class_id[i]), self.pose(f, i), self.agents.colours[i],
                               bool(self.agents.pattern[i]))
            out.append((i, prims, corners[k]))
        return out

    def keypoints(self, f: int) -> dict[int, FloatArray]:
        """Object id -> (14, 3) world keypoints of the legged agents present in frame ``f``."""
        ids = np.flatnonzero(self.traj.active[f]).tolist()
        return {i: keypoints_3d(self.pose(f, i)) for i in ids if CLASSES[int(self.agents.class_id[i])].pedestrian}


def box_corners(centre: FloatArray, size: FloatArray, yaw: FloatArray) -> FloatArray:
    """(N, 8, 3) corners of yaw-rotated boxes (AIC25 convention: w along local X, l along local Y)."""
    s = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    loc = s[None] * size[:, None, :]
    c, n = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    return centre[:, None, :] + np.stack([c * loc[..., 0] - n * loc[..., 1], n * loc[..., 0] + c * loc[..., 1],
                                          loc[..., 2]], axis=-1)


# ---------------------------------------------------------------------------------------------- one camera
@dataclass(frozen=True, eq=False)
class CameraResult:
    """Per frame: object ids and visible boxes (pixel edges) of the objects the camera sees."""

    camera: str
    visible: list[tuple[npt.NDArray[np.int64], FloatArray]]


def _add_depth_noise(mm: npt.NDArray[np.uint16], cfg: SimConfig, rng: np.random.Generator,
                     texture: npt.NDArray[np.float32] | None = None) -> npt.NDArray[np.uint16]:
    out = sensor_depth(mm, rng, noise=cfg.depth_noise, quant_rel=cfg.depth_quant_rel, texture=texture)
    if cfg.depth_hole_fraction > 0:
        out = out.copy() if out is mm else out
        H, W = mm.shape
        s = cfg.depth_hole_size
        n = int(rng.poisson(cfg.depth_hole_fraction * H * W / (s * s)))
        ys, xs = rng.integers(0, H, n), rng.integers(0, W, n)
        for y, x in zip(ys.tolist(), xs.tolist(), strict=True):
            out[y:y + s, x:x + s] = 0
    return out


def render_camera(model: SceneModel, k: int, out: Path, on_frame: Callable[[int], None] | None = None,
                  latents: FloatArray | None = None) -> CameraResult:
    """Render camera ``k`` over all frames and write its depth, video, masks and detections."""
    from mtmc3d.io.motdet import write_detections
    from mtmc3d.io.video import VideoWriter

    cfg, cam = model.cfg, model.cameras[k]
    gain = 1.0 + cfg.colour_jitter * np.clip(rng_for(cfg, S_COLOUR, k).standard_normal(3), -2.5, 2.5)
    renderer = CameraRenderer(cam, model.world, cfg.max_depth, gain=tuple(gain.tolist()))
    det_rng, depth_rng = rng_for(cfg, S_DETECT, k), rng_for(cfg, S_DEPTH, k)
    texture = (texture_field((cam.height, cam.width), cfg.depth_texture_mm, rng_for(cfg, S_TEXTURE, k))
               if cfg.depth_texture_mm > 0 else None)
    noise = NOISE_LEVELS[cfg.det_noise]
    visible: list[tuple[npt.NDArray[np.int64], FloatArray]] = []
    dets = []
    writers: list[Any] = [StaticChunkDepthWriter(out / "depth_maps" / f"{cam.id}.h5", level=cfg.depth_gzip_level,
                                                 reference=renderer.static_mm)]
    video = VideoWriter(out / "videos" / f"{cam.id}.mp4", cfg.fps, (cam.width, cam.height)) if cfg.video else None
    masks = StaticChunkMaskWriter(out / "masks" / f"{cam.id}.h5", level=cfg.depth_gzip_level,
                                  shape=(cam.height, cam.width)) if cfg.masks else None
    writers += [w for w in (video, masks) if w is not None]
    ok = False
    try:
        for f in range(cfg.num_frames):
            fr = renderer.render(model.frame_agents(f))
            keep = fr.visible_px >= cfg.gt_min_visible_pixels
            visible.append((fr.ids[keep], fr.visible_xyxy[keep]))
            writers[0].write(f, _add_depth_noise(fr.depth_mm, cfg, depth_rng, texture))
            if video is not None:
                video.write(fr.rgb)
            if masks is not None:
                masks.write(f, fr.instance)
            if cfg.detections:
                dets.append((f, simulate_detections(
                    cam, fr.ids[keep], fr.visible_xyxy[keep], fr.amodal_xyxy[keep], fr.visible_px[keep],
                    fr.amodal_px[keep], model.agents.class_id, noise, det_rng, cfg=cfg,
                    latents=latents if cfg.embeddings else None,
                    keypoints_3d=model.keypoints(f) if cfg.keypoints else None, instance=fr.instance)))
            if on_frame is not None:
                on_frame(1)
        ok = True
    finally:
        for w in writers:
            w.close(ok=ok)
    if cfg.detections:
        write_detections(out / "detections" / f"{cam.id}.txt", dets, embeddings=cfg.embeddings,
                         keypoints=cfg.keypoints)
    return CameraResult(cam.id, visible)


def _worker(args: tuple[SceneModel, int, str, FloatArray]) -> CameraResult:
    model, k, out, latents = args
    return render_camera(model, k, Path(out), latents=latents)


def _latents(model: SceneModel) -> FloatArray:
    return identity_latents(model.agents.group, model.cfg, rng_for(model.cfg, S_LATENT))


# ---------------------------------------------------------------------------------------------- the scene
def generate_scene(out_dir: str | Path, cfg: SimConfig, on_frame: Callable[[int], None] | None = None) -> Path:
    """Generate a complete AIC25-layout scene in ``out_dir``; returns the folder.

    ``on_frame(n)`` is called as camera frames are finished (``num_cameras * num_frames`` in total).
    """
    from mtmc3d.io.atomic import atomic_path
    from mtmc3d.io.calibration import write_calibration
    from mtmc3d.io.ground_truth import GTFrame, write_ground_truth

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = SceneModel.build(cfg)
    write_calibration(out / "calibration.json", model.cameras, model.world.map_info())
    import cv2

    with atomic_path(out / "map.png") as tmp:
        cv2.imwrite(str(tmp), cv2.cvtColor(draw_map(model.world), cv2.COLOR_RGB2BGR))
    lat = _latents(model)
    if cfg.workers > 1 and len(model.cameras) > 1:
        import multiprocessing as mp

        # the model (world, cameras, identities, motion: a few MB) is sent to the workers, not rebuilt
        with ProcessPoolExecutor(max_workers=cfg.workers, mp_context=mp.get_context("fork")) as ex:
            results = []
            for res in ex.map(_worker, [(model, k, str(out), lat) for k in range(len(model.cameras))]):
                results.append(res)
                if on_frame is not None:
                    on_frame(cfg.num_frames)
    else:
        results = [render_camera(model, k, out, on_frame, latents=lat) for k in range(len(model.cameras))]

    def frames() -> Any:
        for f in range(cfg.num_frames):
            boxes = model.boxes(f)
            vis = {r.camera: r.visible[f] for r in results if len(r.visible[f][0])}
            if cfg.gt_require_visible:
                seen = np.zeros(len(boxes), dtype=bool)
                for ids, _ in vis.values():
                    seen |= np.isin(boxes.track_id, ids)
                boxes = boxes[seen]
            yield f, GTFrame(boxes=boxes, visible=vis)

    write_ground_truth(out / "ground_truth.json", frames())
    return out
