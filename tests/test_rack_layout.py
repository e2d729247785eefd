"""experiments/rack_layout.py's default layout, checked by computations of
the test's own: the principal axis from the tool's true inertia tensor,
reach by Newton iterations on the arm model's forward kinematics, the
swing sampled at its own rate, the screen and the distractor from the
scenario's numbers."""

import math

import numpy as np
import pytest
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon, box

from tbas_drake.action.swing import Swing
from tbas_drake.action.table_space import (
    CLEARANCE_M,
    SWING_TOOL_HALF_WIDTH_M,
    SWING_TOOL_LENGTH_M,
)
from tbas_drake.core.arm_model import WORKING_PLANE_Z, ArmModel
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.experiments.rack_layout import (
    LAYOUT_CLEARANCES_M,
    RackLayoutError,
    default_rack_layout,
)
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.world.scenario import RackItem, validate_world
from tbas_drake.world.tools import load_tool

# The distractor moved out of the way for rack scenarios (its default
# circle takes the left of the table, where the rack must lie: the swing
# sweeps the right).
RACK_DISTRACTOR_CENTRE_W = [-0.62, 0.80]
ARM = ArmModel()


def _outline(tool, pose):
    x, y, theta = pose
    return affinity.translate(affinity.rotate(
        tool.shape_G, theta, origin=(0, 0), use_radians=True), x, y)


def _axis_ends_W(tool, pose):
    """The principal axis' two ends (where the line through the centre of
    mass along the larger second moment leaves the outline) and, for
    each, the direction pointing into the object, from the true inertia
    tensor (uniform density: the COM is the centroid)."""
    props = tool.mass_properties()
    inertia = props.inertia_about_com_G[:2, :2]
    # The axis the area spreads along has the smaller moment of inertia.
    values, vectors = np.linalg.eigh(inertia)
    u_G = vectors[:, 0]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    R = np.array([[c, -s], [s, c]])
    com_W = R @ props.com_G[:2] + pose[:2]
    u_W = R @ u_G
    line = LineString([com_W - 2 * u_W, com_W + 2 * u_W])
    crossing = _coords(_outline(tool, pose).intersection(line))
    along = (crossing - com_W) @ u_W
    low, high = crossing[np.argmin(along)], crossing[np.argmax(along)]
    return [(low, u_W), (high, -u_W)]


def _coords(geometry):
    if hasattr(geometry, "geoms"):
        return np.vstack([_coords(g) for g in geometry.geoms])
    return np.asarray(geometry.coords)


def _newton_reach(hand_pose) -> bool:
    """Some q within the joint limits puts G at hand_pose: Newton's method
    on the model's forward kinematics from a grid of starts."""
    lower = np.array(ARM.parameters.position_lower_rad)
    upper = np.array(ARM.parameters.position_upper_rad)
    target = np.asarray(hand_pose, float)
    for q1 in np.linspace(lower[0], upper[0], 7):
        for q2 in (-2.0, -1.0, 1.0, 2.0):
            q = np.array([q1, q2, 0.0])
            for _ in range(60):
                error = target - ARM.hand_pose(q)
                error[2] = math.remainder(error[2], 2 * math.pi)
                if np.linalg.norm(error) < 1e-10:
                    break
                q = q + np.linalg.lstsq(ARM.hand_jacobian(q), error,
                                        rcond=None)[0]
            error = target - ARM.hand_pose(q)
            error[2] = math.remainder(error[2], 2 * math.pi)
            if np.linalg.norm(error) > 1e-8:
                continue
            # Any turn of each joint by 2π is the same configuration.
            q = lower + np.mod(q - lower, 2 * math.pi)
            if np.all(q <= upper + 1e-9):
                return True
    return False


def _swing_shapes(swing: Swing, step_s=0.005):
    tool_G = np.array([[0, -SWING_TOOL_HALF_WIDTH_M],
                       [SWING_TOOL_LENGTH_M, -SWING_TOOL_HALF_WIDTH_M],
                       [SWING_TOOL_LENGTH_M, SWING_TOOL_HALF_WIDTH_M],
                       [0, SWING_TOOL_HALF_WIDTH_M]])
    q_all, _, _ = swing.sample(np.arange(0.0, swing.end_s, step_s))
    for q in q_all.T:
        x, y, phi = ARM.hand_pose(q)
        c, s = math.cos(phi), math.sin(phi)
        yield Polygon(tool_G @ np.array([[c, s], [-s, c]]) + [x, y])
        for outline in ARM.link_outlines_W(q):
            yield Polygon(outline)


