"""Shared ONNX Runtime plumbing: open a local model file and check its inputs and outputs.

Every ONNX adapter (YOLO detect / pose, ReID, SAM encoder / decoder) opens its model through
:class:`OnnxModel`, so that a missing file, a file that is not an ONNX model, a model with the wrong inputs
or unexpected outputs all fail with one :class:`~mtmc3d.core.errors.ModelError` whose message names the model
(its role and path) and says what was expected. Nothing is ever downloaded: the path must exist.

onnxruntime is an optional dependency (``pip install mtmc3d[onnx]``); it is imported only here, when a model
is opened.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mtmc3d.core.errors import ModelError

Dim = int | str | None

_ORT_TYPES = {"tensor(float)": "float32", "tensor(float16)": "float16", "tensor(double)": "float64",
              "tensor(int64)": "int64", "tensor(int32)": "int32", "tensor(uint8)": "uint8",
              "tensor(bool)": "bool"}


@dataclass(frozen=True)
class TensorSpec:
    """One model input or output: name, shape (an int per fixed axis, a str / None per dynamic axis), dtype."""

    name: str
    shape: tuple[Dim, ...]
    dtype: str

    def dim(self, axis: int) -> int | None:
        """The fixed size of ``axis`` or ``None`` when it is dynamic."""
        d = self.shape[axis]
        return d if isinstance(d, int) and d > 0 else None

    def __str__(self) -> str:
        dims = ", ".join(str(d) if isinstance(d, int) and d > 0 else (d or "?") for d in self.shape)
        return f"{self.name}({dims}) {self.dtype}"


def _ort() -> Any:
    try:
        import onnxruntime
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ModelError("onnxruntime is not installed; install the 'onnx' extra: pip install 'mtmc3d[onnx]'") \
            from exc
    return onnxruntime


class OnnxModel:
    """An onnxruntime session on a local ``.onnx`` file with its input/output specs and metadata.

    Args:
        path: local model file.
        role: what the model is for, used in every error message (e.g. ``"YOLO detector"``).
        num_threads: intra-op threads (0 = onnxruntime's default).

    Attributes:
        inputs, outputs: tuples of :class:`TensorSpec` in the model's order.
        metadata: the model's custom metadata map (Ultralytics stores ``names``, ``imgsz``, ``kpt_shape``...).
    """

    def __init__(self, path: str | os.PathLike[str], *, role: str, num_threads: int = 0) -> None:
        self.path = Path(path)
        self.role = role
        if not str(path):
            raise ModelError(f"{role} model: no model file given")
        if not self.path.is_file():
            raise ModelError(f"{self.label}: file not found (models are never downloaded: give a local .onnx path)")
        ort = _ort()
        opts = ort.SessionOptions()
        if num_threads:
            opts.intra_op_num_threads = int(num_threads)
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(self.path), sess_options=opts,
                                                providers=["CPUExecutionProvider"])
        except Exception as exc:
            raise ModelError(f"{self.label}: cannot be loaded as an ONNX model ({type(exc).__name__}: "
                             f"{str(exc).strip().splitlines()[0] if str(exc).strip() else ''})") from exc
        self.inputs = tuple(TensorSpec(i.name, tuple(i.shape), _ORT_TYPES.get(i.type, i.type))
                            for i in self.session.get_inputs())
        self.outputs = tuple(TensorSpec(o.name, tuple(o.shape), _ORT_TYPES.get(o.type, o.type))
                             for o in self.session.get_outputs())
        meta = self.session.get_modelmeta()
        self.metadata: dict[str, str] = dict(meta.custom_metadata_map or {})

    # ---- messages ------------------------------------------------------------------------------------------
    @property
    def label(self) -> str:
        return f"{self.role} model {str(self.path)!r}"

    def signature(self) -> str:
        """Human-readable ``inputs [...] -> outputs [...]`` of the model."""
        return (f"inputs [{'; '.join(map(str, self.inputs))}] -> outputs [{'; '.join(map(str, self.outputs))}]")

    def error(self, message: str) -> ModelError:
        """A :class:`ModelError` naming this model, the problem and the model's actual signature."""
        return ModelError(f"{self.label}: {message}; the model has {self.signature()}")

    # ---- checks --------------------------------------------------------------------------------------------
    def input_named(self, name: str) -> TensorSpec | None:
        return next((s for s in self.inputs if s.name == name), None)

    def output_named(self, name: str) -> TensorSpec | None:
        return next((s for s in self.outputs if s.name == name), None)

    def expect_image_input(self, what: str) -> TensorSpec:
        """The single float ``(N, 3, H, W)`` input of an image model, or a ModelError saying ``what`` was expected."""
        if len(self.inputs) != 1:
            raise self.error(f"expected exactly 1 input {what}, found {len(self.inputs)}")
        spec = self.inputs[0]
        if len(spec.shape) != 4 or (spec.dim(1) is not None and spec.dim(1) != 3) or spec.dtype not in (
                "float32", "float16"):
            raise self.error(f"expected input {what}, got {spec}")
        return spec

    def expect_outputs(self, count: int, what: str) -> tuple[TensorSpec, ...]:
        """Check the number of outputs (at least ``count``) and return the outputs."""
        if len(self.outputs) < count:
            raise self.error(f"expected {count} output(s) {what}, found {len(self.outputs)}")
        return self.outputs

    def require_inputs(self, names: Sequence[str], what: str) -> None:
        """Check that every input name in ``names`` exists (a decoder-style model with named inputs)."""
        missing = [n for n in names if self.input_named(n) is None]
        if missing:
            raise self.error(f"missing input(s) {', '.join(missing)} ({what})")

    # ---- inference -----------------------------------------------------------------------------------------
    def run(self, feeds: Mapping[str, np.ndarray], outputs: Sequence[str] | None = None) -> list[np.ndarray]:
        """Run the session; onnxruntime failures (e.g. a shape the model rejects) become ModelError."""
        typed = {}
        for name, value in feeds.items():
            spec = self.input_named(name)
            dtype = spec.dtype if spec is not None and spec.dtype in ("float32", "float16", "float64", "int64",
                                                                      "int32", "uint8", "bool") else None
            typed[name] = np.ascontiguousarray(value, dtype=dtype) if dtype else np.ascontiguousarray(value)
        try:
            return list(self.session.run(list(outputs) if outputs is not None else None, typed))
        except Exception as exc:
            shapes = ", ".join(f"{k}{tuple(v.shape)}" for k, v in typed.items())
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise self.error(f"inference failed on inputs {shapes}: {first}") from exc


def parse_metadata_literal(text: str | None) -> Any:
    """Parse a Python-literal metadata value (Ultralytics writes ``names`` as ``"{0: 'person', ...}"``)."""
    if text is None:
        return None
    import ast

    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return None
