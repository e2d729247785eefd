"""InertiaEstimator: the tool's mass, centre of gravity and moment of inertia
from the wrist wrench and the hand's kinematics during the swing (the paper's
Sec. II-E), by linear least squares on the tool's Newton–Euler equations.

Frames: W is the world (z up, gravity g = 9.81 m/s² along −Wz); G is the grip
frame (origin Go at the grip point, x along the hand, Gz = Wz). The tool's
parameters are θ = [m, m·cx, m·cy, Izz about Go], with p_GoGcm_G = (cx, cy).

The wrench the hand applies on the tool at Go, in G, is linear in θ:

    τx = g·(m cy)                       fx = m ax − ω²(m cx) − α(m cy)
    τy = −g·(m cx)                      fy = m ay + α(m cx) − ω²(m cy)
    τz = ay(m cx) − ax(m cy) + α Izz_Go fz = g·m

with (ax, ay) the acceleration of Go expressed in G, ω = φ̇, α = φ̈. With a
constant sensor bias b (6, in G) the reading is w = Y(t) θ + b + noise.

Identifiability of the bias. The in-plane components (τz, fx, fy) carry no
gravity (G's z is W's z), so their bias is what they read at rest and is
separable from the dynamics whatever the tool. The out-of-plane components
(τx, τy, fz) read the constant g·(m cy, −m cx, m) + b at rest and throughout
the swing (the hand only turns about z), so their bias is separable from
m·g and m·g·c only through θ identified by the in-plane dynamics, which
throws away the very precise gravity rows. Hence the bias models:
"in_plane" (estimate the in-plane bias; the out-of-plane channels are taken
as tared before the tool was grasped), "full" (estimate all six; the gravity
rows then only yield the out-of-plane bias, and m, c come from the dynamics
alone), "none", and "auto" (default): "in_plane" unless a likelihood-ratio
test on the residuals (χ² with 3 degrees of freedom, threshold
AUTO_CHI2_THRESHOLD) shows the gravity rows to be inconsistent with the
dynamics, i.e. an out-of-plane bias, in which case "full".

Timing. In the discrete plant the wrench reported at t is the weld's reaction
over the step t − h → t, evaluated by Drake at the configuration and
velocity of t − h with v̇ = (v(t) − v(t − h))/h. Given the encoders
(`arm_state`) the estimator rebuilds exactly those kinematics from the
bare-arm model; the regressor then matches the noise-free wrench to machine
precision. From `hand_state` alone (A_WG = (V_WG(t) − V_WG(t − h))/h) the
best alignment is the whole hand state at t; the remaining mismatch of the
centripetal terms, O(h), leaves parameter errors of a few 1e-4.

The regressor is noise-free (exact encoders), so ordinary least squares on
the raw 1 kHz samples, weighted by the sensor's noise σ, is the best linear
unbiased estimator: no filter, no total least squares is needed (filtering
the wrench and the regressor through the same filter would leave the
estimate unchanged up to the lost bandwidth).

State: the augmented normal matrix [A w]ᵀ[A w] of the weighted rows (11×11),
the previous encoder sample and a sample count; never the history.
"""

import copy
from dataclasses import dataclass
import functools
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from tbas_drake.core.arm_model import NUM_JOINTS, ArmModel
from tbas_drake.core.messages import HAND_STATE_SIZE, InertiaEstimate

GRAVITY_M_S2 = 9.81
NUM_PARAMETERS = 4  # [m, m cx, m cy, Izz about Go]
NUM_WRENCH = 6  # [τx, τy, τz, fx, fy, fz]
NUM_UNKNOWNS = NUM_PARAMETERS + NUM_WRENCH  # parameters + bias
IN_PLANE = np.array([False, False, True, True, True, False])
BIAS_MODELS = ("auto", "in_plane", "full", "none")
# χ²(3) exceeds this with probability ~1e-6 when there is no out-of-plane
# bias.
AUTO_CHI2_THRESHOLD = 30.0


