"""Scoring the assimilation against ground truth: the contingency check's
tool detection over the swing, and the learned polygon's IoU with the
tool's true outline."""

import numpy as np
from shapely.geometry import Polygon

from tbas_drake.core.messages import Contingency, InertiaEstimate
from tbas_drake.perception.frame_segmentation import SELF_ID_BASE

# A sample at an end of the scored interval counts despite rounding.
TIME_SLACK_S = 1e-9
# A polygon needs this many vertices to have an area.
MIN_POLYGON_VERTICES = 3


def summarize_contingency(
    samples: list[tuple[float, Contingency]],
    *,
    swing_start_s: float,
    swing_end_s: float,
) -> dict:
    """The record's `contingency` keys from sampled Contingency values:
    tool_detected, detected_at_s (after the swing's start, in s), and, over
    the interval from detection to the swing's end, tool_correlation (the
    tool's median correlation) and max_distractor_correlation (the largest
    median of any other object that is not self); with no detection the
    interval is the whole swing."""
    if not samples:
        return {
            "tool_detected": False,
            "detected_at_s": None,
            "tool_correlation": None,
            "max_distractor_correlation": None,
        }
    final = samples[-1][1]
    detected = final.tool_id >= 0
    begin = final.detected_at_s if detected else swing_start_s
    series: dict[int, list[float]] = {}
    for t, c in samples:
        if begin - TIME_SLACK_S <= t <= swing_end_s + TIME_SLACK_S:
            for obj_id, rho in zip(c.object_ids, c.correlations):
                series.setdefault(obj_id, []).append(rho)
    medians = {k: float(np.median(v)) for k, v in series.items()}
    others = [
        v for k, v in medians.items() if k != final.tool_id and k < SELF_ID_BASE
    ]
    return {
        "tool_detected": detected,
        "detected_at_s": (
            final.detected_at_s - swing_start_s if detected else None
        ),
        "tool_correlation": medians.get(final.tool_id) if detected else None,
        "max_distractor_correlation": max(others) if others else 0.0,
    }


def polygon_iou(polygon_G: np.ndarray | None, shape_G) -> float:
    """Area IoU of a learned polygon (n, 2) against a shapely shape, both
    in G (0 when there is no polygon). For scoring only."""
    if polygon_G is None or len(polygon_G) < MIN_POLYGON_VERTICES:
        return 0.0
    learned = Polygon(polygon_G).buffer(0)
    union = learned.union(shape_G).area
    return float(learned.intersection(shape_G).area / union) if union else 0.0


def relative_errors(
    estimate: InertiaEstimate, mass_kg: float, com_G, izz_com_kgm2: float
) -> dict:
    """The record's rel_error (docs/design.md): mass,
    |c_est − c_true| / |c_true|, izz."""
    com_true = np.asarray(com_G, float)[:2]
    return {
        "mass": abs(estimate.mass_kg - mass_kg) / mass_kg,
        "com": float(
            np.linalg.norm(np.asarray(estimate.com_G) - com_true)
            / np.linalg.norm(com_true)
        ),
        "izz": abs(estimate.izz_com_kgm2 - izz_com_kgm2) / izz_com_kgm2,
    }
