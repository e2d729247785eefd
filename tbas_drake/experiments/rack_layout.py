"""The default rack layout: where up to five tools lie on the table for the
robot to choose from, so that each can be taken and none is in the way.

A layout lives here, not in world/, because its checks use the robot's own
geometry of a grip (action/tool_function.py's grip_points) and its inverse
kinematics (action/motion_planning/kinematics.py), on the TRUE outlines:
it is the experimenter laying out the table, not anything the robot knows.

Each object's pose (x, y, θ) puts its frame (the tool file's G) at (x, y)
turned by θ. A pose is admitted when the outline
  - is on the table, every vertex IN_VIEW_MARGIN_PX inside the camera's
    image;
  - is clear of the screen, the work area between it and the base
    (work_area), the distractor's path, the arm's base and the swing's
    sweep (the arm and a tool of up to SWING_TOOL_LENGTH_M in the
    hand, over the whole swing), and of the objects laid before it, by
    the first of
    LAYOUT_CLEARANCES_M at which every object of the rack finds a place
    (wider where they fit: at table_space's CLEARANCE_M, the robot's
    planners could not reach or carry out 15 of the 96 objects of the
    paper's four tools' 24 orders; at 6 cm, 3 of the 32 of eight of the
    orders that had such an object);
and both ends of its principal axis (grip_points) are reachable by the bare
arm with G's x axis pointing into the object, the links there clear of
the objects laid before it and links 1 and 2 clear of this one (link 3
ends at G on its outline; see _reachable_clear).

The candidates and the clearances are action/table_space.py's (the rules
the robot puts a tool down by); each object in the order given takes the
first admitted candidate.
"""

import numpy as np
from shapely.geometry import box

from tbas_drake.action.swing import Swing
from tbas_drake.action.table_space import (
    CLEARANCE_M,
    approach_clear,
    arm_clear_at,
    candidate_poses,
    clear_of,
    keep_out,
    swing_sweep,
)
from tbas_drake.action.tool_function import grip_points
from tbas_drake.core.arm_model import WORKING_PLANE_Z
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.world.rack import fixed_obstacles, outline_W
from tbas_drake.world.scenario import TABLE_X_RANGE, TABLE_Y_RANGE
from tbas_drake.world.tools import ToolSpec, load_tool

MAX_RACK_OBJECTS = 5
# The clearances between objects, widest first.
LAYOUT_CLEARANCES_M = (0.06, CLEARANCE_M)
# An outline at the image's edge loses its border pixels to the
# segmentation (the branch laid 1.4 px from it was seen with its reach
# 10 cm short of its file's): objects lie this far inside.
IN_VIEW_MARGIN_PX = 3.0
# Where a rack scenario's distractor circles: up and left of the screen,
# out of the way of the objects on the left of the base.
RACK_DISTRACTOR_CENTER_W = (-0.62, 0.80)


class RackLayoutError(ValueError):
    """No admitted pose for an object."""


def _in_view(shape, camera: CameraModel) -> bool:
    """Every vertex IN_VIEW_MARGIN_PX inside the image."""
    uv = camera.plane_to_pixel(np.asarray(shape.exterior.coords),
                               WORKING_PLANE_Z)
    return bool(np.all((uv >= IN_VIEW_MARGIN_PX) & (
        uv <= np.array([camera.width, camera.height]) - IN_VIEW_MARGIN_PX)))


def grip_poses_W(tool: ToolSpec, pose_W) -> list[np.ndarray]:
    """X_WG (x, y, φ) of the two grips at the ends of the object's
    principal axis (grip_points on its true outline, in W)."""
    shape = outline_W(tool, pose_W)
    return [np.array([*grip.point_O, grip.angle_rad])
            for grip in grip_points(np.asarray(shape.exterior.coords)[:-1])]


def _can_be_taken(tool, pose, shape, others) -> bool:
    """Some grip at an end of the object's principal axis is reachable
    with the links clear of the `others` (and links 1-2 of itself), and so
    is the place short of it the hand closes in from."""
    return any(arm_clear_at(grip, others, shape) is not None
               and approach_clear(grip, others, shape)
               for grip in grip_poses_W(tool, pose))


def _admitted(tool, pose, placed, fixed, camera, clearance_m) -> bool:
    shape = outline_W(tool, pose)
    table = box(TABLE_X_RANGE[0], TABLE_Y_RANGE[0], TABLE_X_RANGE[1],
                TABLE_Y_RANGE[1])
    if not table.contains(shape) or not _in_view(shape, camera):
        return False
    shapes = [outline_W(t, p) for t, p in placed]
    if not clear_of(shape, shapes, fixed, clearance_m):
        return False
    if not _can_be_taken(tool, pose, shape, shapes):
        return False
    # Nor may it stand in the way of those laid before it.
    return all(_can_be_taken(t, p, other, [s for s in shapes
                                           if s is not other] + [shape])
               for (t, p), other in zip(placed, shapes))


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
    swing = Swing(rest_s=scenario.swing.rest_s,
                  duration_s=scenario.swing.duration_s)
    if scenario.blinder.present:
        (x0, x1), (y0, y1) = scenario.blinder.x_range, scenario.blinder.y_range
        fixed += keep_out(box(x0, y0, x1, y1), swing)
    else:
        fixed.append(swing_sweep(swing))
    tools = [load_tool(name) for name in names]
    for clearance_m in LAYOUT_CLEARANCES_M:
        poses = _laid_out(tools, fixed, camera, clearance_m)
        if len(poses) == len(tools):
            return [(name, [float(v) for v in pose])
                    for name, pose in zip(names, poses)]
    raise RackLayoutError(f"no place on the table for {names[len(poses)]} "
                          "(see experiments/rack_layout.py's rules)")


def _laid_out(tools, fixed, camera, clearance_m) -> list:
    """The tools' poses, in order, each at `clearance_m` from those before
    it, up to the first that has no admitted pose."""
    placed = []
    for tool in tools:
        pose = next((p for p in candidate_poses(tool.shape_G)
                     if _admitted(tool, p, placed, fixed, camera,
                                  clearance_m)), None)
        if pose is None:
            break
        placed.append((tool, pose))
    return [pose for _, pose in placed]


__all__ = ["RACK_DISTRACTOR_CENTER_W", "default_rack_layout",
           "grip_poses_W", "RackLayoutError"]
