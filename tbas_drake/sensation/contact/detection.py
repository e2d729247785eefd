"""Contact onset and release from the residual force: a first-order filter
and a hysteresis rule with minimum durations (DetectionConfig)."""

from dataclasses import dataclass, field
import enum
import math

import numpy as np

from tbas_drake.sensation.contact.config import DetectionConfig
from tbas_drake.sensation.contact.values import copy_with

# Readings' times are sums of periods: a duration or period short by
# rounding only still counts as elapsed.
TIME_TOLERANCE_S = 1e-9
# The filter's time constant floor: a zero time constant passes the
# residual unfiltered.
_MIN_TIME_CONSTANT_S = 1e-12


class DetectorEvent(enum.StrEnum):
    """What one detector step saw happen."""

    NONE = ""
    # The filtered force first rose above the release level (not yet a
    # contact; where a confirmed contact starts).
    RISING = "rising"
    ONSET = "onset"
    RELEASE = "release"


@dataclass
class DetectorState:
    filtered_force: np.ndarray = field(default_factory=lambda: np.zeros(2))
    filtered_torque: float = 0.0
    in_contact: bool = False
    above_since_s: float | None = None  # first time above release_N
    onset_candidate_s: float | None = None  # first time above onset_N
    below_since_s: float | None = None


def filtered_residual(
    state: DetectorState,
    force_x: float,
    force_y: float,
    torque: float,
    dt: float,
    config: DetectionConfig,
) -> tuple[float, float, float, float]:
    """The detector's first-order filter on the residual, in plain floats:
    (filtered f_x, f_y, τ, |filtered f|)."""
    a = min(1.0, dt / max(config.filter_time_constant_s, _MIN_TIME_CONSTANT_S))
    previous_x, previous_y = state.filtered_force.tolist()
    fx = (1 - a) * previous_x + a * force_x
    fy = (1 - a) * previous_y + a * force_y
    filtered_torque = (1 - a) * state.filtered_torque + a * torque
    return fx, fy, filtered_torque, math.sqrt(fx * fx + fy * fy)


def _held_for(since_s: float, time_s: float, dt: float, duration_s: float):
    """Whether readings from `since_s` to `time_s`, each standing for the
    period before it, span `duration_s`."""
    return time_s - since_s + dt >= duration_s - TIME_TOLERANCE_S


def _step_while_free(
    s: DetectorState, magnitude: float, time_s: float, dt: float,
    config: DetectionConfig,
) -> DetectorEvent:
    """Out of contact: track the rise above release_N and the stay above
    onset_N; onset once that has lasted min_duration_s. Updates `s`."""
    event = DetectorEvent.NONE
    if magnitude > config.release_N:
        if s.above_since_s is None:
            s.above_since_s = time_s
            event = DetectorEvent.RISING
    else:
        s.above_since_s = None
    if magnitude > config.onset_N:
        if s.onset_candidate_s is None:
            s.onset_candidate_s = time_s
        if _held_for(s.onset_candidate_s, time_s, dt, config.min_duration_s):
            s.in_contact = True
            s.below_since_s = None
            event = DetectorEvent.ONSET
    else:
        s.onset_candidate_s = None
    return event


def _step_in_contact(
    s: DetectorState, magnitude: float, time_s: float, dt: float,
    config: DetectionConfig,
) -> DetectorEvent:
    """In contact: release once below release_N for release_duration_s.
    Updates `s`."""
    if not magnitude < config.release_N:
        s.below_since_s = None
        return DetectorEvent.NONE
    if s.below_since_s is None:
        s.below_since_s = time_s
    if not _held_for(s.below_since_s, time_s, dt, config.release_duration_s):
        return DetectorEvent.NONE
    s.in_contact = False
    s.above_since_s = None
    s.onset_candidate_s = None
    s.below_since_s = None
    return DetectorEvent.RELEASE


def update_detector(
    state: DetectorState,
    force: np.ndarray,
    torque: float,
    time_s: float,
    dt: float,
    config: DetectionConfig,
) -> tuple[DetectorState, DetectorEvent]:
    """One step of the hysteresis detector on the residual: the new state
    and what happened (DetectorEvent, equal to its string)."""
    fx, fy, filtered_torque, magnitude = filtered_residual(
        state, float(force[0]), float(force[1]), float(torque), dt, config
    )
    s = copy_with(
        state,
        filtered_force=np.array((fx, fy)),
        filtered_torque=filtered_torque,
    )
    if s.in_contact:
        return s, _step_in_contact(s, magnitude, time_s, dt, config)
    return s, _step_while_free(s, magnitude, time_s, dt, config)


def quiet_detector_step(
    state: DetectorState,
    residual: tuple[float, float, float] | None,
    dt: float,
    config: DetectionConfig,
) -> DetectorState | None:
    """update_detector's new state for a detector out of contact and not
    rising, when the filtered residual stays at or below both levels (no
    event: only the filter moves); None when it does not stay there.
    Without a residual (no inertia yet), the initial state."""
    if residual is None:
        return DetectorState()
    fx, fy, filtered_torque, magnitude = filtered_residual(
        state, *residual, dt, config
    )
    if not (magnitude <= config.release_N and magnitude <= config.onset_N):
        return None
    return DetectorState(
        np.array((fx, fy)),
        filtered_torque,
        False,
        None,
        None,
        state.below_since_s,
    )
