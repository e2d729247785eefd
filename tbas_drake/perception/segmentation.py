"""The camera segmenter's image operations, as plain functions: the table's
colour and the foreground, masks and their boxes, connected components
split by colour, colour tracks, and the objects' descriptions and outlines.

Images are (h, w, 3) arrays of colours in 0..255 (float32 once read);
masks are (h, w) booleans; a box is (r0, r1, c0, c1), rows r0..r1 - 1 and
columns c0..c1 - 1. Crops keep the pixels' row-major order, so sums and
medians over a crop's pixels equal those over the whole image's.
"""

from dataclasses import dataclass
import functools

import cv2
import numpy as np
from scipy.cluster.vq import kmeans2

from tbas_drake.core.messages import ObservedObject
from tbas_drake.perception.image_plane import PIXEL_CENTRE_OFFSET, ImagePlane

# The table's colour is the mode of a coarse colour histogram: this many
# bins per channel, each this many intensity levels wide.
_HISTOGRAM_BINS = 16
_HISTOGRAM_BIN_WIDTH = 16
# The mode refined by medians of the pixels within these colour distances
# of it (the second tighter, once the first has centred it).
_BACKGROUND_RADII = (40.0, 30.0)
# A normal distribution's σ per median absolute deviation.
_MAD_TO_SIGMA = 1.4826
# The smallest spread per channel: one intensity level (quantisation).
_MIN_SIGMA = 1.0
# Colours are 0..255 per channel in images, 0..1 in messages and tracks.
COLOR_SCALE = 255.0
# Keeps a zero contrast (or distance) from dividing by zero.
_DIVISION_FLOOR = 1e-9
# Labels of 8-connected pixels; 16-bit labels while they cannot overflow.
_CONNECTIVITY = 8
_MAX_16_BIT_LABEL = 0xFFFF
# A component is split into at most this many colours (by k-means, seeded
# so that a split is reproducible).
_COLOURS_PER_SPLIT = 2
_KMEANS_SEED = 0
# A colour split looks at the pixels at least this share of the
# component's largest contrast (see contrasted).
_CONTRASTED_SHARE = 0.5
# One pixel of margin around an object's crop, for its outline.
_OUTLINE_MARGIN_PX = 1
# The outline follows the pixels the object covers at least half.
_SOLID_COVERAGE = 0.5


@dataclass
class BackgroundModel:
    """The bare table's colour statistics (0..255 per channel)."""

    color: np.ndarray  # (3,) median colour of the table
    sigma: np.ndarray  # (3,) robust spread per channel (noise included)
    threshold: float  # foreground distance threshold (colour units)


