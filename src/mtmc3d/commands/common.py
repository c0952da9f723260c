"""Arguments and helpers shared by the commands that run the tracker (track, ablate, batch, demo)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

from mtmc3d.errors import ConfigError


def add_config_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="TOML configuration file (see `mtmc3d config --defaults`)")
    p.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override one configuration key (repeatable), e.g. --set mtmc.temporal=hungarian")
    p.add_argument("--priors", metavar="JSON", help="class priors from `mtmc3d priors` (default: built-in)")


def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="scene folder (AIC25 layout)")
    p.add_argument("--detections", metavar="DIR", help="per-camera detection files (default: SCENE/detections)")
    p.add_argument("--scene-id", type=int, default=None,
                   help="scene id written to the submission (default: the number in the folder name, else 0)")
    p.add_argument("--frames", metavar="A:B", help="process frames A <= f < B only")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def scene_id_of(scene: str | Path, given: int | None) -> int:
    if given is not None:
        return given
    m = re.search(r"(\d+)$", Path(scene).resolve().name)
    return int(m.group(1)) if m else 0


def parse_frames(text: str | None) -> range | None:
    if not text:
        return None
    m = re.fullmatch(r"\s*(\d*)\s*:\s*(\d*)\s*", text)
    if not m or not m.group(2):
        raise ConfigError(f"--frames {text!r}: expected A:B with B > A >= 0")
    a, b = int(m.group(1) or 0), int(m.group(2))
    if b <= a:
        raise ConfigError(f"--frames {text!r}: expected A:B with B > A >= 0")
    return range(a, b)


def load_from_args(args: argparse.Namespace) -> tuple[Any, Any]:
    """``(PipelineConfig, ClassPriors | None)`` from --config / --set / --priors."""
    from mtmc3d.config import load_config

    cfg = load_config(args.config, args.overrides)
    priors = None
    if getattr(args, "priors", None):
        from mtmc3d.lift.priors import ClassPriors

        priors = ClassPriors.load(args.priors)
    return cfg, priors
