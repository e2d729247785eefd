"""The robot's calibration of its camera: a pinhole looking down at the
table, used to map pixels to points of a horizontal plane and back.

Frames: C is the camera's optical frame (z along the optical axis, x right,
y down in the image); W is the world.
"""

from dataclasses import dataclass
import functools

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.sensors import CameraConfig


@dataclass(frozen=True)
class CameraModel:
    width: int
    height: int
    focal_x: float
    focal_y: float
    center_x: float
    center_y: float
    X_WC: RigidTransform

    @staticmethod
    def from_config(config: CameraConfig) -> "CameraModel":
        color, _ = config.MakeCameras()
        intrinsics = color.core().intrinsics()
        X_PB = config.X_PB.GetDeterministicValue()
        X_BC = config.X_BC.GetDeterministicValue()
        return CameraModel(
            width=intrinsics.width(), height=intrinsics.height(),
            focal_x=intrinsics.focal_x(), focal_y=intrinsics.focal_y(),
            center_x=intrinsics.center_x(), center_y=intrinsics.center_y(),
            X_WC=X_PB @ X_BC)

    def pixel_to_plane(self, uv: np.ndarray, z_W: float) -> np.ndarray:
        """(n, 2) pixel coordinates (column u, row v; pixel centres at
        integer + 0.5) to (n, 2) points (x, y) of the plane z = z_W."""
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        # The rays filled in place, the pose read once (this runs for every
        # object's outline at every frame).
        rays_C = np.empty((len(uv), 3))
        np.subtract(uv[:, 0], self.center_x, out=rays_C[:, 0])
        rays_C[:, 0] /= self.focal_x
        np.subtract(uv[:, 1], self.center_y, out=rays_C[:, 1])
        rays_C[:, 1] /= self.focal_y
        rays_C[:, 2] = 1.0
        rays_W = rays_C @ self._R_WC.T
        scale = (z_W - self._p_WC[2]) / rays_W[:, 2]
        return (self._p_WC[None, :] + scale[:, None] * rays_W)[:, :2]

    @functools.cached_property
    def _R_WC(self) -> np.ndarray:
        return self.X_WC.rotation().matrix()

    @functools.cached_property
    def _p_WC(self) -> np.ndarray:
        return self.X_WC.translation()

    def plane_to_pixel(self, xy_W: np.ndarray, z_W: float) -> np.ndarray:
        """(n, 2) points of the plane z = z_W to (n, 2) pixel coordinates."""
        xy_W = np.atleast_2d(np.asarray(xy_W, dtype=float))
        p_W = np.column_stack([xy_W, np.full(len(xy_W), z_W)])
        p_C = self.X_WC.inverse().multiply(p_W.T).T
        return np.column_stack([
            self.focal_x * p_C[:, 0] / p_C[:, 2] + self.center_x,
            self.focal_y * p_C[:, 1] / p_C[:, 2] + self.center_y,
        ])

    def meters_per_pixel(self, z_W: float) -> float:
        depth = self.X_WC.translation()[2] - z_W
        return depth / self.focal_x
