"""The tool polygon carried into W: distances to it, its outward normals,
and the cells it swept (the action history: where it passed without
contact, the target's centre is not within its radius of the tool)."""

import functools
import math

import numpy as np
import shapely

from tbas_drake.sensation.likelihood.grid import (
    GridSpec,
    bounding_window,
    cell_geometry,
    is_empty,
    window_shape,
)

# Segments per quarter circle of the swept region's rounded corners: the
# buffered outline then lies within clearance · (1 − cos(π/256)) (2 µm for
# the default 2.5 cm) inside the exact offset curve.
_SWEEP_QUAD_SEGMENTS = 64
# Poses along the sweep: every this many cells of the largest vertex
# travel.
_SWEEP_STEP_CELLS = 0.5
# The sweep's window reaches this far (m) beyond the clearance, so that a
# cell centre at exactly the clearance is inside it.
_WINDOW_MARGIN_M = 1e-9
# The exact fallback's (poses, cells, edges) arrays stay below this many
# elements per chunk of poses.
_MAX_CHUNK_ELEMENTS = 400_000
# distance_to_polygon takes the exact distance (hypot) of the edges whose
# squared distance is at most this factor of the least, plus this much
# (m², for squares that underflow): far beyond the few ulps of rounding.
_NEAR_TIE = 1.0 + 1e-9
_NEAR_TIE_M2 = 1e-290
# Distinct grown polygons kept (one per tool outline and clearance).
_CACHED_POLYGONS = 32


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
        dx, dy = px - qx, py - qy
        # hypot (the slow part) only for the edges whose squared distance
        # is within rounding of the least: any other edge's distance is
        # larger, so it can neither be nor tie the nearest.
        d2 = dx * dx + dy * dy
        close = d2 <= d2.min(axis=1, keepdims=True) * _NEAR_TIE + _NEAR_TIE_M2
        d = np.full(d2.shape, np.inf)
        d[close] = np.hypot(dx[close], dy[close])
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


def _sweep_poses(grid: GridSpec, P: np.ndarray, pose_from, pose_to):
    """The poses of the sweep (k, 3), the cosines and sines (k, 1) of their
    angles, and the polygon at each of them in W (k, n, 2)."""
    start = transform_polygon(P, pose_from)
    end = transform_polygon(P, pose_to)
    travel = float(np.max(np.hypot(*(end - start).T)))
    steps = max(1, int(math.ceil(travel / (_SWEEP_STEP_CELLS * grid.cell_m))))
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
    return poses, c, s, polygons_W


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
    poses, c, s, polygons_W = _sweep_poses(grid, P, pose_from, pose_to)
    margin_m = max(clearance_m, 0.0) + _WINDOW_MARGIN_M
    rows, cols = bounding_window(grid, polygons_W.reshape(-1, 2), margin_m)
    if is_empty(rows, cols):
        return mask
    X, Y, _ = cell_geometry(grid)
    grown = _grown_polygon(P.shape, P.tobytes(), float(clearance_m))
    px = X[rows, cols].ravel()
    py = Y[rows, cols].ravel()
    if grown is not None:
        hit = _inside_grown(grown, poses, c[:, 0], s[:, 0], px, py)
    else:
        hit = _near_or_inside_any(polygons_W, px, py, clearance_m)
    mask[rows, cols] = hit.reshape(window_shape(rows, cols))
    return mask


def _inside_grown(grown, poses, cosines, sines, px, py) -> np.ndarray:
    """Whether each cell centre (px, py), taken into G at some pose, lies
    in the grown polygon (each centre tested until it is hit)."""
    hit = np.zeros(px.shape, dtype=bool)
    for (x, y, _), cos_phi, sin_phi in zip(poses, cosines, sines):
        todo = np.flatnonzero(~hit)
        dx, dy = px[todo] - x, py[todo] - y
        hit[todo] = shapely.contains_xy(
            grown, cos_phi * dx + sin_phi * dy, cos_phi * dy - sin_phi * dx
        )
    return hit


def _near_or_inside_any(polygons_W, px, py, clearance_m: float):
    """_near_or_inside over the poses in chunks of bounded size."""
    px = px[None, :, None]
    py = py[None, :, None]
    hit = np.zeros(px.shape[1], dtype=bool)
    vertices = polygons_W.shape[1]
    chunk = max(1, _MAX_CHUNK_ELEMENTS // max(px.shape[1] * vertices, 1))
    for k0 in range(0, len(polygons_W), chunk):
        hit |= _near_or_inside(polygons_W[k0 : k0 + chunk], px, py, clearance_m)
    return hit


@functools.lru_cache(maxsize=_CACHED_POLYGONS)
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
