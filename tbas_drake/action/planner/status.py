"""The planner's abstract state (PlannerStatus, also its `phase` output),
its phases and motions, and the few ways a rule changes it: say, enter a
phase, finish."""

import copy
import dataclasses
from dataclasses import dataclass, field
from enum import StrEnum
import functools

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from tbas_drake.action.motion_planning.timing import StateEvaluator, hold
from tbas_drake.action.retrieval_geometry import FaceCandidate
from tbas_drake.core.hand_epoch import HandEpoch

# The hold that ends the task (the arm rests where it is).
_FINAL_HOLD_S = 0.3
# Events are timed to the millisecond.
_EVENT_TIME_DECIMALS = 3


class Phase(StrEnum):
    """swing → assimilate → search ⇄ retrieve → done, or, for `tbas
    learn`, swing → assimilate → learn → done; with objects on the table
    and nothing in the hand, pickup first (pickup.py)."""

    PICKUP = "pickup"
    SWING = "swing"
    ASSIMILATE = "assimilate"
    SEARCH = "search"
    RETRIEVE = "retrieve"
    LEARN = "learn"
    DONE = "done"


class MotionKind(StrEnum):
    """What a motion is for; its value is the name the record and the
    events use."""

    HOLD = "hold"  # rest where the arm is
    TRANSIT = "transit"  # to a sweep's start
    SWEEP = "sweep"  # the innate sweep over a band, stops at a contact
    RETREAT = "retreat"  # back off a contact that stopped a motion
    BACK_OFF = "back-off"  # off a target the tool still rests against
    APPROACH = "approach"  # round the likely target to beside it
    SWING_IN = "swing-in"  # joint 1 swings the face in behind the target
    PULL = "pull"  # a straight Cartesian pull (or drag) toward the base
    RELEASE = "release"  # let go of the target
    CHECK = "check"  # hold while the camera looks
    LOOK = "look"  # move the arm off to look for the target
    POKE = "poke"  # `tbas learn`'s strike
    STRIKE = "strike"  # a retrieval's strike toward the base
    SETTLE = "settle"  # after a poke, until the target rests
    SWING = "swing"  # the scripted swing, after a new grasp or a release


class ActionKind(StrEnum):
    """An action (what counts against the budget), as the action log
    names it."""

    SWEEP = "sweep"
    RETRIEVE = "retrieve"
    DRAG = "drag"
    STRIKE = "strike"
    LOOK = "look"


@dataclass
class ActionRecord:
    """One action as the planner chose it: its kind, when it started and
    ended (None while it runs), the face of the tool it used (two points of
    the tool polygon in G; None for a sweep or a look), the swept hand
    radius of a sweep, and what the planner expected of it when it chose
    (`expected`: the action-choice rule's figures, for the record)."""

    kind: ActionKind
    t_start_s: float
    t_end_s: float | None = None
    face_G: tuple | None = None
    hand_radius_m: float | None = None
    expected: dict | None = None


@dataclass
class Motion:
    """One motion of the arm: what it is for, its q(t), and whether a new
    contact stops it. A kind given as its string is made the MotionKind."""

    kind: MotionKind
    trajectory: PiecewisePolynomial
    stop_on_contact: bool = False

    def __post_init__(self):
        self.kind = MotionKind(self.kind)

    @property
    def end_s(self) -> float:
        return self.trajectory.end_time()

    @functools.cached_property
    def desired_state(self) -> StateEvaluator:
        """The trajectory's [q_d, v_d, v̇_d] as a function of time (made on
        first use: queued motions run as shifted copies)."""
        return StateEvaluator(self.trajectory)


