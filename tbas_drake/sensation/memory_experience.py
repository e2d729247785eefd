"""What the VisualHapticMemory learns from while the robot acts: the blows
it felt and where it found the target after them (data and pure functions;
the system keeps a LearningState in its Context).

- A blow: a contact that ended, felt by the tool (not the arm's skin), with
  an impulse, that lasted at most `max_blow_s` (onset to the update that saw
  it released) and whose contact point moved at most `max_blow_travel_m`
  while it lasted (the target was struck, not carried along). At its
  release an Experience is recorded: where the target was when touched
  (the onset's contact point plus one target radius along the push), the
  impulse, and the memory's recall at that moment.
- Located again: the camera sees the whole target (at least
  `min_seen_fraction` of its disc) at the same place, within
  `rest_tolerance_m`, in two consecutive frames both after the release
  (at rest); or a later touch begins (the target is one radius out from
  the contact point along the touch's normal). A location more than
  `max_across_m` across the push, or more than a radius behind where the
  blow found the target, is not this blow's target and is ignored.
- Then the Experience gets its observed displacement (along the push) and
  time, and the memory learns the poke (memory_learning.update_memory)
  unless it must not (`learn_online` off in the system's config).
Only the last blow waits to be located: a later touch locates it before
that touch's own blow is recorded.
"""

from dataclasses import dataclass, field, replace

import numpy as np

from tbas_drake.core.config_checks import (
    positive_fields,
    within,
    within_range,
)
from tbas_drake.core.messages import ContactEstimate, Experience
from tbas_drake.sensation.likelihood.evidence import push_direction, skin_push
from tbas_drake.sensation.likelihood.sweep import outward_normal_at
from tbas_drake.sensation.memory_learning import OnlineRule, update_memory
from tbas_drake.sensation.memory_model import (
    AssociativeMemory,
    DisplacementPrediction,
    Poke,
)


@dataclass
class MemoryLearningConfig:
    """The rules of the module docstring."""

    max_blow_s: float = 0.25
    max_blow_travel_m: float = 0.02
    rest_tolerance_m: float = 0.005
    min_seen_fraction: float = 0.9
    max_across_m: float = 0.06
    rule: OnlineRule = field(default_factory=OnlineRule)

    def problems(self) -> list[str]:
        found = positive_fields(self, "max_blow_s", "max_blow_travel_m",
                                "rest_tolerance_m", "max_across_m")
        found += within_range("min_seen_fraction", self.min_seen_fraction,
                              0.0, 1.0, high_included=True)
        found += within("rule", self.rule.problems())
        return found


@dataclass(frozen=True)
class LearningState:
    """The memory as learned so far, the blows felt, and what locating the
    last of them needs: its push direction while it waits (None once
    located, or with no blow), and the last frame's whole sighting of the
    target (None when that frame did not show it whole)."""

    memory: AssociativeMemory
    experiences: tuple[Experience, ...] = ()
    pending_push_W: np.ndarray | None = None
    sighting_W: np.ndarray | None = None
    sighting_t_s: float = -1.0


def is_blow(config: MemoryLearningConfig, *, on_arm: bool, onset_s: float,
            release_s: float, travel_m: float) -> bool:
    """The blow rule of the module docstring (the impulse checked by the
    caller)."""
    return (not on_arm and release_s - onset_s <= config.max_blow_s
            and travel_m <= config.max_blow_travel_m)


def record_blow(state: LearningState, *, t_onset_s: float,
                t_release_s: float, start_W, push_W, impulse_W,
                torque_impulse_Nms: float,
                recall: DisplacementPrediction) -> LearningState:
    """A blow's Experience appended; it waits to be located."""
    experience = Experience(
        t_onset_s=float(t_onset_s), t_release_s=float(t_release_s),
        start_W=np.asarray(start_W, float).copy(),
        impulse_W=np.asarray(impulse_W, float).copy(),
        torque_impulse_Nms=float(torque_impulse_Nms),
        predicted_displacement_m=recall.mean_m,
        predicted_sigma_m=recall.sigma_m)
    return replace(state, experiences=state.experiences + (experience,),
                   pending_push_W=np.asarray(push_W, float).copy())


