"""The transit between the planner's motions: round the hidden region (the
target may lie anywhere under the screen), or from inside it, round where
the target most likely is, slower."""

import numpy as np

from tbas_drake.action.motion_planning.collision import CollisionModel
from tbas_drake.action.motion_planning.rrt_connect import plan_joint_path
from tbas_drake.action.motion_planning.timing import time_parameterize
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.pickup_motions import table_obstacles
from tbas_drake.action.planner.status import PlannerStatus

# Cylinders that cover the hidden region for the transit to a sweep:
# centres this far apart, of this radius.
_REGION_OBSTACLE_SPACING_M = 0.1
_REGION_OBSTACLE_RADIUS_M = 0.07
# From inside the region (after a pull) the transit goes round the likely
# target (and where the pull let go of it) with this margin, and at this
# fraction of the velocity limits.
_AROUND_TARGET_MARGIN_M = 0.02
_THROUGH_REGION_SPEED_SCALE = 0.5


def region_obstacles(region):
    """Cylinders covering the hidden region, so transits go round it."""
    spacing = _REGION_OBSTACLE_SPACING_M
    x0, y0, x1, y1 = region.bounds
    obstacles = []
    for x in np.arange(x0 + spacing / 2, x1, spacing):
        for y in np.arange(y0 + spacing / 2, y1, spacing):
            obstacles.append((float(x), float(y), _REGION_OBSTACLE_RADIUS_M))
    return obstacles


def transit(planning: Planning, status: PlannerStatus, t, q, start,
             region, polygon, likelihood):
    """The path to a sweep's start, round the hidden region and the
    objects on the table; from inside the region, round the likely
    target, slower; straight if neither plans."""
    setup = planning.setup
    table = table_obstacles(status)
    model = CollisionModel(polygon, region_obstacles(region) + table)
    path = plan_joint_path(model, q, start, seed=setup.seed + status.actions)
    limits = None
    if path is None and not model.is_free(q):
        # The arm is in the region (after a pull): go round where the
        # target most likely is, and where the pull let go of it, rather
        # than straight through it, and not at full speed.
        around = [p for p in (likelihood.most_likely_W,
                              status.released_W) if p is not None]
        model = CollisionModel(polygon, [
            (p[0], p[1], setup.target_radius_m + _AROUND_TARGET_MARGIN_M)
            for p in around] + table)
        path = plan_joint_path(model, q, start,
                               seed=setup.seed + status.actions)
        limits = _THROUGH_REGION_SPEED_SCALE * np.asarray(
            planning.arm.parameters.velocity_limit_rad_s)
    if path is None:
        path = [q, start]  # the start is clear of the region
    return time_parameterize(path, start_time_s=t, velocity_limits=limits)


__all__ = ["region_obstacles", "transit"]
