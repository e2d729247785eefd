"""Where on the table an object may lie out of the way: clear of the screen,
of the work area between it and the base, of the swing's sweep and of the
other objects, with the hand able to reach it there and to back off from
it. Pure geometry on outlines, shared by the experimenter laying out the
rack (experiments/rack_layout.py, on the true outlines) and the robot
putting a tool down (planner/swap.py, on the outline it learned).

A pose (x, y, θ) puts an outline's frame (a tool file's G; a held tool's
G) at (x, y) turned by θ. The candidates put the outline's centroid on
rings of radius RING_RADII_M around the base, at polar angles from
POLAR_START_DEG down in steps of POLAR_STEP_DEG, its principal axis
across the radial line or turned from it by AXIS_OFFSETS_DEG; they come in
that order (polar angle first, then the ring, inner first, then the
axis' turn), and a search takes the first admitted one.
"""

import functools
import math

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import Polygon

from tbas_drake.action.motion_planning.kinematics import ik_solutions
from tbas_drake.action.planner.pickup_motions import backed_off_W
from tbas_drake.action.swing import Swing
from tbas_drake.action.tool_function import grip_points
from tbas_drake.core.arm_model import ArmModel

# Nothing lies within this of the hull of the base and the screen, where
# the tool searches and pulls the target in (a pull's tool reaches about
# this far beside the hand's path).
WORK_MARGIN_M = 0.08
_BASE_RADIUS_M = 0.05
CLEARANCE_M = 0.045
# The swing's sweep holds a tool this long (from G along its x) and this
# wide each side of G's x axis: longer and wider than any built-in tool.
SWING_TOOL_LENGTH_M = 0.35
SWING_TOOL_HALF_WIDTH_M = 0.11
_SWING_SAMPLE_S = 0.01
# Candidate centres: distances from the base, polar angles (degrees from
# W's x, counter-clockwise), and the step between them.
RING_RADII_M = (0.28, 0.32, 0.36, 0.40, 0.44, 0.48, 0.52, 0.56, 0.60)
# The principal axis' turn from tangential (degrees), tried in this order:
# tangential first, then ever more oblique.
AXIS_OFFSETS_DEG = (90.0, 75.0, -75.0, 60.0, -60.0, 45.0, -45.0, 30.0,
                    -30.0, 15.0, -15.0, 0.0)
POLAR_START_DEG = 260.0
POLAR_STOP_DEG = -30.0
POLAR_STEP_DEG = 2.0
# An arm link touching an object by less than this area (G on the
# outline) is not in its way.
TOUCH_AREA_M2 = 1e-7
# Links 1 and 2 come before link 3, the hand's link.
_LINKS_BEFORE_HAND = 2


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


def keep_out(screen, swing: Swing) -> list[Polygon]:
    """What nothing may lie in: the screen, the work area and the swing's
    sweep."""
    return [screen, work_area(screen), swing_sweep(swing)]


def outline_at(shape: Polygon, pose) -> Polygon:
    """`shape` (in its own frame) at planar pose (x, y, θ)."""
    x, y, theta = (float(v) for v in pose)
    turned = affinity.rotate(shape, theta, origin=(0.0, 0.0),
                             use_radians=True)
    return affinity.translate(turned, x, y)


def arm_clear_at(hand_pose, others, own) -> np.ndarray | None:
    """An IK solution (the first, in ik_solutions' order) that puts G at
    hand_pose with no link in any of the `others` outlines and links 1
    and 2 out of `own` (beyond touching), or None. Link 3, which ends at
    G on the outline, is not checked against the object it grips: at a
    grip whose x axis meets the edge obliquely its 3 cm width reaches into
    the outline (the F's do)."""
    arm = ArmModel()
    for q in ik_solutions(hand_pose):
        links = [Polygon(o) for o in arm.link_outlines_W(q)]
        pairs = [(link, shape) for link in links for shape in others]
        pairs += [(link, own) for link in links[:_LINKS_BEFORE_HAND]]
        if all(link.intersection(shape).area <= TOUCH_AREA_M2
               for link, shape in pairs):
            return np.asarray(q, float)
    return None


def approach_clear(hand_pose, others, own) -> bool:
    """The hand APPROACH_M short of hand_pose along G's x (where a reach
    stops before closing in, and where the hand backs off to after
    letting go) is reachable with every link clear of the `others` and of
    the object itself."""
    short = backed_off_W(hand_pose)
    arm = ArmModel()
    return any(
        all(Polygon(link).intersection(shape).area <= TOUCH_AREA_M2
            for link in arm.link_outlines_W(q) for shape in [*others, own])
        for q in ik_solutions(short))


def clear_of(shape: Polygon, others, fixed,
             clearance_m: float = CLEARANCE_M) -> bool:
    """`shape` grown by `clearance_m` meets nothing of `fixed` or
    `others`."""
    grown = shape.buffer(clearance_m)
    return not any(grown.intersects(obstacle)
                   for obstacle in [*fixed, *others])


def _turns() -> list[float]:
    """The principal axis' angles from the radial line: tangential either
    way, each turned by AXIS_OFFSETS_DEG."""
    return [side + math.radians(offset) for offset in AXIS_OFFSETS_DEG
            for side in (math.pi / 2, -math.pi / 2)]


def candidate_poses(shape: Polygon):
    """The candidate poses of `shape` (in its own frame) in the module's
    order: its centroid on a ring, its principal axis (grip_points') across
    the radial line or turned from it."""
    grips = grip_points(np.asarray(shape.exterior.coords)[:-1])
    axis = grips[0].angle_rad
    centroid = np.asarray(shape.centroid.coords[0])
    count = int(round((POLAR_START_DEG - POLAR_STOP_DEG) / POLAR_STEP_DEG))
    for k in range(count + 1):
        polar = math.radians(POLAR_START_DEG - k * POLAR_STEP_DEG)
        for radius in RING_RADII_M:
            centre = radius * np.array([math.cos(polar), math.sin(polar)])
            for turn in _turns():
                theta = polar + turn - axis
                c, s = math.cos(theta), math.sin(theta)
                origin = centre - np.array([[c, -s], [s, c]]) @ centroid
                yield np.array([origin[0], origin[1],
                                math.remainder(theta, 2 * math.pi)])


def put_down_places(held_G: Polygon, others, fixed, table: Polygon):
    """(pose, q): where a tool held at G with outline `held_G` may be let
    go, in candidate_poses' order: on the `table` CLEARANCE_M in from its
    edge (its feet must stand on it), clear of `fixed` and of the
    `others`, the arm at q there clear of the others (links 1-2 of the
    tool too), and the hand able to back off clear of everything."""
    inside = table.buffer(-CLEARANCE_M)
    for pose in candidate_poses(held_G):
        shape = outline_at(held_G, pose)
        if not inside.contains(shape) or not clear_of(shape, others, fixed):
            continue
        q = arm_clear_at(pose, others, shape)
        if q is not None and approach_clear(pose, others, shape):
            yield pose, q


__all__ = ["CLEARANCE_M", "WORK_MARGIN_M", "approach_clear", "arm_clear_at",
           "candidate_poses", "clear_of", "keep_out", "outline_at",
           "put_down_places", "swing_sweep", "work_area"]
