"""Real-time factor of the 5 s swing (plus 0.5 s rest): the world, the
robot's own controller and the scripted swing, with the camera rendering at
its frame rate and with no rendering; and the whole TBAS identification
(perception and inertia estimation on top).

    .venv/bin/python benchmarks/sim_speed.py [--repeats N]
"""

import argparse
import json
import statistics
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import TrajectorySource

from tbas_drake.action.swing import Swing
from tbas_drake.experiments.arm_control import AddArmControl
from tbas_drake.experiments.episode import run_episode
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.world.scene import AddTbasWorld
from tbas_drake.world.tools import load_tool


class FrameGrabber(LeafSystem):
    """Pulls a camera frame at `rate_hz`, so the camera renders as often as
    the robot would look."""

    def __init__(self, rate_hz: float):
        super().__init__()
        from pydrake.common.value import AbstractValue
        from pydrake.systems.sensors import ImageRgba8U
        self._image = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U()))
        self.DeclarePeriodicPublishEvent(1.0 / rate_hz, 0.0, self._grab)

    def _grab(self, context):
        self._image.Eval(context)


def swing_rtf(camera: bool) -> float:
    scenario = load_scenario()
    swing = Swing(rest_s=scenario.swing.rest_s,
                  duration_s=scenario.swing.duration_s)
    builder = DiagramBuilder()
    world = AddTbasWorld(builder, scenario, load_tool("T"),
                         hand_path=swing.hand_path(),
                         initial_arm_q=swing.home_q)
    source = builder.AddSystem(TrajectorySource(swing.trajectory(), 2))
    AddArmControl(builder, world, desired_state_port=source.get_output_port())
    if camera:
        grabber = builder.AddSystem(FrameGrabber(scenario.camera.fps))
        builder.Connect(world.color_image, grabber.get_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(swing.end_s)
    return swing.end_s / (time.perf_counter() - start)


def identify_rtf(seed: int) -> float:
    scenario = load_scenario()
    scenario.seed = seed
    record = run_episode(scenario, mode="identify").record
    return record["sim_time_s"] / record["wall_time_s"]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    fps = load_scenario().camera.fps
    on = statistics.median(swing_rtf(True) for _ in range(args.repeats))
    off = statistics.median(swing_rtf(False) for _ in range(args.repeats))
    tbas = statistics.median(identify_rtf(s) for s in range(args.repeats))
    print(f"swing (5.5 s sim, tool T), median of {args.repeats}:")
    print(f"  world + controller, camera on ({fps:.0f} Hz): "
          f"real-time factor {on:.2f}")
    print(f"  world + controller, camera off:        real-time factor "
          f"{off:.2f}")
    print(f"  full TBAS identification:              real-time factor "
          f"{tbas:.2f}")
    print(json.dumps({"camera_on_rtf": on, "camera_off_rtf": off,
                      "tbas_identify_rtf": tbas}))


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
