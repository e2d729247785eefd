"""The swing: a persistently exciting joint motion that shows the tool to
the camera and excites its inertia, well away from the blinder.

q(t) = q_home + s(t) Σ_k a_jk sin(2π f_jk (t − t0) + φ_jk), where s(t) is a
smooth ramp in and out (so the swing starts and ends at rest). Each joint
has its own incommensurate frequencies, so the hand's linear and angular
accelerations and velocities stay linearly independent over the swing.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from tbas_drake.core.arm_model import ArmModel

# Hand at (0.35, 0.25), pointing down-right (φ = -0.5 rad).
HOME_Q = np.array([1.53, -1.54, -0.49])

_AMPLITUDES = np.array([[0.22, 0.10], [0.30, 0.15], [0.42, 0.18]])
_FREQUENCIES_HZ = np.array([[0.43, 1.07], [0.61, 1.31], [0.83, 1.73]])
_PHASES = np.array([[0.0, 1.3], [0.7, 2.1], [1.9, 0.4]])
_RAMP_S = 0.6


@dataclass(frozen=True)
class Swing:
    rest_s: float = 0.5
    duration_s: float = 5.0
    home_q: tuple[float, float, float] = tuple(HOME_Q)

    @property
    def end_s(self) -> float:
        return self.rest_s + self.duration_s

    def _envelope(self, t: np.ndarray):
        """s(t), ṡ, s̈: a C² ramp in over _RAMP_S and out before the end."""
        tau = np.clip((t - self.rest_s) / _RAMP_S, 0.0, 1.0)
        tau_out = np.clip((self.end_s - t) / _RAMP_S, 0.0, 1.0)
        s_in = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        ds_in = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / _RAMP_S
        dds_in = (60 * tau - 180 * tau**2 + 120 * tau**3) / _RAMP_S**2
        s_out = 10 * tau_out**3 - 15 * tau_out**4 + 6 * tau_out**5
        ds_out = -(30 * tau_out**2 - 60 * tau_out**3
                   + 30 * tau_out**4) / _RAMP_S
        dds_out = (60 * tau_out - 180 * tau_out**2
                   + 120 * tau_out**3) / _RAMP_S**2
        s = s_in * s_out
        ds = ds_in * s_out + s_in * ds_out
        dds = dds_in * s_out + 2 * ds_in * ds_out + s_in * dds_out
        return s, ds, dds

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, v_d, v̇_d at times t (each (3, n))."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s, ds, dds = self._envelope(t)
        local = t - self.rest_s
        q = np.tile(np.asarray(self.home_q)[:, None], (1, len(t)))
        v = np.zeros_like(q)
        a = np.zeros_like(q)
        for j in range(3):
            w = 2 * np.pi * _FREQUENCIES_HZ[j][:, None]
            arg = w * local[None, :] + _PHASES[j][:, None]
            amp = _AMPLITUDES[j][:, None]
            g = (amp * np.sin(arg)).sum(0)
            dg = (amp * w * np.cos(arg)).sum(0)
            ddg = (-amp * w**2 * np.sin(arg)).sum(0)
            q[j] += s * g
            v[j] = ds * g + s * dg
            a[j] = dds * g + 2 * ds * dg + s * ddg
        return q, v, a

    def trajectory(self, sample_period_s: float = 0.01,
                   hold_s: float = 1.0) -> PiecewisePolynomial:
        """q_d(t) as a C¹ cubic Hermite spline through exact samples, then
        held at home for `hold_s`."""
        times = np.arange(0.0, self.end_s + hold_s + 1e-9, sample_period_s)
        q, v, _ = self.sample(times)
        return PiecewisePolynomial.CubicHermite(times, q, v)

    def hand_path(self, arm: ArmModel | None = None):
        """t -> the scripted hand pose (x, y, φ), for scenario scripting."""
        arm = arm or ArmModel()

        def pose(t: float) -> np.ndarray:
            q, _, _ = self.sample(t)
            return arm.hand_pose(q[:, 0])
        return pose
