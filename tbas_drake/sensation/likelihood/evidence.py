"""The evidence that updates the likelihood map (Sec. III-C, Fig. 8), as
factors and moves of the grid:

- camera: where the camera sees the table and no target, the target is not;
  a target seen concentrates the map at what was seen;
- action history: where the tool passed without contact (sweep.py);
- contact: the target touches the tool at the contact point from outside,
  so its centre lies at its radius from the polygon, near the contact point
  (an arc on the far side of the contacted face);
- push: when the contact ends, the associative memory's displacement
  distribution for the contact's impulse moves the probability along the
  push (a convolution).

Sign convention (ContactLineSolver's): ContactEstimate.force_W and
impulse_W are what the tool applies to the touched object, so the target is
pushed along +impulse_W; the sign is checked against the contacted face's
outward normal when the tool polygon is known.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy import ndimage

from tbas_drake.core.config_checks import (
    at_most,
    non_negative_fields,
    positive_fields,
)
from tbas_drake.core.messages import (
    BodySchema,
    ContactEstimate,
    Observations,
)
from tbas_drake.sensation.likelihood.grid import (
    GridSpec,
    bounding_window,
    cell_geometry,
    is_empty,
    window,
    window_shape,
)
from tbas_drake.sensation.likelihood.sweep import (
    distance_to_polygon,
    outward_normal_at,
    swept_mask,
)
from tbas_drake.sensation.likelihood.visibility import TARGET_TOP_Z_M

# The contact likelihood is computed within this many σ of the target's
# ring around the contact point; beyond, it is the background.
_WINDOW_SIGMAS = 5.0
# What a contact leaves to the cells it rules out (not zero: a wrong
# contact estimate must not erase the map).
_CONTACT_BACKGROUND = 1e-6
# The same for a seen target's Gaussian.
_SEEN_BACKGROUND = 1e-9
# An impulse or skin force below this norm has no direction.
_MIN_PUSH = 1e-9
# An observed object counts as the target only when its area is at most
# this multiple of the target's disc.
_MAX_AREA_RATIO = 2.5
# Gauss–Hermite nodes of the push convolution, along and across the push.
_NODES_ALONG = 9
_NODES_ACROSS = 5


@dataclass
class EvidenceParameters:
    """How much each kind of evidence is trusted."""

    camera_miss_probability: float = 0.02  # target in view yet not seen
    seen_sigma_m: float = 0.01  # spread of a seen target's centre
    sweep_pass_probability: float = 0.02  # tool passed, contact not felt
    sweep_margin_m: float = 0.005  # clearance kept below the radius
    contact_radial_sigma_m: float = 0.01
    contact_along_sigma_m: float = 0.015
    # While the contact lasts the target moves with the contact point; the
    # map is blurred by this fraction of the point's move plus this length.
    tracking_blur_fraction: float = 0.5
    tracking_blur_m: float = 0.005
    floor: float = 1e-12  # no cell of the support ever reaches zero
    color_tolerance: float = 0.3  # RGB distance to the target's colour
    target_top_z_m: float = TARGET_TOP_Z_M  # where the camera sees its top

    def problems(self) -> list[str]:
        probabilities = ("camera_miss_probability", "sweep_pass_probability")
        found = non_negative_fields(self, *probabilities)
        for name in probabilities:
            found += at_most(name, getattr(self, name), 1.0)
        found += positive_fields(
            self, "seen_sigma_m", "contact_radial_sigma_m",
            "contact_along_sigma_m", "floor", "color_tolerance",
        )
        found += non_negative_fields(
            self, "sweep_margin_m", "tracking_blur_fraction",
            "tracking_blur_m", "target_top_z_m",
        )
        return found


def contact_likelihood(
    grid: GridSpec,
    contact_point_W,
    radius_m: float,
    *,
    polygon_W: np.ndarray | None = None,
    push_direction_W=None,
    radial_sigma_m: float = 0.01,
    along_sigma_m: float = 0.015,
    background: float = _CONTACT_BACKGROUND,
) -> np.ndarray:
    """The likelihood of a contact at `contact_point_W`: the target's centre
    is at its radius from the tool polygon, its nearest polygon point near
    the contact point (an arc on the far side of the face). Without the
    polygon: at its radius from the point along the push direction, or on
    the whole ring when that is unknown too."""
    L = np.full(grid.shape, background)
    p = np.asarray(contact_point_W, dtype=float)
    half = radius_m + _WINDOW_SIGMAS * max(radial_sigma_m, along_sigma_m)
    rows, cols = window(grid, p, half)
    if is_empty(rows, cols):
        return L
    X, Y, _ = cell_geometry(grid)
    points = np.column_stack([X[rows, cols].ravel(), Y[rows, cols].ravel()])
    if polygon_W is not None:
        d, nearest, inside = distance_to_polygon(points, polygon_W)
        along2 = np.sum((nearest - p) ** 2, axis=1)
        value = np.exp(-0.5 * ((d - radius_m) / radial_sigma_m) ** 2) * np.exp(
            -0.5 * along2 / along_sigma_m**2
        )
        value[inside] = 0.0
    elif push_direction_W is not None:
        u = np.asarray(push_direction_W, float)
        u = u / np.linalg.norm(u)
        center = p + radius_m * u
        value = np.exp(
            -0.5 * np.sum((points - center) ** 2, axis=1) / along_sigma_m**2
        )
    else:
        r = np.hypot(points[:, 0] - p[0], points[:, 1] - p[1])
        value = np.exp(-0.5 * ((r - radius_m) / radial_sigma_m) ** 2)
    L[rows, cols] = np.maximum(
        value.reshape(window_shape(rows, cols)), background
    )
    return L


def touched_somewhere_likelihood(
    grid: GridSpec,
    polygon_W: np.ndarray,
    radius_m: float,
    *,
    radial_sigma_m: float = 0.01,
    background: float = _CONTACT_BACKGROUND,
) -> np.ndarray:
    """The likelihood of a contact felt on the tool but not localised: the
    target's centre is at its radius from the tool polygon, anywhere
    round it."""
    L = np.full(grid.shape, background)
    rows, cols = bounding_window(
        grid, np.asarray(polygon_W, float),
        radius_m + _WINDOW_SIGMAS * radial_sigma_m)
    if is_empty(rows, cols):
        return L
    X, Y, _ = cell_geometry(grid)
    points = np.column_stack([X[rows, cols].ravel(), Y[rows, cols].ravel()])
    d, _, inside = distance_to_polygon(points, polygon_W)
    value = np.exp(-0.5 * ((d - radius_m) / radial_sigma_m) ** 2)
    value[inside] = 0.0
    L[rows, cols] = np.maximum(
        value.reshape(window_shape(rows, cols)), background)
    return L


def _shifted(probability: np.ndarray, grid: GridSpec, shift_W) -> np.ndarray:
    """The map moved by `shift_W` (bilinear; what leaves the grid is
    lost)."""
    return ndimage.shift(
        probability,
        (shift_W[1] / grid.cell_m, shift_W[0] / grid.cell_m),
        order=1,
        mode="constant",
        cval=0.0,
        prefilter=False,
    )


def push_convolve(
    probability: np.ndarray,
    grid: GridSpec,
    direction_W,
    mean_m: float,
    sigma_m: float,
    lateral_sigma_m: float,
    *,
    nodes_along: int = _NODES_ALONG,
    nodes_across: int = _NODES_ACROSS,
) -> np.ndarray:
    """Moves the probability along `direction_W` by a displacement ~
    N(mean, σ²) truncated at 0, spread across by N(0, lateral σ²): the sum
    of bilinear shifts over a Gauss–Hermite tensor grid of displacements.
    Mass shifted off the grid is lost (the caller renormalises)."""
    u = np.asarray(direction_W, dtype=float)
    u = u / np.linalg.norm(u)
    n = np.array([-u[1], u[0]])
    x_along, w_along = np.polynomial.hermite_e.hermegauss(nodes_along)
    x_across, w_across = np.polynomial.hermite_e.hermegauss(nodes_across)
    if sigma_m <= 0.0:
        x_along, w_along = np.zeros(1), np.ones(1)
    if lateral_sigma_m <= 0.0:
        x_across, w_across = np.zeros(1), np.ones(1)
    out = np.zeros_like(probability)
    total_weight = float(np.sum(w_along) * np.sum(w_across))
    for xa, wa in zip(x_along, w_along):
        s = max(0.0, mean_m + sigma_m * xa)
        for xc, wc in zip(x_across, w_across):
            shift_W = s * u + lateral_sigma_m * xc * n
            out += (wa * wc / total_weight) * _shifted(
                probability, grid, shift_W
            )
    return out


def tracked_contact(
    probability: np.ndarray,
    grid: GridSpec,
    delta_W: np.ndarray,
    params: EvidenceParameters,
) -> np.ndarray:
    """The map while a contact lasts and its point moves by `delta_W`: the
    target moves with it (shifted, then blurred by the tracking blur)."""
    p = _shifted(probability, grid, delta_W)
    blur = (
        params.tracking_blur_fraction * float(np.linalg.norm(delta_W))
        + params.tracking_blur_m
    )
    return ndimage.gaussian_filter(p, blur / grid.cell_m)


def swept_evidence(
    probability: np.ndarray,
    grid: GridSpec,
    polygon_G: np.ndarray,
    pose_from,
    pose_to,
    radius_m: float,
    params: EvidenceParameters,
) -> np.ndarray:
    """The map after the tool moved from `pose_from` to `pose_to` without
    contact: the cells within the target's radius (less the margin) of the
    sweep keep the pass probability."""
    swept = swept_mask(
        grid, polygon_G, pose_from, pose_to, radius_m - params.sweep_margin_m
    )
    return np.where(
        swept, probability * params.sweep_pass_probability, probability
    )


def skin_push(contact: ContactEstimate) -> np.ndarray | None:
    """The way the skin pushed the target (its force), None when unknown."""
    push = np.asarray(contact.force_W, dtype=float)
    if np.linalg.norm(push) <= _MIN_PUSH:
        return None
    return push


def push_direction(
    contact: ContactEstimate, polygon_W: np.ndarray | None, point
) -> np.ndarray | None:
    """The unit direction the contact's impulse pushed the target, turned
    to point out of the contacted face when the polygon is known; None
    without an impulse."""
    J = np.asarray(contact.impulse_W, dtype=float)
    if not np.all(np.isfinite(J)) or np.linalg.norm(J) <= _MIN_PUSH:
        return None
    u = J / np.linalg.norm(J)
    if polygon_W is not None and point is not None and not contact.on_arm:
        if float(u @ outward_normal_at(polygon_W, point)) < 0.0:
            u = -u
    return u


def find_target(
    observations: Observations,
    body_schema: BodySchema,
    color,
    radius_m: float,
    color_tolerance: float = 0.3,
):
    """The observed object that is the target: not the arm, not the tool,
    no bigger than the target, of the target's colour (or, with no colour
    known, the nearest to its size). A tool of about the target's colour
    (the branch's brown, in shade) is far bigger."""
    best, best_score = None, math.inf
    full_area = math.pi * radius_m**2
    for obj in observations.objects:
        if obj.is_self or (
            body_schema.tool_id >= 0 and obj.id == body_schema.tool_id
        ):
            continue
        if obj.area_m2 > _MAX_AREA_RATIO * full_area:
            continue
        if color is not None:
            score = float(
                np.linalg.norm(
                    np.asarray(obj.color, float) - np.asarray(color, float)
                )
            )
            if score > color_tolerance:
                continue
        else:
            if not obj.area_m2 > 0.0:
                continue
            score = abs(obj.area_m2 - full_area)
        if score < best_score:
            best, best_score = obj, score
    return best


def seen_target_likelihood(
    grid: GridSpec, target, radius_m: float, params: EvidenceParameters
) -> np.ndarray:
    """The likelihood of the target seen at `target.center_W`: a Gaussian
    of seen_sigma_m, wider by the part of its disc that was hidden."""
    X, Y, _ = cell_geometry(grid)
    c = np.asarray(target.center_W, dtype=float)
    fraction = (
        min(1.0, target.area_m2 / (math.pi * radius_m**2))
        if target.area_m2 > 0
        else 1.0
    )
    sigma = params.seen_sigma_m + radius_m * (1.0 - fraction)
    return (
        np.exp(-0.5 * ((X - c[0]) ** 2 + (Y - c[1]) ** 2) / sigma**2)
        + _SEEN_BACKGROUND
    )
