"""ImagePlane: its pixel-to-plane map is the camera model's, bit for bit."""

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from tbas_drake.core.camera_model import CameraModel
from tbas_drake.perception.image_plane import ImagePlane

PLANE_Z_W = 0.03


def tilted_camera() -> CameraModel:
    """A 64 × 48 camera 1.2 m above the table, looking down and a little
    sideways (every entry of its rotation counts)."""
    return CameraModel(
        width=64, height=48, focal_x=70.0, focal_y=71.0,
        center_x=31.7, center_y=24.2,
        X_WC=RigidTransform(RollPitchYaw(np.pi - 0.2, 0.15, 0.7),
                            [0.1, -0.05, 1.2]),
    )


def test_to_W_is_the_camera_models_pixel_to_plane():
    camera = tilted_camera()
    dut = ImagePlane.build(camera, PLANE_Z_W)
    rng = np.random.default_rng(0)
    for count in (1, 3, 53, 400):
        uv = rng.uniform(-5.0, 70.0, (count, 2))
        expected = camera.pixel_to_plane(uv, PLANE_Z_W)
        assert dut.to_W(uv).tobytes() == expected.tobytes()
    one = np.array([10.5, 20.5])
    assert dut.to_W(one).tobytes() == (
        camera.pixel_to_plane(one, PLANE_Z_W).tobytes())
