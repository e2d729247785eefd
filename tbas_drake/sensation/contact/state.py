"""The solver's per-simulation state (a value: each update builds a new
one), the pose history it keeps for the free-space test, and the
bookkeeping shared by the tool's and the skin's contacts."""

from dataclasses import dataclass, field
import math

import numpy as np

from tbas_drake.core.messages import ContactEstimate
from tbas_drake.sensation.contact.config import ContactLineSolverConfig
from tbas_drake.sensation.contact.detection import (
    TIME_TOLERANCE_S,
    DetectorState,
)
from tbas_drake.sensation.contact.values import copy_with

# History kept beyond history_duration_s: the free-space window ends a
# little before the rise, and the solve comes after it.
_HISTORY_MARGIN_S = 0.1


@dataclass
class SolverState:
    """Per-simulation state (kept small: it is copied every update)."""

    detector: DetectorState = field(default_factory=DetectorState)
    line_force_G: np.ndarray = field(default_factory=lambda: np.zeros(2))
    line_torque: float = 0.0
    approach_twist_G: np.ndarray | None = None
    rising_s: float | None = None
    last_release_s: float = -math.inf
    previous_G: np.ndarray | None = None
    impulse_W: np.ndarray = field(default_factory=lambda: np.zeros(2))
    torque_impulse: float = 0.0
    onset_s: float | None = None
    contact_count: int = 0
    arm_in_contact: bool = False
    history: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    last_solve_s: float = -math.inf
    candidates_G: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    face_index: int = -1
    previous_velocity: tuple[float, float, float] | None = None  # V_WG
    estimate: ContactEstimate = field(default_factory=ContactEstimate)
    line_samples: int = 0
    num_candidates: int = 0  # before pruning, at the last update
    num_survivors: int = 0  # after pruning, at the last update

    def __deepcopy__(self, memo):
        # Drake copies abstract state twice per update (100 Hz). A state is
        # a value: step() builds a new one (copy_with, then new fields and
        # new arrays) and never changes a state, or an array in it, once
        # made; so the state itself serves as its copy.
        return self

    def in_free_motion(self) -> bool:
        """Nothing touching, nor starting to: no contact on the tool or the
        arm, and the tool's residual never above the release level."""
        detector = self.detector
        return (
            not detector.in_contact
            and detector.above_since_s is None
            and detector.onset_candidate_s is None
            and self.rising_s is None
            and not self.arm_in_contact
        )


def append_history(
    history: np.ndarray,
    time_s: float,
    pose_W: np.ndarray,
    cfg: ContactLineSolverConfig,
) -> np.ndarray:
    """Append (t, x, y, φ) every history_period_s, keeping the last
    history_duration_s + _HISTORY_MARGIN_S."""
    if len(history) and (
        time_s - history[-1, 0] < cfg.history_period_s - TIME_TOLERANCE_S
    ):
        return history
    keep = int(
        math.ceil(
            (cfg.history_duration_s + _HISTORY_MARGIN_S) / cfg.history_period_s
        )
    )
    row = np.array([[time_s, *pose_W]])
    return np.vstack([history[-(keep - 1) :], row]) if len(history) else row


def quiet_estimate(old: SolverState, time_s: float) -> ContactEstimate:
    """The output with nothing touching now: the last completed contact on
    the tool stays visible (not in contact); else an empty estimate."""
    if old.estimate.onset_s is not None and not old.arm_in_contact:
        return copy_with(old.estimate, time_s=time_s, in_contact=False)
    return ContactEstimate(time_s=time_s, contact_count=old.contact_count)


def count_release(
    s: SolverState, old: SolverState, time_s: float, **estimate_changes
) -> ContactEstimate:
    """A contact (on the tool or the arm) ended at `time_s`: counts it in
    `s` and returns the last estimate, no longer in contact, with
    `estimate_changes`."""
    s.contact_count = old.contact_count + 1
    s.last_release_s = time_s
    return copy_with(
        old.estimate,
        time_s=time_s,
        in_contact=False,
        contact_count=s.contact_count,
        **estimate_changes,
    )
