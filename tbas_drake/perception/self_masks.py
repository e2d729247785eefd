"""The body in the camera's image, as plain functions: the pixels of the
arm's links (the base disc with link 1), the band around them whose colour
is the arm's, and the assimilated tool carried to the hand pose.

Frames: W is the world, G the grip frame; masks are (h, w) booleans and a
box is (r0, r1, c0, c1) (see segmentation).
"""

import math

import cv2
import numpy as np
import shapely

from tbas_drake.core.messages import BodySchema
from tbas_drake.core.planar import rotation
from tbas_drake.perception.image_plane import ImagePlane, pixel_box
from tbas_drake.perception.segmentation import (
    COLOR_SCALE,
    blend_like,
    bounding_box,
    inside_convex,
    union_box,
)

# The arm's colour is learned from the pixels one pixel's erosion inside
# the links' outlines (none of them blends with the table) ...
_INNER_KERNEL = np.ones((3, 3))
# ... once at least this many of them are foreground (an arm out of view
# teaches no colour).
_MIN_ARM_COLOR_PIXELS = 5
# A pixel whose centre lies within half its diagonal of a shape may still
# overlap it (in pixels).
_HALF_PIXEL_DIAGONAL = math.sqrt(0.5)
# A polygon needs three vertices.
_MIN_POLYGON_VERTICES = 3


def base_disc(plane: ImagePlane, radius_m: float):
    """(mask, box) of the pixels whose centres lie within `radius_m` of the
    arm's base (at the origin of W); it never moves."""
    mask = np.linalg.norm(plane.pixel_W, axis=2) < radius_m
    return mask, bounding_box(mask)


def link_masks(plane: ImagePlane, outlines_W: list, base) -> list:
    """One (mask, box) per link: the pixels whose centres fall inside the
    link's outline (n, 2) in W (ArmModel.link_outlines_W), the renderer's
    own coverage rule, and a box holding all of them (None when there are
    none). The base disc (mask, box) `base` joins link 1."""
    masks = []
    base_mask, base_box = base
    shape = plane.shape
    # Only the pixels in an outline's pixel box can have their centre
    # inside it: test those alone (all outlines projected at once).
    u, v = plane.project(np.concatenate(outlines_W))
    first = 0
    for i, outline_W in enumerate(outlines_W):
        corners = slice(first, first + len(outline_W))
        first += len(outline_W)
        r0, r1, c0, c1 = pixel_box(u[corners], v[corners], shape)
        mask = base_mask.copy() if i == 0 else np.zeros(shape, bool)
        box = base_box if i == 0 else None
        if r1 > r0 and c1 > c0:
            mask[r0:r1, c0:c1] |= inside_convex(
                plane.pixel_x[r0:r1, c0:c1],
                plane.pixel_y[r0:r1, c0:c1],
                outline_W,
            )
            box = union_box(box, (r0, r1, c0, c1))
        masks.append((mask, box))
    return masks


def learn_arm_color(
    core: np.ndarray, foreground: np.ndarray, pixels: np.ndarray
) -> np.ndarray | None:
    """The links' colour (0..255): the median of the foreground pixels well
    inside the links' masks `core` (None when there are too few)."""
    inner = cv2.erode(core.astype(np.uint8), _INNER_KERNEL) > 0
    inner &= foreground
    if inner.sum() >= _MIN_ARM_COLOR_PIXELS:
        return np.median(pixels[inner], axis=0)
    return None


def arm_self_mask(
    core: np.ndarray,
    difference: np.ndarray,
    arm_color: np.ndarray | None,
    table_color: np.ndarray,
    *,
    band_px: int,
    tolerance: float,
) -> np.ndarray:
    """The arm's pixels: the links' masks `core`, and the pixels of the
    `band_px` band around them whose colour change is the arm's, or a blend
    of it with the table's (edge pixels and the links' shaded sides),
    within `tolerance`; so the tool held at the link-3 tip is not eaten.
    Without a learned `arm_color`, the core alone."""
    self_mask = core.copy()
    if band_px > 0 and arm_color is not None:
        kernel = np.ones((2 * band_px + 1,) * 2, np.uint8)
        band = cv2.dilate(core.astype(np.uint8), kernel) > 0
        # Only the band's pixels can join the self mask: test those.
        # (np.take: a boolean index of the whole image is slow.)
        band_index = np.flatnonzero(band)
        in_band = np.take(difference.reshape(-1, 3), band_index, axis=0)
        self_mask.reshape(-1)[band_index] |= blend_like(
            in_band, arm_color - table_color, tolerance
        )
    return self_mask


def assimilated_tool_polygon(
    body_schema: BodySchema | None,
) -> np.ndarray | None:
    """The tool polygon (n, 2) in G once the body schema has assimilated
    one (None before, or with no tool)."""
    if (
        body_schema is None
        or not body_schema.assimilated
        or body_schema.tool_polygon_G is None
        or len(body_schema.tool_polygon_G) < _MIN_POLYGON_VERTICES
    ):
        return None
    return np.asarray(body_schema.tool_polygon_G, float)


def tool_mask(
    plane: ImagePlane,
    X_WG: np.ndarray,
    polygon_G: np.ndarray,
    tool_color: np.ndarray | None,
    difference: np.ndarray,
    table_color: np.ndarray,
    *,
    margin_m: float,
    tolerance: float,
) -> np.ndarray:
    """The pixels of the assimilated tool: its polygon carried to the hand
    pose X_WG = (x, y, φ), the pixels whose centres it covers, and, in the
    band around it where a pixel's square may still overlap it (the
    polygon's error `margin_m` included), the pixels whose colour change
    is a blend of the tool's colour `tool_color` (0..1, its track's; None:
    no band) and the table's, within `tolerance`."""
    x, y, phi = X_WG
    # (R_WG transposed, in C order: the product as it was always taken.)
    polygon_W = polygon_G @ np.ascontiguousarray(rotation(phi).T) + (x, y)
    shape = shapely.Polygon(polygon_W)
    if not shape.is_valid:
        shape = shape.buffer(0)
    pixel_m = math.sqrt(plane.pixel_area_m2)
    reach = shape.buffer(pixel_m * _HALF_PIXEL_DIAGONAL + margin_m)
    # Only the pixels whose centres fall in the band's pixel box are tested
    # (the box only bounds the test: ImagePlane.project will do).
    u, v = plane.project(shapely.get_coordinates(reach.exterior))
    r0, r1, c0, c1 = pixel_box(u, v, difference.shape[:2])
    mask = np.zeros(difference.shape[:2], bool)
    if r1 <= r0 or c1 <= c0:
        return mask
    box = slice(r0, r1), slice(c0, c1)
    px, py = plane.pixel_x[box], plane.pixel_y[box]
    core = shapely.contains_xy(shape, px, py)
    # The band is outside the core: only the pixels outside it are tested.
    band = np.zeros_like(core)
    outside = ~core
    band[outside] = shapely.contains_xy(reach, px[outside], py[outside])
    mask[box] = core
    if tool_color is not None and band.any():
        towards_tool = tool_color * COLOR_SCALE - table_color
        mask[box][band] = blend_like(difference[box][band], towards_tool,
                                     tolerance)
    return mask
