"""Episodes per minute of `tbas evaluate`'s local engine with 1 and with 2
worker processes on the same small plan (identify episodes by default, so
the whole benchmark takes a couple of minutes), and their ratio (issue 8's
target: at least 1.7 on this 2-core machine). Each run starts its own pool
in a fresh directory, so worker start-up is part of the figure.

The machine's own ceiling is measured first: a fixed pure-Python workload
run in one process, then in two processes at once (spawned the same way).
On a virtual machine whose two vCPUs share one physical core's time that
ceiling is ~1.0 and no evaluation engine can reach 1.7; `efficiency` is the
episodes' ratio over the machine's.

    .venv/bin/python benchmarks/scaling.py [--seeds 2] [--mode identify]

The last line printed is a JSON object {"episodes": ..., "epm_1": ...,
"epm_2": ..., "ratio": ..., "machine_ratio": ..., "efficiency": ...,
"peak_rss_mb_max": ...}.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import multiprocessing
import os
from pathlib import Path
import platform
import tempfile
import time

from tbas_drake.experiments.evaluation.plan import BUILTIN_TOOLS, make_plan
from tbas_drake.experiments.evaluation.run import run_evaluation


def _burn(n: int = 40_000_000) -> float:
    start = time.perf_counter()
    total = 0
    for i in range(n):
        total += i
    return time.perf_counter() - start


def machine_ratio(processes: int = 2) -> float:
    """Throughput of `processes` concurrent CPU-bound processes over one."""
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=processes, mp_context=context) as pool:
        list(pool.map(_burn, [1000] * processes))  # start the workers
        one = pool.submit(_burn).result()
        many = max(pool.map(_burn, [40_000_000] * processes))
    return processes * one / many


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tools", nargs="+", default=list(BUILTIN_TOOLS))
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument(
        "--mode", choices=("run", "identify"), default="identify"
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="override time_limit_s (for --mode run)",
    )
    parser.add_argument("--baseline", action="store_true")
    parser.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    args = parser.parse_args()
    overrides = (
        {"time_limit_s": args.time_limit}
        if args.time_limit is not None
        else None
    )
    plan = make_plan(
        args.tools,
        random_targets_n=0,
        no_target_cases=1,
        seeds=args.seeds,
        mode=args.mode,
        use_localization=not args.baseline,
        overrides=overrides,
    )
    print(
        f"{len(plan)} {args.mode} episodes; {os.cpu_count()} cores; "
        f"{platform.processor() or platform.machine()}",
        flush=True,
    )
    ceiling = machine_ratio(max(args.workers))
    print(
        f"machine: {max(args.workers)} CPU-bound processes give "
        f"{ceiling:.2f}x one",
        flush=True,
    )
    rates, memory = {}, []
    with tempfile.TemporaryDirectory(prefix="tbas-scaling-") as tmp:
        for workers in args.workers:
            out = Path(tmp) / f"workers_{workers}"
            summary = run_evaluation(
                plan, out, workers=workers, progress=False, plots=False
            )
            throughput = summary["throughput"]
            rates[workers] = throughput["episodes_per_minute"]
            memory.append(summary["peak_rss_mb"]["max"])
            print(
                f"{workers} worker(s): {throughput['wall_s']:.1f} s wall, "
                f"{rates[workers]:.2f} episodes/min, errors "
                f"{summary['errors']}, peak RSS per worker "
                f"{summary['peak_rss_mb']['max']:.0f} MB",
                flush=True,
            )
    low, high = min(rates), max(rates)
    result = {
        "episodes": len(plan),
        "mode": args.mode,
        **{f"epm_{w}": rates[w] for w in rates},
        "ratio": rates[high] / rates[low],
        "machine_ratio": ceiling,
        "efficiency": rates[high] / rates[low] / ceiling,
        "peak_rss_mb_max": max(memory),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
