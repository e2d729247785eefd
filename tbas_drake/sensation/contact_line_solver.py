"""ContactLineSolver: where the tool touched, from the wrist wrench alone
(the paper's sensory extension, Sec. II-D and III-B).

Frames: W is the world, G the grip frame (origin Go at the grip point, x
along the hand, z up = W's z). Planar vectors are (x, y); a planar wrench is
(f_x, f_y, τ_z). R_WG is the rotation by the hand angle φ.

Signs. The wrist sensor reports W_hand, the wrench the hand applies ON the
tool at Go, expressed in G. The tool's equations of motion are
    W_hand + W_contact + W_gravity = d/dt(momentum about Go) =: W_inertial,
so the wrench the touched object applies to the tool is
    W_contact = (W_inertial − W_gravity) − W_hand = W_predicted − W_hand,
where W_predicted is what the hand would have to apply with no contact. This
module works throughout with the opposite, the *residual*
    W_residual = W_hand − W_predicted = −W_contact,
which is the wrench the tool applies to the touched object, referred to Go
and expressed in G: a force f and a moment τ = p × f about Go, p being the
contact point. ContactEstimate.force_W is that force (on the touched
object) expressed in W, ContactEstimate.torque_z_Nm its moment about Go.

The first half of this file is plain numpy/shapely math (no Drake); the
LeafSystem at the end holds the per-simulation state and calls it.
"""

from dataclasses import dataclass, field, replace
import functools
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
import shapely
from shapely.geometry import LineString, Polygon

from tbas_drake.core.arm_model import ArmParameters
from tbas_drake.core.messages import (
    HAND_STATE_SIZE,
    BodySchema,
    ContactEstimate,
    InertiaEstimate,
    TactileContacts,
)
from tbas_drake.core.planar import cross2, perp, rotation
from tbas_drake.sensation.inertia_estimator import mean_start_weight

GRAVITY_M_S2 = 9.81


# ---------------------------------------------------------------------------
# Pure math (no Drake).
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ToolInertia:
    """Identified tool inertia: mass, p_GoGcm_G (x, y), Izz about Gcm, and an
    optional constant sensor offset [τx τy τz fx fy fz] (the estimator's
    InertiaEstimate.wrench_bias) to subtract from the measurement."""

    mass_kg: float
    com_G: np.ndarray
    izz_com_kgm2: float
    wrench_offset_G: np.ndarray | None = None

    @staticmethod
    def from_estimate(estimate: InertiaEstimate | None) -> "ToolInertia | None":
        if estimate is None or not estimate.valid:
            return None
        offset = getattr(estimate, "wrench_bias", None)
        if offset is not None:
            offset = np.asarray(offset, dtype=float).reshape(6)
        return ToolInertia(
            float(estimate.mass_kg),
            np.asarray(estimate.com_G, dtype=float)[:2].copy(),
            float(estimate.izz_com_kgm2),
            offset,
        )


def _predicted_wrench(
    mass, cx, cy, izz, phi, omega, alpha, ax_W, ay_W, gravity=GRAVITY_M_S2
) -> tuple[float, float, float, float, float, float]:
    """predicted_tool_wrench_G in plain floats, without the offset (the
    step runs at the sensor rate, and numpy costs more than this math on
    2-vectors; the two agree to rounding, numpy's matrix product fusing some
    multiply-adds)."""
    c, s = math.cos(phi), math.sin(phi)
    # a_Go in G: R_GW a_WGo_W.
    a_x = c * ax_W + s * ay_W
    a_y = -s * ax_W + c * ay_W
    # Acceleration of the centre of mass, in G (c fixed in G): a_Go +
    # α ẑ × c − ω² c.
    w2 = omega * omega
    f_x = mass * (a_x - alpha * cy - w2 * cx)
    f_y = mass * (a_y + alpha * cx - w2 * cy)
    tau_z = izz * alpha + (cx * f_y - cy * f_x)
    weight = mass * gravity
    # Moment of the hand's vertical support about Go: c × (0, 0, m g).
    return (cy * weight, -cx * weight, tau_z, f_x, f_y, weight)


def predicted_tool_wrench_G(
    inertia: ToolInertia, hand_state: np.ndarray, gravity: float = GRAVITY_M_S2
) -> np.ndarray:
    """The wrench [τx τy τz fx fy fz] the hand must apply on the tool at Go,
    in G, to move it as `hand_state` says with nothing touching it: the
    tool's inertial wrench minus its weight (a flat tool symmetric about G's
    xy plane, so its products of inertia Ixz, Iyz vanish). The solver's
    step uses _predicted_wrench, the same formulas in plain floats (equal
    to rounding)."""
    x = np.asarray(hand_state, dtype=float)
    phi, omega, alpha = x[2], x[5], x[8]
    R_GW = rotation(phi).T
    c = inertia.com_G
    m = inertia.mass_kg
    a_Go_G = R_GW @ x[6:8]
    # Acceleration of the centre of mass, expressed in G (c fixed in G).
    a_com_G = a_Go_G + alpha * perp(c) - omega**2 * c
    f = m * a_com_G
    tau_z = inertia.izz_com_kgm2 * alpha + cross2(c, f)
    weight = m * gravity
    # Moment of the hand's vertical support about Go: c × (0, 0, m g).
    wrench = np.array(
        [c[1] * weight, -c[0] * weight, tau_z, f[0], f[1], weight]
    )
    if inertia.wrench_offset_G is not None:
        wrench = wrench + inertia.wrench_offset_G
    return wrench


def residual_wrench_G(
    measured_G: np.ndarray, inertia: ToolInertia, hand_state: np.ndarray
) -> tuple[np.ndarray, float]:
    """(f (2,), τ_z): the planar wrench the tool applies to whatever it
    touches, referred to Go, in G (measured minus predicted)."""
    residual = np.asarray(measured_G, dtype=float) - predicted_tool_wrench_G(
        inertia, hand_state
    )
    return residual[3:5].copy(), float(residual[2])


