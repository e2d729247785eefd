"""The tool's predicted wrench and the residual (Sec. II-D): what the hand
would apply with nothing touching the tool, and what is left of the wrist
reading once that is taken off.

Frames: W is the world, G the grip frame (origin Go at the grip point, x
along the hand, z up = W's z). Planar vectors are (x, y); a planar wrench is
(f_x, f_y, τ_z). R_WG is the rotation by the hand angle φ.

Signs. The wrist sensor reports W_hand, the wrench the hand applies ON the
tool at Go, expressed in G. The tool's equations of motion are
    W_hand + W_contact + W_gravity = d/dt(momentum about Go) =: W_inertial,
so the wrench the touched object applies to the tool is
    W_contact = (W_inertial − W_gravity) − W_hand = W_predicted − W_hand,
where W_predicted is what the hand would have to apply with no contact. The
solver works throughout with the opposite, the *residual*
    W_residual = W_hand − W_predicted = −W_contact,
which is the wrench the tool applies to the touched object, referred to Go
and expressed in G: a force f and a moment τ = p × f about Go, p being the
contact point.

The hand. The sensor is the wrist weld behind the hand, so W_hand there also
moves the hand itself: the predicted wrench is the tool's and the hand's
together (the hand's inertia from the robot's own arm model,
ArmParameters.hand), the two bodies summed as one rigid body at G.
"""

from dataclasses import dataclass
import functools
import math
import struct

import numpy as np

from tbas_drake.core.arm_model import PlanarBody
from tbas_drake.core.messages import InertiaEstimate
from tbas_drake.core.planar import cross2, perp, rotation
from tbas_drake.sensation.contact.config import ContactLineSolverConfig
from tbas_drake.sensation.inertia_least_squares import (
    GRAVITY_M_S2,
    body_parameters,
    mass_properties_from_parameters,
    mean_start_weight,
    parameters_from_mass_properties,
)

# Distinct tool inertias whose sum with the hand is kept: the estimate
# changes during the swing only, and the step needs the sum at 100 Hz.
_CACHED_INERTIAS = 256


@dataclass(frozen=True)
class ToolInertia:
    """Identified tool inertia: mass, p_GoGcm_G (x, y), Izz about Gcm, and an
    optional constant sensor offset [τx τy τz fx fy fz] (the estimator's
    InertiaEstimate.wrench_bias) to subtract from the measurement."""

    mass_kg: float
    com_G: np.ndarray
    izz_com_kgm2: float
    wrench_offset_G: np.ndarray | None = None

    @staticmethod
    def from_estimate(estimate: InertiaEstimate | None) -> "ToolInertia | None":
        if estimate is None or not estimate.valid:
            return None
        offset = getattr(estimate, "wrench_bias", None)
        if offset is not None:
            offset = np.asarray(offset, dtype=float).reshape(6)
        return ToolInertia(
            float(estimate.mass_kg),
            np.asarray(estimate.com_G, dtype=float)[:2].copy(),
            float(estimate.izz_com_kgm2),
            offset,
        )


def with_hand(mass_kg: float, com_G, izz_com_kgm2: float,
              hand: PlanarBody | None
              ) -> tuple[float, tuple[float, float], float]:
    """(mass, centre of mass in G, Izz about it) of the tool and `hand`
    together (their parameters θ add); the tool's own without a hand."""
    if hand is None:
        return mass_kg, (float(com_G[0]), float(com_G[1])), izz_com_kgm2
    # Keyed on the bits (0.0 and -0.0, or NaNs, are distinct keys).
    key = struct.pack("<4d", mass_kg, com_G[0], com_G[1], izz_com_kgm2)
    return _with_hand_of_key(key, hand)


@functools.lru_cache(maxsize=_CACHED_INERTIAS)
def _with_hand_of_key(key: bytes, hand: PlanarBody):
    mass_kg, cx, cy, izz_com_kgm2 = struct.unpack("<4d", key)
    theta = parameters_from_mass_properties(
        mass_kg, (cx, cy), izz_com_kgm2) + body_parameters(hand)
    mass, com, izz = mass_properties_from_parameters(theta)
    return mass, (float(com[0]), float(com[1])), izz


def predicted_wrench_floats(
    mass, cx, cy, izz, phi, omega, alpha, ax_W, ay_W, gravity=GRAVITY_M_S2
) -> tuple[float, float, float, float, float, float]:
    """predicted_tool_wrench_G in plain floats, without the offset (the
    step runs at the sensor rate, and numpy costs more than this math on
    2-vectors; the two agree to rounding, numpy's matrix product fusing some
    multiply-adds)."""
    c, s = math.cos(phi), math.sin(phi)
    # a_Go in G: R_GW a_WGo_W.
    a_x = c * ax_W + s * ay_W
    a_y = -s * ax_W + c * ay_W
    # Acceleration of the centre of mass, in G (c fixed in G): a_Go +
    # α ẑ × c − ω² c.
    w2 = omega * omega
    f_x = mass * (a_x - alpha * cy - w2 * cx)
    f_y = mass * (a_y + alpha * cx - w2 * cy)
    tau_z = izz * alpha + (cx * f_y - cy * f_x)
    weight = mass * gravity
    # Moment of the hand's vertical support about Go: c × (0, 0, m g).
    return (cy * weight, -cx * weight, tau_z, f_x, f_y, weight)


