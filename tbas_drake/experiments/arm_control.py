"""The robot's joint control on the world's arm: the ArmController's
computed torque into the joint drives, and, with the implicit joint loop,
the drives' PD gains and setpoint."""

from pydrake.systems.framework import DiagramBuilder, OutputPort

from tbas_drake.action.arm_controller import (
    AddArmController,
    ArmController,
    ArmControllerConfig,
    resolve_joint_loop,
)
from tbas_drake.core.arm_model import ArmModel
from tbas_drake.world.scene import World


def AddArmControl(builder: DiagramBuilder, world: World, *,
                  desired_state_port: OutputPort,
                  body_schema_port: OutputPort | None = None,
                  arm_model: ArmModel | None = None,
                  config: ArmControllerConfig | None = None
                  ) -> ArmController:
    """The ArmController on `world`'s encoders and drives. With the implicit
    joint loop (the config's, or "auto"'s at the world's step) the config's
    joint gains become the drives' (before the diagram's Context is
    made)."""
    config = resolve_joint_loop(config or ArmControllerConfig(),
                                world.plant.time_step())
    if config.joint_loop == "implicit":
        world.set_joint_drive_gains(config.kp_joint, config.kd_joint)
    return AddArmController(
        builder, desired_state_port=desired_state_port,
        arm_state_port=world.arm_state, actuation_port=world.arm_actuation,
        drive_setpoint_port=world.arm_drive_setpoint,
        time_step_s=world.plant.time_step(),
        body_schema_port=body_schema_port, arm_model=arm_model,
        config=config)