def line_of_action(
    force: np.ndarray, torque_z: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """The reference line {p : p × f = τ} as (point closest to the origin,
    unit direction), or None for a zero force."""
    f = np.asarray(force, dtype=float)
    norm2 = float(f @ f)
    if norm2 < 1e-18:
        return None
    point = torque_z * np.array([f[1], -f[0]]) / norm2
    return point, f / math.sqrt(norm2)


@dataclass(frozen=True)
class Candidate:
    """A point where the reference line crosses the polygon's boundary."""

    point_G: np.ndarray
    face_index: int  # edge from vertex i to vertex i+1 of the polygon
    outward_normal_G: np.ndarray


def as_ccw_polygon(vertices_G: np.ndarray) -> np.ndarray:
    """(n, 2) vertices, counter-clockwise, without a repeated last vertex."""
    v = np.asarray(vertices_G, dtype=float)
    if len(v) > 1 and abs(v[0] - v[-1]).max() < 1e-12:
        v = v[:-1]
    x, y = v[:, 0], v[:, 1]
    signed_area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return v[::-1].copy() if signed_area < 0 else v


def polygon_from_shape(shape_G: Polygon) -> np.ndarray:
    """A shapely polygon's exterior as a counter-clockwise (n, 2) array."""
    return as_ccw_polygon(np.asarray(shape_G.exterior.coords))


def edge_outward_normals(vertices_G: np.ndarray) -> np.ndarray:
    """(n, 2) unit outward normals of the edges of a CCW polygon."""
    edges = np.roll(vertices_G, -1, axis=0) - vertices_G
    lengths = np.maximum(np.linalg.norm(edges, axis=1), 1e-12)
    return np.column_stack([edges[:, 1], -edges[:, 0]]) / lengths[:, None]


class _PolygonGeometry:
    """What the solver derives from one polygon, built on first use: the
    same shapely objects and arrays the functions below would build from
    `vertices` at every call (in contact every solve_period_s), computed
    once per polygon. Arrays are read-only: they are shared."""

    def __init__(self, vertices: np.ndarray):
        self.vertices = vertices
        self._shrunk = {}
        self._with_hand = {}

    @functools.cached_property
    def ccw(self) -> np.ndarray:
        return _read_only(as_ccw_polygon(self.vertices))

    @functools.cached_property
    def ring(self):
        return shapely.LinearRing(self.vertices)

    @functools.cached_property
    def polygon(self) -> Polygon:
        return Polygon(self.vertices)

    @functools.cached_property
    def normals(self) -> np.ndarray:
        return _read_only(edge_outward_normals(self.vertices))

    @functools.cached_property
    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """(edge vectors d (n, 2), their squared lengths floored)."""
        d = np.roll(self.vertices, -1, axis=0) - self.vertices
        length2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
        return _read_only(d), _read_only(length2)

    def shrunk(self, margin_m: float):
        """The polygon buffered by −margin_m, prepared (None if empty)."""
        if margin_m not in self._shrunk:
            shape = self.polygon.buffer(-margin_m)
            if shape.is_empty:
                shape = None
            else:
                shapely.prepare(shape)
            self._shrunk[margin_m] = shape
        return self._shrunk[margin_m]

    def with_hand(self, hand_G: np.ndarray | None):
        """The polygon united with the hand's (prepared)."""
        key = None if hand_G is None else _array_key(hand_G)
        if key not in self._with_hand:
            shape = self.polygon
            if hand_G is not None:
                shape = shape.union(Polygon(hand_G))
            shapely.prepare(shape)
            self._with_hand[key] = shape
        return self._with_hand[key]


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _array_key(a) -> tuple:
    a = np.ascontiguousarray(a, dtype=float)
    return a.shape, a.tobytes()


@functools.lru_cache(maxsize=64)
def _geometry_of_key(key: tuple) -> _PolygonGeometry:
    shape, data = key
    return _PolygonGeometry(
        _read_only(np.frombuffer(data, dtype=float).reshape(shape))
    )


def _geometry(vertices_G) -> _PolygonGeometry:
    """The cached _PolygonGeometry of these exact vertices."""
    return _geometry_of_key(_array_key(vertices_G))


def line_polygon_candidates(
    vertices_G: np.ndarray,
    line_point: np.ndarray,
    line_direction: np.ndarray,
    *,
    half_length_m: float = 2.0,
) -> list[Candidate]:
    """The reference line's crossings of the polygon boundary (shapely),
    each with the edge it lies on (the nearest one; at a vertex the first
    of the two). A stretch of the line lying along an edge counts as one
    candidate at the stretch's midpoint."""
    geometry_G = _geometry(_geometry(vertices_G).ccw)
    vertices_G = geometry_G.vertices
    ring = geometry_G.ring
    line = LineString(
        [
            line_point - half_length_m * line_direction,
            line_point + half_length_m * line_direction,
        ]
    )
    crossing = ring.intersection(line)
    points = []
    for geometry in getattr(crossing, "geoms", [crossing]):
        if geometry.is_empty:
            continue
        if geometry.geom_type == "Point":
            points.append(geometry.coords[0])
        elif geometry.geom_type == "LineString":
            points.append(geometry.interpolate(0.5, True).coords[0])
    if not points:
        return []
    points = np.array(points)
    # Distance of every point to every edge.
    a = vertices_G
    d, length2 = geometry_G.edges
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("pij,ij->pi", rel, d) / length2, 0.0, 1.0)
    gap = rel - t[:, :, None] * d[None, :, :]
    distances = np.einsum("pij,pij->pi", gap, gap)
    normals = geometry_G.normals
    candidates = []
    for p, row in zip(points, distances):
        if any(
            abs(p[0] - c.point_G[0]) + abs(p[1] - c.point_G[1]) < 1e-9
            for c in candidates
        ):
            continue
        k = int(np.argmax(row <= row.min() + 1e-18))
        candidates.append(Candidate(p.copy(), k, normals[k]))
    return candidates


@dataclass(frozen=True)
class PruningConfig:
    friction_coefficient: float = 0.4
    friction_margin_rad: float = math.radians(10.0)
    # A candidate this close to a polygon vertex may take the normal of
    # either adjacent edge, or any between them at a convex corner.
    vertex_tolerance_m: float = 0.004
    # The contact point may move out of the face at most this fast (noise,
    # a resting contact).
    approach_speed_tolerance_m_s: float = 0.01
    # Points the tool occupied before the contact held no obstacle; this
    # margin (inside the polygon) absorbs penetration and shape error.
    free_space_margin_m: float = 0.004
    # Within one contact the chosen point moves at most this far from the
    # previous choice, unless no candidate is that close.
    continuity_m: float = 0.03
    # The touched object needs this much room in front of the face.
    clearance_m: float = 0.005
    # The touched object's radius (the target's, as `tbas learn` saw it).
    # Its centre, this far out from the candidate along the admissible
    # normal nearest the force, must lie at least half of it clear of the
    # tool and the hand. None: no such test.
    object_radius_m: float | None = None
    # When no crossing of the line passes every test, the line may have
    # passed just beside a corner that the object touched: the polygon's
    # vertices this close to the line are then tried, and one is chosen if
    # it passes every test (needs object_radius_m).
    near_line_m: float = 0.01
    # The plan's expected contact (the face a pull holds the target
    # with): among otherwise consistent candidates, those this close to it.
    expected_m: float = 0.03
    # Boundary length over which the ranking's face normal is averaged.
    normal_arc_m: float = 0.02
    # Ties in the choice (best_candidate): alignments with the force within
    # this cosine, distances to the previous point within this length.
    # Far above rounding error (1e-15), far below any real difference.
    tie_alignment: float = 1e-6
    tie_distance_m: float = 1e-6


