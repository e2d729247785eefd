"""The associative memory on held-out strikes: does the memory `tbas learn`
made (default: models/memory/default_memory.json, learned with T) recall
what other strikes do to the target, with the σ it claims; and does it
learn a heavier target within three contacts?

Held out: fresh `tbas learn` sessions (the same code path: strikes on the
visible target, the ContactLineSolver's impulse, the camera's displacement)
with other seeds and other strike speeds (the midpoints between the ones
`tbas learn` uses, PlannerConfig.poke_speeds_m_s), with T and other tools
(default F and cloud). Each strike is scored against the memory's recall
(mean ŝ, σ) for its impulse: the error s − ŝ, s the camera's displacement
along the impulse, and whether s lies within 1σ and 2σ.

Heavy: sessions with T and the learn speeds on a target of the faults
scenario's heavy mass (models/scenarios/faults/heavy_target.yaml, twice the
learn target's). Each session's strikes, in order, go one by one through
the online update (update_memory) from the loaded memory; after the first
three, the recall error |s − ŝ| on each of the session's following strikes.
heavy_error_after_3_m is the median of those errors over all heavy
sessions (heavy_error_before_m: the same strikes recalled by the loaded
memory).

Everything scored is what the robot measured; the physics' J²/(2 m² μ g)
is drawn for reference only.

    .venv/bin/python benchmarks/memory.py [--memory FILE] [--pokes 10]
        [--tools T F cloud] [--sessions-per-tool 2] [--heavy-sessions 2]
        [--seed 1] [--jobs 2]

Prints one line per session and a JSON summary as the last line (keys
median_error_m, coverage_1sigma, coverage_2sigma, max_displacement_m,
strikes, heavy_error_after_3_m, ...); writes benchmarks/out/memory.png
(displacement against squared impulse, the recall ±σ) and
benchmarks/out/memory.json. Bad arguments or an unusable memory file: one
line on stderr, exit 2.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import multiprocessing
from pathlib import Path
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from tbas_drake.action.planner.config import PlannerConfig  # noqa: E402
from tbas_drake.sensation.associative_memory import (  # noqa: E402
    MemoryFileError,
    Poke,
    load_memory,
    poke_features,
    predict,
    update_memory,
)

OUT = Path(__file__).resolve().parent / "out"
DEFAULT_MEMORY = ROOT / "models/memory/default_memory.json"
LEARN_SCENARIO = ROOT / "models/scenarios/learn.yaml"
HEAVY_SCENARIO = ROOT / "models/scenarios/faults/heavy_target.yaml"
# The heavy sessions' strikes that teach the memory before it is scored.
HEAVY_UPDATES = 3


def held_out_speeds(learn_speeds) -> list[float]:
    """The midpoints between consecutive learn speeds (sorted); the one
    speed when there is only one."""
    speeds = sorted(float(v) for v in learn_speeds)
    if len(speeds) < 2:
        return speeds
    return [0.5 * (a + b) for a, b in zip(speeds, speeds[1:])]


def session(spec: dict) -> dict:
    """One learn session (in a worker): its strikes as rows [Jx, Jy, T,
    dx, dy], in the order they were struck."""
    from tbas_drake.experiments.episode import run_episode
    from tbas_drake.experiments.scenario import load_scenario
    from tbas_drake.world.tools import load_tool

    scenario = load_scenario(LEARN_SCENARIO)
    scenario.seed = spec["seed"]
    scenario.retrieval_planner.poke_speeds_m_s = list(spec["speeds_m_s"])
    if spec["mass_kg"] is not None:
        scenario.target.mass_kg = spec["mass_kg"]
    start = time.perf_counter()
    result = run_episode(scenario, tool=load_tool(spec["tool"]),
                         mode="learn", learn_pokes=spec["pokes"],
                         frame_rate_hz=0.0)
    status = result.log.planner_status
    rows = [[*np.asarray(J, float), float(T), *np.asarray(d, float)]
            for J, T, d in (status.pokes if status is not None else [])]
    return {**spec, "outcome": result.record["outcome"],
            "wall_s": time.perf_counter() - start, "rows": rows}


def strike(row) -> tuple[Poke, float, float] | None:
    """(poke, |J|², displacement along J) of a row, None without impulse."""
    Jx, Jy, T, dx, dy = row
    J2, along, _ = poke_features([Jx, Jy], [dx, dy])
    if J2 <= 0.0:
        return None
    return Poke(np.array([Jx, Jy]), T, np.array([dx, dy])), J2, along


def score(memory, rows) -> dict:
    """Each strike's recall against what the camera saw."""
    J2, measured, mean, sigma = [], [], [], []
    for found in filter(None, map(strike, rows)):
        poke, j2, along = found
        recall = predict(memory, poke.impulse_W)
        J2.append(j2)
        measured.append(along)
        mean.append(recall.mean_m)
        sigma.append(recall.sigma_m)
    error = np.array(measured) - np.array(mean)
    z = np.abs(error) / np.maximum(np.array(sigma), 1e-300)
    return {"J2": J2, "measured_m": measured, "predicted_m": mean,
            "sigma_m": sigma, "error_m": error.tolist(),
            "within_1sigma": (z <= 1.0).tolist(),
            "within_2sigma": (z <= 2.0).tolist()}


