"""Fixed-box baseline (paper Table 2, rows 1-2): a class-mean box standing on the track's ground point.

Also the fallback of the late aggregation for an object whose point cloud is unusable in a frame.
Cost: O(T) vectorised.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import Boxes3D
from mtmc3d.lift.priors import ClassPriors


def baseline_boxes(track_id: npt.ArrayLike, class_id: npt.ArrayLike, ground_xy: npt.ArrayLike,
                   score: npt.ArrayLike, priors: ClassPriors, yaw: npt.ArrayLike | float = 0.0) -> Boxes3D:
    """Boxes of class-mean size ``(w, l, h)`` centred at ``(x, y, h / 2)``.

    Args:
        track_id: (T,) global ids; class_id: (T,) class ids; score: (T,) scores.
        ground_xy: (T, 2) world floor points in metres.
        priors: class mean sizes.
        yaw: scalar or (T,) radians.
    """
    cls = np.asarray(class_id, dtype=np.int64).reshape(-1)
    xy = np.asarray(ground_xy, dtype=np.float64).reshape(-1, 2)
    size = priors.size[np.clip(cls, 0, priors.size.shape[0] - 1)]
    centre = np.concatenate([xy, size[:, 2:3] * 0.5], axis=1)
    yaw_arr = np.broadcast_to(np.asarray(yaw, dtype=np.float64), cls.shape).copy()
    return Boxes3D(centre=centre, size=size.copy(), yaw=yaw_arr, class_id=cls,
                   score=np.asarray(score, dtype=np.float64).reshape(-1),
                   track_id=np.asarray(track_id, dtype=np.int64).reshape(-1))
