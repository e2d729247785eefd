"""Pruning the line's candidates: the tests a true contact point passes
(room for the object, the friction cone, the face moving into the contact,
free space before the contact, the plan's expectation, continuity) and the
ranking of the survivors."""

from dataclasses import dataclass
import math

import numpy as np
import shapely
from shapely.geometry import Polygon

from tbas_drake.core.planar import cross2, perp, rotation
from tbas_drake.sensation.contact.config import PruningConfig
from tbas_drake.sensation.contact.geometry import (
    PolygonGeometry,
    ccw_geometry,
    edge_outward_normals,
    polygon_geometry,
)
from tbas_drake.sensation.contact.line import Candidate, best_candidate

# A zero force or tangent keeps a finite (meaningless) normalisation.
_MIN_NORM = 1e-12
# A smoothed normal shorter than this is the zero vector of a degenerate
# chord (smoothed_normal), not a direction.
_MIN_SMOOTHED_NORMAL = 0.5
# The object's centre must lie this fraction of its radius clear of the
# tool and the hand (has_room_for_object).
_ROOM_FRACTION = 0.5
# The clearance segment starts this far out from the face (m), so that the
# face it starts on does not count as in the way.
_CLEARANCE_START_M = 1e-4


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


def _unit(vector: np.ndarray) -> np.ndarray:
    return vector / max(np.linalg.norm(vector), _MIN_NORM)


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
    return _angle_to_fans(
        _unit(force_G),
        _normal_fan(vertices_G, normals, candidate, config.vertex_tolerance_m),
    )


def _angle_to_fans(direction: np.ndarray, fans) -> float:
    return min(_angle_to_fan(direction, a, b) for a, b in fans)


def friction_cone_limit(config: PruningConfig) -> float:
    """The largest admissible angle between force and normal: the friction
    cone's half angle plus the margin."""
    return math.atan(config.friction_coefficient) + config.friction_margin_rad


def inside_friction_cone(
    vertices_G, candidate, force_G, config: PruningConfig
) -> bool:
    angle = friction_cone_angle(vertices_G, candidate, force_G, config)
    return angle <= friction_cone_limit(config)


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
    shrunk = polygon_geometry(vertices_G).shrunk(margin_m)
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
    return smoothed_normals(ring, ring.length, [point_G], arc_m)[0]


def smoothed_normals(ring, length: float, points_G, arc_m: float) -> list:
    """smoothed_normal of each point (`length` is the ring's), with one
    GEOS call for the projections and one for the chords' ends."""
    if not len(points_G):
        return []
    at = shapely.line_locate_point(
        ring, shapely.points(np.asarray(points_G, dtype=float))
    ).tolist()
    ends = []
    for distance in at:
        ends.append((distance - arc_m / 2) % length)
        ends.append((distance + arc_m / 2) % length)
    xy = shapely.get_coordinates(
        shapely.line_interpolate_point(ring, np.array(ends))
    ).tolist()
    normals = []
    for (ax, ay), (bx, by) in zip(xy[0::2], xy[1::2]):
        tangent = np.array([bx - ax, by - ay])
        norm = np.linalg.norm(tangent)
        if norm < _MIN_NORM:
            normals.append(np.zeros(2))
        else:
            normals.append(np.array([tangent[1], -tangent[0]]) / norm)
    return normals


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
    return _center_direction(
        _unit(force_G),
        _normal_fan(vertices_G, normals, candidate, tolerance_m),
        smoothed_normal_G,
    )


def _center_direction(direction, fans, smoothed_normal_G) -> np.ndarray:
    options = [_nearest_in_fan(direction, a, b) for a, b in fans]
    if np.linalg.norm(smoothed_normal_G) > _MIN_SMOOTHED_NORMAL:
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
    return shape.distance(shapely.Point(center)) >= _ROOM_FRACTION * radius_m


def has_clearance(
    shape: Polygon, candidate: Candidate, clearance_m: float
) -> bool:
    """Whether the segment from the candidate out along its face normal
    stays clear of the tool for `clearance_m` (the object fits there)."""
    return _have_clearance(shape, [candidate], clearance_m)[0]


def _have_clearance(shape: Polygon, candidates, clearance_m: float) -> list:
    """has_clearance of each candidate, in one GEOS call."""
    segments = shapely.linestrings(
        np.array(
            [
                [
                    c.point_G + _CLEARANCE_START_M * c.outward_normal_G,
                    c.point_G + clearance_m * c.outward_normal_G,
                ]
                for c in candidates
            ]
        )
    )
    return (~shapely.intersects(shape, segments)).tolist()


@dataclass
class PruningResult:
    candidates: list[Candidate]
    survivors: list[Candidate]
    chosen: Candidate | None
    # Whether a test was skipped because it would have removed every
    # remaining candidate (no candidate is consistent with everything).
    skipped: bool = False


class _Sieve:
    """The candidates left after each test; a test that would remove every
    remaining one is skipped (and `skipped` set), unless `strict`."""

    def __init__(self, candidates: list[Candidate], strict: bool):
        self.survivors = list(candidates)
        self.strict = strict
        self.skipped = False

    def keep(self, test) -> None:
        self.keep_each(lambda survivors: [test(c) for c in survivors])

    def keep_each(self, test_all) -> None:
        """keep, with a test of all the survivors at once (a list of
        bools, one per survivor)."""
        results = test_all(self.survivors) if self.survivors else []
        passed = [c for c, ok in zip(self.survivors, results) if ok]
        if passed or self.strict:
            self.survivors = passed
        elif self.survivors:
            self.skipped = True


