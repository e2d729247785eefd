"""Faults survived: whole blind-retrieval episodes with the T tool under each
sensor or world fault of models/scenarios/faults/, a few seeds each, next
to the fault-free default scenario.

    .venv/bin/python benchmarks/faults.py [--workers 2] [--seeds 3]
        [--faults wrench_bias pixel_noise ...]

Prints one line per episode and a table (fault, episodes, success rate,
median actions, median simulated time, plus the median inertia and body
schema errors); writes benchmarks/out/faults.json. Success is outcome
"retrieved" (the default target lies within the T's reach). Each episode
takes 20-60 s of wall time; with 2 workers and 3 seeds the whole run takes
about 10-15 minutes.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import multiprocessing
from pathlib import Path
import statistics

ROOT = Path(__file__).resolve().parent.parent
FAULTS_DIR = ROOT / "models" / "scenarios" / "faults"
FAULTS = (
    "wrench_noise_x3",
    "wrench_bias",
    "wrench_drift_fast",
    "dropped_frames",
    "pixel_noise",
    "in_step_distractor",
    "heavy_target",
    "tool_out_of_view",
)


def run_one(spec):
    """One episode in a worker: (fault, seed) -> a short row."""
    from tbas_drake.experiments.episode import run_episode
    from tbas_drake.experiments.scenario import load_scenario

    fault, seed = spec
    path = None if fault == "none" else FAULTS_DIR / f"{fault}.yaml"
    scenario = load_scenario(path)
    scenario.tool = "T"
    scenario.seed = seed
    record = run_episode(scenario, mode="run").record
    rel = (record.get("inertia") or {}).get("rel_error") or {}
    return {
        "fault": fault,
        "seed": seed,
        "outcome": record["outcome"],
        "message": record.get("message"),
        "actions": record["actions"],
        "sim_time_s": record["sim_time_s"],
        "wall_time_s": record["wall_time_s"],
        "detected": (record.get("contingency") or {}).get("tool_detected"),
        "iou_truth": (record.get("body_schema") or {}).get("iou_truth"),
        "izz_rel_error": rel.get("izz"),
        "mass_rel_error": rel.get("mass"),
    }


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def _cell(value, spec):
    return "-" if value is None else format(value, spec)


def table(rows, faults) -> str:
    lines = [
        "| fault | episodes | success rate | median actions | median sim "
        "time (s) | errors | median mass rel. err. | median IoU |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for fault in faults:
        mine = [r for r in rows if r["fault"] == fault]
        if not mine:
            continue
        success = sum(r["outcome"] == "retrieved" for r in mine) / len(mine)
        errors = sum(r["outcome"] == "error" for r in mine)
        lines.append(
            f"| {fault} | {len(mine)} | {success:.0%} | "
            f"{_cell(_median(r['actions'] for r in mine), '.1f')} | "
            f"{_cell(_median(r['sim_time_s'] for r in mine), '.1f')} | "
            f"{errors} | "
            f"{_cell(_median(r['mass_rel_error'] for r in mine), '.3f')} | "
            f"{_cell(_median(r['iou_truth'] for r in mine), '.2f')} |"
        )
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument(
        "--faults", nargs="+", default=list(FAULTS), choices=FAULTS
    )
    parser.add_argument(
        "--no-reference",
        action="store_true",
        help="skip the fault-free default scenario",
    )
    args = parser.parse_args()
    faults = ([] if args.no_reference else ["none"]) + list(args.faults)
    specs = [(fault, seed) for fault in faults for seed in range(args.seeds)]
    context = multiprocessing.get_context("spawn")
    rows = []
    with ProcessPoolExecutor(args.workers, mp_context=context) as pool:
        for row in pool.map(run_one, specs):
            print(
                f"{row['fault']:>19} seed {row['seed']}: {row['outcome']}"
                f", {row['actions']} actions, {row['sim_time_s']:.1f} s "
                f"sim, {row['wall_time_s']:.0f} s wall"
                + (f" ({row['message']})" if row["message"] else ""),
                flush=True,
            )
            rows.append(row)
    out = Path(__file__).resolve().parent / "out"
    out.mkdir(exist_ok=True)
    (out / "faults.json").write_text(json.dumps(rows, indent=2) + "\n")
    print()
    print(table(rows, faults))


if __name__ == "__main__":
    main()
