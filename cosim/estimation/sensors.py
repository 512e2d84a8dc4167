"""The sensors the estimator reads: an IMU, a position fix, a barometer, a yaw sensor.

Each is a law block that samples the plant's true outputs at its own rate
and holds the sample in between; a ``*_new`` output is 1.0 at the step a
new sample arrives (else 0.0). Every random number (white noise, the bias
random walk, the scale factors, the dropouts) is drawn from the block's
seed when the block is built, as ``cosim.sources.noise`` does, so the law
only reads a table: deterministic for a seed, the same in both engines and
in C.

- :class:`Imu`: body-frame gyro (``p q r``, rad/s) and accelerometer (the
  plant's specific force ``f_x f_y f_z``, m/s^2): measured = (1 + scale
  factor) true + bias + white noise, the bias a random walk from an initial
  offset. A white-noise density N (unit/sqrt(Hz)) sampled at ``rate`` has
  the standard deviation N sqrt(rate) per sample; the random walk's density
  is the bias instability over sqrt(``bias_time``) (the bias wanders by the
  bias instability in ``bias_time`` seconds).
- :class:`PositionSensor`: the position (GNSS, motion capture) at ``rate``
  with white noise, delivered ``latency`` seconds after it was taken, each
  sample lost with probability ``dropout``.
- :class:`Barometer` (altitude ``z``) and :class:`YawSensor` (``psi``,
  magnetometer or motion capture): a sample with white noise at ``rate``.
"""
from __future__ import annotations

import math
from array import array

import numpy as np

from controllers.block import LawBlock, compilable

__all__ = ["Imu", "PositionSensor", "Barometer", "YawSensor", "IMU_OUTPUTS", "POSITION_OUTPUTS"]

IMU_OUTPUTS = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z", "imu_new")
POSITION_OUTPUTS = ("pos_x", "pos_y", "pos_z", "pos_new")


def _number(name: str, value: float, low: float = 0.0, strict: bool = False) -> float:
    """``value`` as a float, finite and >= ``low`` (> with ``strict``), else a ValueError."""
    ok = isinstance(value, (int, float, np.floating)) and math.isfinite(value) and (
        value > low if strict else value >= low)
    if not ok:
        raise ValueError(f"{name} must be {'>' if strict else '>='} {low:g}, got {value!r}")
    return float(value)


def _rng(seed: int) -> np.random.Generator:
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.default_rng(int(seed))


def _samples(rate: float, duration: float) -> int:
    """Samples at ``rate`` (Hz) covering ``duration`` (s), and two more."""
    return int(math.ceil(_number("duration", duration, strict=True) * rate)) + 2


@compilable
def sample_index(t, start, period):
    """The index of the last sample at or before ``t`` (samples at start + k period)."""
    return int((t - start) / period + 1e-9)


def imu(c, s, t, p, q, r, f_x, f_y, f_z):
    """The law of :class:`Imu`: a sample at each sample instant, held in between."""
    start, period, n, kp, kq, kr, kx, ky, kz, table = c
    k = sample_index(t, start, period)
    if k == s[0]:
        return (s[1], s[2], s[3], s[4], s[5], s[6], 0.0)
    s[0] = k
    j = 6 * (k % n)  # the bias's row, then the white noise's, 6 n further
    w = j + 6 * n
    s[1] = kp * p + table[j] + table[w]
    s[2] = kq * q + table[j + 1] + table[w + 1]
    s[3] = kr * r + table[j + 2] + table[w + 2]
    s[4] = kx * f_x + table[j + 3] + table[w + 3]
    s[5] = ky * f_y + table[j + 4] + table[w + 4]
    s[6] = kz * f_z + table[j + 5] + table[w + 5]
    return (s[1], s[2], s[3], s[4], s[5], s[6], 1.0)


