"""The configuration's schema: its tables, their defaults, types and bounds.

A configuration is a TOML file whose tables are described below (and in
``docs/cosim.md``). Every key has a default, and the defaults reproduce the
paper's experiment, so an empty file (or no file) is a valid configuration.

The tables:

``[simulation]``  start_time, stop_time, step (communication step, s), seed,
                  controller_period (controller sample period as a multiple of
                  the communication step), max_position_error (m, the
                  divergence bound of ``cosim.simulation.divergence``).
``[trajectory]``  kind = spiral | figure_eight | square | hover, and one
                  sub-table per kind with its parameters.
``[plant]``       FMU parameter overrides by FMU variable name.
``[controller]``  ``max_tilt``, ``signs``, and sub-tables ``model`` (the
                  controllers' copy of the physical parameters, for model
                  mismatch), ``attitude`` (AttitudeSMC gains), ``thrust``
                  (ThrustHSMC gains), ``reference_derivatives`` (keyword
                  arguments of ReferenceDerivatives), ``adaptive`` (the
                  adaptive thrust law's own parameters, not from the paper).
``[disturbance]`` the profile of the ``disturbed`` scenario.
``[payload]``     the payload schedule of the ``payload`` scenario.
``[mismatch]``    the ratios plant / controllers' model of the ``mismatch``
                  scenario.
``[noise]``       optional measurement noise on the states fed to the
                  controllers.
``[wind]``        the mean wind and Dryden turbulence of the scenarios with
                  wind.
``[sensors]``     the IMU, position, barometer and yaw sensors of the
                  scenarios with sensors (the ``estimated`` scenario;
                  docs/estimation.md).
``[estimator]``   the extended Kalman filter's initial uncertainty.
``[scenarios]``   every scenario, one table each (``[scenarios.<name>]``,
                  declared in :data:`SCENARIO_DEFAULTS`): its FMU parameter
                  overrides (``plant``, on top of ``[plant]``) and which
                  parts it has (``disturbance``, ``wind``, ``noise``,
                  ``payload``, ``mismatch``), each configured by the table
                  of that name.
``[compare]``     presets and scenarios of ``quadcosim compare``, its
                  robustness table (scenarios, altitude tolerance, settle time)
                  and the rows its runs' files keep (``record_every``, default
                  10: 100 Hz at the 1 ms step).
``[output]``      what a run's signals file keeps: ``signals`` (the names of
                  :data:`SIGNALS`, or ``["all"]``; ``time`` is always kept)
                  and ``record_every`` (every k-th row, of ``quadcosim run``).
``[fuzzy]``       the fuzzy rule bases (schema of
                  ``controllers.fuzzy.load_rule_bases``).
``[blocks]``      FMUs in place of controller blocks, one table each
                  (``[blocks.<name>]``: ``controller`` for the whole
                  controller side, or a block of ``cosim.diagram.CONTROLLERS``):
                  ``fmu`` (the file, relative to the configuration file),
                  ``map`` (port = "FMU variable"), ``presets`` (the presets
                  whose diagram gets it; default every one).
``[presets]``     one table per preset (``[presets.<name>]``, declared in
                  :data:`PRESET_DEFAULTS`), overrides for that preset only:
                  ``kp``, ``kd`` (the fixed-gain presets), ``attitude`` and
                  ``thrust`` (over ``[controller.attitude]`` and
                  ``[controller.thrust]``), ``fuzzy`` (the fuzzy presets: when
                  not empty, it replaces ``[fuzzy]``). A table of another
                  name with the one key ``policy = "file.npz"`` declares a
                  learned policy as a preset of that name (not from the
                  paper: ``controllers.policy``, ``cosim.diagram``).

The tables are data: :data:`DEFAULTS` (every key's default), :data:`TYPES`
(the type of every leaf), :data:`FREE_TABLES` (the tables whose names are
free or listed here), each scenario and preset declared once
(:data:`SCENARIO_DEFAULTS`, :data:`PRESET_DEFAULTS`) and the bounds a run
must keep (``MAX_*``). :func:`check_preset` and :func:`check_scenario` check
a name against them. The validation is ``cosim.config``'s, what a scenario
builds ``cosim.scenario``'s; this module imports nothing of ``cosim`` but
the ground floor (``cosim.checks``).
"""
from __future__ import annotations

