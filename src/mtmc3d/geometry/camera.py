"""Pinhole camera with AIC25 calibration: projection, back-projection and ground-plane points.

Conventions (AIC25 calibration.json): ``K`` is the 3x3 intrinsic matrix, ``[R|t]`` maps WORLD -> CAMERA
(``X_c = R X_w + t``), the camera looks along its +Z axis, image x to the right and y down. The file's
``homography`` maps ground-plane points ``(x, y, 1)`` (world, z = 0) to homogeneous image points; for a
consistent calibration it equals ``K [r1 r2 t]`` up to scale.

Back-projection follows the paper's equations: ``X_c = (u - c_u) z / f_u``, ``Y_c = (v - c_v) z / f_v``,
``Z_c = z`` with z the depth along the optical axis, then ``X_w = R^T (X_c - t)``. All methods are vectorised
over points; cost is O(N) with a handful of numpy operations.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import FloatArray

_ROTATION_TOL = 1e-4
# Largest camera distance from the world origin accepted, in metres: a warehouse is hundreds of metres
# across, so anything beyond this is a unit or typing error (1e300 m overflows every projection).
MAX_CAMERA_DISTANCE_M = 1e6
# Largest condition number of the file's ground -> image homography: beyond it the inverse (image ->
# floor) is numerically meaningless (an all-zero or rank-deficient matrix has an infinite one).
MAX_HOMOGRAPHY_COND = 1e12


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated static camera.

    Attributes:
        id: camera id as in the scene (``Camera``, ``Camera_01``, ...).
        K: (3, 3) intrinsic matrix.
        R: (3, 3) rotation WORLD -> CAMERA.
        t: (3,) translation WORLD -> CAMERA in metres.
        width, height: image size in pixels.
        fps: frame rate.
        homography: optional (3, 3) ground (x, y, 1) -> image homography as given by the calibration file;
            when ``None`` it is derived from ``K [r1 r2 t]``.
    """

    id: str
    K: FloatArray
    R: FloatArray
    t: FloatArray
    width: int
    height: int
    fps: float = 30.0
    homography: FloatArray | None = field(default=None)

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        R = np.asarray(self.R, dtype=np.float64)
        t = np.asarray(self.t, dtype=np.float64).reshape(-1)
        for name, arr, shape in (("K", K, (3, 3)), ("R", R, (3, 3)), ("t", t, (3,))):
            if arr.shape != shape:
                raise SceneFormatError(f"camera {self.id}: field {name}: expected shape {shape}, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise SceneFormatError(f"camera {self.id}: field {name}: non-finite values")
        err = float(np.abs(R @ R.T - np.eye(3)).max())
        det = float(np.linalg.det(R))
        if err > _ROTATION_TOL or det < 0:
            raise SceneFormatError(
                f"camera {self.id}: field extrinsicMatrix: R is not a rotation "
                f"(|R R^T - I|max = {err:.3g}, det = {det:.4f}; expected orthonormal with det +1)")
        if K[2, 2] == 0 or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise SceneFormatError(f"camera {self.id}: field intrinsicMatrix: focal lengths must be positive")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise SceneFormatError(f"camera {self.id}: frame size must be positive, got {self.width}x{self.height}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise SceneFormatError(f"camera {self.id}: field attributes.fps: expected a positive frame rate, "
                                   f"got {self.fps}")
        dist = float(np.abs(t).max())  # |centre| = |R^T t| = |t| >= max |t_i|; max does not overflow
        if dist > MAX_CAMERA_DISTANCE_M:
            raise SceneFormatError(f"camera {self.id}: field extrinsicMatrix: the camera is {dist:.3g} m from the "
                                   f"world origin (more than {MAX_CAMERA_DISTANCE_M:g} m: wrong units?)")
        object.__setattr__(self, "K", K / K[2, 2])
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        if self.homography is not None:
            H = np.asarray(self.homography, dtype=np.float64)
            if H.shape != (3, 3) or not np.all(np.isfinite(H)):
                raise SceneFormatError(f"camera {self.id}: field homography: expected a finite 3x3 matrix")
            cond = float(np.linalg.cond(H)) if np.any(H) else np.inf
            if not cond < MAX_HOMOGRAPHY_COND:
                raise SceneFormatError(f"camera {self.id}: field homography: the matrix is singular (condition "
                                       f"number {cond:.3g}); it must map the floor to the image invertibly")
            object.__setattr__(self, "homography", H)

    # ---------------------------------------------------------------------------------------------- matrices
    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @cached_property
    def extrinsic(self) -> FloatArray:
        """(3, 4) ``[R|t]`` WORLD -> CAMERA."""
        return np.hstack([self.R, self.t[:, None]])

    @cached_property
    def P(self) -> FloatArray:
        """(3, 4) camera matrix ``K [R|t]``."""
        return self.K @ self.extrinsic

    @cached_property
    def centre(self) -> FloatArray:
        """(3,) camera centre in world coordinates, ``-R^T t``."""
        return -self.R.T @ self.t

    @cached_property
    def ground_to_image(self) -> FloatArray:
        """(3, 3) homography ground (x, y, 1) -> image, from the file when given, else ``K [r1 r2 t]``."""
        if self.homography is not None:
            return self.homography
        return self.calibrated_homography

    @cached_property
    def calibrated_homography(self) -> FloatArray:
        """(3, 3) ``K [r1 r2 t]`` normalised so that its last entry is 1 (when non-zero)."""
        H = self.K @ np.column_stack([self.R[:, 0], self.R[:, 1], self.t])
        return H / H[2, 2] if abs(H[2, 2]) > 1e-12 else H

    @cached_property
    def image_to_ground(self) -> FloatArray:
        """(3, 3) inverse of :attr:`ground_to_image`."""
        return np.linalg.inv(self.ground_to_image)

    # ---------------------------------------------------------------------------------------------- mapping
    def to_camera(self, points_world: npt.ArrayLike) -> FloatArray:
        """(N, 3) world points -> (N, 3) camera-frame points (metres)."""
        X = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        return X @ self.R.T + self.t

    def project(self, points_world: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Project (N, 3) world points. Returns ``(uv (N, 2) pixels, depth (N,) metres along the optical axis)``.

        Points behind the camera get depth <= 0 and meaningless uv; callers must mask them.
        """
        Xc = self.to_camera(points_world)
        z = Xc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * Xc[:, 0] / z + self.cx
            v = self.fy * Xc[:, 1] / z + self.cy
        return np.stack([u, v], axis=1), z

    def backproject(self, uv: npt.ArrayLike, depth: npt.ArrayLike) -> FloatArray:
        """Back-project (N, 2) pixels with (N,) z-depths in metres to (N, 3) world points (paper eqs. 1-3)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        z = np.asarray(depth, dtype=np.float64).reshape(-1)
        Xc = np.empty((uv.shape[0], 3))
        Xc[:, 0] = (uv[:, 0] - self.cx) * z / self.fx
        Xc[:, 1] = (uv[:, 1] - self.cy) * z / self.fy
        Xc[:, 2] = z
        return (Xc - self.t) @ self.R  # R^T (Xc - t), row-wise

    def rays(self, uv: npt.ArrayLike) -> FloatArray:
        """(N, 2) pixels -> (N, 3) camera-frame directions with unit z component (multiply by depth)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return np.stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy,
                         np.ones(uv.shape[0])], axis=1)

    def ground_point(self, uv: npt.ArrayLike, z: float = 0.0) -> FloatArray:
        """(N, 2) pixels -> (N, 2) world xy where the pixel's ray meets the plane ``Z = z``.

        Rays parallel to or pointing away from the plane give NaN.
        """
        return self.ray_plane(self.rays(uv) @ self.R, z)  # R^T d

    def ray_plane(self, d_world: FloatArray, z: float | FloatArray = 0.0) -> FloatArray:
        """(N, 3) world ray directions from the camera centre -> (N, 2) world xy where they meet the plane
        ``Z = z`` (a height, or (N,) one per ray); NaN for rays parallel to or pointing away from it."""
        c = self.centre
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z - c[2]) / d_world[:, 2]
        s = np.where(s > 0, s, np.nan)
        return c[:2] + s[:, None] * d_world[:, :2]

    def ground_point_homography(self, uv: npt.ArrayLike) -> FloatArray:
        """(N, 2) pixels -> (N, 2) world floor xy through the inverse of :attr:`ground_to_image`."""
        return apply_homography(self.image_to_ground, uv)

    def project_ground(self, xy: npt.ArrayLike) -> FloatArray:
        """(N, 2) world floor points -> (N, 2) pixels through :attr:`ground_to_image`."""
        return apply_homography(self.ground_to_image, xy)

    def in_image(self, uv: npt.ArrayLike, margin: float = 0.0) -> npt.NDArray[np.bool_]:
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return ((uv[:, 0] >= -margin) & (uv[:, 0] <= self.width + margin)
                & (uv[:, 1] >= -margin) & (uv[:, 1] <= self.height + margin))

    # ---------------------------------------------------------------------------------------------- checks
    def consistency_errors(self, P_file: npt.ArrayLike | None = None,
                           floor_extent: float = 20.0) -> dict[str, float]:
        """Disagreements between the file's matrices and ``K[R|t]``.

        Returns ``{"cameraMatrix": relative max abs difference, "homography": max pixel distance}`` for the
        parts that are present. The homography is compared on a grid of floor points within ``floor_extent``
        metres of the camera's floor position that are in front of the camera and inside the image.
        """
        out: dict[str, float] = {}
        if P_file is not None:
            Pf = np.asarray(P_file, dtype=np.float64)
            scale = np.abs(self.P).max()
            # the file's matrix may be scaled arbitrarily: compare after least-squares scale
            s = float(np.sum(Pf * self.P) / max(np.sum(Pf * Pf), 1e-300))
            out["cameraMatrix"] = float(np.abs(s * Pf - self.P).max() / max(scale, 1e-300))
        if self.homography is not None:
            g = np.linspace(-floor_extent, floor_extent, 21)
            gx, gy = np.meshgrid(g + self.centre[0], g + self.centre[1])
            pts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
            uv, depth = self.project(pts)
            ok = (depth > 0.1) & self.in_image(uv)
            if np.any(ok):
                uv_h = self.project_ground(pts[ok, :2])
                out["homography"] = float(np.linalg.norm(uv_h - uv[ok], axis=1).max())
        return out

    # ---------------------------------------------------------------------------------------------- builders
    @classmethod
    def look_at(cls, id: str, position: npt.ArrayLike, target: npt.ArrayLike, *, width: int, height: int,
                hfov_deg: float = 70.0, fps: float = 30.0) -> Camera:
        """A camera at ``position`` (world, metres) looking at ``target``, image y pointing down the world."""
        c = np.asarray(position, dtype=np.float64)
        z = np.asarray(target, dtype=np.float64) - c
        z /= np.linalg.norm(z)
        up = np.array([0.0, 0.0, 1.0])
        x = np.cross(z, up)
        if np.linalg.norm(x) < 1e-9:  # looking straight down
            x = np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R = np.stack([x, y, z])  # rows: camera axes in world coordinates -> world->camera rotation
        t = -R @ c
        f = 0.5 * width / np.tan(np.deg2rad(hfov_deg) / 2)
        K = np.array([[f, 0, width / 2.0], [0, f, height / 2.0], [0, 0, 1]])
        return cls(id=id, K=K, R=R, t=t, width=width, height=height, fps=fps)


def apply_homography(H: npt.ArrayLike, pts: npt.ArrayLike) -> FloatArray:
    """Apply a 3x3 homography to (N, 2) points; points mapped to infinity give NaN."""
    H = np.asarray(H, dtype=np.float64)
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    q = p @ H[:, :2].T + H[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(np.abs(q[:, 2]) > 1e-12, q[:, 2], np.nan)
        return q[:, :2] / w[:, None]
