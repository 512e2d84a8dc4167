"""The ``[sensors]`` and ``[estimator]`` tables checked: every bound the
sensor blocks and the EKF need, a ConfigError naming the key otherwise
(``cosim.config`` calls :func:`check_estimation` on load, ``cosim.scenario``
:func:`check_samples` when it builds the sensors)."""
from __future__ import annotations

import math

from ..checks import ConfigError
from ..schema import MAX_HELD_SAMPLES
from .ekf import MAX_CLONES, clones_needed
from .grades import GRADES

__all__ = ["check_estimation", "check_samples"]

_RATES = ("imu_rate", "position_rate", "baro_rate", "yaw_rate")
_POSITIVE = _RATES + ("bias_time", "position_std", "baro_std", "yaw_std")
_NON_NEGATIVE = ("gyro_noise_density", "gyro_bias_instability", "gyro_bias_initial",
                 "gyro_scale_factor", "accel_noise_density", "accel_bias_instability",
                 "accel_bias_initial", "accel_scale_factor", "position_latency",
                 "position_dropout")


def check_estimation(sensors: dict, estimator: dict, scenarios: dict) -> None:
    """``[sensors]`` (rates, noise figures, the dropout probability, the
    seed), ``[estimator]``
    (the initial standard deviations, >= 0), and no scenario with both
    sensors and measurement noise (the controllers see one or the other;
    ``[noise] enabled`` leaves the scenarios with sensors alone)."""
    for name, table in scenarios.items():
        if table["sensors"] and table["noise"]:
            raise ConfigError(f"scenarios.{name}.noise", True, "a scenario with sensors has no "
                              "measurement noise block: set one of noise and sensors false")
    for name in _POSITIVE:
        if not (sensors[name] > 0 and math.isfinite(sensors[name])):
            raise ConfigError(f"sensors.{name}", sensors[name], "must be finite and > 0")
    for name in _NON_NEGATIVE:
        if not (sensors[name] >= 0 and math.isfinite(sensors[name])):
            raise ConfigError(f"sensors.{name}", sensors[name], "must be finite and >= 0")
    if not sensors["position_dropout"] < 1:
        raise ConfigError("sensors.position_dropout", sensors["position_dropout"],
                          "must be < 1 (a probability; 1 would lose every fix)")
    if sensors["grade"] not in ("", *GRADES):
        raise ConfigError("sensors.grade", sensors["grade"],
                          f"is not a grade (known: {', '.join(GRADES)}; \"\": the keys as given)")
    if sensors["seed"] < -1:
        raise ConfigError("sensors.seed", sensors["seed"],
                          "must be >= 0, or -1 (derived from simulation.seed)")
    for name, value in estimator.items():
        if not (value >= 0 and math.isfinite(value)):
            raise ConfigError(f"estimator.{name}", value, "must be finite and >= 0")


def check_samples(sensors: dict, sim: dict, duration: float) -> None:
    """The fix's latency is a whole number of controller steps, at most
    ``MAX_CLONES`` - 1 fix periods (the EKF's clones of the position), and the
    sensors' tables over ``duration`` (s) stay within ``MAX_HELD_SAMPLES``
    samples each (checked when a scenario with sensors is built: a run of
    the other scenarios, with any step and length, builds none)."""
    dt = sim["step"] * sim["controller_period"]
    steps = sensors["position_latency"] / dt
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
        raise ConfigError("sensors.position_latency", sensors["position_latency"],
                          f"must be a whole number of controller steps of {dt:g} s")
    clones = clones_needed(sensors["position_latency"], sensors["position_rate"])
    if clones > MAX_CLONES:
        raise ConfigError("sensors.position_latency", sensors["position_latency"],
                          f"needs {clones} clones of the position in the EKF at "
                          f"position_rate {sensors['position_rate']:g} Hz; at most {MAX_CLONES} "
                          f"(a latency of at most {MAX_CLONES - 1} fix periods)")
    for name in _RATES:
        if duration * sensors[name] > MAX_HELD_SAMPLES:
            raise ConfigError(f"sensors.{name}", sensors[name],
                              f"gives {duration * sensors[name]:.3g} samples over "
                              f"{duration:.6g} s; at most {MAX_HELD_SAMPLES:.0e}")
