"""Tiny ONNX models with the exact input/output signatures of the real exports, built with ``onnx.helper``,
plus the tests of the shared ONNX plumbing (missing file, not a model, wrong input, failing inference).

The builders are imported by the other ``test_perception_*`` files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from onnx import TensorProto, helper, numpy_helper  # noqa: E402

from mtmc3d.core.errors import ModelError  # noqa: E402
from mtmc3d.perception.onnx_common import OnnxModel, TensorSpec  # noqa: E402

OPSET = 17
F = TensorProto.FLOAT


def _save(graph: onnx.GraphProto, path: Path, metadata: dict[str, str] | None = None) -> Path:
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = 8
    for k, v in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def _const(name: str, value: np.ndarray) -> onnx.NodeProto:
    return helper.make_node("Constant", [], [name], value=numpy_helper.from_array(np.asarray(value), name))


def head_model(path: Path, raw: np.ndarray, *, input_shape: tuple = (1, 3, 64, 64),
               brightness_gain: np.ndarray | None = None, names: dict[int, str] | None = None,
               kpt_shape: tuple[int, int] | None = None, input_name: str = "images",
               output_name: str = "output0", output_shape: tuple | None = None) -> Path:
    """A YOLO-style model: input ``images (B, 3, H, W)``, output ``(B, C, A) = raw + mean(image_b) * gain``.

    ``raw`` is the (C, A) head output in letterbox pixels; ``brightness_gain`` (C, A) makes the output depend
    on each image's mean intensity (to test batching); ``None`` entries of ``input_shape`` are dynamic axes.
    """
    raw = np.asarray(raw, dtype=np.float32)[None]
    gain = np.zeros_like(raw) if brightness_gain is None else np.asarray(brightness_gain, np.float32)[None]
    dims = [d if d is not None else f"d{i}" for i, d in enumerate(input_shape)]
    out_dims = list(output_shape) if output_shape is not None else [dims[0], raw.shape[1], raw.shape[2]]
    nodes = [
        helper.make_node("ReduceMean", [input_name], ["m4"], axes=[1, 2, 3], keepdims=1),
        _const("shape3", np.array([-1, 1, 1], dtype=np.int64)),
        helper.make_node("Reshape", ["m4", "shape3"], ["m"]),
        _const("gain", gain), _const("raw", raw),
        helper.make_node("Mul", ["m", "gain"], ["mg"]),
        helper.make_node("Add", ["raw", "mg"], [output_name]),
    ]
    graph = helper.make_graph(nodes, "head", [helper.make_tensor_value_info(input_name, F, dims)],
                              [helper.make_tensor_value_info(output_name, F, out_dims)])
    meta = {"task": "pose" if kpt_shape else "detect", "stride": "32"}
    if names is not None:
        meta["names"] = repr(names)
    if kpt_shape is not None:
        meta["kpt_shape"] = repr(list(kpt_shape))
    return _save(graph, path, meta)


def identity_embedding_model(path: Path, height: int, width: int, *, batch: int | None = None,
                             input_name: str = "input", output_name: str = "output") -> Path:
    """A ReID-style model ``(B, 3, h, w) -> (B, 3 h w)``: the flattened input itself, so the test can see the
    exact normalised crop the adapter fed."""
    b = batch if batch is not None else "batch"
    nodes = [helper.make_node("Flatten", [input_name], [output_name], axis=1)]
    graph = helper.make_graph(nodes, "reid", [helper.make_tensor_value_info(input_name, F, [b, 3, height, width])],
                              [helper.make_tensor_value_info(output_name, F, [b, 3 * height * width])])
    return _save(graph, path)


def sam_encoder_model(path: Path, size: int, *, variant: str = "sam", hwc: bool = False) -> Path:
    """An encoder ``(1, 3, S, S) -> embeddings`` with SAM (``image_embeddings``) or SAM 2 output names; with
    ``hwc`` a SAM 1 encoder with built-in pre-processing (input ``(h, w, 3)`` 0-255; output constant)."""
    inp = "images" if variant == "sam" else "image"
    e = size // 16
    if hwc:
        nodes = [helper.make_node("ReduceMean", ["input_image"], ["m"], axes=[0, 1, 2], keepdims=1),
                 _const("zeros", np.zeros((1, 3, e, e), np.float32)),
                 helper.make_node("Mul", ["zeros", "m"], ["image_embeddings"])]
        graph = helper.make_graph(nodes, "enc", [helper.make_tensor_value_info("input_image", F, ["h", "w", 3])],
                                  [helper.make_tensor_value_info("image_embeddings", F, [1, 3, e, e])])
        return _save(graph, path)
    nodes = [helper.make_node("AveragePool", [inp], ["pooled"], kernel_shape=[16, 16], strides=[16, 16])]
    outs = []
    if variant == "sam":
        nodes.append(helper.make_node("Identity", ["pooled"], ["image_embeddings"]))
        outs.append(helper.make_tensor_value_info("image_embeddings", F, [1, 3, e, e]))
    else:
        for name in ("high_res_feats_0", "high_res_feats_1", "image_embed"):
            nodes.append(helper.make_node("Identity", ["pooled"], [name]))
            outs.append(helper.make_tensor_value_info(name, F, [1, 3, e, e]))
    graph = helper.make_graph(nodes, "enc", [helper.make_tensor_value_info(inp, F, [1, 3, size, size])], outs)
    return _save(graph, path)


def sam_decoder_model(path: Path, size: int, *, variant: str = "sam", num_masks: int = 1,
                      low_res_name: str | None = "low_res_masks") -> Path:
    """A decoder whose mask logits are the signed distance to the prompt box (points 0 and 1 of
    ``point_coords``, in model-input pixels) on a low-resolution grid of S/4 covering the S x S input, so
    that the adapter's coordinate transform and mask resizing can be checked against the box.

    Mask k of ``num_masks`` is the box shrunk by 4 k input pixels; ``iou_predictions`` ranks mask
    ``num_masks - 1`` best, to test the selection.
    """
    low = size // 4
    centres = (np.arange(low, dtype=np.float32) + 0.5) * 4.0
    gx = np.broadcast_to(centres[None, :], (low, low)).reshape(1, 1, low, low)
    gy = np.broadcast_to(centres[:, None], (low, low)).reshape(1, 1, low, low)
    shrink = (np.arange(num_masks, dtype=np.float32) * 4.0).reshape(1, num_masks, 1, 1)
    iou = (np.arange(num_masks, dtype=np.float32) + 1.0).reshape(1, num_masks) / num_masks
    nodes = [_const("gx", gx.astype(np.float32)), _const("gy", gy.astype(np.float32)),
             _const("shrink", shrink), _const("iou", iou),
             _const("i0", np.array([0], np.int64)), _const("i1", np.array([1], np.int64)),
             _const("i2", np.array([2], np.int64)), _const("ax1", np.array([1], np.int64)),
             _const("ax2", np.array([2], np.int64)), _const("shp", np.array([1, 1, 1, 1], np.int64))]

    ends = {0: "i1", 1: "i2"}
    starts = {0: "i0", 1: "i1"}

    def coord(point: int, axis: int, out: str) -> None:
        # point_coords[0, point, axis] as a (1, 1, 1, 1) tensor
        nodes.append(helper.make_node("Slice", ["point_coords", starts[point], ends[point], "ax1"], [out + "_p"]))
        nodes.append(helper.make_node("Slice", [out + "_p", starts[axis], ends[axis], "ax2"], [out + "_c"]))
        nodes.append(helper.make_node("Reshape", [out + "_c", "shp"], [out]))

    coord(0, 0, "x1")
    coord(0, 1, "y1")
    coord(1, 0, "x2")
    coord(1, 1, "y2")
    nodes += [helper.make_node("Sub", ["gx", "x1"], ["dl"]), helper.make_node("Sub", ["x2", "gx"], ["dr"]),
              helper.make_node("Sub", ["gy", "y1"], ["dt"]), helper.make_node("Sub", ["y2", "gy"], ["db"]),
              helper.make_node("Min", ["dl", "dr", "dt", "db"], ["dist"]),
              helper.make_node("Sub", ["dist", "shrink"], ["low_masks"])]
    out_low = low_res_name or "masks"
    nodes.append(helper.make_node("Identity", ["low_masks"], [out_low]))
    nodes.append(helper.make_node("Identity", ["iou"], ["iou_predictions"]))
    if variant == "sam":
        emb = [helper.make_tensor_value_info("image_embeddings", F, [1, 3, size // 16, size // 16])]
    else:
        emb = [helper.make_tensor_value_info(n, F, [1, 3, size // 16, size // 16])
               for n in ("image_embed", "high_res_feats_0", "high_res_feats_1")]
    prompts = [helper.make_tensor_value_info("point_coords", F, [1, "n", 2]),
               helper.make_tensor_value_info("point_labels", F, [1, "n"]),
               helper.make_tensor_value_info("mask_input", F, [1, 1, low, low]),
               helper.make_tensor_value_info("has_mask_input", F, [1])]
    if variant == "sam":
        prompts.append(helper.make_tensor_value_info("orig_im_size", F, [2]))
    outputs = [helper.make_tensor_value_info(out_low, F, [1, num_masks, low, low]),
               helper.make_tensor_value_info("iou_predictions", F, [1, num_masks])]
    graph = helper.make_graph(nodes, "dec", emb + prompts, outputs)
    return _save(graph, path)


# --------------------------------------------------------------------------------------------------------------
# Tests of onnx_common
# --------------------------------------------------------------------------------------------------------------


def test_specs_and_metadata(tmp_path: Path) -> None:
    p = head_model(tmp_path / "m.onnx", np.zeros((6, 10)), input_shape=(None, 3, 64, 64), names={0: "person"})
    m = OnnxModel(p, role="YOLO detector")
    assert m.inputs == (TensorSpec("images", ("d0", 3, 64, 64), "float32"),)
    assert m.inputs[0].dim(0) is None and m.inputs[0].dim(2) == 64
    assert m.outputs[0].name == "output0"
    assert m.metadata["names"] == "{0: 'person'}"
    out = m.run({"images": np.zeros((2, 3, 64, 64))})[0]  # float64 feed is cast to the input's float32
    assert out.shape == (2, 6, 10)


def test_missing_file_names_the_model(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r"ReID model .*nope\.onnx.*file not found"):
        OnnxModel(tmp_path / "nope.onnx", role="ReID")
    with pytest.raises(ModelError, match="no model file given"):
        OnnxModel("", role="ReID")


def test_not_an_onnx_file(tmp_path: Path) -> None:
    bad = tmp_path / "junk.onnx"
    bad.write_bytes(b"this is not a protobuf")
    with pytest.raises(ModelError, match=r"junk\.onnx.*cannot be loaded as an ONNX model"):
        OnnxModel(bad, role="YOLO detector")


def test_wrong_image_input_and_failing_run(tmp_path: Path) -> None:
    p = identity_embedding_model(tmp_path / "r.onnx", 8, 4)
    m = OnnxModel(p, role="ReID")
    assert m.expect_image_input("x").name == "input"
    with pytest.raises(ModelError, match=r"inference failed on inputs input\(1, 3, 9, 4\)"):
        m.run({"input": np.zeros((1, 3, 9, 4), np.float32)})
    with pytest.raises(ModelError, match=r"missing input\(s\) point_coords"):
        m.require_inputs(["point_coords"], "a SAM decoder")
    p2 = head_model(tmp_path / "h.onnx", np.zeros((6, 3)), input_shape=(1, 1, 64, 64))
    with pytest.raises(ModelError, match=r"expected input images\(B, 3, H, W\).*got images\(1, 1, 64, 64\)"):
        OnnxModel(p2, role="YOLO detector").expect_image_input("images(B, 3, H, W)")
