"""The camera segmenter's image operations on hand-made images, each
expected value worked out by hand."""

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
import pytest

from tbas_drake.core.camera_model import CameraModel
from tbas_drake.perception.image_plane import ImagePlane, pixel_box
from tbas_drake.perception.segmentation import (
    blend_like,
    blend_share,
    bounding_box,
    bounding_slices,
    color_difference,
    colored_parts,
    contrasted,
    describe_object,
    describe_self,
    inside_convex,
    label_components,
    learn_background,
    masked,
    match_track,
    median,
    object_crop,
    outline_uv,
    principal_axis_angle,
    solid_half,
    split_by_colour,
    union_box,
)

TABLE = (40, 40, 50)


def down_camera_plane():
    """An 8 × 8 camera 1 m above the plane z = 0.03, looking straight down
    (x right, y up in W; focal 8 px): pixel (column c, row r) has its
    centre at x = (c + 0.5 - 4) / 8, y = -(r + 0.5 - 4) / 8, and a pixel is
    0.125 m wide."""
    camera = CameraModel(
        width=8, height=8, focal_x=8.0, focal_y=8.0, center_x=4.0,
        center_y=4.0,
        X_WC=RigidTransform(RotationMatrix.MakeXRotation(np.pi),
                            [0.0, 0.0, 1.03]))
    return ImagePlane.build(camera, 0.03)


def centre_W(row, col):
    return np.array([(col + 0.5 - 4) / 8, -(row + 0.5 - 4) / 8])


def test_the_image_plane_of_a_camera_looking_down():
    plane = down_camera_plane()
    assert plane.shape == (8, 8)
    np.testing.assert_allclose(plane.pixel_W[0, 0], [-0.4375, 0.4375],
                               atol=1e-12)
    np.testing.assert_allclose(plane.pixel_W[3, 4], [0.0625, 0.0625],
                               atol=1e-12)
    assert plane.pixel_area_m2 == pytest.approx(0.125**2)
    np.testing.assert_allclose(
        plane.to_pixels(np.array([[0.0, 0.0], [0.25, 0.25]])),
        [[4.0, 4.0], [6.0, 2.0]], atol=1e-12)


def test_a_pixel_box_is_the_bounding_box_grown_by_a_pixel_and_clipped():
    # u in [2.5, 4.2], v in [1.0, 1.5]: columns floor(2.5) - 1 = 1 to
    # ceil(4.2) + 1 = 6 inclusive, rows floor(1.0) - 1 = 0 to
    # ceil(1.5) + 1 = 3.
    assert pixel_box(np.array([2.5, 4.2]), np.array([1.0, 1.5]),
                     (8, 8)) == (0, 4, 1, 7)
    # Clipped to the image; a shape off the image gives an empty box.
    assert pixel_box(np.array([-3.0, 9.5]), np.array([6.5, 7.5]),
                     (8, 8)) == (5, 8, 0, 8)
    r0, r1, c0, c1 = pixel_box(np.array([20.0]), np.array([2.0]), (8, 8))
    assert c1 <= c0


def test_the_table_colour_is_the_dominant_colour():
    image = np.empty((10, 10, 3), np.uint8)
    image[:] = TABLE
    image[2, 3] = image[7, 7] = (230, 25, 25)
    background = learn_background(image, min_contrast=25.0, noise_factor=5.0)
    np.testing.assert_array_equal(background.color, TABLE)
    # No spread: σ is one intensity level per channel, so the threshold is
    # the larger of 25 and 5·√3.
    np.testing.assert_array_equal(background.sigma, [1.0, 1.0, 1.0])
    assert background.threshold == 25.0
    noisy = learn_background(image, min_contrast=25.0, noise_factor=20.0)
    assert noisy.threshold == pytest.approx(20.0 * np.sqrt(3.0))


