"""The geometry of searching and retrieving with a tool the robot has
assimilated: which faces of the tool polygon can pull a target, where to put
the hand for a face, and the innate sweep over the hidden region.

Everything here works from the robot's body schema (the learned polygon in
G) and what it knows of the target from `tbas learn` (its radius); nothing
reads the world.

Frames: W is the world; G the grip frame; a planar pose is (x, y, φ).
"""

from dataclasses import dataclass
import math

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import Point, Polygon, box

from tbas_drake.core.arm_model import BARE_REACH_M
from tbas_drake.core.planar import rotation
from tbas_drake.core.ties import rank_key


@dataclass(frozen=True)
class FaceCandidate:
    """A place on the tool's outline where the target can sit and be
    pulled: the target's centre would be at `target_G` touching the edge
    `edge_index` at `point_G`; moving the tool along `normal_G` pushes it
    (the face's outward normal, or for a pocket the direction into it).
    `enclosure` in [0, 1] is how much of the target's surroundings the tool
    wraps (a flat face about 0.5, a pocket or fork more)."""

    edge_index: int
    point_G: np.ndarray
    normal_G: np.ndarray
    target_G: np.ndarray
    enclosure: float


def polygon_in_W(polygon_G: Polygon, pose) -> Polygon:
    x, y, phi = pose
    return affinity.translate(
        affinity.rotate(polygon_G, phi, origin=(0, 0), use_radians=True),
        x, y)


def enclosure(polygon_G: Polygon, center_G: np.ndarray,
              radius_m: float, *, reach_m: float = 0.04,
              rays: int = 48) -> float:
    """The fraction of rays from `center_G`, of length radius + reach, that
    meet the tool: how well the tool holds a disk placed there."""
    hits = 0
    for k in range(rays):
        angle = 2 * math.pi * k / rays
        end = center_G + (radius_m + reach_m) * np.array(
            [math.cos(angle), math.sin(angle)])
        if polygon_G.intersects(shapely.LineString([center_G, end])):
            hits += 1
    return hits / rays


def push_direction(polygon_G: Polygon, center_G: np.ndarray,
                   radius_m: float, *, reach_m: float = 0.015,
                   samples_per_edge: int = 24) -> np.ndarray:
    """The direction the tool pushes a disk at `center_G` when it moves:
    the mean, weighted by 1/distance, of the directions from the outline
    within radius + reach of the centre to the centre. Each edge is clipped
    to that circle and sampled evenly over the chord, so a flat face gives
    exactly its normal and a pocket the direction its walls push."""
    center = np.asarray(center_G, float)
    rho = radius_m + reach_m
    ring = np.asarray(polygon_G.exterior.coords)
    total = np.zeros(2)
    for a, b in zip(ring[:-1], ring[1:]):
        d = b - a
        length2 = float(d @ d)
        if length2 < 1e-16:
            continue
        # Points a + s d within rho of the centre: a quadratic in s.
        f = a - center
        bq, cq = float(f @ d), float(f @ f) - rho**2
        disc = bq * bq - length2 * cq
        if disc <= 0:
            continue
        s0 = max(0.0, (-bq - math.sqrt(disc)) / length2)
        s1 = min(1.0, (-bq + math.sqrt(disc)) / length2)
        if s1 <= s0:
            continue
        ss = s0 + (np.arange(samples_per_edge) + 0.5) / samples_per_edge * (
            s1 - s0)
        offsets = center - (a + np.outer(ss, d))
        distances = np.linalg.norm(offsets, axis=1)
        weight = (s1 - s0) * math.sqrt(length2) / samples_per_edge
        total += (offsets / distances[:, None] ** 2).sum(0) * weight
    if np.linalg.norm(total) < 1e-12:
        nearest = np.asarray(polygon_G.exterior.interpolate(
            polygon_G.exterior.project(Point(center))).coords[0])
        total = center - nearest
    return total / np.linalg.norm(total)


def face_points_G(polygon_G, face: FaceCandidate) -> tuple:
    """The two ends, in G, of the edge a face candidate lies on (edges
    are numbered round the counter-clockwise outline, as
    face_candidates numbers them)."""
    ring = np.asarray(shapely.geometry.polygon.orient(
        Polygon(polygon_G), 1.0).exterior.coords)
    i = face.edge_index
    return (tuple(float(v) for v in ring[i]),
            tuple(float(v) for v in ring[i + 1]))


