"""The associative memory on held-out pokes: does the memory that `tbas
learn` made with one tool predict what other strikes do to the target, with
that tool and with others?

Loads a memory (default: models/memory/default_memory.json, learned with T),
runs fresh `tbas learn` sessions (the same code path: pokes on the visible
target, the ContactLineSolver's impulse, the camera's displacement) with
another seed and other strike speeds, with T and with other tools (default
F and cloud), and scores the memory's recall s = a·|J|² against the
camera's displacement along the impulse. Sessions run in parallel.

Everything scored here is what the robot measured (its own impulse and its
camera's displacement); the physics' J²/(2 m² μ g) from the scenario's
target mass and friction is drawn for reference only.

    .venv/bin/python benchmarks/memory.py [--memory FILE] [--pokes 10]
        [--tools T F cloud] [--seed 1] [--jobs 2]

Prints one line per session and a JSON summary as the last line; writes
benchmarks/out/memory.png (displacement against squared impulse, with the
fit) and benchmarks/out/memory.json.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
from pathlib import Path
import sys
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tbas_drake.sensation.associative_memory import (  # noqa: E402
    load_memory,
    poke_features,
    predict,
)

ROOT = Path(__file__).resolve().parent.parent
OUT = Path(__file__).resolve().parent / "out"
DEFAULT_MEMORY = ROOT / "models/memory/default_memory.json"
LEARN_SCENARIO = ROOT / "models/scenarios/learn.yaml"
# Held-out strike speeds: between and beyond the ones `tbas learn` uses.
HELD_OUT_SPEEDS = (0.34, 0.42, 0.5, 0.58)


def session(tool_name: str, pokes: int, seed: int, speeds) -> dict:
    """One learn session; returns its pokes as rows [Jx, Jy, T, dx, dy]."""
    from tbas_drake.action.planner.config import PlannerConfig
    from tbas_drake.experiments import diagram
    from tbas_drake.experiments.episode import run_episode
    from tbas_drake.experiments.scenario import load_scenario
    from tbas_drake.world.tools import load_tool

    add_planner = diagram.AddRetrievalPlanner

    def with_speeds(*args, **kwargs):
        kwargs["config"] = PlannerConfig(poke_speeds_m_s=list(speeds))
        return add_planner(*args, **kwargs)

    diagram.AddRetrievalPlanner = with_speeds
    scenario = load_scenario(LEARN_SCENARIO)
    scenario.seed = seed
    start = time.perf_counter()
    result = run_episode(
        scenario,
        tool=load_tool(tool_name),
        mode="learn",
        learn_pokes=pokes,
        frame_rate_hz=0.0,
    )
    status = result.log.planner_status
    rows = [
        [*np.asarray(J, float), float(T), *np.asarray(d, float)]
        for J, T, d in (status.pokes if status is not None else [])
    ]
    return {
        "tool": tool_name,
        "seed": seed,
        "speeds_m_s": list(speeds),
        "outcome": result.record["outcome"],
        "wall_s": time.perf_counter() - start,
        "rows": rows,
    }


def score(memory, rows) -> dict:
    """Predicted against measured displacement along the impulse."""
    rows = np.asarray(rows, float).reshape(-1, 5)
    J2, measured, predicted = [], [], []
    for Jx, Jy, T, dx, dy in rows:
        j2, _, along, _ = poke_features([Jx, Jy], T, [dx, dy])
        if j2 <= 0:
            continue
        J2.append(j2)
        measured.append(along)
        predicted.append(predict(memory, [Jx, Jy], T).mean_m)
    measured, predicted = np.array(measured), np.array(predicted)
    error = predicted - measured
    return {
        "num_pokes": len(measured),
        "median_abs_error_m": float(np.median(np.abs(error)))
        if len(error)
        else None,
        "median_rel_error": float(
            np.median(np.abs(error) / np.maximum(measured, 1e-3))
        )
        if len(error)
        else None,
        "bias_m": float(np.mean(error)) if len(error) else None,
        "J2": list(map(float, J2)),
        "measured_m": measured.tolist(),
        "predicted_m": predicted.tolist(),
    }


def plot(memory, training, held_out, k_theory, path):
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    tr = score(memory, memory.pokes)
    ax.scatter(
        tr["J2"],
        np.array(tr["measured_m"]) * 100,
        c="k",
        marker="o",
        label=f"learning pokes ({memory.tool})",
    )
    markers = {"T": "s", "F": "^", "cloud": "D"}
    for name, s in held_out.items():
        ax.scatter(
            s["J2"],
            np.array(s["measured_m"]) * 100,
            marker=markers.get(name.split()[0], "v"),
            facecolors="none",
            edgecolors=f"C{len(ax.collections)}",
            label=f"held out: {name}",
        )
    every = tr["J2"] + [j for s in held_out.values() for j in s["J2"]]
    x = np.linspace(0, max(every) * 1.05, 50)
    ax.plot(
        x,
        memory.a_m_per_N2s2 * x * 100,
        "k-",
        label=f"memory: s = {memory.a_m_per_N2s2:.2f}·J²",
    )
    sigma = memory.sigma0_m + memory.sigma_slope * memory.a_m_per_N2s2 * x
    ax.fill_between(
        x,
        (memory.a_m_per_N2s2 * x - sigma) * 100,
        (memory.a_m_per_N2s2 * x + sigma) * 100,
        color="k",
        alpha=0.1,
        label="memory ±σ",
    )
    ax.plot(
        x,
        k_theory * x * 100,
        "k:",
        label=f"physics J²/(2m²μg) = {k_theory:.2f}·J²",
    )
    ax.set_xlabel("squared impulse |J|² (N·s)², from the contact solver")
    ax.set_ylabel("displacement along J (cm), from the camera")
    ax.set_title("Visual-haptic associative memory")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--memory", default=str(DEFAULT_MEMORY))
    p.add_argument("--pokes", type=int, default=10)
    p.add_argument("--tools", nargs="+", default=["T", "F", "cloud"])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    memory = load_memory(args.memory)
    from tbas_drake.experiments.scenario import load_scenario

    scenario = load_scenario(LEARN_SCENARIO)
    m, mu = scenario.target.mass_kg, scenario.target.friction
    k_theory = 1.0 / (2 * m**2 * mu * 9.81)
    wall = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [
            pool.submit(
                session, tool, args.pokes, args.seed + i, HELD_OUT_SPEEDS
            )
            for i, tool in enumerate(args.tools)
        ]
        sessions = [f.result() for f in futures]
    wall = time.perf_counter() - wall
    training = score(memory, memory.pokes)
    print(
        f"memory {args.memory}: tool {memory.tool}, a = "
        f"{memory.a_m_per_N2s2:.3f} m/(N·s)² (physics {k_theory:.3f}), "
        f"R² {memory.r_squared:.3f}, {memory.num_pokes} pokes, median abs "
        f"error {1e3 * memory.median_abs_error_m:.1f} mm"
    )
    held_out = {}
    for s in sessions:
        name = f"{s['tool']} (seed {s['seed']})"
        held_out[name] = score(memory, s["rows"])
        r = held_out[name]
        print(
            f"held out {name}: {r['num_pokes']} pokes, median abs error "
            f"{1e3 * (r['median_abs_error_m'] or float('nan')):.1f} mm, "
            f"median rel error {r['median_rel_error'] or float('nan'):.2f}, "
            f"bias {1e3 * (r['bias_m'] or float('nan')):+.1f} mm "
            f"({s['wall_s']:.0f} s)"
        )
    OUT.mkdir(exist_ok=True)
    plot(memory, training, held_out, k_theory, OUT / "memory.png")
    summary = {
        "memory": str(args.memory),
        "tool": memory.tool,
        "a_m_per_N2s2": memory.a_m_per_N2s2,
        "a_physics_m_per_N2s2": k_theory,
        "r_squared": memory.r_squared,
        "train_median_abs_error_m": memory.median_abs_error_m,
        "held_out": {
            name: {k: v for k, v in r.items() if not isinstance(v, list)}
            for name, r in held_out.items()
        },
        "wall_s": wall,
    }
    (OUT / "memory.json").write_text(
        json.dumps(
            {**summary, "sessions": sessions, "scores": held_out}, indent=2
        )
    )
    print(f"wrote {OUT / 'memory.png'} and {OUT / 'memory.json'}")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
