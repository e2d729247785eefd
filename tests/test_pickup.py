"""The pickup's pure parts: which camera objects lie on the table, the
grasp frame's geometry, and the choice's record (hand-computed)."""

import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
import pytest
from shapely.geometry import Polygon

from tbas_drake.action.planner.config import PlannerSetup
from tbas_drake.action.planner.pickup import (
    MIN_TOOL_AREA_M2,
    STATIC_TOLERANCE_M,
    grip_pose_W,
    lying_objects,
)
from tbas_drake.action.tool_function import Grip
from tbas_drake.core.messages import Observations, ObservedObject
from tbas_drake.experiments.grasps import planar_pose, tool_in_grip
from tbas_drake.world.tools import load_tool

RED = (0.9, 0.1, 0.1)


def _box(center, half=(0.1, 0.02)):
    x, y = center
    hx, hy = half
    return np.array([[x - hx, y - hy], [x + hx, y - hy], [x + hx, y + hy],
                     [x - hx, y + hy]])


def _object(id_, center, *, color=(0.2, 0.6, 0.2), half=(0.1, 0.02),
            is_self=False):
    outline = _box(center, half)
    return ObservedObject(id=id_, color=color, center_W=np.array(center),
                          axis_angle_rad=0.0, contour_W=outline,
                          area_m2=Polygon(outline).area, is_self=is_self)


def test_lying_objects_keeps_only_still_tools_off_the_screen():
    setup = PlannerSetup(target_color=RED)
    first = {1: np.array([-0.4, 0.2]), 2: np.array([0.0, 0.7]),
             3: np.array([0.4, 0.1]), 4: np.array([-0.2, 0.3]),
             5: np.array([0.3, 0.3]), 6: np.array([-0.6, 0.1])}
    moved = STATIC_TOLERANCE_M * 3
    seen = Observations(time_s=0.6, objects=[
        _object(1, (-0.4, 0.2)),                       # a tool: kept
        _object(2, (0.0, 0.7)),                        # under the screen
        _object(3, (0.4 + moved, 0.1)),                # moving
        _object(4, (-0.2, 0.3), color=RED),            # the target's colour
        _object(5, (0.3, 0.3), is_self=True),          # the arm
        _object(6, (-0.6, 0.1), half=(0.02, 0.02)),    # too small
        _object(7, (0.5, -0.1)),                       # not in the first view
    ])
    assert (0.04 * 0.04) < MIN_TOOL_AREA_M2 < (0.2 * 0.04)
    assert [o.id for o in lying_objects(setup, first, seen)] == [1]


def test_grip_pose_is_the_grip_in_W():
    grip = Grip((0.1, -0.2), 0.7)
    np.testing.assert_allclose(grip_pose_W(grip), [0.1, -0.2, 0.7])


def test_tool_in_grip_moves_the_parts_into_G():
    """The T held 5 cm along its stem, turned by 90°: a stem point at
    (x, 0) in the file's frame is at (0, −(x − 0.05)) in the new G."""
    spec = load_tool("T")
    held = tool_in_grip(spec, (0.05, 0.0, math.pi / 2))
    for part, moved in zip(spec.parts, held.parts):
        expected = np.c_[part[:, 1], -(part[:, 0] - 0.05)]
        np.testing.assert_allclose(moved, expected, atol=1e-12)
    assert held.mass_kg == spec.mass_kg
    # The same solid: the same mass properties about its own centre.
    a, b = spec.mass_properties(), held.mass_properties()
    assert b.izz_com_kgm2 == pytest.approx(a.izz_com_kgm2, rel=1e-9)


def test_planar_pose_of_a_turn_about_z():
    X = RigidTransform(RotationMatrix.MakeZRotation(-2.0), [0.3, -0.1, 0.0])
    np.testing.assert_allclose(planar_pose(X), [0.3, -0.1, -2.0])