import copy
import re
from typing import Any

from controllers.presets import PRESETS

from .checks import ConfigError

__all__ = [
    "DEFAULTS",
    "TYPES",
    "FREE_TABLES",
    "BLOCK_KEYS",
    "PRESET_NAMES",
    "SCENARIOS",
    "SCENARIO_PARTS",
    "PAPER_SCENARIOS",
    "SCENARIO_DEFAULTS",
    "PRESET_DEFAULTS",
    "FMU_PARAMETERS",
    "MODEL_PARAMETERS",
    "PLANT_MAXIMA",
    "ATTITUDE_GAINS",
    "THRUST_GAINS",
    "TRAJECTORY_KINDS",
    "SIGNALS",
    "ALL_SIGNALS",
    "POLICY_KEY",
    "POLICY_DESCRIPTION",
    "check_preset",
    "policy_presets",
    "check_scenario",
    "fuzzy_message",
]


#: The presets of ``controllers.presets.PRESETS`` (docs/architecture.md).
PRESET_NAMES = tuple(PRESETS)
#: The parts a scenario can have; each is configured by the table of its name:
#: ``disturbance`` (the profile on U1..U4), ``wind`` (mean wind and Dryden
#: turbulence), ``noise`` (measurement noise; on in every scenario with
#: ``[noise] enabled``), ``payload`` (the schedule of a load the controllers do
#: not know of), ``mismatch`` (the controllers' model copy lighter than the plant),
#: ``sensors`` (the controllers fly on the EKF's estimate from the ``[sensors]``:
#: no measurement noise block then).
SCENARIO_PARTS = ("disturbance", "wind", "noise", "payload", "mismatch", "sensors")
#: The realistic plant's drag (N s/m, docs/fmu.md): rotor drag 8.06428e-5 N s/m per
#: rad/s (RotorS' Iris) of four rotors at hover, 495.2 rad/s, horizontally; [3]'s
#: vertical drag.
REALISTIC_DRAG = {"drag_x": 0.16, "drag_y": 0.16, "drag_z": 6.354e-4}


def _scenario(plant: dict | None = None, *parts: str) -> dict[str, Any]:
    return {"plant": dict(plant or {}), **{p: p in parts for p in SCENARIO_PARTS}}


