"""The likelihood grid over the table and the map's summary.

Grid convention (also for users of the `likelihood` output):
probability[i, j] is the cell [x0 + j·c, x0 + (j+1)·c) × [y0 + i·c,
y0 + (i+1)·c), with (x0, y0) = Likelihood.origin_W (lower-left corner) and
c = Likelihood.cell_m; rows go along y, columns along x.
"""

from dataclasses import dataclass
import functools
import math

import numpy as np

from tbas_drake.core.arm_model import BARE_REACH_M
from tbas_drake.core.messages import BodySchema, Likelihood
from tbas_drake.core.ties import first_max

# Distinct grids whose cell centres are kept (one per memory, in practice).
_CACHED_GRIDS = 16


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


@functools.lru_cache(maxsize=_CACHED_GRIDS)
def cell_geometry(grid: GridSpec):
    """(X, Y, distance from the base) of the cell centres, read-only and
    computed once per grid (the updates use them at every event)."""
    X, Y = grid.centers()
    R = np.hypot(X, Y)
    for a in (X, Y, R):
        a.setflags(write=False)
    return X, Y, R


def _clipped_window(grid: GridSpec, lo, hi):
    i0, j0 = grid.index_of(lo)
    i1, j1 = grid.index_of(hi)
    i0, j0 = max(i0, 0), max(j0, 0)
    i1, j1 = min(i1 + 1, grid.ny), min(j1 + 1, grid.nx)
    return slice(i0, max(i0, i1)), slice(j0, max(j0, j1))


def window(grid: GridSpec, center, half_width_m: float):
    """Row and column slices of the cells within a square around center."""
    return _clipped_window(
        grid,
        np.asarray(center) - half_width_m,
        np.asarray(center) + half_width_m,
    )


def bounding_window(grid: GridSpec, points: np.ndarray, margin_m: float):
    """Row and column slices of the cells within `margin_m` of the points'
    bounding box."""
    lo, hi = points.min(axis=0) - margin_m, points.max(axis=0) + margin_m
    return _clipped_window(grid, lo, hi)


def is_empty(rows: slice, cols: slice) -> bool:
    return rows.start == rows.stop or cols.start == cols.stop


def window_shape(rows: slice, cols: slice) -> tuple[int, int]:
    return rows.stop - rows.start, cols.stop - cols.start


def normalized(
    p: np.ndarray, support: np.ndarray, outside: np.ndarray, floor: float
) -> np.ndarray:
    """The map on the support, summing to one, no cell of the support
    below `floor` (before the final division); uniform on the support when
    nothing is left."""
    p = np.where(support, p, 0.0)
    total = float(p.sum())
    if not math.isfinite(total) or total <= 0.0:
        p = support.astype(float)
        total = float(p.sum())
    # In place on the fresh array: the same values as
    # where(support, maximum(p / total, floor), 0) / sum.
    p /= total
    np.maximum(p, floor, out=p)
    p[outside] = 0.0
    p /= p.sum()
    return p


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


@functools.lru_cache(maxsize=_CACHED_GRIDS)
def _within_reach(grid: GridSpec, reach_m: float) -> np.ndarray:
    """The cells whose centre is within `reach_m` of the base (read-only;
    the reach changes only when the tool does)."""
    mask = cell_geometry(grid)[2] <= reach_m
    mask.setflags(write=False)
    return mask


def summarize(
    probability: np.ndarray, grid: GridSpec, reach_m: float, time_s: float
) -> Likelihood:
    X, Y, _ = cell_geometry(grid)
    # Ties (a flat prior): the first cell in row-major order.
    i, j = np.unravel_index(first_max(probability), probability.shape)
    return Likelihood(
        time_s=time_s,
        origin_W=grid.origin_W.copy(),
        cell_m=grid.cell_m,
        probability=probability.copy(),
        most_likely_W=np.array([X[i, j], Y[i, j]]),
        entropy_bits=entropy_bits(probability),
        mass_within_reach=float(
            np.sum(probability[_within_reach(grid, reach_m)])
        ),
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
    cells = (
        slice(rows[0], rows[-1] + 1),
        slice(columns[0], columns[-1] + 1),
    )
    near = (
        np.hypot(xs[cells[1]] - point_W[0], ys[cells[0], None] - point_W[1])
        <= radius_m
    )
    return float(np.sum(P[cells][near]))
