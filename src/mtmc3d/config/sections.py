"""The whole pipeline's configuration: one section per stage, TOML files and ``--set`` overrides.

Each stage owns its frozen dataclass (``perception.config.PerceptionConfig``, ``sct.config.SCTConfig``,
``mtmc.config.MTMCConfig``, ``lift.config.LiftConfig``); :class:`PipelineConfig` composes them with the
paper's defaults. :func:`load_config` reads a TOML file and applies ``section.key=value`` overrides, rejecting
unknown sections and keys and out-of-range values with the key named (:class:`~mtmc3d.core.errors.ConfigError`).
:func:`to_toml` prints the full configuration with every field's documentation as comments.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mtmc3d.core.errors import ConfigError
from mtmc3d.core.params import param, validate
from mtmc3d.lift.config import LiftConfig
from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.refine.config import RefineConfig
from mtmc3d.sct.config import SCTConfig
from mtmc3d.state.config import StateConfig


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """How the online loop runs (section ``run``)."""

    max_frame: int = param(9000, "frames at or beyond this are not processed (the AIC25 protocol scores "
                           "0 <= frame < 9000)", lo=1)
    min_score_out: float = param(0.0, "3D boxes whose score is below this are not written to the submission; "
                                 "raising it trades recall for precision", lo=0.0, hi=1.0)
    camera_workers: int = param(1, "threads for per-camera work inside a scene (detection parsing, depth reads, "
                                "appearance); results do not depend on it", lo=1, hi=64, advanced=True)
    blas_threads: int = param(1, "BLAS / OpenMP threads while tracking (threadpoolctl), as in the batch workers "
                              "and benchmarks/: the tracker's matrix products are small, and idle BLAS threads "
                              "can spin on the core the tracker's own threads need; 0 = the libraries' default; "
                              "results do not depend on it", lo=0, advanced=True)
    depth_regions: bool = param(True, "decode only the depth chunks that this frame's tracked boxes touch (NaN "
                                "elsewhere) instead of whole frames; exact for every built-in segmenter, which "
                                "read depth only inside the boxes; results do not depend on it", advanced=True)
    depth_threads: int = param(2, "threads decoding a frame's depth before the lift stage (2: zlib releases the "
                               "GIL, so two threads inflate in parallel; holds the frame's decoded cameras at "
                               "once); results do not depend on it", lo=1, hi=2, advanced=True)
    decode_ahead: bool = param(False, "read frame t+1's detections, decode its video (classic / ONNX appearance) "
                               "and its depth (the chunks under all its detections) on a worker thread while the "
                               "tracker works on frame t; only with detection files and the depth segmenter. On "
                               "this project's loaded 2-core machine it did not pay reliably (0.88-1.15x the time "
                               "per frame, docs/benchmarks/scale.md); it should where a core is free. Results do "
                               "not depend on it", advanced=True)
    inflate: str = param("auto", "library inflating the depth chunks: auto = zlib-ng or libdeflate chunk by chunk "
                         "(by how well it compresses) when both are installed, else the first installed of "
                         "zlib-ng, libdeflate, isal, the standard zlib (mtmc3d.io.inflate); results do not "
                         "depend on it",
                         choices=("auto", "zlib-ng", "libdeflate", "isal", "zlib"), advanced=True)
    on_bad_depth: str = param("stop", "a depth file that cannot be used (not HDF5, truncated, a chunk that does not "
                              "decode, float or non-2-D frames): 'stop' ends the run naming it; 'skip' goes on "
                              "without that camera's depth where it fails (its objects get the box a missing depth "
                              "gives) and counts the views that lost depth per camera and reason in the summary",
                              choices=("stop", "skip"))

    def __post_init__(self) -> None:
        validate(self, "run")


SECTIONS: dict[str, type] = {
    "perception": PerceptionConfig,
    "sct": SCTConfig,
    "mtmc": MTMCConfig,
    "lift": LiftConfig,
    "state": StateConfig,
    "run": RunConfig,
    "refine": RefineConfig,
}


#: Named sets of values applied under a configuration file and ``--set`` (``--preset NAME``). ``default`` is the
#: best configuration we have measured (docs/benchmarks.md: the foreign scene and our simulator); ``paper``
#: restores the paper's system where the default goes beyond it, and the paper's ablation rows (Table 2) are
#: variants of it (:mod:`mtmc3d.apps.ablation`).
PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    "paper": {
        "lift.xy_centre": "mean",             # the cluster's mean xy
        "lift.rigid_size_cv": 0.0,            # fitted sizes, gated by the class volume
        "lift.static_yaw": "default",         # no footprint yaw before the object moves
        "lift.silhouette_max_error": 0.0,     # no yaw from the 2D boxes of a still object
        "lift.still_yaw_hold": False,         # an undecided still yaw falls back to default_yaw
        "lift.silhouette_refit": False,       # (2D-box yaw) every candidate scored at one fitted centre
        "lift.silhouette_hysteresis": 0.0,    # (2D-box yaw) every frame's best candidate
        "lift.yaw_window": 0,                 # the two-point heading over yaw_interval frames
        "lift.yaw_refit": 0,                  # (line-fit heading) fitted at the samples only
        "lift.moving_footprint_tol": 0.0,     # a moving box's yaw is its motion heading alone
        "lift.moving_axis_lag": 0,            # (with the footprint) no principal-axis yaw for moving vehicles
        "lift.fusion_classes": "any",         # overlapping boxes fuse whatever their classes
        "lift.fusion_apart": False,           # and whatever the cameras saw of them
        "lift.observe_truncated": False,      # (depth positions) a border-cut view at its visible midrange
        "lift.observe_box_edges": False,      # (depth positions) checked against the bottom-centre point alone
        "lift.observe_edge_fallback": False,  # (depth positions) a rejected one falls back to the foot point
        "lift.size_from_height": False,       # people's footprint fitted, not scaled with their height
        "lift.height_measured": False,        # the gated fit's or the prior's height
        "lift.cluster_anchor": 0.0,           # the largest DBSCAN cluster, wherever it lies
        "lift.far_cluster_fallback": False,   # and it is used wherever it lies
        "lift.fit_bottom_cut": False,         # a bottom-cut view's points mark the near face as any view's
        "lift.fit_truncated": False,          # side-cut views are fitted as uncut ones
        "lift.surface_depth": False,          # the visible points mark the box's faces
        "lift.surface_depth_pooled": False,   # (surface depth) each class from its own pairs of views alone
        "lift.principal_yaw_ratio": 0.0,      # (footprint yaw) a blob's spread gives no yaw
        "lift.yaw_second": "off",             # (line-fit heading) the cloud centres alone
        "lift.mode_fraction": 0.3,            # (depth segmenter) the nearest peak with 30 % of the largest bin
        "mtmc.position": "foot",              # homography foot points for association
        "mtmc.same_place_distance": 0.0,      # appearance decides the clustering of pedestrians
        "mtmc.same_place_appearance": "classic",  # (same place) ReID embeddings always decide
        "mtmc.rejoin_frames": 0,              # a view the spatial stage left out stays out of its track
        "mtmc.lost_same_class": False,        # a lost track may take a cluster of any class
        "mtmc.keys_stay": False,              # a merged cluster's views all go to the cluster's track
        "mtmc.lost_radius_top_speed": False,  # a lost track's radius grows at lost_radius_growth
        "mtmc.lost_same_place": 0.0,          # (classic descriptor) a lost track's re-match on appearance alone
        "state.enabled": "off",               # boxes fitted from scratch every frame, no coasting
        "state.unfitted_noise": 1.0,          # (track state) an unfitted box weighs as a fitted one
        "state.speed_cap": 0.0,               # (track state) output boxes move as their fits do
        "state.coast_absorbed": False,        # (track state) a track whose views another holds coasts too
    },
}


@dataclass(frozen=True, kw_only=True)
class PipelineConfig:
    """All stages' settings; the defaults are the best measured system (``PRESETS["paper"]`` gives the
    paper's)."""

    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    sct: SCTConfig = field(default_factory=SCTConfig)
    mtmc: MTMCConfig = field(default_factory=MTMCConfig)
    lift: LiftConfig = field(default_factory=LiftConfig)
    state: StateConfig = field(default_factory=StateConfig)
    run: RunConfig = field(default_factory=RunConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)  # the offline pass (refine, track --offline)

    def with_overrides(self, overrides: Mapping[str, Any] | Iterable[str]) -> PipelineConfig:
        """A copy with ``{"section.key": value}`` (or ``["section.key=value", ...]``) applied and validated."""
        items = parse_overrides(overrides) if not isinstance(overrides, Mapping) else dict(overrides)
        nested: dict[str, dict[str, Any]] = {}
        for key, value in items.items():
            section, _, name = key.partition(".")
            if not name:
                raise ConfigError(f"config {key}: expected section.key (sections: {', '.join(SECTIONS)})")
            nested.setdefault(section, {})[name] = value
        return _merge(self, nested, source="--set")

    def as_dict(self) -> dict[str, dict[str, Any]]:
        return {s: {f.name: getattr(getattr(self, s), f.name) for f in dataclasses.fields(getattr(self, s))}
                for s in SECTIONS}


