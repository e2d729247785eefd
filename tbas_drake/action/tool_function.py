"""What an object's outline, seen from above, can do as a tool: its
principal axis and where to grip it, its outline in the grip frame G for a
grip, how far a face of it pulls a target in (the planner's own rules),
how wide a band its sweep covers, and how much of the screen's area lies
within a reach.

Frames: O is the object's own frame (the outline as the robot sees it
from above); G the grip frame (origin at the grip point, x along the hand,
pointing from the grip into the object). Pure functions; no Drake
systems.
"""

from dataclasses import dataclass
import functools
import math

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from tbas_drake.action import retrieval_geometry as geometry
from tbas_drake.action.motion_planning.kinematics import reachable
from tbas_drake.action.planner.config import PlannerConfig, PlannerSetup
from tbas_drake.core.arm_model import BARE_REACH_M
from tbas_drake.core.planar import rotation

_PLANNER = PlannerConfig()
_SCREEN = PlannerSetup()
# The target's radius the choice assumes: the one `tbas learn` measures
# for the project's target (about 3 cm).
TARGET_RADIUS_M = 0.03
# Second moments equal to this fraction of their mean have no principal
# axis (a disc, a square): O's x axis is taken, a stated rule.
_ISOTROPIC_FRACTION = 1e-9
# The axis line is drawn this many times the outline's extent each way
# from the centroid, so that it crosses the whole outline.
_AXIS_LINE_SCALE = 4.0


@dataclass(frozen=True)
class ChoiceSetup:
    """What the prediction assumes: the target's radius, the screen's
    ranges, the bare hand's reach and the planner's rules for a face that
    pulls (a drag's enclosure and gain, as the planner's own pull reach
    takes them) and for one that holds the target for the last pull (a
    retrieval's fit margin, face_candidates' default enclosure). The
    defaults are the planner's (PlannerConfig, PlannerSetup)."""

    target_radius_m: float = TARGET_RADIUS_M
    blinder_x: tuple[float, float] = _SCREEN.blinder_x
    blinder_y: tuple[float, float] = _SCREEN.blinder_y
    bare_reach_m: float = BARE_REACH_M
    face_gap_m: float = _PLANNER.face_gap_m
    face_fit_margin_m: float = _PLANNER.face_fit_margin_m
    pull_min_enclosure: float = _PLANNER.drag_min_enclosure
    min_gain_m: float = _PLANNER.min_drag_gain_m

    @classmethod
    def from_planning(cls, planning) -> "ChoiceSetup":
        """The setup a running planner (a Planning) would predict with."""
        config, setup = planning.config, planning.setup
        return cls(setup.target_radius_m or TARGET_RADIUS_M,
                   tuple(setup.blinder_x), tuple(setup.blinder_y),
                   setup.bare_reach_m, config.face_gap_m,
                   config.face_fit_margin_m, config.drag_min_enclosure,
                   config.min_drag_gain_m)


DEFAULT_SETUP = ChoiceSetup()


@dataclass(frozen=True)
class Grip:
    """Where the hand holds the object: G's origin at `point_O` and G's x
    axis at `angle_rad` in O (pointing from the grip into the object)."""

    point_O: tuple[float, float]
    angle_rad: float


@dataclass(frozen=True)
class AreaMoments:
    """The outline's area, centroid and second moments about the centroid
    (in O): jxx = ∫(x - cx)², jyy = ∫(y - cy)², jxy = ∫(x - cx)(y - cy)."""

    area_m2: float
    centroid_O: tuple[float, float]
    jxx: float
    jyy: float
    jxy: float


def area_moments(outline) -> AreaMoments:
    """The polygon's moments by Green's theorem over its edges (the area's,
    not the vertices': a vertex-dense corner weighs nothing extra)."""
    ring = np.asarray(shapely.geometry.polygon.orient(
        Polygon(outline), 1.0).exterior.coords)
    x0, y0, x1, y1 = ring[:-1, 0], ring[:-1, 1], ring[1:, 0], ring[1:, 1]
    cross = x0 * y1 - x1 * y0
    area = cross.sum() / 2
    cx = ((x0 + x1) * cross).sum() / (6 * area)
    cy = ((y0 + y1) * cross).sum() / (6 * area)
    sxx = ((x0**2 + x0 * x1 + x1**2) * cross).sum() / 12
    syy = ((y0**2 + y0 * y1 + y1**2) * cross).sum() / 12
    sxy = ((x0 * y1 + 2 * x0 * y0 + 2 * x1 * y1 + x1 * y0) * cross
           ).sum() / 24
    return AreaMoments(float(area), (float(cx), float(cy)),
                       float(sxx - area * cx**2), float(syy - area * cy**2),
                       float(sxy - area * cx * cy))


def principal_axis_angle(moments: AreaMoments) -> float:
    """The angle in O, in (-π/2, π/2], of the axis the area spreads along
    most (the larger eigenvalue's); 0 for an outline with none."""
    difference = moments.jxx - moments.jyy
    if math.hypot(difference, 2 * moments.jxy) <= _ISOTROPIC_FRACTION * (
            moments.jxx + moments.jyy):
        return 0.0
    angle = 0.5 * math.atan2(2 * moments.jxy, difference)
    return math.pi / 2 if angle <= -math.pi / 2 else angle


