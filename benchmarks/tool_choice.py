"""Choosing a tool from the table. The robot starts bare-handed beside
the rack (the paper's T, F, branch and cloud in the default layout, the
order they are laid in, and so their places, shuffled per target) and
takes the object whose outline it scores best; against it, the robot
handed the T (welded), and the robot holding the T as a rack object with
the others on the table (it may put the T down and take another: a
swap), on the same targets: the default one, two beyond the T's pull
reach ((0.023, 0.894), (0.27, 0.885)) and seeded random targets under the
screen (target seed 1).

    .venv/bin/python benchmarks/tool_choice.py [--targets 4] [--jobs 2]
        [--out DIR]

Each episode is scored against ground truth as the evaluation scores it
(experiments/scoring/outcome.py): the right outcome is "retrieved" where
some tool on the table (held at its file's grip, the oracle's pull reach)
can pull the target in, "not_found" beyond. Prints a row per target; the
last line is one JSON object: `success_rate` (rack), `fixed_tool_success_
rate` (the T), `first_choice_right` (over targets beyond the T's reach:
the object first taken can pull the target in, by the oracle),
`first_choice` (the objects taken, counted), `retrieved` and
`fixed_tool_retrieved` (targets truly brought out), `swap_success_rate`
and `swap_retrieved` (the robot holding the T), `swaps` (episodes that put
a tool down), `release_mass_error` (the worst, over the check swings
after a release, of the bare hand's estimated held mass as a share of the
hand's), `release_tracking_ratio` (the worst, over joints and check
swings, of the check swing's rms tracking error over a bare-armed
swing's), `swap_time_s` (median, from the decision to swap to the next
tool's polygon and inertia in the body schema), `episodes`, `errors`.
"""

import argparse
import json
import math
from pathlib import Path
import random
import sys

from tbas_drake.experiments.evaluation.plan import EpisodeSpec, random_targets

# The paper's four tools (the I is the T's stem alone).
RACK_TOOLS = ("T", "F", "branch", "cloud")
FIXED_TOOL = "T"
DEFAULT_TARGET = (0.05, 0.78)
# Beyond the T's pull reach, within the F's and the branch's (the
# evaluation's known cases).
FAR_TARGETS = ((0.023, 0.894), (0.27, 0.885))
TARGET_SEED = 1
DEFAULT_RANDOM_TARGETS = 4
DEFAULT_JOBS = 2
DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "tool_choice"
RACK_LABEL = "rack"
SWAP_LABEL = "holdT"
ASSIMILATED_EVENT = "tool polygon and inertia in the body schema"
EXIT_BAD_INPUT = 2


def _arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--targets", type=int, default=DEFAULT_RANDOM_TARGETS,
                        help="seeded random targets beside the default and "
                        f"far ones (default {DEFAULT_RANDOM_TARGETS})")
    parser.add_argument("--jobs", "--workers", type=int, default=DEFAULT_JOBS)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--quiet", action="store_true")
    return parser.parse_args(argv)


def rack_scenario_file(order, folder: Path, holding: str | None = None
                       ) -> str:
    """A scenario with the rack laid out in `order` (the hand empty, or
    `holding` one of them from the start)."""
    from tbas_drake.experiments.cli import rack_for
    from tbas_drake.experiments.scenario import load_scenario

    scenario = load_scenario()
    rack = rack_for(scenario, list(order), holding)
    folder.mkdir(parents=True, exist_ok=True)
    name = "rack_" + "_".join(order) + (f"_holding_{holding}" if holding
                                        else "")
    path = folder / f"{name}.yaml"
    path.write_text(json.dumps({
        "tool": None,
        "distractor": {"center_W": list(scenario.distractor.center_W)},
        "rack": [{"tool": item.tool, "pose_W": list(item.pose_W),
                  "in_hand": item.in_hand} for item in rack]},
        indent=2) + "\n")
    return str(path)


def plan_cases(targets, folder: Path) -> list[EpisodeSpec]:
    """Per target: the rack episode (its own shuffle) and the fixed T's."""
    plan = []
    shuffle = random.Random(TARGET_SEED)
    for target in targets:
        order = list(RACK_TOOLS)
        shuffle.shuffle(order)
        plan.append(EpisodeSpec(
            tool=RACK_LABEL, target_W=tuple(target), seed=0,
            scenario=rack_scenario_file(order, folder / "scenarios"),
            overrides=(("tool", None),), tool_label=RACK_LABEL))
        plan.append(EpisodeSpec(tool=FIXED_TOOL, target_W=tuple(target),
                                seed=0))
        plan.append(EpisodeSpec(
            tool=SWAP_LABEL, target_W=tuple(target), seed=0,
            scenario=rack_scenario_file(order, folder / "scenarios",
                                        holding=FIXED_TOOL),
            overrides=(("tool", None),), tool_label=SWAP_LABEL))
    return plan


def oracle_reaches() -> dict:
    """The scoring's pull reach: the T's, and the rack's best tool's."""
    from tbas_drake.experiments.payload import load_carryable_tool
    from tbas_drake.experiments.scoring.outcome import tool_pull_reach_m

    per_tool = {name: tool_pull_reach_m(load_carryable_tool(name))
                for name in RACK_TOOLS}
    return {"per_tool": per_tool, RACK_LABEL: max(per_tool.values()),
            FIXED_TOOL: per_tool[FIXED_TOOL]}


