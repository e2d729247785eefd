"""RetrievalPlanner: the phase machine of the blind-retrieval task.

swing → assimilate → search → retrieve → done (Sec. III-A, III-D, IV).

- swing: the scripted persistently exciting swing (tbas_drake.action.swing).
- assimilate: hold still until the body schema holds the tool's polygon and
  inertia (or, after a timeout, go on with the bare arm).
- search: the innate strategy sweeps the tool over the band of radii where
  the likelihood holds the most mass, joint 1 turning with the elbow and
  wrist fixed; a sweep stops at a contact.
- retrieve: once the likelihood is concentrated (after a contact), every
  face of the tool polygon is checked for how well it holds the target and
  whether the arm can put it behind the likely target; RRT-Connect takes the
  tool round the likely target to a pre-pose beside it, joint 1 swings the
  face in behind, and a straight Cartesian pull brings it toward the base.
  A target too far out for any face to get behind it with the margin a
  retrieval keeps is first dragged: a face that fits behind it pushes it
  in (up to 80° off the line to the base) as far as the arm reaches, and
  the next pull starts from where the tool let go of it (felt at the end of
  the pull), where the camera sees it, or where the likelihood puts it.
  After a pull the tool lets go by a move that never presses the target
  (out through a pocket's opening); a target let go near the arm but not
  seen is looked for again with the arm moved off.
- done: `retrieved` when the camera sees the target out from under the
  blinder within the bare hand's reach; `not_found` when the probability
  mass within the tool's pull reach (retrieval_strategy.inward_reach_m:
  beyond it a face can touch the target but none can pull it in) falls
  below a threshold or the time bound or action budget is spent.

Inputs are the robot's own: likelihood, body schema, contact estimate,
camera observations and encoders; it plans with the bare-arm model plus the
assimilated polygon (tbas_drake.action.motion_planning).
"""

import copy
import dataclasses
from dataclasses import dataclass, field
import functools
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from pydrake.trajectories import PiecewisePolynomial
from shapely import affinity
from shapely.geometry import Point, Polygon

from tbas_drake.action import motion_planning as mp
from tbas_drake.action import retrieval_geometry as strategy
from tbas_drake.action.swing import Swing
from tbas_drake.core.arm_model import BARE_REACH_M, NUM_JOINTS, ArmModel
from tbas_drake.core.messages import (
    DESIRED_STATE_SIZE,
    BodySchema,
    ContactEstimate,
    Likelihood,
    Observations,
)
from tbas_drake.core.ties import first_max, rank_key

PHASES = ("swing", "assimilate", "search", "retrieve", "learn", "done")

_POKE_GAP_M = 0.05  # a poke starts with the face at least this far away
# A poke is a strike: the face reaches its cruise speed, starts braking
# (quintic ramp, peak deceleration _POKE_ACCELERATION_M_S2) just before it
# meets the target, and meets it at this fraction of the braking ramp (1:
# braking starts, 0: stopped). At 0.5 the face moves at half the cruise
# speed and decelerates at the peak (12 m/s² ≫ μg ≈ 2.9 m/s²) and stops
# 0.146·v²/a past the contact, so the target leaves the face at once and
# slides on the impulse alone, without being caught again (a shove: the
# impulse then mostly balances friction and says little about the slide).
# Faster hits (above ≈ 0.35 m/s at contact) rock the target, the contact
# lasts ~10 ms and the stopping face catches it again.
_POKE_BRAKE_FRACTION = 0.5
_POKE_ACCELERATION_M_S2 = 12.0
_POKE_CRUISE_M = 0.015  # at cruise speed this long before braking

# The hand itself (link 3's outline in G), used as the "tool" when the
# robot holds nothing.
_BARE_HAND_G = np.array([[-0.10, -0.015], [0.0, -0.015], [0.0, 0.015],
                         [-0.10, 0.015]])


@dataclass
class PlannerConfig:
    swing: Swing = field(default_factory=Swing)
    blinder_x: tuple[float, float] = (-0.35, 0.35)
    blinder_y: tuple[float, float] = (0.55, 0.95)
    # The target as the robot knows it: from the associative memory (as
    # `tbas learn` saw it). None: unknown; `tbas learn` measures the
    # radius from the camera's view (a task needs it, see
    # RetrievalPlanner), and with no colour the target is told by its size.
    target_radius_m: float | None = None
    target_color: tuple[float, float, float] | None = None
    bare_reach_m: float = BARE_REACH_M
    retrieved_radius_m: float = 0.45  # pull the target to this radius
    not_found_mass: float = 0.05
    concentrated_mass: float = 0.3  # within 5 cm of the peak
    max_actions: int = 16
    max_sweeps_per_lane: int = 2
    time_limit_s: float = 120.0
    assimilate_timeout_s: float = 3.0
    sweep_speed_rad_s: float = 0.25  # slow: a touch, not a blow
    swing_in_speed_scale: float = 0.3  # the last move in behind the target
    pull_speed_m_s: float = 0.08
    rate_hz: float = 20.0
    use_localization: bool = True  # False: the innate sweep alone
    identify_only: bool = False  # stop after assimilation
    learn_pokes: int = 0  # > 0: `tbas learn`, poke the visible target
    # Cruise speeds of the strikes; the face meets the target at about half
    # of them (joint velocity limits may lower them further).
    poke_speeds_m_s: tuple[float, ...] = (0.3, 0.38, 0.46, 0.54, 0.62)
    settle_s: float = 1.5
    baseline_spacing_m: float = 0.07  # between the baseline's pulls
    face_gap_m: float = 0.012  # face to target when placed behind it
    face_fit_margin_m: float = 0.012  # error a placement must tolerate
    # A drag (a target no holding face gets behind) may use a face that
    # holds it this little, and must bring it this much closer.
    drag_min_enclosure: float = 0.15
    min_drag_gain_m: float = 0.04
    reach_margin_m: float = 0.02  # beyond the pull reach, for the estimate
    seed: int = 0


# Swing-ins stopped by the target, with a face at one place on the tool
# (within _MISS_RADIUS_M), before faces elsewhere are tried first.
_MAX_SWING_IN_MISSES = 2
_MISS_RADIUS_M = 0.02


def _misses_near(misses: list, target_G) -> int:
    return sum(1 for p in misses if np.hypot(p[0] - target_G[0],
                                             p[1] - target_G[1])
               < _MISS_RADIUS_M)


@dataclass
class Motion:
    kind: str  # hold, sweep, back-off, approach, swing-in, pull, check, ...
    trajectory: PiecewisePolynomial
    stop_on_contact: bool = False

    @property
    def end_s(self) -> float:
        return self.trajectory.end_time()

    @functools.cached_property
    def desired_state(self) -> mp.StateEvaluator:
        """The trajectory's [q_d, v_d, v̇_d] as a function of time (made on
        first use: queued motions run as shifted copies)."""
        return mp.StateEvaluator(self.trajectory)


