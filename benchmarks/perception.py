"""Perception benchmark: per tool (the five and three shapes the code has
never seen), the detection time after the swing's start, the tool's and the
largest distractor's canonical correlation, and the IoU of the learned
polygon; then the same under camera noise (pixel noise, 10 % dropped
frames), plus the in-step distractor and the empty hand.

    .venv/bin/python benchmarks/perception.py [--jobs 2] [--figure DIR]

Targets (issue 3): detection within 2.5 s with tool_correlation >= 0.9 and
max_distractor_correlation <= 0.5; IoU >= 0.75 for every tool.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import copy
import json
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tbas_drake.core.paths import MODELS_DIR  # noqa: E402
from tbas_drake.experiments.episode import run_perception_swing  # noqa: E402
from tbas_drake.experiments.scenario import load_scenario  # noqa: E402
from tbas_drake.experiments.scoring.assimilation import (  # noqa: E402
    polygon_iou,
    summarize_contingency,
)
from tbas_drake.world.tools import builtin_tool_names, load_tool, parse_tool  # noqa: E402,E501

UNSEEN_TOOLS = {
    "hook_L": {
        "name": "hook_L",
        "color": [0.85, 0.35, 0.55],
        "thickness": 0.02,
        "mass": 0.2,
        "parts": [
            [[0.0, -0.01], [0.30, -0.01], [0.30, 0.01], [0.0, 0.01]],
            [[0.28, 0.01], [0.30, 0.01], [0.30, 0.12], [0.28, 0.12]],
        ],
    },
    "crank": {
        "name": "crank",
        "color": [0.30, 0.85, 0.85],
        "thickness": 0.02,
        "mass": 0.2,
        "parts": [
            [[0.0, -0.012], [0.16, -0.012], [0.16, 0.012], [0.0, 0.012]],
            [
                [0.1577, -0.0092],
                [0.2727, 0.0872],
                [0.2573, 0.1056],
                [0.1423, 0.0092],
            ],
        ],
    },
    "paddle": {
        "name": "paddle",
        "color": [0.95, 0.95, 0.95],
        "thickness": 0.02,
        "mass": 0.25,
        "parts": [
            [[0.0, -0.012], [0.18, -0.012], [0.18, 0.012], [0.0, 0.012]],
            [[0.18, -0.05], [0.30, -0.05], [0.30, 0.05], [0.18, 0.05]],
        ],
    },
}

CONDITIONS = {
    "clean": (0.0, 0.0),
    "pixel_noise_8": (8.0, 0.0),
    "drop_10pct": (0.0, 0.1),
    "noise_8_drop_10pct": (8.0, 0.1),
}


def _tool(name):
    if name in UNSEEN_TOOLS:
        return parse_tool(copy.deepcopy(UNSEEN_TOOLS[name]), name)
    return load_tool(name)


def run_case(case):
    tool_name, condition, scenario_file, seed = case
    scenario = load_scenario(scenario_file)
    scenario.seed = seed
    sigma, drop = CONDITIONS[condition]
    scenario.camera_noise.pixel_sigma = sigma
    scenario.camera_noise.drop_probability = drop
    tool = None if tool_name is None else _tool(tool_name)
    run = run_perception_swing(scenario, tool, empty_hand=tool is None)
    summary = summarize_contingency(
        run.contingency,
        swing_start_s=run.swing.rest_s,
        swing_end_s=run.swing.end_s,
    )
    iou = (
        None
        if tool is None
        else polygon_iou(run.body_schema.tool_polygon_G, tool.shape_G)
    )
    return {
        "tool": tool_name or "(empty hand)",
        "condition": condition,
        "scenario": Path(scenario_file).stem if scenario_file else "default",
        **summary,
        "iou": iou,
        "wall_s": run.wall_time_s,
        "samples": [(t, c) for t, c in run.contingency],
    }


def _fmt(value, spec=".2f"):
    return "   -" if value is None else format(value, spec)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--figure",
        type=Path,
        default=None,
        help="directory for the Fig. 6 PNGs",
    )
    parser.add_argument(
        "--quick", action="store_true", help="clean condition only"
    )
    args = parser.parse_args()
    tools = builtin_tool_names() + list(UNSEEN_TOOLS)
    in_step = str(MODELS_DIR / "scenarios" / "in_step_distractor.yaml")
    conditions = ["clean"] if args.quick else list(CONDITIONS)
    cases = [(t, c, None, args.seed) for c in conditions for t in tools]
    cases += [("T", c, in_step, args.seed) for c in conditions]
    cases += [(None, c, None, args.seed) for c in conditions]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(run_case, cases))
    print(
        f"{'tool':14s} {'scenario':20s} {'condition':20s} detected_s "
        "tool_rho max_distractor_rho   IoU  wall_s  ok"
    )
    for r in results:
        ok = (r["tool"] == "(empty hand)" and not r["tool_detected"]) or (
            r["tool_detected"]
            and r["detected_at_s"] <= 2.5
            and r["tool_correlation"] >= 0.9
            and r["max_distractor_correlation"] <= 0.5
            and r["iou"] is not None
            and r["iou"] >= 0.75
        )
        print(
            f"{r['tool']:14s} {r['scenario']:20s} {r['condition']:20s} "
            f"{_fmt(r['detected_at_s']):>10s} "
            f"{_fmt(r['tool_correlation']):>8s} "
            f"{_fmt(r['max_distractor_correlation']):>18s} "
            f"{_fmt(r['iou']):>5s} {r['wall_s']:7.1f}  "
            f"{'yes' if ok else 'NO'}"
        )
    if args.figure is not None:
        from tbas_drake.experiments.figures_perception import plot_contingency

        for r in results:
            if r["condition"] != "clean":
                continue
            name = f"fig6_{r['tool']}_{r['scenario']}.png".replace(
                "(empty hand)", "empty"
            )
            plot_contingency(
                [c for _, c in r["samples"]],
                args.figure / name,
                swing_start_s=0.5,
                title=f"Contingency check: {r['tool']}, {r['scenario']}",
            )
        print(f"figures in {args.figure}")
    print(
        json.dumps(
            [{k: v for k, v in r.items() if k != "samples"} for r in results]
        )
    )


if __name__ == "__main__":
    main()
