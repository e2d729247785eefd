"""The paper's Fig. 6, 7 and 8 as committed in docs/results/: the default
episode (the default scenario, its seed) with each tool, and the
contingency check with the distractor in step with the hand
(models/scenarios/in_step_distractor.yaml, tool T).

    .venv/bin/python benchmarks/paper_figures.py [--jobs 2] [--out DIR]
                                                 [--tools T F branch cloud]

Writes into DIR (default docs/results/):
  fig6.png          the contingency check, tool T: the default scenario and
                    the in-step distractor side by side
  fig6_<tool>.png   the contingency check of each tool's episode
  fig7_<tool>.png   each tool's actions over the scene
  fig8.png          the likelihood, one row per tool
Prints one line per run. Bad input (an unknown tool or option, --jobs
below 1, an out path that cannot be written) is one line on stderr and
exit 2, before any run; the figures are written only once every run is
done, each whole.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import multiprocessing
import os
from pathlib import Path
import shutil
import sys
import tempfile

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO / "docs" / "results"
DEFAULT_TOOLS = ("T", "F", "branch", "cloud")
IN_STEP_SCENARIO = REPO / "models" / "scenarios" / "in_step_distractor.yaml"
IN_STEP_TOOL = "T"
EXIT_BAD_INPUT = 2


def run_tool_episode(tool: str):
    """The default episode with `tool`: its figures' data."""
    from tbas_drake.experiments.episode import NO_FRAMES_HZ, run_episode
    from tbas_drake.experiments.figure_data import episode_figure_data
    from tbas_drake.experiments.scenario import load_scenario

    scenario = load_scenario()
    scenario.tool = tool
    result = run_episode(scenario, frame_rate_hz=NO_FRAMES_HZ)
    return episode_figure_data(result, scenario)


def run_in_step_swing(tool: str):
    """The swing and assimilation with the in-step distractor."""
    from tbas_drake.experiments.episode import run_perception_swing
    from tbas_drake.experiments.figure_data import episode_figure_data
    from tbas_drake.experiments.scenario import load_scenario
    from tbas_drake.world.tools import load_tool

    scenario = load_scenario(str(IN_STEP_SCENARIO))
    run = run_perception_swing(scenario, load_tool(tool))
    return episode_figure_data(run.result, scenario)


def _run(job):
    kind, tool = job
    return (run_tool_episode if kind == "episode" else run_in_step_swing)(
        tool)


def _bad_input(args) -> str | None:
    from tbas_drake.world.tools import builtin_tool_names

    known = builtin_tool_names()
    unknown = [t for t in args.tools if t not in known]
    if unknown:
        return (f"paper_figures: unknown tool {unknown[0]!r} (built in: "
                f"{', '.join(known)})")
    if args.jobs < 1:
        return f"paper_figures: --jobs {args.jobs}: need at least 1"
    if args.out.exists() and not args.out.is_dir():
        return f"paper_figures: --out {args.out} is not a directory"
    existing = next(p for p in (args.out, *args.out.parents) if p.exists())
    if not existing.is_dir() or not os.access(existing, os.W_OK):
        return f"paper_figures: --out {args.out} cannot be written"
    return None


class _Parser(argparse.ArgumentParser):
    """A bad option is one line on stderr and exit 2."""

    def error(self, message):
        print(f"paper_figures: {message}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def write_figures(episodes: list, in_step, out: Path) -> list[Path]:
    """Draws every figure into a temporary directory beside `out`, then
    moves them into `out`."""
    from tbas_drake.experiments.figures_likelihood import (
        likelihood_grid_figure,
    )
    from tbas_drake.experiments.figures_paths import tool_paths_figure
    from tbas_drake.experiments.figures_perception import (
        contingency_cases_figure,
    )

    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out, prefix=".paper_figures."))
    try:
        for data in episodes:
            contingency_cases_figure(
                [(f"tool {data.tool}, default scenario", data)],
                staging / f"fig6_{data.tool}.png")
            tool_paths_figure(data, staging / f"fig7_{data.tool}.png")
        pair = [d for d in episodes if d.tool == IN_STEP_TOOL][:1]
        until = in_step.in_step_until_s
        contingency_cases_figure(
            [(f"tool {d.tool}, default scenario", d) for d in pair]
            + [(f"tool {in_step.tool}, the distractor in step with the hand "
                f"until {until:g} s", in_step)], staging / "fig6.png")
        likelihood_grid_figure(episodes, staging / "fig8.png")
        written = []
        for item in sorted(staging.iterdir()):
            target = out / item.name
            item.replace(target)
            written.append(target)
        return written
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def main(argv=None) -> int:
    parser = _Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--tools", nargs="+", default=list(DEFAULT_TOOLS))
    args = parser.parse_args(argv)
    problem = _bad_input(args)
    if problem:
        print(problem, file=sys.stderr)
        return EXIT_BAD_INPUT
    jobs = [("episode", t) for t in args.tools] + [("in_step", IN_STEP_TOOL)]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.jobs, mp_context=context) as pool:
        results = list(pool.map(_run, jobs))
    for (kind, tool), data in zip(jobs, results):
        ends = sum(m.action_index is not None
                   for m in data.likelihood_moments)
        print(f"{kind:>8} {tool:>7}: outcome {data.outcome}, "
              f"{len(data.actions)} actions "
              f"({', '.join(a.kind.value for a in data.actions)}), "
              f"{len(data.likelihood_moments)} likelihood moments "
              f"({ends} action ends), objects {data.object_names}",
              flush=True)
    for path in write_figures(results[:-1], results[-1], args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