def record_release(state: LearningState, config: MemoryLearningConfig,
                   contact: ContactEstimate, *, onset_point_W, last_point_W,
                   push_W, recall: DisplacementPrediction,
                   t_s: float) -> LearningState:
    """A contact seen released at `t_s` that pushed along `push_W`: its
    Experience recorded when it was a blow (its contact point from
    `onset_point_W` to `last_point_W` while it lasted)."""
    onset_s = t_s if contact.onset_s is None else contact.onset_s
    travel = float(np.linalg.norm(np.asarray(last_point_W, float)
                                  - np.asarray(onset_point_W, float)))
    if not is_blow(config, on_arm=contact.on_arm, onset_s=onset_s,
                   release_s=t_s, travel_m=travel):
        return state
    radius = state.memory.target_radius_m
    return record_blow(
        state, t_onset_s=onset_s, t_release_s=t_s,
        start_W=np.asarray(onset_point_W, float) + radius * push_W,
        push_W=push_W, impulse_W=contact.impulse_W,
        torque_impulse_Nms=contact.torque_impulse_Nms, recall=recall)


def touch_center(contact: ContactEstimate, polygon_W, point_W,
                 radius_m: float):
    """Where a touch at `point_W` finds the target: one radius out along
    the touch's normal (the tool face's outward normal, the skin's, or
    else the push's); None when none is known."""
    if contact.on_arm:
        normal = skin_push(contact)
    elif polygon_W is not None:
        normal = outward_normal_at(polygon_W, point_W)
    else:
        normal = push_direction(contact, None, point_W)
        normal = skin_push(contact) if normal is None else normal
    if normal is None:
        return None
    normal = np.asarray(normal, float)
    return np.asarray(point_W, float) + radius_m * normal / np.linalg.norm(
        normal)


def locate(state: LearningState, config: MemoryLearningConfig, center_W,
           t_s: float, *, location_sigma_m: float,
           learn: bool) -> LearningState:
    """The target found at `center_W` at `t_s`: the waiting blow gets its
    observed displacement and, with `learn`, the memory learns it (the
    displacement known to `location_sigma_m`, from where the blow found
    the target and where it was found again); a location that cannot be
    that blow's target (see the module docstring) changes nothing."""
    u = state.pending_push_W
    if u is None:
        return state
    experience = state.experiences[-1]
    radius = state.memory.target_radius_m
    offset = np.asarray(center_W, float) - experience.start_W
    along = float(offset @ u)
    across = float(u[0] * offset[1] - u[1] * offset[0])
    if along < -radius or abs(across) > config.max_across_m:
        return state
    located = replace(experience, observed_displacement_m=along,
                      observed_t_s=float(t_s))
    memory = state.memory
    if learn:
        normal = np.array([-u[1], u[0]])
        memory = update_memory(memory, Poke(
            np.linalg.norm(experience.impulse_W) * u,
            experience.torque_impulse_Nms,
            max(along, 0.0) * u + across * normal, location_sigma_m),
            config.rule)
    return replace(state, memory=memory,
                   experiences=state.experiences[:-1] + (located,),
                   pending_push_W=None)


def sighted(state: LearningState, config: MemoryLearningConfig, center_W,
            seen_fraction: float, t_s: float, *, location_sigma_m: float,
            learn: bool) -> LearningState:
    """A new camera frame: the target seen at `center_W` (None: not seen)
    with `seen_fraction` of its disc in view. Seen whole at the same place
    as in the frame before, both after the waiting blow's release: at rest
    there, which locates it (see `locate`)."""
    if center_W is None or seen_fraction < config.min_seen_fraction:
        return replace(state, sighting_W=None, sighting_t_s=float(t_s))
    center = np.asarray(center_W, float).copy()
    previous = state.sighting_W
    at_rest = (
        previous is not None
        and state.pending_push_W is not None
        and state.sighting_t_s > state.experiences[-1].t_release_s
        and float(np.linalg.norm(center - previous))
        <= config.rest_tolerance_m
    )
    state = replace(state, sighting_W=center, sighting_t_s=float(t_s))
    if at_rest:
        state = locate(state, config, center, t_s,
                       location_sigma_m=location_sigma_m, learn=learn)
    return state
