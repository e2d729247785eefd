"""Physics check for the associative memory: in simulation, does a target
sliding with Coulomb friction after an impulse J travel J² / (2 m² μ g)?

Applies known short force pulses straight to the target body (an
ExternallyAppliedSpatialForce, 5 ms) in the default world (no tool, no
distractor, target in view at (0.5, 0.45)), measures the displacement from
the plant's ground truth, fits the memory (learn_memory) on half the pokes
and scores it on the other half. Pulses are applied at the target's centre
of mass height, and again at the working-plane height where a tool touches
it (z = 0.03), to show the tipping that a push above the centre of mass
causes. This script reads ground truth: it validates the physics, it is not
a TBAS module.

    .venv/bin/python benchmarks/memory_physics.py [--pokes N] [--seed S] \
        [--time-step 0.002]

Prints the fit and writes benchmarks/out/memory_physics.png and .json
(memory_physics_2ms.png and .json with --time-step 0.002). `measure()`
returns the fit at one plant step (for benchmarks/time_step.py).
"""

import argparse
import json
import math
from pathlib import Path
import sys
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from pydrake.common.value import AbstractValue  # noqa: E402
from pydrake.multibody.math import SpatialForce  # noqa: E402
from pydrake.multibody.plant import ExternallyAppliedSpatialForce  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder, LeafSystem  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tbas_drake.experiments.scenario import (  # noqa: E402
    load_scenario,
    validate_scenario,
)
from tbas_drake.sensation.associative_memory import learn_memory, predict  # noqa: E402
from tbas_drake.world.scene import TARGET_HEIGHT_M, AddTbasWorld  # noqa: E402

OUT = Path(__file__).resolve().parent / "out"
START_W = (0.5, 0.45)
PULSE_S = 0.005


def pulse_duration_s(time_step: float) -> float:
    """PULSE_S in whole plant steps: the discrete plant holds the force it
    reads at a step's start over the whole step, so a pulse of 2.5 steps
    (5 ms at 2 ms) would deliver 3 steps' impulse, 1.2 J, and slide the
    target 1.44 times as far as J predicts."""
    return time_step * max(1, round(PULSE_S / time_step))

PULSE_START_S = 0.2
SETTLE_S = 1.2


class ForcePulse(LeafSystem):
    """A constant force on one body during [t0, t0 + T], at a point of the
    body; its parameters [fx, fy, t0, T, z] are numeric parameters of the
    Context, so each poke only changes the Context."""

    def __init__(self, body_index):
        super().__init__()
        self._body_index = body_index
        self._parameters = self.DeclareNumericParameter(
            _vector([0.0, 0.0, PULSE_START_S, PULSE_S, 0.02])
        )
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc,
        )

    def _calc(self, context, output):
        fx, fy, t0, duration, z = context.get_numeric_parameter(
            self._parameters
        ).get_value()
        t = context.get_time()
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._body_index
        force.p_BoBq_B = np.array([0.0, 0.0, z])
        on = t0 <= t < t0 + duration
        force.F_Bq_W = SpatialForce(
            np.zeros(3), np.array([fx, fy, 0.0]) if on else np.zeros(3)
        )
        output.set_value([force])


def _vector(values):
    from pydrake.systems.framework import BasicVector

    return BasicVector(np.asarray(values, dtype=float))


def build(time_step_s: float | None = None):
    scenario = load_scenario()
    if time_step_s is not None:
        scenario.plant.time_step = time_step_s
        validate_scenario(scenario, f"plant step {time_step_s} s")
    scenario.distractor.present = False
    scenario.target.position_W = list(START_W)
    builder = DiagramBuilder()
    world = AddTbasWorld(builder, scenario, None)
    plant = world.plant
    pulse = builder.AddSystem(ForcePulse(world.target_body.index()))
    builder.Connect(
        pulse.get_output_port(), plant.get_applied_spatial_force_input_port()
    )
    builder.ExportInput(world.arm_actuation, "arm_torque")
    diagram = builder.Build()
    return scenario, diagram, plant, world.target_body, pulse


def poke(simulator, diagram, plant, body, pulse, impulse, z):
    context = simulator.get_mutable_context()
    context.SetTime(0.0)
    diagram.SetDefaultContext(context)
    diagram.get_input_port(0).FixValue(context, np.zeros(3))
    pulse_context = pulse.GetMyMutableContextFromRoot(context)
    duration = pulse_duration_s(plant.time_step())
    pulse_context.get_mutable_numeric_parameter(0).SetFromVector(
        [impulse[0] / duration, impulse[1] / duration, PULSE_START_S,
         duration, z]
    )
    plant_context = plant.GetMyContextFromRoot(context)
    simulator.Initialize()
    simulator.AdvanceTo(PULSE_START_S)
    start = plant.EvalBodyPoseInWorld(plant_context, body).translation()
    max_tilt = 0.0
    t = PULSE_START_S
    while t < PULSE_START_S + SETTLE_S:
        t += 0.01
        simulator.AdvanceTo(t)
        X = plant.EvalBodyPoseInWorld(plant_context, body)
        tilt = math.acos(np.clip(X.rotation().matrix()[2, 2], -1, 1))
        max_tilt = max(max_tilt, tilt)
    end = plant.EvalBodyPoseInWorld(plant_context, body).translation()
    speed = np.linalg.norm(
        plant.EvalBodySpatialVelocityInWorld(
            plant_context, body
        ).translational()
    )
    return (end - start)[:2], math.degrees(max_tilt), float(speed)


