"""CameraSegmenter: the objects in the overhead camera's image, found by
background subtraction and connected components, tracked by colour, with
the arm's own links and the assimilated tool recognised as self.

Frames: W is the world; image coordinates are (u, v) = (column, row) with
pixel centres at index + 0.5 (the CameraModel's convention).
"""

import copy
from dataclasses import dataclass, field, replace
import functools
import math

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U
from scipy.cluster.vq import kmeans2
import shapely

from tbas_drake.core.arm_model import NUM_JOINTS, WORKING_PLANE_Z, ArmModel
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.core.messages import BodySchema, Observations, ObservedObject

# Touching objects whose colours lie this far apart (seen from the table's
# colour) are split (a red target against a brown branch: about 30°).
_SPLIT_ANGLE_RAD = np.radians(15.0)

# Ids of the arm's own links (is_self objects); tracked objects count up
# from 0 and never reach them.
SELF_ID_BASE = 100
# The assimilated tool's id once it is seen as self (after the links').
SELF_TOOL_ID = SELF_ID_BASE + NUM_JOINTS
# Error of a learned tool polygon (mm-level fits, and the top face seen a
# few mm off the working plane away from the optical axis).
_TOOL_MARGIN_M = 0.003
# Upsampling of an object's mask before contour extraction, so that the
# contour follows the pixel squares' outline, not their centres.
_CONTOUR_UPSAMPLE = 4


@dataclass
class BackgroundModel:
    """The bare table's colour statistics (0..255 per channel)."""

    color: np.ndarray  # (3,) median colour of the table
    sigma: np.ndarray  # (3,) robust spread per channel (noise included)
    threshold: float  # foreground distance threshold (colour units)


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