def position_sensor(c, s, t, x, y, z):
    """The law of :class:`PositionSensor`: the truth of ``latency`` ago (a ring
    of the last steps' positions in the state), its noise added, or nothing new
    when the sample is lost."""
    start, period, latency, n, delay, dropout, table = c
    w = 5 + 3 * (int(s[4]) % (delay + 1))
    s[w], s[w + 1], s[w + 2] = x, y, z
    old = 5 + 3 * ((int(s[4]) + 1) % (delay + 1))  # written delay steps ago
    s[4] += 1.0
    k = sample_index(t - latency, start, period)
    if t - latency < start - 1e-9 or k == s[0]:
        return (s[1], s[2], s[3], 0.0)
    s[0] = k
    j = 4 * (k % n)
    if table[j + 3] < dropout:
        return (s[1], s[2], s[3], 0.0)
    s[1], s[2], s[3] = s[old] + table[j], s[old + 1] + table[j + 1], s[old + 2] + table[j + 2]
    return (s[1], s[2], s[3], 1.0)


def scalar_sensor(c, s, t, value):
    """The law of :class:`ScalarSensor`: a sample with its noise at each sample
    instant, held in between."""
    start, period, n, table = c
    k = sample_index(t, start, period)
    if k == s[0]:
        return (s[1], 0.0)
    s[0] = k
    s[1] = value + table[k % n]
    return (s[1], 1.0)


class Imu(LawBlock):
    """A 3-axis gyro and accelerometer in the body frame.

    Parameters
    ----------
    rate : sample rate (Hz)
    gyro_noise_density : rad/s/sqrt(Hz); accel_noise_density : m/s^2/sqrt(Hz)
    gyro_bias_instability : rad/s; accel_bias_instability : m/s^2 (the bias's
        random walk wanders by this much in ``bias_time``)
    gyro_bias_initial, accel_bias_initial : standard deviation of the bias at
        the start (rad/s, m/s^2), drawn per axis
    gyro_scale_factor, accel_scale_factor : standard deviation of the
        per-axis scale-factor error (fraction), drawn once
    bias_time : s, > 0
    seed, start_time (s), duration (s): the tables cover ``duration`` from
        ``start_time``
    """

    inputs = ("p", "q", "r", "f_x", "f_y", "f_z")
    outputs = IMU_OUTPUTS

    def __init__(self, rate: float = 1000.0, gyro_noise_density: float = 8.73e-5,
                 accel_noise_density: float = 3.92e-3, gyro_bias_instability: float = 2.09e-5,
                 accel_bias_instability: float = 1e-3, gyro_bias_initial: float = 1.7e-3,
                 accel_bias_initial: float = 0.05, gyro_scale_factor: float = 0.005,
                 accel_scale_factor: float = 0.005, bias_time: float = 100.0, seed: int = 0,
                 start_time: float = 0.0, duration: float = 60.0):
        rate = _number("rate", rate, strict=True)
        bias_time = _number("bias_time", bias_time, strict=True)
        g = [_number(n, v) for n, v in (("gyro_noise_density", gyro_noise_density),
                                        ("gyro_bias_instability", gyro_bias_instability),
                                        ("gyro_bias_initial", gyro_bias_initial),
                                        ("gyro_scale_factor", gyro_scale_factor))]
        a = [_number(n, v) for n, v in (("accel_noise_density", accel_noise_density),
                                        ("accel_bias_instability", accel_bias_instability),
                                        ("accel_bias_initial", accel_bias_initial),
                                        ("accel_scale_factor", accel_scale_factor))]
        rng, n = _rng(seed), _samples(rate, duration)
        white, walk, initial, scale = (np.repeat([g[i], a[i]], 3) for i in range(4))
        self.scale_factors = tuple(float(v) for v in 1.0 + scale * rng.standard_normal(6))
        # the table: the bias (n x 6), then the white noise (n x 6), each drawn
        # in place (the walk's steps first, where the noise goes: no temporaries)
        # in the memory of the array the law reads (no copy)
        held = array("d", [0.0]) * (12 * n)
        bias, noise = np.frombuffer(held).reshape(2, n, 6)
        rng.standard_normal((n, 6), out=noise)
        np.cumsum(np.divide(np.multiply(noise, walk, out=noise), math.sqrt(bias_time * rate),
                            out=noise), 0, out=noise)
        initial = initial * rng.standard_normal(6)
        np.add(initial, 0.0, out=bias[0])
        np.add(initial, noise[:-1], out=bias[1:])  # the walk from its initial value
        self.bias = bias  # rad/s and m/s^2 per sample: what the estimator should find
        rng.standard_normal((n, 6), out=noise)
        np.multiply(np.multiply(noise, white, out=noise), math.sqrt(rate), out=noise)
        self.rate = rate
        self.bind((float(start_time), 1.0 / rate, n, *self.scale_factors, held),
                  [-1.0] + [0.0] * 6)

    law = staticmethod(imu)