def _normal_fan(
    vertices_G: np.ndarray,
    normals: np.ndarray,
    candidate: Candidate,
    tolerance_m: float,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Arcs of outward normals the contact may have at `candidate`, as
    (normal_a, normal_b) pairs: its edge's normal and, within
    `tolerance_m` of a vertex, every normal between it and the neighbouring
    edge's (a corner touches with any normal in that fan)."""
    n = len(vertices_G)
    k = candidate.face_index
    fans = [(normals[k], normals[k])]
    for vertex, neighbour in ((k, (k - 1) % n), ((k + 1) % n, (k + 1) % n)):
        distance = np.linalg.norm(candidate.point_G - vertices_G[vertex])
        if distance <= tolerance_m:
            fans.append((normals[k], normals[neighbour]))
    return fans


def _angle_to_fan(direction: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Angle from `direction` to the shorter arc between unit vectors a, b."""

    def angle(u, v):
        return math.atan2(cross2(u, v), float(u @ v))

    span = angle(a, b)
    to_dir = angle(a, direction)
    if span >= 0 and 0 <= to_dir <= span or span < 0 and span <= to_dir <= 0:
        return 0.0
    return min(abs(angle(direction, a)), abs(angle(direction, b)))


def friction_cone_angle(
    vertices_G: np.ndarray,
    candidate: Candidate,
    force_G: np.ndarray,
    config: PruningConfig,
    normals: np.ndarray | None = None,
) -> float:
    """The smallest angle between the force the tool applies to the object
    and an admissible outward normal at the candidate (0 inside the fan)."""
    if normals is None:
        normals = edge_outward_normals(vertices_G)
    direction = force_G / max(np.linalg.norm(force_G), 1e-12)
    return min(
        _angle_to_fan(direction, a, b)
        for a, b in _normal_fan(
            vertices_G, normals, candidate, config.vertex_tolerance_m
        )
    )


def inside_friction_cone(
    vertices_G, candidate, force_G, config: PruningConfig
) -> bool:
    limit = math.atan(config.friction_coefficient) + config.friction_margin_rad
    return friction_cone_angle(vertices_G, candidate, force_G, config) <= limit


def point_velocity_G(twist_G: np.ndarray, point_G: np.ndarray) -> np.ndarray:
    """Velocity in W of the tool point at `point_G`, expressed in G, from
    the twist (v_Go expressed in G (2), ω)."""
    return twist_G[:2] + twist_G[2] * perp(point_G)


def twist_in_G(hand_state: np.ndarray) -> np.ndarray:
    """(v_WGo expressed in G, ω) from hand_state."""
    x = np.asarray(hand_state, dtype=float)
    return np.concatenate([rotation(x[2]).T @ x[3:5], [x[5]]])


def approach_speed(candidate: Candidate, twist_G: np.ndarray) -> float:
    """How fast the candidate's face moves out along its normal (into the
    touched object); negative when it moves away."""
    return float(
        point_velocity_G(twist_G, candidate.point_G)
        @ candidate.outward_normal_G
    )


def occupied_before(
    vertices_G: np.ndarray,
    point_W: np.ndarray,
    past_poses_W: np.ndarray,
    margin_m: float,
) -> bool:
    """Whether the W point lay inside the tool (shrunk by `margin_m`) at any
    of the past hand poses (k, 3): then no fixed object can be there."""
    if len(past_poses_W) == 0:
        return False
    shrunk = _geometry(vertices_G).shrunk(margin_m)
    if shrunk is None:
        return False
    d = point_W[None, :] - past_poses_W[:, :2]
    c, s = np.cos(past_poses_W[:, 2]), np.sin(past_poses_W[:, 2])
    x_G = c * d[:, 0] + s * d[:, 1]
    y_G = -s * d[:, 0] + c * d[:, 1]
    return bool(np.any(shapely.contains_xy(shrunk, x_G, y_G)))


def smoothed_normal(ring, point_G: np.ndarray, arc_m: float) -> np.ndarray:
    """The outward normal of the chord between the boundary points arc_m/2
    before and after `point_G` along a counter-clockwise ring."""
    length = ring.length
    at = ring.project(shapely.Point(point_G))
    a = ring.interpolate((at - arc_m / 2) % length)
    b = ring.interpolate((at + arc_m / 2) % length)
    tangent = np.array([b.x - a.x, b.y - a.y])
    norm = np.linalg.norm(tangent)
    if norm < 1e-12:
        return np.zeros(2)
    return np.array([tangent[1], -tangent[0]]) / norm


def _nearest_in_fan(
    direction: np.ndarray, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """The unit vector on the shorter arc between a and b nearest
    `direction` (direction itself when it lies on the arc)."""
    if _angle_to_fan(direction, a, b) == 0.0:
        return direction
    if float(direction @ a) >= float(direction @ b):
        return a
    return b


def object_center_direction(
    vertices_G: np.ndarray,
    normals: np.ndarray,
    candidate: Candidate,
    force_G: np.ndarray,
    smoothed_normal_G: np.ndarray,
    tolerance_m: float,
) -> np.ndarray:
    """Where, from the candidate, the touched object's centre lies: the
    admissible outward normal (the edge's, a corner's fan, or the smoothed
    boundary normal) nearest the force on the object."""
    direction = force_G / max(np.linalg.norm(force_G), 1e-12)
    options = [
        _nearest_in_fan(direction, a, b)
        for a, b in _normal_fan(vertices_G, normals, candidate, tolerance_m)
    ]
    if np.linalg.norm(smoothed_normal_G) > 0.5:
        options.append(smoothed_normal_G)
    return max(options, key=lambda u: float(u @ direction))


def has_room_for_object(
    shape: Polygon,
    candidate: Candidate,
    center_direction_G: np.ndarray,
    radius_m: float,
) -> bool:
    """Whether an object of `radius_m` touching the tool at the candidate,
    its centre out along `center_direction_G`, keeps its centre at least
    half its radius clear of `shape` (the tool and the hand): a generous
    bound, for learned outlines a pixel off, that still rules out a point
    whose object would sit inside another part of the tool."""
    center = candidate.point_G + radius_m * center_direction_G
    return shape.distance(shapely.Point(center)) >= 0.5 * radius_m


def near_line_corners(
    vertices_G: np.ndarray,
    line_point: np.ndarray,
    line_direction: np.ndarray,
    max_distance_m: float,
    force_G: np.ndarray,
) -> list[Candidate]:
    """The polygon's vertices within `max_distance_m` of the line, each on
    whichever of its two edges faces the force best."""
    geometry_G = _geometry(_geometry(vertices_G).ccw)
    vertices_G = geometry_G.vertices
    normals = geometry_G.normals
    direction = line_direction / max(np.linalg.norm(line_direction), 1e-12)
    offset = vertices_G - np.asarray(line_point, dtype=float)
    distance = np.abs(offset[:, 0] * direction[1] - offset[:, 1] * direction[0])
    n = len(vertices_G)
    corners = []
    for k in np.flatnonzero(distance <= max_distance_m):
        k = int(k)
        edge = max((k, (k - 1) % n), key=lambda e: float(normals[e] @ force_G))
        corners.append(Candidate(vertices_G[k].copy(), edge, normals[edge]))
    return corners


def has_clearance(
    shape: Polygon, candidate: Candidate, clearance_m: float
) -> bool:
    """Whether the segment from the candidate out along its face normal
    stays clear of the tool for `clearance_m` (the object fits there)."""
    p = candidate.point_G
    n = candidate.outward_normal_G
    segment = LineString([p + 1e-4 * n, p + clearance_m * n])
    return not shape.intersects(segment)


@dataclass
class PruningResult:
    candidates: list[Candidate]
    survivors: list[Candidate]
    chosen: Candidate | None
    # Whether a test was skipped because it would have removed every
    # remaining candidate (no candidate is consistent with everything).
    skipped: bool = False


def prune_candidates(
    vertices_G: np.ndarray,
    candidates: list[Candidate],
    force_G: np.ndarray,
    *,
    twists_G: list[np.ndarray] = (),
    pose_W: np.ndarray | None = None,
    past_poses_W: np.ndarray | None = None,
    previous_G: np.ndarray | None = None,
    hand_G: np.ndarray | None = None,
    expected_G: np.ndarray | None = None,
    config: PruningConfig = PruningConfig(),
    strict: bool = False,
) -> PruningResult:
    """Keep the candidates that (1) have room for the object in front of
    the face, (2) the force pushes into, within the friction cone, (3) leave
    room for an object of `config.object_radius_m` (if set), (4) whose face
    moves into the contact under at least one of `twists_G` (e.g. the
    approach and the current twist), (5) that the tool did not occupy at
    `past_poses_W` (the action's history; needs the current `pose_W` to
    place the point in W), (6) lie within `config.expected_m` of
    `expected_G` (where the action's plan expects the contact, e.g. the
    face a pull holds the target with), and (7) lie within
    `config.continuity_m` of `previous_G`. A test that would remove every
    remaining candidate is skipped (and `skipped` set), unless `strict`.
    The chosen one is the survivor nearest `previous_G`; else the one whose
    face's smoothed normal is best aligned with the force."""
    geometry_G = _geometry(_geometry(vertices_G).ccw)
    vertices_G = geometry_G.vertices
    survivors = list(candidates)
    skipped = False

    def keep(test):
        nonlocal survivors, skipped
        passed = [c for c in survivors if test(c)]
        if passed or strict:
            survivors = passed
        elif survivors:
            skipped = True

    shape = geometry_G.with_hand(hand_G)
    if config.clearance_m > 0:
        keep(lambda c: has_clearance(shape, c, config.clearance_m))
    normals = geometry_G.normals
    ring = geometry_G.ring
    direction = force_G / max(np.linalg.norm(force_G), 1e-12)
    smoothed = {
        id(c): smoothed_normal(ring, c.point_G, config.normal_arc_m)
        for c in candidates
    }
    # The force's angle to the face: to the edge's normal (or a corner's
    # fan), or to the boundary's normal smoothed over normal_arc_m, which
    # ever is smaller (a learned outline's short edges are noisy).
    cone = {
        id(c): min(
            friction_cone_angle(vertices_G, c, force_G, config, normals),
            math.acos(float(np.clip(smoothed[id(c)] @ direction, -1, 1))),
        )
        for c in candidates
    }
    limit = math.atan(config.friction_coefficient) + config.friction_margin_rad
    keep(lambda c: cone[id(c)] <= limit)
    if config.object_radius_m is not None:
        keep(
            lambda c: has_room_for_object(
                shape,
                c,
                object_center_direction(
                    vertices_G,
                    normals,
                    c,
                    force_G,
                    smoothed[id(c)],
                    config.vertex_tolerance_m,
                ),
                config.object_radius_m,
            )
        )
    if twists_G:
        tol = config.approach_speed_tolerance_m_s
        keep(lambda c: max(approach_speed(c, t) for t in twists_G) >= -tol)
    if pose_W is not None and past_poses_W is not None and len(past_poses_W):
        R = rotation(pose_W[2])

        def free(c):
            point_W = pose_W[:2] + R @ c.point_G
            return not occupied_before(
                vertices_G, point_W, past_poses_W, config.free_space_margin_m
            )

        keep(free)
    if expected_G is not None:
        expected = np.asarray(expected_G, dtype=float)
        keep(
            lambda c: (
                np.linalg.norm(c.point_G - expected) <= config.expected_m
            )
        )
    if previous_G is not None:
        keep(
            lambda c: (
                np.linalg.norm(c.point_G - previous_G) <= config.continuity_m
            )
        )
    chosen = None
    if survivors:
        if previous_G is not None:
            chosen = best_candidate(
                survivors,
                lambda c: float(np.linalg.norm(c.point_G - previous_G)),
                config.tie_distance_m,
            )
        else:
            # Rank by how well the force lines up with the face's normal
            # averaged over config.normal_arc_m of boundary (robust to the
            # short, noisy edges of a learned outline).
            chosen = best_candidate(
                survivors,
                lambda c: -float(smoothed[id(c)] @ direction),
                config.tie_alignment,
            )
    return PruningResult(list(candidates), survivors, chosen, skipped)


def best_candidate(
    candidates: list[Candidate], cost, tolerance: float
) -> Candidate:
    """The candidate of least `cost`. Costs within `tolerance` of the least
    tie (twin faces with one normal on one line, as the F's arms, differ
    only in the last bits, which vary between CPUs); among tied candidates
    the one nearest the grip wins, then the smaller x, then y."""
    costs = [cost(c) for c in candidates]
    least = min(costs)
    tied = [c for c, v in zip(candidates, costs) if v <= least + tolerance]
    return min(
        tied,
        key=lambda c: (
            round(float(np.hypot(*c.point_G)), 9),
            round(float(c.point_G[0]), 9),
            round(float(c.point_G[1]), 9),
        ),
    )


@dataclass(frozen=True)
class DetectionConfig:
    """Onset when the filtered residual force stays above `onset_N` for
    `min_duration_s`; release when it stays below `release_N` for
    `release_duration_s`. A reading stands for the period before it (the
    wrist sensor reports the mean of its window), so k readings in a row
    count as k periods: at 100 Hz one reading whose window's mean is above
    `onset_N` is a contact, and so is a strike shorter than the window
    (1-2 ms at 15-65 N when `tbas learn` pokes), all of whose impulse is in
    one reading."""

    onset_N: float = 0.25
    release_N: float = 0.12
    min_duration_s: float = 0.008
    release_duration_s: float = 0.005
    filter_time_constant_s: float = 0.004


@dataclass
class DetectorState:
    filtered_force: np.ndarray = field(default_factory=lambda: np.zeros(2))
    filtered_torque: float = 0.0
    in_contact: bool = False
    above_since_s: float | None = None  # first time above release_N
    onset_candidate_s: float | None = None  # first time above onset_N
    below_since_s: float | None = None


def _filtered(
    state: DetectorState,
    force_x: float,
    force_y: float,
    torque: float,
    dt: float,
    config: DetectionConfig,
) -> tuple[float, float, float, float]:
    """The detector's first-order filter on the residual, in plain floats:
    (filtered f_x, f_y, τ, |filtered f|)."""
    a = min(1.0, dt / max(config.filter_time_constant_s, 1e-12))
    previous_x, previous_y = state.filtered_force.tolist()
    fx = (1 - a) * previous_x + a * force_x
    fy = (1 - a) * previous_y + a * force_y
    filtered_torque = (1 - a) * state.filtered_torque + a * torque
    return fx, fy, filtered_torque, math.sqrt(fx * fx + fy * fy)


def _copy_with(obj, **changes):
    """dataclasses.replace for the plain dataclasses here (no __post_init__,
    no init=False fields), without re-running __init__: a shallow copy."""
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    new.__dict__.update(changes)
    return new


def update_detector(
    state: DetectorState,
    force: np.ndarray,
    torque: float,
    time_s: float,
    dt: float,
    config: DetectionConfig,
) -> tuple[DetectorState, str]:
    """One step of the hysteresis detector on the residual. Returns the new
    state and an event: "onset", "release", "rising" (the force first rose
    above the release level), or ""."""
    fx, fy, filtered_torque, magnitude = _filtered(
        state, float(force[0]), float(force[1]), float(torque), dt, config
    )
    s = _copy_with(
        state,
        filtered_force=np.array((fx, fy)),
        filtered_torque=filtered_torque,
    )
    eps = 1e-9
    event = ""
    if not s.in_contact:
        if magnitude > config.release_N:
            if s.above_since_s is None:
                s.above_since_s = time_s
                event = "rising"
        else:
            s.above_since_s = None
        if magnitude > config.onset_N:
            if s.onset_candidate_s is None:
                s.onset_candidate_s = time_s
            if (time_s - s.onset_candidate_s + dt
                    >= config.min_duration_s - eps):
                s.in_contact = True
                s.below_since_s = None
                event = "onset"
        else:
            s.onset_candidate_s = None
    else:
        if magnitude < config.release_N:
            if s.below_since_s is None:
                s.below_since_s = time_s
            if (time_s - s.below_since_s + dt
                    >= config.release_duration_s - eps):
                s.in_contact = False
                s.above_since_s = None
                s.onset_candidate_s = None
                s.below_since_s = None
                event = "release"
        else:
            s.below_since_s = None
    return s, event


# ---------------------------------------------------------------------------
# The LeafSystem.
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ContactLineSolverConfig:
    period_s: float = 1e-3
    detection: DetectionConfig = DetectionConfig()
    pruning: PruningConfig = PruningConfig()
    # The reference line comes from the residual wrench averaged with this
    # time constant since the onset (a fixed contact point makes τ = p × f
    # linear in f, so averaging keeps the line and averages out the noise).
    line_time_constant_s: float = 0.05
    # Choices made this soon after the onset (the impact) do not yet bind
    # the next ones by continuity.
    commit_after_s: float = 0.05
    # The line is intersected and pruned every solve_period_s in contact;
    # in between, the last candidates and choice ride with the tool.
    solve_period_s: float = 0.005
    # Hand poses kept for the free-space history test.
    history_period_s: float = 0.01
    history_duration_s: float = 1.0
    # Skin contacts above this normal force count as a contact on the arm.
    tactile_threshold_N: float = 0.2
    # Replace hand_state's acceleration by the backward difference of its
    # velocity over `period_s`, taken here (it must match the wrench's step;
    # see the report on HandKinematics, whose acceleration reads zero when
    # its update and the plant's step coincide).
    differentiate_velocity: bool = True
    # Plant steps the wrist sensor averages into one reading: the tool's
    # predicted wrench is taken at the steps' mean pose and rate.
    samples_per_period: int = 1


@dataclass
class _SolverState:
    """Per-simulation state (kept small: it is copied every update)."""

    detector: DetectorState = field(default_factory=DetectorState)
    line_force_G: np.ndarray = field(default_factory=lambda: np.zeros(2))
    line_torque: float = 0.0
    approach_twist_G: np.ndarray | None = None
    rising_s: float | None = None
    last_release_s: float = -math.inf
    previous_G: np.ndarray | None = None
    impulse_W: np.ndarray = field(default_factory=lambda: np.zeros(2))
    torque_impulse: float = 0.0
    onset_s: float | None = None
    contact_count: int = 0
    arm_in_contact: bool = False
    history: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    last_solve_s: float = -math.inf
    candidates_G: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    face_index: int = -1
    previous_velocity: tuple[float, float, float] | None = None  # V_WG
    estimate: ContactEstimate = field(default_factory=ContactEstimate)
    line_samples: int = 0
    num_candidates: int = 0  # before pruning, at the last update
    num_survivors: int = 0  # after pruning, at the last update

    def __deepcopy__(self, memo):
        # Drake copies abstract state twice per update (100 Hz). A state is
        # a value: step() builds a new one (_copy_with, then new fields and
        # new arrays) and never changes a state, or an array in it, once
        # made; so the state itself serves as its copy.
        return self


class ContactLineSolver(LeafSystem):
    """Estimates the tool's contact with the world from the wrist wrench,
    the hand's kinematics and the body schema (identified inertia and the
    tool polygon); contacts on the bare arm come from the tactile skin.

    Every `period_s` (the wrist sensor's report period, 10 ms) an unrestricted
    update: the residual wrench (wrist wrench minus the tool's predicted
    inertial and gravity wrench, and minus the estimator's sensor bias),
    onset/release with hysteresis and a minimum duration, the reference
    line from the residual averaged since the rise, and the impulses ∫f dt
    and ∫τ dt. Every `solve_period_s` in contact the line is intersected
    with the tool polygon and the crossings are pruned: room for the object
    in front of the face (clear of the tool and the hand), the force inside
    the friction cone about the face normal, room for an object of the
    target's size (when the config knows it), the face moving into the
    contact (now or at the rise), not inside the tool at its poses before
    the contact, near the face the planner expects the contact on (input
    expected_contact_G, in G; NaN or unconnected: none), and, 50 ms after
    the onset, continuity with the previous choice. When no crossing
    passes every test, the polygon's corners within `pruning.near_line_m`
    of the line are tried (the noisy line may
    pass just beside the corner that touched). Nothing is reported for the
    tool until the body schema holds a valid inertia. The `contact` output
    is that state.

    Stated sensitivity: contacts of ≥ 0.5 N lasting ≥ 20 ms are detected,
    and strikes of ≥ 2.5 mN·s (onset_N over one 10 ms reading);
    no false contact in free motion at the default noise (σf 0.05 N) with
    the exact inertia.

    ContactEstimate fields: force_W is the force the tool applies to the
    touched object (in W, filtered over `detection.filter_time_constant_s`),
    torque_z_Nm its moment about Go; line_point_W/line_direction_W the
    reference line; candidates_W all crossings; chosen_W the chosen point;
    face_index the polygon edge (vertex i to i+1 of
    body_schema.tool_polygon_G); on_arm: felt by the skin, force_W then
    the felt pressure along the skin's outward normal; impulse_W =
    ∫ force_W dt and torque_impulse_Nms = ∫ torque_z dt from onset. After
    release the last contact's chosen point and impulses stay in the output
    with in_contact False, and contact_count has grown by one.

    .. pydrake_system::

        name: ContactLineSolver
        input_ports:
        - wrist_wrench
        - hand_state
        - body_schema
        - tactile_contacts
        - expected_contact_G
        output_ports:
        - contact
    """

    # step()'s shortcut for free motion (tests turn it off to compare it
    # with the general path).
    _free_motion_shortcut = True

    def __init__(
        self,
        config: ContactLineSolverConfig | None = None,
        *,
        period_s: float | None = None,
        samples_per_period: int | None = None,
    ):
        super().__init__()
        config = config or ContactLineSolverConfig()
        if period_s is not None:
            config = replace(config, period_s=period_s)
        if samples_per_period is not None:
            config = replace(config, samples_per_period=samples_per_period)
        self._config = config
        # The hand (the last link) in G, from the robot's own arm model.
        arm = ArmParameters()
        length, half = arm.link_lengths_m[-1], arm.link_half_widths_m[-1]
        self._hand_G = np.array(
            [[-length, -half], [0.0, -half], [0.0, half], [-length, half]]
        )
        self._wrench = self.DeclareVectorInputPort("wrist_wrench", 6)
        self._hand = self.DeclareVectorInputPort("hand_state", HAND_STATE_SIZE)
        self._schema = self.DeclareAbstractInputPort(
            "body_schema", AbstractValue.Make(BodySchema())
        )
        self._tactile = self.DeclareAbstractInputPort(
            "tactile_contacts", AbstractValue.Make(TactileContacts())
        )
        # Where the planner expects the contact on the tool (NaN: nowhere).
        self._expected = self.DeclareVectorInputPort("expected_contact_G", 2)
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(_SolverState())
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=config.period_s, offset_sec=0.0, update=self._update
        )
        self.DeclareAbstractOutputPort(
            "contact",
            lambda: AbstractValue.Make(ContactEstimate()),
            self._calc_contact,
            prerequisites_of_calc={self.all_state_ticket()},
        )

    @property
    def config(self) -> ContactLineSolverConfig:
        return self._config

    def solver_state(self, context) -> _SolverState:
        """The per-simulation state (for tests and benchmarks)."""
        return context.get_abstract_state(self._state_index).get_value()

    def _calc_contact(self, context, output):
        output.set_value(self.solver_state(context).estimate)

    def _update(self, context, state):
        old = self.solver_state(context)
        new = self.step(
            old,
            context.get_time(),
            self._wrench.Eval(context)
            if self._wrench.HasValue(context)
            else np.zeros(6),
            self._hand.Eval(context),
            self._schema.Eval(context)
            if self._schema.HasValue(context)
            else BodySchema(),
            self._tactile.Eval(context)
            if self._tactile.HasValue(context)
            else TactileContacts(),
            expected_G=self._expected_G(context),
        )
        state.get_mutable_abstract_state(self._state_index).set_value(new)

    def _expected_G(self, context) -> np.ndarray | None:
        if not self._expected.HasValue(context):
            return None
        expected = np.asarray(self._expected.Eval(context), dtype=float)
        return expected if np.all(np.isfinite(expected)) else None

    def step(
        self,
        old: _SolverState,
        time_s: float,
        wrench_G: np.ndarray,
        hand_state: np.ndarray,
        schema: BodySchema,
        tactile: TactileContacts,
        expected_G: np.ndarray | None = None,
    ) -> _SolverState:
        """One update, as a pure function of the old state and inputs
        (`expected_G`: where the planner expects the contact on the tool,
        None if nowhere)."""
        cfg = self._config
        dt = cfg.period_s
        # Plain floats up to the residual: this runs at 100 Hz, and in free
        # motion (most of the time) nothing more is needed.
        x = np.asarray(hand_state, dtype=float).tolist()
        velocity = (x[3], x[4], x[5])
        if cfg.differentiate_velocity:
            previous = old.previous_velocity
            if previous is None:
                x[6] = x[7] = x[8] = 0.0
            else:
                x[6] = (x[3] - previous[0]) / dt
                x[7] = (x[4] - previous[1]) / dt
                x[8] = (x[5] - previous[2]) / dt

        estimate_in = schema.inertia
        have_inertia = estimate_in is not None and estimate_in.valid
        if have_inertia:
            cx, cy = np.asarray(estimate_in.com_G, dtype=float)[:2].tolist()
            phi, omega = x[2], x[5]
            previous = old.previous_velocity
            if cfg.differentiate_velocity and previous is not None:
                # The steps the wrench averages start, on average, this far
                # from the previous reading toward now.
                w = mean_start_weight(cfg.samples_per_period)
                phi_previous = phi - 0.5 * dt * (previous[2] + omega)
                phi = phi_previous + w * (phi - phi_previous)
                omega = previous[2] + w * (omega - previous[2])
            predicted = _predicted_wrench(
                float(estimate_in.mass_kg),
                cx,
                cy,
                float(estimate_in.izz_com_kgm2),
                phi,
                omega,
                x[8],
                x[6],
                x[7],
            )
            w = np.asarray(wrench_G, dtype=float).tolist()
            offset = getattr(estimate_in, "wrench_bias", None)
            if offset is None:
                force_x = w[3] - predicted[3]
                force_y = w[4] - predicted[4]
                torque = w[2] - predicted[2]
            else:
                offset = np.asarray(offset, dtype=float).reshape(6).tolist()
                force_x = w[3] - (predicted[3] + offset[3])
                force_y = w[4] - (predicted[4] + offset[4])
                torque = w[2] - (predicted[2] + offset[2])
        else:
            force_x = force_y = torque = 0.0

        detector = old.detector
        if (
            self._free_motion_shortcut
            and not detector.in_contact
            and detector.above_since_s is None
            and detector.onset_candidate_s is None
            and old.rising_s is None
            and not old.arm_in_contact
        ):
            # Free motion so far: if the residual stays low and the skin
            # feels nothing, only the filter, the history and the time
            # move (the general path below would do exactly this).
            if have_inertia:
                fx, fy, filtered_torque, magnitude = _filtered(
                    detector, force_x, force_y, torque, dt, cfg.detection
                )
                quiet = (
                    magnitude <= cfg.detection.release_N
                    and magnitude <= cfg.detection.onset_N
                )
            else:
                quiet = True
            threshold = cfg.tactile_threshold_N
            if quiet and not any(
                f > threshold for f in tactile.normal_forces_N
            ):
                return self._free_motion_step(
                    old,
                    time_s,
                    x,
                    velocity,
                    DetectorState(
                        np.array((fx, fy)),
                        filtered_torque,
                        False,
                        None,
                        None,
                        detector.below_since_s,
                    )
                    if have_inertia
                    else DetectorState(),
                )

        hand_state = np.array(x)
        pose_W = hand_state[:3]
        R_WG = rotation(pose_W[2])
        s = _copy_with(old)
        if not old.detector.in_contact and old.rising_s is None:
            # Where the tool has been before the contact (frozen during it).
            s.history = _append_history(old.history, time_s, x[:3], cfg)
        s.previous_velocity = velocity

        polygon = schema.tool_polygon_G  # made counter-clockwise on use
        if polygon is not None and len(polygon) < 3:
            polygon = None

        tool_event = ""
        if have_inertia:
            force_G = np.array((force_x, force_y))
            s.detector, tool_event = update_detector(
                old.detector, force_G, torque, time_s, dt, cfg.detection
            )
        else:
            s.detector = DetectorState()
            force_G, torque = np.zeros(2), 0.0

        rising = tool_event == "rising" or (
            tool_event == "onset" and old.rising_s is None
        )
        if rising:
            # The force has started to rise: the contact (if confirmed)
            # starts here; remember how the hand was moving into it.
            s.rising_s = time_s
            s.approach_twist_G = twist_in_G(hand_state)
            s.line_samples = 0
            s.impulse_W = np.zeros(2)
            s.torque_impulse = 0.0
            s.previous_G = None
            s.candidates_G = np.zeros((0, 2))
            s.face_index = -1
        elif not s.detector.in_contact and s.detector.above_since_s is None:
            s.rising_s = None
        if s.detector.in_contact or s.rising_s is not None:
            # The line's wrench: the plain mean since the rise, until it has
            # as many samples as the exponential filter's time constant.
            s.line_samples = (0 if rising else old.line_samples) + 1
            b = max(dt / cfg.line_time_constant_s, 1.0 / s.line_samples)
            s.line_force_G = (1 - b) * old.line_force_G + b * force_G
            s.line_torque = (1 - b) * old.line_torque + b * torque
            s.impulse_W = s.impulse_W + (R_WG @ force_G) * dt
            s.torque_impulse = s.torque_impulse + torque * dt

        estimate = ContactEstimate(
            time_s=time_s, contact_count=old.contact_count
        )
        if tool_event == "onset":
            s.onset_s = s.rising_s
        if s.detector.in_contact:
            estimate.in_contact = True
            estimate.force_W = R_WG @ s.detector.filtered_force
            estimate.torque_z_Nm = s.detector.filtered_torque
            estimate.onset_s = s.onset_s
            estimate.impulse_W = s.impulse_W.copy()
            estimate.torque_impulse_Nms = s.torque_impulse
            line = line_of_action(s.line_force_G, s.line_torque)
            if line is not None:
                point_G, direction_G = line
                estimate.line_point_W = pose_W[:2] + R_WG @ point_G
                estimate.line_direction_W = R_WG @ direction_G
                due = (
                    tool_event == "onset"
                    or time_s - old.last_solve_s >= cfg.solve_period_s - 1e-9
                )
                if polygon is not None and due:
                    s.last_solve_s = time_s
                    self._choose(
                        s,
                        polygon,
                        point_G,
                        direction_G,
                        hand_state,
                        pose_W,
                        expected_G,
                    )
                if polygon is not None:
                    # Between solves the points ride with the tool.
                    estimate.candidates_W = (
                        pose_W[:2] + s.candidates_G @ R_WG.T
                    ).reshape(-1, 2)
                    if s.previous_G is not None:
                        estimate.chosen_W = pose_W[:2] + R_WG @ s.previous_G
                        estimate.face_index = s.face_index
        elif tool_event == "release":
            s.contact_count = old.contact_count + 1
            s.last_release_s = time_s
            s.previous_G = None
            s.rising_s = None
            estimate = _copy_with(
                old.estimate,
                time_s=time_s,
                in_contact=False,
                contact_count=s.contact_count,
                force_W=np.zeros(2),
                torque_z_Nm=0.0,
            )
        elif old.estimate.onset_s is not None and not old.arm_in_contact:
            # Keep the last completed contact visible.
            estimate = _copy_with(old.estimate, time_s=time_s, in_contact=False)

        # Contacts on the bare arm, felt by the skin.
        s.arm_in_contact = False
        if not s.detector.in_contact:
            forces = np.asarray(tactile.normal_forces_N, dtype=float)
            felt = np.flatnonzero(forces > cfg.tactile_threshold_N)
            if len(felt):
                s.arm_in_contact = True
                points = np.array(
                    [np.asarray(tactile.points_W[k])[:2] for k in felt]
                )
                strongest = felt[int(np.argmax(forces[felt]))]
                if not old.arm_in_contact:
                    s.onset_s = time_s
                    s.impulse_W = np.zeros(2)
                    s.torque_impulse = 0.0
                # The skin pushes the target along its outward normal.
                force_W = np.zeros(2)
                if len(tactile.normals_W) > strongest:
                    normal = np.asarray(tactile.normals_W[strongest],
                                        dtype=float)[:2]
                    if np.linalg.norm(normal) > 1e-9:
                        force_W = (forces[strongest] * normal
                                   / np.linalg.norm(normal))
                s.impulse_W = s.impulse_W + force_W * cfg.period_s
                estimate = ContactEstimate(
                    time_s=time_s,
                    in_contact=True,
                    on_arm=True,
                    candidates_W=points,
                    chosen_W=np.asarray(tactile.points_W[strongest])[:2],
                    force_W=force_W,
                    onset_s=s.onset_s,
                    contact_count=s.contact_count,
                    impulse_W=s.impulse_W.copy(),
                    torque_impulse_Nms=s.torque_impulse,
                )
            elif old.arm_in_contact:
                s.contact_count = old.contact_count + 1
                s.last_release_s = time_s
                estimate = _copy_with(
                    old.estimate,
                    time_s=time_s,
                    in_contact=False,
                    contact_count=s.contact_count,
                )
        s.estimate = estimate
        return s

    def _free_motion_step(
        self,
        old: _SolverState,
        time_s: float,
        x: list,
        velocity: tuple,
        detector: DetectorState,
    ) -> _SolverState:
        """step() with no contact before or now (no event, nothing felt):
        the same new state, without numpy on 2-vectors."""
        s = _copy_with(old, previous_velocity=velocity, detector=detector)
        s.history = _append_history(old.history, time_s, x[:3], self._config)
        e = old.estimate
        if e.onset_s is not None:
            # Keep the last completed contact visible.
            s.estimate = _copy_with(e, time_s=time_s, in_contact=False)
        else:
            s.estimate = ContactEstimate(
                time_s=time_s, contact_count=old.contact_count
            )
        return s

    def _choose(
        self,
        s: _SolverState,
        polygon,
        point_G,
        direction_G,
        hand_state,
        pose_W,
        expected_G=None,
    ):
        """Candidates on the reference line, pruned (and, when none is
        consistent, the corners beside the line); updates `s`."""
        cfg = self._config
        polygon = _geometry(polygon).ccw
        candidates = line_polygon_candidates(polygon, point_G, direction_G)
        # The corners beside the line need the object's size.
        try_corners = cfg.pruning.object_radius_m is not None
        s.num_candidates = len(candidates)
        s.candidates_G = np.array([c.point_G for c in candidates]).reshape(
            -1, 2
        )
        if not candidates and not try_corners:
            s.num_survivors = 0
            return
        twists = [twist_in_G(hand_state)]
        if s.approach_twist_G is not None:
            twists.append(s.approach_twist_G)
        # Poses from well before the rise (the tool then still clear of
        # the object), back to the previous release.
        rise_s = s.rising_s if s.rising_s is not None else s.last_solve_s
        start = rise_s - 0.02
        earliest = max(start - cfg.history_duration_s, s.last_release_s)
        times = s.history[:, 0]
        # Continuity only once the impact transient has passed.
        anchor = s.previous_G
        if s.onset_s is None or s.last_solve_s - s.onset_s < (
            cfg.commit_after_s
        ):
            anchor = None
        past = s.history[(times < start) & (times > earliest), 1:]

        def prune(points, strict=False):
            return prune_candidates(
                polygon,
                points,
                s.line_force_G,
                twists_G=twists,
                pose_W=pose_W,
                past_poses_W=past,
                previous_G=anchor,
                hand_G=self._hand_G,
                expected_G=expected_G,
                config=cfg.pruning,
                strict=strict,
            )

        result = prune(candidates)
        if try_corners and (result.chosen is None or result.skipped):
            # No crossing is consistent with the contact: the line may have
            # passed beside the corner that touched.
            corners = near_line_corners(
                polygon,
                point_G,
                direction_G,
                cfg.pruning.near_line_m,
                s.line_force_G,
            )
            beside = prune(corners, strict=True)
            if beside.chosen is not None:
                result = beside
                s.num_candidates += len(corners)
                s.candidates_G = np.vstack(
                    [s.candidates_G, [c.point_G for c in corners]]
                )
        s.num_survivors = len(result.survivors)
        if result.chosen is not None:
            s.previous_G = result.chosen.point_G.copy()
            s.face_index = result.chosen.face_index


