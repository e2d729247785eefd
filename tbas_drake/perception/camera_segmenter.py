"""CameraSegmenter: the objects in the overhead camera's image, found by
background subtraction and connected components, tracked by colour, with
the arm's own links and the assimilated tool recognised as self.

This system holds the ports, the state and the attention; a frame's work
is frame_segmentation.segment_frame (and the image operations it calls,
segmentation's and self_masks').
"""

from dataclasses import replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from tbas_drake.core.arm_model import NUM_JOINTS, WORKING_PLANE_Z, ArmModel
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.core.messages import BodySchema, Observations
from tbas_drake.perception.frame_segmentation import (
    CameraSegmenterConfig,
    SegmenterSetup,
    SegmenterState,
    segment_frame,
)

# The frame_dropped input reads 1 for a dropped frame, 0 otherwise.
_DROPPED_ABOVE = 0.5
# Frame times are sums of periods: a watched frame is due within half a
# period of the watch period.
_WATCH_SLACK_PERIODS = 0.5


class CameraSegmenter(LeafSystem):
    """Segments the camera image into objects (the paper's Sec. III-B).

    Background: the robot learns the bare table's colour statistics from
    the first frame it sees (the dominant colour of the image and its
    spread; see learn_background), which any robot can do by looking at its
    work space. A pixel is foreground when its colour differs from the
    table's by more than the learned threshold; unlike a reference image
    this has no ghosts where an object stood when the image was taken.

    Self: the encoders and the bare-arm model give each link's outline
    (ArmModel.link_outlines_W) and the base disc; projected into the image
    they mask the arm. Pixels in a thin band around the outline are self
    only when their colour is the arm's own (learned in the first frame
    inside the outlines), so the tool held at the link-3 tip is not eaten.
    The links are reported as is_self objects (ids SELF_ID_BASE + i), never
    as tool candidates.

    The assimilated tool is self too: once `body_schema` holds it, its
    polygon carried to the hand pose (from the encoders) masks the pixels
    whose centres it covers, and the tool-coloured pixels of the band where
    a pixel may still touch it (half a pixel's diagonal plus the config's
    `tool_margin_m`); it is reported as one is_self object (id
    SELF_TOOL_ID), and its colour track is closed. A target of the tool's
    colour, even touching it, is then its own object on a track of its own:
    whatever the body schema holds is never taken for the target. (The body
    schema's output depends on its state alone, so reading it here closes
    no algebraic loop; the segmenter sees the schema of the previous
    update.)

    Objects: 8-connected components of the remaining foreground (at least
    `min_area_px`; one that holds two colours, such as a target against the
    tool, is split in two), tracked by colour: a component takes the id of
    the track of the nearest colour within `color_tolerance`, else a new
    id; components of one colour are one object. Per object: its colour, the
    centre in W (coverage-weighted centroid mapped to the plane z =
    `plane_z_W`), principal-axis angle in W from second moments, area, and
    the outline in W (the pixels covered at least half).

    Attention: with `watch_period_s` set and `body_schema` connected, once
    the body schema has assimilated the tool the segmenter looks only every
    `watch_period_s` (watching for a target coming out from under the
    screen needs no 30 Hz); a frame it does not look at is never rendered.

    .. pydrake_system::

        name: CameraSegmenter
        input_ports:
        - color_image
        - arm_state
        - frame_dropped (optional)
        - body_schema (optional)
        output_ports:
        - observations
    """

    def __init__(
        self,
        camera_model: CameraModel,
        *,
        period_s: float,
        arm_model: ArmModel | None = None,
        plane_z_W: float = WORKING_PLANE_Z,
        offset_s: float = 0.0,
        watch_period_s: float | None = None,
        config: CameraSegmenterConfig | None = None,
    ):
        super().__init__()
        config = config or CameraSegmenterConfig()
        if config.problems():
            raise ValueError("; ".join(config.problems()))
        self._setup = SegmenterSetup.build(
            camera_model, arm_model or ArmModel(), plane_z_W, config)
        self._watch_period_s = watch_period_s
        self._period_s = period_s
        self._image = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U())
        )
        self._arm_state = self.DeclareVectorInputPort(
            "arm_state", 2 * NUM_JOINTS
        )
        self._dropped = self.DeclareVectorInputPort("frame_dropped", 1)
        self._schema = self.DeclareAbstractInputPort(
            "body_schema", AbstractValue.Make(BodySchema())
        )
        self._state = self.DeclareAbstractState(
            AbstractValue.Make(SegmenterState())
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=period_s, offset_sec=offset_s, update=self._update
        )
        self.DeclareAbstractOutputPort(
            "observations",
            lambda: AbstractValue.Make(Observations()),
            self._calc_observations,
            prerequisites_of_calc={self.all_state_ticket()},
        )

    @property
    def period_s(self) -> float:
        return self._period_s

    def _calc_observations(self, context, output):
        state = context.get_abstract_state(self._state).get_value()
        output.set_value(state.observations)

    def self_masks(self, q: np.ndarray) -> list[np.ndarray]:
        """One boolean mask per link (the base disc joins link 1): the
        pixels whose centres fall inside the link's outline projected with
        the camera model (the renderer's own coverage rule)."""
        return [mask for mask, _ in self._setup.link_masks(q)]

    # --- the update ------------------------------------------------------

    def _watching(self, context, previous: SegmenterState, t: float):
        """Whether this frame is skipped: once the tool is in the body
        schema, the camera is only watched every `watch_period_s` (a frame
        not looked at is never rendered)."""
        if self._watch_period_s is None or not self._schema.HasValue(context):
            return False
        last = previous.observations.time_s
        slack = _WATCH_SLACK_PERIODS * self._period_s
        return (
            self._schema.Eval(context).assimilated
            and last >= 0.0
            and t - last < self._watch_period_s - slack
        )

    def _update(self, context, state):
        previous = context.get_abstract_state(self._state).get_value()
        t = context.get_time()
        if self._watching(context, previous, t):
            return EventStatus.DidNothing()
        dropped = (
            self._dropped.HasValue(context)
            and self._dropped.Eval(context)[0] > _DROPPED_ABOVE
        )
        if dropped:
            new = replace(
                previous,
                observations=Observations(
                    time_s=t, objects=[], frame_dropped=True
                ),
            )
            state.get_mutable_abstract_state(self._state).set_value(new)
            return EventStatus.Succeeded()
        image = self._image.Eval(context)
        rgb = np.asarray(image.data)[:, :, :3]
        q = self._arm_state.Eval(context)[:NUM_JOINTS]
        schema = (
            self._schema.Eval(context)
            if self._schema.HasValue(context)
            else None
        )
        new = self.segment(rgb, q, previous, t, body_schema=schema)
        state.get_mutable_abstract_state(self._state).set_value(new)
        return EventStatus.Succeeded()

    def segment(
        self,
        rgb: np.ndarray,
        q: np.ndarray,
        previous: SegmenterState,
        t: float,
        *,
        body_schema: BodySchema | None = None,
    ) -> SegmenterState:
        """One frame: (h, w, 3) uint8 image and joint angles q to the next
        state (pure; the update event and tests call it). With
        `body_schema` assimilated, its tool is self."""
        return segment_frame(self._setup, rgb, q, previous, t,
                             body_schema=body_schema)


def AddCameraSegmenter(
    builder,
    camera_model: CameraModel,
    color_image_port,
    arm_state_port,
    *,
    rate_hz: float,
    frame_dropped_port=None,
    arm_model: ArmModel | None = None,
    name: str = "camera_segmenter",
    watch_rate_hz: float | None = None,
    config: CameraSegmenterConfig | None = None,
) -> CameraSegmenter:
    system = builder.AddNamedSystem(
        name,
        CameraSegmenter(
            camera_model,
            period_s=1.0 / rate_hz,
            arm_model=arm_model,
            watch_period_s=None if watch_rate_hz is None else 1 / watch_rate_hz,
            config=config,
        ),
    )
    builder.Connect(color_image_port, system.GetInputPort("color_image"))
    builder.Connect(arm_state_port, system.GetInputPort("arm_state"))
    if frame_dropped_port is not None:
        builder.Connect(
            frame_dropped_port, system.GetInputPort("frame_dropped")
        )
    return system
