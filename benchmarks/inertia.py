"""Inertia identification and the body-schema extension of control, measured.

Prints (relative errors in %; COG error is |c_est − c_true| / |c_true|):
1. tool × wrist noise (off, ×1, ×3), 5 s swing, with the regressor's
   condition number and, for noise off, the hand_state-only alignment;
2. error against swing length (1, 2, 5 s), default noise, worst of seeds;
3. a constant sensor bias (all six components), bias model "auto" versus
   assuming the out-of-plane channels tared ("in_plane");
4. tool files the code has never seen (an L hook, a paddle, a crank),
   written here into a temporary directory;
5. joint tracking error over the swing with the tool held: the bare-arm
   model against the model extended with the identified tool.

    .venv/bin/python benchmarks/inertia.py [--jobs N] [--seeds N] \
        [--time-step 0.002]

`identification_figures()` returns the full swing's errors at one plant
step (for benchmarks/time_step.py).
"""

import argparse
from multiprocessing import Pool
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tbas_drake.experiments.identification import (  # noqa: E402
    body_schema_with,
    run_identification_swing,
)
from tbas_drake.experiments.scenario import (  # noqa: E402
    load_scenario,
    validate_scenario,
)
from tbas_drake.world.tools import builtin_tool_names, load_tool  # noqa: E402

BIAS = [0.01, -0.02, 0.02, 0.3, -0.2, 0.5]

UNSEEN_TOOLS = {
    "L_hook": """name: L_hook
color: [0.30, 0.60, 0.95]
thickness: 0.02
mass: 0.18
parts:
  - [[0.00, -0.01], [0.30, -0.01], [0.30, 0.01], [0.00, 0.01]]
  - [[0.28, 0.00], [0.30, 0.00], [0.30, 0.11], [0.28, 0.11]]
""",
    "paddle": """name: paddle
color: [0.95, 0.40, 0.60]
thickness: 0.015
mass: 0.35
parts:
  - [[0.00, -0.01], [0.19, -0.01], [0.19, 0.01], [0.00, 0.01]]
  - [[0.17, -0.05], [0.32, -0.05], [0.32, 0.05], [0.17, 0.05]]
""",
    "crank": """name: crank
color: [0.50, 0.90, 0.80]
thickness: 0.02
density: 2700.0
parts:
  - [[0.00, -0.01], [0.15, -0.01], [0.15, 0.01], [0.00, 0.01]]
  - [[0.13, 0.00], [0.15, 0.00], [0.15, 0.12], [0.13, 0.12]]
  - [[0.13, 0.10], [0.30, 0.10], [0.30, 0.12], [0.13, 0.12]]
""",
}


def run(job: dict) -> dict:
    cpu_start = time.process_time()
    scenario = load_scenario()
    if job.get("time_step_s") is not None:
        scenario.plant.time_step = job["time_step_s"]
        validate_scenario(scenario, f"plant step {job['time_step_s']} s")
    scenario.seed = job.get("seed", 0)
    noise = job.get("noise", 1.0)
    scenario.wrist_sensor.force_sigma_N *= noise
    scenario.wrist_sensor.torque_sigma_Nm *= noise
    scenario.wrist_sensor.bias = list(job.get("bias", [0.0] * 6))
    scenario.swing.duration_s = job.get("duration_s", 5.0)
    tool = load_tool(job["tool"])
    result = run_identification_swing(
        scenario,
        tool,
        use_encoders=job.get("use_encoders", True),
        bias_model=job.get("bias_model", "auto"),
    )
    out = dict(
        job,
        name=tool.name,
        reason=result.reason,
        errors=result.rel_error,
        condition=result.estimate.condition_number,
        bias_estimate=result.estimate.wrench_bias.tolist(),
        wall_s=result.wall_s,
    )
    if job.get("track"):
        extended = run_identification_swing(
            scenario, tool, body_schema=body_schema_with(result.estimate)
        )
        out["bare_rms"] = result.tracking_rms_rad
        out["extended_rms"] = extended.tracking_rms_rad
        out["bare_max"] = result.tracking_max_rad
        out["extended_max"] = extended.tracking_max_rad
    out["cpu_s"] = time.process_time() - cpu_start
    return out


def identification_figures(
    tools=None,
    *,
    seeds: int = 3,
    processes: int = 2,
    time_step_s: float | None = None,
) -> dict:
    """The 5 s swing at the default noise (the tests' case) for each tool
    (default: the built-in ones) × seed at the plant step `time_step_s`
    (None: the scenario's): the median and max over them of each relative
    error, the runs rejected, and the CPU seconds of this process and of
    the workers."""
    cpu_start = time.process_time()
    jobs = [
        dict(tool=tool, seed=seed, duration_s=5.0, time_step_s=time_step_s)
        for tool in (tools or builtin_tool_names())
        for seed in range(seeds)
    ]
    with Pool(processes) as pool:
        results = pool.map(run, jobs, chunksize=1)
    accepted = [r["errors"] for r in results if r["errors"] is not None]
    figures = {}
    for k in ("mass", "com", "izz"):
        values = [e[k] for e in accepted]
        figures[f"{k}_median"] = float(np.median(values)) if values else None
        figures[f"{k}_max"] = float(np.max(values)) if values else None
    figures["runs"] = len(results)
    figures["rejected"] = [
        f"{r['name']} seed {r['seed']}: {r['reason']}"
        for r in results
        if r["errors"] is None
    ]
    figures["cpu_s"] = time.process_time() - cpu_start + sum(
        r["cpu_s"] for r in results
    )
    return figures