def _merge(base: PipelineConfig, nested: Mapping[str, Any], source: str) -> PipelineConfig:
    changes: dict[str, Any] = {}
    for section, values in nested.items():
        if section not in SECTIONS:
            raise ConfigError(f"{source}: unknown config section {section!r} (expected one of {', '.join(SECTIONS)})")
        if not isinstance(values, Mapping):
            raise ConfigError(f"{source}: config section {section!r} must be a table of key = value")
        cls = SECTIONS[section]
        names = {f.name for f in dataclasses.fields(cls)}
        for k in values:
            if k not in names:
                import difflib

                near = difflib.get_close_matches(k, sorted(names), n=3, cutoff=0.6)
                hint = (f"did you mean {' or '.join(f'{section}.{n}' for n in near)}?" if near else
                        f"`mtmc3d config --defaults --all` lists the {len(names)} keys of [{section}]")
                raise ConfigError(f"{source}: unknown config key {section}.{k} ({hint})")
        current = getattr(base, section)
        try:
            changes[section] = dataclasses.replace(current, **dict(values))
        except TypeError as exc:
            raise ConfigError(f"{source}: config section {section}: {exc}") from None
    return dataclasses.replace(base, **changes)


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word, e.g. mtmc.temporal=hungarian


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``["lift.mode=baseline", "sct.max_age=40"]`` -> ``{"lift.mode": "baseline", "sct.max_age": 40}``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected section.key=value")
        v = _parse_value(value.strip())
        out[key.strip()] = tuple(v) if isinstance(v, list) else v
    return out