def _rate(records) -> float | None:
    scored = [r for r in records if r.get("outcome") != "error"]
    return (None if not scored else
            sum(bool(r["success"]) for r in scored) / len(scored))


def swap_time_s(record) -> float | None:
    """From the decision to swap (the second grasp's choice) to the next
    tool's polygon and inertia in the body schema; None without a swap."""
    tools = record.get("tools") or []
    if len(tools) < 2 or not tools[1].get("choice"):
        return None
    decided = tools[1]["choice"]["t_s"]
    learned = [e["t_s"] for e in record.get("events") or []
               if e["event"] == ASSIMILATED_EVENT
               and e["t_s"] > tools[1]["t_grasp_s"]]
    return round(learned[0] - decided, 2) if learned else None


def bare_swing_tracking() -> list[float]:
    """The rms tracking of a bare-armed swing (an identify episode with
    the hand empty), per joint."""
    from tbas_drake.experiments.episode import run_episode, swing_tracking_rms
    from tbas_drake.experiments.scenario import load_scenario

    scenario = load_scenario()
    scenario.tool = None
    result = run_episode(scenario, empty_hand=True, mode="identify",
                         frame_rate_hz=0.0)
    return swing_tracking_rms(result.handles, result.log,
                              result.handles.swing)


def _swap_figures(swapping: list, bare_rms) -> dict:
    checks = [c for r in swapping for c in r.get("release_checks") or []]
    errors = [c["release_mass_error"] for c in checks
              if c["release_mass_error"] is not None]
    ratios = [max(c / b for c, b in zip(check["tracking_rms_rad"], bare_rms))
              for check in checks if check.get("tracking_rms_rad")]
    times = sorted(t for t in map(swap_time_s, swapping) if t is not None)
    return {
        "swap_success_rate": _rate(swapping),
        "swap_retrieved": sum(bool(r.get("target_out")) for r in swapping),
        "swaps": sum(len(r.get("tools") or []) > 1 for r in swapping),
        "release_mass_error": max(errors) if errors else None,
        "release_tracking_ratio": round(max(ratios), 3) if ratios else None,
        "swap_time_s": times[len(times) // 2] if times else None,
    }


def figures(plan, records: dict, reaches: dict, bare_rms) -> dict:
    rack = [records[s.episode_id] for s in plan if s.tool == RACK_LABEL]
    fixed = [records[s.episode_id] for s in plan if s.tool == FIXED_TOOL]
    swapping = [records[s.episode_id] for s in plan if s.tool == SWAP_LABEL]
    far, right, taken = 0, 0, {}
    for spec, record in ((s, records[s.episode_id]) for s in plan
                         if s.tool == RACK_LABEL):
        tools = record.get("tools") or []
        first = tools[0]["object"] if tools else None
        taken[str(first)] = taken.get(str(first), 0) + 1
        if math.hypot(*spec.target_W) > reaches[FIXED_TOOL]:
            far += 1
            right += bool(first) and math.hypot(*spec.target_W) <= (
                reaches["per_tool"][first])
    return {
        "success_rate": _rate(rack),
        "fixed_tool_success_rate": _rate(fixed),
        # Targets truly brought out (ground truth), of all.
        "retrieved": sum(bool(r.get("target_out")) for r in rack),
        "fixed_tool_retrieved": sum(bool(r.get("target_out"))
                                    for r in fixed),
        "targets": len(rack),
        "first_choice_right": None if not far else right / far,
        "far_targets": far,
        "first_choice": taken,
        **_swap_figures(swapping, bare_rms),
        "episodes": len(rack) + len(fixed) + len(swapping),
        "errors": sum(r.get("outcome") == "error"
                      for r in rack + fixed + swapping),
    }


def main(argv=None) -> int:
    from tbas_drake.experiments.evaluation.run import (
        record_path,
        run_evaluation,
    )

    args = _arguments(argv)
    if args.targets < 0 or args.jobs < 1:
        print("benchmarks/tool_choice.py: --targets must be >= 0 and --jobs "
              ">= 1", file=sys.stderr)
        return EXIT_BAD_INPUT
    targets = list(dict.fromkeys(  # in order, each once
        [DEFAULT_TARGET] + list(FAR_TARGETS)
        + random_targets(args.targets, TARGET_SEED)))
    plan = plan_cases(targets, args.out)
    reaches = oracle_reaches()
    run_evaluation(plan, args.out, workers=args.jobs, progress=not args.quiet,
                   plots=False, reaches={RACK_LABEL: reaches[RACK_LABEL],
                                         FIXED_TOOL: reaches[FIXED_TOOL],
                                         SWAP_LABEL: reaches[RACK_LABEL]})
    records = {s.episode_id: json.loads(
        record_path(args.out, s).read_text())
        for s in plan}
    for spec in plan:
        r = records[spec.episode_id]
        held = "+".join(t["object"] for t in r.get("tools") or []) or "–"
        print(f"{spec.label:>5} target {spec.target_W}: {r['outcome']:>9} "
              f"({'right' if r.get('success') else 'wrong'}), held {held}, "
              f"{r.get('sim_time_s', 0):.1f} s")
    bare_rms = bare_swing_tracking()
    print(f"bare swing tracking rms (rad): {bare_rms}")
    print(json.dumps(figures(plan, records, reaches, bare_rms)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
