"""Choosing a tool from its outline: second moments and grips by hand, the
pull reach of a stick and a hook by hand (the wrist within the first two
links' reach), the choice rule on synthetic beliefs, and the built-in
tools against what the evaluation found at (0.023, 0.894)."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from shapely.geometry import Point

from tbas_drake.action import retrieval_geometry as geometry
from tbas_drake.action.tool_choice import (
    best_grip,
    choose_object,
    pull_probability,
    score_outline,
)
from tbas_drake.action.tool_function import (
    Grip,
    area_moments,
    grip_points,
    outline_in_G,
    principal_axis_angle,
    pull_reach_m,
    sweep_width_m,
)
from tbas_drake.world.tools import load_tool
from tests.test_strikes import _belief

G = Grip((0.0, 0.0), 0.0)  # the outline already in G


def _L(bar, foot, w=0.02):
    """A hook: a bar along x from G, a foot up (+y) at its far end."""
    return np.array([[0, -w / 2], [bar, -w / 2], [bar, foot],
                     [bar - w, foot], [bar - w, w / 2], [0, w / 2]])


STICK = np.array([[0, -0.01], [0.3, -0.01], [0.3, 0.01], [0, 0.01]])
HOOK = _L(0.36, 0.12)
SHORT_HOOK = _L(0.20, 0.08)
DISC = np.asarray(Point(0, 0).buffer(0.06, quad_segs=8).exterior.coords)[:-1]
BLOCK = np.array([[0, 0], [0.06, 0], [0.06, 0.04], [0, 0.04]])


def _rotated_rectangle(centre, length, width, angle):
    u = np.array([math.cos(angle), math.sin(angle)])
    v = np.array([-u[1], u[0]])
    return np.array([centre + a * length / 2 * u + b * width / 2 * v
                     for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def test_a_rotated_rectangle_axis_and_grips_by_hand():
    centre, angle = np.array([0.1, 0.2]), math.radians(30)
    outline = _rotated_rectangle(centre, 0.3, 0.02, angle)
    m = area_moments(outline)
    area = 0.3 * 0.02
    along, across = area * 0.3**2 / 12, area * 0.02**2 / 12
    c, s = math.cos(angle), math.sin(angle)
    assert m.area_m2 == pytest.approx(area)
    assert m.centroid_O == pytest.approx(tuple(centre))
    assert m.jxx == pytest.approx(along * c * c + across * s * s)
    assert m.jyy == pytest.approx(along * s * s + across * c * c)
    assert m.jxy == pytest.approx((along - across) * s * c)
    assert principal_axis_angle(m) == pytest.approx(angle)
    low, high = grip_points(outline)
    u = np.array([c, s])
    assert low.point_O == pytest.approx(tuple(centre - 0.15 * u))
    assert low.angle_rad == pytest.approx(angle)
    assert high.point_O == pytest.approx(tuple(centre + 0.15 * u))
    assert high.angle_rad == pytest.approx(angle - math.pi)
    # Held at the low end, the rectangle lies along G's +x.
    in_G = outline_in_G(outline, low)
    assert in_G == pytest.approx(np.array(
        [[0, -0.01], [0.3, -0.01], [0.3, 0.01], [0, 0.01]]), abs=1e-12)


def test_an_L_shape_axis_and_grips_by_hand():
    outline = _L(0.30, 0.12)  # bar [0, 0.3] × [-0.01, 0.01], foot up
    # Two rectangles: the bar (0.3 × 0.02 at (0.15, 0)) and the foot
    # (0.02 × 0.11 at (0.29, 0.065)); parallel axes about the centroid.
    parts = [(0.3, 0.02, 0.15, 0.0), (0.02, 0.11, 0.29, 0.065)]
    area = sum(a * b for a, b, _, _ in parts)
    cx = sum(a * b * x for a, b, x, _ in parts) / area
    cy = sum(a * b * y for a, b, _, y in parts) / area
    jxx = sum(a * b * (a * a / 12 + (x - cx)**2) for a, b, x, _ in parts)
    jyy = sum(a * b * (b * b / 12 + (y - cy)**2) for a, b, _, y in parts)
    jxy = sum(a * b * (x - cx) * (y - cy) for a, b, x, y in parts)
    m = area_moments(outline)
    assert (m.area_m2, *m.centroid_O) == pytest.approx((area, cx, cy))
    assert (m.jxx, m.jyy, m.jxy) == pytest.approx((jxx, jyy, jxy))
    theta = 0.5 * math.atan2(2 * jxy, jxx - jyy)
    assert principal_axis_angle(m) == pytest.approx(theta)
    assert 0.20 < theta < 0.21  # tilted toward the foot, about 12°
    # The axis y = cy + tanθ (x − cx) leaves the bar through its bottom
    # face y = −0.01 and, past the gap above the bar, the foot through
    # its outer face x = 0.3.
    t = math.tan(theta)
    low, high = grip_points(outline)
    assert low.point_O == pytest.approx((cx + (-0.01 - cy) / t, -0.01))
    assert high.point_O == pytest.approx((0.3, cy + t * (0.3 - cx)))
    assert (low.angle_rad, high.angle_rad) == pytest.approx(
        (theta, theta - math.pi))


def _wrist_disc_pulls(face, radius, deviation):
    """Hand oracle of one pull: the target at (0, radius), the face's push
    along the line to the base turned by `deviation`; G holds it with the
    face's normal along the push, so the wrist (0.10 behind G) is at
    target − R(φ)(target_G + (0.10, 0)). It pulls if the wrist stays
    within 0.55 m of the base (the first two links, straight) at the start
    and at each 1 cm of travel until the target has come 4 cm closer (the
    disc is convex: only the end of each step needs checking)."""
    d = np.array([math.sin(deviation), -math.cos(deviation)])
    phi = math.atan2(d[1], d[0]) - math.atan2(face.normal_G[1],
                                              face.normal_G[0])
    c, s = math.cos(phi), math.sin(phi)
    offset = np.array([face.target_G[0] + 0.10, face.target_G[1]])
    target = np.array([0.0, radius])
    wrist = target - np.array([c * offset[0] - s * offset[1],
                               s * offset[0] + c * offset[1]])
    closest = radius
    for k in range(41):
        if np.linalg.norm(wrist + 0.01 * k * d) > 0.55 + 1e-9:
            return False
        closest = min(closest, np.linalg.norm(target + 0.01 * k * d))
        if radius - closest >= 0.04:
            return True
    return False


def _oracle_reach(outline_G):
    """The farthest radius on the planner's search grid (5 mm steps down
    from 0.65 m + the outline's farthest point; pulls within ±1.4 rad of
    the line to the base in 0.2 rad steps) at which some pulling face
    (face_candidates with the planner's gap and drag enclosure) pulls by
    the wrist-disc oracle."""
    faces = geometry.face_candidates(outline_G, 0.03, gap_m=0.012,
                                     min_enclosure=0.15)
    radius = 0.65 + float(np.max(np.hypot(*np.asarray(outline_G).T)))
    while radius > 0.03:
        if any(_wrist_disc_pulls(f, radius, dev) for f in faces
               for dev in np.linspace(-1.4, 1.4, 15)):
            return radius
        radius -= 0.005
    return 0.0


def test_pull_reach_of_a_stick_and_a_hook_by_hand():
    hook, stick = pull_reach_m(HOOK), pull_reach_m(STICK)
    assert hook == pytest.approx(_oracle_reach(HOOK), abs=1e-12)
    assert stick == pytest.approx(_oracle_reach(STICK), abs=1e-12)
    # The hook pulls farther: its foot's pocket holds the target beyond
    # G's far end, while the stick must be held across the line to the
    # base and push well off it.
    assert hook > stick + 0.1
    # The stick's side faces hold a target by the planner's rule (a flat
    # face encloses 15 of 48 rays), so it can pull, only less far.
    far = _belief([0.0, 0.91], 0.01)
    assert score_outline(STICK, far, G).score < 1e-6
    assert score_outline(HOOK, far, G).score > 0.999


def test_a_disc_and_a_short_block_cannot_pull():
    for outline in (DISC, BLOCK):
        assert not geometry.face_candidates(
            outline, 0.03, gap_m=0.012, fit_margin_m=0.012)
        for belief in (None, _belief([0.0, 0.6], 0.01)):
            score = score_outline(outline, belief, G)
            assert (score.pull_reach_m, score.score) == (0.0, 0.0)
            assert not score.can_pull


def test_the_prior_is_the_share_of_the_screen_within_reach():
    # ∫ over x ∈ [−0.35, 0.35] of the column y ∈ [0.55, min(0.95,
    # √(R² − x²))], over the screen's 0.7 × 0.4 m.
    for radius in (0.6, 0.8, 0.9, 0.96, 1.2):
        def column(x, r=radius):
            top = math.sqrt(max(r * r - x * x, 0.0))
            return min(max(top, 0.55), 0.95) - 0.55
        area, _ = quad(column, -0.35, 0.35, limit=200)
        assert pull_probability(radius, None) == pytest.approx(
            area / 0.28, abs=1e-7)
    assert pull_probability(0.5, None) == 0.0
    assert pull_probability(1.1, None) == 1.0


def test_the_sweep_width_is_what_a_lane_covers():
    lanes = geometry.sweep_lanes(HOOK, geometry.occluded_region(
        (-0.35, 0.35), (0.55, 0.95)), (0.30, 0.25, 0.10))
    assert lanes
    for lane in lanes:
        assert lane.outer_m - lane.hand_radius_m == pytest.approx(
            sweep_width_m(HOOK))
    assert sweep_width_m(HOOK) == pytest.approx(0.36)


OBJECTS = [SHORT_HOOK, DISC, HOOK, BLOCK, STICK]
LONG, SHORT, STICK_I = 2, 0, 4


def test_a_far_target_picks_the_long_hook():
    index, scores = choose_object(OBJECTS, _belief([0.0, 0.91], 0.01))
    assert index == LONG
    # Its best grip reaches 0.933 m (held by the foot's end: the L's
    # tilted axis makes the bar's end a worse grip); the belief's mass
    # within it, cell by cell.
    belief = _belief([0.0, 0.91], 0.01)
    x = -0.5 + (np.arange(100) + 0.5) * 0.01
    y = 0.3 + (np.arange(75) + 0.5) * 0.01
    X, Y = np.meshgrid(x, y)
    inside = np.hypot(X, Y) <= scores[LONG].pull_reach_m
    assert scores[LONG].score == pytest.approx(
        belief.probability[inside].sum())
    assert scores[LONG].score > 0.98
    for i in (SHORT, STICK_I):
        assert scores[i].score < 1e-6


def test_a_near_target_is_fine_with_any_that_reaches():
    index, scores = choose_object(OBJECTS, _belief([0.05, 0.70], 0.01))
    for i in (SHORT, LONG, STICK_I):
        assert scores[i].score == pytest.approx(1.0, abs=1e-12)
    for i in (1, 3):  # the disc and the block
        assert scores[i].score == 0.0
    # Equal scores: the longer pull reach.
    assert index == LONG
    index, _ = choose_object([SHORT_HOOK, DISC, BLOCK, STICK],
                             _belief([0.05, 0.70], 0.01))
    assert index == 3  # the stick reaches 0.850 m, the short hook 0.794


def test_a_disc_or_block_is_never_chosen_while_a_hook_lies_there():
    for belief in (None, _belief([0.0, 0.6], 0.01),
                   _belief([0.0, 1.0], 0.01)):  # the last beyond all
        index, scores = choose_object([DISC, BLOCK, SHORT_HOOK], belief)
        assert index == 2
        assert scores[0].score == scores[1].score == 0.0


def test_the_prior_choice_and_grip():
    index, scores = choose_object(OBJECTS, None)
    assert index == LONG
    assert scores[LONG].score == pytest.approx(
        pull_probability(scores[LONG].pull_reach_m, None))
    # The T's best grip is where its file puts G: the bar's free end.
    t_outline = np.asarray(load_tool("T").shape_G.exterior.coords)[:-1]
    grip = best_grip(t_outline, None).grip
    assert grip.point_O == pytest.approx((0.0, 0.0), abs=1e-12)
    assert grip.angle_rad == pytest.approx(0.0, abs=1e-12)


def test_equal_objects_go_to_the_lower_index():
    index, scores = choose_object([HOOK, HOOK], None, grips=[G, G])
    assert index == 0
    assert scores[0] == scores[1]


BUILT_IN = ("T", "F", "branch", "cloud")
HARD_TARGET = (0.023, 0.894)


def test_the_built_in_tools_against_the_evaluation():
    """The evaluation: at (0.023, 0.894) the T and the cloud end
    not_found, the F and the branch retrieve it; gripped where the tool
    files put G."""
    outlines = [np.asarray(load_tool(n).shape_G.exterior.coords)[:-1]
                for n in BUILT_IN]
    belief = _belief(HARD_TARGET, 0.01)
    index, scores = choose_object(outlines, belief, grips=[G] * 4)
    distance = math.hypot(*HARD_TARGET)
    reach = {n: s.pull_reach_m for n, s in zip(BUILT_IN, scores)}
    assert reach["T"] < distance and reach["cloud"] < distance
    assert reach["F"] > distance and reach["branch"] > distance
    assert BUILT_IN[index] == "branch"
    score = {n: s.score for n, s in zip(BUILT_IN, scores)}
    assert score["T"] < 0.1 and score["cloud"] < 0.1
    assert score["F"] > 0.9 and score["branch"] > 0.999
