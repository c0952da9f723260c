"""mtmc3d: online 3D multi-target multi-camera tracking.

Robust 2D tracking (Deep OC-SORT per camera, spatial clustering and MOT-ID-consistency temporal
association across cameras) followed by depth-based late 3D aggregation, after Le et al.,
"Online 3D Multi-Camera Perception through Robust 2D Tracking and Depth-based Late Aggregation"
(ICCV 2025 workshops, 3rd place AI City Challenge 2025 Track 1).
"""

from __future__ import annotations

__version__ = "0.1.0"
