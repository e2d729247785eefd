"""VisualHapticMemory: the likelihood map of where the hidden target is.

A grid over the table (1 cm cells by default) holds the probability that the
target's centre is in each cell. It starts uniform over the table and is
updated, Bayes-style, from what the robot senses (Sec. III-C, Fig. 8):

- camera: where the camera sees the table and no target, the target is not
  (the screen's region, known to the robot because it sees the screen, and
  what lies outside the field of view stay possible); a target seen
  concentrates the map at what was seen;
- action history: where the tool polygon (body schema, carried into W by
  hand_state) passed without contact, the target's centre is not within its
  radius of the tool;
- contact: the target touches the tool at the contact point from outside,
  so its centre lies at its radius from the polygon, near the contact point
  (an arc on the far side of the contacted face);
- push: when the contact ends, the associative memory's displacement
  distribution for the contact's impulse moves the probability along the
  push (a convolution).

Grid convention (also for users of the `likelihood` output):
probability[i, j] is the cell [x0 + j·c, x0 + (j+1)·c) × [y0 + i·c,
y0 + (i+1)·c), with (x0, y0) = Likelihood.origin_W (lower-left corner) and
c = Likelihood.cell_m; rows go along y, columns along x.

Sign convention (ContactLineSolver's): ContactEstimate.force_W and
impulse_W are what the tool applies to the touched object, so the target is
pushed along +impulse_W; the sign is checked against the contacted face's
outward normal when the tool polygon is known.

Frames: W is the world; G the grip frame (hand_state gives X_WG as x, y, φ).
"""

from dataclasses import dataclass
import functools
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from scipy import ndimage
import shapely

from tbas_drake.core.arm_model import BARE_REACH_M
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.core.messages import (
    HAND_STATE_SIZE,
    BodySchema,
    ContactEstimate,
    Likelihood,
    Observations,
)
from tbas_drake.core.ties import first_max
from tbas_drake.sensation.associative_memory import AssociativeMemory, predict

BLINDER_HEIGHT_M = 0.25  # the default screen height (BlinderConfig)


@dataclass(frozen=True)
class GridSpec:
    """The grid's extent in W and its cell size; `table_radius_m` bounds
    the working half disc the target may be in."""

    x_range: tuple[float, float] = (-1.0, 1.0)
    y_range: tuple[float, float] = (0.0, 1.1)
    cell_m: float = 0.01
    table_radius_m: float = 1.1

    @property
    def nx(self) -> int:
        return int(round((self.x_range[1] - self.x_range[0]) / self.cell_m))

    @property
    def ny(self) -> int:
        return int(round((self.y_range[1] - self.y_range[0]) / self.cell_m))

    @property
    def shape(self) -> tuple[int, int]:
        return (self.ny, self.nx)

    @property
    def origin_W(self) -> np.ndarray:
        return np.array([self.x_range[0], self.y_range[0]], dtype=float)

    def centers(self) -> tuple[np.ndarray, np.ndarray]:
        """(X, Y), each (ny, nx): the cell centres."""
        xs = self.x_range[0] + (np.arange(self.nx) + 0.5) * self.cell_m
        ys = self.y_range[0] + (np.arange(self.ny) + 0.5) * self.cell_m
        return np.meshgrid(xs, ys)

    def index_of(self, point_W) -> tuple[int, int]:
        """(row, column) of the cell holding a point."""
        j = int(math.floor((point_W[0] - self.x_range[0]) / self.cell_m))
        i = int(math.floor((point_W[1] - self.y_range[0]) / self.cell_m))
        return i, j

    def support(self) -> np.ndarray:
        """Cells the target's centre may be in: on the half disc."""
        X, Y = self.centers()
        return (Y > 0.0) & (np.hypot(X, Y) <= self.table_radius_m)


@functools.lru_cache(maxsize=16)
def _cell_geometry(grid: GridSpec):
    """(X, Y, distance from the base) of the cell centres, read-only and
    computed once per grid (the updates use them at every event)."""
    X, Y = grid.centers()
    R = np.hypot(X, Y)
    for a in (X, Y, R):
        a.setflags(write=False)
    return X, Y, R


@dataclass(frozen=True)
class Occluder:
    """An opaque screen the robot sees in its camera image: a horizontal
    rectangle at `height_m` above the table."""

    x_range: tuple[float, float] = (-0.35, 0.35)
    y_range: tuple[float, float] = (0.55, 0.95)
    height_m: float = BLINDER_HEIGHT_M

    def corners_W(self) -> np.ndarray:
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