# ---------------------------------------------------------------------------
# Pure functions.


def parameters_from_mass_properties(
    mass_kg: float, com_G, izz_com_kgm2: float
) -> np.ndarray:
    """θ = [m, m cx, m cy, Izz about Go] (parallel-axis theorem)."""
    cx, cy = float(com_G[0]), float(com_G[1])
    return np.array(
        [
            mass_kg,
            mass_kg * cx,
            mass_kg * cy,
            izz_com_kgm2 + mass_kg * (cx * cx + cy * cy),
        ]
    )


def mass_properties_from_parameters(theta) -> tuple[float, np.ndarray, float]:
    """(m, p_GoGcm_G (2,), Izz about Gcm) from θ; m must be non-zero."""
    m = float(theta[0])
    com = np.array([theta[1], theta[2]], dtype=float) / m
    return m, com, float(theta[3] - m * com @ com)


def physical_violation(mass_kg: float, izz_com_kgm2: float) -> str | None:
    """Why an estimate cannot be a physical planar tool, or None."""
    if not np.isfinite(mass_kg) or mass_kg <= 0:
        return f"mass {mass_kg:.4g} kg is not positive"
    if not np.isfinite(izz_com_kgm2) or izz_com_kgm2 <= 0:
        return (
            f"moment of inertia about the COG {izz_com_kgm2:.4g} kg m² "
            "is not positive"
        )
    return None


def tool_regressor(
    phi: float,
    omega: float,
    alpha: float,
    a_WGo_W,
    gravity: float = GRAVITY_M_S2,
) -> np.ndarray:
    """Y (6, 4) with [τ; f]_G = Y θ for a tool at Go whose grip frame has
    angle `phi`, angular velocity `omega`, angular acceleration `alpha` about
    z and linear acceleration `a_WGo_W` (2,) in W."""
    c, s = np.cos(phi), np.sin(phi)
    ax = c * a_WGo_W[0] + s * a_WGo_W[1]  # R_WGᵀ a, in G
    ay = -s * a_WGo_W[0] + c * a_WGo_W[1]
    w2 = omega * omega
    g = gravity
    return np.array(
        [
            [0.0, 0.0, g, 0.0],
            [0.0, -g, 0.0, 0.0],
            [0.0, ay, -ax, alpha],
            [ax, -w2, -alpha, 0.0],
            [ay, alpha, -w2, 0.0],
            [g, 0.0, 0.0, 0.0],
        ]
    )


def mean_start_weight(samples: int) -> float:
    """Where the plant steps that one sensor reading averages start, on
    average, as a fraction of the way from the previous reading to this
    one: (samples − 1) / (2 samples), 0 for a single step."""
    return (samples - 1) / (2.0 * samples)


def step_kinematics(
    arm: ArmModel, x_previous, x_now, period_s: float, samples: int = 1
) -> tuple[float, float, float, np.ndarray]:
    """(φ, ω, α, a_WGo_W) of G over the sensor period previous → now, paired
    with the wrench averaged over its `samples` plant steps. The discrete
    plant evaluates each step at the configuration and velocity where the
    step starts, with v̇ = Δv/h; over the period, v̇ = (v_now −
    v_previous)/period, and the steps' start states average to the
    previous sample moved (samples − 1)/(2 samples) of the way to now
    (exactly the previous sample for one step)."""
    n = NUM_JOINTS
    # Plain floats: this runs at the sensor rate during the swing.
    previous = [float(x) for x in x_previous[: 2 * n]]
    now_x = [float(x) for x in x_now[: 2 * n]]
    now = now_x[n:]
    v_previous = previous[n:]
    w = mean_start_weight(samples)
    start = [p + w * (c - p) for p, c in zip(previous, now_x)]
    q0, v0 = start[:n], start[n:]
    vdot = [(now[i] - v_previous[i]) / period_s for i in range(n)]
    a = arm.hand_acceleration(q0, v0, vdot)
    return float(sum(q0)), float(sum(v0)), float(a[2]), a[:2]