def summary_of(scored: list[dict]) -> dict:
    """The pooled held-out figures (None where there is no strike)."""
    def pooled(key):
        return [v for s in scored for v in s[key]]

    error = np.abs(pooled("error_m"))
    measured = pooled("measured_m")
    count = len(error)
    return {
        "median_error_m": float(np.median(error)) if count else None,
        "coverage_1sigma": float(np.mean(pooled("within_1sigma")))
        if count else None,
        "coverage_2sigma": float(np.mean(pooled("within_2sigma")))
        if count else None,
        "max_displacement_m": float(max(measured)) if count else None,
        "strikes": count,
    }


def heavy_errors(memory, rows) -> dict:
    """A heavy session: the online update through its first HEAVY_UPDATES
    strikes, then the recall errors on its following strikes (and the
    loaded memory's on the same ones)."""
    strikes = [found[0] for found in filter(None, map(strike, rows))]
    learned = memory
    for poke in strikes[:HEAVY_UPDATES]:
        learned = update_memory(learned, poke)
    following = [[*p.impulse_W, p.torque_impulse_Nms, *p.displacement_W]
                 for p in strikes[HEAVY_UPDATES:]]
    return {"before_m": np.abs(score(memory, following)["error_m"]).tolist(),
            "after_m": np.abs(score(learned, following)["error_m"]).tolist(),
            "gain_after": learned.a_m_per_N2s2}


def _median(values):
    return float(np.median(values)) if len(values) else None


