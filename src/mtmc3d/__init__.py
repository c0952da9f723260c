"""mtmc3d: online 3D multi-target multi-camera tracking.

Robust 2D tracking (Deep OC-SORT per camera, spatial clustering and MOT-ID-consistency temporal
association across cameras) followed by depth-based late 3D aggregation, after Le et al.,
"Online 3D Multi-Camera Perception through Robust 2D Tracking and Depth-based Late Aggregation"
(ICCV 2025 workshops, 3rd place AI City Challenge 2025 Track 1).

The public API is importable from the package (docs/api.md)::

    from mtmc3d import Pipeline, Scene, load_config, evaluate_aic25, ClassPriors, LivePipeline

Names are resolved lazily (PEP 562): ``import mtmc3d`` imports no numpy and no submodule, so the command
line's ``--help`` stays fast; the first access to a name imports the module that defines it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: public name -> the module defining it
_EXPORTS: dict[str, str] = {
    # running the tracker
    "Pipeline": "mtmc3d.pipeline", "FrameOutput": "mtmc3d.pipeline", "RunSummary": "mtmc3d.pipeline",
    "track_scene": "mtmc3d.pipeline",
    "LivePipeline": "mtmc3d.pipeline.live", "detections_from_numpy": "mtmc3d.pipeline.live",
    "detections_from_ultralytics": "mtmc3d.pipeline.live",
    # configuration
    "PipelineConfig": "mtmc3d.config", "load_config": "mtmc3d.config", "preset_config": "mtmc3d.config",
    "to_toml": "mtmc3d.config",
    # data
    "Scene": "mtmc3d.io.scene", "Camera": "mtmc3d.geometry.camera",
    "Detections": "mtmc3d.core.types", "Boxes3D": "mtmc3d.core.types", "GlobalTracks": "mtmc3d.core.types",
    "CLASSES": "mtmc3d.core.types", "CLASS_NAMES": "mtmc3d.core.types", "class_id": "mtmc3d.core.types",
    "ClassPriors": "mtmc3d.lift.priors", "learn_priors": "mtmc3d.lift.priors",
    # files
    "read_detections": "mtmc3d.io.motdet", "write_detections": "mtmc3d.io.motdet",
    "read_tracks": "mtmc3d.io.motdet", "write_tracks": "mtmc3d.io.motdet",
    "read_submission": "mtmc3d.io.submission", "write_submission": "mtmc3d.io.submission",
    "SubmissionWriter": "mtmc3d.io.submission", "BoxTable": "mtmc3d.io.submission",
    # evaluation
    "evaluate_aic25": "mtmc3d.eval.aic25", "load_ground_truth_table": "mtmc3d.eval.aic25",
    "evaluate_2d": "mtmc3d.eval.eval2d",
    # simulation
    "generate_scene": "mtmc3d.sim.generate",
    # errors
    "Mtmc3dError": "mtmc3d.core.errors", "SceneFormatError": "mtmc3d.core.errors", "ConfigError": "mtmc3d.core.errors",
    "ModelError": "mtmc3d.core.errors", "DepthFileError": "mtmc3d.core.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mtmc3d' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later accesses skip this hook
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names come from __getattr__
    from mtmc3d.config import PipelineConfig, load_config, preset_config, to_toml  # noqa: F401
    from mtmc3d.core.errors import ConfigError, DepthFileError, ModelError, Mtmc3dError, SceneFormatError  # noqa: F401
    from mtmc3d.core.types import CLASS_NAMES, CLASSES, Boxes3D, Detections, GlobalTracks, class_id  # noqa: F401
    from mtmc3d.eval.aic25 import evaluate_aic25, load_ground_truth_table  # noqa: F401
    from mtmc3d.eval.eval2d import evaluate_2d  # noqa: F401
    from mtmc3d.geometry.camera import Camera  # noqa: F401
    from mtmc3d.io.motdet import read_detections, read_tracks, write_detections, write_tracks  # noqa: F401
    from mtmc3d.io.scene import Scene  # noqa: F401
    from mtmc3d.io.submission import BoxTable, SubmissionWriter, read_submission, write_submission  # noqa: F401
    from mtmc3d.lift.priors import ClassPriors, learn_priors  # noqa: F401
    from mtmc3d.pipeline import FrameOutput, Pipeline, RunSummary, track_scene  # noqa: F401
    from mtmc3d.pipeline.live import LivePipeline, detections_from_numpy, detections_from_ultralytics  # noqa: F401
    from mtmc3d.sim.generate import generate_scene  # noqa: F401
