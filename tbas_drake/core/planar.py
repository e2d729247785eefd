"""Planar geometry in the working plane: rotations, the 2-D cross product
and angles. One definition each, for every layer."""

import math

import numpy as np

_TWO_PI = 2.0 * np.pi


def rotation(angle: float) -> np.ndarray:
    """R(angle): the 2 × 2 rotation by `angle` about z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def cross2(a, b) -> float:
    """The z component of a × b for planar vectors."""
    return float(a[0] * b[1] - a[1] * b[0])


def perp(r: np.ndarray) -> np.ndarray:
    """ẑ × r: r turned a quarter turn counter-clockwise."""
    return np.array([-r[1], r[0]])


def unit(theta: float) -> np.ndarray:
    """The unit vector at angle `theta` from x."""
    return np.array([np.cos(theta), np.sin(theta)])


def wrap_angle(angle: float) -> float:
    """`angle` in (-π, π]."""
    return float(np.pi - np.mod(np.pi - angle, _TWO_PI))
