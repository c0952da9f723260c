"""Building blocks for the per-stage configuration dataclasses.

Every stage owns one frozen, keyword-only dataclass (e.g. ``mtmc3d.sct.config.SCTConfig``) whose fields are
declared with :func:`param`: a default (the paper's value), a docstring saying what raising it trades off,
and optional bounds or choices. :func:`validate` (called from ``__post_init__``) checks every field against
its declaration and raises :class:`~mtmc3d.core.errors.ConfigError` naming the key.

    @dataclass(frozen=True, kw_only=True)
    class FooConfig:
        eps: float = param(0.5, "DBSCAN radius in metres; larger merges ...", lo=0.0, lo_open=True)
        mode: str = param("late", "...", choices=("late", "baseline"))

        def __post_init__(self) -> None:
            validate(self, "foo")

Tuple-valued fields (per-class values) are declared with ``param(..., per_class=True)`` and must have one
entry per AIC25 class. Implementation and speed knobs (Kalman noise, kernels, threads, backends, model
input layouts, ...) are declared ``advanced=True``: ``mtmc3d config --defaults`` leaves them out unless they
differ from their default, ``--all`` prints them too; they load and validate like every other key.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from mtmc3d.core.errors import ConfigError


def param(default: Any, doc: str, *, lo: float | None = None, hi: float | None = None,
          lo_open: bool = False, hi_open: bool = False, choices: Sequence[Any] | None = None,
          per_class: bool = False, advanced: bool = False) -> Any:
    """Declare a config field with its documentation and bounds (see module docstring)."""
    meta = {"doc": doc, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open,
            "choices": tuple(choices) if choices is not None else None, "per_class": per_class,
            "advanced": advanced}
    if isinstance(default, (list, dict, set)):
        raise TypeError("config defaults must be immutable (use a tuple)")
    return dataclasses.field(default=default, metadata=meta)


def _check_scalar(key: str, value: Any, meta: dict[str, Any]) -> None:
    if meta.get("choices") is not None and value not in meta["choices"]:
        raise ConfigError(f"config {key}: {value!r} is not one of {', '.join(map(repr, meta['choices']))}")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if value != value:  # NaN
        raise ConfigError(f"config {key}: NaN is not allowed")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta.get("lo_open") and value == lo)):
        op = ">" if meta.get("lo_open") else ">="
        raise ConfigError(f"config {key}: {value!r} out of range (must be {op} {lo})")
    if hi is not None and (value > hi or (meta.get("hi_open") and value == hi)):
        op = "<" if meta.get("hi_open") else "<="
        raise ConfigError(f"config {key}: {value!r} out of range (must be {op} {hi})")


def validate(obj: Any, section: str) -> None:
    """Check every field of a config dataclass against its :func:`param` declaration."""
    from mtmc3d.core.types import NUM_CLASSES

    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = f"{section}.{f.name}"
        meta = dict(f.metadata)
        if not meta:
            continue
        expected_type = type(f.default) if f.default is not dataclasses.MISSING else None
        if expected_type is float and isinstance(value, int) and not isinstance(value, bool):
            try:
                value = float(value)
            except OverflowError:
                raise ConfigError(f"config {key}: an integer of {len(str(abs(value)))} digits is too large "
                                  "for a number") from None
            object.__setattr__(obj, f.name, value)
        if meta.get("per_class"):
            if isinstance(value, list):
                value = tuple(value)
                object.__setattr__(obj, f.name, value)
            if not isinstance(value, tuple) or len(value) != NUM_CLASSES:
                raise ConfigError(f"config {key}: expected {NUM_CLASSES} values (one per class), got {value!r}")
            for i, v in enumerate(value):
                _check_scalar(f"{key}[{i}]", v, meta)
            continue
        if expected_type is not None and expected_type is not type(None):
            ok = isinstance(value, expected_type) or (expected_type is float and isinstance(value, int))
            if expected_type is int and isinstance(value, bool):
                ok = False
            if expected_type is tuple and isinstance(value, list):
                value = tuple(value)
                object.__setattr__(obj, f.name, value)
                ok = True
            if not ok:
                raise ConfigError(f"config {key}: expected {expected_type.__name__}, got {value!r}")
        _check_scalar(key, value, meta)


def is_advanced(f: dataclasses.Field[Any]) -> bool:
    """Whether a config field is an implementation or speed knob (``param(..., advanced=True)``)."""
    return bool(f.metadata.get("advanced", False))


def field_doc(cls: type, name: str) -> str:
    """The documentation string of a config field."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return str(f.metadata.get("doc", ""))
    raise KeyError(name)
