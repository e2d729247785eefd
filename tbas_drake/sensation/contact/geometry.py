"""The tool polygon as the solver uses it: counter-clockwise vertices in G,
edge normals, and the shapely objects built from them, cached per polygon
(in contact they are needed every solve_period_s)."""

import functools

import numpy as np
import shapely
from shapely.geometry import Polygon

# A last vertex this close to the first repeats it (a closed ring).
_SAME_VERTEX_M = 1e-12
# Floors of an edge's length and squared length: a degenerate edge gets a
# finite (meaningless) normal and projection instead of a division by 0.
_MIN_EDGE_M = 1e-12
_MIN_EDGE2_M2 = 1e-18
# Distinct polygons kept (the true and the learned outline of a few tools).
_CACHED_POLYGONS = 64


def as_ccw_polygon(vertices_G: np.ndarray) -> np.ndarray:
    """(n, 2) vertices, counter-clockwise, without a repeated last vertex."""
    v = np.asarray(vertices_G, dtype=float)
    if len(v) > 1 and abs(v[0] - v[-1]).max() < _SAME_VERTEX_M:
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
    lengths = np.maximum(np.linalg.norm(edges, axis=1), _MIN_EDGE_M)
    return np.column_stack([edges[:, 1], -edges[:, 0]]) / lengths[:, None]


class PolygonGeometry:
    """What the solver derives from one polygon, built on first use: the
    same shapely objects and arrays the functions of the solver would build
    from `vertices` at every call, computed once per polygon. Arrays are
    read-only: they are shared."""

    def __init__(self, vertices: np.ndarray):
        self.vertices = vertices
        self._shrunk = {}
        self._with_hand = {}

    @functools.cached_property
    def ccw(self) -> np.ndarray:
        return read_only(as_ccw_polygon(self.vertices))

    @functools.cached_property
    def ring(self):
        return shapely.LinearRing(self.vertices)

    @functools.cached_property
    def ring_length(self) -> float:
        return self.ring.length

    @functools.cached_property
    def polygon(self) -> Polygon:
        return Polygon(self.vertices)

    @functools.cached_property
    def normals(self) -> np.ndarray:
        return read_only(edge_outward_normals(self.vertices))

    @functools.cached_property
    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """(edge vectors d (n, 2), their squared lengths floored)."""
        d = np.roll(self.vertices, -1, axis=0) - self.vertices
        length2 = np.maximum(np.einsum("ij,ij->i", d, d), _MIN_EDGE2_M2)
        return read_only(d), read_only(length2)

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


def read_only(a: np.ndarray) -> np.ndarray:
    """A float copy of `a` that cannot be written."""
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _array_key(a) -> tuple:
    a = np.ascontiguousarray(a, dtype=float)
    return a.shape, a.tobytes()


@functools.lru_cache(maxsize=_CACHED_POLYGONS)
def _geometry_of_key(key: tuple) -> PolygonGeometry:
    shape, data = key
    return PolygonGeometry(
        read_only(np.frombuffer(data, dtype=float).reshape(shape))
    )


def polygon_geometry(vertices_G) -> PolygonGeometry:
    """The cached PolygonGeometry of these exact vertices."""
    return _geometry_of_key(_array_key(vertices_G))


def ccw_geometry(vertices_G) -> PolygonGeometry:
    """The cached PolygonGeometry of these vertices made counter-clockwise."""
    return polygon_geometry(polygon_geometry(vertices_G).ccw)