def grip_points(outline) -> list[Grip]:
    """The two ends of the outline's principal axis (the line through the
    centroid along it, where it last leaves the outline each way), each
    with G's x along the axis pointing into the object: first the end on
    the axis' negative side (x pointing at `principal_axis_angle`), then
    the other (pointing opposite)."""
    moments = area_moments(outline)
    angle = principal_axis_angle(moments)
    u = np.array([math.cos(angle), math.sin(angle)])
    centre = np.asarray(moments.centroid_O)
    points = np.asarray(outline, float)
    half = _AXIS_LINE_SCALE * float(np.ptp(points, axis=0).max())
    line = LineString([centre - half * u, centre + half * u])
    crossing = np.asarray(shapely.get_coordinates(
        Polygon(points).intersection(line)))
    along = (crossing - centre) @ u
    low, high = crossing[np.argmin(along)], crossing[np.argmax(along)]
    return [Grip((float(low[0]), float(low[1])), angle),
            Grip((float(high[0]), float(high[1])),
                 math.atan2(-u[1], -u[0]))]


def outline_in_G(outline, grip: Grip) -> np.ndarray:
    """The outline's vertices in G for `grip`: p_G = R(-angle)(p_O -
    grip)."""
    offsets = np.asarray(outline, float) - np.asarray(grip.point_O)
    return offsets @ rotation(grip.angle_rad)


def holds_target(outline_G, setup: ChoiceSetup = DEFAULT_SETUP) -> bool:
    """Whether some face of the outline holds a target for the last pull
    by the planner's retrieval rule (face_candidates with its gap, fit
    margin and default enclosure): a disc or a short block has none."""
    return bool(geometry.face_candidates(
        outline_G, setup.target_radius_m, gap_m=setup.face_gap_m,
        fit_margin_m=setup.face_fit_margin_m))


def pull_reach_m(outline_G, setup: ChoiceSetup = DEFAULT_SETUP) -> float:
    """How far from the base a target's centre can still be pulled in
    with the outline held at G: the planner's own pull reach
    (inward_reach_m with the arm's IK and the planner's drag enclosure
    and gain, as estimates.pull_reach takes it, without the margin it
    adds for an estimate's error); 0 when no face holds a target for the
    last pull (holds_target)."""
    outline_G = np.asarray(outline_G, float)
    if not holds_target(outline_G, setup):
        return 0.0
    return _inward_reach(outline_G.tobytes(), setup)


@functools.lru_cache(maxsize=64)
def _inward_reach(outline_bytes: bytes, setup: ChoiceSetup) -> float:
    """inward_reach_m memoised: a pure function of the outline, and the
    search takes a few tenths of a second."""
    outline_G = np.frombuffer(outline_bytes, dtype=float).reshape(-1, 2)
    return geometry.inward_reach_m(
        outline_G, setup.target_radius_m, reachable=reachable,
        gap_m=setup.face_gap_m, min_enclosure=setup.pull_min_enclosure,
        min_gain_m=setup.min_gain_m, bare_reach_m=setup.bare_reach_m)


def sweep_width_m(outline_G) -> float:
    """The band of radii one sweep lane covers with the outline held at G:
    the outline's extent beyond G along x (the tool points radially out in
    a sweep; sweep_lanes' outer_m less its hand_radius_m)."""
    return max(0.0, float(np.max(np.asarray(outline_G, float)[:, 0])))


def _disk_strip_integral(radius: float, a: float, b: float) -> float:
    """∫ from a to b of √(R² − x²) dx, |a|, |b| ≤ R."""
    def primitive(x):
        return 0.5 * (x * math.sqrt(max(radius**2 - x**2, 0.0))
                      + radius**2 * math.asin(max(-1.0, min(1.0,
                                                            x / radius))))
    return primitive(b) - primitive(a)


def screen_area_within(radius: float, x_range, y_range) -> float:
    """The area of the rectangle x_range × y_range (y ≥ 0) within
    `radius` of the base, exactly: ∫ over x of the column's height
    between y0 and min(y1, √(R² − x²)), piecewise where the circle
    crosses y0 and y1."""
    (x0, x1), (y0, y1) = x_range, y_range
    cuts = {x0, x1}
    for level in (y0, y1):
        if radius > level:
            half = math.sqrt(radius**2 - level**2)
            cuts |= {c for c in (-half, half) if x0 < c < x1}
    cuts = sorted(cuts)
    area = 0.0
    for a, b in zip(cuts[:-1], cuts[1:]):
        mid = 0.5 * (a + b)
        height = math.sqrt(max(radius**2 - mid**2, 0.0)) if (
            abs(mid) < radius) else 0.0
        if height >= y1:
            area += (y1 - y0) * (b - a)
        elif height > y0:
            area += _disk_strip_integral(radius, a, b) - y0 * (b - a)
    return area
