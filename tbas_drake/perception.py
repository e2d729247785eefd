"""The perception chain in one call, and a swing-only episode that runs it.

    perception = AddPerception(builder, world, hand_kinematics,
                               scenario=scenario, assimilate_at_s=swing.end_s)

adds CameraNoise (world side: the camera's noise model) → CameraSegmenter →
CcaContingency → BodySchemaSystem, all at the camera's frame rate, and
returns them.
"""

from dataclasses import dataclass
import time

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import TrajectorySource

from tbas_drake.arm_controller import AddArmController
from tbas_drake.arm_model import ArmModel
from tbas_drake.body_schema import AddBodySchema, BodySchemaSystem
from tbas_drake.camera_noise import AddCameraNoise, CameraNoise
from tbas_drake.camera_segmenter import (
    SELF_ID_BASE,
    AddCameraSegmenter,
    CameraSegmenter,
)
from tbas_drake.cca_contingency import AddCcaContingency, CcaContingency
from tbas_drake.episode_monitor import EpisodeLog, EpisodeMonitor
from tbas_drake.hand_kinematics import AddHandKinematics, HandKinematics
from tbas_drake.messages import BodySchema, Contingency, Observations
from tbas_drake.scenario import Scenario
from tbas_drake.swing import Swing
from tbas_drake.tools import ToolSpec, load_tool
from tbas_drake.world import AddTbasWorld, World


@dataclass
class Perception:
    camera_noise: CameraNoise
    segmenter: CameraSegmenter
    contingency: CcaContingency
    body_schema: BodySchemaSystem


def AddPerception(
    builder: DiagramBuilder,
    world: World,
    hand_kinematics: HandKinematics,
    *,
    scenario: Scenario,
    rate_hz: float | None = None,
    assimilate_at_s: float | None = None,
    inertia_port=None,
    arm_model: ArmModel | None = None,
    contingency_parameters: dict | None = None,
) -> Perception:
    """Adds and wires the perception systems. `rate_hz` defaults to the
    scenario's camera fps; `assimilate_at_s` is when the body schema
    freezes (None: only its `assimilate` input freezes it)."""
    rate_hz = rate_hz or scenario.camera.fps
    noise = AddCameraNoise(
        builder,
        world.color_image,
        pixel_sigma=scenario.camera_noise.pixel_sigma,
        drop_probability=scenario.camera_noise.drop_probability,
        frame_rate_hz=rate_hz,
    )
    segmenter = AddCameraSegmenter(
        builder,
        world.camera_model,
        noise.GetOutputPort("color_image"),
        world.arm_state,
        rate_hz=rate_hz,
        frame_dropped_port=noise.GetOutputPort("frame_dropped"),
        arm_model=arm_model,
    )
    hand_state = hand_kinematics.GetOutputPort("hand_state")
    contingency = AddCcaContingency(
        builder,
        segmenter.GetOutputPort("observations"),
        hand_state,
        rate_hz=rate_hz,
        **(contingency_parameters or {}),
    )
    body_schema = AddBodySchema(
        builder,
        segmenter.GetOutputPort("observations"),
        contingency.GetOutputPort("contingency"),
        hand_state,
        rate_hz=rate_hz,
        assimilate_at_s=assimilate_at_s,
        inertia_port=inertia_port,
    )
    return Perception(
        camera_noise=noise,
        segmenter=segmenter,
        contingency=contingency,
        body_schema=body_schema,
    )


@dataclass
class PerceptionRun:
    """A swing-only run: the logged contingency samples (t, Contingency),
    the final body schema and the handles (ground truth for scoring)."""

    diagram: Diagram
    world: World
    swing: Swing
    perception: Perception
    log: EpisodeLog
    contingency: list[tuple[float, Contingency]]
    body_schema: BodySchema
    wall_time_s: float