@dataclass(frozen=True)
class EvidenceParameters:
    """How much each kind of evidence is trusted."""

    camera_miss_probability: float = 0.02  # target in view yet not seen
    seen_sigma_m: float = 0.01  # spread of a seen target's centre
    sweep_pass_probability: float = 0.02  # tool passed, contact not felt
    sweep_margin_m: float = 0.005  # clearance kept below the radius
    contact_radial_sigma_m: float = 0.01
    contact_along_sigma_m: float = 0.015
    floor: float = 1e-12  # no cell of the support ever reaches zero
    color_tolerance: float = 0.3  # RGB distance to the target's colour
    target_top_z_m: float = 0.04  # the height the camera sees the target at


def transform_polygon(polygon_G: np.ndarray, pose_WG) -> np.ndarray:
    """(n, 2) points of G carried into W by the planar pose (x, y, φ)."""
    x, y, phi = pose_WG[:3]
    c, s = math.cos(phi), math.sin(phi)
    P = np.asarray(polygon_G, dtype=float)
    return np.column_stack(
        [c * P[:, 0] - s * P[:, 1] + x, s * P[:, 0] + c * P[:, 1] + y]
    )


def distance_to_polygon(points: np.ndarray, polygon: np.ndarray):
    """For (n, 2) points: distance to the polygon's boundary, the nearest
    boundary point, and whether the point is inside."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    polygon = np.asarray(polygon, dtype=float)
    best = np.full(len(points), np.inf)
    nearest = np.zeros_like(points)
    # All edges at once: (points, edges) arrays; the first nearest edge
    # wins a tie, as in an edge-by-edge scan.
    a = polygon
    ab = np.roll(polygon, -1, axis=0) - a
    length2 = ab[:, 0] * ab[:, 0] + ab[:, 1] * ab[:, 1]
    valid = length2 > 0.0
    if np.any(valid) and len(points):
        a, ab, length2 = a[valid], ab[valid], length2[valid]
        px, py = points[:, 0, None], points[:, 1, None]
        t = np.clip(
            ((px - a[:, 0]) * ab[:, 0] + (py - a[:, 1]) * ab[:, 1]) / length2,
            0.0,
            1.0,
        )
        qx = a[:, 0] + t * ab[:, 0]
        qy = a[:, 1] + t * ab[:, 1]
        d = np.hypot(px - qx, py - qy)
        k = np.argmin(d, axis=1)
        rows = np.arange(len(points))
        best = d[rows, k]
        nearest = np.column_stack([qx[rows, k], qy[rows, k]])
    inside = shapely.contains_xy(
        shapely.Polygon(polygon), points[:, 0], points[:, 1]
    )
    return best, nearest, np.asarray(inside, dtype=bool)


def outward_normal_at(polygon: np.ndarray, point) -> np.ndarray:
    """The outward unit normal of the polygon edge nearest `point` (the
    polygon counter-clockwise)."""
    polygon = np.asarray(polygon, dtype=float)
    if shapely.Polygon(polygon).exterior.is_ccw is False:
        polygon = polygon[::-1]
    point = np.asarray(point, dtype=float)
    best, normal = np.inf, np.zeros(2)
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        ab = b - a
        length = float(np.hypot(*ab))
        if length <= 0.0:
            continue
        t = np.clip(float((point - a) @ ab) / length**2, 0.0, 1.0)
        d = float(np.hypot(*(point - (a + t * ab))))
        if d < best:
            best, normal = d, np.array([ab[1], -ab[0]]) / length
    return normal


def _window(grid: GridSpec, center, half_width_m: float):
    """Row and column slices of the cells within a square around center."""
    i0, j0 = grid.index_of(np.asarray(center) - half_width_m)
    i1, j1 = grid.index_of(np.asarray(center) + half_width_m)
    i0, j0 = max(i0, 0), max(j0, 0)
    i1, j1 = min(i1 + 1, grid.ny), min(j1 + 1, grid.nx)
    return slice(i0, max(i0, i1)), slice(j0, max(j0, j1))


def _bounding_window(grid: GridSpec, points: np.ndarray, margin_m: float):
    lo, hi = points.min(axis=0) - margin_m, points.max(axis=0) + margin_m
    i0, j0 = grid.index_of(lo)
    i1, j1 = grid.index_of(hi)
    i0, j0 = max(i0, 0), max(j0, 0)
    i1, j1 = min(i1 + 1, grid.ny), min(j1 + 1, grid.nx)
    return slice(i0, max(i0, i1)), slice(j0, max(j0, j1))


def visible_mask(
    grid: GridSpec,
    occluders=(),
    camera_model: CameraModel | None = None,
    z_W: float = 0.04,
) -> np.ndarray:
    """Cells where the camera would see a target centred there: inside the
    image and not behind a screen. With a camera model the screens are
    projected (a screen above the table hides a larger region of it);
    without, each screen hides the table right below it."""
    X, Y = grid.centers()
    points = np.column_stack([X.ravel(), Y.ravel()])
    if camera_model is None:
        visible = np.ones(len(points), dtype=bool)
        for occluder in occluders:
            (x0, x1), (y0, y1) = occluder.x_range, occluder.y_range
            visible &= ~(
                (points[:, 0] >= x0)
                & (points[:, 0] <= x1)
                & (points[:, 1] >= y0)
                & (points[:, 1] <= y1)
            )
        return visible.reshape(grid.shape)
    uv = camera_model.plane_to_pixel(points, z_W)
    visible = (
        (uv[:, 0] >= 0)
        & (uv[:, 0] < camera_model.width)
        & (uv[:, 1] >= 0)
        & (uv[:, 1] < camera_model.height)
    )
    for occluder in occluders:
        corners = camera_model.plane_to_pixel(
            occluder.corners_W(), occluder.height_m
        )
        image = shapely.Polygon(corners)
        visible &= ~np.asarray(
            shapely.intersects_xy(image, uv[:, 0], uv[:, 1]), dtype=bool
        )
    return visible.reshape(grid.shape)


# Segments per quarter circle of the swept region's rounded corners: the
# buffered outline then lies within clearance · (1 − cos(π/256)) (2 µm for
# the default 2.5 cm) inside the exact offset curve.
_SWEEP_QUAD_SEGMENTS = 64


def swept_mask(
    grid: GridSpec,
    polygon_G: np.ndarray,
    pose_from,
    pose_to,
    clearance_m: float,
) -> np.ndarray:
    """Cells within `clearance_m` of (or inside) the tool polygon anywhere
    along the straight pose interpolation from `pose_from` to `pose_to`
    (poses every half cell of the largest vertex travel).

    The polygon grown by the clearance (GEOS buffer, see
    _SWEEP_QUAD_SEGMENTS) is made and prepared once per polygon, in G; the
    cell centres of the sweep's bounding window are taken into G at each
    pose and tested against it (growing each pose's polygon and uniting is
    growing their union). An invalid polygon falls back to the exact
    point-to-edge distances."""
    mask = np.zeros(grid.shape, dtype=bool)
    pose_from = np.asarray(pose_from, float)[:3]
    pose_to = np.asarray(pose_to, float)[:3]
    P = np.ascontiguousarray(polygon_G, dtype=float)
    start = transform_polygon(P, pose_from)
    end = transform_polygon(P, pose_to)
    travel = float(np.max(np.hypot(*(end - start).T)))
    steps = max(1, int(math.ceil(travel / (0.5 * grid.cell_m))))
    X, Y, _ = _cell_geometry(grid)
    # transform_polygon at every pose, all at once (the same operations,
    # term for term; math.cos and math.sin as transform_polygon's).
    k = np.arange(steps + 1)[:, None]
    poses = pose_from + (pose_to - pose_from) * k / steps
    c = np.array([math.cos(phi) for phi in poses[:, 2].tolist()])[:, None]
    s = np.array([math.sin(phi) for phi in poses[:, 2].tolist()])[:, None]
    polygons_W = np.stack(
        [
            c * P[:, 0] - s * P[:, 1] + poses[:, 0, None],
            s * P[:, 0] + c * P[:, 1] + poses[:, 1, None],
        ],
        axis=-1,
    )
    rows, cols = _bounding_window(
        grid, polygons_W.reshape(-1, 2), max(clearance_m, 0.0) + 1e-9
    )
    if rows.start == rows.stop or cols.start == cols.stop:
        return mask
    grown = _grown_polygon(P.shape, P.tobytes(), float(clearance_m))
    px = X[rows, cols].ravel()
    py = Y[rows, cols].ravel()
    if grown is not None:
        hit = np.zeros(px.shape, dtype=bool)
        for (x, y, _), cos_phi, sin_phi in zip(poses, c[:, 0], s[:, 0]):
            todo = np.flatnonzero(~hit)
            dx, dy = px[todo] - x, py[todo] - y
            hit[todo] = shapely.contains_xy(
                grown, cos_phi * dx + sin_phi * dy, cos_phi * dy - sin_phi * dx
            )
        mask[rows, cols] = hit.reshape(
            rows.stop - rows.start, cols.stop - cols.start
        )
        return mask
    px = px[None, :, None]
    py = py[None, :, None]
    hit = np.zeros(px.shape[1], dtype=bool)
    chunk = max(1, 400_000 // max(px.shape[1] * len(polygon_G), 1))
    for k0 in range(0, len(polygons_W), chunk):
        hit |= _near_or_inside(polygons_W[k0 : k0 + chunk], px, py, clearance_m)
    mask[rows, cols] = hit.reshape(
        rows.stop - rows.start, cols.stop - cols.start
    )
    return mask


@functools.lru_cache(maxsize=32)
def _grown_polygon(shape: tuple, data: bytes, clearance_m: float):
    """The polygon `data` (in G) grown by `clearance_m` (as it is for a
    clearance ≤ 0), prepared; None if the polygon is not valid."""
    polygon = shapely.Polygon(np.frombuffer(data, dtype=float).reshape(shape))
    if not polygon.is_valid:
        return None
    if clearance_m > 0.0:
        polygon = polygon.buffer(clearance_m, quad_segs=_SWEEP_QUAD_SEGMENTS)
    shapely.prepare(polygon)
    return polygon


def _near_or_inside(polygons_W, px, py, clearance_m: float) -> np.ndarray:
    """For points (1, n, 1) and polygons (k, m, 2): whether each point is
    within `clearance_m` of, or inside, any of the polygons. The distances
    are distance_to_polygon's, term for term; inside is the even-odd rule,
    which may differ from shapely's only on the boundary, where the
    distance (0) already decides when the clearance is positive."""
    a = polygons_W
    b = np.roll(polygons_W, -1, axis=1)
    ab = b - a
    ax, ay = a[:, None, :, 0], a[:, None, :, 1]
    bx, by = b[:, None, :, 0], b[:, None, :, 1]
    abx, aby = ab[:, None, :, 0], ab[:, None, :, 1]
    length2 = abx * abx + aby * aby
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(((px - ax) * abx + (py - ay) * aby) / length2, 0.0, 1.0)
        d = np.hypot(px - (ax + t * abx), py - (ay + t * aby))
        d = np.where(length2 > 0.0, d, np.inf)
        near = np.any(d < clearance_m, axis=(0, 2))
        if clearance_m <= 0.0:
            inside = np.zeros(px.shape[1], dtype=bool)
            for polygon in polygons_W:
                inside |= np.asarray(
                    shapely.contains_xy(
                        shapely.Polygon(polygon), px.ravel(), py.ravel()
                    ),
                    dtype=bool,
                )
            return near | inside
        crosses = (ay > py) != (by > py)
        x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
        odd = np.sum(crosses & (px < x_cross), axis=2) % 2 == 1
    return near | np.any(odd, axis=0)


def contact_likelihood(
    grid: GridSpec,
    contact_point_W,
    radius_m: float,
    *,
    polygon_W: np.ndarray | None = None,
    push_direction_W=None,
    radial_sigma_m: float = 0.01,
    along_sigma_m: float = 0.015,
    background: float = 1e-6,
) -> np.ndarray:
    """The likelihood of a contact at `contact_point_W`: the target's centre
    is at its radius from the tool polygon, its nearest polygon point near
    the contact point (an arc on the far side of the face). Without the
    polygon: at its radius from the point along the push direction, or on
    the whole ring when that is unknown too."""
    L = np.full(grid.shape, background)
    p = np.asarray(contact_point_W, dtype=float)
    half = radius_m + 5.0 * max(radial_sigma_m, along_sigma_m)
    rows, cols = _window(grid, p, half)
    if rows.start == rows.stop or cols.start == cols.stop:
        return L
    X, Y, _ = _cell_geometry(grid)
    points = np.column_stack([X[rows, cols].ravel(), Y[rows, cols].ravel()])
    if polygon_W is not None:
        d, nearest, inside = distance_to_polygon(points, polygon_W)
        along2 = np.sum((nearest - p) ** 2, axis=1)
        value = np.exp(-0.5 * ((d - radius_m) / radial_sigma_m) ** 2) * np.exp(
            -0.5 * along2 / along_sigma_m**2
        )
        value[inside] = 0.0
    elif push_direction_W is not None:
        u = np.asarray(push_direction_W, float)
        u = u / np.linalg.norm(u)
        center = p + radius_m * u
        value = np.exp(
            -0.5 * np.sum((points - center) ** 2, axis=1) / along_sigma_m**2
        )
    else:
        r = np.hypot(points[:, 0] - p[0], points[:, 1] - p[1])
        value = np.exp(-0.5 * ((r - radius_m) / radial_sigma_m) ** 2)
    L[rows, cols] = np.maximum(
        value.reshape(rows.stop - rows.start, cols.stop - cols.start),
        background,
    )
    return L


def push_convolve(
    probability: np.ndarray,
    grid: GridSpec,
    direction_W,
    mean_m: float,
    sigma_m: float,
    lateral_sigma_m: float,
    *,
    nodes_along: int = 9,
    nodes_across: int = 5,
) -> np.ndarray:
    """Moves the probability along `direction_W` by a displacement ~
    N(mean, σ²) truncated at 0, spread across by N(0, lateral σ²): the sum
    of bilinear shifts over a Gauss–Hermite tensor grid of displacements.
    Mass shifted off the grid is lost (the caller renormalises)."""
    u = np.asarray(direction_W, dtype=float)
    u = u / np.linalg.norm(u)
    n = np.array([-u[1], u[0]])
    x_along, w_along = np.polynomial.hermite_e.hermegauss(nodes_along)
    x_across, w_across = np.polynomial.hermite_e.hermegauss(nodes_across)
    if sigma_m <= 0.0:
        x_along, w_along = np.zeros(1), np.ones(1)
    if lateral_sigma_m <= 0.0:
        x_across, w_across = np.zeros(1), np.ones(1)
    out = np.zeros_like(probability)
    total_weight = float(np.sum(w_along) * np.sum(w_across))
    for xa, wa in zip(x_along, w_along):
        s = max(0.0, mean_m + sigma_m * xa)
        for xc, wc in zip(x_across, w_across):
            shift_W = s * u + lateral_sigma_m * xc * n
            out += (wa * wc / total_weight) * ndimage.shift(
                probability,
                (shift_W[1] / grid.cell_m, shift_W[0] / grid.cell_m),
                order=1,
                mode="constant",
                cval=0.0,
                prefilter=False,
            )
    return out


def find_target(
    observations: Observations,
    body_schema: BodySchema,
    color,
    radius_m: float,
    color_tolerance: float = 0.3,
):
    """The observed object that is the target: not the arm, not the tool,
    of the target's colour (or, with no colour known, of about its size)."""
    best, best_score = None, math.inf
    full_area = math.pi * radius_m**2
    for obj in observations.objects:
        if obj.is_self or (
            body_schema.tool_id >= 0 and obj.id == body_schema.tool_id
        ):
            continue
        if color is not None:
            score = float(
                np.linalg.norm(
                    np.asarray(obj.color, float) - np.asarray(color, float)
                )
            )
            if score > color_tolerance:
                continue
        else:
            if not 0.0 < obj.area_m2 <= 2.5 * full_area:
                continue
            score = abs(obj.area_m2 - full_area)
        if score < best_score:
            best, best_score = obj, score
    return best


