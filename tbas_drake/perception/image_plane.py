"""The camera's pixels on the working plane: where each pixel's centre lies
in W, the W-to-C transform that bounds a shape's pixels, a pixel's area,
and outlines in pixels carried to W.

Frames: W is the world, C the camera's optical frame; image coordinates are
(u, v) = (column, row) with pixel centres at index + 0.5 (the CameraModel's
convention).
"""

from dataclasses import dataclass
import math

import numpy as np

from tbas_drake.core.camera_model import CameraModel

# Pixel centres sit at index + 0.5 (the CameraModel's convention).
PIXEL_CENTRE_OFFSET = 0.5
# The pixels that may hold a shape's pixel centres: its bounding box in the
# image grown by this many pixels (the box only bounds a test, so the
# projection need not be the camera model's to the last bit).
_BOX_MARGIN_PX = 1


@dataclass(frozen=True)
class ImagePlane:
    """The camera's pixel grid seen on the plane z = `plane_z_W`."""

    camera: CameraModel
    plane_z_W: float
    pixel_W: np.ndarray  # (h, w, 2) pixel centres in W
    pixel_x: np.ndarray  # (h, w) the same, x alone, contiguous
    pixel_y: np.ndarray  # (h, w) y alone
    R_CW: np.ndarray  # (3, 3)
    p_CW: np.ndarray  # (3,)
    pixel_area_m2: float  # one pixel's area on the plane

    @staticmethod
    def build(camera: CameraModel, plane_z_W: float) -> "ImagePlane":
        u, v = np.meshgrid(
            np.arange(camera.width) + PIXEL_CENTRE_OFFSET,
            np.arange(camera.height) + PIXEL_CENTRE_OFFSET,
        )
        pixel_W = camera.pixel_to_plane(
            np.column_stack([u.ravel(), v.ravel()]), plane_z_W
        ).reshape(camera.height, camera.width, 2)
        X_CW = camera.X_WC.inverse()
        return ImagePlane(
            camera=camera,
            plane_z_W=plane_z_W,
            pixel_W=pixel_W,
            pixel_x=np.ascontiguousarray(pixel_W[..., 0]),
            pixel_y=np.ascontiguousarray(pixel_W[..., 1]),
            R_CW=X_CW.rotation().matrix(),
            p_CW=X_CW.translation(),
            pixel_area_m2=camera.meters_per_pixel(plane_z_W) ** 2,
        )

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) of the image."""
        return self.pixel_W.shape[:2]

    def project(self, points_W: np.ndarray):
        """Image coordinates (u, v) of plane points (n, 2), all at once, for
        pixel boxes only (not the camera model's arithmetic)."""
        p_C = points_W @ self.R_CW[:, :2].T + (
            self.plane_z_W * self.R_CW[:, 2] + self.p_CW
        )
        camera = self.camera
        u = camera.focal_x * p_C[:, 0] / p_C[:, 2] + camera.center_x
        v = camera.focal_y * p_C[:, 1] / p_C[:, 2] + camera.center_y
        return u, v

    def to_W(self, uv: np.ndarray) -> np.ndarray:
        """Image coordinates (n, 2) to points of the plane in W."""
        return self.camera.pixel_to_plane(uv, self.plane_z_W)

    def to_pixels(self, points_W: np.ndarray) -> np.ndarray:
        """Points of the plane (n, 2) to image coordinates (n, 2)."""
        return self.camera.plane_to_pixel(points_W, self.plane_z_W)


def pixel_box(u: np.ndarray, v: np.ndarray, shape: tuple[int, int]):
    """The (r0, r1, c0, c1) box of the pixels whose centres may lie in a
    shape whose image points are `u`, `v`: the pixels from floor(min) to
    ceil(max) in each direction, grown by _BOX_MARGIN_PX, clipped to the
    image of (height, width) `shape`; it is empty (r1 <= r0 or c1 <= c0)
    when the shape lies outside."""
    height, width = shape
    # (The reductions .min() and .max() wrap, called directly.)
    c0 = max(math.floor(np.minimum.reduce(u)) - _BOX_MARGIN_PX, 0)
    r0 = max(math.floor(np.minimum.reduce(v)) - _BOX_MARGIN_PX, 0)
    c1 = min(math.ceil(np.maximum.reduce(u)) + 1 + _BOX_MARGIN_PX, width)
    r1 = min(math.ceil(np.maximum.reduce(v)) + 1 + _BOX_MARGIN_PX, height)
    return r0, r1, c0, c1