#: Every scenario, declared here and nowhere else: the defaults of its
#: ``[scenarios.<name>]`` table (docs/cosim.md, "Scenarios").
SCENARIO_DEFAULTS: dict[str, dict[str, Any]] = {
    # the paper's (Tables 4 and 5)
    "ideal": _scenario(),
    "disturbed": _scenario(None, "disturbance"),
    # beyond the paper: an unknown load (issue 13)
    "payload": _scenario(None, "payload"),
    "mismatch": _scenario(None, "mismatch"),
    # beyond the paper: the plant options and the wind (issue 14)
    "wind": _scenario(REALISTIC_DRAG, "wind"),
    "realistic": _scenario({"tau_motor": 0.02, "newton_euler": 1.0, **REALISTIC_DRAG},
                           "wind", "noise"),
    # beyond the paper: every controller on an EKF's estimate from sensors (issue 29)
    "estimated": _scenario(None, "disturbance", "sensors"),
}
SCENARIOS = tuple(SCENARIO_DEFAULTS)
#: the paper's two scenarios (Tables 4 and 5): its claim is checked on these
PAPER_SCENARIOS = ("ideal", "disturbed")
FMU_PARAMETERS = (
    "m g Ix Iy Iz l Ct Cd drag_x drag_y drag_z Omega_max h_internal "
    "x_0 y_0 z_0 phi_0 theta_0 psi_0 vx_0 vy_0 vz_0 phi_dot_0 theta_dot_0 psi_dot_0 "
    "payload_Ix payload_Iy payload_Iz tau_motor newton_euler Jr Omega_0"
).split()
MODEL_PARAMETERS = "m g Ix Iy Iz l Ct Cd drag_x drag_y drag_z Omega_max".split()
ATTITUDE_GAINS = ("c_phi", "c_theta", "c_psi", "K_phi", "K_theta", "K_psi")
THRUST_GAINS = ("c_x", "c_y", "c_z", "lambda1", "lambda2", "K", "eta", "U1_max", "denominator_min")
DERIVATIVE_FILTER = ("omega_f",)
ADAPTIVE_GAINS = ("omega_a", "zeta_a", "mass_min_ratio", "mass_max_ratio")
TRAJECTORY_KINDS = ("spiral", "figure_eight", "square", "hover")
#: Every column a run can record besides ``time`` (docs/cosim.md, "Recorded
#: signals"; which ones a run has, and their order, depend on its preset and
#: scenario): the names ``[output] signals`` chooses from.
SIGNALS = tuple("""
    x_ref y_ref z_ref vx_ref vy_ref vz_ref ax_ref ay_ref az_ref psi_ref psi_ref_dot psi_ref_ddot
    dU1 dU2 dU3 dU4
    x_meas y_meas z_meas phi_meas theta_meas psi_meas
    vx_meas vy_meas vz_meas phi_dot_meas theta_dot_meas psi_dot_meas
    kp_x kd_x e_x e_dot_x kp_y kd_y e_y e_dot_y
    phi_ref theta_ref phi_ref_dot phi_ref_ddot theta_ref_dot theta_ref_ddot
    U2_cmd U3_cmd U4_cmd s_phi s_theta s_psi U1_cmd S3 guarded
    Omega1 Omega2 Omega3 Omega4 saturated
    x y z phi theta psi vx vy vz phi_dot theta_dot psi_dot
    U1_applied U2_applied U3_applied U4_applied m_payload wind_x wind_y wind_z
    Omega1_actual Omega2_actual Omega3_actual Omega4_actual p q r m_hat sigma
    f_x f_y f_z gyro_x gyro_y gyro_z accel_x accel_y accel_z imu_new pos_x pos_y pos_z pos_new
    baro_z baro_new yaw yaw_new x_est y_est z_est phi_est theta_est psi_est
    vx_est vy_est vz_est phi_dot_est theta_dot_est psi_dot_est nis_position
""".split())
#: The keys of a ``[blocks.<name>]`` table (``fmu`` required; ``cosim.config`` checks them).
BLOCK_KEYS = ("fmu", "map", "presets")
#: ``[output] signals`` that keeps every recorded signal (the default).
ALL_SIGNALS = "all"


def _preset_table(name: str) -> dict[str, Any]:
    preset = PRESETS[name]
    own = {"kp": preset.kp, "kd": preset.kd} if preset.gains == "fixed" else {"fuzzy": {}}
    return {**own, "attitude": {}, "thrust": {}}


#: The defaults of every ``[presets.<name>]`` table: a fixed-gain preset's own
#: ``kp`` and ``kd`` (``controllers.presets.PRESETS``), a fuzzy preset's
#: ``fuzzy`` (empty: ``[fuzzy]``), and ``attitude`` and ``thrust`` (empty: the
#: ``[controller]`` tables).
PRESET_DEFAULTS: dict[str, dict[str, Any]] = {name: _preset_table(name) for name in PRESETS}