def run_perception_swing(
    scenario: Scenario,
    tool: ToolSpec | None = None,
    *,
    empty_hand: bool = False,
    rate_hz: float | None = None,
    log_rate_hz: float = 10.0,
    contingency_parameters: dict | None = None,
) -> PerceptionRun:
    """Swings the tool (scenario's, unless given; none with `empty_hand`)
    with the perception chain attached, freezes the body schema at the
    swing's end and stops 0.2 s later."""
    if tool is None and not empty_hand:
        tool = load_tool(scenario.tool)
    builder = DiagramBuilder()
    swing = Swing(
        rest_s=scenario.swing.rest_s, duration_s=scenario.swing.duration_s
    )
    arm_model = ArmModel()
    world = AddTbasWorld(
        builder, scenario, tool, hand_path=swing.hand_path(arm_model)
    )
    hand = AddHandKinematics(
        builder,
        world.arm_state,
        period_s=1.0 / scenario.wrist_sensor.rate_hz,
        arm_model=arm_model,
    )
    source = builder.AddNamedSystem(
        "swing", TrajectorySource(swing.trajectory(), 2)
    )
    AddArmController(
        builder,
        desired_state_port=source.get_output_port(),
        arm_state_port=world.arm_state,
        actuation_port=world.arm_actuation,
        arm_model=arm_model,
    )
    perception = AddPerception(
        builder,
        world,
        hand,
        scenario=scenario,
        rate_hz=rate_hz,
        assimilate_at_s=swing.end_s,
        arm_model=arm_model,
        contingency_parameters=contingency_parameters,
    )
    plant = world.plant
    monitor = builder.AddNamedSystem(
        "episode_monitor",
        EpisodeMonitor(
            num_positions=plant.num_multibody_states(),
            rate_hz=log_rate_hz,
            frame_rate_hz=1.0,
            tbas_ports={
                "contingency": Contingency(),
                "observations": Observations(),
            },
        ),
    )
    builder.Connect(
        plant.get_state_output_port(), monitor.GetInputPort("plant_state")
    )
    builder.Connect(
        plant.get_contact_results_output_port(),
        monitor.GetInputPort("contact_results"),
    )
    builder.Connect(world.color_image, monitor.GetInputPort("color_image"))
    builder.Connect(
        hand.GetOutputPort("hand_state"), monitor.GetInputPort("hand_state")
    )
    builder.Connect(world.wrist_wrench, monitor.GetInputPort("wrist_wrench"))
    builder.Connect(
        perception.contingency.GetOutputPort("contingency"),
        monitor.GetInputPort("contingency"),
    )
    builder.Connect(
        perception.segmenter.GetOutputPort("observations"),
        monitor.GetInputPort("observations"),
    )
    diagram = builder.Build()

    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
    plant.SetPositions(
        plant.GetMyMutableContextFromRoot(context),
        world.arm,
        np.asarray(swing.home_q),
    )
    start = time.perf_counter()
    simulator.AdvanceTo(swing.end_s + 0.2)
    wall = time.perf_counter() - start
    log = monitor.log(monitor.GetMyContextFromRoot(context))
    schema = perception.body_schema.GetOutputPort("body_schema").Eval(
        perception.body_schema.GetMyContextFromRoot(context)
    )
    return PerceptionRun(
        diagram=diagram,
        world=world,
        swing=swing,
        perception=perception,
        log=log,
        contingency=list(log.tbas_values.get("contingency", [])),
        body_schema=schema,
        wall_time_s=wall,
    )


def summarize_contingency(
    samples: list[tuple[float, Contingency]],
    *,
    swing_start_s: float,
    swing_end_s: float,
) -> dict:
    """The record's `contingency` keys from sampled Contingency values:
    tool_detected, detected_at_s (after the swing's start, in s), and, over
    the interval from detection to the swing's end, tool_correlation (the
    tool's median correlation) and max_distractor_correlation (the largest
    median of any other object that is not self); with no detection the
    interval is the whole swing."""
    if not samples:
        return {
            "tool_detected": False,
            "detected_at_s": None,
            "tool_correlation": None,
            "max_distractor_correlation": None,
        }
    final = samples[-1][1]
    detected = final.tool_id >= 0
    begin = final.detected_at_s if detected else swing_start_s
    series: dict[int, list[float]] = {}
    for t, c in samples:
        if begin - 1e-9 <= t <= swing_end_s + 1e-9:
            for obj_id, rho in zip(c.object_ids, c.correlations):
                series.setdefault(obj_id, []).append(rho)
    medians = {k: float(np.median(v)) for k, v in series.items()}
    others = [
        v for k, v in medians.items() if k != final.tool_id and k < SELF_ID_BASE
    ]
    return {
        "tool_detected": detected,
        "detected_at_s": (
            final.detected_at_s - swing_start_s if detected else None
        ),
        "tool_correlation": medians.get(final.tool_id) if detected else None,
        "max_distractor_correlation": max(others) if others else 0.0,
    }


def polygon_iou(polygon_G: np.ndarray | None, shape_G) -> float:
    """Area IoU of a learned polygon (n, 2) against a shapely shape, both
    in G (0 when there is no polygon). For scoring only."""
    from shapely.geometry import Polygon

    if polygon_G is None or len(polygon_G) < 3:
        return 0.0
    learned = Polygon(polygon_G).buffer(0)
    union = learned.union(shape_G).area
    return float(learned.intersection(shape_G).area / union) if union else 0.0
