"""How deep inside its box the surface a depth camera sees lies, per class, learned online from the scene.

The surface centre (:func:`mtmc3d.lift.boxfit.surface_centres`) takes a view's nearest points for the face of
the object's box that looks at the camera and puts the centre half a side beyond them. That holds for objects
that fill their box (vehicles, carts); a person's or a humanoid robot's body does not, so its visible surface
lies some centimetres inside the box and the centre lands that much too far from the camera. The ground truth
does not say how an object fills its box, and a training scene may come without depth, so it is measured on
the scene being tracked, from the objects that two cameras see at once: each view's depth position
(:func:`mtmc3d.lift.boxfit.view_positions`) lies ``b`` beyond the object's centre ``c`` along the view's ray
``u``, ``p = c + b u``, so a pair of views gives ``b = (p_i - p_j) . (u_i - u_j) / |u_i - u_j|^2`` without
knowing ``c`` (:meth:`mtmc3d.lift.lifter.Lifter._learn_surface`). The per-class median of those, once a class
has ``min_samples`` of them and clipped at 0, is how far the box faces lie beyond the points in the box fit.

A class that has not yet counted ``min_samples`` estimates of its own takes, where given a ``group`` of
classes whose bodies are alike (the legged ones: a person and the two humanoid robots), the median of the
group's estimates pooled, once those are enough: the rarer legged classes are seen by two cameras at once too
seldom to learn their own within a scene, and a humanoid's body fills its box about as little as a person's.

A negative median is not a surface outside the box but the depth positions' own approximation (they add half
the mean side to the nearest point, and a box's nearest point along a ray is often its corner, nearer than a
face), so it is not used. Online and deterministic: a fixed histogram per class (1 cm bins over
+-``max_depth``), updated in frame order. Cost O(pairs) per frame; memory O(classes x bins).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import FloatArray


class SurfaceDepth:
    """Per class, the running median of pairwise estimates (m; positive = the depth position lies beyond the
    object's centre, away from the camera).

    Args:
        num_classes: number of classes.
        min_samples: differences a class needs before its median is used (before: its group's pooled median
            where the group has that many, else 0).
        group: optional (num_classes,) bool, the classes pooled for those of them with too few of their own.
        max_depth: estimates beyond +- this are not counted (two objects in one track, an occluder's depth).
        bin_width: histogram resolution (m).
    """

    def __init__(self, num_classes: int, *, min_samples: int = 200, max_depth: float = 0.5,
                 bin_width: float = 0.01, group: npt.ArrayLike | None = None) -> None:
        self.min_samples = int(min_samples)
        self.group = np.zeros(num_classes, dtype=bool) if group is None else np.asarray(group, dtype=bool)
        self.max_depth = float(max_depth)
        self.bin_width = float(bin_width)
        self._bins = int(round(2 * self.max_depth / self.bin_width))
        self.hist = np.zeros((num_classes, self._bins), dtype=np.int64)
        self._depth = np.zeros(num_classes)

    def add(self, cls: npt.NDArray[np.int64], diff: FloatArray) -> None:
        """Count the estimates ``diff`` (n,) of classes ``cls`` (n,); non-finite ones are skipped."""
        ok = np.isfinite(diff) & (np.abs(diff) < self.max_depth)
        if not ok.any():
            return
        b = np.clip(((diff[ok] + self.max_depth) / self.bin_width).astype(np.int64), 0, self._bins - 1)
        np.add.at(self.hist, (cls[ok], b), 1)
        self._update(np.unique(cls[ok]))

    def _median(self, h: npt.NDArray[np.int64]) -> float | None:
        """The median of histogram ``h``, None below ``min_samples`` counts."""
        n = int(h.sum())
        if n < self.min_samples:
            return None
        k = int(np.searchsorted(np.cumsum(h), 0.5 * n))
        return -self.max_depth + (k + 0.5) * self.bin_width

    def _update(self, classes: npt.NDArray[np.int64]) -> None:
        for c in classes.tolist():
            m = self._median(self.hist[c])
            if m is not None:
                self._depth[c] = m
        few = self.group & (self.hist.sum(axis=1) < self.min_samples)
        if few.any() and self.group[classes].any():
            m = self._median(self.hist[self.group].sum(axis=0))
            if m is not None:
                self._depth[few] = m

    def depth(self) -> FloatArray:
        """(C,) the surface depth of each class (m): the median (its group's pooled one while it has too few
        estimates of its own), 0 where not yet measured or negative."""
        return np.maximum(self._depth, 0.0)

    def counts(self) -> npt.NDArray[np.int64]:
        """(C,) estimates counted per class."""
        return self.hist.sum(axis=1)
