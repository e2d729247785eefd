"""The default rack layout: where up to five tools lie on the table for the
robot to choose from, so that each can be taken and none is in the way.

A layout lives here, not in world/, because its checks use the robot's own
geometry of a grip (action/tool_function.py's grip_points) and its inverse
kinematics (action/motion_planning/kinematics.py), on the TRUE outlines:
it is the experimenter laying out the table, not anything the robot knows.

Each object's pose (x, y, θ) puts its frame (the tool file's G) at (x, y)
turned by θ. A pose is admitted when the outline
  - is on the table, every vertex in the camera's image;
  - is clear of the screen, the work area between it and the base
    (work_area), the distractor's path, the arm's base and the swing's
    sweep (the arm and a tool of up to SWING_TOOL_LENGTH_M in the
    hand, over the whole swing), by CLEARANCE_M;
  - is clear of the objects laid before it by CLEARANCE_M;
and both ends of its principal axis (grip_points) are reachable by the bare
arm with G's x axis pointing into the object, the links there clear of
the objects laid before it and links 1 and 2 clear of this one (link 3
ends at G on its outline; see _reachable_clear).

The candidates put the outline's centroid on rings of radius RING_RADII_M
around the base, at polar angles from POLAR_START_DEG down in steps of
POLAR_STEP_DEG, the principal axis tangential (across the radial line, so
that both ends are near the same reach) or turned from it by
AXIS_OFFSETS_DEG; each object in the order given takes the first admitted
candidate (polar angle first, then the ring, inner first, then the
axis' turn).
"""

import functools
import math

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from tbas_drake.action.motion_planning.kinematics import ik_solutions
from tbas_drake.action.planner.pickup_motions import backed_off_W
from tbas_drake.action.swing import Swing
from tbas_drake.action.tool_function import grip_points
from tbas_drake.core.arm_model import WORKING_PLANE_Z, ArmModel
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.world.rack import fixed_obstacles, outline_W
from tbas_drake.world.scenario import TABLE_X_RANGE, TABLE_Y_RANGE
from tbas_drake.world.tools import ToolSpec, load_tool

MAX_RACK_OBJECTS = 5
# Nothing lies within this of the hull of the base and the screen, where
# the tool searches and pulls the target in (a pull's tool reaches about
# this far beside the hand's path).
WORK_MARGIN_M = 0.08
_BASE_RADIUS_M = 0.05
# Where a rack scenario's distractor circles: up and left of the screen,
# out of the way of the objects on the left of the base.
RACK_DISTRACTOR_CENTER_W = (-0.62, 0.80)
CLEARANCE_M = 0.045
# The swing's sweep holds a tool this long (from G along its x) and this
# wide each side of G's x axis: longer and wider than any built-in tool.
SWING_TOOL_LENGTH_M = 0.35
SWING_TOOL_HALF_WIDTH_M = 0.11
_SWING_SAMPLE_S = 0.01
# Candidate centres: distances from the base, polar angles (degrees from
# W's x, counter-clockwise), and the step between them.
RING_RADII_M = (0.28, 0.32, 0.36, 0.40, 0.44, 0.48, 0.52)
# The principal axis' turn from tangential (degrees), tried in this order:
# tangential first, then ever more oblique.
AXIS_OFFSETS_DEG = (90.0, 75.0, -75.0, 60.0, -60.0, 45.0, -45.0, 30.0,
                    -30.0, 15.0, -15.0, 0.0)
POLAR_START_DEG = 200.0
POLAR_STOP_DEG = -30.0
POLAR_STEP_DEG = 2.0
# An arm link touching an object by less than this area (G on the
# outline) is not in its way.
_TOUCH_AREA_M2 = 1e-7
# Links 1 and 2 come before link 3, the hand's link.
_LINKS_BEFORE_HAND = 2


class RackLayoutError(ValueError):
    """No admitted pose for an object."""


