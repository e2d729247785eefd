"""ContactLineSolver: where the tool touched, from the wrist wrench alone
(the paper's sensory extension, Sec. II-D and III-B), and where the bare
arm touched, from the skin. The LeafSystem holds the ports and the
per-simulation state; its step calls the package's parts (see
sensation/contact/wrench.py for the frames and the residual's sign).

ContactEstimate.force_W is the force the tool applies to the touched
object, expressed in W; ContactEstimate.torque_z_Nm its moment about Go.
"""

import copy
from dataclasses import replace
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from tbas_drake.core.arm_model import ArmParameters
from tbas_drake.core.messages import (
    HAND_STATE_SIZE,
    BodySchema,
    ContactEstimate,
    TactileContacts,
)
from tbas_drake.sensation.contact.config import ContactLineSolverConfig
from tbas_drake.sensation.contact.detection import (
    DetectorEvent,
    DetectorState,
    quiet_detector_step,
    update_detector,
)
from tbas_drake.sensation.contact.skin import feels_anything, skin_estimate
from tbas_drake.sensation.contact.state import (
    SolverState,
    append_history,
    quiet_estimate,
)
from tbas_drake.sensation.contact.tool import tool_estimate, usable_polygon
from tbas_drake.sensation.contact.values import copy_with
from tbas_drake.sensation.contact.wrench import (
    differentiated_hand_state,
    residual_floats,
)

WRENCH_SIZE = 6  # [τx τy τz fx fy fz]
PLANAR_SIZE = 2  # a point (x, y) in G


def hand_outline_G(arm: ArmParameters) -> np.ndarray:
    """The hand (the arm's last link) as a rectangle in G, from the robot's
    own arm model: it reaches back from Go along −x."""
    length, half = arm.link_lengths_m[-1], arm.link_half_widths_m[-1]
    return np.array(
        [[-length, -half], [0.0, -half], [0.0, half], [-length, half]]
    )


