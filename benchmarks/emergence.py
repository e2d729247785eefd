"""Where each tool's own way of retrieving emerges: the paper's four tools
on the same hidden targets, through the same planner, memory and choice,
over a grid of the world's physics (the target's mass and friction), and
per world and tool

- `single_shot_rate`: of the episodes whose target the tool can bring
  out (the evaluation's reach oracle), those where, after the first felt
  contact, one strike and nothing else but looks brought it out;
- `quasi_grasp_rate`: of those, the ones retrieved while Drake's
  contacts held the target against the tool on two sides for at least
  QUASI_GRASP_S in all during a pull (`target_held_two_sided_s`);
- `caged_rate`: the same, held between two faces of the tool
  (`target_caged_s`: touching one, another within 1 mm on the far side,
  by Drake's signed distances; a target resting on the branch's stem
  between its prongs would touch the stem alone, 0.5 mm from each);
- the action mix, and the time from the first contact to the retrieval
  (median, with a 95 % bootstrap interval);
- success, targets tipped and off the table.

Rates carry Wilson 95 % intervals. Each world is one `tbas evaluate` run
(its records under OUT/<world>/); a run that stopped resumes.

    .venv/bin/python benchmarks/emergence.py [--masses 0.2 1.0]
        [--frictions 0.3] [--targets 6] [--target-seed 1] [--seeds 1]
        [--workers 2] [--out benchmarks/out/emergence]

Writes OUT/emergence.json and emergence.png; the last line is one JSON
object (the default world's figures per tool, and every world's).
"""

import argparse
import json
from pathlib import Path
import subprocess
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tbas_drake.experiments.evaluation.actions import (  # noqa: E402
    action_counts,
    action_log_of,
    contact_to_retrieval_s,
    first_contact_s,
)
from tbas_drake.experiments.evaluation.intervals import (  # noqa: E402
    bootstrap_median,
    wilson,
)

OUT = Path(__file__).resolve().parent / "out" / "emergence"
TOOLS = ("T", "F", "branch", "cloud")
# models/scenarios/default.yaml's target.
DEFAULT_WORLD = (0.2, 0.3)
# A pull carries the target held on two sides this long in all, at least.
QUASI_GRASP_S = 0.5


def single_shot(record: dict) -> bool:
    """Retrieved, and after the action in which the first contact was
    felt, exactly one strike and no other action but looks."""
    log = action_log_of(record) or []
    first = first_contact_s(record)
    if record.get("outcome") != "retrieved" or first is None:
        return False
    after = [a for a in log if float(a.get("t_start_s", -1.0)) >= first]
    kinds = [a.get("kind") for a in after if a.get("kind") != "look"]
    return kinds == ["strike"]


def held_during_pulls_s(record: dict, key: str) -> float:
    """How long in all the record's `key` intervals overlap its pulls
    (`retrieve` actions)."""
    pulls = [(float(a["t_start_s"]), float(a["t_end_s"]))
             for a in action_log_of(record) or []
             if a.get("kind") == "retrieve" and a.get("t_end_s") is not None]
    held = 0.0
    for start, end in record.get(key) or []:
        for pull_start, pull_end in pulls:
            held += max(0.0, min(end, pull_end) - max(start, pull_start))
    return held


def quasi_grasp(record: dict) -> bool:
    """Retrieved, with the target touched on two sides at once for at
    least QUASI_GRASP_S during the pulls."""
    return record.get("outcome") == "retrieved" and held_during_pulls_s(
        record, "target_held_two_sided_s") >= QUASI_GRASP_S


def caged(record: dict) -> bool:
    """Retrieved, with the target held between two faces of the tool
    (touching one, another within 1 mm on the far side:
    experiments/caging.py) for at least QUASI_GRASP_S during the pulls."""
    return record.get("outcome") == "retrieved" and held_during_pulls_s(
        record, "target_caged_s") >= QUASI_GRASP_S


def _rate(flags) -> dict:
    flags = list(flags)
    n, k = len(flags), sum(bool(f) for f in flags)
    return {"rate": (k / n) if n else None, "n": n,
            "interval_95": wilson(k, n)}


def tool_figures(records: list[dict]) -> dict:
    """One tool's figures in one world (module docstring)."""
    reachable = [r for r in records if r.get("expected_outcome")
                 == "retrieved"]
    counts = {}
    for record in records:
        for kind, n in (action_counts(record) or {}).items():
            counts[kind] = counts.get(kind, 0) + n
    return {
        "episodes": len(records),
        "success": _rate(r.get("success") for r in records),
        "single_shot_rate": _rate(single_shot(r) for r in reachable),
        "quasi_grasp_rate": _rate(quasi_grasp(r) for r in reachable),
        "caged_rate": _rate(caged(r) for r in reachable),
        "action_mix": counts,
        "median_first_contact_to_retrieval_s": bootstrap_median(
            [contact_to_retrieval_s(r) for r in reachable]),
        "targets_tipped": sum(bool(r.get("target_tipped"))
                              for r in records),
        "targets_off_table": sum(bool(r.get("target_off_table"))
                                 for r in records),
    }