def swing_sweep(swing: Swing | None = None) -> Polygon:
    """The area the arm and a SWING_TOOL_LENGTH_M tool in the hand cover
    over the swing, sampled every _SWING_SAMPLE_S."""
    return _swing_sweep(swing or Swing())


@functools.lru_cache(maxsize=4)
def _swing_sweep(swing: Swing) -> Polygon:
    arm = ArmModel()
    times = np.arange(0.0, swing.end_s + _SWING_SAMPLE_S, _SWING_SAMPLE_S)
    q_all, _, _ = swing.sample(times)
    tool_G = np.array([[0.0, -SWING_TOOL_HALF_WIDTH_M],
                       [SWING_TOOL_LENGTH_M, -SWING_TOOL_HALF_WIDTH_M],
                       [SWING_TOOL_LENGTH_M, SWING_TOOL_HALF_WIDTH_M],
                       [0.0, SWING_TOOL_HALF_WIDTH_M]])
    shapes = []
    for q in q_all.T:
        x, y, phi = arm.hand_pose(q)
        c, s = math.cos(phi), math.sin(phi)
        shapes.append(Polygon(tool_G @ np.array([[c, s], [-s, c]])
                              + [x, y]))
        shapes += [Polygon(o) for o in arm.link_outlines_W(q)]
    return shapely.union_all(shapes)


def work_area(screen) -> Polygon:
    """Where the tool goes while it searches and pulls: between the base
    and the screen (their hull), widened by WORK_MARGIN_M each way."""
    base = shapely.Point(0.0, 0.0).buffer(_BASE_RADIUS_M)
    return shapely.union_all([screen, base]).convex_hull.buffer(
        WORK_MARGIN_M)


def _in_view(shape, camera: CameraModel) -> bool:
    uv = camera.plane_to_pixel(np.asarray(shape.exterior.coords),
                               WORKING_PLANE_Z)
    return bool(np.all((uv >= 0) & (uv <= [camera.width, camera.height])))


def grip_poses_W(tool: ToolSpec, pose_W) -> list[np.ndarray]:
    """X_WG (x, y, φ) of the two grips at the ends of the object's
    principal axis (grip_points on its true outline, in W)."""
    shape = outline_W(tool, pose_W)
    return [np.array([*grip.point_O, grip.angle_rad])
            for grip in grip_points(np.asarray(shape.exterior.coords)[:-1])]


def _reachable_clear(hand_pose, others, own) -> bool:
    """Some IK solution puts G at hand_pose with no link in any of the
    `others` outlines and links 1 and 2 out of `own` (beyond touching).
    Link 3, which ends at G on the outline, is not checked against the
    object it grips: at a grip whose x axis meets the edge obliquely its
    3 cm width reaches into the outline (the F's do)."""
    arm = ArmModel()
    for q in ik_solutions(hand_pose):
        links = [Polygon(o) for o in arm.link_outlines_W(q)]
        pairs = [(link, shape) for link in links for shape in others]
        pairs += [(link, own) for link in links[:_LINKS_BEFORE_HAND]]
        if all(link.intersection(shape).area <= _TOUCH_AREA_M2
               for link, shape in pairs):
            return True
    return False


def _approach_clear(hand_pose, others, own) -> bool:
    """The hand APPROACH_M short of the grip along G's x (where the reach
    stops before closing in) is reachable with every link clear of the
    `others` and of the object itself."""
    short = backed_off_W(hand_pose)
    arm = ArmModel()
    return any(
        all(Polygon(link).intersection(shape).area <= _TOUCH_AREA_M2
            for link in arm.link_outlines_W(q) for shape in [*others, own])
        for q in ik_solutions(short))


def _can_be_taken(tool, pose, shape, others) -> bool:
    """Some grip at an end of the object's principal axis is reachable
    with the links clear of the `others` (and links 1-2 of itself), and so
    is the place short of it the hand closes in from."""
    return any(_reachable_clear(grip, others, shape)
               and _approach_clear(grip, others, shape)
               for grip in grip_poses_W(tool, pose))