def hand_state_kinematics(hand_state) -> tuple[float, float, float, np.ndarray]:
    """(φ, ω, α, a_WGo_W) read from hand_state at the wrench's time."""
    h = np.asarray(hand_state)
    return float(h[2]), float(h[5]), float(h[8]), h[6:8].copy()


def wrench_sigma(force_sigma_N: float, torque_sigma_Nm: float) -> np.ndarray:
    return np.array([torque_sigma_Nm] * 3 + [force_sigma_N] * 3, float)


def weighted_rows(regressor: np.ndarray, wrench, sigma) -> np.ndarray:
    """The sample's rows [Y, I₆, w] / σ (6, 11): parameters, bias, data."""
    sigma = np.asarray(sigma, float)[:, None]
    return (
        np.hstack(
            [regressor, np.eye(NUM_WRENCH), np.asarray(wrench, float)[:, None]]
        )
        / sigma
    )


def active_unknowns(bias_model: str) -> np.ndarray:
    """Boolean mask over [θ (4), b (6)] of what is estimated."""
    if bias_model not in BIAS_MODELS:
        raise ValueError(
            f"bias_model must be one of {BIAS_MODELS}, got {bias_model!r}"
        )
    bias = {
        "in_plane": IN_PLANE,
        "auto": IN_PLANE,
        "full": np.ones(NUM_WRENCH, bool),
        "none": np.zeros(NUM_WRENCH, bool),
    }[bias_model]
    return np.concatenate([np.ones(NUM_PARAMETERS, bool), bias])


@dataclass
class Solution:
    theta: np.ndarray  # (4,)
    bias: np.ndarray  # (6,) in G, zeros where not estimated
    covariance: np.ndarray  # (4, 4) of θ
    condition_number: float  # of the column-scaled weighted regressor
    residual_variance: float  # a-posteriori variance factor s²
    residual_sum_of_squares: float
    bias_model: str  # the model used ("auto" resolved)


def solve_normal_equations(
    gram: np.ndarray, num_samples: int, *, bias_model: str = "auto"
) -> Solution | None:
    """Least squares from the augmented normal matrix [A w]ᵀ[A w]; None
    when the active columns are rank deficient."""
    if bias_model == "auto":
        partial = solve_normal_equations(
            gram, num_samples, bias_model="in_plane"
        )
        full = solve_normal_equations(gram, num_samples, bias_model="full")
        if partial is None or full is None:
            return partial
        # The rows are weighted by the sensor's datasheet σ, so the noise
        # variance factor is at least 1 (noise off: the test is on model
        # error alone, judged against the datasheet noise).
        statistic = (
            partial.residual_sum_of_squares - full.residual_sum_of_squares
        ) / max(full.residual_variance, 1.0)
        return full if statistic > AUTO_CHI2_THRESHOLD else partial
    mask = active_unknowns(bias_model)
    idx = np.flatnonzero(mask)
    AtA = gram[np.ix_(idx, idx)]
    Atw = gram[idx, -1]
    diagonal = np.diag(AtA)
    if num_samples == 0 or np.any(diagonal <= 0):
        return None
    scale = 1.0 / np.sqrt(diagonal)
    scaled = AtA * scale[:, None] * scale[None, :]
    eigenvalues = np.linalg.eigvalsh(scaled)
    if eigenvalues[0] <= eigenvalues[-1] * 1e-14:
        return None
    condition = float(np.sqrt(eigenvalues[-1] / eigenvalues[0]))
    inverse = scale[:, None] * np.linalg.inv(scaled) * scale[None, :]
    x = inverse @ Atw
    rss = float(gram[-1, -1] - 2 * x @ Atw + x @ AtA @ x)
    dof = NUM_WRENCH * num_samples - len(idx)
    s2 = max(rss, 0.0) / dof if dof > 0 else float("nan")
    full = np.zeros(NUM_UNKNOWNS)
    full[idx] = x
    return Solution(
        theta=full[:NUM_PARAMETERS],
        bias=full[NUM_PARAMETERS:],
        covariance=s2 * inverse[:NUM_PARAMETERS, :NUM_PARAMETERS],
        condition_number=condition,
        residual_variance=s2,
        residual_sum_of_squares=max(rss, 0.0),
        bias_model=bias_model,
    )


