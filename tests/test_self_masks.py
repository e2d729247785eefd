"""The body's pixels (links, base disc, arm-coloured band, assimilated
tool) on hand-made images, each expected mask worked out by hand.

The camera is test_segmentation's: 8 × 8 pixels of 0.125 m looking straight
down, pixel (column c, row r) centred at x = (c + 0.5 - 4) / 8,
y = -(r + 0.5 - 4) / 8."""

import numpy as np
from test_segmentation import down_camera_plane

from tbas_drake.core.messages import BodySchema
from tbas_drake.perception.self_masks import (
    arm_self_mask,
    assimilated_tool_polygon,
    base_disc,
    learn_arm_color,
    link_masks,
    tool_mask,
)

# x and y in [0, 0.25]: the pixel centres at x = 0.0625, 0.1875 (columns
# 4, 5) and y = 0.0625, 0.1875 (rows 3, 2).
SQUARE_W = np.array([[0.0, 0.0], [0.25, 0.0], [0.25, 0.25], [0.0, 0.25]])


def block(rows, cols, shape=(8, 8)):
    mask = np.zeros(shape, bool)
    mask[rows, cols] = True
    return mask


def test_the_base_disc_is_the_four_central_pixels():
    # Their centres lie 0.088 m from the origin, the next ones 0.198 m.
    mask, box = base_disc(down_camera_plane(), 0.1)
    np.testing.assert_array_equal(mask, block(slice(3, 5), slice(3, 5)))
    assert box == (3, 5, 3, 5)


def test_a_link_masks_the_pixels_whose_centres_it_covers():
    plane = down_camera_plane()
    base = base_disc(plane, 0.1)
    shifted = SQUARE_W + (-0.5, 0.0)  # columns 0, 1; rows 2, 3
    (first, first_box), (second, second_box) = link_masks(
        plane, [SQUARE_W, shifted], base)
    square = block(slice(2, 4), slice(4, 6))
    # The base disc joins link 1.
    np.testing.assert_array_equal(first, square | base[0])
    np.testing.assert_array_equal(second, block(slice(2, 4), slice(0, 2)))
    for mask, box in ((first, first_box), (second, second_box)):
        r0, r1, c0, c1 = box
        assert mask[r0:r1, c0:c1].sum() == mask.sum()


def test_the_arm_colour_is_learned_well_inside_the_links():
    pixels = np.zeros((9, 9, 3), np.float32)
    pixels[2:7, 2:7] = (140.0, 140.0, 150.0)
    pixels[2, 2:7] = (90.0, 90.0, 100.0)  # an edge row, blended
    core = block(slice(2, 7), slice(2, 7), (9, 9))
    foreground = np.ones((9, 9), bool)
    # The 3 × 3 inside the eroded 5 × 5, none of it the edge row.
    np.testing.assert_array_equal(learn_arm_color(core, foreground, pixels),
                                  [140.0, 140.0, 150.0])
    # A 3 × 3 core leaves one inner pixel: too few.
    small = block(slice(3, 6), slice(3, 6), (9, 9))
    assert learn_arm_color(small, foreground, pixels) is None


def test_the_band_joins_the_self_mask_where_its_colour_is_the_arms():
    table = np.array([40.0, 40.0, 50.0])
    arm = np.array([140.0, 140.0, 150.0])
    core = block(3, 3, (7, 7))
    difference = np.zeros((7, 7, 3))
    difference[3, 3] = arm - table
    difference[3, 4] = (arm - table) / 2  # a blend: self
    difference[2, 3] = (200.0, 160.0, -20.0)  # yellow: the tool
    mask = arm_self_mask(core, difference, arm, table, band_px=1,
                         tolerance=30.0)
    # The 3 × 3 band but the yellow pixel (table pixels blend trivially).
    expected = block(slice(2, 5), slice(2, 5), (7, 7))
    expected[2, 3] = False
    np.testing.assert_array_equal(mask, expected)
    # No band, or no arm colour learned yet: the core alone.
    for band_px, color in ((0, arm), (1, None)):
        np.testing.assert_array_equal(
            arm_self_mask(core, difference, color, table, band_px=band_px,
                          tolerance=30.0), core)


def test_only_an_assimilated_tool_polygon_counts():
    square = SQUARE_W.tolist()
    assert assimilated_tool_polygon(None) is None
    assert assimilated_tool_polygon(BodySchema(tool_polygon_G=square)) is None
    assert assimilated_tool_polygon(
        BodySchema(tool_polygon_G=square[:2], assimilated=True)) is None
    assert assimilated_tool_polygon(BodySchema(assimilated=True)) is None
    np.testing.assert_array_equal(
        assimilated_tool_polygon(
            BodySchema(tool_polygon_G=square, assimilated=True)), SQUARE_W)


def test_the_tool_masks_its_pixels_and_its_tool_coloured_band():
    plane = down_camera_plane()
    table = np.array([0.0, 0.0, 0.0])
    # The square in G turned a quarter turn (x, y) -> (-y, x) is SQUARE_W.
    polygon_G = np.array([[0.0, 0.0], [0.0, -0.25], [0.25, -0.25],
                          [0.25, 0.0]])
    X_WG = np.array([0.0, 0.0, np.pi / 2])
    difference = np.zeros((8, 8, 3))
    difference[2:4, 4:6] = (255.0, 0.0, 0.0)
    difference[1, 4] = (127.5, 0.0, 0.0)  # blended with the table: tool
    difference[4, 5] = (0.0, 200.0, 0.0)  # green: a target
    core = block(slice(2, 4), slice(4, 6))
    # A band of half a pixel's diagonal (0.088 m) and 0.01 m more reaches
    # the 12 pixels beside the core and the 4 at its corners (centres
    # 0.0625 and 0.088 m away), not the next ring (0.1875 m).
    ring = block(slice(1, 5), slice(3, 7)) & ~core
    mask = tool_mask(plane, X_WG, polygon_G, np.array([1.0, 0.0, 0.0]),
                     difference, table, margin_m=0.01, tolerance=30.0)
    expected = core | ring
    expected[4, 5] = False
    np.testing.assert_array_equal(mask, expected)
    # With no track colour to test the band by: the core alone.
    np.testing.assert_array_equal(
        tool_mask(plane, X_WG, polygon_G, None, difference, table,
                  margin_m=0.01, tolerance=30.0), core)
    # A tool carried off the image masks nothing.
    away = np.array([5.0, 5.0, 0.0])
    assert not tool_mask(plane, away, SQUARE_W, None, difference, table,
                         margin_m=0.01, tolerance=30.0).any()
