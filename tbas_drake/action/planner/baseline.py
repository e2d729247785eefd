"""The baseline: the innate strategy alone, with no localisation. Rake
pulls at evenly spaced places over the hidden region, farthest first,
until the target shows (the common rules in task_rules.py see it)."""

import numpy as np
from shapely.geometry import Point

from tbas_drake.action import retrieval_geometry as geometry
from tbas_drake.action.planner.config import Planning
from tbas_drake.action.planner.estimates import tool_polygon
from tbas_drake.action.planner.retrieval import plan_retrieval
from tbas_drake.action.planner.status import PlannerStatus, finish

# The places lie on arcs about the base: the first this far inside the
# region's farthest corner (or the reach), the next ones this much closer.
_FIRST_ARC_INSIDE_M = 0.04
_ARC_STEP_M = 0.15
# The farthest arc keeps this far inside the tool's reach.
_REACH_MARGIN_M = 0.05


def baseline_places(region, spacing: float, reach: float):
    """Points over `region` on arcs about the base, spaced `spacing`
    apart, the farthest arc (within `reach`) first."""
    x0, y0, x1, y1 = region.bounds
    corners = [(x0, y0), (x0, y1), (x1, y0), (x1, y1)]
    far = min(reach, max(np.hypot(x, y) for x, y in corners))
    near = min(np.hypot(x, y) for x, y in corners)
    places = []
    radius = far - _FIRST_ARC_INSIDE_M
    while radius > near:
        angles = np.arange(0.0, np.pi, spacing / radius)
        for angle in angles:
            p = radius * np.array([np.cos(angle), np.sin(angle)])
            if region.contains(Point(*p)):
                places.append(p)
        radius -= _ARC_STEP_M
    return places


def plan_baseline_pull(planning: Planning, status: PlannerStatus, t, q,
                       polygon):
    """The next baseline pull that plans; not found when every place has
    been pulled from."""
    setup = planning.setup
    region = geometry.occluded_region(setup.blinder_x, setup.blinder_y,
                                      margin_m=0.0)
    places = baseline_places(region, planning.config.baseline_spacing_m,
                             planning.arm.parameters.reach_m
                             + float(np.max(polygon[:, 0]))
                             - _REACH_MARGIN_M)
    while status.lanes_done < len(places):
        place = places[status.lanes_done]
        status.lanes_done += 1
        if plan_retrieval(planning, status, t, q, None, polygon, place):
            return
    finish(status, t, "not_found", "every baseline pull done", q)


def baseline_pull(planning: Planning, status, inputs, t, q) -> bool:
    """The baseline's only rule after the common ones: pull at the next
    place."""
    plan_baseline_pull(planning, status, t, q, tool_polygon(inputs.schema))
    return True


BASELINE_RULES = (baseline_pull,)
