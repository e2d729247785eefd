"""Property-based tests (hypothesis) of the tool loader and its polygon
geometry: random convex polygons, rigid motions, reversed vertex orders and
self-intersecting quadrilaterals. The oracle for the mass properties is a
fan triangulation summed in the test, independent of the loader's Green's
theorem formula."""

import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from tbas_drake.world.tools import ToolFileError, parse_tool

BOUNDED = settings(max_examples=50, deadline=None)
THICKNESS = 0.02
DENSITY = 700.0


def _tool(parts, **extra):
    data = {
        "name": "random",
        "color": [0.2, 0.4, 0.6],
        "thickness": THICKNESS,
        "density": DENSITY,
        "parts": [np.asarray(p, float).tolist() for p in parts],
    }
    data.update(extra)
    return data


@st.composite
def convex_polygons(draw):
    """A counter-clockwise convex polygon containing the grip point, its
    vertices on a random hull of 3 to 10 points within 0.4 m of it."""
    count = draw(st.integers(3, 10))
    angles = sorted(
        draw(
            st.lists(st.floats(0, 2 * math.pi), min_size=count, max_size=count)
        )
    )
    radii = draw(st.lists(st.floats(0.02, 0.4), min_size=count, max_size=count))
    points = np.array(
        [[r * math.cos(a), r * math.sin(a)] for a, r in zip(angles, radii)]
    )
    # A small shift keeps the grip point inside or near the boundary.
    shift = np.array(
        draw(st.tuples(st.floats(-0.01, 0.01), st.floats(-0.01, 0.01)))
    )
    points = points + shift
    assume(np.all(np.linalg.norm(points, axis=1) > 1e-3))
    try:
        hull = ConvexHull(points)
    except Exception:  # noqa: BLE001 (degenerate draws: collinear)
        assume(False)
    polygon = points[hull.vertices]  # scipy's 2-D hulls are CCW
    edges = np.roll(polygon, -1, axis=0) - polygon
    assume(np.linalg.norm(edges, axis=1).min() > 1e-3)
    assume(hull.volume > 2e-4)  # area, in 2-D
    # Nearly collinear consecutive vertices are numerically concave.
    following = np.roll(edges, -1, axis=0)
    turns = edges[:, 0] * following[:, 1] - edges[:, 1] * following[:, 0]
    assume(turns.min() > 1e-8)
    # The grip point must lie on the shape.
    from shapely.geometry import Point, Polygon

    assume(Polygon(polygon).distance(Point(0, 0)) == 0)
    return polygon


def _triangle_oracle(polygon: np.ndarray, thickness: float, density: float):
    """Mass, COM and central inertia of an extruded polygon as the sum of
    its fan triangles' (each triangle's second moments from its three
    vertices: ∫x² = A/6 (x0² + x1² + x2² + x0x1 + x1x2 + x2x0))."""
    mass, first, second = 0.0, np.zeros(2), np.zeros((2, 2))
    for k in range(1, len(polygon) - 1):
        a, b, c = polygon[0], polygon[k], polygon[k + 1]
        area = 0.5 * ((b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0])
        m = density * thickness * area
        mass += m
        first += m * (a + b + c) / 3
        s = np.outer(a, a) + np.outer(b, b) + np.outer(c, c)
        s += 0.5 * (
            np.outer(a, b)
            + np.outer(b, a)
            + np.outer(b, c)
            + np.outer(c, b)
            + np.outer(c, a)
            + np.outer(a, c)
        )
        second += m * s / 6  # ∫ p pᵀ dm
    com = first / mass
    central = second - mass * np.outer(com, com)  # [[∫x², ∫xy], [∫xy, ∫y²]]
    slab = mass * thickness**2 / 12
    inertia = np.array(
        [
            [central[1, 1] + slab, -central[0, 1], 0.0],
            [-central[0, 1], central[0, 0] + slab, 0.0],
            [0.0, 0.0, central[0, 0] + central[1, 1]],
        ]
    )
    return mass, com, inertia


def _rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


@BOUNDED
@given(convex_polygons())
def test_mass_properties_agree_with_a_triangulation(polygon):
    props = parse_tool(_tool([polygon]), "random").mass_properties()
    mass, com, inertia = _triangle_oracle(polygon, THICKNESS, DENSITY)
    assert props.mass_kg == pytest.approx(mass, rel=1e-9)
    np.testing.assert_allclose(props.com_G[:2], com, atol=1e-12)
    assert props.com_G[2] == 0.0
    np.testing.assert_allclose(
        props.inertia_about_com_G, inertia, rtol=1e-9, atol=1e-15
    )
    # A physical inertia: symmetric, positive definite, triangle inequality.
    eigenvalues = np.linalg.eigvalsh(props.inertia_about_com_G)
    assert eigenvalues.min() > 0
    assert eigenvalues.max() <= eigenvalues.sum() - eigenvalues.max() + 1e-15


