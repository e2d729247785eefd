"""Motion-planning figures: collision-model build time, RRT-Connect success
and query time on random start/goal pairs whose straight line is blocked,
path length, and the clearance of every path checked densely by an
independent shapely oracle (the arm's link rectangles from ArmModel and the
tool polygon against the obstacle discs).

Usage: .venv/bin/python benchmarks/motion_planning.py [--queries N]
Prints one line per tool and, last, a JSON summary.
"""

import argparse
import json
import time

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from tbas_drake.action.motion_planning.collision import (
    CollisionModel,
    CylinderObstacle,
)
from tbas_drake.action.motion_planning.rrt_connect import plan_joint_path
from tbas_drake.action.motion_planning.timing import time_parameterize
from tbas_drake.core.arm_model import ArmModel, ArmParameters
from tbas_drake.world.tools import builtin_tool_names, load_tool

ARM = ArmModel()
PARAMS = ArmParameters()
LOWER = np.asarray(PARAMS.position_lower_rad)
UPPER = np.asarray(PARAMS.position_upper_rad)
OBSTACLES = [
    CylinderObstacle((0.05, 0.75), 0.08),
    CylinderObstacle((-0.25, 0.45), 0.03),
]


def noisy_outline(polygon: Polygon, rng, sigma_m=0.0007) -> np.ndarray:
    """The tool's outline as a camera contour might give it: dense and
    jittered."""
    ring = shapely.segmentize(polygon.buffer(0.002).exterior, 0.002)
    points = np.asarray(ring.coords)[:-1]
    return points + rng.normal(0.0, sigma_m, points.shape)


def clearance(q, polygon_G) -> float:
    shapes = [Polygon(outline) for outline in ARM.link_outlines_W(q)]
    x, y, phi = ARM.hand_pose(q)
    c, s = np.cos(phi), np.sin(phi)
    points = np.asarray(polygon_G) @ np.array([[c, s], [-s, c]])
    shapes.append(Polygon(points + [x, y]))
    discs = [
        Point(o.center_W).buffer(o.radius_m, quad_segs=64) for o in OBSTACLES
    ]
    return min(a.distance(b) for a in shapes for b in discs)


def densify(path, step=0.005):
    for a, b in zip(path, path[1:]):
        n = max(2, int(np.ceil(np.max(np.abs(b - a)) / step)) + 1)
        yield from (a + w * (b - a) for w in np.linspace(0, 1, n))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--queries", type=int, default=40)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    summary = {}
    for name in builtin_tool_names():
        shape = load_tool(name).shape_G
        outline = noisy_outline(shape, rng)
        start = time.perf_counter()
        model = CollisionModel(outline, OBSTACLES)
        build_s = time.perf_counter() - start
        found, failed, violations = 0, 0, 0
        times, lengths, durations, min_clearance = [], [], [], np.inf
        checks = []
        for k in range(args.queries):
            while True:
                qa, qb = rng.uniform(LOWER, UPPER, (2, 3))
                if (
                    model.is_free(qa)
                    and model.is_free(qb)
                    and not model.is_edge_free(qa, qb)
                ):
                    break
            start = time.perf_counter()
            stats = {}
            path = plan_joint_path(model, qa, qb, seed=k + 1, stats=stats)
            times.append(time.perf_counter() - start)
            checks.append(stats.get("state_checks", 0))
            if path is None:
                failed += 1
                continue
            found += 1
            lengths.append(len(path))
            durations.append(time_parameterize(path).end_time())
            c = min(
                clearance(q, np.asarray(shape.exterior.coords)[:-1])
                for q in densify(path)
            )
            min_clearance = min(min_clearance, c)
            violations += c <= 0.0
        row = dict(
            build_s=round(build_s, 4),
            pieces=len(model.tool_pieces_G),
            outline_vertices=len(outline),
            found=found,
            failed=failed,
            oracle_violations=int(violations),
            min_clearance_m=round(float(min_clearance), 4),
            query_median_s=round(float(np.median(times)), 4),
            query_max_s=round(float(np.max(times)), 4),
            state_checks_median=int(np.median(checks)),
            state_checks_max=int(np.max(checks)),
            waypoints_median=float(np.median(lengths)),
            motion_median_s=round(float(np.median(durations)), 2),
        )
        summary[name] = row
        print(name, row, flush=True)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
