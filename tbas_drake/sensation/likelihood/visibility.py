"""Where the camera would see the target: inside the image and not behind
a screen the robot sees (the screen's region, known to the robot because
it sees the screen, stays possible when the target is not seen)."""

from dataclasses import dataclass

import numpy as np
import shapely

from tbas_drake.core.camera_model import CameraModel
from tbas_drake.sensation.likelihood.grid import GridSpec

BLINDER_HEIGHT_M = 0.25  # the default screen height (BlinderConfig)
# The height the camera sees the target's top at, by default (m).
TARGET_TOP_Z_M = 0.04


@dataclass(frozen=True)
class Occluder:
    """An opaque screen the robot sees in its camera image: a horizontal
    rectangle at `height_m` above the table."""

    x_range: tuple[float, float] = (-0.35, 0.35)
    y_range: tuple[float, float] = (0.55, 0.95)
    height_m: float = BLINDER_HEIGHT_M

    def corners_W(self) -> np.ndarray:
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def occluders_from_blinder(blinder_config, height_m: float = BLINDER_HEIGHT_M):
    """The scenario's blinder as the robot sees it: one Occluder (none when
    the blinder is away)."""
    if not getattr(blinder_config, "present", True):
        return ()
    height_m = getattr(blinder_config, "height_m", height_m)
    return (
        Occluder(
            tuple(blinder_config.x_range),
            tuple(blinder_config.y_range),
            height_m,
        ),
    )


def _below_screens(points: np.ndarray, occluders) -> np.ndarray:
    """Whether each point lies on the table right below no screen."""
    visible = np.ones(len(points), dtype=bool)
    for occluder in occluders:
        (x0, x1), (y0, y1) = occluder.x_range, occluder.y_range
        visible &= ~(
            (points[:, 0] >= x0)
            & (points[:, 0] <= x1)
            & (points[:, 1] >= y0)
            & (points[:, 1] <= y1)
        )
    return visible


def _in_image_unscreened(
    points: np.ndarray, occluders, camera_model: CameraModel, z_W: float
) -> np.ndarray:
    """Whether each point at height z_W projects into the image, outside
    every screen's projection."""
    uv = camera_model.plane_to_pixel(points, z_W)
    visible = (
        (uv[:, 0] >= 0)
        & (uv[:, 0] < camera_model.width)
        & (uv[:, 1] >= 0)
        & (uv[:, 1] < camera_model.height)
    )
    for occluder in occluders:
        corners = camera_model.plane_to_pixel(
            occluder.corners_W(), occluder.height_m
        )
        image = shapely.Polygon(corners)
        visible &= ~np.asarray(
            shapely.intersects_xy(image, uv[:, 0], uv[:, 1]), dtype=bool
        )
    return visible


def visible_mask(
    grid: GridSpec,
    occluders=(),
    camera_model: CameraModel | None = None,
    z_W: float = TARGET_TOP_Z_M,
) -> np.ndarray:
    """Cells where the camera would see a target centred there: inside the
    image and not behind a screen. With a camera model the screens are
    projected (a screen above the table hides a larger region of it);
    without, each screen hides the table right below it."""
    X, Y = grid.centers()
    points = np.column_stack([X.ravel(), Y.ravel()])
    if camera_model is None:
        visible = _below_screens(points, occluders)
    else:
        visible = _in_image_unscreened(points, occluders, camera_model, z_W)
    return visible.reshape(grid.shape)
