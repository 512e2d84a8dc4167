"""Measurement noise on the states fed to the controllers.

The block takes the twelve plant states and returns them with additive
zero-mean Gaussian noise, one standard deviation per group (position,
angle, velocity, angular rate), each sample held for ``hold_time``
(band-limited white noise, as in [3]), deterministic for a seed. When
disabled (or every standard deviation is 0) it passes the states through
unchanged, bit for bit.
"""
from __future__ import annotations

import math
from array import array

import numpy as np

from controllers.block import LawBlock

from ..signals import MEASURED, STATES

__all__ = ["MeasurementNoise"]
_GROUP = ("position",) * 3 + ("angle",) * 3 + ("velocity",) * 3 + ("rate",) * 3


def measurement_noise(c, s, t, x, y, z, phi, theta, psi, vx, vy, vz, p, q, r):
    """The law of :class:`MeasurementNoise`: the held sample of each state added."""
    start_time, hold_time, n_hold, table = c
    k = 12 * (int((t - start_time) / hold_time + 1e-9) % n_hold)
    return (x + table[k], y + table[k + 1], z + table[k + 2],
            phi + table[k + 3], theta + table[k + 4], psi + table[k + 5],
            vx + table[k + 6], vy + table[k + 7], vz + table[k + 8],
            p + table[k + 9], q + table[k + 10], r + table[k + 11])


def no_noise(c, s, t, x, y, z, phi, theta, psi, vx, vy, vz, p, q, r):
    """The law of a disabled :class:`MeasurementNoise`: the states unchanged."""
    return (x, y, z, phi, theta, psi, vx, vy, vz, p, q, r)


class MeasurementNoise(LawBlock):
    """Inputs: the twelve states; outputs: the same with ``_meas`` appended."""

    inputs = STATES
    outputs = MEASURED

    def __init__(self, enabled: bool = False, std_position: float = 1e-3,
                 std_angle: float = 1e-3, std_velocity: float = 1e-3, std_rate: float = 1e-3,
                 hold_time: float = 0.01, seed: int = 0, start_time: float = 0.0,
                 duration: float = 60.0):
        std = {"position": std_position, "angle": std_angle,
               "velocity": std_velocity, "rate": std_rate}
        for name, v in std.items():
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"std_{name} must be >= 0, got {v!r}")
        if not (hold_time > 0 and math.isfinite(hold_time)):
            raise ValueError(f"hold_time must be > 0, got {hold_time!r}")
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.enabled = bool(enabled) and any(v > 0 for v in std.values())
        self.hold_time = float(hold_time)
        self.start_time = float(start_time)
        sigma = np.array([std[g] for g in _GROUP])
        n_hold = int(math.ceil(duration / self.hold_time)) + 2
        rng = np.random.default_rng(seed)
        table = rng.standard_normal(size=(n_hold, 12)) * sigma
        self.law = measurement_noise if self.enabled else no_noise
        self.bind((self.start_time, self.hold_time, n_hold, array("d", table.ravel().tolist())))