def test_colour_difference_and_distance():
    rgb = np.array([[TABLE, (43, 44, 50)]], np.uint8)
    pixels, difference, distance = color_difference(
        rgb, np.array(TABLE, np.float32))
    assert pixels.dtype == np.float32
    np.testing.assert_array_equal(difference, [[[0, 0, 0], [3, 4, 0]]])
    np.testing.assert_array_equal(distance, [[0.0, 5.0]])


def test_blend_share_and_blend_like():
    towards = np.array([20.0, 0.0, 0.0])
    changes = np.array([[0.0, 0, 0], [10, 0, 0], [20, 0, 0], [30, 0, 0],
                        [10, 10, 0]])
    np.testing.assert_array_equal(blend_share(changes, towards),
                                  [0.0, 0.5, 1.0, 1.0, 0.5])
    # Residuals off the blend: 0, 10, 5 and 3.
    changes = np.array([[10.0, 0, 0], [10, 10, 0], [10, 3, 4], [10, 3, 0]])
    np.testing.assert_array_equal(blend_like(changes, towards, 5.0),
                                  [True, False, False, True])


def test_median_masked_and_boxes():
    assert median(np.array([[1.0], [3.0], [2.0]]))[0] == 2.0
    np.testing.assert_array_equal(
        median(np.array([[1.0, 8.0], [4.0, 6.0], [2.0, 5.0], [3.0, 7.0]])),
        [2.5, 6.5])
    values = np.arange(12.0).reshape(2, 2, 3)
    mask = np.array([[True, False], [False, True]])
    np.testing.assert_array_equal(masked(values, mask),
                                  [[0, 1, 2], [9, 10, 11]])
    assert union_box(None, None) is None
    assert union_box((1, 3, 2, 4), None) == (1, 3, 2, 4)
    assert union_box((1, 3, 2, 4), (0, 2, 3, 6)) == (0, 3, 2, 6)
    mask = np.zeros((5, 5), bool)
    mask[2, 3] = True
    assert bounding_slices(mask, margin=1) == (slice(1, 4), slice(2, 5))
    assert bounding_box(mask) == (2, 3, 3, 4)
    assert bounding_box(np.zeros((5, 5), bool)) is None


def test_inside_a_convex_polygon_edges_included():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    x = np.array([[1.0, 2.0, 3.0, -0.1]])
    y = np.array([[1.0, 1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(inside_convex(x, y, square),
                                  [[True, True, False, False]])


def test_principal_axis_angle():
    line = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    assert principal_axis_angle(line, np.ones(3)) == pytest.approx(np.pi / 4)
    # Along y: +π/2, never -π/2.
    upright = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 2.0]])
    assert principal_axis_angle(upright, np.ones(3)) == pytest.approx(
        np.pi / 2)
    # The weights pull the axis: a heavy point off the line.
    points = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    weights = np.array([1.0, 1.0, 3.0, 3.0])
    assert principal_axis_angle(points, weights) == pytest.approx(np.pi / 2)


def test_components_are_8_connected():
    mask = np.zeros((4, 5), bool)
    mask[0, 0] = mask[1, 1] = True  # touching at a corner: one
    mask[0, 3] = mask[0, 4] = mask[1, 4] = True
    count, labels, stats = label_components(mask)
    assert count == 3  # the rest, and two components
    assert labels[0, 0] == labels[1, 1] != labels[0, 3]
    areas = sorted(stats[1:, 4])
    assert areas == [2, 3]


def test_the_solid_half_is_at_or_above_the_median_distance():
    distance = np.array([[1.0, 2.0, 3.0, 4.0, 9.0]])
    component = np.array([[True, True, True, True, False]])
    # The median of 1, 2, 3, 4 is 2.5.
    np.testing.assert_array_equal(solid_half(distance, component),
                                  [[False, False, True, True, False]])