def face_candidates(polygon_G: np.ndarray, target_radius_m: float, *,
                    gap_m: float = 0.004, spacing_m: float = 0.015,
                    min_enclosure: float = 0.3,
                    fit_margin_m: float = 0.0) -> list[FaceCandidate]:
    """Points along every edge of the tool polygon where a disk of the
    target's radius fits touching the edge from outside, best-holding
    first. With `fit_margin_m`, a disk that much larger must also fit
    (shifted off the face by as much): the place must tolerate a target
    that is not exactly where it was estimated."""
    polygon = shapely.geometry.polygon.orient(Polygon(polygon_G), 1.0)
    ring = np.asarray(polygon.exterior.coords)
    candidates = []
    for i in range(len(ring) - 1):
        a, b = ring[i], ring[i + 1]
        length = float(np.linalg.norm(b - a))
        if length < 1e-4:
            continue
        tangent = (b - a) / length
        normal = np.array([tangent[1], -tangent[0]])  # outward for CCW
        count = max(1, int(length // spacing_m))
        for k in range(count):
            point = a + (k + 0.5) / count * (b - a)
            center = point + (target_radius_m + gap_m) * normal
            disk = Point(center).buffer(target_radius_m + gap_m * 0.5,
                                        quad_segs=12)
            if disk.intersects(polygon):
                continue  # the target would not fit there
            loose = Point(center + fit_margin_m * normal).buffer(
                target_radius_m + fit_margin_m, quad_segs=12)
            if fit_margin_m > 0 and loose.intersects(polygon):
                continue  # too tight for a target off its estimate
            score = enclosure(polygon, center, target_radius_m)
            if score >= min_enclosure:
                push = push_direction(polygon, center, target_radius_m)
                candidates.append(FaceCandidate(i, point, push, center,
                                                score))
    # Equal enclosures (mirror faces) keep the edges' order.
    candidates.sort(key=lambda c: -rank_key(c.enclosure))
    return candidates


def hand_pose_for_face(face: FaceCandidate, target_W: np.ndarray,
                       pull_direction_W: np.ndarray) -> np.ndarray:
    """The hand pose that puts the target at `face.target_G` with the face
    pushing it along `pull_direction_W`."""
    phi = (math.atan2(pull_direction_W[1], pull_direction_W[0])
           - math.atan2(face.normal_G[1], face.normal_G[0]))
    p_WG = np.asarray(target_W) - rotation(phi) @ face.target_G
    return np.array([p_WG[0], p_WG[1], math.atan2(math.sin(phi),
                                                    math.cos(phi))])


def occluded_region(blinder_x, blinder_y, margin_m: float = 0.03):
    """The part of the table the robot cannot see: the screen's footprint,
    grown by a margin for the perspective of its edges."""
    return box(blinder_x[0] - margin_m, blinder_y[0] - margin_m,
               blinder_x[1] + margin_m, blinder_y[1] + margin_m)


@dataclass(frozen=True)
class SweepLane:
    """One innate sweep: joint 1 turns from `start_q1` to `end_q1` with the
    elbow and wrist held at `q2`, `q3`, so the tool sweeps the band of radii
    [inner_m, outer_m]."""

    hand_radius_m: float
    q2: float
    q3: float
    start_q1: float
    end_q1: float
    inner_m: float
    outer_m: float


def radial_arm(hand_radius_m: float, link_lengths) -> tuple[float, float,
                                                            float] | None:
    """Joint angles (q1 for the hand on the +x axis) that put the hand at
    `hand_radius_m` from the base pointing radially outward."""
    L1, L2, L3 = link_lengths
    wrist = hand_radius_m - L3
    if wrist <= abs(L1 - L2) or wrist > L1 + L2:
        return None
    c2 = (wrist**2 - L1**2 - L2**2) / (2 * L1 * L2)
    c2 = min(1.0, max(-1.0, c2))
    q2 = -math.acos(c2)  # elbow bent clockwise
    q1 = -math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    q3 = -(q1 + q2)
    return q1, q2, q3


def sweep_lanes(polygon_G: np.ndarray, region, link_lengths, *,
                clearance_m: float = 0.04,
                joint1_limits=(-0.3, 3.44)) -> list[SweepLane]:
    """Lanes of the innate sweep over `region`, from the farthest band in,
    each starting and ending with the tool clear of the region."""
    polygon = Polygon(polygon_G)
    length = float(np.max(np.asarray(polygon_G)[:, 0]))
    reach = float(sum(link_lengths))
    region_far = max(math.hypot(x, y)
                     for x, y in np.asarray(region.exterior.coords))
    region_near = Point(0, 0).distance(region)
    lanes = []
    hand_radius = min(reach, region_far - 0.6 * length)
    grown = region.buffer(clearance_m)
    while hand_radius + length > region_near and hand_radius > 0.25:
        arm = radial_arm(hand_radius, link_lengths)
        if arm is None:
            hand_radius -= 0.05
            continue
        q1_offset, q2, q3 = arm
        angles = np.linspace(joint1_limits[0] + 0.1, joint1_limits[1] - 0.1,
                             200)
        clear = []
        for alpha in angles:
            pose = (hand_radius * math.cos(alpha),
                    hand_radius * math.sin(alpha), alpha)
            clear.append(not polygon_in_W(polygon, pose).intersects(grown))
        clear = np.array(clear)
        blocked = np.nonzero(~clear)[0]
        if len(blocked) and blocked[0] > 0 and blocked[-1] < len(angles) - 1:
            start = angles[blocked[0] - 1]
            end = angles[blocked[-1] + 1]
            lanes.append(SweepLane(
                hand_radius, q2, q3, start + q1_offset, end + q1_offset,
                max(hand_radius, region_near), hand_radius + length))
        hand_radius -= 0.7 * length
    return lanes


def lane_probability(lane: SweepLane, likelihood_probability: np.ndarray,
                     centers_x: np.ndarray, centers_y: np.ndarray) -> float:
    """The probability mass in the band of radii a lane sweeps."""
    radius = np.hypot(centers_x, centers_y)
    band = (radius >= lane.inner_m) & (radius <= lane.outer_m)
    return float(likelihood_probability[band].sum())


def inward_reach_m(polygon_G: np.ndarray, target_radius_m: float, *,
                   reachable, gap_m: float = 0.012,
                   min_enclosure: float = 0.15,
                   max_deviation_rad: float = 1.4,
                   min_gain_m: float = 0.04,
                   bare_reach_m: float = BARE_REACH_M,
                   step_m: float = 0.005) -> float:
    """The farthest distance from the base at which a target's centre can
    still be brought closer: some face of the tool fits behind it (a disk
    of `target_radius_m` touching the face, holding it at least
    `min_enclosure`) and pushes it within `max_deviation_rad` of the line
    to the base, with the hand at a pose `reachable(pose)` accepts, and
    moving the tool straight along the push while the hand stays reachable
    brings the target at least `min_gain_m` closer to the base. Beyond
    it the tool can touch the target, or push it sideways or away, but no
    face of it can pull the target in: the target is out of reach.
    Searched along the +y axis (the arm's reach is the same all round,
    joint limits apart) from the outline's farthest point in; 0 when no
    face can pull at all."""
    faces = face_candidates(polygon_G, target_radius_m, gap_m=gap_m,
                            min_enclosure=min_enclosure)
    if not faces:
        return 0.0
    deviations = np.linspace(-max_deviation_rad, max_deviation_rad, 15)
    outline = np.asarray(polygon_G, float)
    radius = bare_reach_m + float(np.max(np.hypot(outline[:, 0],
                                                  outline[:, 1])))
    while radius > target_radius_m:
        target = np.array([0.0, radius])
        for face in faces:
            if bare_reach_m + float(np.linalg.norm(face.target_G)) < radius:
                continue  # that face never gets this far
            for deviation in deviations:
                direction = rotation(deviation) @ np.array([0.0, -1.0])
                hand = hand_pose_for_face(face, target, direction)
                if _push_gain(hand, target, direction, reachable,
                              min_gain_m) >= min_gain_m:
                    return float(radius)
        radius -= step_m
    return 0.0


def _push_gain(hand, target, direction, reachable, enough_m: float,
               step_m: float = 0.01, max_m: float = 0.4) -> float:
    """How much closer to the base the target comes when the tool, the hand
    at `hand` and the target against it, moves straight along `direction`
    while `reachable` accepts the hand's pose (0 if it cannot start);
    stops counting at `enough_m`."""
    if not reachable(hand):
        return 0.0
    start = float(np.linalg.norm(target))
    closest = start
    travel = step_m
    while travel <= max_m and start - closest < enough_m:
        moved = np.asarray(hand, float).copy()
        moved[:2] += travel * np.asarray(direction)
        if not reachable(moved):
            break
        closest = min(closest, float(np.linalg.norm(
            np.asarray(target) + travel * np.asarray(direction))))
        travel += step_m
    return start - closest


def release_motion(polygon_G: np.ndarray, hand_pose, held_W,
                   target_radius_m: float, preferred_W, *,
                   clearance_m: float = 0.02, longest_m: float = 0.15,
                   step_m: float = 0.005, directions: int = 24):
    """How to let go of a target held at `held_W` against the tool (hand
    at `hand_pose`): the straight move of the tool (direction in W, length)
    that ends `clearance_m` clear of the target's disk without the tool
    ever pressing into it on the way (a pocket's walls reach past the
    target; backing straight off could drag it back), the shortest first,
    ties to the direction nearest `preferred_W`; None if no move up to
    `longest_m` lets go."""
    shape = polygon_in_W(Polygon(polygon_G), hand_pose)
    disk = Point(float(held_W[0]), float(held_W[1])).buffer(
        target_radius_m - 0.002, quad_segs=16)
    preferred = np.asarray(preferred_W, float)
    preferred = preferred / max(float(np.linalg.norm(preferred)), 1e-12)
    best = None
    for k in range(directions):
        angle = 2 * math.pi * k / directions
        u = np.array([math.cos(angle), math.sin(angle)])
        travel = 0.0
        while travel <= longest_m:
            moved = affinity.translate(shape, *(travel * u))
            gap = moved.distance(disk)
            if gap <= 0.0:
                travel = math.inf  # it presses into the target
                break
            if gap >= clearance_m:
                break
            travel += step_m
        if travel > longest_m:
            continue
        key = (round(travel / step_m), -float(u @ preferred))
        if best is None or key < best[0]:
            best = (key, u, travel)
    return None if best is None else (best[1], best[2])