def run_world(mass_kg: float, friction: float, args) -> Path:
    """One world's evaluation (resumed where it stopped)."""
    out = args.out / f"m{mass_kg:g}_mu{friction:g}"
    out.mkdir(parents=True, exist_ok=True)
    scenario = out / "scenario.yaml"
    scenario.write_text(
        f"target: {{mass_kg: {mass_kg!r}, friction: {friction!r}}}\n")
    command = [sys.executable, "-m", "tbas_drake.experiments.cli",
               "evaluate", "--tools", *args.tools,
               "--targets", str(args.targets),
               "--target-seed", str(args.target_seed),
               "--seeds", str(args.seeds), "--no-target-cases", "0",
               "--workers", str(args.workers), "--scenario", str(scenario),
               "--out", str(out), "--quiet"]
    print(f"world m {mass_kg:g} kg, μ {friction:g}: {out}", flush=True)
    subprocess.run(command, check=True)
    return out


def world_records(out: Path) -> list[dict]:
    return [json.loads(p.read_text())
            for p in sorted((out / "episodes").glob("*.json"))]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tools", nargs="+", default=list(TOOLS))
    parser.add_argument("--masses", nargs="+", type=float,
                        default=[0.2, 1.0])
    parser.add_argument("--frictions", nargs="+", type=float, default=[0.3])
    parser.add_argument("--worlds", nargs="+", metavar="MASS:FRICTION",
                        help="these worlds instead of the masses × "
                        "frictions grid")
    parser.add_argument("--targets", type=int, default=6)
    parser.add_argument("--target-seed", type=int, default=1)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    worlds = {}
    for mass, friction in _worlds(args):
        records = world_records(run_world(mass, friction, args))
        worlds[f"m{mass:g}_mu{friction:g}"] = {
            "target_mass_kg": mass, "target_friction": friction,
            "tools": {tool: tool_figures(
                [r for r in records if r.get("tool") == tool
                 or (r.get("spec") or {}).get("tool") == tool])
                for tool in args.tools}}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "emergence.json").write_text(json.dumps(worlds, indent=1))
    plot(worlds, args.tools, args.out / "emergence.png")
    default = worlds.get("m{:g}_mu{:g}".format(*DEFAULT_WORLD))
    summary = {"worlds": worlds}
    if default is not None:
        tools = default["tools"]
        summary.update(
            single_shot_rate={t: tools[t]["single_shot_rate"] for t in tools},
            median_first_contact_to_retrieval_s={
                t: tools[t]["median_first_contact_to_retrieval_s"]
                for t in tools},
            targets_tipped=sum(v["targets_tipped"] for v in tools.values()),
            targets_off_table=sum(v["targets_off_table"]
                                  for v in tools.values()),
            quasi_grasp_rate={t: tools[t]["quasi_grasp_rate"]
                              for t in tools},
            caged_rate={t: tools[t]["caged_rate"] for t in tools})
    print(json.dumps(summary))
    return 0


def _worlds(args) -> list[tuple[float, float]]:
    """(mass, friction) of each world to run: --worlds, or the grid."""
    if not args.worlds:
        return [(m, f) for m in args.masses for f in args.frictions]
    worlds = []
    for text in args.worlds:
        try:
            mass, friction = (float(v) for v in text.split(":"))
        except ValueError:
            print(f"emergence.py: a world is MASS:FRICTION, got {text!r}",
                  file=sys.stderr)
            sys.exit(2)
        worlds.append((mass, friction))
    return worlds


def plot(worlds: dict, tools, path: Path):
    """Per world, each tool's single-shot and held-between-two-faces
    rates with their Wilson intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(worlds)
    figures = (("single_shot_rate", "single-shot retrievals"),
               ("caged_rate", "held between two faces"))
    fig, axes = plt.subplots(1, len(figures), squeeze=False, figsize=(
        2 * (1.6 + 1.0 * len(names)), 3.4))
    width = 0.8 / len(tools)
    for ax, (key, title) in zip(axes[0], figures):
        for k, tool in enumerate(tools):
            rates, low, high = [], [], []
            for name in names:
                figure = worlds[name]["tools"][tool][key]
                rate = figure["rate"] or 0.0
                interval = figure["interval_95"] or (0.0, 0.0)
                rates.append(rate)
                low.append(max(0.0, rate - interval[0]))
                high.append(max(0.0, interval[1] - rate))
            x = np.arange(len(names)) + (k - (len(tools) - 1) / 2) * width
            ax.bar(x, rates, width, yerr=[low, high], capsize=2, label=tool)
        ax.set_xticks(np.arange(len(names)))
        ax.set_xticklabels([f"{worlds[n]['target_mass_kg']:g} kg\nμ "
                            f"{worlds[n]['target_friction']:g}"
                            for n in names], fontsize=8)
        ax.set_title(f"{title} (95 % Wilson)", fontsize=9)
        ax.set_ylim(0, 1)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
