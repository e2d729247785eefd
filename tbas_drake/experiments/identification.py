"""The identification swing on its own: world, hand kinematics, the swing,
the arm controller and the InertiaEstimator, without camera processing.

Used by tests/test_inertia_estimator.py and benchmarks/inertia.py, and as a
recipe for wiring the estimator. Optionally the controller is fed a fixed
body schema (the tool's inertia already assimilated), to measure what the
body-schema extension of control buys in joint tracking.
"""

from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantValueSource,
    TrajectorySource,
    VectorLogSink,
)

from tbas_drake.action.arm_controller import AddArmController, ArmController
from tbas_drake.action.swing import Swing
from tbas_drake.core.arm_model import NUM_JOINTS, ArmModel
from tbas_drake.core.messages import BodySchema, InertiaEstimate
from tbas_drake.perception.hand_kinematics import AddHandKinematics
from tbas_drake.sensation.inertia_estimator import (
    AddInertiaEstimator,
    InertiaEstimator,
)
from tbas_drake.world.scenario import Scenario, WristSensorConfig
from tbas_drake.world.scene import AddTbasWorld
from tbas_drake.world.tools import ToolSpec


@dataclass
class IdentificationResult:
    estimate: InertiaEstimate
    reason: str | None  # why the estimate is invalid, None if valid
    rel_error: dict | None
    # Joint tracking error q − q_d over the swing (rad): rms and max |·|,
    # per joint.
    tracking_rms_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tracking_max_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    controller_payload: object = None
    estimator: InertiaEstimator | None = None
    wall_s: float = 0.0


def body_schema_with(estimate: InertiaEstimate) -> BodySchema:
    """A body schema that has assimilated `estimate` (no polygon)."""
    return BodySchema(inertia=estimate, assimilated=True)


def run_identification_swing(
    scenario: Scenario,
    tool: ToolSpec,
    *,
    body_schema: BodySchema | None = None,
    use_encoders: bool = True,
    bias_model: str = "auto",
    extra_time_s: float = 0.1,
) -> IdentificationResult:
    """Simulates the rest and swing of `scenario` with `tool` in the hand
    and returns the estimator's final estimate and the tracking error."""
    import time

    from tbas_drake.sensation.inertia_least_squares import relative_errors

    wall_start = time.perf_counter()
    swing = Swing(
        rest_s=scenario.swing.rest_s, duration_s=scenario.swing.duration_s
    )
    arm_model = ArmModel()
    builder = DiagramBuilder()
    world = AddTbasWorld(
        builder, scenario, tool, hand_path=swing.hand_path(arm_model)
    )
    period_s = 1.0 / scenario.wrist_sensor.rate_hz
    hand = AddHandKinematics(
        builder, world.arm_state, period_s=period_s, arm_model=arm_model
    )
    source = builder.AddNamedSystem(
        "swing", TrajectorySource(swing.trajectory(), 2)
    )
    schema_port = None
    if body_schema is not None:
        schema_source = builder.AddNamedSystem(
            "fixed_body_schema",
            ConstantValueSource(AbstractValue.Make(body_schema)),
        )
        schema_port = schema_source.get_output_port()
    controller: ArmController = AddArmController(
        builder,
        desired_state_port=source.get_output_port(),
        arm_state_port=world.arm_state,
        actuation_port=world.arm_actuation,
        body_schema_port=schema_port,
        arm_model=arm_model,
    )
    sensor = scenario.wrist_sensor
    time_step = scenario.plant.time_step
    default = WristSensorConfig()
    force_sigma_N, torque_sigma_Nm = replace(
        sensor, force_sigma_N=sensor.force_sigma_N or default.force_sigma_N,
        torque_sigma_Nm=sensor.torque_sigma_Nm or default.torque_sigma_Nm,
    ).report_sigma(time_step)
    estimator = AddInertiaEstimator(
        builder,
        wrist_wrench_port=world.wrist_wrench,
        hand_state_port=hand.GetOutputPort("hand_state"),
        arm_state_port=world.arm_state if use_encoders else None,
        arm_model=arm_model,
        period_s=period_s,
        samples_per_period=sensor.samples_per_report(time_step),
        end_s=swing.end_s,
        # The datasheet σ of one reading (the scenario's, or the default's
        # when noise is off).
        force_sigma_N=force_sigma_N,
        torque_sigma_Nm=torque_sigma_Nm,
        bias_model=bias_model,
    )
    logger = builder.AddNamedSystem(
        "arm_log", VectorLogSink(2 * NUM_JOINTS, 0.01)
    )
    builder.Connect(world.arm_state, logger.get_input_port())
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
    plant_context = world.plant.GetMyMutableContextFromRoot(context)
    world.plant.SetPositions(plant_context, world.arm, np.asarray(swing.home_q))
    simulator.AdvanceTo(swing.end_s + extra_time_s)

    estimator_context = estimator.GetMyContextFromRoot(context)
    estimate, reason = estimator.estimate(estimator_context)
    truth = tool.mass_properties()
    rel_error = (
        relative_errors(
            estimate, truth.mass_kg, truth.com_G, truth.izz_com_kgm2
        )
        if estimate.valid
        else None
    )
    log = logger.FindLog(context)
    times = log.sample_times()
    in_swing = (times >= swing.rest_s) & (times <= swing.end_s)
    q = log.data()[:NUM_JOINTS, in_swing]
    q_desired, _, _ = swing.sample(times[in_swing])
    error = q - q_desired
    return IdentificationResult(
        estimate=estimate,
        reason=reason,
        rel_error=rel_error,
        tracking_rms_rad=np.sqrt(np.mean(error**2, axis=1)),
        tracking_max_rad=np.max(np.abs(error), axis=1),
        controller_payload=controller.payload(
            controller.GetMyContextFromRoot(context)
        ),
        estimator=estimator,
        wall_s=time.perf_counter() - wall_start,
    )