@dataclass
class _ForceOnFaces:
    """The force's direction and, per candidate (by id), the boundary's
    normal smoothed over normal_arc_m, the force's angle to the face and
    the candidate's normal fans (_normal_fan, at vertex_tolerance_m)."""

    direction: np.ndarray
    smoothed: dict[int, np.ndarray]
    cone: dict[int, float]
    fans: dict[int, list]


def _force_on_faces(
    geometry_G: PolygonGeometry,
    candidates: list[Candidate],
    force_G: np.ndarray,
    config: PruningConfig,
) -> _ForceOnFaces:
    direction = _unit(force_G)
    normals = smoothed_normals(
        geometry_G.ring,
        geometry_G.ring_length,
        [c.point_G for c in candidates],
        config.normal_arc_m,
    )
    smoothed = {id(c): n for c, n in zip(candidates, normals)}
    fans = {
        id(c): _normal_fan(
            geometry_G.vertices, geometry_G.normals, c,
            config.vertex_tolerance_m,
        )
        for c in candidates
    }
    # The force's angle to the face: to the edge's normal (or a corner's
    # fan), or to the boundary's normal smoothed over normal_arc_m, which
    # ever is smaller (a learned outline's short edges are noisy).
    cone = {
        id(c): min(
            _angle_to_fans(direction, fans[id(c)]),
            math.acos(float(np.clip(smoothed[id(c)] @ direction, -1, 1))),
        )
        for c in candidates
    }
    return _ForceOnFaces(direction, smoothed, cone, fans)


def _room_test(shape, faces: _ForceOnFaces, config):
    """Room for an object of config.object_radius_m at the candidate."""

    def has_room(c: Candidate) -> bool:
        center_direction = _center_direction(
            faces.direction, faces.fans[id(c)], faces.smoothed[id(c)]
        )
        return has_room_for_object(
            shape, c, center_direction, config.object_radius_m
        )

    return has_room


def _free_space_test(vertices_G, pose_W, past_poses_W, config):
    """The candidate's W point (the tool at `pose_W`) was not inside the
    tool at its past poses."""
    R = rotation(pose_W[2])
    shrunk = polygon_geometry(vertices_G).shrunk(config.free_space_margin_m)

    def free(candidates: list[Candidate]) -> list[bool]:
        # occupied_before of every candidate at once (the same arithmetic,
        # element for element).
        if shrunk is None:
            return [True] * len(candidates)
        point_W = np.array([pose_W[:2] + R @ c.point_G for c in candidates])
        d = point_W[:, None, :] - past_poses_W[None, :, :2]
        c, s = np.cos(past_poses_W[:, 2]), np.sin(past_poses_W[:, 2])
        x_G = c * d[..., 0] + s * d[..., 1]
        y_G = -s * d[..., 0] + c * d[..., 1]
        inside = shapely.contains_xy(shrunk, x_G, y_G)
        return (~np.any(inside, axis=1)).tolist()

    return free


def _near_test(point_G, max_distance_m: float):
    """The candidate lies within `max_distance_m` of `point_G`."""
    point_G = np.asarray(point_G, dtype=float)
    return lambda c: np.linalg.norm(c.point_G - point_G) <= max_distance_m


def _ranked_choice(
    survivors: list[Candidate],
    previous_G: np.ndarray | None,
    faces: _ForceOnFaces,
    config: PruningConfig,
) -> Candidate | None:
    """The survivor nearest `previous_G`; else the one whose smoothed face
    normal is best aligned with the force (robust to the short, noisy
    edges of a learned outline)."""
    if not survivors:
        return None
    if previous_G is not None:
        return best_candidate(
            survivors,
            lambda c: float(np.linalg.norm(c.point_G - previous_G)),
            config.tie_distance_m,
        )
    return best_candidate(
        survivors,
        lambda c: -float(faces.smoothed[id(c)] @ faces.direction),
        config.tie_alignment,
    )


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
    geometry_G = ccw_geometry(vertices_G)
    sieve = _Sieve(candidates, strict)
    shape = geometry_G.with_hand(hand_G)
    if config.clearance_m > 0:
        sieve.keep_each(
            lambda survivors: _have_clearance(
                shape, survivors, config.clearance_m
            )
        )
    # Only the survivors are tested and ranked from here on.
    faces = _force_on_faces(geometry_G, sieve.survivors, force_G, config)
    limit = friction_cone_limit(config)
    sieve.keep(lambda c: faces.cone[id(c)] <= limit)
    if config.object_radius_m is not None:
        sieve.keep(_room_test(shape, faces, config))
    if twists_G:
        tol = config.approach_speed_tolerance_m_s
        sieve.keep(
            lambda c: max(approach_speed(c, t) for t in twists_G) >= -tol
        )
    if pose_W is not None and past_poses_W is not None and len(past_poses_W):
        sieve.keep_each(
            _free_space_test(geometry_G.vertices, pose_W, past_poses_W, config)
        )
    if expected_G is not None:
        sieve.keep(_near_test(expected_G, config.expected_m))
    if previous_G is not None:
        sieve.keep(_near_test(previous_G, config.continuity_m))
    chosen = _ranked_choice(sieve.survivors, previous_G, faces, config)
    return PruningResult(list(candidates), sieve.survivors, chosen,
                         sieve.skipped)