def entropy_bits(probability: np.ndarray) -> float:
    p = probability[probability > 0]
    return float(-np.sum(p * np.log2(p)))


def tool_reach_m(
    body_schema: BodySchema, bare_reach_m: float = BARE_REACH_M
) -> float:
    """The bare arm's reach plus the tool polygon's extent from Go."""
    polygon = body_schema.tool_polygon_G
    if not body_schema.assimilated or polygon is None or len(polygon) == 0:
        return bare_reach_m
    return bare_reach_m + float(np.max(np.hypot(*np.asarray(polygon).T)))


def summarize(
    probability: np.ndarray, grid: GridSpec, reach_m: float, time_s: float
) -> Likelihood:
    X, Y, R = _cell_geometry(grid)
    # Ties (a flat prior): the first cell in row-major order.
    i, j = np.unravel_index(first_max(probability), probability.shape)
    return Likelihood(
        time_s=time_s,
        origin_W=grid.origin_W.copy(),
        cell_m=grid.cell_m,
        probability=probability.copy(),
        most_likely_W=np.array([X[i, j], Y[i, j]]),
        entropy_bits=entropy_bits(probability),
        mass_within_reach=float(np.sum(probability[R <= reach_m])),
    )


def mass_within(likelihood: Likelihood, point_W, radius_m: float) -> float:
    """Probability mass of cells whose centre is within radius of a point
    (the record's mass_within_5cm_of_truth)."""
    P = likelihood.probability
    ny, nx = P.shape
    x0, y0 = likelihood.origin_W
    c = likelihood.cell_m
    xs = x0 + (np.arange(nx) + 0.5) * c
    ys = y0 + (np.arange(ny) + 0.5) * c
    # Only the cells within the radius along each axis can be near (a
    # hypotenuse is never shorter than a side): the same cells, in the
    # same order, as a test of the whole grid.
    columns = np.flatnonzero(np.abs(xs - point_W[0]) <= radius_m)
    rows = np.flatnonzero(np.abs(ys - point_W[1]) <= radius_m)
    if not columns.size or not rows.size:
        return 0.0
    window = (
        slice(rows[0], rows[-1] + 1),
        slice(columns[0], columns[-1] + 1),
    )
    near = (
        np.hypot(xs[window[1]] - point_W[0], ys[window[0], None] - point_W[1])
        <= radius_m
    )
    return float(np.sum(P[window][near]))