@BOUNDED
@given(
    convex_polygons(),
    st.floats(-math.pi, math.pi),
    st.tuples(st.floats(-0.005, 0.005), st.floats(-0.005, 0.005)),
)
def test_rigid_motions_keep_a_tool_valid_and_move_its_inertia(
    polygon, angle, offset
):
    # Rotating about the grip point keeps it on the shape; a translation
    # smaller than the distance to the boundary does too.
    from shapely.geometry import Point, Polygon

    R = _rotation(angle)
    moved = polygon @ R.T + np.asarray(offset)
    assume(Polygon(moved).distance(Point(0, 0)) == 0)
    before = parse_tool(_tool([polygon]), "a").mass_properties()
    after = parse_tool(_tool([moved]), "b").mass_properties()
    assert after.mass_kg == pytest.approx(before.mass_kg, rel=1e-9)
    np.testing.assert_allclose(
        after.com_G[:2], R @ before.com_G[:2] + offset, atol=1e-12
    )
    # Planar inertia rotates as R J Rᵀ; izz about the COM is invariant.
    J2 = before.inertia_about_com_G[:2, :2]
    np.testing.assert_allclose(
        after.inertia_about_com_G[:2, :2], R @ J2 @ R.T, rtol=1e-7, atol=1e-13
    )
    assert after.izz_com_kgm2 == pytest.approx(before.izz_com_kgm2, rel=1e-9)


@BOUNDED
@given(convex_polygons(), st.integers(0, 9))
def test_any_reversed_vertex_order_is_clockwise(polygon, start):
    start %= len(polygon)
    reversed_order = np.roll(polygon[::-1], start, axis=0)
    with pytest.raises(ToolFileError, match="part 1 is clockwise"):
        parse_tool(_tool([polygon, reversed_order]), "cw.yaml")


@BOUNDED
@given(convex_polygons(), st.integers(0, 9))
def test_a_cyclic_shift_of_the_vertices_is_the_same_tool(polygon, start):
    shifted = np.roll(polygon, start % len(polygon), axis=0)
    a = parse_tool(_tool([polygon]), "a").mass_properties()
    b = parse_tool(_tool([shifted]), "b").mass_properties()
    assert b.mass_kg == pytest.approx(a.mass_kg, rel=1e-12)
    np.testing.assert_allclose(
        b.inertia_about_com_G, a.inertia_about_com_G, rtol=1e-9, atol=1e-15
    )


@BOUNDED
@given(
    st.lists(
        st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)),
        min_size=4,
        max_size=4,
    )
)
def test_self_intersecting_quadrilaterals_are_rejected(corners):
    # Swapping two consecutive vertices of a convex quadrilateral makes a
    # bow tie: its two opposite edges cross.
    try:
        hull = ConvexHull(np.array(corners))
    except Exception:  # noqa: BLE001
        assume(False)
    assume(len(hull.vertices) == 4 and hull.volume > 1e-3)
    quad = np.array(corners)[hull.vertices]
    edges = np.roll(quad, -1, axis=0) - quad
    assume(np.linalg.norm(edges, axis=1).min() > 1e-2)
    bowtie = quad[[0, 2, 1, 3]]
    with pytest.raises(ToolFileError, match="self-intersecting"):
        parse_tool(_tool([bowtie]), "bowtie.yaml")


@BOUNDED
@given(convex_polygons(), st.floats(0.3, 3.0))
def test_mass_given_or_density_given_scale_alike(polygon, scale):
    dense = parse_tool(_tool([polygon]), "a")
    by_mass = _tool([polygon], mass=dense.mass_kg * scale)
    del by_mass["density"]
    heavier = parse_tool(by_mass, "b").mass_properties()
    base = dense.mass_properties()
    assert heavier.mass_kg == pytest.approx(scale * base.mass_kg, rel=1e-9)
    np.testing.assert_allclose(heavier.com_G, base.com_G, atol=1e-12)
    np.testing.assert_allclose(
        heavier.inertia_about_com_G,
        scale * base.inertia_about_com_G,
        rtol=1e-9,
        atol=1e-15,
    )


@BOUNDED
@given(convex_polygons(), st.floats(0.05, 0.3))
def test_a_part_far_from_the_others_is_not_connected(polygon, gap):
    far = polygon + np.array(
        [polygon[:, 0].max() - polygon[:, 0].min() + gap, 0.0]
    )
    # Keep both inside the reach limit so that connectivity is the problem.
    assume(np.linalg.norm(far, axis=1).max() < 0.99)
    with pytest.raises(ToolFileError, match="one connected shape"):
        parse_tool(_tool([polygon, far]), "apart.yaml")
