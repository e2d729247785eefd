"""A full blind-retrieval episode from a script: build the diagram, run it
with a Drake Simulator, read the outcome (the robot's) and where the
target really is (the EpisodeMonitor's ground truth).

    .venv/bin/python examples/full_episode.py [--tool T] [--time-limit 60]
"""

import argparse

from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator

from tbas_drake.experiments.diagram import build_tbas_diagram
from tbas_drake.experiments.scenario import load_scenario


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--tool", default="T")
    parser.add_argument("--time-limit", type=float, default=60.0)
    args = parser.parse_args(argv)

    scenario = load_scenario()  # models/scenarios/default.yaml
    scenario.tool = args.tool
    scenario.time_limit_s = args.time_limit
    handles = build_tbas_diagram(scenario)

    simulator = Simulator(handles.diagram)
    context = simulator.get_mutable_context()
    handles.diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
    simulator.Initialize()
    simulator.AdvanceTo(handles.end_time_s)  # the planner ends it earlier

    planner = handles.systems["planner"]
    status = planner.status(planner.GetMyContextFromRoot(context))
    print(f"tool {args.tool}: {status.outcome} after {status.actions} "
          f"actions at t = {context.get_time():.1f} s ({status.reason})")
    monitor = handles.monitor
    target_W = monitor.target_position(monitor.GetMyContextFromRoot(context))
    if target_W is not None:
        print(f"the target is at ({target_W[0]:.3f}, {target_W[1]:.3f})")
    return status, target_W


if __name__ == "__main__":
    main()