PAPER_TOOLS = ["T", "F", "branch"]


@pytest.fixture(scope="module")
def rack_scenario():
    scenario = load_scenario()
    scenario.tool = None
    scenario.distractor.center_W = list(RACK_DISTRACTOR_CENTRE_W)
    return scenario


@pytest.fixture(scope="module")
def layout(rack_scenario):
    return default_rack_layout(PAPER_TOOLS, rack_scenario)


def test_layout_meets_its_rules(layout, rack_scenario):
    s = rack_scenario
    camera = CameraModel.from_config(s.camera)
    screen = box(s.blinder.x_range[0], s.blinder.y_range[0],
                 s.blinder.x_range[1], s.blinder.y_range[1])
    centre = Point(s.distractor.center_W)
    box_half_diagonal = 0.5 * math.hypot(0.06, 0.04)
    swing_shapes = list(_swing_shapes(Swing()))
    outlines = []
    for name, pose in layout:
        tool = load_tool(name)
        shape = _outline(tool, np.asarray(pose))
        uv = camera.plane_to_pixel(np.asarray(shape.exterior.coords),
                                   WORKING_PLANE_Z)
        assert np.all((uv >= 0) & (uv <= [camera.width, camera.height]))
        assert shape.distance(screen) >= CLEARANCE_M - 1e-9
        # Out of the way of the search and the pulls: 8 cm from the hull
        # of the base and the screen.
        hull = screen.union(Point(0, 0).buffer(0.05)).convex_hull
        assert shape.distance(hull) >= 0.08 - 1e-3
        assert shape.distance(centre) >= (s.distractor.radius_m
                                          + box_half_diagonal)
        assert shape.distance(Point(0, 0)) <= 0.60
        # The four fit at the wider clearance.
        assert all(shape.distance(other) >= LAYOUT_CLEARANCES_M[0] - 1e-9
                   for other in outlines)
        assert all(not shape.intersects(swept) for swept in swing_shapes)
        # The hand can take it at one end of its principal axis at least.
        assert any(_newton_reach([*point, math.atan2(into[1], into[0])])
                   for point, into in _axis_ends_W(tool, np.asarray(pose)))
        outlines.append(shape)


def test_each_of_four_can_be_reached_and_carried_out(rack_scenario):
    """The paper's four tools, laid out: the robot's own planners
    (pickup_motions), given the true outlines, reach a grip of each from
    the swing's home and carry it back there round the others. At 4.5 cm
    apart, the branch in this order could not be carried out from between
    the F and the cloud."""
    from types import SimpleNamespace

    from tbas_drake.action.planner.config import PlannerConfig, Planning
    from tbas_drake.action.planner.pickup import reachable_grips
    from tbas_drake.action.planner.pickup_motions import (
        carry_motion,
        obstacles_of,
        reach_motion,
    )
    from tbas_drake.action.tool_function import outline_in_G
    from tbas_drake.experiments.diagram import planner_setup

    layout = default_rack_layout(["T", "F", "branch", "cloud"],
                                 rack_scenario)
    setup = planner_setup(rack_scenario, Swing(), None)
    setup.target_radius_m, setup.pickup = 0.03, True
    planning = Planning(PlannerConfig(), setup, ARM)
    home = np.asarray(setup.swing.home_q)
    objects = [SimpleNamespace(contour_W=np.asarray(_outline(
        load_tool(name), np.asarray(pose)).exterior.coords)[:-1])
        for name, pose in layout]
    for k, (name, _) in enumerate(layout):
        taken = False
        for grip in reachable_grips(planning, objects[k].contour_W):
            reach = reach_motion(planning, objects, grip, 0.0, home)
            if reach is None:
                continue
            q_grip = reach.value(reach.end_time()).ravel()
            carry = carry_motion(
                planning, outline_in_G(objects[k].contour_W, grip),
                obstacles_of(planning, objects, leave_out=k), home, 0.0,
                q_grip)
            taken = taken or carry is not None
        assert taken, name


def test_layout_is_a_valid_rack_and_deterministic(layout, rack_scenario):
    rack_scenario.rack = [RackItem(n, p) for n, p in layout]
    validate_world(rack_scenario)
    assert default_rack_layout(PAPER_TOOLS, rack_scenario) == layout


def test_too_many_objects_are_refused():
    with pytest.raises(RackLayoutError, match="at most 5"):
        default_rack_layout(["T", "F", "branch", "cloud", "I", "T"])