#: Most communication steps of a run: the recorder preallocates n_steps + 1
#: rows of about 70 float64 signals (1e7 rows: about 5.6 GB).
MAX_STEPS = 10_000_000
#: Most held samples of the disturbance and measurement-noise tables, which
#: are precomputed for the whole run: (duration + 1 s) / hold_time.
MAX_HELD_SAMPLES = 10_000_000
#: Most RK4 substeps of the FMU over a run, ceil(step / h_internal) per
#: communication step (about 0.25 us each in C: 1e9 is about 4 minutes).
MAX_SUBSTEPS = 1_000_000_000
#: The FMU's default RK4 substep ``h_internal`` (s, fmu/src/model.c).
H_INTERNAL_DEFAULT = 5e-4
#: Largest value of each physical plant parameter (SI units): far beyond any
#: multirotor (the paper's is 1.5 kg, 0.225 m), yet finite values such as
#: ``m = 1e308`` ran to a silent, meaningless result. The start values are
#: not bounded here: the FMU reports a state that becomes non-finite.
PLANT_MAXIMA = {
    "m": 1e4, "g": 1e3, "Ix": 1e4, "Iy": 1e4, "Iz": 1e4, "l": 1e2, "Ct": 1.0, "Cd": 1.0,
    "drag_x": 1e5, "drag_y": 1e5, "drag_z": 1e5, "Omega_max": 1e6, "h_internal": 1.0,
    "payload_Ix": 1e2, "payload_Iy": 1e2, "payload_Iz": 1e2, "tau_motor": 1e2, "Jr": 1e2,
    "Omega_0": 1e6,
}
#: Most sinusoids of the disturbance profile (four sines each, every step).
MAX_FREQUENCIES = 100
#: The communication step must exceed this fraction of the largest time, so
#: that the communication points t0 + k * step keep their precision.
TIME_RESOLUTION = 1e-9
#: Largest magnitude of a fuzzy universe (the paper's are within 10).
MAX_FUZZY_RANGE = 1e6
#: The low-altitude Dryden model's altitudes (m): 10 ft to 1000 ft.
WIND_ALTITUDES = (3.048, 304.8)
TURBULENCE = ("none", "light", "moderate", "severe")

#: The types of the leaves (:data:`TYPES`), as ``cosim.config`` checks them.
NUMBER = "number"
INTEGER = "integer"
BOOLEAN = "boolean"
STRING = "string"
LIST_OF_NUMBERS = "list of numbers"
LIST_OF_STRINGS = "list of strings"
POINTS = "list of [x, y, z] points"

# Schema: table -> key -> (type, default). Sub-tables are nested dicts.
DEFAULTS: dict[str, Any] = {
    "simulation": {
        "start_time": 0.0,
        "stop_time": 30.0,
        "step": 1e-3,
        "seed": 0,
        "controller_period": 1,
        "max_position_error": 10.0,
    },
    "trajectory": {
        "kind": "spiral",
        "spiral": {
            "radius": 1.0,
            "period": 10.0,
            "center": [0.0, -1.0],
            "phase": 0.0,
            "climb_rate": 0.5,
            "z_start": 0.0,
            "yaw": 0.5,
        },
        "figure_eight": {
            "amplitude_x": 1.0,
            "amplitude_y": 1.0,
            "period": 12.0,
            "center": [0.0, 0.0],
            "altitude": 1.0,
            "rise_time": 3.0,
            "yaw": 0.0,
        },
        "square": {
            "start": [0.0, 0.0, 0.0],
            "waypoints": [[0.0, 0.0, 1.0], [2.0, 0.0, 1.0], [2.0, 2.0, 1.0], [0.0, 2.0, 1.0]],
            "segment_time": 4.0,
            "yaw": 0.0,
        },
        "hover": {
            "position": [0.0, 0.0, 1.0],
            "yaw": 0.0,
        },
    },
    "plant": {},
    "controller": {
        "max_tilt": 0.0,
        "signs": "consistent",
        "model": {},
        "attitude": {},
        "thrust": {},
        "reference_derivatives": {},
        "adaptive": {},
    },
    "disturbance": {
        "amplitude": [1.0, 1e-3, 1e-3, 5e-4],
        "frequencies": [0.3, 0.8, 2.1],
        "noise_fraction": 0.3,
        "hold_time": 0.01,
        "start_time": 0.0,
        "seed": -1,
    },
    "noise": {
        "enabled": False,
        "std_position": 1e-3,
        "std_angle": 1e-3,
        "std_velocity": 1e-3,
        "std_rate": 1e-3,
        "hold_time": 0.01,
        "seed": -1,
    },
    "payload": {
        "times": [10.0, 20.0],
        "masses": [0.3, 0.0],
    },
    "mismatch": {
        "mass_ratio": 1.2,
        "inertia_ratio": 1.0,
    },
    "compare": {
        "presets": list(PRESET_NAMES),
        "scenarios": ["ideal", "disturbed", "wind", "realistic", "estimated"],
        "robustness": ["payload", "mismatch"],
        "altitude_tolerance": 0.05,
        "settle_time": 10.0,
        "record_every": 10,
    },
    "output": {
        "signals": [ALL_SIGNALS],
        "record_every": 1,
    },
    "fuzzy": {},
    "wind": {
        "mean": [5.0, 0.0, 0.0],
        "turbulence": "moderate",
        "altitude": 10.0,
        "airspeed": 0.0,
        "sample_time": 0.01,
        "seed": -1,
    },
    "sensors": {  # docs/estimation.md: each default's source
        "grade": "",
        "imu_rate": 1000.0,
        "gyro_noise_density": 8.7266e-5,
        "gyro_bias_instability": 2.0944e-5,
        "gyro_bias_initial": 1.7453e-3,
        "gyro_scale_factor": 0.005,
        "accel_noise_density": 3.9227e-3,
        "accel_bias_instability": 1e-3,
        "accel_bias_initial": 0.05,
        "accel_scale_factor": 0.005,
        "bias_time": 100.0,
        "position_rate": 20.0,
        "position_std": 0.01,
        "position_latency": 0.05,
        "position_dropout": 0.02,
        "baro_rate": 50.0,
        "baro_std": 0.1,
        "yaw_rate": 50.0,
        "yaw_std": 0.02,
        "seed": -1,
    },
    "estimator": {
        "std_position_0": 0.05,
        "std_velocity_0": 0.05,
        "std_angle_0": 0.02,
    },
    "scenarios": copy.deepcopy(SCENARIO_DEFAULTS),
    "presets": copy.deepcopy(PRESET_DEFAULTS),
    "blocks": {},
}