def make_estimate(
    gram: np.ndarray,
    num_samples: int,
    *,
    bias_model: str = "auto",
    max_condition_number: float = 1e6,
    final: bool = False,
) -> tuple[InertiaEstimate, str | None]:
    """The InertiaEstimate for the accumulated normal equations, and why it
    is not valid (None when it is)."""
    estimate = InertiaEstimate(num_samples=int(num_samples))
    estimate.final = final
    solution = solve_normal_equations(gram, num_samples, bias_model=bias_model)
    if solution is None:
        return estimate, "not enough excitation yet (rank deficient)"
    estimate.condition_number = solution.condition_number
    estimate.covariance = solution.covariance
    estimate.wrench_bias = solution.bias
    m = float(solution.theta[0])
    if m <= 0 or not np.isfinite(m):
        return estimate, physical_violation(m, 1.0)
    m, com, izz = mass_properties_from_parameters(solution.theta)
    estimate.mass_kg, estimate.com_G, estimate.izz_com_kgm2 = m, com, izz
    reason = physical_violation(m, izz)
    if reason is None and solution.condition_number > max_condition_number:
        reason = (
            f"regressor condition number "
            f"{solution.condition_number:.3g} exceeds "
            f"{max_condition_number:.3g}"
        )
    estimate.valid = reason is None
    return estimate, reason


@functools.lru_cache(maxsize=4)
def _cached_estimate(
    gram_bytes: bytes,
    num_samples: int,
    bias_model: str,
    max_condition_number: float,
    final: bool,
) -> tuple[InertiaEstimate, str | None]:
    """make_estimate memoised on the normal equations' bytes (the caller
    copies the estimate it returns)."""
    gram = np.frombuffer(gram_bytes, dtype=float)
    size = int(round(math.sqrt(gram.size)))
    return make_estimate(
        gram.reshape(size, size).copy(),
        num_samples,
        bias_model=bias_model,
        max_condition_number=max_condition_number,
        final=final,
    )


def relative_errors(
    estimate: InertiaEstimate, mass_kg: float, com_G, izz_com_kgm2: float
) -> dict:
    """The record's rel_error (docs/design.md): mass,
    |c_est − c_true| / |c_true|, izz."""
    com_true = np.asarray(com_G, float)[:2]
    return {
        "mass": abs(estimate.mass_kg - mass_kg) / mass_kg,
        "com": float(
            np.linalg.norm(np.asarray(estimate.com_G) - com_true)
            / np.linalg.norm(com_true)
        ),
        "izz": abs(estimate.izz_com_kgm2 - izz_com_kgm2) / izz_com_kgm2,
    }


def inertia_record(estimate: InertiaEstimate | None, truth) -> dict:
    """The episode record's `inertia` entry; `truth` is a
    tools.MassProperties (or None)."""
    record = {"estimate": None, "truth": None, "rel_error": None}
    if truth is not None:
        record["truth"] = {
            "mass_kg": float(truth.mass_kg),
            "com_G": [float(c) for c in truth.com_G[:2]],
            "izz_com_kgm2": float(truth.izz_com_kgm2),
        }
    if estimate is not None and estimate.valid:
        record["estimate"] = {
            "mass_kg": float(estimate.mass_kg),
            "com_G": [float(c) for c in estimate.com_G],
            "izz_com_kgm2": float(estimate.izz_com_kgm2),
        }
        if truth is not None:
            record["rel_error"] = relative_errors(
                estimate, truth.mass_kg, truth.com_G, truth.izz_com_kgm2
            )
    return record


# ---------------------------------------------------------------------------
# The system.


