"""The perception chain in one call.

    perception = AddPerception(builder, world, hand_kinematics,
                               scenario=scenario, assimilate_at_s=swing.end_s)

adds CameraNoise (world side: the camera's noise model) → CameraSegmenter →
CcaContingency → BodySchemaSystem, all at the camera's frame rate, and
returns them. The segmenter reads the body schema back: once the tool is
assimilated, the tool is self to the camera (as the links are).
"""

from dataclasses import dataclass

from pydrake.systems.framework import DiagramBuilder

from tbas_drake.core.arm_model import ArmModel
from tbas_drake.experiments.scenario import Scenario
from tbas_drake.perception.body_schema import AddBodySchema, BodySchemaSystem
from tbas_drake.perception.camera_segmenter import (
    AddCameraSegmenter,
    CameraSegmenter,
)
from tbas_drake.perception.cca_contingency import (
    AddCcaContingency,
    CcaContingency,
)
from tbas_drake.perception.hand_kinematics import HandKinematics
from tbas_drake.world.camera_noise import AddCameraNoise, CameraNoise
from tbas_drake.world.scene import World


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
    watch_rate_hz: float | None = None,
) -> Perception:
    """Adds and wires the perception systems. `rate_hz` defaults to the
    scenario's camera fps; `assimilate_at_s` is when the body schema
    freezes (None: only its `assimilate` input freezes it); `watch_rate_hz`
    the segmenter's rate once the tool is assimilated (None: unchanged)."""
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
        watch_rate_hz=watch_rate_hz,
        config=scenario.camera_segmenter,
    )
    hand_state = hand_kinematics.GetOutputPort("hand_state")
    contingency = AddCcaContingency(
        builder,
        segmenter.GetOutputPort("observations"),
        hand_state,
        rate_hz=rate_hz,
        config=scenario.cca_contingency,
    )
    body_schema = AddBodySchema(
        builder,
        segmenter.GetOutputPort("observations"),
        contingency.GetOutputPort("contingency"),
        hand_state,
        rate_hz=rate_hz,
        assimilate_at_s=assimilate_at_s,
        inertia_port=inertia_port,
        config=scenario.body_schema,
    )
    # The segmenter sees the assimilated tool as self (and, with a watch
    # rate, looks less often); the schema's output depends on its state
    # alone, so this closes no algebraic loop.
    builder.Connect(
        body_schema.GetOutputPort("body_schema"),
        segmenter.GetInputPort("body_schema"),
    )
    return Perception(
        camera_noise=noise,
        segmenter=segmenter,
        contingency=contingency,
        body_schema=body_schema,
    )