def learn_background(
    rgb: np.ndarray, *, min_contrast: float, noise_factor: float
) -> BackgroundModel:
    """The table's colour from one image of the work space: the table fills
    most of the view, so its colour is the image's dominant colour (the
    mode of a coarse colour histogram, refined by a median); its spread
    (robust, from the median absolute deviation) sets the threshold: at
    least `min_contrast`, else `noise_factor` spreads."""
    pixels = rgb.reshape(-1, 3).astype(np.float32)
    bins = np.clip(
        pixels // _HISTOGRAM_BIN_WIDTH, 0, _HISTOGRAM_BINS - 1
    ).astype(np.int64)
    keys = (
        bins[:, 0] * _HISTOGRAM_BINS**2
        + bins[:, 1] * _HISTOGRAM_BINS
        + bins[:, 2]
    )
    mode = np.bincount(keys).argmax()
    center = (
        np.array([
            mode // _HISTOGRAM_BINS**2,
            (mode // _HISTOGRAM_BINS) % _HISTOGRAM_BINS,
            mode % _HISTOGRAM_BINS,
        ])
        * _HISTOGRAM_BIN_WIDTH
        + _HISTOGRAM_BIN_WIDTH / 2
    )
    for radius in _BACKGROUND_RADII:
        near = np.linalg.norm(pixels - center, axis=1) < radius
        center = np.median(pixels[near], axis=0)
    deviation = np.median(np.abs(pixels[near] - center), axis=0)
    sigma = np.maximum(_MAD_TO_SIGMA * deviation, _MIN_SIGMA)
    threshold = max(min_contrast, noise_factor * float(np.linalg.norm(sigma)))
    return BackgroundModel(color=center, sigma=sigma, threshold=threshold)


def channel_norm(values: np.ndarray) -> np.ndarray:
    """|values| over the last axis of 3 channels, term for term as
    np.linalg.norm(values, axis=-1) (a reduction over a trailing axis of 3
    costs several times more)."""
    squares = values * values
    return np.sqrt(squares[..., 0] + squares[..., 1] + squares[..., 2])


def color_difference(rgb: np.ndarray, table_color: np.ndarray):
    """(pixels, difference, distance): the (h, w, 3) uint8 image as float32,
    each pixel's colour minus the table's, and the length of that."""
    height, width = rgb.shape[:2]
    pixels = rgb.astype(np.float32)
    # pixels - colour, broadcast along whole rows (a 3-channel inner
    # loop costs several times more for the same values).
    difference = (
        pixels.reshape(height, -1) - np.tile(table_color, width)
    ).reshape(pixels.shape)
    return pixels, difference, channel_norm(difference)


def blend_share(changes: np.ndarray, towards: np.ndarray) -> np.ndarray:
    """How much of colour change `towards` (an object's colour minus the
    table's) each colour change (n, 3) holds, in [0, 1]: its projection
    onto `towards` (a pixel that the object covers in part blends the two
    colours)."""
    return np.clip(
        changes @ towards / max(towards @ towards, _DIVISION_FLOOR), 0.0, 1.0
    )


def blend_like(
    changes: np.ndarray, towards: np.ndarray, tolerance: float
) -> np.ndarray:
    """Which colour changes (n, 3) are a blend of `towards` with the
    table's colour: whose residual off that blend is below `tolerance`."""
    share = blend_share(changes, towards)
    residual = changes - share[:, None] * towards
    return channel_norm(residual) < tolerance


def median(values: np.ndarray):
    """np.median(values, axis=0), bit for bit, for a non-empty array
    without NaNs, at a fraction of its overhead (it runs several times per
    object and frame): the middle value, or the mean of the two middle
    values in the array's own precision, as np.median takes it."""
    half = len(values) // 2
    # (np.partition is this copy and partition, behind a wrapper.)
    part = values.copy(order="K")
    if len(values) % 2:
        part.partition(half, axis=0)
        return part[half]
    part.partition((half - 1, half), axis=0)
    return (part[half - 1] + part[half]) / 2


def masked(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """values[mask] for (h, w, k) values and an (h, w) mask, several times
    faster than numpy's boolean index over trailing channels."""
    return masked_at(values, mask_index(mask))


def mask_index(mask: np.ndarray) -> np.ndarray:
    """np.flatnonzero(mask), without its wrappers' overhead."""
    return mask.ravel().nonzero()[0]


def masked_at(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """masked(values, mask) given mask_index(mask), so that one mask's
    index serves several arrays."""
    return values.reshape(-1, values.shape[-1]).take(index, axis=0)


def inside_convex(x: np.ndarray, y: np.ndarray, polygon: np.ndarray):
    """Which of the points (x, y) (two arrays of one shape) lie inside the
    counter-clockwise convex `polygon` (n, 2), its edges included."""
    # All edges at once (edges first, so the reduction runs over whole
    # planes), each cross product term for term as an edge loop's.
    a = polygon[:, :, None, None]
    edge = np.concatenate([polygon[1:], polygon[:1]])[:, :, None, None] - a
    cross = edge[:, 0] * (y - a[:, 1]) - edge[:, 1] * (x - a[:, 0])
    return np.logical_and.reduce(cross >= 0, axis=0)


def union_box(a, b):
    """The smallest box holding boxes a and b (None for an empty box)."""
    if a is None or b is None:
        return a if b is None else b
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


def bounding_slices(mask: np.ndarray, margin: int = 0):
    """Row and column slices of the smallest box holding `mask`'s pixels,
    grown by `margin` and clipped to the image (None when it is empty)."""
    rows = np.flatnonzero(mask.any(axis=1))
    if not rows.size:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    r0, c0 = max(rows[0] - margin, 0), max(cols[0] - margin, 0)
    r1 = min(rows[-1] + 1 + margin, mask.shape[0])
    c1 = min(cols[-1] + 1 + margin, mask.shape[1])
    return slice(r0, r1), slice(c0, c1)


def bounding_box(mask: np.ndarray):
    """bounding_slices(mask) as a box (None when the mask is empty)."""
    found = bounding_slices(mask)
    if found is None:
        return None
    rows, cols = found
    return rows.start, rows.stop, cols.start, cols.stop


def principal_axis_angle(points: np.ndarray, weights: np.ndarray) -> float:
    """The principal axis of weighted points (n, 2), in (-π/2, π/2]."""
    # (np.add.reduce is what .sum() reduces with, without its wrapper.)
    w = weights / np.add.reduce(weights)
    mean = w @ points
    d = points - mean
    dx, dy = d[:, 0], d[:, 1]
    m20 = w @ (dx**2)
    m02 = w @ (dy**2)
    m11 = w @ (dx * dy)
    angle = 0.5 * np.arctan2(2 * m11, m20 - m02)
    if angle <= -np.pi / 2:
        angle += np.pi
    return float(angle)


def label_components(mask: np.ndarray):
    """(count, labels, stats) of the 8-connected components of `mask`, as
    cv2.connectedComponentsWithStats gives them (label 0 the rest)."""
    height, width = mask.shape
    # At most one component per 2 × 2 block, plus the rest: 16-bit labels
    # when they cannot overflow (the same labels, three times faster than
    # OpenCV's 32-bit path).
    max_labels = ((height + 1) // 2) * ((width + 1) // 2) + 1
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        mask.astype(np.uint8),
        connectivity=_CONNECTIVITY,
        ltype=cv2.CV_16U if max_labels <= _MAX_16_BIT_LABEL else cv2.CV_32S,
    )
    return count, labels, stats


def solid_half(distance: np.ndarray, component: np.ndarray) -> np.ndarray:
    """The component's more contrasted half: its pixels at least as far
    from the table's colour as their median."""
    return component & (distance >= median(distance[component]))


def contrasted(distance: np.ndarray, component: np.ndarray) -> np.ndarray:
    """The component's pixels at least _CONTRASTED_SHARE of its largest
    distance from the table's colour: whole pixels of every object in it,
    however small (a median would keep only the larger object's), and
    not the blends at its edges, whose directions noise turns."""
    return component & (
        distance >= _CONTRASTED_SHARE * distance[component].max())


def split_by_colour(
    difference: np.ndarray,
    distance: np.ndarray,
    component: np.ndarray,
    solid: np.ndarray,
    *,
    min_area: int,
    split_angle_rad: float,
) -> list:
    """The component as one mask per colour in it: two objects of
    different colours that touch (a target against the tool) make one
    connected component. A pixel's colour is a blend of an object's and
    the table's, so its direction away from the table's colour is the
    object's whatever the blend: the directions of the component's
    contrasted pixels (`solid`, see contrasted) are split in two by k-means,
    and when the two differ by more than `split_angle_rad` each pixel goes
    to the nearer (each part at least `min_area` pixels). Unsplit, the list
    holds `component` itself."""
    if np.count_nonzero(solid) < _COLOURS_PER_SPLIT * min_area:
        return [component]
    # The directions channel by channel (reductions over a trailing
    # axis of 3 are slow).
    solid_distance = distance[solid]
    channels = [
        difference[..., c][solid] / solid_distance for c in range(3)
    ]
    # A second colour shows as at least min_area directions more than
    # half the split angle from the mean: so it does however small its
    # part (a target against the screen is a hundredth of it).
    mean = np.array([c.mean() for c in channels])
    mean /= max(float(np.linalg.norm(mean)), _DIVISION_FLOOR)
    cosines = channels[0] * mean[0] + channels[1] * mean[1] + (
        channels[2] * mean[2])
    if np.count_nonzero(cosines < np.cos(0.5 * split_angle_rad)) < min_area:
        return [component]
    samples = np.column_stack(channels)
    samples = samples.astype(float)
    directions = difference / np.maximum(distance, _DIVISION_FLOOR)[..., None]
    centers, _ = kmeans2(
        samples, _COLOURS_PER_SPLIT, minit="++", seed=_KMEANS_SEED
    )
    centers /= np.linalg.norm(centers, axis=1, keepdims=True)
    if centers[0] @ centers[1] > np.cos(split_angle_rad):
        return [component]
    near_first = directions @ centers[0] >= directions @ centers[1]
    parts = [component & near_first, component & ~near_first]
    if min(part.sum() for part in parts) < min_area:
        return [component]
    return parts


def colored_parts(
    pixels: np.ndarray,
    difference: np.ndarray,
    distance: np.ndarray,
    component: np.ndarray,
    *,
    min_area: int,
    split_angle_rad: float,
) -> list:
    """The component split by colour (see split_by_colour), as (part,
    colour) pairs: the colour of a part is the median of its more
    contrasted half (edge pixels blend with the table)."""
    solid = solid_half(distance, component)
    parts = split_by_colour(
        difference,
        distance,
        component,
        contrasted(distance, component),
        min_area=min_area,
        split_angle_rad=split_angle_rad,
    )
    colored = []
    for part in parts:
        if part is not component:
            solid = solid_half(distance, part)
        colored.append((part, median(masked(pixels, solid))))
    return colored


def vector_length(vector: np.ndarray):
    """np.linalg.norm(vector) of a real 1-D vector, bit for bit: the root of
    its dot product with itself, as norm takes it, without norm's
    overhead."""
    return np.sqrt(vector.dot(vector))


def match_track(
    color: np.ndarray, track_colors: list, tolerance: float, closed: int = -1
) -> int:
    """The track of the nearest colour (0..1) within `tolerance` (never the
    `closed` one: the assimilated tool's), else a new track, appended to
    `track_colors`."""
    if track_colors:
        distances = [
            np.inf if k == closed else vector_length(color - c)
            for k, c in enumerate(track_colors)
        ]
        best = int(np.argmin(distances))
        if distances[best] < tolerance:
            return best
    track_colors.append(color.copy())
    return len(track_colors) - 1


def object_crop(parts: list, image_shape: tuple[int, int]):
    """The rows and columns of the image holding the object made of
    `parts` ((r0, r1, c0, c1) box, mask in it), with a margin for the
    outline, and its mask there."""
    r0, r1, c0, c1 = functools.reduce(union_box, [b for b, _ in parts])
    r0 = max(r0 - _OUTLINE_MARGIN_PX, 0)
    c0 = max(c0 - _OUTLINE_MARGIN_PX, 0)
    r1 = min(r1 + _OUTLINE_MARGIN_PX, image_shape[0])
    c1 = min(c1 + _OUTLINE_MARGIN_PX, image_shape[1])
    mask = np.zeros((r1 - r0, c1 - c0), bool)
    for (p0, p1, q0, q1), part in parts:
        mask[p0 - r0 : p1 - r0, q0 - c0 : q1 - c0] |= part
    return slice(r0, r1), slice(c0, c1), mask


def outline_uv(mask: np.ndarray, upsample: int) -> np.ndarray:
    """The outer outline (n, 2) in image coordinates (u, v) of the largest
    piece of the uint8 `mask`, following the pixel squares' edges (to
    1 / (2·upsample) pixel): the contour of the mask upsampled `upsample`
    times (so it runs along the squares' outline, not their centres).
    Empty (0, 2) when the mask is."""
    # The mask's bounding box with a one-pixel margin (the same outline,
    # shifted, for a fraction of the work).
    x, y, w, h = cv2.boundingRect(mask)
    if not w:
        return np.zeros((0, 2))
    r0 = max(y - _OUTLINE_MARGIN_PX, 0)
    c0 = max(x - _OUTLINE_MARGIN_PX, 0)
    r1 = min(y + h + _OUTLINE_MARGIN_PX, mask.shape[0])
    c1 = min(x + w + _OUTLINE_MARGIN_PX, mask.shape[1])
    big = cv2.resize(
        np.ascontiguousarray(mask[r0:r1, c0:c1]),
        None,
        fx=upsample,
        fy=upsample,
        interpolation=cv2.INTER_NEAREST,
    )
    contours, _ = cv2.findContours(
        big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    if not contours:
        return np.zeros((0, 2))
    largest = max(contours, key=cv2.contourArea)[:, 0, :]
    return (largest.astype(float) + PIXEL_CENTRE_OFFSET) / upsample + (c0, r0)


def outline_W(
    plane: ImagePlane, mask: np.ndarray, offset_px, upsample: int
) -> np.ndarray:
    """outline_uv of `mask`, the image's crop whose corner is at (column,
    row) `offset_px`, in W."""
    uv = outline_uv(mask, upsample)
    if not len(uv):
        return np.zeros((0, 2))
    return plane.to_W(uv + offset_px)


def describe_object(
    plane: ImagePlane,
    crop: tuple[slice, slice, np.ndarray],
    color: np.ndarray,
    difference: np.ndarray,
    table_color: np.ndarray,
    *,
    object_id: int,
    upsample: int,
) -> ObservedObject | None:
    """The object of colour `color` whose pixels are the mask of `crop`
    (rows, columns, mask in them; see object_crop): its coverage-weighted
    centre and principal axis, area and outline in W (None when it covers
    nothing)."""
    rows, cols, mask = crop
    difference = difference[rows, cols]
    pixel_W = plane.pixel_W[rows, cols]
    # Coverage of each pixel by the object: the projection of its colour
    # change onto the object's own contrast against the table.
    index = mask_index(mask)
    coverage = blend_share(masked_at(difference, index), color - table_color)
    total = coverage.sum()
    if total <= 0:
        return None
    points = masked_at(pixel_W, index)
    center = coverage @ points / total
    solid = np.zeros(mask.shape, np.uint8)
    solid[mask] = coverage >= _SOLID_COVERAGE
    contour = outline_W(
        plane,
        solid if solid.any() else mask.astype(np.uint8),
        (cols.start, rows.start),
        upsample,
    )
    return ObservedObject(
        id=object_id,
        color=tuple(float(c) for c in color / COLOR_SCALE),
        center_W=center,
        axis_angle_rad=principal_axis_angle(points, coverage),
        contour_W=contour,
        area_m2=float(total) * plane.pixel_area_m2,
    )


def describe_self(
    plane: ImagePlane,
    self_id: int,
    self_mask: np.ndarray,
    box,
    foreground: np.ndarray,
    pixels: np.ndarray,
    *,
    min_area: int,
) -> ObservedObject | None:
    """A part of the body (a link, the assimilated tool) whose pixels are
    `self_mask` (all of them in `box`), as an is_self object: the
    foreground there, when at least `min_area` pixels (no outline)."""
    if box is None:
        return None
    box = slice(box[0], box[1]), slice(box[2], box[3])
    index = mask_index(self_mask[box] & foreground[box])
    area = len(index)
    if area < min_area:
        return None
    weights = np.ones(area)
    points = masked_at(plane.pixel_W[box], index)
    return ObservedObject(
        id=self_id,
        color=tuple(median(masked_at(pixels[box], index)) / COLOR_SCALE),
        center_W=weights @ points / weights.sum(),
        axis_angle_rad=principal_axis_angle(points, weights),
        contour_W=np.zeros((0, 2)),
        area_m2=float(area) * plane.pixel_area_m2,
        is_self=True,
    )
