"""The online 2D multi-camera tracker: spatial association, then temporal association, one frame at a time.

    tracker = MultiCameraTracker(MTMCConfig(), scene.cameras)
    for frame in frames:
        out = tracker.update(frame, {cam: sct[cam].update(dets[cam]) for cam in cams})
        out.global_ids["Camera_01"]   # (N,) global id of each input row, -1 = not output
        out.track_id, out.class_id, out.xy, out.score, out.member_track   # a GlobalTracks: what the lift reads

Frames must be given in increasing order; "consecutive matches" count consecutive ``update`` calls, while
radii, re-activation evidence and expiry use frame numbers and the cameras' fps, so a pipeline that
processes every n-th frame keeps the same time scales. Only confirmed tracks matched in this frame (and
lost tracks re-activated in it) are output; tentative tracks and lost tracks still collecting evidence are
not.

Cost per frame: gathering O(N) + spatial (:mod:`mtmc3d.mtmc.spatial`) + temporal
(:mod:`mtmc3d.mtmc.temporal`); speed: docs/benchmarks/mtmc.md.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from mtmc3d.core.errors import SceneFormatError, where
from mtmc3d.core.types import Detections, FloatArray, GlobalTracks, IntArray
from mtmc3d.geometry.camera import Camera
from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.hungarian import HungarianAssociator
from mtmc3d.mtmc.observations import Observations, gather
from mtmc3d.mtmc.spatial import Clusters, cluster
from mtmc3d.mtmc.temporal import ConsistencyAssociator, StagedAssociator
from mtmc3d.mtmc.tracks import Track


@dataclass(frozen=True, eq=False)
class MTMCFrame(GlobalTracks):
    """The multi-camera tracker's output for one frame: its output tracks with their member views
    (:class:`~mtmc3d.core.types.GlobalTracks`, what the lift stage reads) and, per camera, the global id and the
    foot point of every tracked row.

    Attributes (beyond :class:`~mtmc3d.core.types.GlobalTracks`', whose ``camera_ids`` are the tracker's
    cameras, ``xy`` the centroid of this frame's members and ``score`` their mean detection score; the
    member views are ordered by track, camera index and row):
        frame: the frame index.
        global_ids: per camera of the input, (N_cam,) global id of each row of ``tracked[cam]``; -1 = the
            row is not part of an output track in this frame.
        foot_xy: per camera of the input, (N_cam, 2) ground foot point of each row (world metres, NaN where
            the foot point is above the horizon).
        absorbed: (A,) global ids of confirmed or lost tracks not matched in this frame one of whose views of
            their last match (a (camera, local id) key) is now a member of an output track: their object is
            observed under that track's id (the track stage does not coast them).
    """

    frame: int
    global_ids: dict[str, IntArray]
    foot_xy: dict[str, FloatArray]
    absorbed: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @classmethod
    def empty(cls, frame: int, camera_ids: Sequence[str]) -> MTMCFrame:  # type: ignore[override]
        z = np.zeros(0, dtype=np.int64)
        return cls(camera_ids=tuple(camera_ids), track_id=z, class_id=z, xy=np.zeros((0, 2)), score=np.zeros(0),
                   member_track=z, member_camera=z, member_row=z, frame=int(frame), global_ids={}, foot_xy={})


def make_associator(config: MTMCConfig, fps: float, top_speed: FloatArray | None = None) -> StagedAssociator:
    """The temporal association selected by ``config.temporal`` (``top_speed``: see :class:`TrackBook`)."""
    if config.temporal == "hungarian":
        return HungarianAssociator(config, fps, top_speed)
    return ConsistencyAssociator(config, fps, top_speed)


class MultiCameraTracker:
    """Online multi-camera tracker (paper section "Enhanced 2D Multi-Camera Tracking").

    Args:
        config: stage settings (defaults when None).
        cameras: calibrated cameras, as ``{id: Camera}`` or a sequence of cameras.
        appearance: where the observations' embeddings come from (the pipeline's embedder: ``"classic"`` for
            the colour-histogram descriptor, anything else for a ReID model or files): with
            ``same_place_appearance = "classic"`` the same-place clustering applies to the classic one only;
            ``lost_same_place`` applies to the classic one only.
        top_speed: (C,) the classes' top speeds learned from a training scene (priors ``max_speed``, m/s; NaN
            = unknown), which bound how fast a lost track's re-match radius grows (``lost_radius_top_speed``).
    """

    def __init__(self, config: MTMCConfig | None, cameras: Mapping[str, Camera] | Sequence[Camera], *,
                 appearance: str = "reid", top_speed: FloatArray | None = None) -> None:
        config = MTMCConfig() if config is None else config
        if config.same_place_appearance == "classic" and appearance != "classic":
            config = replace(config, same_place_distance=0.0)  # ReID embeddings decide (mtmc.same_place_*)
        if appearance != "classic":
            config = replace(config, lost_same_place=0.0)  # a lost track's re-match: ReID decides
        self.config = config
        cams = dict(cameras) if isinstance(cameras, Mapping) else {c.id: c for c in cameras}
        if not cams:
            raise SceneFormatError("MultiCameraTracker: no cameras")
        self.cameras: dict[str, Camera] = cams
        self.camera_ids: tuple[str, ...] = tuple(cams)
        fps = float(np.median([c.fps for c in cams.values()]))
        self.associator = make_associator(self.config, fps if fps > 0 else 30.0, top_speed)
        self._last_frame: int | None = None
        self.last_observations: Observations = Observations.empty()
        self.last_clusters: Clusters | None = None

    def update(self, frame: int, tracked: Mapping[str, Detections],
               positions: Mapping[str, FloatArray] | None = None) -> MTMCFrame:
        """Associate one frame of single-camera tracks.

        Args:
            frame: frame index, strictly increasing over calls.
            tracked: per camera the single-camera tracker's output rows (``track_id`` = local id, optional
                ``embedding`` (N, D) and ``keypoints`` (N, K, 3)); missing cameras have no rows.
            positions: optional per camera (N_cam, 2) world xy of the rows from depth
                (``mtmc.position = "depth"``); NaN rows keep their foot point.

        Returns:
            The frame's :class:`MTMCFrame`.
        """
        frame = int(frame)
        if self._last_frame is not None and frame <= self._last_frame:
            raise SceneFormatError(f"{where(frame=frame)}: frames must increase (previous frame "
                                   f"{self._last_frame})")
        self._last_frame = frame
        obs, foot = gather(frame, self.camera_ids, self.cameras, tracked, self.config, positions)
        clusters = cluster(obs, self.config)
        out_tracks = self.associator.step(frame, obs, clusters)
        self.last_observations, self.last_clusters = obs, clusters
        return self._frame_output(frame, obs, foot, tracked, out_tracks)

    def _frame_output(self, frame: int, obs: Observations, foot: dict[str, FloatArray],
                      tracked: Mapping[str, Detections], out_tracks: list[Track]) -> MTMCFrame:
        out_tracks = sorted(out_tracks, key=lambda t: t.gid)
        gids = {cam: np.full(len(d), -1, dtype=np.int64) for cam, d in tracked.items()}
        m_track, m_obs = [], []
        for i, t in enumerate(out_tracks):
            m_track.append(np.full(t.members.shape[0], i, dtype=np.int64))
            m_obs.append(t.members)
        mt = np.concatenate(m_track) if m_track else np.zeros(0, dtype=np.int64)
        mo = np.concatenate(m_obs) if m_obs else np.zeros(0, dtype=np.int64)
        order = np.lexsort((obs.row[mo], obs.camera[mo], mt)) if mo.size else mo
        mt, mo = mt[order], mo[order]
        gid_arr = np.array([t.gid for t in out_tracks], dtype=np.int64)
        for ci, cam in enumerate(self.camera_ids):
            if cam not in gids:
                continue
            sel = obs.camera[mo] == ci
            gids[cam][obs.row[mo[sel]]] = gid_arr[mt[sel]]
        return MTMCFrame(
            frame=frame, camera_ids=self.camera_ids, global_ids=gids, foot_xy=foot,
            track_id=gid_arr,
            class_id=np.array([t.class_id for t in out_tracks], dtype=np.int64),
            xy=np.stack([t.xy for t in out_tracks]) if out_tracks else np.zeros((0, 2)),
            score=np.array([t.score for t in out_tracks], dtype=np.float64),
            member_track=mt, member_camera=obs.camera[mo], member_row=obs.row[mo],
            absorbed=self.associator.book.absorbed(out_tracks))