def predicted_tool_wrench_G(
    inertia: ToolInertia, hand_state: np.ndarray, gravity: float = GRAVITY_M_S2,
    hand: PlanarBody | None = None,
) -> np.ndarray:
    """The wrench [τx τy τz fx fy fz] the hand must apply on the tool at Go,
    in G, to move it as `hand_state` says with nothing touching it: the
    tool's inertial wrench minus its weight (a flat tool symmetric about G's
    xy plane, so its products of inertia Ixz, Iyz vanish); with `hand`, the
    wrist's: the tool's and the hand's together. The solver's step uses
    predicted_wrench_floats, the same formulas in plain floats (equal to
    rounding)."""
    x = np.asarray(hand_state, dtype=float)
    phi, omega, alpha = x[2], x[5], x[8]
    R_GW = rotation(phi).T
    m, com, izz = with_hand(inertia.mass_kg, inertia.com_G,
                            inertia.izz_com_kgm2, hand)
    c = np.asarray(com)
    a_Go_G = R_GW @ x[6:8]
    # Acceleration of the centre of mass, expressed in G (c fixed in G).
    a_com_G = a_Go_G + alpha * perp(c) - omega**2 * c
    f = m * a_com_G
    tau_z = izz * alpha + cross2(c, f)
    weight = m * gravity
    # Moment of the hand's vertical support about Go: c × (0, 0, m g).
    wrench = np.array(
        [c[1] * weight, -c[0] * weight, tau_z, f[0], f[1], weight]
    )
    if inertia.wrench_offset_G is not None:
        wrench = wrench + inertia.wrench_offset_G
    return wrench


def residual_wrench_G(
    measured_G: np.ndarray, inertia: ToolInertia, hand_state: np.ndarray,
    hand: PlanarBody | None = None,
) -> tuple[np.ndarray, float]:
    """(f (2,), τ_z): the planar wrench the tool applies to whatever it
    touches, referred to Go, in G (measured minus predicted, the `hand`'s
    own part too when given)."""
    residual = np.asarray(measured_G, dtype=float) - predicted_tool_wrench_G(
        inertia, hand_state, hand=hand
    )
    return residual[3:5].copy(), float(residual[2])


def differentiated_hand_state(
    hand_state: np.ndarray,
    previous_velocity: tuple[float, float, float] | None,
    config: ContactLineSolverConfig,
) -> tuple[list[float], tuple[float, float, float]]:
    """(hand_state as plain floats, its velocity V_WG): with
    `config.differentiate_velocity` the acceleration is the backward
    difference of the velocity over the period (zero at the first
    reading)."""
    dt = config.period_s
    x = np.asarray(hand_state, dtype=float).tolist()
    velocity = (x[3], x[4], x[5])
    if config.differentiate_velocity:
        if previous_velocity is None:
            x[6] = x[7] = x[8] = 0.0
        else:
            x[6] = (x[3] - previous_velocity[0]) / dt
            x[7] = (x[4] - previous_velocity[1]) / dt
            x[8] = (x[5] - previous_velocity[2]) / dt
    return x, velocity


def residual_floats(
    wrench_G: np.ndarray,
    x: list[float],
    previous_velocity: tuple[float, float, float] | None,
    inertia: InertiaEstimate | None,
    config: ContactLineSolverConfig,
    hand: PlanarBody | None = None,
) -> tuple[float, float, float] | None:
    """The residual (f_x, f_y, τ_z) in plain floats, from the wrist reading
    and hand_state `x` (differentiated_hand_state's); None without a valid
    inertia. The tool's wrench (with `hand`'s, the wrist's) is predicted at
    the mean pose and rate of the plant steps the reading averages."""
    if inertia is None or not inertia.valid:
        return None
    dt = config.period_s
    mass, (cx, cy), izz = with_hand(
        float(inertia.mass_kg), np.asarray(inertia.com_G, dtype=float)[:2],
        float(inertia.izz_com_kgm2), hand)
    phi, omega = x[2], x[5]
    if config.differentiate_velocity and previous_velocity is not None:
        # The steps the wrench averages start, on average, this far from
        # the previous reading toward now (φ back by the trapezoid rule).
        w = mean_start_weight(config.samples_per_period)
        phi_previous = phi - 0.5 * dt * (previous_velocity[2] + omega)
        phi = phi_previous + w * (phi - phi_previous)
        omega = previous_velocity[2] + w * (omega - previous_velocity[2])
    predicted = predicted_wrench_floats(
        mass,
        cx,
        cy,
        izz,
        phi,
        omega,
        x[8],
        x[6],
        x[7],
    )
    w = np.asarray(wrench_G, dtype=float).tolist()
    offset = getattr(inertia, "wrench_bias", None)
    if offset is None:
        return (
            w[3] - predicted[3],
            w[4] - predicted[4],
            w[2] - predicted[2],
        )
    offset = np.asarray(offset, dtype=float).reshape(6).tolist()
    return (
        w[3] - (predicted[3] + offset[3]),
        w[4] - (predicted[4] + offset[4]),
        w[2] - (predicted[2] + offset[2]),
    )
