"""The perception protocols: what a detector, an appearance embedder, a pose estimator and a segmenter are.

Every backend (detection files, the simulator, the classic colour-histogram appearance, the ONNX models) is
a plain class with one of these methods; the pipeline depends only on the protocols. No registry: a
name -> implementation table lives only at the CLI / config boundary (:func:`mtmc3d.perception.build`).

Conventions shared by all protocols:

- Images are OpenCV frames: ``(H, W, 3)`` uint8 in **BGR** channel order, as returned by
  :class:`mtmc3d.io.video.VideoReader`. File-backed sources accept ``None`` for the image.
- Boxes are :class:`mtmc3d.core.types.Detections` of one camera and frame (``xyxy`` in image pixels); a source
  that reads rows of a file uses ``det_index`` (the provenance row) to find its rows, so outputs stay
  row-aligned with the input whatever filtering happened in between.
- Frames are AIC frame numbers (0-based).
- Keypoints use the CrowdPose-14 layout (see :data:`CROWDPOSE_NAMES`; ankles at indices 10 and 11) with
  ``(x, y, confidence)`` in image pixels; a keypoint that is not available has confidence 0.
- Embeddings are ``(N, D)`` float32 and L2-normalised (an all-zero row means "no appearance").
- Masks are ``(N, H, W)`` bool, one full-image mask per box.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import Detections

ImageBGR = npt.NDArray[np.uint8]

#: The CrowdPose-14 keypoint layout used throughout the package (index -> name).
CROWDPOSE_NAMES: tuple[str, ...] = (
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "head", "neck",
)
NUM_KEYPOINTS = len(CROWDPOSE_NAMES)
LEFT_ANKLE = CROWDPOSE_NAMES.index("left_ankle")
RIGHT_ANKLE = CROWDPOSE_NAMES.index("right_ankle")


@runtime_checkable
class Detector(Protocol):
    """Per-frame 2D detection for a set of cameras.

    ``detect(frame, images)`` takes the AIC frame number and one image per camera id (``None`` allowed for
    file-backed detectors) and returns one :class:`Detections` per camera id of ``images`` (same keys),
    ``det_index`` giving the row of the source (file row or detector output index) of each detection.
    A model-backed detector may batch the cameras into one inference call.
    """

    def detect(self, frame: int, images: Mapping[str, ImageBGR | None]) -> dict[str, Detections]: ...


@runtime_checkable
class Embedder(Protocol):
    """Appearance embeddings of the boxes of one camera frame.

    Returns ``(len(dets), D)`` float32, L2-normalised rows, row-aligned with ``dets``. ``masks`` (optional,
    ``(len(dets), H, W)`` bool) restricts each crop to the object's pixels where the backend can use it.
    """

    @property
    def dim(self) -> int: ...

    def embed(self, camera: str, frame: int, image: ImageBGR | None, dets: Detections,
              masks: npt.NDArray[np.bool_] | None = None) -> npt.NDArray[np.float32]: ...


@runtime_checkable
class PoseEstimator(Protocol):
    """Keypoints of the boxes of one camera frame: ``(len(dets), 14, 3)`` float32 in the CrowdPose-14 layout,
    ``(x, y, confidence)`` in image pixels, confidence 0 where a box has no keypoint."""

    def estimate(self, camera: str, frame: int, image: ImageBGR | None,
                 dets: Detections) -> npt.NDArray[np.float32]: ...


@runtime_checkable
class Segmenter(Protocol):
    """Box-prompted instance segmentation: one boolean full-image mask per box.

    ``segment(camera, frame, image, boxes)`` with ``boxes`` ``(N, 4)`` float64 xyxy in image pixels returns
    ``(N, H, W)`` bool. ``image`` is the camera's BGR frame (``None`` for segmenters that do not need it,
    e.g. oracle masks read from a file); the output size is the image size.
    """

    def segment(self, camera: str, frame: int, image: ImageBGR | None,
                boxes: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]: ...


def l2_normalise(x: npt.ArrayLike, eps: float = 1e-12) -> npt.NDArray[np.float32]:
    """Row-wise L2 normalisation of ``(N, D)`` values to float32; all-zero rows stay zero."""
    a = np.asarray(x, dtype=np.float32)
    norm = np.linalg.norm(a, axis=1, keepdims=True)
    return (a / np.maximum(norm, eps)).astype(np.float32, copy=False)
