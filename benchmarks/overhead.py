"""The cost of the TBAS systems: a full TBAS episode against the same scene,
camera and simulated time driven by a scripted swing and Drake's own C++
controller, with no TBAS system in the diagram, in one process.

    .venv/bin/python benchmarks/overhead.py [--tool T] [--repeats 5]

The bare diagram is tbas_drake.world.scene.AddTbasWorld (plant, scene graph,
sensors, distractor drive, camera) + a TrajectorySource of the episode's
swing (held at home once it ends) + Drake's C++ computed torque on the
bare arm's own MultibodyPlant (an InverseDynamics fed the PD's desired
acceleration by a MatrixGain: InverseDynamicsController's law without its
PID's integral state, so that neither diagram has continuous state) + a
FrameSampler that takes the camera's
colour image when the TBAS segmenter does: every frame of the swing, then
at tbas_drake.experiments.diagram.WATCH_RATE_HZ (so the camera renders
exactly as often
in both). Both run to the TBAS episode's simulated time.

Wall and process CPU times are both printed: on a shared machine the CPU
time is the steadier figure. `--time-steps 0.001 0.002` compares plant
steps, interleaved in every repeat (this machine drifts). The last line is
the JSON object {"tbas_wall_s", "bare_wall_s", "ratio", "sim_time_s",
"cpu_s_per_sim_s", "real_time_factor", ...} (medians over the repeats;
`cpu_s_per_sim_s` is the episode's process CPU time, building included,
per simulated second, and `real_time_factor` its simulated time over the
simulation's wall time), with extra keys for CPU times and the median of
the repeats' own ratios (TBAS and bare run back to back), and
`by_time_step` when several steps are compared.
"""

import argparse
import copy
import json
from pathlib import Path
import statistics
import sys
import time

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain, Multiplexer, TrajectorySource
from pydrake.systems.sensors import ImageRgba8U

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tbas_drake.core.arm_model import ArmModel  # noqa: E402
from tbas_drake.core.arm_plant import AddArm  # noqa: E402
from tbas_drake.experiments.diagram import WATCH_RATE_HZ, make_swing  # noqa: E402
from tbas_drake.experiments.episode import run_episode  # noqa: E402
from tbas_drake.experiments.scenario import (  # noqa: E402
    load_scenario,
    validate_scenario,
)
from tbas_drake.world.scene import AddTbasWorld  # noqa: E402
from tbas_drake.world.tools import load_tool  # noqa: E402

# The bare scene's joint PD on the acceleration (InverseDynamicsController's
# kp, kd with ki = 0 before).
_BARE_KP = 100.0
_BARE_KD = 20.0


def _arm_only_plant(time_step: float) -> MultibodyPlant:
    """The bare arm alone, for the inverse-dynamics controller's model."""
    plant = MultibodyPlant(time_step)
    AddArm(plant)
    plant.Finalize()
    return plant


def add_bare_controller(builder, plant, desired_state, arm_state, actuation):
    """τ = ID(q, v, Kp (q_d − q) + Kd (v_d − v)) with C++ systems only."""
    n = plant.num_velocities()
    kp, kd = _BARE_KP * np.eye(n), _BARE_KD * np.eye(n)
    states = builder.AddNamedSystem("controller_states",
                                    Multiplexer([2 * n, 2 * n]))
    pd = builder.AddNamedSystem("controller_pd",
                                MatrixGain(np.hstack([kp, kd, -kp, -kd])))
    dynamics = builder.AddNamedSystem("controller", InverseDynamics(plant))
    builder.Connect(desired_state, states.get_input_port(0))
    builder.Connect(arm_state, states.get_input_port(1))
    builder.Connect(states.get_output_port(), pd.get_input_port())
    builder.Connect(pd.get_output_port(),
                    dynamics.get_input_port_desired_acceleration())
    builder.Connect(arm_state, dynamics.get_input_port_estimated_state())
    builder.Connect(dynamics.get_output_port_generalized_force(), actuation)


class FrameSampler(LeafSystem):
    """Renders the camera's image (and does nothing with it) at the frame
    rate until `watch_from_s`, then every `watch_period_s`: the TBAS
    segmenter's schedule."""

    def __init__(self, frame_period_s, watch_from_s, watch_period_s):
        super().__init__()
        self._image = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U()))
        self._frames = round(watch_period_s / frame_period_s)
        self._first_watch = int(np.ceil(watch_from_s / frame_period_s))
        self._period = frame_period_s
        self.DeclarePeriodicPublishEvent(frame_period_s, 0.0, self._look)

    def _look(self, context):
        k = round(context.get_time() / self._period)
        if k < self._first_watch or (k - self._first_watch) % self._frames == 0:
            self._image.Eval(context)


