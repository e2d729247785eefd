"""Blind retrieval per tool with three planners side by side: the adaptive
planner (the default), the drag-only planner it replaced (kept as an
option: `retrieval_planner: {strategy: drag}` in the scenario) and the
innate baseline (`tbas run --baseline`: no contact localisation, no
memory, rake pulls over the hidden region). For each tool and planner:
success (the outcome right against ground truth, the evaluation's
scoring) and the simulated time (median).

The default cases: the four paper tools (T, F, branch, cloud) × the
default target (0.05, 0.78) and two seeded random targets under the
screen (target seed 1: (0.007, 0.643), and (0.27, 0.885), beyond the
pull reach of all but the branch, where not_found is right), seed 0, no
no-target case: 12 episodes per planner, 36 in all. With --jobs 2 on 2
cores shared with other work (load 5.5) the adaptive planner's 12 took 11
minutes and the baseline's 23 (its episodes run to the time bound);
`--targets 0` (the default target alone) takes a third of that.

    .venv/bin/python benchmarks/retrieval.py [--jobs 2]
        [--planners adaptive drag baseline] [--tools T F branch cloud]
        [--targets 2] [--no-target-cases 0] [--out DIR]

Each planner is one evaluation (tbas_drake.experiments.evaluation),
written under OUT/<planner>/ (default benchmarks/out/retrieval) and
resumed from there when run again. Prints the per-tool table; the last
line is one JSON object (`per_tool`: tool → planner → success_rate,
scored_episodes, right, sim_time_s_median, episodes, errors; `overall`
the same per planner; `cases`).
"""

import argparse
import dataclasses as dc
import json
from pathlib import Path
import sys

from tbas_drake.experiments.evaluation.plan import make_plan, random_targets

DEFAULT_TOOLS = ("T", "F", "branch", "cloud")
DEFAULT_TARGET = (0.05, 0.78)  # the default scenario's
DEFAULT_RANDOM_TARGETS = 2
# The README's evaluation draws its random targets with this seed.
TARGET_SEED = 1
DEFAULT_JOBS = 2
DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "retrieval"
EXIT_BAD_INPUT = 2
NO_VALUE = "–"


@dc.dataclass(frozen=True)
class Planner:
    """A way to retrieve: the scenario settings it needs (module name →
    settings, written as the planner's scenario file) and whether the
    robot localises contacts and keeps the memory (False: the baseline)."""

    name: str
    settings: dict = dc.field(default_factory=dict)
    use_localization: bool = True


PLANNERS = {
    "adaptive": Planner("adaptive"),
    "drag": Planner("drag", {"retrieval_planner": {"strategy": "drag"}}),
    "baseline": Planner("baseline", use_localization=False),
}


def scenario_file(planner: Planner, folder: Path) -> str | None:
    """The planner's scenario file in `folder` (JSON, which is YAML), or
    None where it sets nothing (the default scenario)."""
    if not planner.settings:
        return None
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "scenario.yaml"
    path.write_text(json.dumps(planner.settings, indent=2) + "\n")
    return str(path)


def planner_plan(planner: Planner, tools, targets, folder: Path, *,
                 no_target_cases: int = 0) -> list:
    """The evaluation plan of one planner: tools × targets (seed 0) and
    `no_target_cases` no-target episodes per tool."""
    return make_plan(tools, targets=targets, no_target_cases=no_target_cases,
                     use_localization=planner.use_localization,
                     scenario=scenario_file(planner, folder))


def _cell(group: dict | None) -> dict | None:
    if group is None:
        return None
    rate, scored = group["success_rate"], group["scored_episodes"]
    return {
        "success_rate": rate,
        "scored_episodes": scored,
        "right": None if rate is None else round(rate * scored),
        "sim_time_s_median": group["sim_time_s_median"],
        "episodes": group["episodes"],
        "errors": group["errors"],
    }


def comparison(summaries: dict) -> dict:
    """From each planner's evaluation summary (planner → summary), the
    table's figures: per tool, per planner, and overall per planner."""
    tools = []
    for summary in summaries.values():
        tools += [t for t in summary["per_tool"] if t not in tools]
    return {
        "per_tool": {
            tool: {name: _cell(summary["per_tool"].get(tool))
                   for name, summary in summaries.items()}
            for tool in tools
        },
        "overall": {name: _cell(summary)
                    for name, summary in summaries.items()},
    }