@dataclass
class PlannerStatus:
    """The planner's abstract state, also its `phase` output."""

    phase: Phase = Phase.SWING
    outcome: str | None = None
    reason: str = ""
    actions: int = 0
    motion: Motion | None = None
    queue: list = field(default_factory=list)  # Motions, relative times
    contacts_seen: int = 0
    lanes_done: int = 0
    lane_sweeps: dict = field(default_factory=dict)  # hand radius -> count
    retrieve_attempts: int = 0
    target_estimate_W: np.ndarray | None = None
    pull_direction_W: np.ndarray | None = None
    touched_W: np.ndarray | None = None  # felt on the way in behind it
    released_W: np.ndarray | None = None  # where the last pull let go
    face: FaceCandidate | None = None  # the face the last pull holds with
    # Where on the tool (target_G) swing-ins and ways in were stopped by a
    # touch since the last pull.
    swing_in_misses: list = field(default_factory=list)
    events: list = field(default_factory=list)  # (t, text)
    # `tbas learn`: (impulse_W, torque impulse, displacement_W) per poke,
    # and what the robot saw of the target (centre, colour, area).
    pokes: list = field(default_factory=list)
    poke_start_W: np.ndarray | None = None
    target_view: tuple | None = None
    # The radius and colour the camera measured at the first sight (before
    # any poke, the target at rest apart from the tool).
    seen_radius_m: float | None = None
    seen_color: tuple | None = None
    # One ActionRecord per action, in order.
    action_log: list = field(default_factory=list)
    # The strike under way (its StrikePlan, and the contacts completed
    # before it) until its impulse is felt, and the target's mass each
    # felt strike implies.
    strike: object | None = None
    strike_masses_kg: list = field(default_factory=list)
    # The hand's command (closed on what lies between its fingers) and the
    # pickup's choice and stage (pickup.py).
    grip_closed: bool = False
    pickup: dict = field(default_factory=dict)
    hand_epoch: HandEpoch = field(default_factory=HandEpoch)
    # The swinging added to this hand's swing to make its inertia surer
    # (swing_extension.py).
    extra_swing_s: float = 0.0

    def __post_init__(self):
        self.phase = Phase(self.phase)

    def __deepcopy__(self, memo):
        # Drake copies abstract state at every update. Motions, faces and
        # the items in the lists are never changed once made (a motion that
        # runs is a shifted copy), so a copy of the lists is a full copy.
        clone = copy.copy(self)
        for name in ("queue", "events", "action_log", "pokes",
                     "swing_in_misses", "strike_masses_kg"):
            setattr(clone, name, list(getattr(self, name)))
        clone.lane_sweeps = dict(self.lane_sweeps)
        clone.pickup = dict(self.pickup)
        return clone


def shifted(trajectory: PiecewisePolynomial, t0: float):
    """A copy of `trajectory` that starts at t0."""
    moved = copy.deepcopy(trajectory)
    moved.shiftRight(t0 - moved.start_time())
    return moved


def say(status: PlannerStatus, t: float, text: str):
    status.events.append((round(t, _EVENT_TIME_DECIMALS), text))


def enter(status: PlannerStatus, t: float, phase: Phase):
    status.phase = phase
    say(status, t, f"phase {phase.value}")


def log_action(status: PlannerStatus, t: float, record: ActionRecord):
    """Starts `record` in the action log; the action before it ends now
    (between actions the arm only holds and the camera looks)."""
    close_action_log(status, t)
    status.action_log.append(record)


def close_action_log(status: PlannerStatus, t: float):
    """The last action in the log ends at t, if it has not ended."""
    if status.action_log and status.action_log[-1].t_end_s is None:
        # Records are never changed once in a list Drake copies: replace.
        status.action_log[-1] = dataclasses.replace(
            status.action_log[-1], t_end_s=round(t, _EVENT_TIME_DECIMALS))


def finish(status: PlannerStatus, t: float, outcome: str | None,
           reason: str, q):
    """Ends the task with `outcome` (None: identification or learning
    done), the arm holding where it is."""
    close_action_log(status, t)
    status.outcome, status.reason = outcome, reason
    status.motion = Motion(MotionKind.HOLD, hold(q, t, _FINAL_HOLD_S))
    status.queue = []
    enter(status, t, Phase.DONE)
    say(status, t, f"outcome {outcome}: {reason}")
