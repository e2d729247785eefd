"""Blind retrieval per tool, with TBAS and with the baseline (the innate
sweep alone: no contact localisation, no memory), plus tool files the code
has never seen at targets under the blinder, far targets near the edge of
each tool's pull reach, and the no-target case.

A far target is reachable when some face of the tool (its true outline, an
oracle here) can pull it in from where it is (the evaluation's
scoring.pull_reach.pull_reach_m, not the planner's own reach); each far
line says which outcome that predicts.

    .venv/bin/python benchmarks/retrieval.py [--workers 2] [--quick]

Prints one line per episode and a table; writes benchmarks/out/retrieval.json.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import multiprocessing
from pathlib import Path
import tempfile

UNSEEN = {
    "hook": """\
name: hook
color: [0.85, 0.55, 0.10]
thickness: 0.02
mass: 0.25
parts:
  - [[0.00, -0.01], [0.36, -0.01], [0.36, 0.01], [0.00, 0.01]]
  - [[0.34, 0.01], [0.36, 0.01], [0.36, 0.12], [0.34, 0.12]]
""",
    "rake": """\
name: rake
color: [0.20, 0.75, 0.85]
thickness: 0.02
density: 600.0
parts:
  - [[0.00, -0.012], [0.30, -0.012], [0.30, 0.012], [0.00, 0.012]]
  - [[0.28, -0.09], [0.31, -0.09], [0.31, 0.09], [0.28, 0.09]]
  - [[0.22, 0.06], [0.28, 0.06], [0.28, 0.09], [0.22, 0.09]]
""",
}


FAR_TARGETS = ((-0.138, 0.844), (-0.275, 0.874))  # r 0.855 m, 0.916 m


def pull_reach_m(tool_ref) -> float:
    """The oracle: how far from the base the tool's true outline can still
    pull a target in (the evaluation's)."""
    from tbas_drake.experiments.scoring.outcome import tool_pull_reach_m
    from tbas_drake.world.tools import load_tool

    return tool_pull_reach_m(load_tool(tool_ref))


def run_one(spec):
    from tbas_drake.experiments.episode import run_episode
    from tbas_drake.experiments.scenario import load_scenario
    from tbas_drake.world.tools import load_tool

    tool_ref, target, baseline, label = spec
    scenario = load_scenario()
    scenario.time_limit_s = 120.0
    if target is None:
        scenario.target.present = False
    else:
        scenario.target.position_W = list(target)
    result = run_episode(scenario, tool=load_tool(tool_ref),
                         use_localization=not baseline)
    r = result.record
    row = {"label": label, "tool": r["tool"], "target": target,
           "mode": "baseline" if baseline else "tbas",
           "outcome": r["outcome"], "actions": r["actions"],
           "sim_time_s": r["sim_time_s"], "wall_time_s": r["wall_time_s"]}
    if label == "far":
        import math

        reach = pull_reach_m(tool_ref)
        row["pull_reach_m"] = reach
        row["expected"] = ("retrieved" if math.hypot(*target) <= reach
                           else "not_found")
    return row


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--quick", action="store_true",
                        help="TBAS only, the four paper tools")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp())
    files = {}
    for name, text in UNSEEN.items():
        files[name] = str(folder / f"{name}.yaml")
        Path(files[name]).write_text(text)
    default = (0.05, 0.78)
    specs = [(t, default, False, "default") for t in ("T", "F", "branch",
                                                     "cloud")]
    if not args.quick:
        specs += [(t, default, True, "default") for t in ("T", "F", "branch",
                                                         "cloud")]
        specs += [(files["hook"], (-0.2, 0.7), False, "unseen"),
                  (files["rake"], (0.2, 0.85), False, "unseen"),
                  ("T", None, False, "no target")]
        specs += [(t, far, False, "far") for far in FAR_TARGETS
                  for t in ("T", "F", "branch", "cloud")]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.workers, mp_context=context) as pool:
        results = []
        for row in pool.map(run_one, specs):
            print(f"{row['tool']:>7} {row['mode']:>8} {row['label']:>9} "
                  f"target {row['target']}: {row['outcome']}, "
                  f"{row['actions']} actions, {row['sim_time_s']:.1f} s sim, "
                  f"{row['wall_time_s']:.0f} s wall"
                  + (f" (pull reach {row['pull_reach_m']:.3f} m: expected "
                     f"{row['expected']})" if "expected" in row else ""),
                  flush=True)
            results.append(row)
    out = Path(__file__).resolve().parent / "out"
    out.mkdir(exist_ok=True)
    (out / "retrieval.json").write_text(json.dumps(results, indent=2))
    print("\ntool    | TBAS: outcome, actions, sim s | baseline: outcome, "
          "actions, sim s")
    for tool in ("T", "F", "branch", "cloud"):
        rows = {r["mode"]: r for r in results
                if r["tool"] == tool and r["label"] == "default"}
        cells = []
        for mode in ("tbas", "baseline"):
            r = rows.get(mode)
            cells.append("-" if r is None else
                         f"{r['outcome']}, {r['actions']}, "
                         f"{r['sim_time_s']:.1f}")
        print(f"{tool:7} | {cells[0]:29} | {cells[1]}")


if __name__ == "__main__":
    main()