def _admitted(tool, pose, placed, fixed, camera) -> bool:
    shape = outline_W(tool, pose)
    table = box(TABLE_X_RANGE[0], TABLE_Y_RANGE[0], TABLE_X_RANGE[1],
                TABLE_Y_RANGE[1])
    if not table.contains(shape) or not _in_view(shape, camera):
        return False
    grown = shape.buffer(CLEARANCE_M)
    if any(grown.intersects(obstacle) for obstacle in fixed):
        return False
    shapes = [outline_W(t, p) for t, p in placed]
    if any(grown.intersects(other) for other in shapes):
        return False
    if not _can_be_taken(tool, pose, shape, shapes):
        return False
    # Nor may it stand in the way of those laid before it.
    return all(_can_be_taken(t, p, other, [s for s in shapes
                                           if s is not other] + [shape])
               for (t, p), other in zip(placed, shapes))


def _turns() -> list[float]:
    """The principal axis' angles from the radial line: tangential either
    way, each turned by AXIS_OFFSETS_DEG."""
    return [side + math.radians(offset) for offset in AXIS_OFFSETS_DEG
            for side in (math.pi / 2, -math.pi / 2)]


def _candidates(tool: ToolSpec):
    """The candidate poses in the stated order: the outline's centroid on
    a ring, its principal axis (grip_points' in G) across the radial line
    or turned from it (_turns)."""
    grips = grip_points(np.asarray(tool.shape_G.exterior.coords)[:-1])
    axis_G = grips[0].angle_rad
    centroid_G = np.asarray(tool.shape_G.centroid.coords[0])
    count = int(round((POLAR_START_DEG - POLAR_STOP_DEG) / POLAR_STEP_DEG))
    for k in range(count + 1):
        polar = math.radians(POLAR_START_DEG - k * POLAR_STEP_DEG)
        for radius in RING_RADII_M:
            centre = radius * np.array([math.cos(polar), math.sin(polar)])
            for turn in _turns():
                theta = polar + turn - axis_G
                c, s = math.cos(theta), math.sin(theta)
                origin = centre - np.array([[c, -s], [s, c]]) @ centroid_G
                yield np.array([origin[0], origin[1],
                                math.remainder(theta, 2 * math.pi)])


def default_rack_layout(names, scenario=None) -> list[tuple[str, list]]:
    """(name, [x, y, θ]) for each of up to MAX_RACK_OBJECTS tools (names or
    files), laid out as the module docstring says, in the scenario's world
    (default: the default scenario, without a held tool). Raises
    RackLayoutError when an object has no admitted pose."""
    from tbas_drake.experiments.scenario import load_scenario

    names = list(names)
    if len(names) > MAX_RACK_OBJECTS:
        raise RackLayoutError(f"at most {MAX_RACK_OBJECTS} rack objects, "
                              f"got {len(names)}")
    scenario = scenario or load_scenario()
    camera = CameraModel.from_config(scenario.camera)
    fixed = [shape for _, shape in fixed_obstacles(scenario)]
    if scenario.blinder.present:
        (x0, x1), (y0, y1) = scenario.blinder.x_range, scenario.blinder.y_range
        screen = box(x0, y0, x1, y1)
        fixed.append(screen)
        fixed.append(work_area(screen))
    fixed.append(swing_sweep(Swing(rest_s=scenario.swing.rest_s,
                                   duration_s=scenario.swing.duration_s)))
    placed, layout = [], []
    for name in names:
        tool = load_tool(name)
        pose = next((p for p in _candidates(tool)
                     if _admitted(tool, p, placed, fixed, camera)), None)
        if pose is None:
            raise RackLayoutError(f"no place on the table for {name} (see "
                                  "experiments/rack_layout.py's rules)")
        placed.append((tool, pose))
        layout.append((name, [float(v) for v in pose]))
    return layout


__all__ = ["RACK_DISTRACTOR_CENTER_W", "default_rack_layout",
           "grip_poses_W", "swing_sweep", "RackLayoutError"]