@dataclass
class PlannerStatus:
    """The planner's abstract state, also its `phase` output."""

    phase: str = "swing"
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
    face: dict | None = None
    # Where on the tool (target_G) swing-ins were stopped by a touch.
    swing_in_misses: list = field(default_factory=list)
    events: list = field(default_factory=list)  # (t, text)
    # `tbas learn`: (impulse_W, torque impulse, displacement_W) per poke,
    # and what the robot saw of the target (centre, colour, area).
    pokes: list = field(default_factory=list)
    poke_start_W: np.ndarray | None = None
    target_view: tuple | None = None
    # The radius the camera measured at the first sight (before any poke).
    seen_radius_m: float | None = None

    def __deepcopy__(self, memo):
        # Drake copies abstract state at every update. Motions and the
        # items in the lists are never changed once made (a motion that runs
        # is a shifted copy), so a copy of the lists is a full copy.
        clone = copy.copy(self)
        for name in ("queue", "events", "action_log", "pokes",
                     "swing_in_misses"):
            setattr(clone, name, list(getattr(self, name)))
        clone.lane_sweeps = dict(self.lane_sweeps)
        return clone
    action_log: list = field(default_factory=list)  # (t0, t1, kind, face)


def _hold(q, t: float, duration: float = 0.3) -> PiecewisePolynomial:
    q = np.asarray(q, float)[:, None]
    return PiecewisePolynomial.FirstOrderHold([t, t + duration],
                                              np.hstack([q, q]))


_QUINTIC_PEAK = 15.0 / 8.0  # peak/mean speed ratio of a quintic ramp


def _strike_lengths(speed: float) -> tuple[float, float]:
    """(gap, overshoot) of a strike at cruise `speed` (see _POKE_*): the
    distance the face runs before it meets the target (run-up ramp, cruise,
    the braking up to the contact; at least _POKE_GAP_M) and the distance
    it runs on after the contact until it stops."""
    ramp_s = _QUINTIC_PEAK * speed / _POKE_ACCELERATION_M_S2
    x = _POKE_BRAKE_FRACTION
    # s over the last x of a braking ramp: speed·ramp·∫₀ˣ h, h the smoothstep.
    after = speed * ramp_s * (2.5 * x**4 - 3 * x**5 + x**6)
    before = speed * ramp_s * 0.5 - after
    gap = speed * ramp_s * 0.5 + _POKE_CRUISE_M + before
    return max(gap, _POKE_GAP_M), after


def _travel_to_touch(polygon_G, hand_pose, target_W, radius_m, direction,
                     max_m: float) -> float | None:
    """How far the tool (polygon in G, the hand at `hand_pose`) moves along
    `direction` before it first touches the target's disk (to 0.5 mm), or
    None if not within `max_m`. Any part of the outline may come first, not
    only the face that was aimed."""
    c, s = math.cos(hand_pose[2]), math.sin(hand_pose[2])
    outline = np.asarray(polygon_G, float) @ np.array([[c, s], [-s, c]])
    tool = Polygon(outline + np.asarray(hand_pose[:2], float))
    disk = Point(target_W).buffer(radius_m, quad_segs=16)
    d = np.asarray(direction, float)

    def touches(travel):
        return tool.intersects(_translated(disk, -travel * d))

    if touches(0.0):
        return 0.0
    step = 0.002
    travel = step
    while travel <= max_m and not touches(travel):
        travel += step
    if travel > max_m:
        return None
    low, high = travel - step, travel
    while high - low > 5e-4:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if touches(middle) else (middle, high)
    return high


def _translated(shape, offset):
    return affinity.translate(shape, float(offset[0]), float(offset[1]))


def _shifted(trajectory: PiecewisePolynomial, t0: float):
    moved = copy.deepcopy(trajectory)
    moved.shiftRight(t0 - moved.start_time())
    return moved


