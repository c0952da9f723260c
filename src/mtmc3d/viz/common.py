"""Helpers shared by the viewers: deterministic id colours, 3D box corners, per-frame row lookup.

Colours are a pure function of the object id (golden-ratio hue steps), so the same id has the same colour in
every picture, video and run. Frame lookup sorts a :class:`~mtmc3d.io.submission.BoxTable` once (O(N log N))
and then returns the rows of any frame with two binary searches.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import CLASS_NAMES
from mtmc3d.io.submission import BoxTable

_GOLDEN = 0.6180339887498949
#: the 12 edges of a box as corner index pairs: bottom ring, top ring, 4 verticals (corner order of
#: :func:`mtmc3d.geometry.boxes.corners_3d`: 0-3 bottom counter-clockwise, 4-7 the same corners on top).
BOX_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                      [0, 4], [1, 5], [2, 6], [3, 7]], dtype=np.int64)


def id_colours(ids: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    """(N,) object ids -> (N, 3) RGB uint8 colours; negative ids (no id) are grey.

    Hue advances by the golden ratio per id so that consecutive ids get far-apart hues; saturation and value
    alternate over three levels so that ids whose hues nearly repeat still differ.
    """
    from matplotlib.colors import hsv_to_rgb

    i = np.asarray(ids, dtype=np.int64).reshape(-1)
    h = np.mod(i * _GOLDEN + 0.11, 1.0)
    s = np.array([0.85, 0.65, 1.0])[np.mod(i, 3)]
    v = np.array([0.95, 0.85, 0.75])[np.mod(i // 3, 3)]
    rgb = (hsv_to_rgb(np.stack([h, s, v], axis=-1).reshape(-1, 3)) * 255.0 + 0.5).astype(np.uint8)
    rgb[i < 0] = 160
    return rgb


def class_name(cid: int) -> str:
    return CLASS_NAMES[cid] if 0 <= cid < len(CLASS_NAMES) else f"class{cid}"


def select_scene(table: BoxTable, scene_id: int | None, source: str = "predictions") -> BoxTable:
    """The rows of one scene. ``scene_id=None`` is allowed only when the table holds at most one scene."""
    if scene_id is not None:
        return table[table.scene_id == scene_id]
    ids = np.unique(table.scene_id)
    if ids.size > 1:
        raise SceneFormatError(f"{source}: rows of several scenes ({', '.join(map(str, ids.tolist()))}); "
                               f"choose one with --scene-id")
    return table


class FrameIndex:
    """Rows of a table by frame: sorted once, then :meth:`rows` is two binary searches."""

    def __init__(self, table: BoxTable):
        order = np.argsort(table.frame, kind="stable")
        self.table = table[order]
        self._frames = self.table.frame

    def rows(self, frame: int) -> BoxTable:
        a, b = np.searchsorted(self._frames, [frame, frame + 1])
        return self.table[int(a):int(b)]

    def window(self, first: int, last: int) -> BoxTable:
        """Rows with ``first <= frame <= last``."""
        a, b = np.searchsorted(self._frames, [first, last + 1])
        return self.table[int(a):int(b)]

    @property
    def frames(self) -> npt.NDArray[np.int64]:
        return np.unique(self._frames)


def frame_range(*tables: BoxTable | None) -> tuple[int, int] | None:
    """(first, last) frame over the non-empty tables, or None when all are empty."""
    fr = [t.frame for t in tables if t is not None and len(t)]
    if not fr:
        return None
    allf = np.concatenate(fr)
    return int(allf.min()), int(allf.max())