def two_colour_strip(right=(0.0, 100.0, 0.0)):
    """A 2 × 6 component: red changes on the left three columns, `right`
    on the right three."""
    difference = np.zeros((2, 6, 3), np.float32)
    difference[:, :3] = (100.0, 0.0, 0.0)
    difference[:, 3:] = right
    distance = np.linalg.norm(difference, axis=2).astype(np.float32)
    return difference, distance, np.ones((2, 6), bool)


def test_a_component_of_two_colours_is_split_in_two():
    difference, distance, component = two_colour_strip()
    parts = split_by_colour(difference, distance, component, component,
                            min_area=3, split_angle_rad=np.radians(15.0))
    left = np.zeros((2, 6), bool)
    left[:, :3] = True
    assert len(parts) == 2
    assert {p.tobytes() for p in parts} == {left.tobytes(),
                                            (~left).tobytes()}


def test_a_component_of_one_colour_or_close_colours_is_not_split():
    for right in ((100.0, 0.0, 0.0), (100.0, 10.0, 0.0)):
        # The same colour, and one about 6° away (below 15°).
        difference, distance, component = two_colour_strip(right)
        parts = split_by_colour(difference, distance, component, component,
                                min_area=3, split_angle_rad=np.radians(15.0))
        assert len(parts) == 1 and parts[0] is component
    # Halves smaller than twice the minimum area are never split.
    difference, distance, component = two_colour_strip()
    parts = split_by_colour(difference, distance, component, component,
                            min_area=7, split_angle_rad=np.radians(15.0))
    assert parts == [component]


def test_a_small_target_against_the_large_screen_is_split_off():
    """A target at the screen's edge in the image: 16 red pixels touching
    1600 grey ones, the red a little less far from the table's colour
    than the grey (so the component's median half is all grey)."""
    shape = (40, 44)
    difference = np.zeros(shape + (3,), np.float32)
    component = np.zeros(shape, bool)
    component[:, :40] = True
    difference[:, :40] = (120.0, 120.0, 120.0)
    target = np.zeros(shape, bool)
    target[10:14, 40:44] = True
    component |= target
    difference[target] = (200.0, -10.0, -10.0)
    distance = np.linalg.norm(difference, axis=2).astype(np.float32)
    assert distance[target].max() < distance[~target & component].min()
    pixels = difference + np.array(TABLE, np.float32)
    parts = colored_parts(pixels, difference, distance, component,
                          min_area=3, split_angle_rad=np.radians(15.0))
    assert len(parts) == 2
    masks = {p.tobytes() for p, _ in parts}
    assert masks == {target.tobytes(), (component & ~target).tobytes()}
    red = next(c for p, c in parts if p[10, 41])
    np.testing.assert_allclose(red, np.array(TABLE) + (200, -10, -10))


def test_the_contrasted_pixels_are_those_at_half_the_largest_distance():
    distance = np.array([[1.0, 4.0, 5.0, 8.0, 20.0]])
    component = np.array([[True, True, True, True, False]])
    # Half of the component's largest, 8, is 4.
    np.testing.assert_array_equal(contrasted(distance, component),
                                  [[False, True, True, True, False]])


def test_a_colour_continues_the_nearest_track_within_tolerance():
    tracks = [np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])]
    near_red = np.array([0.95, 0.05, 0.0])
    assert match_track(near_red, tracks, 0.15) == 0
    assert len(tracks) == 2
    # The closed track is never continued: a new one opens.
    assert match_track(near_red, tracks, 0.15, closed=0) == 2
    np.testing.assert_array_equal(tracks[2], near_red)
    assert match_track(np.array([0.0, 0.0, 1.0]), tracks, 0.15) == 3
    assert match_track(near_red, [], 0.15) == 0


def test_an_object_crop_holds_its_parts_with_a_pixel_of_margin():
    first = np.ones((2, 2), bool)
    second = np.array([[True], [False]])
    rows, cols, mask = object_crop(
        [((1, 3, 1, 3), first), ((2, 4, 4, 5), second)], (6, 6))
    # The union box is rows 1..3, columns 1..4; one pixel more each way,
    # clipped to the image.
    assert (rows, cols) == (slice(0, 5), slice(0, 6))
    expected = np.zeros((5, 6), bool)
    expected[1:3, 1:3] = True
    expected[2, 4] = True
    np.testing.assert_array_equal(mask, expected)


