"""Synthetic AIC25-format warehouse scenes and simulated perception.

Entry points: :func:`mtmc3d.sim.generate.generate_scene` (``generate_scene(out_dir, SimConfig) -> Path``),
:func:`mtmc3d.sim.generate.preset_config` (presets ``tiny``, ``small``, ``default``, ``bench``),
:class:`mtmc3d.sim.config.SimConfig`, :class:`mtmc3d.sim.generate.SceneModel` (world, cameras, agents and
motion without rendering). Modules: ``world`` (floor, walls, shelves, cameras, map), ``agents`` (identities and
motion), ``navigation`` (paths), ``bodies`` (shapes, keypoints), ``render`` (ray casting), ``perception``
(simulated detector / ReID / pose), ``h5chunks`` (fast depth and mask writing), ``generate`` (the scene).
"""

from __future__ import annotations

from typing import Any

__all__ = ["SceneModel", "SimConfig", "generate_scene", "preset_config"]


def __getattr__(name: str) -> Any:  # lazy: importing mtmc3d.sim stays cheap
    if name == "SimConfig":
        from mtmc3d.sim.config import SimConfig

        return SimConfig
    if name in ("SceneModel", "generate_scene", "preset_config"):
        from mtmc3d.sim import generate

        return getattr(generate, name)
    raise AttributeError(f"module 'mtmc3d.sim' has no attribute {name!r}")
