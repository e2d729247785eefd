"""What Python's cyclic garbage collector costs a default episode: the
episode as it runs (run_episode's `simulation_gc`: the objects alive before
the simulation frozen out of the collector's scans, a first-generation pass
every 50 000 allocations) against Python's defaults (every 700), the two
interleaved in each repeat (this machine drifts), in one process.

    .venv/bin/python benchmarks/gc_cost.py [--scenario F] [--repeats 3]

Prints each run's process CPU and simulation wall time; the last line is
one JSON object with the medians per variant and `cpu_saving`, the median
of the repeats' own (default − tuned) / default CPU. The records of the
two variants must agree (the collector does not change the physics): the
script says if they do not.
"""

import argparse
import contextlib
import json
from pathlib import Path
import statistics
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tbas_drake.experiments import episode  # noqa: E402
from tbas_drake.experiments.scenario import load_scenario  # noqa: E402
from tbas_drake.world.tools import load_tool  # noqa: E402

_TUNED = episode.simulation_gc
# Python's defaults: nothing frozen, the collector's own thresholds.
VARIANTS = {"python_default": contextlib.nullcontext, "tuned": _TUNED}
VOLATILE = {"wall_time_s"}


def _run(scenario, tool, variant: str) -> tuple[float, dict]:
    episode.simulation_gc = VARIANTS[variant]
    try:
        start = time.process_time()
        record = episode.run_episode(scenario, tool=tool).record
        return time.process_time() - start, record
    finally:
        episode.simulation_gc = _TUNED


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=None)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    tool = load_tool(scenario.tool)
    cpu = {name: [] for name in VARIANTS}
    wall = {name: [] for name in VARIANTS}
    records = {}
    for k in range(args.repeats):
        for name in VARIANTS:
            cpu_s, record = _run(scenario, tool, name)
            cpu[name].append(cpu_s)
            wall[name].append(record["wall_time_s"])
            records[name] = {key: value for key, value in record.items()
                             if key not in VOLATILE}
            print(f"run {k} {name}: {cpu_s:.2f} s CPU, "
                  f"{record['wall_time_s']:.2f} s wall, "
                  f"{record['sim_time_s']:.2f} s simulated, "
                  f"{record['outcome']}", flush=True)
    same = json.dumps(records["python_default"], sort_keys=True,
                      default=str) == json.dumps(records["tuned"],
                                                 sort_keys=True, default=str)
    if not same:
        print("the two variants' records differ", flush=True)
    saving = statistics.median(
        (d - t) / d for d, t in zip(cpu["python_default"], cpu["tuned"]))
    print(json.dumps({
        "cpu_s": {name: round(statistics.median(v), 3)
                  for name, v in cpu.items()},
        "wall_s": {name: round(statistics.median(v), 3)
                   for name, v in wall.items()},
        "cpu_saving": round(saving, 3),
        "records_identical": same,
        "repeats": args.repeats,
    }))


if __name__ == "__main__":
    main()