# Layout of the bookkeeping discrete state.
_PREVIOUS_POSE = slice(0, 3)
_HAVE_PREVIOUS = 3
_WAS_IN_CONTACT = 4
_CONTACT_COUNT = 5
_ONSET_POINT = slice(6, 8)
_LAST_POINT = slice(8, 10)
_OBSERVATION_TIME = 10
_UPDATE_TIME = 11
_REACH = 12
_BOOK_SIZE = 13


class VisualHapticMemory(LeafSystem):
    """The likelihood map of the hidden target's centre (see the module
    docstring for the evidence and the grid convention). The grid is the
    system's discrete state (flattened), updated periodically.

    .. pydrake_system::

        name: VisualHapticMemory
        input_ports:
        - contact
        - observations
        - hand_state
        - body_schema
        output_ports:
        - likelihood
    """

    def __init__(
        self,
        memory: AssociativeMemory,
        *,
        grid: GridSpec = GridSpec(),
        occluders=(Occluder(),),
        camera_model: CameraModel | None = None,
        update_period_s: float = 0.05,
        bare_reach_m: float = BARE_REACH_M,
        parameters: EvidenceParameters = EvidenceParameters(),
    ):
        super().__init__()
        self._memory = memory
        self._grid = grid
        self._parameters = parameters
        self._bare_reach_m = bare_reach_m
        self._radius_m = memory.target_radius_m
        self._support = grid.support()
        self._outside = ~self._support
        self._visible = visible_mask(
            grid, tuple(occluders), camera_model, parameters.target_top_z_m
        )
        self._visible &= self._support

        self._contact = self.DeclareAbstractInputPort(
            "contact", AbstractValue.Make(ContactEstimate())
        )
        self._observations = self.DeclareAbstractInputPort(
            "observations", AbstractValue.Make(Observations())
        )
        self._hand_state = self.DeclareVectorInputPort(
            "hand_state", HAND_STATE_SIZE
        )
        self._body_schema = self.DeclareAbstractInputPort(
            "body_schema", AbstractValue.Make(BodySchema())
        )

        self._grid_index = self.DeclareDiscreteState(
            self.initial_probability().ravel()
        )
        book = np.zeros(_BOOK_SIZE)
        book[_OBSERVATION_TIME] = -1.0
        book[_UPDATE_TIME] = -1.0
        book[_REACH] = bare_reach_m
        self._book_index = self.DeclareDiscreteState(book)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=update_period_s, offset_sec=0.0, update=self._update
        )
        self.DeclareAbstractOutputPort(
            "likelihood",
            lambda: AbstractValue.Make(Likelihood()),
            self._calc_likelihood,
            prerequisites_of_calc={self.all_state_ticket()},
        )

    # Configuration the tests and the planner may read.
    @property
    def grid(self) -> GridSpec:
        return self._grid

    @property
    def visible(self) -> np.ndarray:
        return self._visible.copy()

    def initial_probability(self) -> np.ndarray:
        """Uniform over the table's half disc."""
        p = self._support.astype(float)
        return p / p.sum()

    def probability(self, context) -> np.ndarray:
        """The grid in `context` as (ny, nx)."""
        return (
            context.get_discrete_state(self._grid_index)
            .get_value()
            .reshape(self._grid.shape)
            .copy()
        )

    def _normalize(self, p: np.ndarray) -> np.ndarray:
        p = np.where(self._support, p, 0.0)
        total = float(p.sum())
        if not math.isfinite(total) or total <= 0.0:
            p = self._support.astype(float)
            total = float(p.sum())
        # In place on the fresh array: the same values as
        # where(support, maximum(p / total, floor), 0) / sum.
        p /= total
        np.maximum(p, self._parameters.floor, out=p)
        p[self._outside] = 0.0
        p /= p.sum()
        return p

    def _push_direction(self, contact: ContactEstimate, polygon_W, point):
        J = np.asarray(contact.impulse_W, dtype=float)
        if not np.all(np.isfinite(J)) or np.linalg.norm(J) <= 1e-9:
            return None
        u = J / np.linalg.norm(J)
        if polygon_W is not None and point is not None and not contact.on_arm:
            if float(u @ outward_normal_at(polygon_W, point)) < 0.0:
                u = -u
        return u

    def _update(self, context, discrete_state):
        params = self._parameters
        grid = self._grid
        p = self.probability(context)
        book = context.get_discrete_state(self._book_index).get_value().copy()
        contact = self._contact.Eval(context)
        observations = self._observations.Eval(context)
        hand = np.asarray(self._hand_state.Eval(context))
        schema = self._body_schema.Eval(context)
        pose = hand[:3]

        polygon_G = schema.tool_polygon_G
        if not schema.assimilated or polygon_G is None or len(polygon_G) < 3:
            polygon_G = None
        polygon_W = (
            None if polygon_G is None else transform_polygon(polygon_G, pose)
        )
        was_in_contact = book[_WAS_IN_CONTACT] > 0.5
        in_contact = bool(contact.in_contact)
        new_count = contact.contact_count > book[_CONTACT_COUNT]
        point = (
            None
            if contact.chosen_W is None
            else np.asarray(contact.chosen_W, dtype=float)[:2]
        )
        radius = self._radius_m

        # Action history: the tool moved freely since the last update.
        if (
            polygon_G is not None
            and book[_HAVE_PREVIOUS] > 0.5
            and not in_contact
            and not was_in_contact
            and not new_count
        ):
            swept = swept_mask(
                grid,
                polygon_G,
                book[_PREVIOUS_POSE],
                pose,
                radius - params.sweep_margin_m,
            )
            p = np.where(swept, p * params.sweep_pass_probability, p)

        # Contact: the target touches the tool at the contact point.
        if in_contact and point is not None:
            if was_in_contact:
                # The target moves with the contact point: shift and blur.
                delta = point - book[_LAST_POINT]
                p = ndimage.shift(
                    p,
                    (delta[1] / grid.cell_m, delta[0] / grid.cell_m),
                    order=1,
                    mode="constant",
                    prefilter=False,
                )
                blur = 0.5 * float(np.linalg.norm(delta)) + 0.005
                p = ndimage.gaussian_filter(p, blur / grid.cell_m)
            else:
                book[_ONSET_POINT] = point
            # On the tool: at the far side of the touched face. On the arm:
            # along the skin's outward normal, the way the skin pushes
            # (unknown: the whole ring).
            skin_push = None
            if contact.on_arm:
                skin_push = np.asarray(contact.force_W, dtype=float)
                if np.linalg.norm(skin_push) <= 1e-9:
                    skin_push = None
            p = p * contact_likelihood(
                grid,
                point,
                radius,
                polygon_W=None if contact.on_arm else polygon_W,
                push_direction_W=skin_push,
                radial_sigma_m=params.contact_radial_sigma_m,
                along_sigma_m=params.contact_along_sigma_m,
            )
            book[_LAST_POINT] = point

        # Release: the contact that ended pushed the target.
        released = (was_in_contact and not in_contact) or (
            new_count and not in_contact
        )
        if released and point is not None:
            u = self._push_direction(contact, polygon_W, point)
            if not was_in_contact:
                # A short poke between two updates: its point and push only.
                p = p * contact_likelihood(
                    grid,
                    point,
                    radius,
                    push_direction_W=u,
                    radial_sigma_m=params.contact_radial_sigma_m,
                    along_sigma_m=params.contact_along_sigma_m,
                )
                book[_ONSET_POINT] = point
                book[_LAST_POINT] = point
            if u is not None:
                recall = predict(
                    self._memory, contact.impulse_W, contact.torque_impulse_Nms
                )
                tracked = max(
                    0.0, float((book[_LAST_POINT] - book[_ONSET_POINT]) @ u)
                )
                p = self._normalize(p)
                p = push_convolve(
                    p,
                    grid,
                    u,
                    max(0.0, recall.mean_m - tracked),
                    recall.sigma_m,
                    recall.lateral_sigma_m,
                )

        # Camera.
        if (
            observations.time_s >= 0.0
            and not observations.frame_dropped
            and observations.time_s != book[_OBSERVATION_TIME]
        ):
            target = find_target(
                observations,
                schema,
                self._memory.target_color,
                radius,
                params.color_tolerance,
            )
            if target is None:
                p = np.where(
                    self._visible, p * params.camera_miss_probability, p
                )
            else:
                X, Y, _ = _cell_geometry(grid)
                c = np.asarray(target.center_W, dtype=float)
                fraction = (
                    min(1.0, target.area_m2 / (math.pi * radius**2))
                    if target.area_m2 > 0
                    else 1.0
                )
                sigma = params.seen_sigma_m + radius * (1.0 - fraction)
                p = p * (
                    np.exp(
                        -0.5 * ((X - c[0]) ** 2 + (Y - c[1]) ** 2) / sigma**2
                    )
                    + 1e-9
                )
            book[_OBSERVATION_TIME] = observations.time_s

        p = self._normalize(p)
        book[_PREVIOUS_POSE] = pose
        book[_HAVE_PREVIOUS] = 1.0
        book[_WAS_IN_CONTACT] = 1.0 if in_contact else 0.0
        book[_CONTACT_COUNT] = max(book[_CONTACT_COUNT], contact.contact_count)
        book[_UPDATE_TIME] = context.get_time()
        book[_REACH] = tool_reach_m(schema, self._bare_reach_m)
        discrete_state.get_mutable_vector(self._grid_index).SetFromVector(
            p.ravel()
        )
        discrete_state.get_mutable_vector(self._book_index).SetFromVector(book)

    def _calc_likelihood(self, context, output):
        # State only (the reach is stored at each update), so that the
        # output has no direct feedthrough.
        book = context.get_discrete_state(self._book_index).get_value()
        output.set_value(
            summarize(
                self.probability(context),
                self._grid,
                float(book[_REACH]),
                float(book[_UPDATE_TIME]),
            )
        )


