"""Ground truth for the pokes of `tbas learn`: for every poke, the true
impulse of the tool–target contact (Drake's ContactResults summed at every
1 ms step), the ContactLineSolver's impulse, the plant's true displacement
of the target against the camera's, the contact's duration and the tool's
speed at contact against the commanded one.

An evaluation harness: it reads the plant and ContactResults (a per-step
Simulator monitor); the robot's learning itself does not.

    .venv/bin/python benchmarks/poke_truth.py [--tool T] [--pokes 8]
        [--seed 0] [--speeds 0.08 0.2 0.32]

Prints one line per poke and writes benchmarks/out/poke_truth_<tool>.json.
"""

import argparse
import json
from pathlib import Path
import re
import sys
import time

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    Simulator,
    SimulatorStatus,
)

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tbas_drake.experiments.diagram import build_tbas_diagram  # noqa: E402
from tbas_drake.experiments.scenario import load_scenario  # noqa: E402
from tbas_drake.world.tools import load_tool  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
OUT = Path(__file__).resolve().parent / "out"
TARGET_MASS_KG, MU, G = 0.2, 0.3, 9.81
_TERMINATED = SimulatorStatus.ReturnReason.kReachedTerminationCondition


def run(
    tool_name, pokes, seed, speeds=None, scenario_path=None, keep_samples=None
):
    scenario = load_scenario(
        scenario_path or ROOT / "models/scenarios/learn.yaml"
    )
    scenario.seed = seed
    tool = load_tool(tool_name)
    handles = build_tbas_diagram(
        scenario, tool, mode="learn", learn_pokes=pokes, frame_rate_hz=0.0
    )
    planner = handles.systems["planner"]
    if speeds:
        planner.config.poke_speeds_m_s = list(speeds)
    solver = handles.systems["contact"]
    plant = handles.world.plant
    tool_index = handles.world.tool_body.index()
    target_body = handles.world.target_body
    target_index = target_body.index()
    simulator = Simulator(handles.diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    handles.diagram.SetRandomContext(context, RandomGenerator(seed))
    plant_context = plant.GetMyContextFromRoot(context)
    planner_context = planner.GetMyContextFromRoot(context)
    solver_context = solver.GetMyContextFromRoot(context)
    samples = []  # t, kind, f_on_target(2), target xy, target v(2),
    # tool-point speed, solver impulse(2), solver count, in_contact

    def monitor(root):
        status = planner.status(planner_context)
        kind = None if status.motion is None else status.motion.kind
        if status.phase != "learn":
            return
        X = target_body.EvalPoseInWorld(plant_context).translation()
        V = target_body.EvalSpatialVelocityInWorld(plant_context)
        f = np.zeros(2)
        tool_speed = np.nan
        tool_p = np.full(2, np.nan)
        if kind in ("poke", "release"):
            results = plant.get_contact_results_output_port().Eval(
                plant_context
            )
            for k in range(results.num_point_pair_contacts()):
                info = results.point_pair_contact_info(k)
                pair = {info.bodyA_index(), info.bodyB_index()}
                if pair != {tool_index, target_index}:
                    continue
                force = np.asarray(info.contact_force())[:2]
                f += force if info.bodyB_index() == target_index else -force
            tool_v = handles.world.tool_body.EvalSpatialVelocityInWorld(
                plant_context
            )
            tool_speed = float(np.linalg.norm(tool_v.translational()[:2]))
            tool_p = handles.world.tool_body.EvalPoseInWorld(
                plant_context
            ).translation()[:2]
        s = solver.solver_state(solver_context)
        samples.append(
            (
                root.get_time(),
                kind,
                f,
                X[:2].copy(),
                V.translational()[:2].copy(),
                tool_speed,
                np.asarray(s.estimate.impulse_W, float).copy(),
                s.contact_count,
                s.detector.in_contact,
                tool_p,
            )
        )
        return None

    simulator.set_monitor(monitor)
    wall = time.perf_counter()
    simulator.Initialize()
    end = handles.end_time_s
    while context.get_time() < end - 1e-9:
        st = simulator.AdvanceTo(min(end, context.get_time() + 1.0))
        if st.reason() == _TERMINATED:
            break
    wall = time.perf_counter() - wall
    status = planner.status(planner_context)
    if keep_samples is not None:
        keep_samples.extend(samples)
    return analyse(samples, status, tool.name), wall


def analyse(samples, status, tool_name):
    """Splits the samples into pokes (a poke motion, then release and
    settle) and compares truth with what the robot measured."""
    # Events: "poke k: v m/s ..." starts a poke; "poke j: impulse ..." (the
    # j-th learned sample) or "... not learned" ends it.
    speeds, angles, learned = [], [], []
    for _, text in status.events:
        if m := re.match(r"poke \d+: ([0-9.]+) m/s toward (-?\d+)", text):
            speeds.append(float(m.group(1)))
            angles.append(float(m.group(2)))
            learned.append(None)
        elif m := re.match(r"poke (\d+): impulse", text):
            learned[-1] = int(m.group(1)) - 1
    measured = list(status.pokes)
    # Segments: maximal runs of poke -> release -> settle.
    segments, current, last_kind = [], None, None
    for row in samples:
        kind = row[1]
        if kind == "poke" and last_kind != "poke":
            current = []
            segments.append(current)
        if current is not None and kind in ("poke", "release", "settle"):
            current.append(row)
        last_kind = kind
    dt = 1e-3
    pokes = []
    for i, seg in enumerate(segments):
        t = np.array([r[0] for r in seg])
        f = np.array([r[2] for r in seg])
        x = np.array([r[3] for r in seg])
        v = np.array([r[4] for r in seg])
        tool_speed = np.array([r[5] for r in seg])
        touching = np.linalg.norm(f, axis=1) > 1e-6
        J_true = f.sum(axis=0) * dt
        entry = {
            "index": i,
            "commanded_speed_m_s": speeds[i] if i < len(speeds) else None,
            "push_angle_deg": angles[i] if i < len(angles) else None,
            "true_impulse_angle_deg": float(
                np.degrees(np.arctan2(J_true[1], J_true[0]))
            ),
            "true_displacement_angle_deg": float(
                np.degrees(np.arctan2(*(x[-1] - x[0])[::-1]))
            ),
            "true_impulse_Ns": float(np.linalg.norm(J_true)),
            "true_displacement_m": float(np.linalg.norm(x[-1] - x[0])),
        }
        if touching.any():
            on = np.flatnonzero(touching)
            entry["contact_duration_s"] = float(t[on[-1]] - t[on[0]] + dt)
            entry["contact_steps"] = int(len(on))
            entry["tool_speed_at_contact_m_s"] = float(
                tool_speed[max(on[0] - 1, 0)]
            )
            tp = np.array([r[9] for r in seg])
            entry["tool_travel_to_contact_m"] = float(
                np.linalg.norm(tp[on[0]] - tp[0])
            )
            entry["time_to_contact_s"] = float(t[on[0]] - t[0])
            entry["poke_motion_s"] = float(
                sum(1 for r in seg if r[1] == "poke") * dt
            )
            entry["tool_travel_total_m"] = float(
                np.linalg.norm(
                    tp[sum(1 for r in seg if r[1] == "poke") - 1] - tp[0]
                )
            )
            # Runs of touching steps: (start s after the poke began,
            # duration s, impulse N·s, tool speed and target speed before).
            runs, k0 = [], on[0]
            for a, b in zip(on, [*on[1:], None]):
                if b is None or b != a + 1:
                    runs.append(
                        [
                            round(float(t[k0] - t[0]), 3),
                            round(float(t[a] - t[k0] + dt), 3),
                            round(
                                float(
                                    np.linalg.norm(f[k0 : a + 1].sum(0)) * dt
                                ),
                                4,
                            ),
                            round(float(tool_speed[max(k0 - 1, 0)]), 3),
                            round(float(np.linalg.norm(v[max(k0 - 1, 0)])), 3),
                            round(
                                float(
                                    np.degrees(
                                        np.arctan2(*f[k0 : a + 1].sum(0)[::-1])
                                    )
                                ),
                                0,
                            ),
                        ]
                    )
                    if b is not None:
                        k0 = b
            entry["touches"] = runs
            entry["peak_force_N"] = float(np.linalg.norm(f, axis=1).max())
            entry["target_speed_after_m_s"] = float(
                np.linalg.norm(v[min(on[-1] + 1, len(v) - 1)])
            )
        entry["solver_count_delta"] = int(seg[-1][7] - seg[0][7])
        j = learned[i] if i < len(learned) else None
        if j is not None:
            J, _, d = measured[j]
            entry["solver_impulse_Ns"] = float(np.linalg.norm(J))
            entry["camera_displacement_m"] = float(np.linalg.norm(d))
        entry["physics_displacement_m"] = float(
            entry["true_impulse_Ns"] ** 2 / (2 * TARGET_MASS_KG**2 * MU * G)
        )
        pokes.append(entry)
    return {"tool": tool_name, "pokes": pokes, "events": status.events}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tool", default="T")
    p.add_argument("--pokes", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--speeds", type=float, nargs="*")
    args = p.parse_args()
    result, wall = run(args.tool, args.pokes, args.seed, args.speeds)
    print(
        "poke  v_cmd  v_contact  dur_ms  J_true  J_solver  d_true  d_cam  "
        "d_phys(J_true)  n_solver"
    )
    for e in result["pokes"]:
        print(
            f"{e['index']:4d}  {e.get('commanded_speed_m_s') or 0:.2f}   "
            f"{e.get('tool_speed_at_contact_m_s', float('nan')):.3f}     "
            f"{1e3 * e.get('contact_duration_s', float('nan')):6.0f}  "
            f"{e['true_impulse_Ns']:.4f}  "
            f"{e.get('solver_impulse_Ns', float('nan')):.4f}    "
            f"{e['true_displacement_m']:.4f}  "
            f"{e.get('camera_displacement_m', float('nan')):.4f}  "
            f"{e['physics_displacement_m']:.4f}          "
            f"{e['solver_count_delta']}"
        )
    for e in result["pokes"]:
        print(
            f"{e['index']:4d} travel to contact "
            f"{e.get('tool_travel_to_contact_m', float('nan')):.4f} of "
            f"{e.get('tool_travel_total_m', float('nan')):.4f} m, "
            f"t {e.get('time_to_contact_s', float('nan')):.3f} of "
            f"{e.get('poke_motion_s', float('nan')):.3f} s; push "
            f"{e['push_angle_deg']}°, J {e['true_impulse_angle_deg']:.0f}°, "
            f"d {e['true_displacement_angle_deg']:.0f}°; touches "
            f"{e.get('touches')}"
        )
    for t, text in result["events"]:
        print(f"[{t:6.2f}] {text}")
    print(f"wall {wall:.0f} s")
    OUT.mkdir(exist_ok=True)
    path = OUT / f"poke_truth_{args.tool}.json"
    path.write_text(json.dumps(result, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