def run_bare(scenario, tool, sim_time_s: float) -> dict:
    """The same scene, camera and simulated time without TBAS systems."""
    builder = DiagramBuilder()
    swing = make_swing(scenario)
    arm_model = ArmModel()
    world = AddTbasWorld(
        builder,
        scenario,
        tool,
        hand_path=swing.hand_path(arm_model),
        initial_arm_q=swing.home_q,
    )
    source = builder.AddNamedSystem(
        "swing", TrajectorySource(swing.trajectory(), 1)
    )
    # The controller's model outlives the diagram's build (InverseDynamics
    # keeps a pointer to it).
    arm_plant = _arm_only_plant(scenario.plant.time_step)
    add_bare_controller(builder, arm_plant, source.get_output_port(),
                        world.arm_state, world.arm_actuation)
    camera_sampler = builder.AddNamedSystem(
        "camera_sampler",
        FrameSampler(1.0 / scenario.camera.fps, swing.end_s,
                     1.0 / WATCH_RATE_HZ),
    )
    builder.Connect(world.color_image, camera_sampler.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
    wall0, cpu0 = time.perf_counter(), time.process_time()
    simulator.Initialize()
    simulator.AdvanceTo(sim_time_s)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    # Sanity: the arm followed the swing.
    plant = world.plant
    q = plant.GetPositions(plant.GetMyContextFromRoot(context), world.arm)
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "sim_time_s": sim_time_s,
        # 0: the Simulator integrates nothing between plant steps.
        "continuous_states": context.num_continuous_states(),
        "final_q_error_rad": float(
            np.max(np.abs(q - np.asarray(swing.home_q)))
        ),
    }


def run_tbas(scenario, tool) -> dict:
    cpu0 = time.process_time()
    result = run_episode(scenario, tool=tool)
    cpu = time.process_time() - cpu0
    record = result.record
    return {
        "wall_s": record["wall_time_s"],
        "cpu_s": cpu,
        "sim_time_s": record["sim_time_s"],
        "outcome": record["outcome"],
        "actions": record["actions"],
    }


def _figures(tbas_runs: list, bare_runs: list) -> dict:
    """Medians over the repeats of one variant."""
    median = statistics.median
    tbas_wall = median(r["wall_s"] for r in tbas_runs)
    bare_wall = median(r["wall_s"] for r in bare_runs)
    tbas_cpu = median(r["cpu_s"] for r in tbas_runs)
    bare_cpu = median(r["cpu_s"] for r in bare_runs)
    sim = median(r["sim_time_s"] for r in tbas_runs)
    # Each repeat runs the two back to back: their ratio is the steadier
    # figure on a machine whose speed drifts between repeats.
    paired = median(t["wall_s"] / b["wall_s"]
                    for t, b in zip(tbas_runs, bare_runs))
    return {
        "tbas_wall_s": round(tbas_wall, 3),
        "bare_wall_s": round(bare_wall, 3),
        "ratio": round(tbas_wall / bare_wall, 3),
        "tbas_cpu_s": round(tbas_cpu, 3),
        "bare_cpu_s": round(bare_cpu, 3),
        "cpu_ratio": round(tbas_cpu / bare_cpu, 3),
        "paired_ratio_median": round(paired, 3),
        "sim_time_s": round(sim, 3),
        # What users wait for: process CPU per simulated second (building
        # included) and the simulation's real-time factor.
        "cpu_s_per_sim_s": round(median(r["cpu_s"] / r["sim_time_s"]
                                        for r in tbas_runs), 3),
        "real_time_factor": round(median(r["sim_time_s"] / r["wall_s"]
                                         for r in tbas_runs), 3),
        "bare_cpu_s_per_sim_s": round(median(r["cpu_s"] / r["sim_time_s"]
                                             for r in bare_runs), 3),
        "outcomes": sorted({r["outcome"] for r in tbas_runs}),
        "repeats": len(tbas_runs),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--tool",
        default=None,
        help="tool name or file (default: the scenario's)",
    )
    parser.add_argument("--scenario", default=None)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--time-steps", type=float, nargs="*", default=None,
        help="plant steps (s) to compare, interleaved in each repeat; the "
        "last line's figures are the first's (default: the scenario's)")
    args = parser.parse_args()
    scenario = (
        load_scenario(args.scenario) if args.scenario else (load_scenario())
    )
    if args.tool:
        scenario.tool = args.tool
    tool = load_tool(scenario.tool)
    steps = args.time_steps or [scenario.plant.time_step]
    variants = {}
    for step in steps:
        variant = copy.deepcopy(scenario)
        variant.plant.time_step = step
        validate_scenario(variant)
        variants[f"{step * 1e3:g}ms"] = variant
    runs = {name: ([], []) for name in variants}
    for k in range(args.repeats):
        for name, variant in variants.items():
            tbas = run_tbas(variant, tool)
            bare = run_bare(variant, tool, tbas["sim_time_s"])
            runs[name][0].append(tbas)
            runs[name][1].append(bare)
            print(
                f"run {k} {name}: ratio "
                f"{tbas['wall_s'] / bare['wall_s']:.2f}; "
                f"TBAS {tbas['sim_time_s']:.2f} s simulated "
                f"({tbas['outcome']}, {tbas['actions']} actions) in "
                f"{tbas['wall_s']:.2f} s wall, {tbas['cpu_s']:.2f} s CPU "
                f"(CPU includes building); bare in {bare['wall_s']:.2f} s "
                f"wall, {bare['cpu_s']:.2f} s CPU (swing tracked to "
                f"{bare['final_q_error_rad']:.1e} rad; "
                f"{bare['continuous_states']} continuous states)",
                flush=True,
            )
    figures = {name: _figures(*pair) for name, pair in runs.items()}
    for name, f in figures.items():
        print(
            f"{name}: sim time {f['sim_time_s']:.2f} s: TBAS real-time "
            f"factor {f['real_time_factor']:.2f}, "
            f"{f['cpu_s_per_sim_s']:.3f} CPU s per simulated s; bare "
            f"{f['sim_time_s'] / f['bare_wall_s']:.2f}× real time"
        )
    last = dict(figures[next(iter(figures))])
    if len(figures) > 1:
        last["by_time_step"] = figures
    print(json.dumps(last))


if __name__ == "__main__":
    main()