class RetrievalPlanner(LeafSystem):
    """The blind-retrieval phase machine; see the module docstring.

    .. pydrake_system::

        name: RetrievalPlanner
        input_ports:
        - arm_state
        - likelihood
        - body_schema
        - contact
        - observations
        output_ports:
        - desired_state
        - phase
        - expected_contact_G
    """

    def __init__(self, config: PlannerConfig | None = None,
                 arm_model: ArmModel | None = None):
        super().__init__()
        self._config = config or PlannerConfig()
        if self._config.target_radius_m is None and not (
                self._config.identify_only or self._config.learn_pokes > 0):
            raise ValueError("RetrievalPlanner: the task needs the target's "
                             "radius (the memory's target_radius_m)")
        self._arm = arm_model or ArmModel()
        self._swing_desired_state = mp.StateEvaluator(
            self._config.swing.trajectory())
        self._arm_state = self.DeclareVectorInputPort(
            "arm_state", 2 * NUM_JOINTS)
        self._likelihood = self.DeclareAbstractInputPort(
            "likelihood", AbstractValue.Make(Likelihood()))
        self._schema = self.DeclareAbstractInputPort(
            "body_schema", AbstractValue.Make(BodySchema()))
        self._contact = self.DeclareAbstractInputPort(
            "contact", AbstractValue.Make(ContactEstimate()))
        self._observations = self.DeclareAbstractInputPort(
            "observations", AbstractValue.Make(Observations()))
        self._status = self.DeclareAbstractState(
            AbstractValue.Make(PlannerStatus()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=1.0 / self._config.rate_hz, offset_sec=0.0,
            update=self._update)
        self.DeclareVectorOutputPort(
            "desired_state", DESIRED_STATE_SIZE, self._calc_desired,
            prerequisites_of_calc={self.all_state_ticket(),
                                   self.time_ticket()})
        self.DeclareAbstractOutputPort(
            "phase", lambda: AbstractValue.Make(PlannerStatus()),
            self._calc_phase,
            prerequisites_of_calc={self.all_state_ticket()})
        # Where on the tool the plan expects the target (the face a pull
        # holds it with), for the contact solver; NaN when nowhere.
        self.DeclareVectorOutputPort(
            "expected_contact_G", 2, self._calc_expected_contact,
            prerequisites_of_calc={self.all_state_ticket()})

    @property
    def config(self) -> PlannerConfig:
        return self._config

    # Outputs.

    def status(self, context) -> PlannerStatus:
        return context.get_abstract_state(self._status).get_value()

    def _calc_desired(self, context, output: BasicVector):
        status = self.status(context)
        t = context.get_time()
        evaluate = (self._swing_desired_state if status.motion is None
                    else status.motion.desired_state)
        output.SetFromVector(evaluate(t))

    def _calc_phase(self, context, output):
        output.set_value(self.status(context))

    def _calc_expected_contact(self, context, output: BasicVector):
        status = self.status(context)
        if (status.motion is not None and status.motion.kind == "pull"
                and status.face is not None):
            output.SetFromVector(status.face["point_G"])
        else:
            output.SetFromVector([math.nan, math.nan])

    # The phase machine.

    def _update(self, context, state):
        status = copy.deepcopy(self.status(context))  # cheap: see __deepcopy__
        t = context.get_time()
        x = self._arm_state.Eval(context)
        q = np.array(x[:NUM_JOINTS])
        result = None
        if status.phase == "swing":
            if not status.events:
                self._say(status, t, "phase swing: "
                          f"{self._config.swing.duration_s:.1f} s of "
                          "persistently exciting motion")
            if t >= self._config.swing.end_s:
                self._enter(status, t, "assimilate")
                status.motion = Motion("hold", _hold(
                    self._config.swing.home_q, t, 0.1))
        elif status.phase == "assimilate":
            schema = self._schema.Eval(context)
            ready = schema.assimilated and (
                schema.tool_polygon_G is None
                or (schema.inertia is not None and schema.inertia.valid))
            if ready or t > self._config.swing.end_s + (
                    self._config.assimilate_timeout_s):
                self._say(status, t, "tool polygon and inertia in the body "
                          "schema" if schema.tool_polygon_G is not None
                          else "no tool assimilated: bare arm")
                if self._config.identify_only:
                    self._finish(status, t, None, "identified", q)
                elif self._config.learn_pokes > 0:
                    self._enter(status, t, "learn")
                else:
                    status.motion = None  # hold where the swing ended
                    self._enter(status, t, "search")
        elif status.phase in ("search", "retrieve"):
            self._step_task(context, status, t, q)
        elif status.phase == "learn":
            self._step_learning(context, status, t, q)
        if status.phase == "done":
            result = EventStatus.ReachedTermination(
                self, f"done: {status.outcome}")
        state.get_mutable_abstract_state(self._status).set_value(status)
        return result

    def _enter(self, status: PlannerStatus, t: float, phase: str):
        status.phase = phase
        self._say(status, t, f"phase {phase}")

    def _say(self, status: PlannerStatus, t: float, text: str):
        status.events.append((round(t, 3), text))

    def _finish(self, status, t, outcome, reason, q):
        status.outcome, status.reason = outcome, reason
        status.motion = Motion("hold", _hold(q, t))
        status.queue = []
        self._enter(status, t, "done")
        self._say(status, t, f"outcome {outcome}: {reason}")

    def _tool_polygon(self, schema: BodySchema) -> np.ndarray:
        if schema.tool_polygon_G is None or len(schema.tool_polygon_G) < 3:
            return _BARE_HAND_G
        return np.asarray(schema.tool_polygon_G)

    def _step_task(self, context, status: PlannerStatus, t: float, q):
        config = self._config
        contact = (self._contact.Eval(context)
                   if self._contact.HasValue(context) else ContactEstimate())
        motion = status.motion
        new_contact = contact.contact_count > status.contacts_seen or (
            contact.in_contact)
        if t >= config.time_limit_s - 1.0:
            self._finish(status, t, "not_found", "time bound", q)
            return
        if (motion is not None and motion.stop_on_contact and new_contact
                and t < motion.end_s):
            self._say(status, t, f"contact during {motion.kind}: stop and "
                      "back off")
            if motion.kind == "swing-in" and status.face is not None:
                status.swing_in_misses.append(
                    tuple(status.face["target_G"]))
            # Back to where the tool was a moment ago (free space: it just
            # came from there), then hold while the likelihood settles.
            back = np.asarray(motion.trajectory.value(
                max(motion.trajectory.start_time(), t - 0.4))[:, 0])
            retreat = mp.time_parameterize([q, back], start_time_s=t)
            hand = self._arm.hand_pose(q)
            force = np.asarray(contact.force_W, float)
            if np.linalg.norm(self._arm.hand_pose(back)[:2] - hand[:2]) < (
                    0.01) and np.linalg.norm(force) > 0:
                # Stopped as soon as it started (the tool rests against the
                # target): back away from the touch instead.
                away = mp.cartesian_pull(
                    q, [0.0, 0.0], hand[:2] - 0.04 * force / np.linalg.norm(
                        force), speed_m_s=config.pull_speed_m_s,
                    start_time_s=t, allow_partial=True)
                if away is not None:
                    retreat = away
                    back = away.value(away.end_time())[:, 0]
            status.motion = Motion("retreat", retreat)
            status.queue = [Motion("hold", _hold(back, 0.0, 0.4))]
            # The contact under way completes later and raises the count.
            status.contacts_seen = contact.contact_count + int(
                contact.in_contact)
            # A touch while creeping in behind the target barely moves it:
            # it is where the tool felt it, one radius along the force.
            status.touched_W = None
            push = (contact.force_W if np.linalg.norm(contact.force_W) > 0
                    else contact.impulse_W)
            if (motion.kind in ("swing-in", "approach")
                    and contact.chosen_W is not None
                    and np.linalg.norm(push) > 0):
                status.touched_W = np.asarray(contact.chosen_W) + (
                    config.target_radius_m * np.asarray(push)
                    / np.linalg.norm(push))
            return
        if motion is not None and t < motion.end_s:
            return
        status.contacts_seen = max(status.contacts_seen,
                                   contact.contact_count)
        if status.queue:
            following = status.queue.pop(0)
            status.motion = Motion(following.kind,
                                   _shifted(following.trajectory, t),
                                   following.stop_on_contact)
            if following.kind in ("sweep", "pull"):
                self._say(status, t, f"{following.kind} starts")
            if following.kind == "pull":
                status.swing_in_misses = []  # the target moves from here
            return
        if motion is not None and motion.kind == "pull":
            # Let go of the target (back off against the pull) so the
            # camera sees it apart from the tool, then look.
            release = None
            status.released_W = None
            if contact.in_contact and contact.chosen_W is not None and (
                    np.linalg.norm(contact.force_W) > 0):
                # Still pressing on it at the end of the pull: the target is
                # where the tool feels it, one radius along the force.
                status.released_W = np.asarray(contact.chosen_W) + (
                    config.target_radius_m * np.asarray(contact.force_W)
                    / np.linalg.norm(contact.force_W))
            elif (contact.chosen_W is not None and contact.onset_s is not None
                  and contact.onset_s >= motion.trajectory.start_time()
                  and np.linalg.norm(contact.impulse_W) > 0):
                # The target slipped off the face during the pull: it lies
                # about where the tool last felt it, one radius along the
                # push it was given.
                status.released_W = np.asarray(contact.chosen_W) + (
                    config.target_radius_m * np.asarray(contact.impulse_W)
                    / np.linalg.norm(contact.impulse_W))
            if status.pull_direction_W is not None:
                hand = self._arm.hand_pose(q)
                away = -np.asarray(status.pull_direction_W, float)
                move = (away, 0.05)
                if status.face is not None:
                    held = mp.tool_point_W(hand, status.face["target_G"])
                    move = strategy.release_motion(
                        self._tool_polygon(self._schema.Eval(context)), hand,
                        held, config.target_radius_m, away) or move
                release = mp.cartesian_pull(
                    q, [0.0, 0.0], hand[:2] + max(0.05, move[1]) * move[0],
                    speed_m_s=config.pull_speed_m_s, start_time_s=t,
                    allow_partial=True)
            if release is None:
                release = _hold(q, t, 0.1)
            status.motion = Motion("release", release)
            status.queue = [Motion("check", _hold(
                release.value(release.end_time())[:, 0], 0.0, 0.5))]
            return
        observations = self._observations.Eval(context)
        if (motion is not None and motion.kind == "check"
                and observations.frame_dropped):
            # The frame the check looks at was lost: look at the next one.
            status.motion = Motion("check", _hold(q, t, 0.1))
            return
        schema = self._schema.Eval(context)
        if motion is None or motion.kind not in ("retreat", "release"):
            # After any action, and before the first: a target in plain
            # view within the bare hand's reach is retrieved.
            seen = self._target_seen(observations, schema)
            if seen is not None:
                self._finish(status, t, "retrieved",
                             f"target seen at {np.round(seen, 3).tolist()}",
                             q)
                return
        if status.actions >= config.max_actions:
            self._finish(status, t, "not_found", "action budget spent", q)
            return
        likelihood = (self._likelihood.Eval(context)
                      if self._likelihood.HasValue(context) else Likelihood())
        polygon = self._tool_polygon(schema)
        if config.use_localization and (motion is None or motion.kind not in (
                "retreat", "release")):
            # A drag (or a pull that lost it) may leave the target in view
            # but beyond the bare hand: the camera says where to go next.
            seen = self._target_seen(self._observations.Eval(context),
                                     schema, max_radius_m=math.inf)
            if seen is not None:
                self._say(status, t, "target seen at "
                          f"{np.round(seen, 3).tolist()}, beyond the bare "
                          "hand's reach")
                if self._plan_retrieval(status, t, q, None, polygon, seen):
                    return
        felt_in_last_pull = (motion is not None and motion.kind == "check"
                             and status.released_W is not None)
        if (config.use_localization and likelihood.probability.size
                and status.touched_W is None and not felt_in_last_pull):
            # The target was hidden under the screen: what counts is the
            # mass there (and where it may have been pushed) within reach
            # (unless the tool has just felt it, on the way in or in the
            # last pull).
            mass = self._searchable_mass(likelihood, polygon)
            released = status.released_W
            if mass < config.not_found_mass and released is not None and (
                    not self._under_screen(released)):
                # The last pull let go of the target out from under the
                # screen, where the likelihood says nothing; the camera
                # has not seen it yet (the arm may hide it): look first.
                status.released_W = None
                if self._plan_look(status, t, q, polygon, released):
                    return
            if mass < config.not_found_mass:
                self._finish(status, t, "not_found",
                             f"mass within reach {mass:.3f} (where a face "
                             "of the tool can pull the target in: r ≤ "
                             f"{self._pull_reach(polygon):.3f} m)", q)
                return
        if not config.use_localization:
            self._plan_baseline_pull(status, t, q, polygon)
            return
        touched, status.touched_W = status.touched_W, None
        if touched is None and motion is not None and (
                motion.kind == "check"):
            touched = status.released_W
        if touched is not None:
            peak = (_weighted_peak(likelihood, 0.08)
                    if self._concentrated(likelihood) else None)
            if peak is not None and np.linalg.norm(peak - touched) < 0.1:
                # The likelihood holds the touch too, and the push the
                # touch gave the target (a slow swing-in can still shove it
                # several cm): it knows better where the target went.
                touched = peak
            self._say(status, t, "felt the target at "
                      f"{np.round(touched, 3).tolist()}")
            if (felt_in_last_pull and self._out_from_under(touched)
                    and np.linalg.norm(touched) <= config.bare_reach_m):
                # The pull let go of it in the open, where the camera should
                # see it; the arm over it hides it. Look before pulling
                # again.
                status.released_W = None
                if self._plan_look(status, t, q, polygon, touched):
                    return
            if self._plan_retrieval(status, t, q, None, polygon, touched):
                return
            if np.linalg.norm(touched) <= config.retrieved_radius_m + 0.03 and (
                    self._plan_look(status, t, q, polygon, touched)):
                return
        if self._concentrated(likelihood):
            if self._plan_retrieval(status, t, q, likelihood, polygon,
                                    _weighted_peak(likelihood, 0.08)):
                return
        self._plan_sweep(status, t, q, likelihood, polygon)

    # `tbas learn`: pokes on the visible target.

    def _visible_target(self, context, near=None):
        """The object the camera sees that is neither the arm nor the tool
        (the one nearest `near`): (centre, colour, area) or None."""
        observations = self._observations.Eval(context)
        tool_id = self._schema.Eval(context).tool_id
        found = [o for o in observations.objects
                 if not o.is_self and o.id != tool_id and o.area_m2 < 0.02]
        if not found:
            return None
        if near is not None:
            found.sort(key=lambda o: np.linalg.norm(o.center_W - near))
        o = found[0]
        return np.asarray(o.center_W, float), tuple(o.color), o.area_m2

    def _step_learning(self, context, status, t, q):
        config = self._config
        motion = status.motion
        if motion is not None and t < motion.end_s:
            return
        if status.queue:
            following = status.queue.pop(0)
            status.motion = Motion(following.kind,
                                   _shifted(following.trajectory, t))
            return
        last = None if status.target_view is None else status.target_view[0]
        seen = self._visible_target(context, last)
        if motion is not None and motion.kind == "settle" and (
                status.poke_start_W is not None):
            # Once per poke (a variation without a placement leaves the
            # last settle as the motion).
            contact = self._contact.Eval(context)
            felt = contact.contact_count - status.contacts_seen
            if felt > 1:
                # The solver keeps the last contact's impulse only: a poke
                # felt as several contacts has no single impulse to learn.
                self._say(status, t, f"poke felt as {felt} contacts; "
                          "not learned")
            elif felt == 0:
                self._say(status, t, "poke felt no contact; not learned")
            elif contact.on_arm:
                # The skin feels a touch but measures no impulse (it is
                # sampled, not integrated over the sensor's window): the
                # memory learns what the tool's pushes do.
                self._say(status, t, "poke felt on the arm; not learned")
            elif seen is not None:
                status.pokes.append((
                    np.asarray(contact.impulse_W, float).copy(),
                    float(contact.torque_impulse_Nms),
                    seen[0] - status.poke_start_W))
                self._say(status, t, f"poke {len(status.pokes)}: impulse "
                          f"{np.linalg.norm(contact.impulse_W):.3f} N·s, "
                          f"moved {np.linalg.norm(status.pokes[-1][2]):.3f}"
                          " m")
            status.poke_start_W = None
            status.contacts_seen = contact.contact_count
        if seen is None:
            self._finish(status, t, None, "the camera sees no target", q)
            return
        status.target_view = seen
        if status.seen_radius_m is None:
            # The target's size as the camera sees it, at rest and apart
            # from the tool (no poke yet); the pokes plan with it.
            status.seen_radius_m = math.sqrt(seen[2] / math.pi)
        if status.actions >= config.learn_pokes:
            self._finish(status, t, None,
                         f"learned from {len(status.pokes)} pokes", q)
            return
        if not self._plan_poke(context, status, t, q, seen[0]):
            status.actions += 1  # skip this poke's variation
            self._say(status, t, "no poke placement for this variation")

    def _learn_config(self, status) -> PlannerConfig:
        """The configuration with the target's radius as the camera measured
        it (unless one is given)."""
        if self._config.target_radius_m is not None:
            return self._config
        return dataclasses.replace(self._config,
                                   target_radius_m=status.seen_radius_m)

    def _plan_poke(self, context, status, t, q, target) -> bool:
        """Push the target from behind with one face at one speed: the
        variations cycle through directions, faces and speeds so the memory
        sees a spread of impulses."""
        config = self._learn_config(status)
        k = status.actions
        polygon = self._tool_polygon(self._schema.Eval(context))
        # Push toward the middle of the reachable area, ±0.5 rad.
        home = np.array([0.1, 0.5])
        base = math.atan2(*(home - target)[::-1]) if np.linalg.norm(
            home - target) > 0.05 else -math.pi / 2
        angle = base + 0.5 * ((k % 3) - 1)
        direction = np.array([math.cos(angle), math.sin(angle)])
        speed = config.poke_speeds_m_s[k % len(config.poke_speeds_m_s)]
        gap, _ = _strike_lengths(speed)
        faces = strategy.face_candidates(polygon, config.target_radius_m,
                                         gap_m=gap, min_enclosure=0.0)
        near = mp.CollisionModel(polygon, [(
            target[0], target[1], config.target_radius_m + 0.02)])
        if not near.is_free(q):
            # A short poke can leave the target within the margin of where
            # the arm now is: plan around the target itself.
            near = mp.CollisionModel(polygon, [(
                target[0], target[1], config.target_radius_m + 0.004)])
        start = len(faces) and (k // 3) % max(1, len(faces))
        for face in faces[start:] + faces[:start]:
            hand = strategy.hand_pose_for_face(face, target, direction)
            # The outline may meet the target before the aimed face does:
            # start far enough back that the first touch is `gap` ahead.
            travel = _travel_to_touch(polygon, hand, target,
                                      config.target_radius_m, direction,
                                      2 * gap)
            if travel is None:
                continue
            hand = hand - np.array([*((gap - travel) * direction), 0.0])
            q_start = mp.solve_ik_nearest(hand, q)
            if q_start is None or not near.is_free(q_start):
                continue
            path = mp.plan_joint_path(near, q, q_start, seed=config.seed + k)
            if path is None:
                continue
            p0 = mp.tool_point_W(hand, face.target_G)
            push, cruise = self._plan_strike(q_start, face.target_G, p0,
                                             direction, gap, speed)
            if push is None:
                continue
            end_q = push.value(push.end_time())[:, 0]
            hand_end = self._arm.hand_pose(end_q)
            back = mp.cartesian_pull(end_q, [0.0, 0.0],
                                     hand_end[:2] - 0.06 * direction,
                                     speed_m_s=0.1, allow_partial=True)
            status.poke_start_W = np.asarray(target, float)
            status.motion = Motion("approach", mp.time_parameterize(
                path, start_time_s=t))
            status.queue = [Motion("poke", push)]
            if back is not None:
                status.queue.append(Motion("release", back))
            back_q = (end_q if back is None
                      else back.value(back.end_time())[:, 0])
            status.queue.append(Motion("settle", _hold(back_q, 0.0,
                                                       config.settle_s)))
            status.actions += 1
            self._say(status, t, f"poke {k + 1}: {cruise:.2f} m/s toward "
                      f"{math.degrees(angle):.0f}° with face "
                      f"{face.edge_index}")
            return True
        return False

    @staticmethod
    def _plan_strike(q_start, point_G, p0, direction, gap, speed):
        """The strike's q(t) and its cruise speed: the face point `point_G`
        from p0 along `direction`, meeting the target `gap` ahead at the
        braking fraction _POKE_BRAKE_FRACTION. When the joint velocity
        limits lower the cruise speed, the stop is placed again for the
        lower speed. (None, speed) when the line is out of reach."""
        cruise, push = speed, None
        for _ in range(3):
            _, overshoot = _strike_lengths(cruise)
            length = gap + overshoot
            push = mp.cartesian_pull(
                q_start, point_G, p0 + length * direction, speed_m_s=cruise,
                acceleration_m_s2=_POKE_ACCELERATION_M_S2,
                sample_period_s=0.01)
            if push is None:
                return None, speed
            # duration = length / v + c·v (c v: the two ramps' extra time).
            c = _QUINTIC_PEAK / _POKE_ACCELERATION_M_S2
            duration = push.end_time() - push.start_time()
            planned = (duration - math.sqrt(max(
                duration**2 - 4 * c * length, 0.0))) / (2 * c)
            if planned >= 0.98 * cruise:
                break
            cruise = planned
        return push, cruise

    def _pull_reach(self, polygon) -> float:
        """How far from the base the tool can still pull a target in
        (strategy.inward_reach_m of the assimilated polygon), with a margin
        for the estimate's error; the outline's reach for a tool (or bare
        hand) that pulls nothing in beyond the bare hand's reach."""
        config = self._config
        touch = self._arm.parameters.reach_m + float(np.max(np.hypot(
            polygon[:, 0], polygon[:, 1])))
        pull = _inward_reach(np.asarray(polygon, float).tobytes(),
                             config.target_radius_m, config.face_gap_m,
                             config.drag_min_enclosure,
                             config.min_drag_gain_m)
        if pull <= config.bare_reach_m:
            return touch
        return min(touch, pull + config.reach_margin_m)

    def _out_from_under(self, point, margin_m: float = 0.01) -> bool:
        """Whether a target centred at `point` lies wholly clear of the
        screen (by `margin_m`), where the camera can see all of it."""
        config = self._config
        clear = config.target_radius_m + margin_m
        (x0, x1), (y0, y1) = config.blinder_x, config.blinder_y
        return bool(point[0] <= x0 - clear or point[0] >= x1 + clear
                    or point[1] <= y0 - clear or point[1] >= y1 + clear)

    def _searchable_mass(self, likelihood: Likelihood, polygon) -> float:
        """The probability mass under the screen (grown by 5 cm, where a
        push may have moved the target) and within the reach where the tool
        can still pull it in."""
        config = self._config
        cx, cy = _cell_centers(likelihood)
        reach = self._pull_reach(polygon)
        x0, x1 = config.blinder_x
        y0, y1 = config.blinder_y
        inside = ((cx > x0 - 0.05) & (cx < x1 + 0.05) & (cy > y0 - 0.05)
                  & (cy < y1 + 0.05) & (np.hypot(cx, cy) <= reach))
        return float(likelihood.probability[inside].sum())

    def _target_seen(self, observations: Observations, schema: BodySchema,
                     max_radius_m: float | None = None):
        """The centre of the target the camera sees within `max_radius_m`
        of the base (default: the bare hand's reach), or None. Whatever the
        body schema holds (the links, the tool's track) is never the
        target, whatever its colour; with no colour known, the target is
        an object of about its size."""
        config = self._config
        if max_radius_m is None:
            max_radius_m = config.bare_reach_m
        full_area = math.pi * config.target_radius_m**2
        for obj in observations.objects:
            if obj.is_self or (schema.tool_id >= 0
                               and obj.id == schema.tool_id):
                continue
            if config.target_color is None:
                if not 0.0 < obj.area_m2 <= 2.5 * full_area:
                    continue
            elif np.max(np.abs(np.asarray(obj.color)
                               - np.asarray(config.target_color))) > 0.25:
                continue
            center = np.asarray(obj.center_W)
            if np.linalg.norm(center) <= max_radius_m:
                return center
        return None

    def _under_screen(self, point_W) -> bool:
        (x0, x1), (y0, y1) = self._config.blinder_x, self._config.blinder_y
        return bool(x0 <= point_W[0] <= x1 and y0 <= point_W[1] <= y1)

    def _concentrated(self, likelihood: Likelihood) -> bool:
        if likelihood.most_likely_W is None or not likelihood.probability.size:
            return False
        return _mass_near(likelihood, likelihood.most_likely_W, 0.05) >= (
            self._config.concentrated_mass)

    # Search.

    def _plan_sweep(self, status, t, q, likelihood, polygon):
        config = self._config
        region = strategy.occluded_region(config.blinder_x, config.blinder_y)
        lanes = strategy.sweep_lanes(
            polygon, region, self._arm.parameters.link_lengths_m)
        if not lanes:
            self._finish(status, t, "not_found", "no sweep can reach the "
                         "hidden region", q)
            return
        if config.use_localization and likelihood.probability.size:
            cx, cy = _cell_centers(likelihood)
            sweeps = [status.lane_sweeps.get(round(lane.hand_radius_m, 3), 0)
                      for lane in lanes]
            masses = [strategy.lane_probability(
                lane, likelihood.probability, cx, cy) for lane in lanes]
            open_lanes = [n for n, m in zip(sweeps, masses)
                          if m > config.not_found_mass / 2]
            if not open_lanes or min(open_lanes) >= (
                    config.max_sweeps_per_lane):
                why = ("touched it, but no face of the tool can get behind "
                       "it from there: out of reach" if status.contacts_seen
                       else "no touch")
                self._finish(status, t, "not_found", "every band that may "
                             "hold the target swept "
                             f"{config.max_sweeps_per_lane} times: {why}", q)
                return
            # The band with the most mass, a band swept before discounted.
            masses = [m * 0.5**n for m, n in zip(masses, sweeps)]
            lane = lanes[first_max(masses)]  # ties: the outer (first) band
        else:
            lane = lanes[status.lanes_done % len(lanes)]
        key = round(lane.hand_radius_m, 3)
        status.lane_sweeps[key] = status.lane_sweeps.get(key, 0) + 1
        status.lanes_done += 1
        start = np.array([lane.start_q1, lane.q2, lane.q3])
        end = np.array([lane.end_q1, lane.q2, lane.q3])
        if abs(q[0] - end[0]) < abs(q[0] - start[0]):
            start, end = end, start
        obstacles = _region_obstacles(region)
        model = mp.CollisionModel(polygon, obstacles)
        path = mp.plan_joint_path(model, q, start, seed=config.seed
                                  + status.actions)
        limits = None
        if path is None and not model.is_free(q):
            # The arm is in the region (after a pull): go round where the
            # target most likely is, and where the pull let go of it, rather
            # than straight through it, and not at full speed.
            around = [p for p in (likelihood.most_likely_W,
                                  status.released_W) if p is not None]
            model = mp.CollisionModel(polygon, [
                (p[0], p[1], config.target_radius_m + 0.02) for p in around])
            path = mp.plan_joint_path(model, q, start, seed=config.seed
                                      + status.actions)
            limits = 0.5 * np.asarray(
                self._arm.parameters.velocity_limit_rad_s)
        if path is None:
            path = [q, start]  # the start is clear of the region
        transit = mp.time_parameterize(path, start_time_s=t,
                                       velocity_limits=limits)
        duration = abs(end[0] - start[0]) / config.sweep_speed_rad_s
        sweep = _smooth_segment(start, end, duration)
        status.motion = Motion("transit", transit)
        status.queue = [Motion("sweep", sweep, stop_on_contact=True)]
        status.actions += 1
        status.action_log.append((t, "sweep", lane.hand_radius_m))
        if status.phase != "search":
            self._enter(status, t, "search")
        self._say(status, t, f"action {status.actions}: sweep band "
                  f"{lane.inner_m:.2f}-{lane.outer_m:.2f} m")

    # Retrieval.

    def _plan_baseline_pull(self, status, t, q, polygon):
        """The innate strategy alone: rake pulls at evenly spaced places
        over the hidden region, farthest first, until the target shows."""
        config = self._config
        region = strategy.occluded_region(config.blinder_x, config.blinder_y,
                                          margin_m=0.0)
        places = _baseline_places(region, config.baseline_spacing_m,
                                  self._arm.parameters.reach_m
                                  + float(np.max(polygon[:, 0])) - 0.05)
        while status.lanes_done < len(places):
            place = places[status.lanes_done]
            status.lanes_done += 1
            if self._plan_retrieval(status, t, q, None, polygon, place):
                return
        self._finish(status, t, "not_found", "every baseline pull done", q)

    def _plan_look(self, status, t, q, polygon, target) -> bool:
        """The target was let go within the bare hand's reach but the
        camera does not see it apart from the arm: take the arm home, round
        the target, and look again (no action: the target is not touched)."""
        model = mp.CollisionModel(polygon, [(
            target[0], target[1], self._config.target_radius_m + 0.03)])
        # From beside the target it let go of, the arm plans round the
        # target itself, or, still against it (a pocket round it), round
        # its middle: brushing it on the way off beats not looking.
        radius = self._config.target_radius_m
        planning = model
        for smaller in (radius - 0.008, 0.25 * radius):
            if planning.is_free(q):
                break
            planning = mp.CollisionModel(polygon, [(
                target[0], target[1], smaller)])
        if not planning.is_free(q):
            return False
        looks = [np.asarray(self._config.swing.home_q, float)] + [
            np.asarray(q, float) + np.array([delta, 0.0, 0.0])
            for delta in (1.0, -1.0, 0.6, -0.6)]
        for look in looks:
            if np.allclose(q, look, atol=0.05) or not model.is_free(look):
                continue
            path = mp.plan_joint_path(planning, q, look,
                                      seed=self._config.seed)
            if path is None:
                continue
            status.motion = Motion("look", mp.time_parameterize(
                path, start_time_s=t))
            status.queue = [Motion("check", _hold(look, 0.0, 0.5))]
            self._say(status, t, "the arm moves off to look for the target "
                      f"near {np.round(target, 3).tolist()}")
            return True
        return False

    def _placements(self, polygon, target, *, drag: bool) -> list:
        """(score, face, direction, hand, length) for every face of the tool
        and pull direction off the straight line to the base whose hand
        pose the arm reaches, best first. A retrieval needs a face that
        holds the target (enclosure, a margin for the estimate's error) and
        a line that brings it within the bare hand's reach; a drag, for a
        target no such face gets behind, takes any face that fits behind it
        and pushes it inward at all (up to 80° off the line to the base),
        as far as the arm can."""
        config = self._config
        radius = float(np.linalg.norm(target))
        inward = -target / radius
        if drag:
            faces = strategy.face_candidates(
                polygon, config.target_radius_m, gap_m=config.face_gap_m,
                min_enclosure=config.drag_min_enclosure)
            deviations = np.linspace(-1.4, 1.4, 15)
            acceptable = math.inf
        else:
            faces = strategy.face_candidates(
                polygon, config.target_radius_m, gap_m=config.face_gap_m,
                fit_margin_m=config.face_fit_margin_m)
            deviations = np.linspace(-1.2, 1.2, 13)
            acceptable = config.bare_reach_m - 0.07
        options = []
        for face in faces:
            for deviation in deviations:
                c, s = np.cos(deviation), np.sin(deviation)
                direction = np.array([c * inward[0] - s * inward[1],
                                      s * inward[0] + c * inward[1]])
                length = _pull_length(target, direction,
                                      config.retrieved_radius_m, acceptable)
                if length is None or not (drag or self._out_from_under(
                        target + length * direction)):
                    continue
                hand = strategy.hand_pose_for_face(face, target, direction)
                if not mp.reachable(hand):
                    continue
                score = face.enclosure - 0.15 * abs(deviation)
                options.append((score, face, direction, hand, length))
        # Equal scores (mirror faces) keep the faces' order.
        options.sort(key=lambda option: -rank_key(option[0]))
        return options

    def _plan_retrieval(self, status, t, q, likelihood, polygon,
                        target) -> bool:
        """Checks every face of the tool (and pull directions up to 70°
        off the straight line to the base) for how well it holds the
        target and whether the arm can put it behind the target and pull;
        plans the best that can. When none can, a drag: a face that fits
        behind the target pushes it inward as far as the arm reaches, and
        the next retrieval starts from where the contact leaves it."""
        config = self._config
        target = np.asarray(target, float)
        radius = float(np.linalg.norm(target))
        if radius <= config.retrieved_radius_m:
            return False
        # Far from the target the tool keeps a margin for the estimate's
        # error; the last swing-in only has to miss the target itself (the
        # checker pads obstacles by its own padding).
        spread = 0.03 if likelihood is None else min(0.06, _spread(
            likelihood, target, 0.8))
        far = mp.CollisionModel(polygon, [(
            target[0], target[1], config.target_radius_m + spread)])
        near = mp.CollisionModel(polygon, [(
            target[0], target[1], config.target_radius_m - 0.008)])
        shape = Polygon(polygon)
        target_disk = _disk(target, config.target_radius_m)
        close = None  # built when the arm starts within far's margin
        # Where the tool still overlaps the likely target (a pull let go of
        # it against the tool), no path can start: back off first.
        back_off = None
        if not near.is_free(q):
            close = mp.CollisionModel(polygon, [(
                target[0], target[1], config.target_radius_m + 0.01)])
            back_off = self._backed_off(q, close, shape, target)
            if back_off is not None:
                q = back_off.value(back_off.end_time())[:, 0]
        counts = []
        for drag in (False, True):
            options = self._placements(polygon, target, drag=drag)
            counts.append(len(options))
            # A place on the tool whose swing-in the target stopped twice
            # goes last: the same placement would meet it again.
            options.sort(key=lambda option: _misses_near(
                status.swing_in_misses, option[1].target_G)
                >= _MAX_SWING_IN_MISSES)
            for score, face, direction, hand, length in options[:40]:
                q_behind = mp.solve_ik_nearest(hand, q)
                if q_behind is None or strategy.polygon_in_W(
                        shape, hand).distance(target_disk) < 0.002:
                    continue
                pull = mp.cartesian_pull(
                    q_behind, face.target_G, target + length * direction,
                    speed_m_s=config.pull_speed_m_s, allow_partial=True)
                if pull is None:
                    continue
                end = mp.tool_point_W(self._arm.hand_pose(
                    pull.value(pull.end_time())[:, 0]), face.target_G)
                if drag and np.linalg.norm(end) > (
                        radius - config.min_drag_gain_m):
                    continue  # the arm cannot bring it meaningfully closer
                if not drag and not self._out_from_under(end):
                    continue  # the arm stops short: left under the screen
                if close is None and not far.is_free(q):
                    close = mp.CollisionModel(polygon, [(
                        target[0], target[1], config.target_radius_m + 0.01)])
                approach = self._approach(far, near, q, q_behind,
                                          () if close is None else (close,),
                                          shape=shape, target=target)
                if approach is None:
                    continue
                self._start_pull(status, t, target, face, direction,
                                 approach, pull, "drag" if drag
                                 else "retrieve", end, back_off)
                return True
        self._say(status, t, "no face can reach behind the likely target "
                  f"at {np.round(target, 3).tolist()} (r {radius:.3f} m; "
                  f"{counts[0]} reachable placements, {counts[1]} for a "
                  "drag)")
        return False

    def _start_pull(self, status, t, target, face, direction, approach,
                    pull, kind, end, back_off=None):
        config = self._config
        status.target_estimate_W = target
        status.pull_direction_W = direction
        status.face = {"edge": face.edge_index,
                       "point_G": face.point_G.tolist(),
                       "target_G": face.target_G.tolist(),
                       "enclosure": face.enclosure}
        # Round the target at full speed, then in behind it slowly, so
        # that touching it where the estimate was wrong barely moves it.
        transit = mp.time_parameterize(approach[:-1], start_time_s=t)
        limits = config.swing_in_speed_scale * np.asarray(
            self._arm.parameters.velocity_limit_rad_s)
        swing_in = mp.time_parameterize(approach[-2:],
                                        velocity_limits=limits)
        status.motion = Motion("approach", transit, stop_on_contact=True)
        status.queue = [Motion("swing-in", swing_in, stop_on_contact=True),
                        Motion("pull", pull)]
        if back_off is not None:
            # Away from the target it rests against, not stopped by that
            # contact.
            status.queue.insert(0, status.motion)
            status.motion = Motion("back-off", _shifted(back_off, t))
        status.actions += 1
        status.retrieve_attempts += 1
        status.action_log.append((t, kind, face.edge_index))
        # A pull moves the target (or loses it): every band may be swept
        # again (the time bound and the action budget still end the task).
        status.lane_sweeps = {}
        if status.phase != "retrieve":
            self._enter(status, t, "retrieve")
        what = ("drag inward" if kind == "drag" else "retrieve")
        self._say(status, t, f"action {status.actions}: {what} from "
                  f"{np.round(target, 3).tolist()} to "
                  f"{np.round(end, 3).tolist()} with face "
                  f"{face.edge_index} at {np.round(face.target_G, 3)} "
                  f"(enclosure {face.enclosure:.2f})")

    def _approach(self, far, near, q, q_behind, start_models, *, shape,
                  target):
        """A path round the likely target to a pre-pose beside it, then
        joint 1 swings the face in behind it: from the side along which the
        tool keeps farthest from the target until it arrives (`shape` the
        tool polygon in G, `target` the estimate), so that a target off its
        estimate is not knocked by the rest of the tool on the way in."""
        if not near.is_free(q_behind):
            return None
        # Just after a pull the tool is within the margin of the target it
        # let go of: leave it with a smaller margin, or round the target
        # itself.
        model = next((m for m in (far, *start_models, near)
                      if m.is_free(q)), near)
        options = []
        for delta in (0.3, -0.3, 0.5, -0.5):
            q_pre = q_behind + np.array([delta, 0.0, 0.0])
            if not (far.is_free(q_pre) and near.is_edge_free(q_pre,
                                                             q_behind)):
                continue
            clearance = self._swing_in_clearance(
                shape, target, q_behind, math.copysign(1.0, delta))
            options.append((-round(clearance, 3), len(options), q_pre))
        for _, _, q_pre in sorted(options):
            path = mp.plan_joint_path(model, q, q_pre,
                                      seed=self._config.seed)
            if path is not None:
                return path + [q_behind]
        return None

    def _backed_off(self, q, clear, shape, target,
                    distances_m=(0.05, 0.08)):
        """A short straight move of the hand (its angle kept, from time 0)
        that leaves the arm and tool free in `clear` (the likely target with
        a margin), in the direction that ends with the tool farthest from
        the target's centre; None if no such move reaches."""
        hand = self._arm.hand_pose(q)
        centre = Point(float(target[0]), float(target[1]))
        best = None
        for distance in distances_m:
            for angle in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
                end = hand[:2] + distance * np.array(
                    [np.cos(angle), np.sin(angle)])
                move = mp.cartesian_pull(q, [0.0, 0.0], end)
                if move is None:
                    continue
                q_end = np.asarray(move.value(move.end_time())[:, 0])
                if not clear.is_free(q_end):
                    continue
                gap = strategy.polygon_in_W(
                    shape, self._arm.hand_pose(q_end)).distance(centre)
                if best is None or gap > best[0]:
                    best = (gap, move)
            if best is not None:
                return best[1]
        return None

    def _swing_in_clearance(self, shape, target, q_behind, side: float,
                            first_rad: float = 0.05, last_rad: float = 0.3,
                            samples: int = 11) -> float:
        """The least distance from the tool to the estimated target's
        centre while joint 1 swings in from `side` (±1), from `last_rad` to
        `first_rad` short of q_behind (at q_behind the face is next to the
        target by design)."""
        centre = Point(float(target[0]), float(target[1]))
        return min(
            strategy.polygon_in_W(shape, self._arm.hand_pose(
                q_behind + np.array([side * d, 0.0, 0.0]))).distance(centre)
            for d in np.linspace(first_rad, last_rad, samples))


@functools.lru_cache(maxsize=16)
def _inward_reach(polygon_bytes: bytes, target_radius_m: float,
                  gap_m: float, min_enclosure: float,
                  min_gain_m: float) -> float:
    """strategy.inward_reach_m with the arm's IK, memoised (a pure function
    of the polygon: the body schema's polygon changes rarely)."""
    polygon = np.frombuffer(polygon_bytes, dtype=float).reshape(-1, 2)
    return strategy.inward_reach_m(
        polygon, target_radius_m, reachable=mp.reachable, gap_m=gap_m,
        min_enclosure=min_enclosure, min_gain_m=min_gain_m)


def _pull_length(target, direction, radius, acceptable) -> float | None:
    """How far to pull the target along `direction`: until it is within
    `radius` of the base, or else to the line's closest point to the base
    if that is within `acceptable`; None if neither."""
    b = float(np.dot(target, direction))
    c = float(np.dot(target, target)) - radius**2
    disc = b * b - c
    if disc >= 0 and -b - np.sqrt(disc) > 0:
        return float(-b - np.sqrt(disc))
    closest = -b
    if closest > 0 and np.linalg.norm(target + closest * direction) <= (
            acceptable):
        return float(closest)
    return None


def _disk(center, radius):
    return Point(float(center[0]), float(center[1])).buffer(radius)


def _cell_centers(likelihood: Likelihood):
    ny, nx = likelihood.probability.shape
    c = likelihood.cell_m
    x = likelihood.origin_W[0] + (np.arange(nx) + 0.5) * c
    y = likelihood.origin_W[1] + (np.arange(ny) + 0.5) * c
    return np.meshgrid(x, y)


def _mass_near(likelihood: Likelihood, point, radius: float) -> float:
    cx, cy = _cell_centers(likelihood)
    near = np.hypot(cx - point[0], cy - point[1]) <= radius
    return float(likelihood.probability[near].sum())


def _spread(likelihood: Likelihood, center, fraction: float) -> float:
    """The radius about `center` that holds `fraction` of the mass."""
    cx, cy = _cell_centers(likelihood)
    distance = np.hypot(cx - center[0], cy - center[1]).ravel()
    order = np.argsort(distance)
    mass = np.cumsum(likelihood.probability.ravel()[order])
    if mass[-1] <= 0:
        return float("inf")
    k = int(np.searchsorted(mass, fraction * mass[-1]))
    return float(distance[order][min(k, len(order) - 1)])


def _weighted_peak(likelihood: Likelihood, radius: float) -> np.ndarray:
    cx, cy = _cell_centers(likelihood)
    peak = np.asarray(likelihood.most_likely_W)
    near = np.hypot(cx - peak[0], cy - peak[1]) <= radius
    weights = likelihood.probability * near
    total = weights.sum()
    if total <= 0:
        return peak
    return np.array([(weights * cx).sum() / total,
                     (weights * cy).sum() / total])


def _baseline_places(region, spacing: float, reach: float):
    """Points over `region` on arcs about the base, spaced `spacing`
    apart, the farthest arc (within `reach`) first."""
    x0, y0, x1, y1 = region.bounds
    corners = [(x0, y0), (x0, y1), (x1, y0), (x1, y1)]
    far = min(reach, max(np.hypot(x, y) for x, y in corners))
    near = min(np.hypot(x, y) for x, y in corners)
    places = []
    radius = far - 0.04
    while radius > near:
        angles = np.arange(0.0, np.pi, spacing / radius)
        for angle in angles:
            p = radius * np.array([np.cos(angle), np.sin(angle)])
            if region.contains(Point(*p)):
                places.append(p)
        radius -= 0.15
    return places


def _region_obstacles(region, spacing: float = 0.1, radius: float = 0.07):
    """Cylinders covering the hidden region, so transits go round it."""
    x0, y0, x1, y1 = region.bounds
    obstacles = []
    for x in np.arange(x0 + spacing / 2, x1, spacing):
        for y in np.arange(y0 + spacing / 2, y1, spacing):
            obstacles.append((float(x), float(y), radius))
    return obstacles


def _smooth_segment(q_from, q_to, duration: float) -> PiecewisePolynomial:
    """A rest-to-rest quintic from q_from to q_to over `duration`, starting
    at time 0 (shifted when it runs)."""
    tau = np.linspace(0.0, 1.0, 6)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    samples = np.asarray(q_from)[:, None] + np.outer(
        np.asarray(q_to) - np.asarray(q_from), s)
    return PiecewisePolynomial.LagrangeInterpolatingPolynomial(
        duration * tau, samples)


def AddRetrievalPlanner(builder, *, arm_state_port, body_schema_port,
                        observations_port, likelihood_port=None,
                        contact_port=None,
                        config: PlannerConfig | None = None,
                        arm_model: ArmModel | None = None
                        ) -> RetrievalPlanner:
    planner = builder.AddSystem(RetrievalPlanner(config, arm_model))
    planner.set_name("retrieval_planner")
    builder.Connect(arm_state_port, planner.GetInputPort("arm_state"))
    if likelihood_port is not None:
        builder.Connect(likelihood_port, planner.GetInputPort("likelihood"))
    builder.Connect(body_schema_port, planner.GetInputPort("body_schema"))
    if contact_port is not None:
        builder.Connect(contact_port, planner.GetInputPort("contact"))
    builder.Connect(observations_port, planner.GetInputPort("observations"))
    return planner