# Types of the leaves (anything not listed: free-form table validated elsewhere).
TYPES: dict[str, str] = {
    "simulation.start_time": NUMBER,
    "simulation.stop_time": NUMBER,
    "simulation.step": NUMBER,
    "simulation.seed": INTEGER,
    "simulation.controller_period": INTEGER,
    "simulation.max_position_error": NUMBER,
    "trajectory.kind": STRING,
    "trajectory.spiral.radius": NUMBER,
    "trajectory.spiral.period": NUMBER,
    "trajectory.spiral.center": LIST_OF_NUMBERS,
    "trajectory.spiral.phase": NUMBER,
    "trajectory.spiral.climb_rate": NUMBER,
    "trajectory.spiral.z_start": NUMBER,
    "trajectory.spiral.yaw": NUMBER,
    "trajectory.figure_eight.amplitude_x": NUMBER,
    "trajectory.figure_eight.amplitude_y": NUMBER,
    "trajectory.figure_eight.period": NUMBER,
    "trajectory.figure_eight.center": LIST_OF_NUMBERS,
    "trajectory.figure_eight.altitude": NUMBER,
    "trajectory.figure_eight.rise_time": NUMBER,
    "trajectory.figure_eight.yaw": NUMBER,
    "trajectory.square.start": LIST_OF_NUMBERS,
    "trajectory.square.waypoints": POINTS,
    "trajectory.square.segment_time": NUMBER,
    "trajectory.square.yaw": NUMBER,
    "trajectory.hover.position": LIST_OF_NUMBERS,
    "trajectory.hover.yaw": NUMBER,
    "controller.max_tilt": NUMBER,
    "controller.signs": STRING,
    "disturbance.amplitude": LIST_OF_NUMBERS,
    "disturbance.frequencies": LIST_OF_NUMBERS,
    "disturbance.noise_fraction": NUMBER,
    "disturbance.hold_time": NUMBER,
    "disturbance.start_time": NUMBER,
    "disturbance.seed": INTEGER,
    "noise.enabled": BOOLEAN,
    "noise.std_position": NUMBER,
    "noise.std_angle": NUMBER,
    "noise.std_velocity": NUMBER,
    "noise.std_rate": NUMBER,
    "noise.hold_time": NUMBER,
    "noise.seed": INTEGER,
    "compare.presets": LIST_OF_STRINGS,
    "compare.scenarios": LIST_OF_STRINGS,
    "payload.times": LIST_OF_NUMBERS,
    "payload.masses": LIST_OF_NUMBERS,
    "mismatch.mass_ratio": NUMBER,
    "mismatch.inertia_ratio": NUMBER,
    "compare.robustness": LIST_OF_STRINGS,
    "compare.altitude_tolerance": NUMBER,
    "compare.settle_time": NUMBER,
    "compare.record_every": INTEGER,
    "output.signals": LIST_OF_STRINGS,
    "output.record_every": INTEGER,
    "wind.mean": LIST_OF_NUMBERS,
    "wind.turbulence": STRING,
    "wind.altitude": NUMBER,
    "wind.airspeed": NUMBER,
    "wind.sample_time": NUMBER,
    "wind.seed": INTEGER,
    **{f"sensors.{k}": NUMBER for k in ("imu_rate gyro_noise_density gyro_bias_instability "
                                        "gyro_bias_initial gyro_scale_factor accel_noise_density "
                                        "accel_bias_instability accel_bias_initial "
                                        "accel_scale_factor bias_time position_rate position_std "
                                        "position_latency position_dropout baro_rate baro_std "
                                        "yaw_rate yaw_std").split()},
    "sensors.seed": INTEGER,
    "sensors.grade": STRING,
    **{f"estimator.{k}": NUMBER for k in ("std_position_0", "std_velocity_0", "std_angle_0")},
    **{f"scenarios.{name}.{part}": BOOLEAN for name in SCENARIOS for part in SCENARIO_PARTS},
    **{f"presets.{name}.{gain}": NUMBER for name, table in PRESET_DEFAULTS.items()
       for gain in ("kp", "kd") if gain in table},
}
# Free-form tables: key -> allowed names (None: any name, checked by its user).
FREE_TABLES: dict[str, tuple[str, ...] | None] = {
    "plant": tuple(FMU_PARAMETERS),
    "controller.model": tuple(MODEL_PARAMETERS),
    "controller.attitude": ATTITUDE_GAINS,
    "controller.thrust": THRUST_GAINS,
    "controller.reference_derivatives": DERIVATIVE_FILTER,
    "controller.adaptive": ADAPTIVE_GAINS,
    "fuzzy": None,
    "blocks": None,  # block name -> {fmu, map, presets}: cosim.config checks them
    **{f"scenarios.{name}.plant": tuple(FMU_PARAMETERS) for name in SCENARIOS},
    **{f"presets.{name}.attitude": ATTITUDE_GAINS for name in PRESETS},
    **{f"presets.{name}.thrust": THRUST_GAINS for name in PRESETS},
    **{f"presets.{name}.fuzzy": None for name, table in PRESET_DEFAULTS.items()
       if "fuzzy" in table},
}


