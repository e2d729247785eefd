"""The associative memory's model and its recall (data and pure functions).

A body sliding with Coulomb friction after an impulse J travels about
J² / (2 m² μ g); the memory does not assume m or μ, it holds

    s ~ N(ŝ, σ²),  ŝ = a·|J|²,
    σ² = (σ0 + slope·ŝ)² + ŝ²·var(ln a)

(s: the displacement along the push). σ0 + slope·ŝ is the spread of a
blow: σ0 the part that does not grow with it (where the camera locates the
target), slope the part that does (how the blow lands, friction); var(ln a)
is the gain's own (relative) uncertainty. All are learned from the residuals
(memory_learning.py), with no floor but MIN_SPREAD_M. Across the push the
displacement is ~ N(0, lateral σ²).

The torque impulse is not used: the contact torque about Go is J times a
lever arm that depends on where on the tool the contact was, not on the
target, so it would tie the memory to the tool it was learned with.
"""

from dataclasses import dataclass, field
import math

import numpy as np

# The columns of the learning samples kept in the memory.
POKE_COLUMNS = ("Jx_Ns", "Jy_Ns", "T_Nms", "dx_m", "dy_m")
# The only floor on a spread: a numerical one, keeping σ > 0 (for the
# weights of the fits and the file's validation); a micrometre is far below
# anything the camera or the contact solver resolves.
MIN_SPREAD_M = 1e-6


class MemoryFitError(ValueError):
    """Pokes that cannot be fitted (too few of them carry an impulse)."""


@dataclass(frozen=True)
class Poke:
    """One learning sample: the impulse the contact solver measured (only
    its line matters here, not its sign), the torque impulse (kept, not
    used), and the target's displacement, in W; and how well the two
    places the displacement is measured between are known (σ of the
    displacement they give, beyond the memory's own σ0: 0 for `tbas
    learn`'s camera, whose error σ0 holds; more for a blow located by
    touch while acting)."""

    impulse_W: np.ndarray  # (2,) N·s
    torque_impulse_Nms: float
    displacement_W: np.ndarray  # (2,) m
    location_sigma_m: float = 0.0


@dataclass(frozen=True)
class DisplacementPrediction:
    """The memory's recall: displacement along the push ~ N(mean, σ²),
    truncated at 0, and across it ~ N(0, lateral σ²)."""

    mean_m: float
    sigma_m: float
    lateral_sigma_m: float


@dataclass(frozen=True)
class SpreadStatistics:
    """What the spread was learned from, so that learning can go on: the
    normal equations of the spread's line θ = (σ0, slope) before the
    small-sample factor (information Σ k·w·z zᵀ and moments Σ k·w·z·e,
    z = (1, ŝ), e a residual's σ estimate, w = 1/σ² its least squares
    weight, k the share a poke still has after forgetting), the pokes'
    total share Σ k, and the across-push residuals Σ k·c²."""

    information: np.ndarray = field(
        default_factory=lambda: np.zeros((2, 2))
    )
    moments: np.ndarray = field(default_factory=lambda: np.zeros(2))
    weight: float = 0.0
    lateral_sum_m2: float = 0.0


@dataclass
class AssociativeMemory:
    """s = a·|J|², σ² = (σ0 + slope·s)² + s²·var(ln a); see the module
    docstring. The memory also keeps what the robot learned about the
    object it poked: its radius and colour (the camera tracks objects by
    colour)."""

    a_m_per_N2s2: float
    gain_log_variance: float = 0.0  # var(ln a): the gain's, relative
    sigma0_m: float = 0.005
    sigma_slope: float = 0.2
    lateral_sigma_m: float = 0.005
    statistics: SpreadStatistics = field(default_factory=SpreadStatistics)
    target_radius_m: float = 0.03
    target_color: tuple[float, float, float] | None = None
    tool: str = "unknown"
    num_pokes: int = 0
    online_updates: int = 0  # of the pokes, those learned while acting
    r_squared: float = float("nan")
    median_abs_error_m: float = float("nan")
    created_utc: str = ""
    code_version: str = ""
    # The learning samples, kept for plots and re-fits: rows of
    # POKE_COLUMNS [Jx, Jy, T, dx, dy].
    pokes: np.ndarray = field(
        default_factory=lambda: np.zeros((0, len(POKE_COLUMNS)))
    )


def poke_features(impulse_W, displacement_W=None):
    """(|J|², s, c): the squared impulse and, when a displacement is given,
    the displacement along the impulse's line (|d·Ĵ|, the push always moves
    the target away from the tool) and across it (signed)."""
    J = np.asarray(impulse_W, dtype=float)
    J2 = float(J @ J)
    if displacement_W is None:
        return J2, None, None
    d = np.asarray(displacement_W, dtype=float)
    if J2 <= 0.0:
        return J2, float(np.linalg.norm(d)), 0.0
    u = J / math.sqrt(J2)
    along = abs(float(d @ u))
    across = float(d[1] * u[0] - d[0] * u[1])
    return J2, along, across


def blow_sigma(memory: AssociativeMemory, mean_m: float) -> float:
    """σ0 + slope·ŝ: the spread of a blow about the true gain's prediction
    (without the gain's own uncertainty)."""
    return max(memory.sigma0_m + memory.sigma_slope * mean_m, MIN_SPREAD_M)


def predict(memory: AssociativeMemory, impulse_W) -> DisplacementPrediction:
    """The displacement distribution the memory recalls for an impulse."""
    J2, _, _ = poke_features(impulse_W)
    mean = memory.a_m_per_N2s2 * J2
    gain_part = mean**2 * memory.gain_log_variance
    variance = blow_sigma(memory, mean) ** 2 + gain_part
    return DisplacementPrediction(
        float(mean), math.sqrt(variance), float(memory.lateral_sigma_m)
    )


def poke_rows(pokes) -> list[Poke]:
    """Poke records (Poke or (impulse, torque impulse, displacement))."""
    out = []
    for record in pokes:
        if isinstance(record, Poke):
            out.append(record)
            continue
        impulse, torque, displacement = record
        out.append(Poke(
            np.asarray(impulse, float).reshape(2),
            float(torque),
            np.asarray(displacement, float).reshape(2),
        ))
    return out


def poke_row(poke: Poke) -> list[float]:
    """A Poke as a row of POKE_COLUMNS."""
    return [*poke.impulse_W, poke.torque_impulse_Nms, *poke.displacement_W]
