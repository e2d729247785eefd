"""VisualHapticMemory: the likelihood map of where the hidden target is,
and the associative memory learning while the robot acts.

A grid over the table (1 cm cells by default) holds the probability that the
target's centre is in each cell. It starts uniform over the table and is
updated, Bayes-style, from what the robot senses (Sec. III-C, Fig. 8): the
camera, the action history, the contact and the push when it ends (see
sensation/likelihood/evidence.py; the grid convention is in
sensation/likelihood/grid.py). The push is recalled from the associative
memory, which learns from each blow once the target is located again
(sensation/memory_experience.py; the memory is part of the Context's
state).

Frames: W is the world; G the grip frame (hand_state gives X_WG as x, y, φ).
"""

from dataclasses import dataclass, replace
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from tbas_drake.core.camera_model import CameraModel
from tbas_drake.core.messages import (
    HAND_STATE_SIZE,
    BodySchema,
    ContactEstimate,
    Experience,
    Likelihood,
    Observations,
)
from tbas_drake.sensation.associative_memory import AssociativeMemory, predict
from tbas_drake.sensation.likelihood.evidence import (
    contact_likelihood,
    find_target,
    push_convolve,
    push_direction,
    seen_target_likelihood,
    skin_push,
    swept_evidence,
    touched_somewhere_likelihood,
    tracked_contact,
)
from tbas_drake.sensation.likelihood.grid import (
    GridSpec,
    normalized,
    summarize,
    tool_reach_m,
)
from tbas_drake.sensation.likelihood.sweep import transform_polygon
from tbas_drake.sensation.likelihood.visibility import Occluder, visible_mask
from tbas_drake.sensation.memory_experience import (
    LearningState,
    locate,
    record_release,
    sighted,
    touch_center,
)
from tbas_drake.sensation.visual_haptic_config import (
    GridConfig,
    VisualHapticMemoryConfig,
)

# A polygon needs this many vertices to be a tool outline.
_MIN_POLYGON_VERTICES = 3

# Layout of the bookkeeping discrete state (flags are 0.0 or 1.0).
_PREVIOUS_POSE = slice(0, 3)
_HAVE_PREVIOUS = 3
_WAS_IN_CONTACT = 4
_CONTACT_COUNT = 5
_ONSET_POINT = slice(6, 8)
_LAST_POINT = slice(8, 10)
_OBSERVATION_TIME = 10
_UPDATE_TIME = 11
_REACH = 12
_BOOK_SIZE = 13
# A flag is set when above this (between its two values).
_FLAG_SET = 0.5
_NO_TIME = -1.0  # no observation, no update yet


@dataclass
class _Inputs:
    """What one update reads, and what follows directly from it."""

    contact: ContactEstimate
    observations: Observations
    schema: BodySchema
    pose: np.ndarray  # X_WG as (x, y, φ)
    polygon_G: np.ndarray | None  # the assimilated tool's, if any
    polygon_W: np.ndarray | None
    point: np.ndarray | None  # the contact's chosen point in W
    was_in_contact: bool
    in_contact: bool
    new_count: bool  # a contact completed since the last update
    time_s: float  # the update's


