"""The whole TBAS diagram: world, sensors, TBAS modules, controller and the
EpisodeMonitor, wired as DESIGN.md describes.

    diagram_handles = build_tbas_diagram(scenario)
    simulator = Simulator(diagram_handles.diagram)

A user can build the world alone (tbas_drake.world.AddTbasWorld) and add
their own modules in place of ours.
"""

from dataclasses import dataclass

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import TrajectorySource

from tbas_drake.arm_controller import AddArmController, ArmController
from tbas_drake.arm_model import ArmModel
from tbas_drake.episode_monitor import EpisodeMonitor
from tbas_drake.hand_kinematics import AddHandKinematics, HandKinematics
from tbas_drake.scenario import Scenario
from tbas_drake.swing import Swing
from tbas_drake.tools import ToolSpec, load_tool
from tbas_drake.world import AddTbasWorld, World


@dataclass
class TbasDiagram:
    diagram: Diagram
    world: World
    swing: Swing
    hand_kinematics: HandKinematics
    controller: ArmController
    monitor: EpisodeMonitor
    end_time_s: float


def make_swing(scenario: Scenario) -> Swing:
    return Swing(rest_s=scenario.swing.rest_s,
                 duration_s=scenario.swing.duration_s)


def build_tbas_diagram(scenario: Scenario, tool: ToolSpec | None = None, *,
                       empty_hand: bool = False,
                       frame_rate_hz: float = 2.0) -> TbasDiagram:
    """The swing episode: the arm swings the tool (the scenario's, unless
    `tool` is given; none with `empty_hand`) and holds still."""
    if tool is None and not empty_hand:
        tool = load_tool(scenario.tool)
    builder = DiagramBuilder()
    swing = make_swing(scenario)
    arm_model = ArmModel()
    world = AddTbasWorld(builder, scenario, tool,
                         hand_path=swing.hand_path(arm_model),
                         initial_arm_q=swing.home_q)
    end_time_s = min(swing.end_s + 0.5, scenario.time_limit_s)

    hand = AddHandKinematics(
        builder, world.arm_state,
        period_s=1.0 / scenario.wrist_sensor.rate_hz, arm_model=arm_model)
    swing_source = builder.AddNamedSystem(
        "swing", TrajectorySource(swing.trajectory(), 2))
    controller = AddArmController(
        builder, desired_state_port=swing_source.get_output_port(),
        arm_state_port=world.arm_state, actuation_port=world.arm_actuation,
        arm_model=arm_model)

    plant = world.plant
    monitor = builder.AddNamedSystem("episode_monitor", EpisodeMonitor(
        num_positions=plant.num_multibody_states(),
        frame_rate_hz=frame_rate_hz,
        tool_body_index=(world.tool_body.index() if world.tool_body
                         else None),
        end_time_s=end_time_s))
    builder.Connect(plant.get_state_output_port(),
                    monitor.GetInputPort("plant_state"))
    builder.Connect(plant.get_contact_results_output_port(),
                    monitor.GetInputPort("contact_results"))
    builder.Connect(world.color_image, monitor.GetInputPort("color_image"))
    builder.Connect(hand.GetOutputPort("hand_state"),
                    monitor.GetInputPort("hand_state"))
    builder.Connect(world.wrist_wrench, monitor.GetInputPort("wrist_wrench"))
    diagram = builder.Build()
    diagram.set_name("tbas")
    return TbasDiagram(diagram=diagram, world=world, swing=swing,
                       hand_kinematics=hand, controller=controller,
                       monitor=monitor, end_time_s=end_time_s)
