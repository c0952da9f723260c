"""Multi-camera track state shared by the MOT-ID-consistency and the Hungarian temporal association.

A multi-camera track (paper: M_i) is Tentative (new, not output), Confirmed (output) or Lost (seen in no view;
kept for re-identification). Each remembers

* ``keys``: the (camera, local id) keys it was given at its last match (the set M_i^{t-1}), and for each
  the update step since which it has been with the track without interruption (``key_since``);
* ``xy``: its last ground position (cluster centroid of its members), world metres;
* ``embedding``: an exponential moving average of its cluster embeddings and a bounded ``gallery``;
* class votes (member counts per class; the track's class is the majority).

Global (output) ids are handed out when a track is first confirmed, so false clusters that never confirm do
not consume ids. All state is bounded: removed tracks are dropped, lost tracks expire after
``max_lost_frames`` and at most ``max_lost_tracks`` are kept, galleries are ring buffers. The id counters
belong to the :class:`TrackBook` instance (no global state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import NUM_CLASSES, FloatArray, IntArray
from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.observations import Observations
from mtmc3d.mtmc.spatial import summarise


class TrackState(IntEnum):
    TENTATIVE = 0
    CONFIRMED = 1
    LOST = 2


@dataclass(eq=False)
class Track:
    """One multi-camera track (mutable; owned by a :class:`TrackBook`)."""

    uid: int                      # internal id, creation order
    state: TrackState
    keys: IntArray                # (k,) (camera, local id) keys of the last match
    xy: FloatArray                # (2,) last ground position, metres
    class_votes: IntArray         # (NUM_CLASSES,) member counts per class
    embedding: npt.NDArray[np.float32] | None  # (D,) EMA, L2-normalised, or None (no embedding seen yet)
    gallery: npt.NDArray[np.float32] | None    # (G, D) ring buffer of cluster embeddings
    last_frame: int               # frame of the last match
    last_step: int = -1           # update() call of the last match ("consecutive" = consecutive calls)
    gid: int = -1                 # output id, assigned at the first confirmation
    hits: int = 1                 # consecutive matches (tentative: towards confirmation; lost: towards re-activation)
    needed_hits: int = 0          # lost tracks: consecutive matches needed to re-activate
    lost_frame: int = -1          # frame of the last confirmed match before it was lost
    matches: int = 1              # total matches (gallery sampling)
    gallery_len: int = 0
    gallery_pos: int = 0
    score: float = 0.0            # mean member score of the last match
    members: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # obs indices this frame
    key_since: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # (k,) step each key joined
    velocity: FloatArray = field(default_factory=lambda: np.zeros(2))  # (2,) floor velocity estimate, m/s
    recent: dict[int, int] = field(default_factory=dict)  # key -> last frame it was with the track (rejoin_frames)

    @property
    def class_id(self) -> int:
        """Majority class over all matched members (ties: the lower class id)."""
        return int(np.argmax(self.class_votes))

    def gallery_distance(self, emb: npt.NDArray[np.float32]) -> FloatArray:
        """(K,) smallest cosine distance from each of K embeddings (K, D) to the gallery (and the EMA)."""
        refs = [] if self.embedding is None else [self.embedding[None, :]]
        if self.gallery is not None and self.gallery_len:
            refs.append(self.gallery[: self.gallery_len])
        if not refs:
            return np.full(emb.shape[0], np.inf)
        r = np.concatenate(refs).astype(np.float64)
        return np.clip(1.0 - emb.astype(np.float64) @ r.T, 0.0, 2.0).min(axis=1)


class TrackBook:
    """The set of live tracks with their state transitions.

    Args:
        config: the stage's settings.
        fps: frame rate used to turn the per-second growth rates of the lost stage into per-frame values.
        top_speed: (C,) the classes' learned top speeds (m/s, NaN = unknown): with ``lost_radius_top_speed``
            a lost track's radius grows at most this fast.
    """

    def __init__(self, config: MTMCConfig, fps: float = 30.0, top_speed: FloatArray | None = None) -> None:
        self.config = config
        self.fps = float(fps)
        # (C,) per-second growth of the lost re-match radius: lost_radius_growth, at most the class's learned
        # top speed (lost_radius_top_speed; NaN or no priors: lost_radius_growth)
        growth = np.full(NUM_CLASSES, float(config.lost_radius_growth))
        if config.lost_radius_top_speed and top_speed is not None:
            v = np.asarray(top_speed, dtype=np.float64)
            growth = np.where(np.isfinite(v), np.minimum(growth, v), growth)
        self._lost_growth = growth
        self.tracks: list[Track] = []
        self._next_uid = 0
        self._next_gid = 1
        self.step = -1  # index of the current update() call

    # ------------------------------------------------------------------------------------------ queries
    def with_state(self, state: TrackState) -> list[Track]:
        return [t for t in self.tracks if t.state == state]

    def matched_now(self, track: Track) -> bool:
        return track.last_step == self.step

    def absorbed(self, held_by: list[Track]) -> IntArray:
        """Sorted global ids of the tracks not matched now one of whose last keys a track of ``held_by`` (the
        frame's output tracks) holds now: their object is observed under another id."""
        cand = [t for t in self.tracks if t.gid >= 0 and t.keys.size and not self.matched_now(t)]
        if not cand or not held_by:
            return np.zeros(0, dtype=np.int64)
        held = np.concatenate([t.keys for t in held_by])
        keys = np.concatenate([t.keys for t in cand])  # one membership test for all candidates' keys
        owner = np.repeat(np.arange(len(cand)), [t.keys.size for t in cand])
        hit = np.unique(owner[np.isin(keys, held)])
        return np.sort(np.array([cand[i].gid for i in hit.tolist()], dtype=np.int64))

    def predicted_xy(self, track: Track, frame: int) -> FloatArray:
        """(2,) where the track should be at ``frame``: its last position moved by its velocity (``motion``;
        the last position without it)."""
        if not self.config.motion:
            return track.xy
        return track.xy + track.velocity * ((frame - track.last_frame) / self.fps)

    def gate(self, track: Track, frame: int) -> float:
        """Largest distance (m) from :meth:`predicted_xy` at which a cluster can continue ``track`` by MOT ID
        consistency: ``consistency_max_distance``, or with ``motion`` the class's ``motion_gate`` plus its
        top speed times the frames missed."""
        c = self.config
        if not c.motion:
            return c.consistency_max_distance
        k = track.class_id
        missed = max(frame - track.last_frame - 1, 0) / self.fps
        return float(np.asarray(c.motion_gate)[k] + np.asarray(c.max_speed)[k] * missed)

    def lost_radius(self, track: Track, frame: int) -> float:
        """Admissible re-match radius (m) of a lost track, growing with the frames since its last match."""
        c = self.config
        gap = max(frame - track.last_frame, 1) - 1
        growth = float(self._lost_growth[track.class_id])
        return min(c.lost_radius_base + growth * gap / self.fps, c.lost_radius_max)

    def required_hits(self, lost_frames: int) -> int:
        """Consecutive matches a track lost for ``lost_frames`` frames needs to be re-activated."""
        c = self.config
        extra = math.floor(c.reactivate_hits_growth * max(lost_frames - 1, 0) / self.fps)
        return int(min(c.reactivate_hits_base + extra, c.reactivate_hits_max))

    # ------------------------------------------------------------------------------------------ transitions
    def spawn(self, frame: int, obs: Observations, members: IntArray) -> Track:
        """A new tentative track from the observations ``members`` (confirmed at once if confirm_hits == 1)."""
        dim = None if obs.embedding is None else obs.embedding.shape[1]
        t = Track(uid=self._next_uid, state=TrackState.TENTATIVE, keys=np.zeros(0, dtype=np.int64),
                  xy=np.zeros(2), class_votes=np.zeros(NUM_CLASSES, dtype=np.int64), embedding=None,
                  gallery=None if dim is None else np.zeros((self.config.gallery_size, dim), dtype=np.float32),
                  last_frame=frame, hits=0, matches=0)
        self._next_uid += 1
        self.tracks.append(t)
        self.observe(t, frame, obs, members)
        if t.hits >= self.config.confirm_hits:
            self.confirm(t)
        return t

    def observe(self, track: Track, frame: int, obs: Observations, members: IntArray) -> None:
        """Give ``track`` the observations ``members`` at ``frame``: keys, position, appearance, class votes."""
        self.observe_many([(track, members)], frame, obs)

    def observe_many(self, matches: list[tuple[Track, IntArray]], frame: int, obs: Observations) -> None:
        """:meth:`observe` for several (track, members) pairs with one vectorised summary of the groups."""
        if not matches:
            return
        label = np.full(len(obs), -1, dtype=np.int64)
        for k, (_, m) in enumerate(matches):
            label[m] = k
        sel = np.flatnonzero(label >= 0)
        summary = summarise(obs.select(sel), label[sel], len(matches))
        score = np.bincount(label[sel], obs.score[sel], len(matches)) / np.maximum(summary.size, 1)
        votes = np.zeros((len(matches), NUM_CLASSES), dtype=np.int64)
        np.add.at(votes, (label[sel], obs.class_id[sel]), 1)
        keys = obs.key
        a = self.config.appearance_momentum
        max_speed = np.asarray(self.config.max_speed)
        for k, (track, m) in enumerate(matches):
            m = np.asarray(m, dtype=np.int64)
            track.members = m
            new_keys = keys[m]
            since = np.full(new_keys.shape[0], self.step, dtype=np.int64)
            if track.keys.size and track.last_step == self.step - 1:
                pos = {q: i for i, q in enumerate(track.keys.tolist())}
                for i, q in enumerate(new_keys.tolist()):
                    j = pos.get(q)
                    if j is not None:
                        since[i] = track.key_since[j]
            track.keys = new_keys
            track.key_since = since
            if self.config.rejoin_frames > 0:
                rec = track.recent
                for q in new_keys.tolist():
                    rec[q] = frame
                old = frame - self.config.rejoin_frames
                for q in [q for q, f in rec.items() if f < old]:
                    del rec[q]
            z = summary.centroid[k]
            if self.config.motion and track.matches > 0 and frame > track.last_frame:
                dt = (frame - track.last_frame) / self.fps
                b = self.config.velocity_gain
                track.velocity = (1.0 - b) * track.velocity + b * (z - track.xy) / dt
                cap = float(max_speed[int(np.argmax(track.class_votes + votes[k]))])
                sp = float(np.hypot(*track.velocity))
                if sp > cap:
                    track.velocity *= cap / sp
            track.xy = z.copy()
            track.score = float(score[k])
            track.class_votes += votes[k]
            track.hits = track.hits + 1 if track.last_step == self.step - 1 or track.matches == 0 else 1
            track.last_frame = frame
            track.last_step = self.step
            track.matches += 1
            if summary.embedding is None or not summary.has_embedding[k]:
                continue
            e = summary.embedding[k]
            if track.embedding is None:
                track.embedding = e.copy()
            else:
                ema = a * track.embedding + (1.0 - a) * e
                track.embedding = (ema / max(float(np.sqrt(ema.dot(ema))), 1e-12)).astype(np.float32)  # = linalg.norm
            if track.gallery is None or track.gallery.shape[1] != e.shape[0]:
                track.gallery = np.zeros((self.config.gallery_size, e.shape[0]), dtype=np.float32)
                track.gallery_len = track.gallery_pos = 0
            if track.gallery_len == 0 or (track.matches - 1) % self.config.gallery_interval == 0:
                track.gallery[track.gallery_pos] = e
                track.gallery_pos = (track.gallery_pos + 1) % track.gallery.shape[0]
                track.gallery_len = min(track.gallery_len + 1, track.gallery.shape[0])

    def confirm(self, track: Track) -> None:
        """Tentative -> Confirmed (first time: a new output id) or Lost -> Confirmed (re-activation)."""
        track.state = TrackState.CONFIRMED
        if track.gid < 0:
            track.gid = self._next_gid
            self._next_gid += 1

    def mark_lost(self, track: Track) -> None:
        track.state = TrackState.LOST
        track.lost_frame = track.last_frame
        track.hits = 0
        track.needed_hits = 0
        track.members = np.zeros(0, dtype=np.int64)

    def remove(self, tracks: list[Track]) -> None:
        drop = {id(t) for t in tracks}
        self.tracks = [t for t in self.tracks if id(t) not in drop]

    def expire(self, frame: int) -> None:
        """Delete lost tracks older than ``max_lost_frames`` and beyond ``max_lost_tracks``."""
        c = self.config
        lost = [t for t in self.tracks if t.state == TrackState.LOST]
        old = [t for t in lost if frame - t.last_frame > c.max_lost_frames]
        keep = [t for t in lost if frame - t.last_frame <= c.max_lost_frames]
        if len(keep) > c.max_lost_tracks:
            keep.sort(key=lambda t: (t.last_frame, t.uid))
            old += keep[: len(keep) - c.max_lost_tracks]
        if old:
            self.remove(old)

    def begin_frame(self) -> None:
        """Start the next update() call: advance the step counter and clear this frame's members."""
        self.step += 1
        for t in self.tracks:
            t.members = np.zeros(0, dtype=np.int64)