def learn_background(
    rgb: np.ndarray, *, min_contrast: float = 25.0, noise_factor: float = 5.0
) -> BackgroundModel:
    """The table's colour from one image of the work space: the table fills
    most of the view, so its colour is the image's dominant colour (the
    mode of a coarse colour histogram, refined by a median); its spread
    (robust, from the median absolute deviation) sets the threshold."""
    pixels = rgb.reshape(-1, 3).astype(np.float32)
    bins = np.clip(pixels // 16, 0, 15).astype(np.int64)
    keys = bins[:, 0] * 256 + bins[:, 1] * 16 + bins[:, 2]
    mode = np.bincount(keys).argmax()
    center = np.array([mode // 256, (mode // 16) % 16, mode % 16]) * 16 + 8.0
    for radius in (40.0, 30.0):
        near = np.linalg.norm(pixels - center, axis=1) < radius
        center = np.median(pixels[near], axis=0)
    deviation = np.median(np.abs(pixels[near] - center), axis=0)
    sigma = np.maximum(1.4826 * deviation, 1.0)
    threshold = max(min_contrast, noise_factor * float(np.linalg.norm(sigma)))
    return BackgroundModel(color=center, sigma=sigma, threshold=threshold)


def _inside_convex(x: np.ndarray, y: np.ndarray, polygon: np.ndarray):
    """Which of the points (x, y) (two arrays of one shape) lie inside the
    counter-clockwise convex `polygon` (n, 2)."""
    # All edges at once (edges first, so the reduction runs over whole
    # planes), each cross product term for term as an edge loop's.
    a = polygon[:, :, None, None]
    edge = np.concatenate([polygon[1:], polygon[:1]])[:, :, None, None] - a
    cross = edge[:, 0] * (y - a[:, 1]) - edge[:, 1] * (x - a[:, 0])
    return np.logical_and.reduce(cross >= 0, axis=0)


def _median(values: np.ndarray):
    """np.median(values, axis=0), bit for bit, for a non-empty array
    without NaNs, at a fraction of its overhead (it runs several times per
    object and frame): the middle value, or the mean of the two middle
    values in the array's own precision, as np.median takes it."""
    half = len(values) // 2
    if len(values) % 2:
        return np.partition(values, half, axis=0)[half]
    part = np.partition(values, (half - 1, half), axis=0)
    return (part[half - 1] + part[half]) / 2


def _masked(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """values[mask] for (h, w, k) values and an (h, w) mask, several times
    faster than numpy's boolean index over trailing channels."""
    flat = values.reshape(-1, values.shape[-1])
    return np.take(flat, np.flatnonzero(mask), axis=0)


def _union_box(a, b):
    """The smallest (r0, r1, c0, c1) box holding boxes a and b (None for
    an empty box)."""
    if a is None or b is None:
        return a if b is None else b
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


def _bounding_slices(mask: np.ndarray, margin: int = 0):
    """Row and column slices of the smallest box holding `mask`'s pixels,
    grown by `margin` and clipped to the image (None when it is empty).
    Crops keep the pixels' row-major order, so sums and medians over a
    crop's pixels equal those over the whole image's."""
    rows = np.flatnonzero(mask.any(axis=1))
    if not rows.size:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    r0, c0 = max(rows[0] - margin, 0), max(cols[0] - margin, 0)
    r1 = min(rows[-1] + 1 + margin, mask.shape[0])
    c1 = min(cols[-1] + 1 + margin, mask.shape[1])
    return slice(r0, r1), slice(c0, c1)


def principal_axis_angle(points: np.ndarray, weights: np.ndarray) -> float:
    """The principal axis of weighted points (n, 2), in (-π/2, π/2]."""
    w = weights / weights.sum()
    mean = w @ points
    d = points - mean
    m20 = w @ (d[:, 0] ** 2)
    m02 = w @ (d[:, 1] ** 2)
    m11 = w @ (d[:, 0] * d[:, 1])
    angle = 0.5 * np.arctan2(2 * m11, m20 - m02)
    if angle <= -np.pi / 2:
        angle += np.pi
    return float(angle)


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
    a pixel may still touch it (half a pixel's diagonal plus
    `_TOOL_MARGIN_M`); it is reported as one is_self object (id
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
        base_radius_m: float = 0.05,
        min_area_px: int = 3,
        color_tolerance: float = 0.15,
        self_band_px: int = 2,
        arm_color_tolerance: float = 30.0,
        offset_s: float = 0.0,
        watch_period_s: float | None = None,
    ):
        super().__init__()
        self._camera = camera_model
        self._watch_period_s = watch_period_s
        self._arm = arm_model or ArmModel()
        self._plane_z = plane_z_W
        self._base_radius = base_radius_m
        self._min_area = min_area_px
        self._color_tolerance = color_tolerance
        self._band = self_band_px
        self._arm_color_tolerance = arm_color_tolerance
        self._period_s = period_s
        # The pixel centres' positions in W, once.
        u, v = np.meshgrid(
            np.arange(camera_model.width) + 0.5,
            np.arange(camera_model.height) + 0.5,
        )
        self._pixel_W = camera_model.pixel_to_plane(
            np.column_stack([u.ravel(), v.ravel()]), plane_z_W
        ).reshape(camera_model.height, camera_model.width, 2)
        # The base disc never moves.
        self._base_mask = np.linalg.norm(self._pixel_W, axis=2) < (
            base_radius_m
        )
        base = _bounding_slices(self._base_mask)
        self._base_box = (
            None
            if base is None
            else (base[0].start, base[0].stop, base[1].start, base[1].stop)
        )
        # The same, as contiguous x and y planes.
        self._pixel_x = np.ascontiguousarray(self._pixel_W[..., 0])
        self._pixel_y = np.ascontiguousarray(self._pixel_W[..., 1])
        # W to C, for the pixel boxes of the links' outlines.
        X_CW = camera_model.X_WC.inverse()
        self._R_CW = X_CW.rotation().matrix()
        self._p_CW = X_CW.translation()
        self._pixel_area_m2 = camera_model.meters_per_pixel(plane_z_W) ** 2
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

    # --- the arm as self -------------------------------------------------

    def self_masks(self, q: np.ndarray) -> list[np.ndarray]:
        """One boolean mask per link (the base disc joins link 1): the
        pixels whose centres fall inside the link's outline projected with
        the camera model (the renderer's own coverage rule)."""
        return [mask for mask, _ in self._link_masks(q)]

    def _link_masks(self, q: np.ndarray) -> list:
        """self_masks with, per mask, a box (r0, r1, c0, c1) holding all of
        its pixels (None when it has none)."""
        masks = []
        height, width = self._pixel_W.shape[:2]
        outlines_W = self._arm.link_outlines_W(q)
        # Only the pixels in an outline's bounding box (plus one pixel) can
        # have their centre inside it: test those alone. (The box only
        # bounds the test, so the projection, all outlines at once, need
        # not be the camera model's to the last bit.)
        p_C = np.concatenate(outlines_W) @ self._R_CW[:, :2].T + (
            self._plane_z * self._R_CW[:, 2] + self._p_CW
        )
        u = self._camera.focal_x * p_C[:, 0] / p_C[:, 2] + self._camera.center_x
        v = self._camera.focal_y * p_C[:, 1] / p_C[:, 2] + self._camera.center_y
        first = 0
        for i, outline_W in enumerate(outlines_W):
            corners = slice(first, first + len(outline_W))
            first += len(outline_W)
            c0 = max(math.floor(u[corners].min()) - 1, 0)
            r0 = max(math.floor(v[corners].min()) - 1, 0)
            c1 = min(math.ceil(u[corners].max()) + 2, width)
            r1 = min(math.ceil(v[corners].max()) + 2, height)
            mask = (
                self._base_mask.copy()
                if i == 0
                else np.zeros((height, width), bool)
            )
            box = self._base_box if i == 0 else None
            if r1 > r0 and c1 > c0:
                mask[r0:r1, c0:c1] |= _inside_convex(
                    self._pixel_x[r0:r1, c0:c1],
                    self._pixel_y[r0:r1, c0:c1],
                    outline_W,
                )
                box = _union_box(box, (r0, r1, c0, c1))
            masks.append((mask, box))
        return masks

    # --- the update ------------------------------------------------------

    def _watching(self, context, previous: SegmenterState, t: float):
        """Whether this frame is skipped: once the tool is in the body
        schema, the camera is only watched every `watch_period_s` (a frame
        not looked at is never rendered)."""
        if self._watch_period_s is None or not self._schema.HasValue(context):
            return False
        last = previous.observations.time_s
        return (
            self._schema.Eval(context).assimilated
            and last >= 0.0
            and t - last < self._watch_period_s - 0.5 * self._period_s
        )

    def _update(self, context, state):
        previous = context.get_abstract_state(self._state).get_value()
        t = context.get_time()
        if self._watching(context, previous, t):
            return EventStatus.DidNothing()
        dropped = (
            self._dropped.HasValue(context)
            and self._dropped.Eval(context)[0] > 0.5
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
        background = previous.background
        if background is None:
            background = learn_background(rgb)
        height, width = rgb.shape[:2]
        pixels = rgb.astype(np.float32)
        # pixels - colour, broadcast along whole rows (a 3-channel inner
        # loop costs several times more for the same values).
        difference = (
            pixels.reshape(height, -1) - np.tile(background.color, width)
        ).reshape(pixels.shape)
        # |difference| per pixel, term for term as np.linalg.norm(axis=2).
        squares = difference * difference
        distance = np.sqrt(squares[..., 0] + squares[..., 1] + squares[..., 2])
        foreground = distance > background.threshold

        links = self._link_masks(q)
        core = np.logical_or.reduce([mask for mask, _ in links])
        arm_color = previous.arm_color
        if arm_color is None:
            inner = cv2.erode(core.astype(np.uint8), np.ones((3, 3))) > 0
            inner &= foreground
            if inner.sum() >= 5:
                arm_color = np.median(pixels[inner], axis=0)
        self_mask = core.copy()
        if self._band > 0:
            kernel = np.ones((2 * self._band + 1,) * 2, np.uint8)
            band = cv2.dilate(core.astype(np.uint8), kernel) > 0
            if arm_color is not None:
                # The arm's colour, or a blend of it with the table's (edge
                # pixels and the links' shaded sides).
                # Only the band's pixels can join the self mask: test those.
                towards_arm = arm_color - background.color
                # (np.take: a boolean index of the whole image is slow.)
                band_index = np.flatnonzero(band)
                in_band = np.take(difference.reshape(-1, 3), band_index, axis=0)
                share = np.clip(
                    in_band
                    @ towards_arm
                    / max(towards_arm @ towards_arm, 1e-9),
                    0.0,
                    1.0,
                )
                residual = in_band - share[:, None] * towards_arm
                # |residual| per pixel, term for term as np.linalg.norm.
                squares = residual * residual
                arm_like = np.sqrt(
                    squares[:, 0] + squares[:, 1] + squares[:, 2]
                ) < (self._arm_color_tolerance)
                self_mask.reshape(-1)[band_index] |= arm_like
        tool = self._tool_mask(q, body_schema, previous, difference, background)
        closed_track = -1
        if tool is not None:
            self_mask |= tool
            closed_track = body_schema.tool_id
        candidates = foreground & ~self_mask

        objects = []
        track_colors = [c.copy() for c in previous.track_colors]
        # 16-bit labels when they cannot overflow (the same labels, three
        # times faster than OpenCV's 32-bit path).
        max_labels = ((height + 1) // 2) * ((width + 1) // 2) + 1
        count, labels, stats, _ = cv2.connectedComponentsWithStats(
            candidates.astype(np.uint8),
            connectivity=8,
            ltype=cv2.CV_16U if max_labels <= 0xFFFF else cv2.CV_32S,
        )
        last_results, results = previous.results, {}
        table_key = background.color.tobytes()
        # By track: the components' parts, each as its label's box (r0,
        # r1, c0, c1) and its mask in that box (no full-image masks).
        groups: dict[int, list] = {}
        group_colors: dict[int, np.ndarray] = {}
        for label in range(1, count):
            x, y, w, h, area = stats[label, :5]
            if area < self._min_area:
                continue
            box = slice(y, y + h), slice(x, x + w)
            component = labels[box] == label
            key = (table_key, y, x, h, w, component.tobytes())
            key += (rgb[box].tobytes(),)
            colored_parts = last_results.get(key)
            if colored_parts is None:
                colored_parts = self._colored_parts(
                    pixels[box], difference[box], distance[box], component
                )
            results[key] = colored_parts
            for part, color in colored_parts:
                index = self._match_track(
                    color / 255.0, track_colors, closed=closed_track
                )
                groups.setdefault(index, []).append(
                    ((y, y + h, x, x + w), part)
                )
                group_colors[index] = color
        for index, parts in sorted(groups.items()):
            color = group_colors[index]
            track_colors[index] = (
                0.9 * track_colors[index] + 0.1 * color / 255.0
            )
            rows, cols, mask = self._object_crop(parts, (height, width))
            key = (table_key, rows.start, rows.stop, cols.start, cols.stop)
            key += (mask.tobytes(), color.tobytes(), rgb[rows, cols].tobytes())
            obj = last_results.get(key, False)
            if obj is False:
                obj = self._describe(
                    index, rows, cols, mask, color, difference, background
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
        selves = [
            (SELF_ID_BASE + i, mask, box)
            for i, (mask, box) in enumerate(links)
        ]
        if tool is not None:
            tool_box = _bounding_slices(tool)
            if tool_box is not None:
                selves.append((
                    SELF_TOOL_ID,
                    tool,
                    (tool_box[0].start, tool_box[0].stop,
                     tool_box[1].start, tool_box[1].stop),
                ))
        for self_id, link_mask, box in selves:
            if box is None:
                continue
            # The box holds all of the link's pixels, in row-major order:
            # sums and medians over them are the whole image's.
            box = slice(box[0], box[1]), slice(box[2], box[3])
            mask = link_mask[box] & foreground[box]
            area = int(np.count_nonzero(mask))
            if area >= self._min_area:
                weights = np.ones(area)
                points = _masked(self._pixel_W[box], mask)
                objects.append(
                    ObservedObject(
                        id=self_id,
                        color=tuple(
                            _median(_masked(pixels[box], mask)) / 255.0
                        ),
                        center_W=weights @ points / weights.sum(),
                        axis_angle_rad=principal_axis_angle(points, weights),
                        contour_W=np.zeros((0, 2)),
                        area_m2=float(area) * self._pixel_area_m2,
                        is_self=True,
                    )
                )
        return SegmenterState(
            background=background,
            arm_color=arm_color,
            track_colors=track_colors,
            observations=Observations(time_s=t, objects=objects),
            frames_seen=previous.frames_seen + 1,
            results=results,
        )

    def _pixel_area(self) -> float:
        return self._pixel_area_m2

    def _tool_mask(self, q, body_schema, previous, difference, background):
        """The pixels of the assimilated tool (None while the body schema
        holds none): its polygon carried to the hand pose X_WG, the pixels
        whose centres it covers, and, in the band around it where a
        pixel's square may still overlap it (polygon error included), the
        pixels whose colour is a blend of the tool's (its track's) and the
        table's."""
        if (
            body_schema is None
            or not body_schema.assimilated
            or body_schema.tool_polygon_G is None
            or len(body_schema.tool_polygon_G) < 3
        ):
            return None
        x, y, phi = self._arm.hand_pose(q)
        c, s = math.cos(phi), math.sin(phi)
        polygon_G = np.asarray(body_schema.tool_polygon_G, float)
        polygon_W = polygon_G @ np.array([[c, s], [-s, c]]) + (x, y)
        shape = shapely.Polygon(polygon_W)
        if not shape.is_valid:
            shape = shape.buffer(0)
        pixel_m = math.sqrt(self._pixel_area_m2)
        reach = shape.buffer(pixel_m * math.sqrt(0.5) + _TOOL_MARGIN_M)
        height, width = difference.shape[:2]
        # Only the pixels whose centres fall in the band's box (plus one
        # pixel) are tested.
        uv = self._camera.plane_to_pixel(
            np.asarray(reach.exterior.coords), self._plane_z
        )
        c0 = max(math.floor(uv[:, 0].min()) - 1, 0)
        r0 = max(math.floor(uv[:, 1].min()) - 1, 0)
        c1 = min(math.ceil(uv[:, 0].max()) + 2, width)
        r1 = min(math.ceil(uv[:, 1].max()) + 2, height)
        mask = np.zeros((height, width), bool)
        if r1 <= r0 or c1 <= c0:
            return mask
        box = slice(r0, r1), slice(c0, c1)
        px, py = self._pixel_x[box], self._pixel_y[box]
        core = shapely.contains_xy(shape, px, py)
        band = shapely.contains_xy(reach, px, py) & ~core
        mask[box] = core
        tool_id = body_schema.tool_id
        if 0 <= tool_id < len(previous.track_colors) and band.any():
            # The tool's colour, or a blend of it with the table's (as the
            # links' band).
            towards_tool = previous.track_colors[tool_id] * 255.0 - (
                background.color
            )
            in_band = difference[box][band]
            share = np.clip(
                in_band @ towards_tool
                / max(towards_tool @ towards_tool, 1e-9),
                0.0,
                1.0,
            )
            residual = in_band - share[:, None] * towards_tool
            tool_like = np.linalg.norm(residual, axis=1) < (
                self._arm_color_tolerance
            )
            mask[box][band] = tool_like
        return mask

    def _colored_parts(self, pixels, difference, distance, component) -> list:
        """The component split by colour (see _split_by_colour), as (part,
        colour) pairs: the colour of a part is the median of its more
        contrasted half (edge pixels blend with the table)."""
        solid = self._solid_half(distance, component)
        parts = self._split_by_colour(difference, distance, component, solid)
        colored = []
        for part in parts:
            if part is not component:
                solid = self._solid_half(distance, part)
            colored.append((part, _median(_masked(pixels, solid))))
        return colored

    @staticmethod
    def _solid_half(distance, component) -> np.ndarray:
        """The component's more contrasted half: its pixels at least as far
        from the table's colour as their median."""
        return component & (distance >= _median(distance[component]))

    def _split_by_colour(self, difference, distance, component, solid) -> list:
        """The component as one mask per colour in it: two objects of
        different colours that touch (a target against the tool) make one
        connected component. A pixel's colour is a blend of an object's and
        the table's, so its direction away from the table's colour is the
        object's whatever the blend: the directions of the component's more
        contrasted half (`solid`, see _solid_half) are split in two by
        k-means, and when the two differ by more than `_SPLIT_ANGLE_RAD`
        each pixel goes to the nearer. Unsplit, the list holds `component`
        itself."""
        if np.count_nonzero(solid) < 2 * self._min_area:
            return [component]
        # The directions channel by channel (reductions over a trailing
        # axis of 3 are slow).
        solid_distance = distance[solid]
        channels = [
            difference[..., c][solid] / solid_distance for c in range(3)
        ]
        spread = 0.5 * np.sin(_SPLIT_ANGLE_RAD)
        # A standard deviation is at most half the range (Popoviciu), so a
        # range well below twice the spread settles the test for a
        # fraction of np.std's cost.
        half_range = max(0.5 * (c.max() - c.min()) for c in channels)
        if half_range < (1 - 1e-3) * spread:
            return [component]
        samples = np.column_stack(channels)
        if samples.std(axis=0).max() < spread:
            return [component]
        samples = samples.astype(float)
        directions = difference / np.maximum(distance, 1e-9)[..., None]
        centers, _ = kmeans2(samples, 2, minit="++", seed=0)
        centers /= np.linalg.norm(centers, axis=1, keepdims=True)
        if centers[0] @ centers[1] > np.cos(_SPLIT_ANGLE_RAD):
            return [component]
        near_first = directions @ centers[0] >= directions @ centers[1]
        parts = [component & near_first, component & ~near_first]
        if min(part.sum() for part in parts) < self._min_area:
            return [component]
        return parts

    def _match_track(
        self, color: np.ndarray, track_colors: list, closed: int = -1
    ) -> int:
        """The track of the nearest colour within tolerance (never the
        `closed` one: the assimilated tool's), else a new track."""
        if track_colors:
            distances = [
                math.inf if k == closed else np.linalg.norm(color - c)
                for k, c in enumerate(track_colors)
            ]
            best = int(np.argmin(distances))
            if distances[best] < self._color_tolerance:
                return best
        track_colors.append(color.copy())
        return len(track_colors) - 1

    @staticmethod
    def _object_crop(parts: list, image_shape: tuple[int, int]):
        """The rows and columns of the image holding the object made of
        `parts` ((r0, r1, c0, c1) box, mask in it), with one pixel of
        margin for the outline, and its mask there."""
        r0, r1, c0, c1 = functools.reduce(_union_box, [b for b, _ in parts])
        r0, c0 = max(r0 - 1, 0), max(c0 - 1, 0)
        r1, c1 = min(r1 + 1, image_shape[0]), min(c1 + 1, image_shape[1])
        mask = np.zeros((r1 - r0, c1 - c0), bool)
        for (p0, p1, q0, q1), part in parts:
            mask[p0 - r0 : p1 - r0, q0 - c0 : q1 - c0] |= part
        return slice(r0, r1), slice(c0, c1), mask

    def _describe(
        self,
        index: int,
        rows: slice,
        cols: slice,
        mask: np.ndarray,
        color: np.ndarray,
        difference: np.ndarray,
        background: BackgroundModel,
    ) -> ObservedObject | None:
        """The object whose pixels are `mask` in the image's crop `rows`,
        `cols` (the same pixels, in the same order, as the whole
        image's)."""
        difference = difference[rows, cols]
        pixel_W = self._pixel_W[rows, cols]
        # Coverage of each pixel by the object: the projection of its colour
        # change onto the object's own contrast against the table.
        contrast = color - background.color
        coverage = np.clip(
            _masked(difference, mask)
            @ contrast
            / max(contrast @ contrast, 1e-9),
            0.0,
            1.0,
        )
        if coverage.sum() <= 0:
            return None
        points = _masked(pixel_W, mask)
        center = coverage @ points / coverage.sum()
        solid = np.zeros(mask.shape, np.uint8)
        solid[mask] = coverage >= 0.5
        contour = self._contour_W(
            solid if solid.any() else mask.astype(np.uint8),
            offset_px=(cols.start, rows.start),
        )
        return ObservedObject(
            id=index,
            color=tuple(float(c) for c in color / 255.0),
            center_W=center,
            axis_angle_rad=principal_axis_angle(points, coverage),
            contour_W=contour,
            area_m2=float(coverage.sum()) * self._pixel_area_m2,
        )

    def _contour_W(self, mask: np.ndarray, offset_px=(0, 0)) -> np.ndarray:
        """The outer outline of the largest piece of `mask`, in W,
        following the pixel squares' edges (to 1/8 pixel); `mask` is the
        image's crop whose corner is at (column, row) `offset_px`."""
        k = _CONTOUR_UPSAMPLE
        # The mask's bounding box with a one-pixel margin (the same outline,
        # shifted, for a fraction of the work).
        x, y, w, h = cv2.boundingRect(mask)
        if not w:
            return np.zeros((0, 2))
        r0, c0 = max(y - 1, 0), max(x - 1, 0)
        r1 = min(y + h + 1, mask.shape[0])
        c1 = min(x + w + 1, mask.shape[1])
        big = cv2.resize(
            np.ascontiguousarray(mask[r0:r1, c0:c1]),
            None,
            fx=k,
            fy=k,
            interpolation=cv2.INTER_NEAREST,
        )
        contours, _ = cv2.findContours(
            big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
        )
        if not contours:
            return np.zeros((0, 2))
        largest = max(contours, key=cv2.contourArea)[:, 0, :]
        uv = (largest.astype(float) + 0.5) / k + (c0, r0)
        uv = uv + offset_px
        return self._camera.pixel_to_plane(uv, self._plane_z)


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
) -> CameraSegmenter:
    system = builder.AddNamedSystem(
        name,
        CameraSegmenter(
            camera_model,
            period_s=1.0 / rate_hz,
            arm_model=arm_model,
            watch_period_s=None if watch_rate_hz is None else 1 / watch_rate_hz,
        ),
    )
    builder.Connect(color_image_port, system.GetInputPort("color_image"))
    builder.Connect(arm_state_port, system.GetInputPort("arm_state"))
    if frame_dropped_port is not None:
        builder.Connect(
            frame_dropped_port, system.GetInputPort("frame_dropped")
        )
    return system
