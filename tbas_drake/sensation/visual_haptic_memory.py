"""VisualHapticMemory: the likelihood map of where the hidden target is.

A grid over the table (1 cm cells by default) holds the probability that the
target's centre is in each cell. It starts uniform over the table and is
updated, Bayes-style, from what the robot senses (Sec. III-C, Fig. 8): the
camera, the action history, the contact and the push when it ends (see
sensation/likelihood/evidence.py; the grid convention is in
sensation/likelihood/grid.py).

Frames: W is the world; G the grip frame (hand_state gives X_WG as x, y, φ).
"""

from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from tbas_drake.core.arm_model import BARE_REACH_M
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.core.config_checks import (
    interval,
    positive_fields,
    within,
)
from tbas_drake.core.messages import (
    HAND_STATE_SIZE,
    BodySchema,
    ContactEstimate,
    Likelihood,
    Observations,
)
from tbas_drake.sensation.associative_memory import AssociativeMemory, predict
from tbas_drake.sensation.likelihood.evidence import (
    EvidenceParameters,
    contact_likelihood,
    find_target,
    push_convolve,
    push_direction,
    seen_target_likelihood,
    skin_push,
    swept_evidence,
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
class GridConfig:
    """The likelihood grid (GridSpec) as plain fields."""

    x_range_m: list[float] = field(
        default_factory=lambda: list(GridSpec().x_range)
    )
    y_range_m: list[float] = field(
        default_factory=lambda: list(GridSpec().y_range)
    )
    cell_m: float = GridSpec().cell_m
    table_radius_m: float = GridSpec().table_radius_m

    def spec(self) -> GridSpec:
        return GridSpec(
            tuple(self.x_range_m),
            tuple(self.y_range_m),
            self.cell_m,
            self.table_radius_m,
        )

    def problems(self) -> list[str]:
        found = interval("x_range_m", self.x_range_m)
        found += interval("y_range_m", self.y_range_m)
        found += positive_fields(self, "cell_m", "table_radius_m")
        return found


@dataclass
class VisualHapticMemoryConfig:
    grid: GridConfig = field(default_factory=GridConfig)
    update_period_s: float = 0.05
    # The bare arm's reach, to which the tool's extent adds (the map's
    # mass_within_reach).
    bare_reach_m: float = BARE_REACH_M
    evidence: EvidenceParameters = field(default_factory=EvidenceParameters)

    def problems(self) -> list[str]:
        found = within("grid", self.grid.problems())
        found += positive_fields(self, "update_period_s", "bare_reach_m")
        found += within("evidence", self.evidence.problems())
        return found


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


class VisualHapticMemory(LeafSystem):
    """The likelihood map of the hidden target's centre (see the module
    docstring for the evidence and the grid convention). The grid is the
    system's discrete state (flattened), updated periodically.

    .. pydrake_system::

        name: VisualHapticMemory
        input_ports:
        - contact
        - observations
        - hand_state
        - body_schema
        output_ports:
        - likelihood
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
        self._memory = memory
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
            "contact", AbstractValue.Make(ContactEstimate())
        )
        self._observations = self.DeclareAbstractInputPort(
            "observations", AbstractValue.Make(Observations())
        )
        self._hand_state = self.DeclareVectorInputPort(
            "hand_state", HAND_STATE_SIZE
        )
        self._body_schema = self.DeclareAbstractInputPort(
            "body_schema", AbstractValue.Make(BodySchema())
        )

        self._grid_index = self.DeclareDiscreteState(
            self.initial_probability().ravel()
        )
        book = np.zeros(_BOOK_SIZE)
        book[_OBSERVATION_TIME] = _NO_TIME
        book[_UPDATE_TIME] = _NO_TIME
        book[_REACH] = self._bare_reach_m
        self._book_index = self.DeclareDiscreteState(book)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=config.update_period_s, offset_sec=0.0,
            update=self._update,
        )
        self.DeclareAbstractOutputPort(
            "likelihood",
            lambda: AbstractValue.Make(Likelihood()),
            self._calc_likelihood,
            prerequisites_of_calc={self.all_state_ticket()},
        )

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
        return (
            context.get_discrete_state(self._grid_index)
            .get_value()
            .reshape(self._grid.shape)
            .copy()
        )

    def _normalize(self, p: np.ndarray) -> np.ndarray:
        return normalized(
            p, self._support, self._outside, self._parameters.floor
        )

    def _read_inputs(self, context, book: np.ndarray) -> _Inputs:
        contact = self._contact.Eval(context)
        hand = np.asarray(self._hand_state.Eval(context))
        schema = self._body_schema.Eval(context)
        pose = hand[:3]
        polygon_G = schema.tool_polygon_G
        if (
            not schema.assimilated
            or polygon_G is None
            or len(polygon_G) < _MIN_POLYGON_VERTICES
        ):
            polygon_G = None
        return _Inputs(
            contact=contact,
            observations=self._observations.Eval(context),
            schema=schema,
            pose=pose,
            polygon_G=polygon_G,
            polygon_W=None
            if polygon_G is None
            else transform_polygon(polygon_G, pose),
            point=None
            if contact.chosen_W is None
            else np.asarray(contact.chosen_W, dtype=float)[:2],
            was_in_contact=book[_WAS_IN_CONTACT] > _FLAG_SET,
            in_contact=bool(contact.in_contact),
            new_count=contact.contact_count > book[_CONTACT_COUNT],
        )

    def _sweep(self, p, book, inputs: _Inputs) -> np.ndarray:
        """Action history: the tool moved freely since the last update."""
        if (
            inputs.polygon_G is not None
            and book[_HAVE_PREVIOUS] > _FLAG_SET
            and not inputs.in_contact
            and not inputs.was_in_contact
            and not inputs.new_count
        ):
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
            self._grid,
            point,
            self._radius_m,
            polygon_W=None if on_arm else inputs.polygon_W,
            push_direction_W=skin_push(inputs.contact) if on_arm else None,
            radial_sigma_m=params.contact_radial_sigma_m,
            along_sigma_m=params.contact_along_sigma_m,
        )
        book[_LAST_POINT] = point
        return p

    def _release(self, p, book, inputs: _Inputs) -> np.ndarray:
        """Release: the contact that ended pushed the target."""
        released = not inputs.in_contact and (
            inputs.was_in_contact or inputs.new_count
        )
        if not released or inputs.point is None:
            return p
        contact, point = inputs.contact, inputs.point
        u = push_direction(contact, inputs.polygon_W, point)
        if not inputs.was_in_contact:
            # A short poke between two updates: its point and push only.
            p = p * contact_likelihood(
                self._grid,
                point,
                self._radius_m,
                push_direction_W=u,
                radial_sigma_m=self._parameters.contact_radial_sigma_m,
                along_sigma_m=self._parameters.contact_along_sigma_m,
            )
            book[_ONSET_POINT] = point
            book[_LAST_POINT] = point
        if u is None:
            return p
        recall = predict(
            self._memory, contact.impulse_W, contact.torque_impulse_Nms
        )
        # The push already followed while in contact.
        tracked = max(
            0.0, float((book[_LAST_POINT] - book[_ONSET_POINT]) @ u)
        )
        return push_convolve(
            self._normalize(p),
            self._grid,
            u,
            max(0.0, recall.mean_m - tracked),
            recall.sigma_m,
            recall.lateral_sigma_m,
        )

    def _camera(self, p, book, inputs: _Inputs) -> np.ndarray:
        """Camera: a new frame, the target seen in it or not."""
        observations = inputs.observations
        new_frame = (
            observations.time_s >= 0.0
            and not observations.frame_dropped
            and observations.time_s != book[_OBSERVATION_TIME]
        )
        if not new_frame:
            return p
        params = self._parameters
        target = find_target(
            observations,
            inputs.schema,
            self._memory.target_color,
            self._radius_m,
            params.color_tolerance,
        )
        if target is None:
            p = np.where(self._visible, p * params.camera_miss_probability, p)
        else:
            p = p * seen_target_likelihood(
                self._grid, target, self._radius_m, params
            )
        book[_OBSERVATION_TIME] = observations.time_s
        return p

    def _close_book(self, book, inputs: _Inputs, time_s: float) -> None:
        book[_PREVIOUS_POSE] = inputs.pose
        book[_HAVE_PREVIOUS] = 1.0
        book[_WAS_IN_CONTACT] = 1.0 if inputs.in_contact else 0.0
        book[_CONTACT_COUNT] = max(
            book[_CONTACT_COUNT], inputs.contact.contact_count
        )
        book[_UPDATE_TIME] = time_s
        book[_REACH] = tool_reach_m(inputs.schema, self._bare_reach_m)

    def _update(self, context, discrete_state):
        p = self.probability(context)
        book = context.get_discrete_state(self._book_index).get_value().copy()
        inputs = self._read_inputs(context, book)
        p = self._sweep(p, book, inputs)
        p = self._contact_update(p, book, inputs)
        p = self._release(p, book, inputs)
        p = self._camera(p, book, inputs)
        p = self._normalize(p)
        self._close_book(book, inputs, context.get_time())
        discrete_state.get_mutable_vector(self._grid_index).SetFromVector(
            p.ravel()
        )
        discrete_state.get_mutable_vector(self._book_index).SetFromVector(book)

    def _calc_likelihood(self, context, output):
        # State only (the reach is stored at each update), so that the
        # output has no direct feedthrough.
        book = context.get_discrete_state(self._book_index).get_value()
        output.set_value(
            summarize(
                self.probability(context),
                self._grid,
                float(book[_REACH]),
                float(book[_UPDATE_TIME]),
            )
        )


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
    system = builder.AddSystem(
        VisualHapticMemory(memory, config=config, **kwargs)
    )
    system.set_name("visual_haptic_memory")
    builder.Connect(contact_port, system.GetInputPort("contact"))
    builder.Connect(observations_port, system.GetInputPort("observations"))
    builder.Connect(hand_state_port, system.GetInputPort("hand_state"))
    builder.Connect(body_schema_port, system.GetInputPort("body_schema"))
    return system