class ContactLineSolver(LeafSystem):
    """Estimates the tool's contact with the world from the wrist wrench,
    the hand's kinematics and the body schema (identified inertia and the
    tool polygon); contacts on the bare arm come from the tactile skin.

    Every `period_s` (the wrist sensor's report period, 10 ms) an unrestricted
    update: the residual wrench (wrist wrench minus the tool's and the
    hand's predicted inertial and gravity wrench, the hand's from the
    robot's own arm model, and minus the estimator's sensor bias),
    onset/release with hysteresis and a minimum duration, the reference
    line from the residual averaged since the rise, and the impulses ∫f dt
    and ∫τ dt. Every `solve_period_s` in contact the line is intersected
    with the tool polygon and the crossings are pruned: room for the object
    in front of the face (clear of the tool and the hand), the force inside
    the friction cone about the face normal, room for an object of the
    target's size (when the config knows it), the face moving into the
    contact (now or at the rise), not inside the tool at its poses before
    the contact, near the face the planner expects the contact on (input
    expected_contact_G, in G; NaN or unconnected: none), and, 50 ms after
    the onset, continuity with the previous choice. When no crossing
    passes every test, the polygon's corners within `pruning.near_line_m`
    of the line are tried (the noisy line may
    pass just beside the corner that touched). Nothing is reported for the
    tool until the body schema holds a valid inertia. The `contact` output
    is that state.

    Stated sensitivity: contacts of ≥ 0.5 N lasting ≥ 20 ms are detected,
    and strikes of ≥ 2.5 mN·s (onset_N over one 10 ms reading);
    no false contact in free motion at the default noise (σf 0.016 N a
    report) with the exact inertia.

    ContactEstimate fields: force_W is the force the tool applies to the
    touched object (in W, filtered over `detection.filter_time_constant_s`),
    torque_z_Nm its moment about Go; line_point_W/line_direction_W the
    reference line; candidates_W all crossings; chosen_W the chosen point;
    face_index the polygon edge (vertex i to i+1 of
    body_schema.tool_polygon_G); on_arm: felt by the skin, force_W then
    the felt pressure along the skin's outward normal; impulse_W =
    ∫ force_W dt and torque_impulse_Nms = ∫ torque_z dt from onset. After
    release the last contact's chosen point and impulses stay in the output
    with in_contact False, and contact_count has grown by one.

    .. pydrake_system::

        name: ContactLineSolver
        input_ports:
        - wrist_wrench
        - hand_state
        - body_schema
        - tactile_contacts
        - expected_contact_G
        output_ports:
        - contact
    """

    # step()'s shortcut for free motion (tests turn it off to compare it
    # with the general path).
    _free_motion_shortcut = True

    def __init__(
        self,
        config: ContactLineSolverConfig | None = None,
        *,
        period_s: float | None = None,
        samples_per_period: int | None = None,
    ):
        super().__init__()
        config = copy.deepcopy(config or ContactLineSolverConfig())
        if period_s is not None:
            config = replace(config, period_s=period_s)
        if samples_per_period is not None:
            config = replace(config, samples_per_period=samples_per_period)
        problems = config.problems()
        if problems:
            raise ValueError("; ".join(problems))
        self._config = config
        arm = ArmParameters()
        self._hand_G = hand_outline_G(arm)
        # The hand's own inertia, which the wrist sensor carries too.
        self._hand_body = arm.hand
        self._wrench = self.DeclareVectorInputPort("wrist_wrench", WRENCH_SIZE)
        self._hand = self.DeclareVectorInputPort("hand_state", HAND_STATE_SIZE)
        self._schema = self.DeclareAbstractInputPort(
            "body_schema", AbstractValue.Make(BodySchema())
        )
        self._tactile = self.DeclareAbstractInputPort(
            "tactile_contacts", AbstractValue.Make(TactileContacts())
        )
        # Where the planner expects the contact on the tool (NaN: nowhere).
        self._expected = self.DeclareVectorInputPort(
            "expected_contact_G", PLANAR_SIZE
        )
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(SolverState())
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=config.period_s, offset_sec=0.0, update=self._update
        )
        self.DeclareAbstractOutputPort(
            "contact",
            lambda: AbstractValue.Make(ContactEstimate()),
            self._calc_contact,
            prerequisites_of_calc={self.all_state_ticket()},
        )

    @property
    def config(self) -> ContactLineSolverConfig:
        return self._config

    def solver_state(self, context) -> SolverState:
        """The per-simulation state (for tests and benchmarks)."""
        return context.get_abstract_state(self._state_index).get_value()

    def _calc_contact(self, context, output):
        output.set_value(self.solver_state(context).estimate)

    def _update(self, context, state):
        old = self.solver_state(context)
        new = self.step(
            old,
            context.get_time(),
            self._wrench.Eval(context)
            if self._wrench.HasValue(context)
            else np.zeros(WRENCH_SIZE),
            self._hand.Eval(context),
            self._schema.Eval(context)
            if self._schema.HasValue(context)
            else BodySchema(),
            self._tactile.Eval(context)
            if self._tactile.HasValue(context)
            else TactileContacts(),
            expected_G=self._expected_G(context),
        )
        state.get_mutable_abstract_state(self._state_index).set_value(new)

    def _expected_G(self, context) -> np.ndarray | None:
        if not self._expected.HasValue(context):
            return None
        expected = self._expected.Eval(context)
        # Plain floats for the test (100 Hz; the port is NaN most of the
        # time).
        if not all(math.isfinite(v) for v in expected.tolist()):
            return None
        return np.asarray(expected, dtype=float)

    def step(
        self,
        old: SolverState,
        time_s: float,
        wrench_G: np.ndarray,
        hand_state: np.ndarray,
        schema: BodySchema,
        tactile: TactileContacts,
        expected_G: np.ndarray | None = None,
    ) -> SolverState:
        """One update, as a pure function of the old state and inputs
        (`expected_G`: where the planner expects the contact on the tool,
        None if nowhere)."""
        cfg = self._config
        # Plain floats up to the residual: this runs at 100 Hz, and in free
        # motion (most of the time) nothing more is needed.
        x, velocity = differentiated_hand_state(
            hand_state, old.previous_velocity, cfg
        )
        residual = residual_floats(
            wrench_G, x, old.previous_velocity, schema.inertia, cfg,
            self._hand_body,
        )
        if self._free_motion_shortcut and old.in_free_motion():
            # Free motion so far: if the residual stays low and the skin
            # feels nothing, only the filter, the history and the time
            # move (the general path below would do exactly this).
            detector = quiet_detector_step(
                old.detector, residual, cfg.period_s, cfg.detection
            )
            if detector is not None and not feels_anything(
                tactile, cfg.tactile_threshold_N
            ):
                return self._free_motion_step(
                    old, time_s, x, velocity, detector
                )

        s = copy_with(old)
        if not old.detector.in_contact and old.rising_s is None:
            # Where the tool has been before the contact (frozen during it).
            s.history = append_history(old.history, time_s, x[:3], cfg)
        s.previous_velocity = velocity
        if residual is None:
            s.detector = DetectorState()
            force_G, torque, event = np.zeros(2), 0.0, DetectorEvent.NONE
        else:
            force_G, torque = np.array(residual[:2]), residual[2]
            s.detector, event = update_detector(
                old.detector, force_G, torque, time_s, cfg.period_s,
                cfg.detection,
            )
        estimate = tool_estimate(
            s, old, event, force_G, torque, time_s, np.array(x),
            usable_polygon(schema.tool_polygon_G), self._hand_G, expected_G,
            cfg,
        )
        s.estimate = skin_estimate(s, old, tactile, time_s, estimate, cfg)
        return s

    def _free_motion_step(
        self,
        old: SolverState,
        time_s: float,
        x: list,
        velocity: tuple,
        detector: DetectorState,
    ) -> SolverState:
        """step() with no contact before or now (no event, nothing felt):
        the same new state, without numpy on 2-vectors."""
        s = copy_with(old, previous_velocity=velocity, detector=detector)
        s.history = append_history(old.history, time_s, x[:3], self._config)
        s.estimate = quiet_estimate(old, time_s)
        return s


def AddContactLineSolver(
    builder,
    *,
    wrist_wrench_port,
    hand_state_port,
    body_schema_port=None,
    tactile_port=None,
    config: ContactLineSolverConfig | None = None,
    period_s: float | None = None,
    samples_per_period: int | None = None,
    name: str = "contact_line_solver",
) -> ContactLineSolver:
    """Adds a ContactLineSolver to `builder` and connects the given ports."""
    solver = builder.AddSystem(ContactLineSolver(
        config, period_s=period_s, samples_per_period=samples_per_period))
    solver.set_name(name)
    builder.Connect(wrist_wrench_port, solver.GetInputPort("wrist_wrench"))
    builder.Connect(hand_state_port, solver.GetInputPort("hand_state"))
    if body_schema_port is not None:
        builder.Connect(body_schema_port, solver.GetInputPort("body_schema"))
    if tactile_port is not None:
        builder.Connect(tactile_port, solver.GetInputPort("tactile_contacts"))
    return solver
