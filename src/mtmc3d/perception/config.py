"""Configuration of the perception stage (section ``perception``): which backends run and their parameters.

The ``detector`` / ``embedder`` / ``pose`` / ``segmenter`` choices select a backend by name; the model paths
are local files (nothing is ever downloaded). Thresholds default to the values the reference tools use
(Ultralytics ``predict``: confidence 0.25, NMS IoU 0.7, 300 detections; SAM: mask logit threshold 0).
"""

from __future__ import annotations

from dataclasses import dataclass

from mtmc3d.core.params import param, validate


@dataclass(frozen=True, kw_only=True)
class PerceptionConfig:
    """Perception backends and their parameters (see docs/perception.md for the model files)."""

    # ---- backend choices -----------------------------------------------------------------------------------
    detector: str = param("files", "where detections come from: 'files' (<cam>.txt MOT-det files) or "
                          "'yolo' (an Ultralytics YOLO ONNX export, detector_model)", choices=("files", "yolo"))
    embedder: str = param("auto", "appearance source: 'files' (<cam>.emb.npy), 'classic' (HSV colour "
                          "histograms of the video crop), 'onnx' (a ReID ONNX model, reid_model), 'none', or "
                          "'auto' = files when present, else classic",
                          choices=("auto", "files", "classic", "onnx", "none"))
    pose: str = param("auto", "keypoint source: 'files' (<cam>.kpt.npy), 'onnx' (YOLO-pose export, "
                      "pose_model), 'rtmpose' (RTMPose SimCC export, pose_model, top-down on the boxes), 'none', "
                      "or 'auto' = files when present, else none",
                      choices=("auto", "files", "onnx", "rtmpose", "none"))
    detector_model: str = param("", "path of the YOLO detect ONNX export (detector = 'yolo')")
    reid_model: str = param("", "path of the ReID ONNX model (embedder = 'onnx')")
    pose_model: str = param("", "path of the YOLO-pose ONNX export (pose = 'onnx') or RTMPose export "
                            "(pose = 'rtmpose')")
    sam_encoder: str = param("", "path of the SAM / SAM 2 image-encoder ONNX export (lift.segmenter = 'sam')")
    sam_decoder: str = param("", "path of the SAM / SAM 2 prompt-decoder ONNX export (lift.segmenter = 'sam')")
    num_threads: int = param(0, "onnxruntime intra-op threads per session (0 = onnxruntime's default)",
                             lo=0, hi=256, advanced=True)

    # ---- YOLO detector -------------------------------------------------------------------------------------
    det_conf: float = param(0.25, "YOLO: minimum class score kept; raising it drops weak true objects along "
                            "with false positives", lo=0.0, hi=1.0)
    det_nms_iou: float = param(0.7, "YOLO: class-wise NMS IoU above which the weaker box is suppressed; "
                               "lowering it removes duplicates but merges people standing close", lo=0.0, hi=1.0,
                               advanced=True)
    det_max: int = param(300, "YOLO: maximum detections kept per image after NMS (highest scores)", lo=1, advanced=True)
    det_input_size: int = param(640, "YOLO: letterbox size (pixels, square) used only when the model's input "
                                "height/width are dynamic; fixed-size exports use their own size", lo=32, advanced=True)
    det_stride: int = param(32, "YOLO: the letterbox size is rounded up to a multiple of this stride when the "
                            "input size is dynamic", lo=1, advanced=True)
    det_pad_value: int = param(114, "YOLO: grey level of the letterbox padding (Ultralytics uses 114)", lo=0, hi=255,
                               advanced=True)
    det_class_map: tuple = param((), "YOLO: model class -> AIC25 class, entries 'MODEL=AIC' where MODEL is the "
                                 "model's class index or name (e.g. '0=Person', 'forklift=Forklift'); empty = map "
                                 "by name (model names equal to an AIC25 class name, and 'person' -> Person); "
                                 "unmapped model classes are dropped")

    # ---- ReID model card -----------------------------------------------------------------------------------
    reid_height: int = param(256, "ReID: crop height in pixels fed to the model (when its input is dynamic "
                             "or to check a fixed input)", lo=1, advanced=True)
    reid_width: int = param(128, "ReID: crop width in pixels fed to the model", lo=1, advanced=True)
    reid_mean: tuple = param((0.485, 0.456, 0.406), "ReID: per-channel mean subtracted after scaling pixels to "
                             "[0, 1], in the model's channel order", advanced=True)
    reid_std: tuple = param((0.229, 0.224, 0.225), "ReID: per-channel standard deviation divided after the mean",
                            advanced=True)
    reid_rgb: bool = param(True, "ReID: feed RGB (True) or BGR (False) crops", advanced=True)
    reid_batch: int = param(32, "ReID: crops per inference call when the model has a dynamic batch axis "
                            "(more uses more memory per call)", lo=1, advanced=True)

    # ---- YOLO pose -----------------------------------------------------------------------------------------
    pose_conf: float = param(0.25, "pose: minimum person score of a YOLO-pose detection", lo=0.0, hi=1.0)
    pose_nms_iou: float = param(0.7, "pose: NMS IoU among YOLO-pose person detections", lo=0.0, hi=1.0, advanced=True)
    pose_match_iou: float = param(0.5, "pose: minimum IoU between a given box and a pose detection for the box "
                                  "to take its keypoints; lower assigns keypoints of a neighbour more often",
                                  lo=0.0, hi=1.0, advanced=True)

    # ---- SAM ------------------------------------------------------------------------------------------------
    sam_variant: str = param("sam2", "SAM export family: 'sam' (longest-side resize + pad, SAM 1 / MobileSAM) "
                             "or 'sam2' (square resize, SAM 2 / 2.1)", choices=("sam", "sam2"), advanced=True)
    sam_mask_threshold: float = param(0.0, "SAM: mask logit threshold (SAM's own is 0); raising it gives "
                                      "tighter masks", advanced=True)
    sam_clip_to_box: bool = param(True, "SAM: clear mask pixels outside the prompt box (the box is the "
                                  "detector's extent of the object)", advanced=True)

    # ---- classic appearance --------------------------------------------------------------------------------
    classic_stripes: int = param(6, "classic: horizontal body stripes (one histogram each); more stripes keep "
                                 "more vertical layout but are noisier per stripe", lo=1, hi=64, advanced=True)
    classic_hue_bins: int = param(16, "classic: hue bins of the joint hue x saturation histogram", lo=1, hi=180,
                                  advanced=True)
    classic_sat_bins: int = param(4, "classic: saturation bins of the joint histogram", lo=1, hi=256, advanced=True)
    classic_val_bins: int = param(8, "classic: bins of the separate value (brightness) histogram that describes "
                                  "unsaturated (grey/black/white) clothing", lo=1, hi=256, advanced=True)
    classic_crop_height: int = param(64, "classic: crops are resized to this height before the histograms "
                                     "(pixels; cost grows with height x width)", lo=4, advanced=True)
    classic_crop_width: int = param(32, "classic: crops are resized to this width", lo=4, advanced=True)
    classic_centre_sigma: float = param(0.3, "classic: without a mask, pixels are weighted by a Gaussian across "
                                        "the box width with this sigma (fraction of the width) to damp the "
                                        "background at the box sides; 0 = uniform", lo=0.0, advanced=True)
    classic_min_weight: float = param(1.0, "classic: a stripe whose (mask-)weighted pixel count is below this "
                                      "contributes nothing (its histogram is left at zero)", lo=0.0, advanced=True)

    def __post_init__(self) -> None:
        validate(self, "perception")