class PositionSensor(LawBlock):
    """The position with white noise, at a rate, delayed, with dropouts.

    Parameters
    ----------
    dt : the block's step (s): its latency is a whole number of steps
    rate : Hz; std : m, per axis; latency : s (a multiple of ``dt``, >= 0)
    dropout : probability that a sample is lost, in [0, 1)
    seed, start_time, duration : as :class:`Imu`
    """

    inputs = ("x", "y", "z")
    outputs = POSITION_OUTPUTS

    def __init__(self, dt: float, rate: float = 20.0, std: float = 0.01, latency: float = 0.05,
                 dropout: float = 0.02, seed: int = 0, start_time: float = 0.0,
                 duration: float = 60.0):
        dt = _number("dt", dt, strict=True)
        rate = _number("rate", rate, strict=True)
        std = _number("std", std)
        latency = _number("latency", latency)
        steps = round(latency / dt)
        if abs(steps * dt - latency) > 1e-9 * max(1.0, latency):
            raise ValueError(f"latency must be a multiple of the step {dt:g} s, got {latency!r}")
        if not (_number("dropout", dropout) < 1.0):
            raise ValueError(f"dropout must be < 1, got {dropout!r}")
        rng, n = _rng(seed), _samples(rate, duration)
        table = np.hstack([std * rng.standard_normal((n, 3)), rng.uniform(size=(n, 1))])
        self.latency, self.delay_steps = latency, int(steps)
        self.bind((float(start_time), 1.0 / rate, latency, n, int(steps), float(dropout),
                   array("d", table.ravel().tobytes())), [-1.0, 0.0, 0.0, 0.0, 0.0]
                  + [0.0] * (3 * (steps + 1)))

    law = staticmethod(position_sensor)


class ScalarSensor(LawBlock):
    """One quantity with white noise at a rate (the base of :class:`Barometer`
    and :class:`YawSensor`, which name the ports).

    Parameters
    ----------
    rate : Hz; std : the noise's standard deviation (the quantity's unit)
    seed, start_time, duration : as :class:`Imu`
    """

    def __init__(self, rate: float, std: float, seed: int = 0, start_time: float = 0.0,
                 duration: float = 60.0):
        rate = _number("rate", rate, strict=True)
        std = _number("std", std)
        rng, n = _rng(seed), _samples(rate, duration)
        table = std * rng.standard_normal(n)
        self.bind((float(start_time), 1.0 / rate, n, array("d", table.tobytes())), [-1.0, 0.0])

    law = staticmethod(scalar_sensor)


class Barometer(ScalarSensor):
    """Barometric altitude (m): ``z`` with noise (see :class:`ScalarSensor`)."""

    inputs = ("z",)
    outputs = ("baro_z", "baro_new")

    def __init__(self, rate: float = 50.0, std: float = 0.1, **kwargs):
        super().__init__(rate, std, **kwargs)


class YawSensor(ScalarSensor):
    """Yaw (rad, magnetometer or motion capture): ``psi`` with noise."""

    inputs = ("psi",)
    outputs = ("yaw", "yaw_new")

    def __init__(self, rate: float = 50.0, std: float = 0.02, **kwargs):
        super().__init__(rate, std, **kwargs)
