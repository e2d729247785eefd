"""One camera frame to the CameraSegmenter's next state, as a pure function
(segment_frame), and the order of its work: the table's colour, the
foreground, the body's pixels (links, arm-coloured band, assimilated tool),
the remaining components split by colour and tracked, and the objects'
descriptions. The image operations themselves are segmentation's and
self_masks'; the config and the state are here, the ports in
camera_segmenter.

Frames: W is the world; image coordinates are (u, v) = (column, row) with
pixel centres at index + 0.5 (the CameraModel's convention).
"""

import copy
from dataclasses import dataclass, field, replace

import numpy as np

from tbas_drake.core.arm_model import NUM_JOINTS, ArmModel
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.core.config_checks import (
    at_least_fields,
    positive_fields,
    within_range,
)
from tbas_drake.core.messages import BodySchema, Observations, ObservedObject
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
            *at_least_fields(self, 1, "min_area_px", "contour_upsample"),
            *at_least_fields(self, 0, "base_radius_m", "self_band_px",
                              "tool_margin_m", "background_min_contrast"),
            *positive_fields(self, "color_tolerance", "arm_color_tolerance",
                              "background_noise_factor"),
            *within_range("split_angle_deg", self.split_angle_deg, 0, 90,
                            high_included=False),
            *within_range("track_color_rate", self.track_color_rate, 0, 1,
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


@dataclass(frozen=True)
class SegmenterSetup:
    """What every frame is segmented with: the pixel grid on the plane,
    the bare-arm model, the base disc and the config."""

    plane: ImagePlane
    arm: ArmModel
    base: tuple  # (mask, box) of the base disc, which never moves
    config: CameraSegmenterConfig
    split_angle_rad: float

    @staticmethod
    def build(camera: CameraModel, arm: ArmModel, plane_z_W: float,
              config: CameraSegmenterConfig) -> "SegmenterSetup":
        plane = ImagePlane.build(camera, plane_z_W)
        return SegmenterSetup(
            plane=plane,
            arm=arm,
            base=base_disc(plane, config.base_radius_m),
            config=config,
            split_angle_rad=np.radians(config.split_angle_deg),
        )

    def link_masks(self, q: np.ndarray) -> list:
        """One (mask, box) per link at joint angles q (see
        self_masks.link_masks)."""
        return link_masks(self.plane, self.arm.link_outlines_W(q), self.base)


def segment_frame(
    setup: SegmenterSetup,
    rgb: np.ndarray,
    q: np.ndarray,
    previous: SegmenterState,
    t: float,
    *,
    body_schema: BodySchema | None = None,
) -> SegmenterState:
    """One frame: (h, w, 3) uint8 image and joint angles q to the next
    state (pure; CameraSegmenter.segment). With `body_schema`
    assimilated, its tool is self."""
    config = setup.config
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
    links = setup.link_masks(q)
    core = np.logical_or.reduce([mask for mask, _ in links])
    arm_color = previous.arm_color
    if arm_color is None:
        arm_color = learn_arm_color(core, foreground, frame.pixels)
    self_mask = arm_self_mask(
        core, frame.difference, arm_color, background.color,
        band_px=config.self_band_px,
        tolerance=config.arm_color_tolerance,
    )
    tool = _tool_mask(setup, q, body_schema, previous.track_colors, frame)
    closed_track = _NO_TRACK
    if tool is not None:
        self_mask |= tool
        closed_track = body_schema.tool_id
    track_colors = [c.copy() for c in previous.track_colors]
    results = {}
    groups = _components_by_track(
        setup, frame, foreground & ~self_mask, track_colors, closed_track,
        previous.results, results,
    )
    objects = _tracked_objects(
        setup, frame, groups, track_colors, previous.results, results
    )
    objects += _self_objects(setup, links, tool, foreground, frame.pixels)
    return SegmenterState(
        background=background,
        arm_color=arm_color,
        track_colors=track_colors,
        observations=Observations(time_s=t, objects=objects),
        frames_seen=previous.frames_seen + 1,
        results=results,
    )


def _tool_mask(setup: SegmenterSetup, q, body_schema, track_colors,
               frame: _Frame):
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
        setup.plane,
        setup.arm.hand_pose(q),
        polygon_G,
        tool_color,
        frame.difference,
        frame.background.color,
        margin_m=setup.config.tool_margin_m,
        tolerance=setup.config.arm_color_tolerance,
    )


def _components_by_track(
    setup: SegmenterSetup, frame: _Frame, candidates, track_colors,
    closed_track, last_results: dict, results: dict,
) -> dict[int, tuple[list, np.ndarray]]:
    """The components of `candidates`, split by colour, grouped by the
    track their colour continues (or opens, in `track_colors`): track
    -> (parts, each as its label's box and its mask in that box; the
    last part's colour). A component's parts are looked up in
    `last_results` and stored in `results`."""
    config = setup.config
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
                split_angle_rad=setup.split_angle_rad,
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
    setup: SegmenterSetup, frame: _Frame, groups: dict, track_colors: list,
    last_results: dict, results: dict,
) -> list[ObservedObject]:
    """One object per track seen (in track order), each track's colour
    moved towards its object's; an object is looked up in
    `last_results` and stored in `results`."""
    rate = setup.config.track_color_rate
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
                setup.plane, (rows, cols, mask), color, frame.difference,
                frame.background.color, object_id=index,
                upsample=setup.config.contour_upsample,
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


def _self_objects(setup: SegmenterSetup, links, tool, foreground,
                  pixels) -> list:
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
            setup.plane, self_id, mask, box, foreground, pixels,
            min_area=setup.config.min_area_px,
        )
        if obj is not None:
            objects.append(obj)
    return objects