def preset_config(name: str = "default") -> PipelineConfig:
    """The configuration of preset ``name`` (:data:`PRESETS`)."""
    if name not in PRESETS:
        raise ConfigError(f"--preset {name!r}: unknown preset (known: {', '.join(PRESETS)})")
    return PipelineConfig().with_overrides(PRESETS[name])


def load_config(path: str | Path | None = None, overrides: Iterable[str] | Mapping[str, Any] = (), *,
                preset: str = "default") -> PipelineConfig:
    """The preset, then the TOML file (if any), then the overrides; everything validated."""
    cfg = preset_config(preset)
    if path is not None:
        p = Path(path)
        try:
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read config ({exc.strerror})") from None
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{p}: config is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: malformed TOML ({exc})") from None
        except RecursionError:
            raise ConfigError(f"{p}: malformed TOML (nested too deeply)") from None
        except ValueError as exc:  # e.g. an integer of more than 4300 digits (int's string conversion limit)
            raise ConfigError(f"{p}: malformed TOML ({exc})") from None
        doc = {s: {k: tuple(v) if isinstance(v, list) else v for k, v in t.items()} if isinstance(t, dict) else t
               for s, t in doc.items()}
        cfg = _merge(cfg, doc, source=str(p))
    return cfg.with_overrides(overrides)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def override_text(key: str, value: Any) -> str:
    """``section.key=value`` with the value in TOML (``lift.yaw_refine=false``), as ``--set`` reads it back."""
    return f"{key}={_toml_value(value)}"


def to_toml(cfg: PipelineConfig | None = None, comments: bool = True, *, advanced: bool = True) -> str:
    """The configuration as TOML; with ``comments`` each key is preceded by its documentation. Without
    ``advanced`` the implementation and speed knobs (``param(..., advanced=True)``) are left out where they
    have their default value (a file loaded back gives the same configuration either way)."""
    import textwrap

    from mtmc3d.core.params import is_advanced

    cfg = cfg or PipelineConfig()
    lines: list[str] = ["# mtmc3d configuration. Load with --config FILE; override single keys with",
                        "# --set section.key=value."]
    if not advanced:
        hidden = sum(is_advanced(f) for cls in SECTIONS.values() for f in dataclasses.fields(cls))
        lines.append(f"# The {hidden} implementation and speed settings at their defaults are not shown "
                     "(`mtmc3d config --all` shows every key).")
    lines.append("")
    for section, cls in SECTIONS.items():
        obj = getattr(cfg, section)
        if comments and cls.__doc__:
            lines.append(f"# {cls.__doc__.strip().splitlines()[0]}")
        lines.append(f"[{section}]")
        for f in dataclasses.fields(obj):
            if not advanced and is_advanced(f) and getattr(obj, f.name) == f.default:
                continue
            doc = f.metadata.get("doc", "")
            if comments and doc:
                lines.extend("# " + ln for ln in textwrap.wrap(doc, 100))
            lines.append(f"{f.name} = {_toml_value(getattr(obj, f.name))}")
        lines.append("")
    return "\n".join(lines)