def plot(memory, held_out, heavy_sessions, k_theory, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    training = score(memory, memory.pokes)
    ax.scatter(training["J2"], np.array(training["measured_m"]) * 100,
               c="k", marker="o", label=f"learning strikes ({memory.tool})")
    for name, s in held_out + heavy_sessions:
        ax.scatter(s["J2"], np.array(s["measured_m"]) * 100,
                   facecolors="none", edgecolors=f"C{len(ax.collections)}",
                   label=name)
    every = training["J2"] + [j for _, s in held_out for j in s["J2"]]
    x = np.linspace(0.0, max(every) * 1.05, 60)
    recalls = [predict(memory, [np.sqrt(v), 0.0]) for v in x]
    mean = np.array([r.mean_m for r in recalls])
    sigma = np.array([r.sigma_m for r in recalls])
    ax.plot(x, mean * 100, "k-",
            label=f"memory: s = {memory.a_m_per_N2s2:.2f}·J²")
    ax.fill_between(x, (mean - sigma) * 100, (mean + sigma) * 100,
                    color="k", alpha=0.1, label="memory ±σ")
    ax.plot(x, k_theory * x * 100, "k:",
            label=f"physics J²/(2m²μg) = {k_theory:.2f}·J²")
    ax.set_xlabel("squared impulse |J|² (N·s)², from the contact solver")
    ax.set_ylabel("displacement along J (cm), from the camera")
    ax.set_title("Visual-haptic associative memory")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _arguments():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--memory", default=str(DEFAULT_MEMORY))
    p.add_argument("--pokes", type=int, default=10)
    p.add_argument("--tools", nargs="+", default=["T", "F", "cloud"])
    p.add_argument("--sessions-per-tool", type=int, default=2)
    p.add_argument("--heavy-sessions", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    for name in ("pokes", "sessions_per_tool", "jobs"):
        if getattr(args, name) < 1:
            sys.exit(_bad(f"--{name.replace('_', '-')} must be at least 1"))
    if args.heavy_sessions < 0:
        sys.exit(_bad("--heavy-sessions must be at least 0"))
    return args


def _bad(message: str) -> int:
    print(f"benchmarks/memory.py: {message}", file=sys.stderr)
    return 2


def _specs(args, heavy_mass_kg) -> list[dict]:
    learn = list(PlannerConfig().poke_speeds_m_s)
    specs = [dict(kind="held out", tool=tool, pokes=args.pokes,
                  seed=args.seed + len(args.tools) * k + i,
                  speeds_m_s=held_out_speeds(learn), mass_kg=None)
             for k in range(args.sessions_per_tool)
             for i, tool in enumerate(args.tools)]
    specs += [dict(kind="heavy", tool="T", pokes=args.pokes,
                   seed=args.seed + 100 + k, speeds_m_s=learn,
                   mass_kg=heavy_mass_kg)
              for k in range(args.heavy_sessions)]
    return specs


def main() -> int:
    args = _arguments()
    try:
        memory = load_memory(args.memory)
    except MemoryFileError as e:
        return _bad(str(e))
    from tbas_drake.experiments.scenario import load_scenario

    learn = load_scenario(LEARN_SCENARIO)
    m, mu = learn.target.mass_kg, learn.target.friction
    k_theory = 1.0 / (2 * m**2 * mu * 9.81)
    heavy_mass = load_scenario(HEAVY_SCENARIO).target.mass_kg
    wall = time.perf_counter()
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.jobs, mp_context=context) as pool:
        sessions = list(pool.map(session, _specs(args, heavy_mass)))
    wall = time.perf_counter() - wall
    print(f"memory {args.memory}: tool {memory.tool}, a = "
          f"{memory.a_m_per_N2s2:.3f} m/(N·s)² (physics {k_theory:.3f}), "
          f"σ = {1e3 * memory.sigma0_m:.1f} mm + {memory.sigma_slope:.3f}·s, "
          f"{memory.num_pokes} strikes")
    held_out, heavy_sessions, heavy = [], [], []
    for s in sessions:
        name = f"{s['kind']} {s['tool']} (seed {s['seed']})"
        scored = score(memory, s["rows"])
        if s["kind"] == "heavy":
            heavy.append(heavy_errors(memory, s["rows"]))
            heavy_sessions.append((name, scored))
            after = _median(heavy[-1]["after_m"])
            print(f"{name}: {len(scored['J2'])} strikes, after "
                  f"{HEAVY_UPDATES} updates gain {heavy[-1]['gain_after']:.3f},"
                  f" median error {after} m on the following "
                  f"(before: {_median(heavy[-1]['before_m'])} m) "
                  f"({s['wall_s']:.0f} s)")
            continue
        held_out.append((name, scored))
        figures = summary_of([scored])
        print(f"{name}: {figures['strikes']} strikes, median error "
              f"{figures['median_error_m']} m, within 1σ "
              f"{figures['coverage_1sigma']}, 2σ {figures['coverage_2sigma']}"
              f", largest {figures['max_displacement_m']} m "
              f"({s['wall_s']:.0f} s)")
    summary = {
        "memory": str(args.memory), "tool": memory.tool,
        "a_m_per_N2s2": memory.a_m_per_N2s2,
        "a_physics_m_per_N2s2": k_theory,
        "sigma0_m": memory.sigma0_m, "sigma_slope": memory.sigma_slope,
        **summary_of([s for _, s in held_out]),
        "heavy_error_after_3_m": _median(
            [e for h in heavy for e in h["after_m"]]),
        "heavy_error_before_m": _median(
            [e for h in heavy for e in h["before_m"]]),
        "heavy_strikes_scored": sum(len(h["after_m"]) for h in heavy),
        "wall_s": wall,
    }
    OUT.mkdir(exist_ok=True)
    plot(memory, held_out, heavy_sessions, k_theory, OUT / "memory.png")
    (OUT / "memory.json").write_text(json.dumps(
        {**summary, "sessions": sessions, "heavy": heavy}, indent=2))
    print(f"wrote {OUT / 'memory.png'} and {OUT / 'memory.json'}")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
