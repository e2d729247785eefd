"""The line of action and its candidates: the reference line {p : p × f =
τ} of the residual wrench, the points where it crosses the tool polygon
(and the corners just beside it), and the tie rule that picks among
equally good candidates."""

from dataclasses import dataclass
import math

import numpy as np
import shapely

from tbas_drake.sensation.contact.geometry import ccw_geometry

# A force whose squared norm is below this has no line (N²).
_MIN_FORCE2_N2 = 1e-18
# The line is cut to a segment this long each side of its point nearest
# Go: longer than any tool.
LINE_HALF_LENGTH_M = 2.0
# Crossings closer than this (L1, m) are one (a vertex on two edges).
_SAME_POINT_M = 1e-9
# Squared distances to two edges within this are equal: the first edge
# wins (a crossing at a vertex).
_SAME_DISTANCE2_M2 = 1e-18
# A zero line direction keeps a finite (meaningless) normalisation.
_MIN_DIRECTION = 1e-12
# best_candidate's geometric tie-break compares lengths rounded to this many
# decimals (1 nm), so that last bits that vary between CPUs do not decide.
_TIE_DECIMALS = 9


def line_of_action(
    force: np.ndarray, torque_z: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """The reference line {p : p × f = τ} as (point closest to the origin,
    unit direction), or None for a zero force."""
    f = np.asarray(force, dtype=float)
    norm2 = float(f @ f)
    if norm2 < _MIN_FORCE2_N2:
        return None
    point = torque_z * np.array([f[1], -f[0]]) / norm2
    return point, f / math.sqrt(norm2)


@dataclass(frozen=True)
class Candidate:
    """A point where the reference line crosses the polygon's boundary."""

    point_G: np.ndarray
    face_index: int  # edge from vertex i to vertex i+1 of the polygon
    outward_normal_G: np.ndarray


def _crossing_points(
    ring, line: shapely.LineString
) -> list[tuple[float, float]]:
    """Where `line` meets `ring`: each point, and the midpoint of each
    stretch along an edge."""
    crossing = ring.intersection(line)
    points = []
    for geometry in getattr(crossing, "geoms", [crossing]):
        if geometry.is_empty:
            continue
        if geometry.geom_type == "Point":
            points.append(geometry.coords[0])
        elif geometry.geom_type == "LineString":
            midpoint = geometry.interpolate(0.5, normalized=True)
            points.append(midpoint.coords[0])
    return points


def line_polygon_candidates(
    vertices_G: np.ndarray,
    line_point: np.ndarray,
    line_direction: np.ndarray,
    *,
    half_length_m: float = LINE_HALF_LENGTH_M,
) -> list[Candidate]:
    """The reference line's crossings of the polygon boundary (shapely),
    each with the edge it lies on (the nearest one; at a vertex the first
    of the two). A stretch of the line lying along an edge counts as one
    candidate at the stretch's midpoint."""
    geometry_G = ccw_geometry(vertices_G)
    line = shapely.linestrings(
        np.array(
            [
                line_point - half_length_m * line_direction,
                line_point + half_length_m * line_direction,
            ],
            dtype=float,
        )
    )
    points = _crossing_points(geometry_G.ring, line)
    if not points:
        return []
    points = np.array(points)
    # Distance of every point to every edge.
    a = geometry_G.vertices
    d, length2 = geometry_G.edges
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("pij,ij->pi", rel, d) / length2, 0.0, 1.0)
    gap = rel - t[:, :, None] * d[None, :, :]
    distances = np.einsum("pij,pij->pi", gap, gap)
    least = distances.min(axis=1, keepdims=True)
    edges = np.argmax(distances <= least + _SAME_DISTANCE2_M2, axis=1)
    normals = geometry_G.normals
    candidates = []
    for p, (x, y), k in zip(points, points.tolist(), edges.tolist()):
        if any(
            abs(x - c.point_G[0]) + abs(y - c.point_G[1]) < _SAME_POINT_M
            for c in candidates
        ):
            continue
        candidates.append(Candidate(p.copy(), k, normals[k]))
    return candidates


def near_line_corners(
    vertices_G: np.ndarray,
    line_point: np.ndarray,
    line_direction: np.ndarray,
    max_distance_m: float,
    force_G: np.ndarray,
) -> list[Candidate]:
    """The polygon's vertices within `max_distance_m` of the line, each on
    whichever of its two edges faces the force best."""
    geometry_G = ccw_geometry(vertices_G)
    vertices_G = geometry_G.vertices
    normals = geometry_G.normals
    direction = line_direction / max(
        np.linalg.norm(line_direction), _MIN_DIRECTION
    )
    offset = vertices_G - np.asarray(line_point, dtype=float)
    distance = np.abs(offset[:, 0] * direction[1] - offset[:, 1] * direction[0])
    n = len(vertices_G)
    corners = []
    for k in np.flatnonzero(distance <= max_distance_m):
        k = int(k)
        edge = max((k, (k - 1) % n), key=lambda e: float(normals[e] @ force_G))
        corners.append(Candidate(vertices_G[k].copy(), edge, normals[edge]))
    return corners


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
            round(float(np.hypot(*c.point_G)), _TIE_DECIMALS),
            round(float(c.point_G[0]), _TIE_DECIMALS),
            round(float(c.point_G[1]), _TIE_DECIMALS),
        ),
    )
