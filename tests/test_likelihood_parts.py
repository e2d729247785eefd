"""The likelihood map's plain functions on hand-made grids and contacts,
against values worked out by hand: normalisation, windows, the seen
target, the push direction and the tracked contact."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from tbas_drake.core.messages import ContactEstimate
from tbas_drake.sensation.likelihood.evidence import (
    EvidenceParameters,
    push_direction,
    seen_target_likelihood,
    skin_push,
    tracked_contact,
)
from tbas_drake.sensation.likelihood.grid import (
    GridSpec,
    normalized,
    window,
)

# A 4 × 4 grid of 1 cm cells over [0, 0.04)², all on the table.
SMALL = GridSpec(x_range=(0.0, 0.04), y_range=(0.0, 0.04), cell_m=0.01,
                 table_radius_m=1.0)
# A square tool, counter-clockwise, its right face at x = 0.1 (normal +x).
SQUARE_W = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]])


def test_normalized_on_the_support_with_a_floor():
    support = np.array([True, True, False])
    outside = ~support
    np.testing.assert_allclose(
        normalized(np.array([1.0, 3.0, 5.0]), support, outside, 0.0),
        [0.25, 0.75, 0.0],
    )
    # 0.25 is raised to the floor 0.3, then the total is 1.05.
    np.testing.assert_allclose(
        normalized(np.array([1.0, 3.0, 5.0]), support, outside, 0.3),
        [0.3 / 1.05, 0.75 / 1.05, 0.0],
    )
    # Nothing left on the support: uniform on it.
    np.testing.assert_allclose(
        normalized(np.array([0.0, 0.0, 5.0]), support, outside, 0.0),
        [0.5, 0.5, 0.0],
    )


def test_window_holds_the_cells_around_a_centre():
    # Cells whose centres are within 1 cm of the centre of cell (50, 100):
    # rows 49..51, columns 99..101.
    rows, cols = window(GridSpec(), (0.005, 0.505), 0.01)
    assert (rows.start, rows.stop, cols.start, cols.stop) == (49, 52, 99, 102)
    # Clipped at the grid's edge.
    rows, cols = window(SMALL, (0.0, 0.0), 0.015)
    assert (rows.start, rows.stop, cols.start, cols.stop) == (0, 2, 0, 2)


def test_seen_target_is_a_gaussian_at_what_was_seen():
    params = EvidenceParameters()
    radius = 0.03
    full = SimpleNamespace(center_W=(0.015, 0.025),
                           area_m2=math.pi * radius**2)
    L = seen_target_likelihood(SMALL, full, radius, params)
    # Centre cell (row 2, column 1): 1 + the 1e-9 background; its
    # neighbour 1 cm along x: exp(−½ (0.01 / 0.01)²).
    assert L[2, 1] == pytest.approx(1.0 + 1e-9, abs=1e-15)
    assert L[2, 2] == pytest.approx(math.exp(-0.5) + 1e-9)
    # Half the disc seen: σ = 0.01 + 0.03 · 0.5 = 0.025.
    half = SimpleNamespace(center_W=(0.015, 0.025),
                           area_m2=0.5 * math.pi * radius**2)
    L = seen_target_likelihood(SMALL, half, radius, params)
    assert L[2, 2] == pytest.approx(math.exp(-0.5 * (0.01 / 0.025) ** 2)
                                    + 1e-9)


def test_push_direction_follows_the_impulse_out_of_the_face():
    contact = ContactEstimate(impulse_W=np.array([3.0, 4.0]))
    np.testing.assert_allclose(push_direction(contact, None, None),
                               [0.6, 0.8])
    # Against the right face (outward +x) an impulse along −x is turned.
    contact = ContactEstimate(impulse_W=np.array([-2.0, 0.0]))
    np.testing.assert_allclose(
        push_direction(contact, SQUARE_W, np.array([0.1, 0.05])), [1.0, 0.0]
    )
    # On the arm the skin's sign is kept.
    contact.on_arm = True
    np.testing.assert_allclose(
        push_direction(contact, SQUARE_W, np.array([0.1, 0.05])), [-1.0, 0.0]
    )
    assert push_direction(ContactEstimate(), None, None) is None
    nan = ContactEstimate(impulse_W=np.array([np.nan, 1.0]))
    assert push_direction(nan, None, None) is None


def test_skin_push_is_none_without_a_force():
    assert skin_push(ContactEstimate()) is None
    np.testing.assert_array_equal(
        skin_push(ContactEstimate(force_W=np.array([0.0, 2.0]))), [0.0, 2.0]
    )


def test_tracked_contact_moves_the_map_with_the_point():
    # The contact point moved one cell along +x; with no blur the mass
    # moves one column.
    p = np.zeros(SMALL.shape)
    p[1, 1] = 1.0
    still = EvidenceParameters(tracking_blur_fraction=0.0,
                               tracking_blur_m=0.0)
    moved = tracked_contact(p, SMALL, np.array([0.01, 0.0]), still)
    expected = np.zeros(SMALL.shape)
    expected[1, 2] = 1.0
    np.testing.assert_allclose(moved, expected, atol=1e-15)


def test_a_tool_of_about_the_targets_colour_is_not_the_target():
    """The branch's brown in shade is within the colour tolerance of the
    red target, but a tool is far bigger than the target: only the
    target-sized object counts."""
    import math

    from tbas_drake.core.messages import (
        BodySchema,
        Observations,
        ObservedObject,
    )
    from tbas_drake.sensation.likelihood.evidence import find_target

    red, radius = (0.9, 0.1, 0.1), 0.03
    disc = math.pi * radius**2

    def seen(id_, color, area):
        return ObservedObject(id=id_, color=color, center_W=np.zeros(2),
                              axis_angle_rad=0.0, contour_W=np.zeros((0, 2)),
                              area_m2=area)

    shaded_brown = (0.75, 0.33, 0.2)  # 0.27 from the target's red
    tool = seen(1, shaded_brown, 0.012)
    target = seen(2, (0.85, 0.12, 0.1), 0.9 * disc)
    assert find_target(Observations(0.0, [tool]), BodySchema(), red,
                       radius) is None
    assert find_target(Observations(0.0, [tool, target]), BodySchema(), red,
                       radius) is target
