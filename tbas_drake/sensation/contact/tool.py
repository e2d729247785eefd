"""The tool's contact at one update, after the detector has run: the rise
that starts a contact, the line's averaged wrench and the impulses, and
the estimate (the line in W, and the chosen point at each solve)."""

import numpy as np

from tbas_drake.core.messages import ContactEstimate
from tbas_drake.core.planar import rotation
from tbas_drake.sensation.contact.choice import choose_point
from tbas_drake.sensation.contact.config import ContactLineSolverConfig
from tbas_drake.sensation.contact.detection import (
    TIME_TOLERANCE_S,
    DetectorEvent,
)
from tbas_drake.sensation.contact.line import line_of_action
from tbas_drake.sensation.contact.pruning import twist_in_G
from tbas_drake.sensation.contact.state import (
    SolverState,
    count_release,
    quiet_estimate,
)

# A polygon needs this many vertices to be a tool outline.
_MIN_POLYGON_VERTICES = 3


def usable_polygon(polygon_G) -> np.ndarray | None:
    """The body schema's tool polygon, or None when it has none (made
    counter-clockwise where it is used)."""
    if polygon_G is not None and len(polygon_G) < _MIN_POLYGON_VERTICES:
        return None
    return polygon_G


def track_rise(
    s: SolverState,
    old: SolverState,
    event: DetectorEvent,
    time_s: float,
    hand_state: np.ndarray,
) -> bool:
    """Whether the force has started to rise now: then the contact (if
    confirmed) starts here, and `s` remembers how the hand was moving into
    it; a rise that fell back without a contact is forgotten."""
    rising = event == DetectorEvent.RISING or (
        event == DetectorEvent.ONSET and old.rising_s is None
    )
    if rising:
        s.rising_s = time_s
        s.approach_twist_G = twist_in_G(hand_state)
        s.line_samples = 0
        s.impulse_W = np.zeros(2)
        s.torque_impulse = 0.0
        s.previous_G = None
        s.candidates_G = np.zeros((0, 2))
        s.face_index = -1
    elif not s.detector.in_contact and s.detector.above_since_s is None:
        s.rising_s = None
    return rising


def average_line(
    s: SolverState,
    old: SolverState,
    rising: bool,
    force_G: np.ndarray,
    torque: float,
    R_WG: np.ndarray,
    cfg: ContactLineSolverConfig,
) -> None:
    """From the rise on: the line's wrench, the plain mean since the rise
    until it has as many samples as the exponential filter's time
    constant; and the impulses ∫f dt (in W), ∫τ dt. Updates `s`."""
    if not (s.detector.in_contact or s.rising_s is not None):
        return
    dt = cfg.period_s
    s.line_samples = (0 if rising else old.line_samples) + 1
    b = max(dt / cfg.line_time_constant_s, 1.0 / s.line_samples)
    s.line_force_G = (1 - b) * old.line_force_G + b * force_G
    s.line_torque = (1 - b) * old.line_torque + b * torque
    s.impulse_W = s.impulse_W + (R_WG @ force_G) * dt
    s.torque_impulse = s.torque_impulse + torque * dt


def _in_contact_estimate(
    s: SolverState, old: SolverState, time_s: float, R_WG: np.ndarray
) -> ContactEstimate:
    """The tool in contact: the filtered force on the object (in W), its
    moment, the onset and the impulses."""
    estimate = ContactEstimate(time_s=time_s, contact_count=old.contact_count)
    estimate.in_contact = True
    estimate.force_W = R_WG @ s.detector.filtered_force
    estimate.torque_z_Nm = s.detector.filtered_torque
    estimate.onset_s = s.onset_s
    estimate.impulse_W = s.impulse_W.copy()
    estimate.torque_impulse_Nms = s.torque_impulse
    return estimate


def _locate(
    s: SolverState,
    old: SolverState,
    estimate: ContactEstimate,
    *,
    onset: bool,
    time_s: float,
    hand_state: np.ndarray,
    R_WG: np.ndarray,
    polygon,
    hand_G: np.ndarray,
    expected_G,
    cfg: ContactLineSolverConfig,
) -> None:
    """The reference line in W and, with a polygon, the candidates and the
    chosen point: chosen anew at the onset and every solve_period_s, in
    between carried with the tool. Updates `s` and `estimate`."""
    line = line_of_action(s.line_force_G, s.line_torque)
    if line is None:
        return
    pose_W = hand_state[:3]
    point_G, direction_G = line
    estimate.line_point_W = pose_W[:2] + R_WG @ point_G
    estimate.line_direction_W = R_WG @ direction_G
    if polygon is None:
        return
    due = onset or (
        time_s - old.last_solve_s >= cfg.solve_period_s - TIME_TOLERANCE_S
    )
    if due:
        s.last_solve_s = time_s
        choose_point(s, polygon, point_G, direction_G, hand_state, pose_W,
                     hand_G, cfg, expected_G)
    # Between solves the points ride with the tool.
    estimate.candidates_W = (
        pose_W[:2] + s.candidates_G @ R_WG.T
    ).reshape(-1, 2)
    if s.previous_G is not None:
        estimate.chosen_W = pose_W[:2] + R_WG @ s.previous_G
        estimate.face_index = s.face_index


def tool_estimate(
    s: SolverState,
    old: SolverState,
    event: DetectorEvent,
    force_G: np.ndarray,
    torque: float,
    time_s: float,
    hand_state: np.ndarray,
    polygon,
    hand_G: np.ndarray,
    expected_G,
    cfg: ContactLineSolverConfig,
) -> ContactEstimate:
    """The tool's side of one update, given the detector's `event` on the
    residual (force_G, torque): updates `s` and returns the estimate."""
    R_WG = rotation(hand_state[2])
    rising = track_rise(s, old, event, time_s, hand_state)
    average_line(s, old, rising, force_G, torque, R_WG, cfg)
    if event == DetectorEvent.ONSET:
        s.onset_s = s.rising_s
    if s.detector.in_contact:
        estimate = _in_contact_estimate(s, old, time_s, R_WG)
        _locate(s, old, estimate, onset=event == DetectorEvent.ONSET,
                time_s=time_s, hand_state=hand_state, R_WG=R_WG,
                polygon=polygon, hand_G=hand_G, expected_G=expected_G,
                cfg=cfg)
        return estimate
    if event == DetectorEvent.RELEASE:
        s.previous_G = None
        s.rising_s = None
        return count_release(
            s, old, time_s, force_W=np.zeros(2), torque_z_Nm=0.0
        )
    return quiet_estimate(old, time_s)