def _append_history(
    history: np.ndarray,
    time_s: float,
    pose_W: np.ndarray,
    cfg: ContactLineSolverConfig,
) -> np.ndarray:
    """Append (t, x, y, φ) every history_period_s, keeping the last
    history_duration_s + 0.1 s."""
    if len(history) and time_s - history[-1, 0] < cfg.history_period_s - 1e-9:
        return history
    keep = int(math.ceil((cfg.history_duration_s + 0.1) / cfg.history_period_s))
    row = np.array([[time_s, *pose_W]])
    return np.vstack([history[-(keep - 1) :], row]) if len(history) else row


def AddContactLineSolver(
    builder,
    *,
    wrist_wrench_port,
    hand_state_port,
    body_schema_port=None,
    tactile_port=None,
    config: ContactLineSolverConfig | None = None,
    period_s: float | None = None,
    samples_per_period: int | None = None,
    name: str = "contact_line_solver",
) -> ContactLineSolver:
    """Adds a ContactLineSolver to `builder` and connects the given ports."""
    solver = builder.AddSystem(ContactLineSolver(
        config, period_s=period_s, samples_per_period=samples_per_period))
    solver.set_name(name)
    builder.Connect(wrist_wrench_port, solver.GetInputPort("wrist_wrench"))
    builder.Connect(hand_state_port, solver.GetInputPort("hand_state"))
    if body_schema_port is not None:
        builder.Connect(body_schema_port, solver.GetInputPort("body_schema"))
    if tactile_port is not None:
        builder.Connect(tactile_port, solver.GetInputPort("tactile_contacts"))
    return solver


__all__ = [
    "AddContactLineSolver",
    "Candidate",
    "ContactLineSolver",
    "ContactLineSolverConfig",
    "DetectionConfig",
    "PruningConfig",
    "ToolInertia",
    "best_candidate",
    "line_of_action",
    "line_polygon_candidates",
    "near_line_corners",
    "object_center_direction",
    "predicted_tool_wrench_G",
    "prune_candidates",
    "residual_wrench_G",
    "update_detector",
]
