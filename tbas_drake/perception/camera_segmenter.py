"""CameraSegmenter: the objects in the overhead camera's image, found by
background subtraction and connected components, tracked by colour, with
the arm's own links and the assimilated tool recognised as self.

The image operations are plain functions (segmentation: colours, masks,
components, tracks, descriptions; self_masks: the links and the tool); this
system holds the ports, the state and the frame's order of work.

Frames: W is the world; image coordinates are (u, v) = (column, row) with
pixel centres at index + 0.5 (the CameraModel's convention).
"""

import copy
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from tbas_drake.core.arm_model import NUM_JOINTS, WORKING_PLANE_Z, ArmModel
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.core.messages import BodySchema, Observations, ObservedObject
from tbas_drake.perception.config_checks import (
    must_be_at_least,
    must_be_positive,
    must_be_within,
)
from tbas_drake.perception.image_plane import ImagePlane
from tbas_drake.perception.segmentation import (
    COLOR_SCALE,
    BackgroundModel,
    bounding_box,
    color_difference,
    colored_parts,
    describe_object,
    describe_self,
    label_components,
    learn_background,
    match_track,
    object_crop,
)
from tbas_drake.perception.self_masks import (
    arm_self_mask,
    assimilated_tool_polygon,
    base_disc,
    learn_arm_color,
    link_masks,
    tool_mask,
)

# Ids of the arm's own links (is_self objects); tracked objects count up
# from 0 and never reach them.
SELF_ID_BASE = 100
# The assimilated tool's id once it is seen as self (after the links').
SELF_TOOL_ID = SELF_ID_BASE + NUM_JOINTS
# No colour track is closed (before the tool is assimilated).
_NO_TRACK = -1
# The frame_dropped input reads 1 for a dropped frame, 0 otherwise.
_DROPPED_ABOVE = 0.5
# Frame times are sums of periods: a watched frame is due within half a
# period of the watch period.
_WATCH_SLACK_PERIODS = 0.5


@dataclass
class CameraSegmenterConfig:
    """The segmenter's tunable numbers (see CameraSegmenter)."""

    # The arm's base disc, masked with link 1.
    base_radius_m: float = 0.05
    # The smallest component (and part of a split one), in pixels.
    min_area_px: int = 3
    # A colour (0..1) this near a track's continues it.
    color_tolerance: float = 0.15
    # The band around the links whose arm-coloured pixels are self.
    self_band_px: int = 2
    # The largest residual (0..255) of a band pixel's colour off a blend of
    # the arm's (or the assimilated tool's) with the table's.
    arm_color_tolerance: float = 30.0
    # Touching objects whose colours lie this far apart (seen from the
    # table's colour) are split (a red target against a brown branch:
    # about 30°).
    split_angle_deg: float = 15.0
    # Error of a learned tool polygon (mm-level fits, and the top face seen
    # a few mm off the working plane away from the optical axis).
    tool_margin_m: float = 0.003
    # Upsampling of an object's mask before contour extraction, so that the
    # contour follows the pixel squares' outline, not their centres.
    contour_upsample: int = 4
    # The foreground threshold: at least this colour distance (0..255) ...
    background_min_contrast: float = 25.0
    # ... and at least this many times the table's spread.
    background_noise_factor: float = 5.0
    # A track's colour moves this fraction of the way to each frame's.
    track_color_rate: float = 0.1

    def problems(self) -> list[str]:
        """One line per invalid field (empty when all are valid)."""
        return [
            *must_be_at_least(self, 1, "min_area_px", "contour_upsample"),
            *must_be_at_least(self, 0, "base_radius_m", "self_band_px",
                              "tool_margin_m", "background_min_contrast"),
            *must_be_positive(self, "color_tolerance", "arm_color_tolerance",
                              "background_noise_factor"),
            *must_be_within(self, "split_angle_deg", 0, 90,
                            high_included=False),
            *must_be_within(self, "track_color_rate", 0, 1,
                            high_included=True),
        ]