class VisualHapticMemory(LeafSystem):
    """The likelihood map of the hidden target's centre (see the module
    docstring for the evidence and the grid convention). The grid is the
    system's discrete state (flattened), the associative memory as learned
    so far and the blows felt its abstract state (a LearningState), all
    updated periodically. `memory` outputs the memory as learned so far.

    .. pydrake_system::

        name: VisualHapticMemory
        input_ports:
        - contact
        - observations
        - hand_state
        - body_schema
        output_ports:
        - likelihood
        - memory
    """

    def __init__(
        self,
        memory: AssociativeMemory,
        *,
        config: VisualHapticMemoryConfig | None = None,
        occluders=(Occluder(),),
        camera_model: CameraModel | None = None,
        update_period_s: float | None = None,
    ):
        super().__init__()
        config = config or VisualHapticMemoryConfig()
        if update_period_s is not None:
            config = replace(config, update_period_s=update_period_s)
        problems = config.problems()
        if problems:
            raise ValueError("; ".join(problems))
        # The target as `tbas learn` saw it (what the blows teach is in the
        # Context).
        self._target_color = memory.target_color
        self._learn_online = config.learn_online
        self._learning = config.learning
        self._grid = grid = config.grid.spec()
        self._parameters = replace(config.evidence)
        self._bare_reach_m = config.bare_reach_m
        self._radius_m = memory.target_radius_m
        self._support = grid.support()
        self._outside = ~self._support
        self._visible = visible_mask(
            grid, tuple(occluders), camera_model,
            self._parameters.target_top_z_m,
        )
        self._visible &= self._support

        self._contact = self.DeclareAbstractInputPort(
            "contact", AbstractValue.Make(ContactEstimate()))
        self._observations = self.DeclareAbstractInputPort(
            "observations", AbstractValue.Make(Observations()))
        self._hand_state = self.DeclareVectorInputPort("hand_state",
                                                       HAND_STATE_SIZE)
        self._body_schema = self.DeclareAbstractInputPort(
            "body_schema", AbstractValue.Make(BodySchema()))

        self._grid_index = self.DeclareDiscreteState(
            self.initial_probability().ravel())
        book = np.zeros(_BOOK_SIZE)
        book[_OBSERVATION_TIME] = _NO_TIME
        book[_UPDATE_TIME] = _NO_TIME
        book[_REACH] = self._bare_reach_m
        self._book_index = self.DeclareDiscreteState(book)
        self._learning_index = self.DeclareAbstractState(
            AbstractValue.Make(LearningState(memory)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=config.update_period_s, offset_sec=0.0,
            update=self._update)
        self.DeclareAbstractOutputPort(
            "likelihood", lambda: AbstractValue.Make(Likelihood()),
            self._calc_likelihood,
            prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareAbstractOutputPort(
            "memory", lambda: AbstractValue.Make(memory), self._calc_memory,
            prerequisites_of_calc={
                self.abstract_state_ticket(self._learning_index)})

    # Configuration the tests and the planner may read.
    @property
    def grid(self) -> GridSpec:
        return self._grid

    @property
    def visible(self) -> np.ndarray:
        return self._visible.copy()

    def initial_probability(self) -> np.ndarray:
        """Uniform over the table's half disc."""
        p = self._support.astype(float)
        return p / p.sum()

    def probability(self, context) -> np.ndarray:
        """The grid in `context` as (ny, nx)."""
        state = context.get_discrete_state(self._grid_index).get_value()
        return state.reshape(self._grid.shape).copy()

    def _probability_view(self, context) -> np.ndarray:
        """probability() without the copy, for readers that make new
        arrays (the update, the summary's own copy)."""
        state = context.get_discrete_state(self._grid_index).get_value()
        view = state.reshape(self._grid.shape)
        view.setflags(write=False)
        return view

    def learning_state(self, context) -> LearningState:
        return context.get_abstract_state(self._learning_index).get_value()

    def learned_memory(self, context) -> AssociativeMemory:
        """The associative memory as learned so far in `context`."""
        return self.learning_state(context).memory

    def experiences(self, context) -> list[Experience]:
        """The blows felt so far in `context`, in order."""
        return list(self.learning_state(context).experiences)

    def _normalize(self, p: np.ndarray) -> np.ndarray:
        return normalized(p, self._support, self._outside,
                          self._parameters.floor)

    def _read_inputs(self, context, book: np.ndarray) -> _Inputs:
        contact = self._contact.Eval(context)
        hand = np.asarray(self._hand_state.Eval(context))
        schema = self._body_schema.Eval(context)
        pose = hand[:3]
        polygon_G = schema.tool_polygon_G
        if (not schema.assimilated or polygon_G is None
                or len(polygon_G) < _MIN_POLYGON_VERTICES):
            polygon_G = None
        return _Inputs(
            contact=contact, observations=self._observations.Eval(context),
            schema=schema, pose=pose, polygon_G=polygon_G,
            polygon_W=None if polygon_G is None
            else transform_polygon(polygon_G, pose),
            point=None if contact.chosen_W is None
            else np.asarray(contact.chosen_W, dtype=float)[:2],
            was_in_contact=book[_WAS_IN_CONTACT] > _FLAG_SET,
            in_contact=bool(contact.in_contact),
            new_count=contact.contact_count > book[_CONTACT_COUNT],
            time_s=context.get_time(),
        )

    def _sweep(self, p, book, inputs: _Inputs) -> np.ndarray:
        """Action history: the tool moved freely since the last update."""
        if (inputs.polygon_G is not None and book[_HAVE_PREVIOUS] > _FLAG_SET
                and not inputs.in_contact and not inputs.was_in_contact
                and not inputs.new_count):
            p = swept_evidence(
                p, self._grid, inputs.polygon_G, book[_PREVIOUS_POSE],
                inputs.pose, self._radius_m, self._parameters,
            )
        return p

    def _contact_update(self, p, book, inputs: _Inputs) -> np.ndarray:
        """Contact: the target touches the tool at the contact point."""
        if not (inputs.in_contact and inputs.point is not None):
            return p
        params, point = self._parameters, inputs.point
        if inputs.was_in_contact:
            # The target moves with the contact point: shift and blur.
            p = tracked_contact(p, self._grid, point - book[_LAST_POINT],
                                params)
        else:
            book[_ONSET_POINT] = point
        # On the tool: at the far side of the touched face. On the arm:
        # along the skin's outward normal, the way the skin pushes
        # (unknown: the whole ring).
        on_arm = inputs.contact.on_arm
        p = p * contact_likelihood(
            self._grid, point, self._radius_m,
            polygon_W=None if on_arm else inputs.polygon_W,
            push_direction_W=skin_push(inputs.contact) if on_arm else None,
            radial_sigma_m=params.contact_radial_sigma_m,
            along_sigma_m=params.contact_along_sigma_m,
        )
        book[_LAST_POINT] = point
        return p

    def _release(self, p, book, inputs: _Inputs, learning: LearningState):
        """Release: the contact that ended pushed the target by what the
        memory recalls (a contact on the tool; one on the arm's skin, by
        nothing known); a blow is recorded for the memory to learn."""
        ended = not inputs.in_contact and (
            inputs.was_in_contact or inputs.new_count)
        if not ended:
            return p, learning
        if inputs.point is None:
            # Felt on the tool but not localised: the target touched it
            # somewhere (what the sweep's negative evidence must not
            # clear); on the arm, nothing known of where.
            if inputs.polygon_W is not None and not inputs.contact.on_arm:
                p = p * touched_somewhere_likelihood(
                    self._grid, inputs.polygon_W, self._radius_m,
                    radial_sigma_m=self._parameters.contact_radial_sigma_m)
            return p, learning
        contact, point = inputs.contact, inputs.point
        u = push_direction(contact, inputs.polygon_W, point)
        if not inputs.was_in_contact:
            # A short poke between two updates: its point and push only.
            p = p * contact_likelihood(
                self._grid, point, self._radius_m, push_direction_W=u,
                radial_sigma_m=self._parameters.contact_radial_sigma_m,
                along_sigma_m=self._parameters.contact_along_sigma_m,
            )
            book[_ONSET_POINT] = point
            book[_LAST_POINT] = point
        if u is None or contact.on_arm:
            # The memory knows the tool's blows; the skin's integrated
            # force counts a push or a squeeze as an impulse (0.46 N·s
            # for a 2 cm push, measured): the target stays where the
            # touch found it.
            return p, learning
        recall = predict(learning.memory, contact.impulse_W)
        learning = self._record_blow(learning, book, inputs, u, recall)
        # The push already followed while in contact.
        tracked = max(0.0, float((book[_LAST_POINT] - book[_ONSET_POINT]) @ u))
        p = push_convolve(
            self._normalize(p), self._grid, u,
            max(0.0, recall.mean_m - tracked), recall.sigma_m,
            recall.lateral_sigma_m,
        )
        return p, learning

    def _record_blow(self, learning, book, inputs: _Inputs, u, recall):
        """The released contact's Experience, when it was a blow."""
        return record_release(
            learning, self._learning, inputs.contact,
            onset_point_W=book[_ONSET_POINT], last_point_W=book[_LAST_POINT],
            push_W=u, recall=recall, t_s=inputs.time_s)

    def _touch(self, learning: LearningState, inputs: _Inputs):
        """A touch begins: it locates the blow waiting to be, where the
        blow found the target and where the touch finds it each known to
        the contact's radial σ."""
        begins = inputs.point is not None and not inputs.was_in_contact and (
            inputs.in_contact or inputs.new_count)
        if not begins or learning.pending_push_W is None:
            return learning
        center = touch_center(inputs.contact, inputs.polygon_W, inputs.point,
                              self._radius_m)
        if center is None:
            return learning
        radial = self._parameters.contact_radial_sigma_m
        return locate(learning, self._learning, center, inputs.time_s,
                      location_sigma_m=math.hypot(radial, radial),
                      learn=self._learn_online)

    def _camera(self, p, book, inputs: _Inputs, learning: LearningState):
        """Camera: a new frame, the target seen in it or not (seen whole
        and at rest, it locates the blow waiting to be)."""
        observations = inputs.observations
        new_frame = (observations.time_s >= 0.0
                     and not observations.frame_dropped
                     and observations.time_s != book[_OBSERVATION_TIME])
        if not new_frame:
            return p, learning
        params = self._parameters
        # Until the body schema holds the tool, the hand may carry an
        # object of any colour that nothing yet calls self: no sighting
        # counts (the target is hidden then; what is seen empty still is).
        target = find_target(
            observations, inputs.schema, self._target_color, self._radius_m,
            params.color_tolerance,
        ) if inputs.schema.assimilated else None
        if target is None:
            p = np.where(self._visible, p * params.camera_miss_probability, p)
            seen, fraction = None, 0.0
        else:
            p = p * seen_target_likelihood(self._grid, target,
                                           self._radius_m, params)
            seen = target.center_W
            fraction = target.area_m2 / (np.pi * self._radius_m**2)
        # The blow found the target to the contact's radial σ, the camera
        # to seen_sigma_m.
        sigma = math.hypot(params.contact_radial_sigma_m, params.seen_sigma_m)
        learning = sighted(learning, self._learning, seen, fraction,
                           observations.time_s, location_sigma_m=sigma,
                           learn=self._learn_online)
        book[_OBSERVATION_TIME] = observations.time_s
        return p, learning

    def _close_book(self, book, inputs: _Inputs) -> None:
        book[_PREVIOUS_POSE] = inputs.pose
        book[_HAVE_PREVIOUS] = 1.0
        book[_WAS_IN_CONTACT] = 1.0 if inputs.in_contact else 0.0
        book[_CONTACT_COUNT] = max(book[_CONTACT_COUNT],
                                   inputs.contact.contact_count)
        book[_UPDATE_TIME] = inputs.time_s
        book[_REACH] = tool_reach_m(inputs.schema, self._bare_reach_m)

    def _update(self, context, state):
        # Every step below makes a new array: p itself is never written.
        p = self._probability_view(context)
        book = context.get_discrete_state(self._book_index).get_value().copy()
        learning = self.learning_state(context)
        inputs = self._read_inputs(context, book)
        learning = self._touch(learning, inputs)
        p = self._sweep(p, book, inputs)
        p = self._contact_update(p, book, inputs)
        p, learning = self._release(p, book, inputs, learning)
        p, learning = self._camera(p, book, inputs, learning)
        p = self._normalize(p)
        self._close_book(book, inputs)
        discrete = state.get_mutable_discrete_state()
        discrete.get_mutable_vector(self._grid_index).SetFromVector(p.ravel())
        discrete.get_mutable_vector(self._book_index).SetFromVector(book)
        state.get_mutable_abstract_state(self._learning_index).set_value(
            learning)

    def _calc_likelihood(self, context, output):
        # State only (the reach is stored at each update), so that the
        # output has no direct feedthrough.
        book = context.get_discrete_state(self._book_index).get_value()
        output.set_value(summarize(
            self._probability_view(context), self._grid, float(book[_REACH]),
            float(book[_UPDATE_TIME])))

    def _calc_memory(self, context, output):
        output.set_value(self.learned_memory(context))


__all__ = ["AddVisualHapticMemory", "GridConfig", "VisualHapticMemory",
           "VisualHapticMemoryConfig"]


def AddVisualHapticMemory(
    builder,
    *,
    contact_port,
    observations_port,
    hand_state_port,
    body_schema_port,
    memory: AssociativeMemory,
    config: VisualHapticMemoryConfig | None = None,
    **kwargs,
) -> VisualHapticMemory:
    """Adds a VisualHapticMemory (keyword arguments as its constructor:
    occluders, camera_model, update_period_s) and connects it."""
    system = builder.AddSystem(VisualHapticMemory(memory, config=config,
                                                  **kwargs))
    system.set_name("visual_haptic_memory")
    builder.Connect(contact_port, system.GetInputPort("contact"))
    builder.Connect(observations_port, system.GetInputPort("observations"))
    builder.Connect(hand_state_port, system.GetInputPort("hand_state"))
    builder.Connect(body_schema_port, system.GetInputPort("body_schema"))
    return system
