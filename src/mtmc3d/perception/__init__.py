"""Perception backends behind the protocols of :mod:`mtmc3d.perception.protocols`.

- :mod:`~mtmc3d.perception.files`: detection / embedding / keypoint files (bring-your-own);
- :mod:`~mtmc3d.perception.classic`: HSV stripe-histogram appearance (no model);
- :mod:`~mtmc3d.perception.yolo`, :mod:`~mtmc3d.perception.reid`, :mod:`~mtmc3d.perception.pose`,
  :mod:`~mtmc3d.perception.sam`: ONNX adapters (onnxruntime, local model files only).

Submodules are imported on use, so that onnxruntime stays optional.
"""