def fmt_errors(errors) -> str:
    if errors is None:
        return "      (rejected)      "
    return "  ".join(f"{100 * errors[k]:7.4f}" for k in ("mass", "com", "izz"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument(
        "--time-step",
        type=float,
        default=None,
        help="the plant's step in s (default: the scenario's)",
    )
    args = parser.parse_args()
    tools = builtin_tool_names()
    tmp = Path(tempfile.mkdtemp(prefix="tbas_unseen_tools_"))
    unseen = []
    for name, text in UNSEEN_TOOLS.items():
        path = tmp / f"{name}.yaml"
        path.write_text(text)
        unseen.append(str(path))

    jobs = []
    for tool in tools:
        for noise in (0.0, 1.0, 3.0):
            jobs.append(dict(table="noise", tool=tool, noise=noise))
        jobs.append(
            dict(table="noise", tool=tool, noise=0.0, use_encoders=False)
        )
        for duration in (1.0, 2.0, 5.0):
            for seed in range(args.seeds):
                jobs.append(
                    dict(
                        table="length",
                        tool=tool,
                        duration_s=duration,
                        seed=seed,
                    )
                )
        for model in ("auto", "in_plane"):
            jobs.append(
                dict(table="bias", tool=tool, bias=BIAS, bias_model=model)
            )
        jobs.append(dict(table="track", tool=tool, track=True))
    for path in unseen:
        for noise in (0.0, 1.0):
            jobs.append(dict(table="unseen", tool=path, noise=noise))
        jobs.append(dict(table="track", tool=path, track=True))

    for job in jobs:
        job["time_step_s"] = args.time_step
    start = time.perf_counter()
    with Pool(args.jobs) as pool:
        results = pool.map(run, jobs, chunksize=1)
    wall = time.perf_counter() - start

    def rows(table):
        return [r for r in results if r["table"] == table]

    header = "     mass %    COG %    Izz %"
    print(
        "1. Tool x wrist noise, 5 s swing (encoder-consistent kinematics;"
        " 'hs' = hand_state only)"
    )
    print(f"{'tool':8s} {'noise':>6s} {header}   cond")
    for r in rows("noise"):
        label = "off" if r["noise"] == 0 else f"x{r['noise']:g}"
        if not r.get("use_encoders", True):
            label += " hs"
        print(
            f"{r['name']:8s} {label:>6s}   {fmt_errors(r['errors'])}"
            f"   {r['condition']:.2f}"
        )

    print(
        "\n2. Error vs swing length, default noise, worst of "
        f"{args.seeds} seeds"
    )
    print(f"{'tool':8s} {'swing':>6s} {header}")
    for tool in tools:
        for duration in (1.0, 2.0, 5.0):
            group = [
                r
                for r in rows("length")
                if r["name"] == tool and r["duration_s"] == duration
            ]
            if any(r["errors"] is None for r in group):
                worst = None
            else:
                worst = {
                    k: max(r["errors"][k] for r in group)
                    for k in ("mass", "com", "izz")
                }
            print(f"{tool:8s} {duration:5.0f}s   {fmt_errors(worst)}")

    print(f"\n3. Constant sensor bias {BIAS} ([τ; f] in G), default noise")
    print(
        f"{'tool':8s} {'model':>8s} {header}   "
        "estimated bias [τx τy τz fx fy fz]"
    )
    for r in rows("bias"):
        bias = " ".join(f"{b:+.4f}" for b in r["bias_estimate"])
        print(
            f"{r['name']:8s} {r['bias_model']:>8s}   "
            f"{fmt_errors(r['errors'])}   [{bias}]"
        )

    print("\n4. Tool files never seen (written to a temporary directory)")
    print(f"{'tool':8s} {'noise':>6s} {header}   cond")
    for r in rows("unseen"):
        label = "off" if r["noise"] == 0 else f"x{r['noise']:g}"
        print(
            f"{r['name']:8s} {label:>6s}   {fmt_errors(r['errors'])}"
            f"   {r['condition']:.2f}"
        )

    print(
        "\n5. Joint tracking error over the swing, tool held (rms, mrad,"
        " joints 1-3): bare-arm model vs extended with the identified"
        " tool"
    )
    print(f"{'tool':8s} {'bare':>22s} {'extended':>22s}   ratio (rms, max)")
    ratios = []
    for r in rows("track"):
        bare, ext = r["bare_rms"], r["extended_rms"]
        ratio = np.linalg.norm(ext) / np.linalg.norm(bare)
        ratio_max = r["extended_max"].max() / r["bare_max"].max()
        ratios.append(ratio)
        print(
            f"{r['name']:8s} "
            f"{' '.join(f'{1e3 * x:6.2f}' for x in bare):>22s} "
            f"{' '.join(f'{1e3 * x:6.3f}' for x in ext):>22s}   "
            f"{ratio:.4f}, {ratio_max:.4f}"
        )
    print(f"\nmedian tracking ratio extended/bare: {np.median(ratios):.4f}")
    print(f"{len(jobs)} runs in {wall:.0f} s wall with {args.jobs} jobs")


if __name__ == "__main__":
    main()