class InertiaEstimator(LeafSystem):
    """Identifies the tool's inertia from the swing, by least squares on the
    tool's Newton–Euler equations in G (see the module docstring).

    Every `period_s` between `start_s` and `end_s` it adds one sample (six
    weighted rows) to the normal equations in its discrete state; after
    `end_s` the estimate is frozen and marked final. With `arm_state`
    connected the kinematics are rebuilt from the encoders as the discrete
    plant steps, over the `samples_per_period` plant steps whose wrenches
    the wrist sensor averages; otherwise they come from `hand_state`.

    .. pydrake_system::

        name: InertiaEstimator
        input_ports:
        - wrist_wrench
        - hand_state
        - arm_state (optional)
        output_ports:
        - inertia
    """

    def __init__(
        self,
        arm_model: ArmModel | None = None,
        *,
        period_s: float = 1e-3,
        samples_per_period: int = 1,
        start_s: float = 0.0,
        end_s: float = float("inf"),
        force_sigma_N: float = 0.05,
        torque_sigma_Nm: float = 0.005,
        bias_model: str = "auto",
        max_condition_number: float = 1e6,
        gravity: float = GRAVITY_M_S2,
    ):
        super().__init__()
        active_unknowns(bias_model)  # validates
        self._arm = arm_model or ArmModel()
        self._period_s = float(period_s)
        self._samples = int(samples_per_period)
        self._start_s, self._end_s = float(start_s), float(end_s)
        # A sensor σ of 0 (noise off) still needs a finite weight.
        self._sigma = np.maximum(
            wrench_sigma(force_sigma_N, torque_sigma_Nm), 1e-6
        )
        self._sigma_column = self._sigma[:, None]
        self._identity = np.eye(NUM_WRENCH)
        self._bias_model = bias_model
        self._max_condition = float(max_condition_number)
        self._gravity = float(gravity)

        self._wrench = self.DeclareVectorInputPort("wrist_wrench", NUM_WRENCH)
        self._hand_state = self.DeclareVectorInputPort(
            "hand_state", HAND_STATE_SIZE
        )
        self._arm_state = self.DeclareVectorInputPort(
            "arm_state", 2 * NUM_JOINTS
        )
        size = NUM_UNKNOWNS + 1
        self._gram = self.DeclareDiscreteState(size * size)
        # [time of the previous sample (−inf: none), its q (3), v (3)].
        previous = np.concatenate([[-np.inf], np.zeros(2 * NUM_JOINTS)])
        self._previous = self.DeclareDiscreteState(previous)
        self._count = self.DeclareDiscreteState(1)
        # Unrestricted, so that it reads the encoders and the wrist sensor
        # before the plant's step, like the other haptic modules: the
        # sensor's window then ends with the step that led to the state.
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=self._period_s, offset_sec=0.0, update=self._update
        )
        # The same update on demand (ExecuteForcedEvents), for tests that
        # feed samples by hand.
        self.DeclareForcedUnrestrictedUpdateEvent(self._update)
        self.DeclareAbstractOutputPort(
            "inertia",
            lambda: AbstractValue.Make(InertiaEstimate()),
            self._calc_inertia,
            prerequisites_of_calc={self.all_state_ticket()},
        )

    @property
    def end_s(self) -> float:
        return self._end_s

    @property
    def bias_model(self) -> str:
        return self._bias_model

    def _kinematics(self, context, previous, arm_state):
        """(φ, ω, α, a_WGo_W) paired with the wrench read now, or None.
        `arm_state` is the encoders' reading (None when not connected)."""
        if arm_state is not None:
            if not np.isfinite(previous[0]):
                return None
            return step_kinematics(
                self._arm, previous[1:], arm_state, self._period_s,
                self._samples,
            )
        return hand_state_kinematics(self._hand_state.Eval(context))

    def _update(self, context, state):
        discrete_state = state.get_mutable_discrete_state()
        t = context.get_time()
        if t > self._end_s + 1.5 * self._period_s:
            # Past the swing nothing is sampled again. The update just after
            # end_s still changed the state, so every later evaluation of
            # `inertia` happens after end_s and reads final = True.
            return EventStatus.DidNothing()
        previous = context.get_discrete_state(self._previous).get_value()
        arm_state = (
            self._arm_state.Eval(context)
            if self._arm_state.HasValue(context)
            else None
        )
        sampling = (
            self._start_s <= t <= self._end_s + 1e-9
            # The sampled reaction port reads zero before the first
            # plant step, and a step needs a previous sample.
            and t - previous[0] > 0.5 * self._period_s
        )
        if sampling:
            kinematics = self._kinematics(context, previous, arm_state)
            if kinematics is not None:
                Y = tool_regressor(*kinematics, gravity=self._gravity)
                # weighted_rows(Y, w, σ), filled in place (1 kHz).
                rows = np.empty((NUM_WRENCH, NUM_UNKNOWNS + 1))
                rows[:, :NUM_PARAMETERS] = Y
                rows[:, NUM_PARAMETERS:NUM_UNKNOWNS] = self._identity
                rows[:, NUM_UNKNOWNS] = self._wrench.Eval(context)
                rows /= self._sigma_column
                gram = discrete_state.get_mutable_value(self._gram)
                gram += (rows.T @ rows).ravel()
                discrete_state.get_mutable_value(self._count)[0] += 1
        stored = discrete_state.get_mutable_value(self._previous)
        stored[0] = t
        if arm_state is not None:
            stored[1:] = arm_state

    def normal_equations(self, context) -> tuple[np.ndarray, int]:
        """The accumulated [A w]ᵀ[A w] (11, 11) and the sample count."""
        size = NUM_UNKNOWNS + 1
        gram = context.get_discrete_state(self._gram).get_value()
        count = context.get_discrete_state(self._count).get_value()[0]
        return gram.reshape(size, size).copy(), int(count)

    def estimate(self, context) -> tuple[InertiaEstimate, str | None]:
        """The current estimate and why it is invalid (None if valid)."""
        gram = context.get_discrete_state(self._gram).get_value()
        count = context.get_discrete_state(self._count).get_value()[0]
        # The output is evaluated at the camera rate while the state changes
        # at 1 kHz (and, past the swing, not at all): the two least-squares
        # solves run once per distinct set of normal equations.
        estimate, reason = _cached_estimate(
            gram.tobytes(),
            int(count),
            self._bias_model,
            self._max_condition,
            context.get_time() > self._end_s,
        )
        return copy.deepcopy(estimate), reason

    def solution(self, context) -> Solution | None:
        """The least-squares solution behind the estimate (which bias model
        "auto" chose, residual variance), or None while rank deficient."""
        gram, count = self.normal_equations(context)
        return solve_normal_equations(gram, count, bias_model=self._bias_model)

    def _calc_inertia(self, context, output):
        output.set_value(self.estimate(context)[0])


def AddInertiaEstimator(
    builder,
    *,
    wrist_wrench_port,
    hand_state_port,
    arm_state_port=None,
    arm_model: ArmModel | None = None,
    **options,
) -> InertiaEstimator:
    """Adds an InertiaEstimator fed by the wrist sensor and hand kinematics
    (and the encoders, if `arm_state_port` is given). `options` go to the
    constructor: period_s, samples_per_period (plant steps the wrist sensor
    averages into one reading), start_s, end_s, force_sigma_N, torque_sigma_Nm,
    bias_model, max_condition_number."""
    estimator = builder.AddSystem(InertiaEstimator(arm_model, **options))
    estimator.set_name("inertia_estimator")
    builder.Connect(wrist_wrench_port, estimator.GetInputPort("wrist_wrench"))
    builder.Connect(hand_state_port, estimator.GetInputPort("hand_state"))
    if arm_state_port is not None:
        builder.Connect(arm_state_port, estimator.GetInputPort("arm_state"))
    return estimator
