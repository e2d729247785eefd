"""Contacts on the bare arm, felt by the tactile skin: the solver's second
sensor path, taken when the tool feels nothing."""

import numpy as np

from tbas_drake.core.messages import ContactEstimate, TactileContacts
from tbas_drake.sensation.contact.config import ContactLineSolverConfig
from tbas_drake.sensation.contact.state import SolverState, count_release

# A skin normal shorter than this is missing, not a direction: the push is
# then unknown (zero).
_MIN_NORMAL = 1e-9


def feels_anything(tactile: TactileContacts, threshold_N: float) -> bool:
    """Whether any skin contact is above `threshold_N`."""
    return any(f > threshold_N for f in tactile.normal_forces_N)


def skin_push_W(
    tactile: TactileContacts, forces: np.ndarray, strongest: int
) -> np.ndarray:
    """The force the skin applies to what touches it at contact
    `strongest`: the felt force along the skin's outward normal (zero when
    the normal is not known)."""
    force_W = np.zeros(2)
    if len(tactile.normals_W) > strongest:
        normal = np.asarray(tactile.normals_W[strongest], dtype=float)[:2]
        if np.linalg.norm(normal) > _MIN_NORMAL:
            force_W = forces[strongest] * normal / np.linalg.norm(normal)
    return force_W


def skin_estimate(
    s: SolverState,
    old: SolverState,
    tactile: TactileContacts,
    time_s: float,
    estimate: ContactEstimate,
    cfg: ContactLineSolverConfig,
) -> ContactEstimate:
    """The estimate after the skin is read: a contact on the arm (at the
    strongest felt point, its impulse integrated from its onset), its
    release, or `estimate` (the tool's) unchanged. Updates `s`; the tool's
    contact takes precedence."""
    s.arm_in_contact = False
    if s.detector.in_contact:
        return estimate
    forces = np.asarray(tactile.normal_forces_N, dtype=float)
    felt = np.flatnonzero(forces > cfg.tactile_threshold_N)
    if not len(felt):
        if old.arm_in_contact:
            return count_release(s, old, time_s)
        return estimate
    s.arm_in_contact = True
    points = np.array([np.asarray(tactile.points_W[k])[:2] for k in felt])
    strongest = felt[int(np.argmax(forces[felt]))]
    if not old.arm_in_contact:
        s.onset_s = time_s
        s.impulse_W = np.zeros(2)
        s.torque_impulse = 0.0
    force_W = skin_push_W(tactile, forces, strongest)
    s.impulse_W = s.impulse_W + force_W * cfg.period_s
    return ContactEstimate(
        time_s=time_s,
        in_contact=True,
        on_arm=True,
        candidates_W=points,
        chosen_W=np.asarray(tactile.points_W[strongest])[:2],
        force_W=force_W,
        onset_s=s.onset_s,
        contact_count=s.contact_count,
        impulse_W=s.impulse_W.copy(),
        torque_impulse_Nms=s.torque_impulse,
    )