@dataclass
class SegmenterState:
    background: BackgroundModel | None = None
    arm_color: np.ndarray | None = None  # (3,) the links' colour, 0..255
    track_colors: list[np.ndarray] = field(default_factory=list)  # 0..1
    observations: Observations = field(default_factory=Observations)
    frames_seen: int = 0
    # The last frame's results per component and per object, keyed by
    # everything they are computed from (the pixels included): a still
    # object (the screen, a resting target) is described once, not at
    # every frame. Only the last frame's entries are kept.
    results: dict = field(default_factory=dict)

    def __deepcopy__(self, memo):
        # Drake copies abstract state twice per update. segment() builds a
        # new state (new lists, new arrays) and never changes one in place,
        # so a copy may share the values (arrays included).
        return copy.copy(self)


@dataclass(frozen=True)
class _Frame:
    """One image and its colour change against the table's."""

    rgb: np.ndarray  # (h, w, 3) uint8
    pixels: np.ndarray  # the same as float32
    difference: np.ndarray  # (h, w, 3) pixels minus the table's colour
    distance: np.ndarray  # (h, w) |difference|
    background: BackgroundModel

    @property
    def shape(self) -> tuple[int, int]:
        return self.rgb.shape[:2]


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
        self._config = config
        self._split_angle_rad = np.radians(config.split_angle_deg)
        self._watch_period_s = watch_period_s
        self._arm = arm_model or ArmModel()
        self._period_s = period_s
        # The pixel centres' positions in W, once; the base disc never moves.
        self._plane = ImagePlane.build(camera_model, plane_z_W)
        self._base = base_disc(self._plane, config.base_radius_m)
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
        return [mask for mask, _ in self._link_masks(q)]

    def _link_masks(self, q: np.ndarray) -> list:
        return link_masks(self._plane, self._arm.link_outlines_W(q),
                          self._base)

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
        config = self._config
        background = previous.background
        if background is None:
            background = learn_background(
                rgb,
                min_contrast=config.background_min_contrast,
                noise_factor=config.background_noise_factor,
            )
        frame = _Frame(rgb, *color_difference(rgb, background.color),
                       background)
        foreground = frame.distance > background.threshold
        links = self._link_masks(q)
        core = np.logical_or.reduce([mask for mask, _ in links])
        arm_color = previous.arm_color
        if arm_color is None:
            arm_color = learn_arm_color(core, foreground, frame.pixels)
        self_mask = arm_self_mask(
            core, frame.difference, arm_color, background.color,
            band_px=config.self_band_px,
            tolerance=config.arm_color_tolerance,
        )
        tool = self._tool_mask(q, body_schema, previous.track_colors, frame)
        closed_track = _NO_TRACK
        if tool is not None:
            self_mask |= tool
            closed_track = body_schema.tool_id
        track_colors = [c.copy() for c in previous.track_colors]
        results = {}
        groups = self._components_by_track(
            frame, foreground & ~self_mask, track_colors, closed_track,
            previous.results, results,
        )
        objects = self._tracked_objects(
            frame, groups, track_colors, previous.results, results
        )
        objects += self._self_objects(links, tool, foreground, frame.pixels)
        return SegmenterState(
            background=background,
            arm_color=arm_color,
            track_colors=track_colors,
            observations=Observations(time_s=t, objects=objects),
            frames_seen=previous.frames_seen + 1,
            results=results,
        )

    def _tool_mask(self, q, body_schema, track_colors, frame: _Frame):
        """The pixels of the assimilated tool (see self_masks.tool_mask),
        its band tested against its track's colour; None while the body
        schema holds none."""
        polygon_G = assimilated_tool_polygon(body_schema)
        if polygon_G is None:
            return None
        tool_id = body_schema.tool_id
        tool_color = (
            track_colors[tool_id] if 0 <= tool_id < len(track_colors) else None
        )
        return tool_mask(
            self._plane,
            self._arm.hand_pose(q),
            polygon_G,
            tool_color,
            frame.difference,
            frame.background.color,
            margin_m=self._config.tool_margin_m,
            tolerance=self._config.arm_color_tolerance,
        )

    def _components_by_track(
        self, frame: _Frame, candidates, track_colors, closed_track,
        last_results: dict, results: dict,
    ) -> dict[int, tuple[list, np.ndarray]]:
        """The components of `candidates`, split by colour, grouped by the
        track their colour continues (or opens, in `track_colors`): track
        -> (parts, each as its label's box and its mask in that box; the
        last part's colour). A component's parts are looked up in
        `last_results` and stored in `results`."""
        config = self._config
        count, labels, stats = label_components(candidates)
        table_key = frame.background.color.tobytes()
        groups: dict[int, tuple[list, np.ndarray]] = {}
        for label in range(1, count):
            x, y, w, h, area = stats[label]  # (left, top, width, height, area)
            if area < config.min_area_px:
                continue
            box = slice(y, y + h), slice(x, x + w)
            component = labels[box] == label
            key = (table_key, y, x, h, w, component.tobytes())
            key += (frame.rgb[box].tobytes(),)
            parts = last_results.get(key)
            if parts is None:
                parts = colored_parts(
                    frame.pixels[box], frame.difference[box],
                    frame.distance[box], component,
                    min_area=config.min_area_px,
                    split_angle_rad=self._split_angle_rad,
                )
            results[key] = parts
            for part, color in parts:
                index = match_track(
                    color / COLOR_SCALE, track_colors,
                    config.color_tolerance, closed=closed_track,
                )
                group = groups.setdefault(index, ([], None))[0]
                group.append(((y, y + h, x, x + w), part))
                groups[index] = (group, color)
        return groups

    def _tracked_objects(
        self, frame: _Frame, groups: dict, track_colors: list,
        last_results: dict, results: dict,
    ) -> list[ObservedObject]:
        """One object per track seen (in track order), each track's colour
        moved towards its object's; an object is looked up in
        `last_results` and stored in `results`."""
        rate = self._config.track_color_rate
        table_key = frame.background.color.tobytes()
        objects = []
        for index, (parts, color) in sorted(groups.items()):
            track_colors[index] = (
                (1.0 - rate) * track_colors[index] + rate * color / COLOR_SCALE
            )
            rows, cols, mask = object_crop(parts, frame.shape)
            key = (table_key, rows.start, rows.stop, cols.start, cols.stop)
            key += (mask.tobytes(), color.tobytes(),
                    frame.rgb[rows, cols].tobytes())
            obj = last_results.get(key, False)
            if obj is False:
                obj = describe_object(
                    self._plane, (rows, cols, mask), color, frame.difference,
                    frame.background.color, object_id=index,
                    upsample=self._config.contour_upsample,
                )
            results[key] = obj
            if obj is not None:
                # (Fresh arrays: no two frames share an object's.)
                objects.append(
                    replace(
                        obj,
                        id=index,
                        center_W=obj.center_W.copy(),
                        contour_W=obj.contour_W.copy(),
                    )
                )
        return objects

    def _self_objects(self, links, tool, foreground, pixels) -> list:
        """The links (ids SELF_ID_BASE + i) and the assimilated tool (id
        SELF_TOOL_ID) as is_self objects, each where it is foreground."""
        selves = [
            (SELF_ID_BASE + i, mask, box)
            for i, (mask, box) in enumerate(links)
        ]
        if tool is not None:
            tool_box = bounding_box(tool)
            if tool_box is not None:
                selves.append((SELF_TOOL_ID, tool, tool_box))
        objects = []
        for self_id, mask, box in selves:
            obj = describe_self(
                self._plane, self_id, mask, box, foreground, pixels,
                min_area=self._config.min_area_px,
            )
            if obj is not None:
                objects.append(obj)
        return objects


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