#: The key of a ``[presets.<name>]`` table that declares a learned policy (its ``.npz`` file).
POLICY_KEY = "policy"
#: How a policy preset is described wherever presets are listed (``{file}``: its file).
POLICY_DESCRIPTION = ("NOT FROM THE PAPER: a learned policy ({file}, an MLP) in place of "
                      "fuzzy's outer loop, on fuzzy's inner loops")


def policy_presets(tables: dict | None) -> dict[str, str]:
    """The policy presets of a merged ``[presets]`` table: name -> its file
    as written (relative to the configuration file)."""
    return {name: t[POLICY_KEY] for name, t in (tables or {}).items() if POLICY_KEY in t}


def check_preset(name: Any, key: str = "preset", tables: dict | None = None) -> str:
    """``name`` if it is a preset of ``controllers.presets`` or a policy
    preset of the merged ``[presets]`` table ``tables``, else a ConfigError."""
    known = [*PRESETS, *policy_presets(tables)]
    if not isinstance(name, str) or name not in known:
        raise ConfigError(key, name, f"unknown preset (known: {', '.join(known)})")
    return name


def check_scenario(name: Any, key: str = "scenario") -> str:
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ConfigError(key, name, f"unknown scenario (known: {', '.join(SCENARIOS)})")
    return name


def fuzzy_message(msg: str, key: str) -> str:
    """A message of ``load_rule_bases`` (which names ``fuzzy.kp...``) naming the
    table ``key`` instead (``presets.fuzzy.fuzzy.kp...``)."""
    return msg if key == "fuzzy" else re.sub(r"(?<![\w.])fuzzy(?=[.:\s])", key, msg)
