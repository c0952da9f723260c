"""The 3D track state stage: per global track motion, size and yaw, and coasting (:mod:`.tracks`)."""

from mtmc3d.state.config import StateConfig
from mtmc3d.state.tracks import TrackStates

__all__ = ["StateConfig", "TrackStates"]
