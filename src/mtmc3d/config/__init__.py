"""The whole pipeline's configuration: one section per stage composed into :class:`PipelineConfig`, the
presets (named sets of values), TOML files and ``--set`` overrides (:mod:`mtmc3d.config.sections`)."""

from __future__ import annotations

from mtmc3d.config.sections import (
    PRESETS,
    SECTIONS,
    PipelineConfig,
    RunConfig,
    load_config,
    override_text,
    parse_overrides,
    preset_config,
    to_toml,
)

__all__ = ["PRESETS", "SECTIONS", "PipelineConfig", "RunConfig", "load_config", "override_text", "parse_overrides",
           "preset_config", "to_toml"]
