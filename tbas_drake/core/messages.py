"""The small typed values carried by the diagram's abstract ports.

Vector ports (documented here so every module agrees):
- `arm_state`: [q1, q2, q3, v1, v2, v3] from the joint encoders.
- `wrist_wrench`: [τx, τy, τz, fx, fy, fz], the wrench the hand applies to the
  tool at Go, expressed in G (Drake's SpatialForce order), noise included.
- `hand_state`: HAND_STATE_SIZE numbers, X_WG as (x, y, φ), V_WG as
  (ẋ, ẏ, φ̇), A_WG as (ẍ, ÿ, φ̈); see HandKinematics.
- `desired_state`: [q_d (3), v_d (3), vdot_d (3)].
"""

from dataclasses import dataclass, field

import numpy as np

HAND_STATE_SIZE = 9
DESIRED_STATE_SIZE = 9


@dataclass
class ObservedObject:
    """One object the camera segmented in a frame."""

    id: int  # stable across frames (tracked by colour)
    color: tuple[float, float, float]  # mean RGB in [0, 1]
    center_W: np.ndarray  # (2,) in the working plane
    axis_angle_rad: float  # principal axis angle in W, in (-π/2, π/2]
    contour_W: np.ndarray  # (n, 2) outline in the working plane
    area_m2: float = 0.0
    is_self: bool = False  # the arm's own links, known from the encoders


@dataclass
class Observations:
    time_s: float = -1.0
    objects: list[ObservedObject] = field(default_factory=list)
    frame_dropped: bool = False


@dataclass
class Contingency:
    time_s: float = -1.0
    object_ids: list[int] = field(default_factory=list)
    correlations: list[float] = field(default_factory=list)
    tool_id: int = -1  # -1 while no object is judged to be the tool
    detected_at_s: float | None = None


@dataclass
class InertiaEstimate:
    """Identified tool inertia: mass, centre of mass p_GoGcm_G (x, y) and the
    moment of inertia about z at the centre of mass, with the covariance of
    the least-squares parameters [m, m·cx, m·cy, Izz about Go]."""

    valid: bool = False
    mass_kg: float = 0.0
    com_G: np.ndarray = field(default_factory=lambda: np.zeros(2))
    izz_com_kgm2: float = 0.0
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((4, 4)))
    num_samples: int = 0
    condition_number: float = float("nan")
    # The identified constant wrist-sensor bias [τ; f] in G (zero where the
    # estimator's bias model does not estimate it), and whether the swing is
    # over and the estimate frozen.
    wrench_bias: np.ndarray = field(default_factory=lambda: np.zeros(6))
    final: bool = False


@dataclass
class BodySchema:
    """The body representation, a list of polygons: the bare arm's links (in
    their link frames) plus the assimilated tool (in G)."""

    link_polygons_L: list[np.ndarray] = field(default_factory=list)
    tool_polygon_G: np.ndarray | None = None  # (n, 2), counter-clockwise
    tool_id: int = -1
    inertia: InertiaEstimate | None = None
    assimilated: bool = False


@dataclass
class ContactEstimate:
    time_s: float = -1.0
    in_contact: bool = False
    on_arm: bool = False  # felt by the tactile skin rather than the tool
    force_W: np.ndarray = field(default_factory=lambda: np.zeros(2))
    torque_z_Nm: float = 0.0
    line_point_W: np.ndarray | None = None
    line_direction_W: np.ndarray | None = None
    candidates_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    chosen_W: np.ndarray | None = None
    face_index: int = -1
    impulse_W: np.ndarray = field(default_factory=lambda: np.zeros(2))
    torque_impulse_Nms: float = 0.0
    onset_s: float | None = None
    contact_count: int = 0  # contacts completed so far


@dataclass
class Likelihood:
    time_s: float = -1.0
    origin_W: np.ndarray = field(default_factory=lambda: np.zeros(2))
    cell_m: float = 0.01
    probability: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    most_likely_W: np.ndarray | None = None
    entropy_bits: float = 0.0
    mass_within_reach: float = 0.0


@dataclass
class TactileContacts:
    """What the skin on the arm's links feels."""

    time_s: float = -1.0
    link_indices: list[int] = field(default_factory=list)
    points_W: list[np.ndarray] = field(default_factory=list)
    normal_forces_N: list[float] = field(default_factory=list)
    # The skin's outward normal (x, y in W) where it is touched: the way it
    # pushes what touches it.
    normals_W: list[np.ndarray] = field(default_factory=list)


@dataclass(frozen=True)
class Experience:
    """One blow the visual-haptic memory felt (a contact that ended) and,
    once the robot located the target again, what the blow did to it: the
    memory learns from these while the robot acts. Times are the contact's
    onset and end; `start_W` where the target was when touched; the recall
    (mean and σ of the displacement along the push) is what the memory
    predicted at the release; `observed_displacement_m` (along the push) is
    None until the camera or a later touch locates the target."""

    t_onset_s: float
    t_release_s: float
    start_W: np.ndarray
    impulse_W: np.ndarray
    torque_impulse_Nms: float
    predicted_displacement_m: float
    predicted_sigma_m: float
    observed_displacement_m: float | None = None
    observed_t_s: float | None = None