def _show(cell: dict | None) -> str:
    if cell is None:
        return NO_VALUE
    rate, sim = cell["success_rate"], cell["sim_time_s_median"]
    success = (NO_VALUE if rate is None else
               f"{cell['right']}/{cell['scored_episodes']} {rate:.0%}")
    return f"{success}, {NO_VALUE if sim is None else f'{sim:.1f}'} s"


def format_comparison(figures: dict) -> str:
    """The table: one row per tool (and `all`), per planner its success
    (right of scored, and the rate) and median simulated time."""
    planners = list(figures["overall"])
    rows = list(figures["per_tool"].items()) + [("all", figures["overall"])]
    lines = ["| tool | " + " | ".join(
        f"{name}: success, sim time" for name in planners) + " |",
        "|---" * (len(planners) + 1) + "|"]
    lines += [f"| {tool} | " + " | ".join(_show(cells.get(name))
                                          for name in planners) + " |"
              for tool, cells in rows]
    return "\n".join(lines)


def _arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", "--workers", type=int, default=DEFAULT_JOBS,
                        help=f"worker processes (default {DEFAULT_JOBS})")
    parser.add_argument("--planners", nargs="+", choices=list(PLANNERS),
                        default=list(PLANNERS))
    parser.add_argument("--tools", nargs="+", default=list(DEFAULT_TOOLS))
    parser.add_argument("--targets", type=int, default=DEFAULT_RANDOM_TARGETS,
                        help="seeded random targets beside the default one "
                        f"(default {DEFAULT_RANDOM_TARGETS})")
    parser.add_argument("--no-target-cases", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--quiet", action="store_true")
    return parser.parse_args(argv)


def _tool_refs(tools) -> list[str]:
    """Tool files travel to the workers by path: made absolute."""
    return [str(Path(t).resolve()) if Path(t).suffix in (".yaml", ".yml")
            else t for t in tools]


def _checked_plan(planner: Planner, tools, targets, folder: Path,
                  no_target_cases: int) -> list:
    """The planner's plan, every episode's scenario checked before any
    runs: a planner setting this code does not know is refused here, and
    the scenario file written for it removed again."""
    from tbas_drake.experiments.evaluation.plan import scenario_for

    plan = planner_plan(planner, tools, targets, folder,
                        no_target_cases=no_target_cases)
    try:
        for spec in plan:
            scenario_for(spec)
    except Exception:
        if plan and plan[0].scenario is not None:
            Path(plan[0].scenario).unlink()
            if not any(folder.iterdir()):
                folder.rmdir()
        raise
    return plan


def main(argv=None) -> int:
    from tbas_drake.experiments.evaluation.run import run_evaluation
    from tbas_drake.world.scenario import ScenarioError
    from tbas_drake.world.tools import ToolFileError

    args = _arguments(argv)
    targets = [DEFAULT_TARGET] + random_targets(args.targets, TARGET_SEED)
    tools = _tool_refs(args.tools)
    fresh = not args.out.exists()
    try:
        plans = {name: _checked_plan(PLANNERS[name], tools, targets,
                                     args.out / name, args.no_target_cases)
                 for name in args.planners}
    except (ScenarioError, ToolFileError, ValueError) as e:
        first = str(e).strip().splitlines()[0]
        print(f"benchmarks/retrieval.py: {first}", file=sys.stderr)
        if fresh and args.out.is_dir() and not any(args.out.iterdir()):
            args.out.rmdir()  # made by the plan: nothing is left
        return EXIT_BAD_INPUT
    summaries = {}
    for name, plan in plans.items():
        if not args.quiet:
            print(f"{name}: {len(plan)} episodes in {args.out / name}",
                  flush=True)
        summaries[name] = run_evaluation(plan, args.out / name,
                                         workers=args.jobs,
                                         progress=not args.quiet)
    figures = comparison(summaries)
    print(format_comparison(figures))
    figures["cases"] = {"tools": tools,
                        "targets": [list(t) for t in targets],
                        "no_target_cases": args.no_target_cases}
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