def test_the_outline_follows_the_pixel_edges_to_an_eighth_of_a_pixel():
    mask = np.zeros((4, 4), np.uint8)
    mask[1, 2] = 1  # the square u in [2, 3], v in [1, 2]
    uv = outline_uv(mask, 4)
    assert {tuple(p) for p in uv} == {(2.125, 1.125), (2.875, 1.125),
                                      (2.875, 1.875), (2.125, 1.875)}
    assert outline_uv(np.zeros((4, 4), np.uint8), 4).shape == (0, 2)


def test_an_object_is_described_by_its_coverage():
    plane = down_camera_plane()
    table = np.array(TABLE, np.float32)
    red = np.array([240.0, 40.0, 50.0], np.float32)
    # Row 2, columns 2 and 3 red; column 4 half red (a blend).
    difference = np.zeros((8, 8, 3), np.float32)
    difference[2, 2:4] = red - table
    difference[2, 4] = (red - table) / 2
    part = np.zeros((1, 3), bool)
    part[:] = True
    crop = object_crop([((2, 3, 2, 5), part)], (8, 8))
    obj = describe_object(plane, crop, red, difference, table,
                          object_id=7, upsample=4)
    assert obj.id == 7 and not obj.is_self
    assert obj.color == pytest.approx((240 / 255, 40 / 255, 50 / 255))
    expected = (centre_W(2, 2) + centre_W(2, 3) + 0.5 * centre_W(2, 4)) / 2.5
    np.testing.assert_allclose(obj.center_W, expected, atol=1e-12)
    assert obj.axis_angle_rad == pytest.approx(0.0, abs=1e-9)
    assert obj.area_m2 == pytest.approx(2.5 * 0.125**2)
    # The outline: the pixels covered at least half (all three), to an
    # eighth of a pixel inside their edges (u from 2 to 5, v from 2 to 3):
    # x from -0.25 + 1/64 to 0.125 - 1/64, y from 0.125 + 1/64 to
    # 0.25 - 1/64.
    x, y = obj.contour_W[:, 0], obj.contour_W[:, 1]
    assert x.min() == pytest.approx(-0.25 + 1 / 64)
    assert x.max() == pytest.approx(0.125 - 1 / 64)
    assert y.min() == pytest.approx(0.125 + 1 / 64)
    assert y.max() == pytest.approx(0.25 - 1 / 64)
    # An object that covers nothing is none.
    assert describe_object(plane, crop, red, np.zeros((8, 8, 3), np.float32),
                           table, object_id=7, upsample=4) is None


def test_a_body_part_is_described_where_it_is_foreground():
    plane = down_camera_plane()
    pixels = np.zeros((8, 8, 3), np.float32)
    pixels[0:2, 0:2] = 100.0
    link = np.zeros((8, 8), bool)
    link[0:2, 0:3] = True
    foreground = np.zeros((8, 8), bool)
    foreground[0:2, 0:2] = True  # the third column is hidden
    obj = describe_self(plane, 101, link, (0, 2, 0, 3), foreground, pixels,
                        min_area=3)
    assert obj.id == 101 and obj.is_self
    assert obj.color == pytest.approx((100 / 255,) * 3)
    np.testing.assert_allclose(obj.center_W, [-0.375, 0.375], atol=1e-12)
    assert obj.area_m2 == pytest.approx(4 * 0.125**2)
    assert obj.contour_W.shape == (0, 2)
    assert describe_self(plane, 101, link, (0, 2, 0, 3), foreground, pixels,
                         min_area=5) is None
    assert describe_self(plane, 101, link, None, foreground, pixels,
                         min_area=1) is None
