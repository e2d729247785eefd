"""Issue 34's identification targets under the default (real) sensors:
the paper's tools and a light hook (0.1 kg), each over seeds, as `tbas
identify` runs them: the 5 s swing, and more while Izz's relative
standard error is above the planner's bound (1 %, at most 15 s more).
For each run: the error of mass (relative), of the COG (metres) and of
Izz (relative), each error in standard errors (the record's std_error:
the least squares' own covariance, its noise from the residual, with the
wrist's drift since its zero), and how long the robot swung. The same
runs under models/scenarios/faults/wrench_drift_fast.yaml (a zero that
walks one σ a minute) and models/scenarios/ideal_sensors.yaml are printed
beside them.

    .venv/bin/python benchmarks/inertia_targets.py [--seeds 20] [--jobs 2]

Targets: mass ≤ 1 %, COG ≤ 2 mm, Izz ≤ 3 %, and each estimate's |error|
≤ 2 of its standard errors in ≥ 90 % of the runs. The last line is one
JSON object for the default sensors: mass_err_max, com_err_max_m,
izz_err_max, coverage_2se (the least, over mass, COG x, COG y and Izz, of
the share of runs whose error is within 2 SE: coverage_2se_each),
coverage_2se_joint (all four within 2 SE at once), swing_s_max, runs,
rejected. Every run's figures go to --out.
"""

import argparse
import json
from multiprocessing import Pool
from pathlib import Path
import sys
import tempfile

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tbas_drake.experiments.episode import run_perception_swing  # noqa: E402
from tbas_drake.experiments.scenario import load_scenario  # noqa: E402
from tbas_drake.world.tools import builtin_tool_names, load_tool  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "models/scenarios"
SENSORS = {"real": None,
           "fast drift": str(SCENARIOS / "faults/wrench_drift_fast.yaml"),
           "ideal": str(SCENARIOS / "ideal_sensors.yaml")}
# A light hook: a 0.36 m stick with a 0.12 m crook at its far end, 0.1 kg
# (issue 34's light tool; issue 35's hook at 0.25 kg).
HOOK = """name: light_hook
color: [0.95, 0.55, 0.10]
thickness: 0.015
mass: 0.1
parts:
  - [[0.00, -0.008], [0.36, -0.008], [0.36, 0.008], [0.00, 0.008]]
  - [[0.344, 0.00], [0.36, 0.00], [0.36, 0.12], [0.344, 0.12]]
"""
TARGETS = dict(mass=0.01, com_m=0.002, izz=0.03, coverage=0.9)
SE_LIMIT = 2.0
Z_NAMES = ("mass", "com_x", "com_y", "izz")


def run(job: dict) -> dict:
    """One `tbas identify` episode: the swing, longer while the robot is
    unsure of Izz, then the errors of its record's estimate against the
    record's truth (Drake's, from the episode monitor)."""
    scenario = load_scenario(job["scenario"])
    scenario.seed = job["seed"]
    tool = load_tool(job["tool"])
    record = run_perception_swing(scenario, tool).result.record["inertia"]
    out = dict(job, name=tool.name, reason=None)
    e, truth, se = record["estimate"], record["truth"], None
    if e is None:
        out["reason"] = "no valid estimate"
        return out
    se = e["std_error"]
    com_error = np.asarray(e["com_G"])[:2] - np.asarray(truth["com_G"])[:2]
    izz_error = e["izz_com_kgm2"] - truth["izz_com_kgm2"]
    out.update(
        mass=abs(e["mass_kg"] - truth["mass_kg"]) / truth["mass_kg"],
        com_m=float(np.linalg.norm(com_error)),
        izz=abs(izz_error) / truth["izz_com_kgm2"],
        z_mass=abs(e["mass_kg"] - truth["mass_kg"]) / se["mass_kg"],
        z_com_x=abs(com_error[0]) / se["com_G"][0],
        z_com_y=abs(com_error[1]) / se["com_G"][1],
        z_izz=abs(izz_error) / se["izz_com_kgm2"],
        # Signed, to show a bias if there is one.
        izz_signed=izz_error / truth["izz_com_kgm2"],
        izz_rel_se=se["izz_com_kgm2"] / e["izz_com_kgm2"],
        swing_s=e["num_samples"] / scenario.wrist_sensor.rate_hz,
    )
    return out