def measure(pokes: int = 40, seed: int = 0,
            time_step_s: float | None = None) -> tuple[dict, dict]:
    """The fit's summary (with the CPU seconds it took) and the pokes
    (J, displacement, max tilt, final speed) per case, at the plant step
    `time_step_s` (None: the scenario's)."""
    cpu_start = time.process_time()
    scenario, diagram, plant, body, pulse = build(time_step_s)
    simulator = Simulator(diagram)
    mass, mu, g = scenario.target.mass_kg, scenario.target.friction, 9.81
    # Drake combines the two surfaces' coefficients as 2μ1μ2/(μ1+μ2).
    mu_table = scenario.table_friction
    mu = 2 * mu * mu_table / (mu + mu_table)
    k_theory = 1.0 / (2 * mass**2 * mu * g)
    rng = np.random.default_rng(seed)
    results = {}
    wall = time.time()
    for label, z in (("com", TARGET_HEIGHT_M / 2), ("tool_plane", 0.03)):
        rows = []
        for _ in range(pokes):
            angle = rng.uniform(0.0, np.pi)  # away from the arm at y = 0
            magnitude = rng.uniform(0.04, 0.2)
            J = magnitude * np.array([math.cos(angle), math.sin(angle)])
            d, tilt, speed = poke(simulator, diagram, plant, body, pulse, J, z)
            rows.append((J, d, tilt, speed))
        results[label] = rows
    wall = time.time() - wall

    summary = {
        "k_theory_m_per_N2s2": k_theory,
        "time_step_s": plant.time_step(),
        "pulse_s": pulse_duration_s(plant.time_step()),
        "wall_s": wall,
    }
    for label, rows in results.items():
        tilt = np.array([r[2] for r in rows])
        train = [(r[0], 0.0, r[1]) for r in rows[::2]]
        held = rows[1::2]
        memory = learn_memory(train, tool="none (applied force)")
        errors = np.array(
            [
                abs(predict(memory, r[0]).mean_m - np.linalg.norm(r[1]))
                for r in held
            ]
        )
        full = learn_memory([(r[0], 0.0, r[1]) for r in rows])
        summary[label] = {
            "k_fit_m_per_N2s2": full.a_m_per_N2s2,
            "k_fit_over_theory": full.a_m_per_N2s2 / k_theory,
            "r_squared": full.r_squared,
            "held_out_median_error_m": float(np.median(errors)),
            "held_out_median_rel_error": float(
                np.median(
                    errors / np.array([np.linalg.norm(r[1]) for r in held])
                )
            ),
            "max_tilt_deg": float(tilt.max()),
            "pokes_tilted_over_5deg": int(np.sum(tilt > 5.0)),
            "max_final_speed_m_s": float(max(r[3] for r in rows)),
            "sigma0_m": full.sigma0_m,
            "sigma_slope": full.sigma_slope,
        }
    summary["cpu_s"] = time.process_time() - cpu_start
    return summary, results


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pokes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--time-step",
        type=float,
        default=None,
        help="the plant's step in s (default: the scenario's)",
    )
    args = parser.parse_args(argv)
    summary, results = measure(args.pokes, args.seed, args.time_step)
    k_theory = summary["k_theory_m_per_N2s2"]
    wall = summary["wall_s"]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for label, rows in results.items():
        J2 = np.array([r[0] @ r[0] for r in rows])
        s = np.array([np.linalg.norm(r[1]) for r in rows])
        k_fit = summary[label]["k_fit_m_per_N2s2"]
        ax.scatter(J2, s, s=14, label=f"pushed at z = {label}")
        xs = np.linspace(0, J2.max() * 1.05, 50)
        ax.plot(
            xs,
            k_fit * xs,
            label=f"fit ({label}): s = {k_fit:.2f}·J²",
        )
    xs = np.linspace(
        0,
        max(r[0] @ r[0] for rows in results.values() for r in rows) * 1.05,
        50,
    )
    ax.plot(
        xs, k_theory * xs, "k--", label=f"theory J²/(2m²μg) = {k_theory:.2f}·J²"
    )
    ax.set_xlabel("squared impulse J² [N²s²]")
    ax.set_ylabel("displacement [m]")
    ax.set_title("Target displacement after an impulse")
    ax.legend(fontsize=8)
    OUT.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    name = "memory_physics"
    if args.time_step is not None:
        name += f"_{args.time_step * 1e3:g}ms"
    fig.savefig(OUT / f"{name}.png", dpi=120)
    (OUT / f"{name}.json").write_text(json.dumps(summary, indent=2))
    for label in results:
        r = summary[label]
        print(
            f"{label:>10}: k_fit = {r['k_fit_m_per_N2s2']:.3f} "
            f"(theory {k_theory:.3f}, ratio {r['k_fit_over_theory']:.3f}), "
            f"R² = {r['r_squared']:.4f}, held-out median error "
            f"{1000 * r['held_out_median_error_m']:.1f} mm "
            f"({100 * r['held_out_median_rel_error']:.1f} %), max tilt "
            f"{r['max_tilt_deg']:.1f}°"
        )
    print(f"wall {wall:.1f} s; figure {OUT / f'{name}.png'}")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
