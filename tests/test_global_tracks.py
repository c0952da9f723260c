"""GlobalTracks, the one struct of arrays across the multi-camera -> lift seam (MTMCFrame is one)."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.types import GlobalTracks
from mtmc3d.mtmc.tracker import MTMCFrame

MEMBERS = [[("Camera", 0), ("Camera_01", 2)], [], [("Camera_01", 0)]]


def three() -> GlobalTracks:
    return GlobalTracks.from_members([7, 8, 9], [0, 1, 0], [[0, 0], [1, 1], [2, 2]], [0.5, 0.6, 0.7], MEMBERS)


@pytest.mark.parametrize("index", [[], [0], [2, 0], [1], [0, 1, 2]])
def test_select_keeps_each_tracks_views_in_order(index):
    g = three()
    s = g.select(np.array(index, dtype=np.int64))
    assert s.track_id.tolist() == [7 + i for i in index] and s.camera_ids == g.camera_ids
    assert [s.members(k) for k in range(len(s))] == [MEMBERS[i] for i in index]
    assert s.views().tolist() == [len(MEMBERS[i]) for i in index]


def test_empty_and_validation():
    e = GlobalTracks.from_members([], [], np.zeros((0, 2)), [], [])
    assert len(e) == 0 and e.views().shape == (0,) and e.member_track.dtype == np.int64
    assert len(MTMCFrame.empty(3, ["Camera"])) == 0
    with pytest.raises(ValueError, match="member_track"):
        GlobalTracks(camera_ids=("Camera",), track_id=[1], class_id=[0], xy=[[0, 0]], score=[1.0],
                     member_track=[1], member_camera=[0], member_row=[0])
    with pytest.raises(ValueError, match="member_camera"):
        GlobalTracks(camera_ids=("Camera",), track_id=[1], class_id=[0], xy=[[0, 0]], score=[1.0],
                     member_track=[0], member_camera=[1], member_row=[0])
    with pytest.raises(ValueError, match="xy"):
        GlobalTracks(camera_ids=("Camera",), track_id=[1], class_id=[0], xy=[[0, 0], [1, 1]], score=[1.0],
                     member_track=[], member_camera=[], member_row=[])