def summary(results: list[dict]) -> dict:
    accepted = [r for r in results if r["reason"] is None]
    # Each estimate's coverage: the share of runs whose error is within
    # SE_LIMIT of its own standard error; `coverage_2se` is the least of
    # them. All four at once (`coverage_2se_joint`) is rarer even for
    # exact standard errors: 0.954⁴ ≈ 0.83 were the errors independent.
    coverage = {name: float(np.mean([r[f"z_{name}"] <= SE_LIMIT
                                     for r in accepted]))
                for name in Z_NAMES} if accepted else {}
    joint = [max(r[f"z_{name}"] for name in Z_NAMES) <= SE_LIMIT
             for r in accepted]
    return dict(
        coverage_2se=min(coverage.values()) if coverage else None,
        coverage_2se_each=coverage,
        coverage_2se_joint=float(np.mean(joint)) if joint else None,
        mass_err_max=max((r["mass"] for r in accepted), default=None),
        com_err_max_m=max((r["com_m"] for r in accepted), default=None),
        izz_err_max=max((r["izz"] for r in accepted), default=None),
        swing_s_max=max((r["swing_s"] for r in accepted), default=None),
        runs=len(results),
        rejected=[f"{r['name']} seed {r['seed']}: {r['reason']}"
                  for r in results if r["reason"] is not None],
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # A seed draws the same sensor noise for every tool, so the runs are
    # `seeds` draws: 10 measure a 90 % coverage in steps of 10 %.
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--sensors", nargs="+", choices=list(SENSORS),
                        default=list(SENSORS))
    parser.add_argument("--out", type=Path,
                        default=ROOT / "benchmarks/out/inertia_targets.json",
                        help="every run's figures, as JSON")
    args = parser.parse_args()
    hook = Path(tempfile.mkdtemp(prefix="tbas_hook_")) / "light_hook.yaml"
    hook.write_text(HOOK)
    tools = list(builtin_tool_names()) + [str(hook)]
    jobs = [dict(sensors=label, scenario=scenario, tool=tool, seed=seed)
            for label, scenario in SENSORS.items() if label in args.sensors
            for tool in tools for seed in range(args.seeds)]
    with Pool(args.jobs) as pool:
        results = pool.map(run, jobs, chunksize=1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1, default=float))
    print(f"{'tool':11s} {'sensors':10s} {'mass %':>7s} {'COG mm':>7s} "
          f"{'Izz %':>7s}  {'max |err|/SE (m, c, Izz)':>26s}  Izz SE %"
          f"  swing s")
    for label in args.sensors:
        for tool in tools:
            runs = [r for r in results if r["tool"] == tool
                    and r["sensors"] == label and r["reason"] is None]
            if not runs:
                print(f"{Path(tool).stem:11s} {label:10s} (all rejected)")
                continue
            print(f"{runs[0]['name']:11s} {label:10s} "
                  f"{100 * max(r['mass'] for r in runs):7.3f} "
                  f"{1e3 * max(r['com_m'] for r in runs):7.3f} "
                  f"{100 * max(r['izz'] for r in runs):7.3f}  "
                  f"{max(r['z_mass'] for r in runs):8.2f} "
                  f"{max(max(r['z_com_x'], r['z_com_y']) for r in runs):8.2f} "
                  f"{max(r['z_izz'] for r in runs):8.2f}  "
                  f"{100 * max(r['izz_rel_se'] for r in runs):7.3f}  "
                  f"{max(r['swing_s'] for r in runs):7.1f}")
    print(f"(worst of {args.seeds} seeds per row; targets: mass "
          f"{100 * TARGETS['mass']:g} %, COG {1e3 * TARGETS['com_m']:g} mm, "
          f"Izz {100 * TARGETS['izz']:g} %, within {SE_LIMIT:g} SE in "
          f"{100 * TARGETS['coverage']:g} % of runs)")
    for label in ("ideal", "fast drift", "real"):
        group = [r for r in results if r["sensors"] == label]
        if not group:
            continue
        print(("" if label == "real" else f"{label}: ")
              + json.dumps(summary(group)))


if __name__ == "__main__":
    main()