def occluders_from_blinder(blinder_config, height_m: float = BLINDER_HEIGHT_M):
    """The scenario's blinder as the robot sees it: one Occluder (none when
    the blinder is away)."""
    if not getattr(blinder_config, "present", True):
        return ()
    height_m = getattr(blinder_config, "height_m", height_m)
    return (
        Occluder(
            tuple(blinder_config.x_range),
            tuple(blinder_config.y_range),
            height_m,
        ),
    )


def AddVisualHapticMemory(
    builder,
    *,
    contact_port,
    observations_port,
    hand_state_port,
    body_schema_port,
    memory: AssociativeMemory,
    **kwargs,
) -> VisualHapticMemory:
    """Adds a VisualHapticMemory (keyword arguments as its constructor:
    grid, occluders, camera_model, update_period_s, ...) and connects it."""
    system = builder.AddSystem(VisualHapticMemory(memory, **kwargs))
    system.set_name("visual_haptic_memory")
    builder.Connect(contact_port, system.GetInputPort("contact"))
    builder.Connect(observations_port, system.GetInputPort("observations"))
    builder.Connect(hand_state_port, system.GetInputPort("hand_state"))
    builder.Connect(body_schema_port, system.GetInputPort("body_schema"))
    return system


__all__ = [
    "AddVisualHapticMemory",
    "VisualHapticMemory",
    "GridSpec",
    "Occluder",
    "EvidenceParameters",
    "occluders_from_blinder",
    "contact_likelihood",
    "push_convolve",
    "swept_mask",
    "visible_mask",
    "distance_to_polygon",
    "transform_polygon",
    "find_target",
    "entropy_bits",
    "tool_reach_m",
    "summarize",
    "mass_within",
]
