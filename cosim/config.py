"""Configuration of a co-simulation: TOML file, defaults, validation.

A configuration is a TOML file whose tables are described below (and in
``docs/cosim.md``). Every key has a default, and the defaults reproduce the
paper's experiment, so an empty file (or no file) is a valid configuration.
Validation happens once, on load: an unknown key, a value of the wrong type,
a non-positive step, a stop time not after the start time or an unknown
preset name raises :class:`ConfigError`, whose message names the key and the
value. The CLI turns it into exit status 2.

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
``[scenarios]``   every scenario, one table each (``[scenarios.<name>]``,
                  declared in :data:`SCENARIO_DEFAULTS`): its FMU parameter
                  overrides (``plant``, on top of ``[plant]``) and which
                  parts it has (``disturbance``, ``wind``, ``noise``,
                  ``payload``, ``mismatch``), each configured by the table
                  of that name.
``[compare]``     presets and scenarios of ``quadcosim compare``, and its
                  robustness table (scenarios, altitude tolerance, settle time).
``[fuzzy]``       the fuzzy rule bases (schema of
                  ``controllers.fuzzy.load_rule_bases``).
``[presets]``     one table per preset (``[presets.<name>]``, declared in
                  :data:`PRESET_DEFAULTS`), overrides for that preset only:
                  ``kp``, ``kd`` (the fixed-gain presets), ``attitude`` and
                  ``thrust`` (over ``[controller.attitude]`` and
                  ``[controller.thrust]``), ``fuzzy`` (the fuzzy presets: when
                  not empty, it replaces ``[fuzzy]``).

:func:`controller_blocks` builds a preset's controller blocks from the
``[controller]``, ``[fuzzy]`` and ``[presets.<name>]`` tables (the validation
builds them once, so that a value the blocks refuse is reported naming its
key; never a fuzzy lookup table); the diagram (``cosim.diagram``) uses it,
and this module imports nothing of ``cosim``.
"""
from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from controllers.fuzzy import load_rule_bases
from controllers.parameters import QuadcopterParameters
from controllers.presets import PRESETS, build_controller_blocks

from .checks import ConfigError, check_distinct, check_integer, read_text

__all__ = [
    "Config",
    "default_config",
    "load_config",
    "config_from_dict",
    "PRESET_NAMES",
    "SCENARIOS",
    "FMU_PARAMETERS",
    "TRAJECTORY_KINDS",
    "check_preset",
    "check_scenario",
    "controller_blocks",
    "controller_parameters",
    "plant_parameters",
    "scenario_sources",
    "PAPER_SCENARIOS",
    "SCENARIO_DEFAULTS",
    "PRESET_DEFAULTS",
]




#: The presets of ``controllers.presets.PRESETS`` (docs/architecture.md).
PRESET_NAMES = tuple(PRESETS)
#: The parts a scenario can have; each is configured by the table of its name:
#: ``disturbance`` (the profile on U1..U4), ``wind`` (mean wind and Dryden
#: turbulence), ``noise`` (measurement noise; on in every scenario with
#: ``[noise] enabled``), ``payload`` (the schedule of a load the controllers do
#: not know of), ``mismatch`` (the controllers' model copy lighter than the plant).
SCENARIO_PARTS = ("disturbance", "wind", "noise", "payload", "mismatch")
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
#: TOML integers are 64-bit; tomllib reads larger ones, which are refused.
_INT64 = 2**63

_NUMBER = "number"
_INT = "integer"
_BOOL = "boolean"
_STR = "string"
_LIST_NUM = "list of numbers"
_LIST_STR = "list of strings"
_POINTS = "list of [x, y, z] points"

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
        "scenarios": ["ideal", "disturbed", "wind", "realistic"],
        "robustness": ["payload", "mismatch"],
        "altitude_tolerance": 0.05,
        "settle_time": 10.0,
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
    "scenarios": copy.deepcopy(SCENARIO_DEFAULTS),
    "presets": copy.deepcopy(PRESET_DEFAULTS),
}

# Types of the leaves (anything not listed: free-form table validated elsewhere).
TYPES: dict[str, str] = {
    "simulation.start_time": _NUMBER,
    "simulation.stop_time": _NUMBER,
    "simulation.step": _NUMBER,
    "simulation.seed": _INT,
    "simulation.controller_period": _INT,
    "simulation.max_position_error": _NUMBER,
    "trajectory.kind": _STR,
    "trajectory.spiral.radius": _NUMBER,
    "trajectory.spiral.period": _NUMBER,
    "trajectory.spiral.center": _LIST_NUM,
    "trajectory.spiral.phase": _NUMBER,
    "trajectory.spiral.climb_rate": _NUMBER,
    "trajectory.spiral.z_start": _NUMBER,
    "trajectory.spiral.yaw": _NUMBER,
    "trajectory.figure_eight.amplitude_x": _NUMBER,
    "trajectory.figure_eight.amplitude_y": _NUMBER,
    "trajectory.figure_eight.period": _NUMBER,
    "trajectory.figure_eight.center": _LIST_NUM,
    "trajectory.figure_eight.altitude": _NUMBER,
    "trajectory.figure_eight.rise_time": _NUMBER,
    "trajectory.figure_eight.yaw": _NUMBER,
    "trajectory.square.start": _LIST_NUM,
    "trajectory.square.waypoints": _POINTS,
    "trajectory.square.segment_time": _NUMBER,
    "trajectory.square.yaw": _NUMBER,
    "trajectory.hover.position": _LIST_NUM,
    "trajectory.hover.yaw": _NUMBER,
    "controller.max_tilt": _NUMBER,
    "controller.signs": _STR,
    "disturbance.amplitude": _LIST_NUM,
    "disturbance.frequencies": _LIST_NUM,
    "disturbance.noise_fraction": _NUMBER,
    "disturbance.hold_time": _NUMBER,
    "disturbance.start_time": _NUMBER,
    "disturbance.seed": _INT,
    "noise.enabled": _BOOL,
    "noise.std_position": _NUMBER,
    "noise.std_angle": _NUMBER,
    "noise.std_velocity": _NUMBER,
    "noise.std_rate": _NUMBER,
    "noise.hold_time": _NUMBER,
    "noise.seed": _INT,
    "compare.presets": _LIST_STR,
    "compare.scenarios": _LIST_STR,
    "payload.times": _LIST_NUM,
    "payload.masses": _LIST_NUM,
    "mismatch.mass_ratio": _NUMBER,
    "mismatch.inertia_ratio": _NUMBER,
    "compare.robustness": _LIST_STR,
    "compare.altitude_tolerance": _NUMBER,
    "compare.settle_time": _NUMBER,
    "wind.mean": _LIST_NUM,
    "wind.turbulence": _STR,
    "wind.altitude": _NUMBER,
    "wind.airspeed": _NUMBER,
    "wind.sample_time": _NUMBER,
    "wind.seed": _INT,
    **{f"scenarios.{name}.{part}": _BOOL for name in SCENARIOS for part in SCENARIO_PARTS},
    **{f"presets.{name}.{gain}": _NUMBER for name, table in PRESET_DEFAULTS.items()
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
    **{f"scenarios.{name}.plant": tuple(FMU_PARAMETERS) for name in SCENARIOS},
    **{f"presets.{name}.attitude": ATTITUDE_GAINS for name in PRESETS},
    **{f"presets.{name}.thrust": THRUST_GAINS for name in PRESETS},
    **{f"presets.{name}.fuzzy": None for name, table in PRESET_DEFAULTS.items()
       if "fuzzy" in table},
}


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_type(key: str, value: Any, kind: str) -> Any:
    """Return the value in its canonical Python type or raise ConfigError."""
    for v in (value if isinstance(value, list) else [value]):
        for c in (v if isinstance(v, list) else [v]):
            if isinstance(c, int) and not isinstance(c, bool) and not -_INT64 <= c < _INT64:
                raise ConfigError(key, value, "integer outside the 64-bit range of TOML")
    if kind == _NUMBER:
        if not _is_number(value):
            raise ConfigError(key, value, "must be a number")
        if not math.isfinite(value):
            raise ConfigError(key, value, "must be finite")
        return float(value)
    if kind == _INT:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(key, value, "must be an integer")
        return value
    if kind == _BOOL:
        if not isinstance(value, bool):
            raise ConfigError(key, value, "must be true or false")
        return value
    if kind == _STR:
        if not isinstance(value, str):
            raise ConfigError(key, value, "must be a string")
        return value
    if kind == _LIST_NUM:
        if not isinstance(value, list) or not all(_is_number(v) and math.isfinite(v) for v in value):
            raise ConfigError(key, value, "must be a list of finite numbers")
        return [float(v) for v in value]
    if kind == _LIST_STR:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ConfigError(key, value, "must be a list of strings")
        return list(value)
    if kind == _POINTS:
        if (not isinstance(value, list) or not value
                or not all(isinstance(p, list) and len(p) == 3
                           and all(_is_number(c) and math.isfinite(c) for c in p) for p in value)):
            raise ConfigError(key, value, "must be a non-empty list of [x, y, z] points")
        return [[float(c) for c in p] for p in value]
    raise AssertionError(kind)  # pragma: no cover - a kind missing here is a typo in TYPES


def _merge(key: str, default: dict, given: Any) -> dict:
    """Merge the user's table into a copy of the defaults, checking names and types."""
    if not isinstance(given, dict):
        raise ConfigError(key or "<root>", given, "must be a table")
    # the defaults the table does not give, copied (the ones it gives are set below)
    out = {name: None if name in given else copy.deepcopy(value)
           for name, value in default.items()}
    for name, value in given.items():
        full = f"{key}.{name}" if key else name
        if full in FREE_TABLES:  # the given keys on top of the default ones
            out[name] = {**default.get(name, {}), **_free_table(full, value)}
        elif name not in default:
            raise ConfigError(full, value, _unknown_key(key, name, default))
        elif isinstance(default[name], dict):
            out[name] = _merge(full, default[name], value)
        else:
            out[name] = _check_type(full, value, TYPES[full])
    return out


def _unknown_key(key: str, name: str, default: dict) -> str:
    """Why ``name`` is no key of the table ``key`` (whose defaults are ``default``)."""
    if key == "presets":
        return f"unknown preset (known: {', '.join(PRESETS)})"
    preset = PRESETS.get(key.removeprefix("presets.")) if key.startswith("presets.") else None
    if preset is not None and name in ("kp", "kd", "fuzzy"):
        kinds = {g: ", ".join(n for n, p in PRESETS.items() if p.gains == g)
                 for g in ("fixed", "fuzzy")}
        if name == "fuzzy":
            return (f"preset {preset.name} has fixed gains (kp, kd), no rule bases; a fuzzy "
                    f"table applies to the fuzzy-gain presets ({kinds['fuzzy']})")
        return (f"preset {preset.name} schedules its gains with its rule bases ({key}.fuzzy, "
                f"else [fuzzy]); {name} applies to the fixed-gain presets ({kinds['fixed']})")
    return f"unknown key (allowed here: {', '.join(sorted(default)) or 'none'})"


def _free_table(key: str, value: Any) -> dict:
    if not isinstance(value, dict):
        raise ConfigError(key, value, "must be a table")
    allowed = FREE_TABLES[key]
    if allowed is None:
        return copy.deepcopy(value)
    out = {}
    for name, v in value.items():
        full = f"{key}.{name}"
        if name not in allowed:
            raise ConfigError(full, v, f"unknown key (allowed here: {', '.join(allowed)})")
        out[name] = _check_type(full, v, _NUMBER)
    return out


def check_preset(name: Any, key: str = "preset") -> str:
    if not isinstance(name, str) or name not in PRESETS:
        raise ConfigError(key, name, f"unknown preset (known: {', '.join(PRESETS)})")
    return name


def check_scenario(name: Any, key: str = "scenario") -> str:
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ConfigError(key, name, f"unknown scenario (known: {', '.join(SCENARIOS)})")
    return name


def _positive(d: dict, key: str, name: str, strict: bool = True) -> None:
    v = d[name]
    if (v <= 0) if strict else (v < 0):
        raise ConfigError(f"{key}.{name}", v, "must be > 0" if strict else "must be >= 0")


def disturbance_duration(sim: dict, dist: dict) -> float:
    """Seconds from ``disturbance.start_time`` covered by its noise table."""
    return max(sim["stop_time"] - dist["start_time"], 0.0) + 1.0


def noise_duration(sim: dict) -> float:
    """Seconds from ``simulation.start_time`` covered by the measurement-noise table."""
    return sim["stop_time"] - sim["start_time"] + 1.0


def _seed_or_derived(table: dict, key: str) -> None:
    if table["seed"] < -1:
        raise ConfigError(f"{key}.seed", table["seed"],
                          "must be >= 0, or -1 (derived from simulation.seed)")


def _held_samples(table: str, duration: float, hold_time: float, key: str = "hold_time") -> None:
    n = duration / hold_time
    if n > MAX_HELD_SAMPLES:
        raise ConfigError(f"{table}.{key}", hold_time,
                          f"gives {n:.3g} held samples over {duration:.6g} s; at most "
                          f"{MAX_HELD_SAMPLES:.0e} (make {table}.{key} larger)")


def _check_plant(values: dict, key: str, sim: dict, n: float, given: dict | None = None) -> None:
    """The FMU parameter values ``values`` (``key``: their table, ``given``:
    the keys set there, default all), and the RK4 substeps they give over
    the run (``n`` communication steps)."""
    given = values if given is None else given
    for name, v in values.items():
        if name not in given:
            continue
        if name in ("m", "g", "Ix", "Iy", "Iz", "l", "Ct", "Cd", "Omega_max", "h_internal") and v <= 0:
            raise ConfigError(f"{key}.{name}", v, "must be > 0")
        if name in ("drag_x", "drag_y", "drag_z", "tau_motor", "Jr", "Omega_0") and v < 0:
            raise ConfigError(f"{key}.{name}", v, "must be >= 0")
        if name in ("payload_Ix", "payload_Iy", "payload_Iz") and v < 0:
            raise ConfigError(f"{key}.{name}", v, "must be >= 0 (m², inertia per kg of payload)")
        if name == "newton_euler" and v not in (0.0, 1.0):
            raise ConfigError(f"{key}.{name}", v, "must be 0 (the paper's eq. 4) or 1 "
                                                  "(Newton-Euler rigid-body dynamics)")
    h_internal = values.get("h_internal", H_INTERNAL_DEFAULT)
    substep = h_internal
    tau = values.get("tau_motor", 0.0)
    if 0.0 < tau < 2.0 * h_internal:  # the FMU integrates a fast lag at tau_motor / 2
        substep = 0.5 * tau
    ratio = sim["step"] / substep  # inf for a subnormal substep
    per_step = max(1, math.ceil(ratio - 1e-9)) if ratio < 1e15 else ratio
    if per_step * n > MAX_SUBSTEPS:
        name = "h_internal" if substep == h_internal else "tau_motor"
        value = values.get(name, h_internal)
        if name not in given:
            key = "plant"  # the value came from [plant] or the default
        raise ConfigError(f"{key}.{name}", value,
                          f"gives {per_step:.3g} RK4 substeps per communication step of "
                          f"{sim['step']:g} s, {per_step * n:.3g} over the run; at most "
                          f"{MAX_SUBSTEPS:.0e} (make plant.h_internal larger"
                          + (", or plant.tau_motor: the FMU integrates at tau_motor / 2 at most"
                             if substep != h_internal else "") + ")")


def _check_scenarios(data: dict, sim: dict, n: float) -> None:
    """``[wind]`` and the scenarios of ``[scenarios]`` (their plant on top of ``[plant]``)."""
    for name in SCENARIOS:
        table = data["scenarios"][name]
        if table["plant"]:
            _check_plant({**data["plant"], **table["plant"]}, f"scenarios.{name}.plant", sim, n,
                         given=table["plant"])
    w = data["wind"]
    if len(w["mean"]) != 3:
        raise ConfigError("wind.mean", w["mean"], "must have 3 numbers (m/s, world frame)")
    if w["turbulence"] not in TURBULENCE:
        raise ConfigError("wind.turbulence", w["turbulence"],
                          f"unknown intensity (known: {', '.join(TURBULENCE)})")
    lo, hi = WIND_ALTITUDES
    if not lo <= w["altitude"] <= hi:
        raise ConfigError("wind.altitude", w["altitude"], f"must be within {lo:g} .. {hi:g} m "
                                                           "(the low-altitude Dryden model: 10 "
                                                           "to 1000 ft)")
    _positive(w, "wind", "airspeed", strict=False)
    if (w["turbulence"] != "none" and w["airspeed"] == 0.0
            and math.hypot(*w["mean"]) == 0.0):
        raise ConfigError("wind.airspeed", w["airspeed"],
                          "turbulence needs an airspeed (the speed of the frozen field past the "
                          "vehicle): set wind.airspeed > 0, or a mean wind (0: its speed)")
    _positive(w, "wind", "sample_time")
    _held_samples("wind", noise_duration(sim), w["sample_time"], "sample_time")
    _seed_or_derived(w, "wind")


def plant_parameters(cfg, scenario: str) -> dict[str, float]:
    """The FMU parameters of a scenario: ``[plant]``, then the scenario's own
    (``[scenarios.<name>.plant]``) on top."""
    return {**cfg["plant"], **cfg["scenarios"][check_scenario(scenario)]["plant"]}


def scenario_sources(cfg, scenario: str) -> dict[str, bool]:
    """Which source blocks a scenario has: ``disturbance`` (the
    ``[disturbance]`` profile), ``wind``, ``noise`` (measurement noise: the
    scenario's flag or ``[noise] enabled``) and ``payload`` (the
    ``[payload]`` schedule)."""
    table = cfg["scenarios"][check_scenario(scenario)]
    return {"disturbance": table["disturbance"], "wind": table["wind"],
            "noise": table["noise"] or cfg["noise"]["enabled"], "payload": table["payload"]}


def _validate(data: dict) -> None:
    sim = data["simulation"]
    _positive(sim, "simulation", "step")
    if sim["stop_time"] <= sim["start_time"]:
        raise ConfigError("simulation.stop_time", sim["stop_time"],
                          f"must be after simulation.start_time = {sim['start_time']!r}")
    n = (sim["stop_time"] - sim["start_time"]) / sim["step"]
    if n < 1:
        raise ConfigError("simulation.step", sim["step"], "must not exceed stop_time - start_time")
    if n > MAX_STEPS:
        raise ConfigError("simulation.stop_time", sim["stop_time"],
                          f"gives {n:.3g} communication steps of simulation.step = {sim['step']!r} "
                          f"from simulation.start_time = {sim['start_time']!r}; at most "
                          f"{MAX_STEPS:.0e} (the recorder keeps every row in memory)")
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        raise ConfigError("simulation.step", sim["step"],
                          "must divide stop_time - start_time into a whole number of steps")
    t_max = max(1.0, abs(sim["start_time"]), abs(sim["stop_time"]))
    if sim["step"] <= TIME_RESOLUTION * t_max:
        raise ConfigError("simulation.step", sim["step"],
                          f"must exceed {TIME_RESOLUTION:g} of the largest time, {t_max:g} s "
                          "(the communication points would lose their precision)")
    if sim["controller_period"] < 1:
        raise ConfigError("simulation.controller_period", sim["controller_period"], "must be >= 1")
    if sim["controller_period"] > round(n):
        raise ConfigError("simulation.controller_period", sim["controller_period"],
                          f"must be at most the run's {round(n)} communication steps")
    if sim["seed"] < 0:
        raise ConfigError("simulation.seed", sim["seed"], "must be >= 0")
    _positive(sim, "simulation", "max_position_error")

    tr = data["trajectory"]
    if tr["kind"] not in TRAJECTORY_KINDS:
        raise ConfigError("trajectory.kind", tr["kind"],
                          f"unknown trajectory (known: {', '.join(TRAJECTORY_KINDS)})")
    _positive(tr["spiral"], "trajectory.spiral", "period")
    _positive(tr["spiral"], "trajectory.spiral", "radius", strict=False)
    _positive(tr["figure_eight"], "trajectory.figure_eight", "period")
    _positive(tr["figure_eight"], "trajectory.figure_eight", "rise_time")
    _positive(tr["square"], "trajectory.square", "segment_time")
    for key, length in (("trajectory.spiral.center", 2), ("trajectory.figure_eight.center", 2),
                        ("trajectory.square.start", 3), ("trajectory.hover.position", 3)):
        table, sub, name = key.split(".")
        if len(data[table][sub][name]) != length:
            raise ConfigError(key, data[table][sub][name], f"must have {length} numbers")

    ctl = data["controller"]
    if ctl["max_tilt"] < 0:
        raise ConfigError("controller.max_tilt", ctl["max_tilt"], "must be >= 0 (0: no limit)")
    if ctl["signs"] not in ("consistent", "printed"):
        raise ConfigError("controller.signs", ctl["signs"], "must be 'consistent' or 'printed'")
    for table in ("model", "attitude", "thrust", "reference_derivatives"):
        for name, v in ctl[table].items():
            if name not in ("drag_x", "drag_y", "drag_z") and v <= 0:
                raise ConfigError(f"controller.{table}.{name}", v, "must be > 0")
    _check_plant(data["plant"], "plant", sim, n)
    _check_scenarios(data, sim, n)

    dist = data["disturbance"]
    if len(dist["amplitude"]) != 4:
        raise ConfigError("disturbance.amplitude", dist["amplitude"],
                          "must have 4 numbers (U1 in N, U2..U4 in N*m)")
    if any(a < 0 for a in dist["amplitude"]):
        raise ConfigError("disturbance.amplitude", dist["amplitude"], "must be >= 0")
    if not dist["frequencies"] or any(f <= 0 for f in dist["frequencies"]):
        raise ConfigError("disturbance.frequencies", dist["frequencies"],
                          "must be a non-empty list of positive frequencies (Hz)")
    if len(dist["frequencies"]) > MAX_FREQUENCIES:
        raise ConfigError("disturbance.frequencies", f"<{len(dist['frequencies'])} frequencies>",
                          f"at most {MAX_FREQUENCIES} (each adds four sines to every step)")
    nyquist = 0.5 / sim["step"]
    for i, f in enumerate(dist["frequencies"]):
        if f >= nyquist:
            raise ConfigError(f"disturbance.frequencies[{i}]", f,
                              f"must be below the Nyquist frequency 1 / (2 simulation.step) = "
                              f"{nyquist:g} Hz (the disturbance is sampled at the step)")
    _positive(dist, "disturbance", "noise_fraction", strict=False)
    _positive(dist, "disturbance", "hold_time")
    # No disturbance before disturbance.start_time; at or after stop_time the
    # run has none. The held-noise table covers start_time .. stop_time + 1 s.
    _held_samples("disturbance", disturbance_duration(sim, dist), dist["hold_time"])
    _seed_or_derived(dist, "disturbance")

    noise = data["noise"]
    for name in ("std_position", "std_angle", "std_velocity", "std_rate"):
        _positive(noise, "noise", name, strict=False)
    _positive(noise, "noise", "hold_time")
    _held_samples("noise", noise_duration(sim), noise["hold_time"])
    _seed_or_derived(noise, "noise")

    cmp_ = data["compare"]
    if not cmp_["presets"]:
        raise ConfigError("compare.presets", cmp_["presets"], "must name at least one preset")
    for i, name in enumerate(cmp_["presets"]):
        check_preset(name, f"compare.presets[{i}]")
    check_distinct("compare.presets", cmp_["presets"])
    if not cmp_["scenarios"]:
        raise ConfigError("compare.scenarios", cmp_["scenarios"], "must name at least one scenario")
    for i, name in enumerate(cmp_["scenarios"]):
        check_scenario(name, f"compare.scenarios[{i}]")
    check_distinct("compare.scenarios", cmp_["scenarios"])

    _validate_load(data)

    if data["fuzzy"]:
        _check_rule_bases(data["fuzzy"], "fuzzy")
    _validate_presets(data)


def _validate_presets(data: dict) -> None:
    """``[presets]``: each preset's gains and its own rule bases."""
    for name, table in data["presets"].items():
        key = f"presets.{name}"
        for gain in ("kp", "kd"):
            if gain in table:
                _positive(table, key, gain, strict=False)
        for sub in ("attitude", "thrust"):
            for gain, v in table[sub].items():
                if v <= 0:
                    raise ConfigError(f"{key}.{sub}.{gain}", v, "must be > 0")
        if table.get("fuzzy"):
            _check_rule_bases(table["fuzzy"], f"{key}.fuzzy")


def _renamed(msg: str, key: str) -> str:
    """A message of ``load_rule_bases`` (which names ``fuzzy.kp...``) naming the
    table ``key`` instead (``presets.fuzzy.fuzzy.kp...``)."""
    return msg if key == "fuzzy" else re.sub(r"(?<![\w.])fuzzy(?=[.:\s])", key, msg)


def _check_rule_bases(table: dict, key: str) -> None:
    """A ``[fuzzy]`` table (``key``: where it is) as the fuzzy gain scheduler
    takes it, without building its lookup table: what ``load_rule_bases``
    refuses, a universe beyond :data:`MAX_FUZZY_RANGE`, and kp and kd on
    different input ranges (one lookup of the scheduler serves both; the
    scheduler's dt and grid are not configurable)."""
    try:
        rule_bases = load_rule_bases(table)
    except (ValueError, TypeError, KeyError) as exc:
        raise ConfigError(key, "<table>", f"invalid rule base: {_renamed(str(exc), key)}") from None
    for name, rb in rule_bases.items():
        for universe in ("error_range", "error_rate_range", "output_range"):
            lo, hi = getattr(rb, universe)
            if max(abs(lo), abs(hi)) > MAX_FUZZY_RANGE:
                raise ConfigError(f"{key}.{name}.{universe}", [lo, hi],
                                  f"must lie within +-{MAX_FUZZY_RANGE:g} (the centroid's "
                                  "sums overflow to NaN gains far beyond)")
    for universe in ("error_range", "error_rate_range"):
        ranges = {rb: list(getattr(rule_bases[rb], universe)) for rb in ("kp", "kd")}
        if ranges["kp"] != ranges["kd"]:  # one of them given (the defaults are equal)
            given, other = ("kp", "kd") if universe in table.get("kp", {}) else ("kd", "kp")
            raise ConfigError(f"{key}.{given}.{universe}", table[given][universe],
                              f"must equal {key}.{other}.{universe} = {ranges[other]}: the kp "
                              "and kd rule bases must share input ranges (one lookup of the "
                              "gain scheduler serves both)")


def _validate_load(data: dict) -> None:
    """``[payload]``, ``[mismatch]`` and the robustness keys of ``[compare]``."""
    times, masses = data["payload"]["times"], data["payload"]["masses"]
    if any(b <= a for a, b in zip(times, times[1:])):
        raise ConfigError("payload.times", times, "must be strictly increasing (s)")
    if len(times) != len(masses):
        raise ConfigError("payload.times", times, f"has {len(times)} times for the "
                                                  f"{len(masses)} payload.masses: one mass per time")
    if any(m < 0 for m in masses):
        raise ConfigError("payload.masses", masses, "must be >= 0 (kg)")
    for name in ("mass_ratio", "inertia_ratio"):
        _positive(data["mismatch"], "mismatch", name)
    cmp_ = data["compare"]
    for i, name in enumerate(cmp_["robustness"]):
        check_scenario(name, f"compare.robustness[{i}]")
    check_distinct("compare.robustness", cmp_["robustness"])
    _positive(cmp_, "compare", "altitude_tolerance")


# --------------------------------------------------------------------------
# The controllers' tables -> the controller blocks
# --------------------------------------------------------------------------

def controller_parameters(cfg, scenario: str = "ideal"):
    """The controllers' copy of the physical parameters: the plant's, then
    ``[controller.model]`` on top (model mismatch); in a scenario with
    ``mismatch`` (the ``mismatch`` scenario) its m and Ix, Iy, Iz divided by
    ``[mismatch] mass_ratio`` and ``inertia_ratio`` (the plant is that much
    heavier than the controllers believe)."""
    fields = {k: v for k, v in cfg["plant"].items()
              if k in QuadcopterParameters.__dataclass_fields__}
    fields.update(cfg["controller"]["model"])
    params = QuadcopterParameters(**fields)
    if not cfg["scenarios"][check_scenario(scenario)]["mismatch"]:
        return params
    mass, inertia = cfg["mismatch"]["mass_ratio"], cfg["mismatch"]["inertia_ratio"]
    return replace(params, m=params.m / mass, Ix=params.Ix / inertia, Iy=params.Iy / inertia,
                   Iz=params.Iz / inertia)


def _fuzzy_key(fz: dict, key: str, msg: str) -> tuple[str, Any]:
    """The key (and its value) of the ``[fuzzy]`` table ``fz`` at ``key`` a
    rule-base error is about."""
    if "must share input ranges" in msg:  # the user changed one of the two input ranges
        for rb in ("kp", "kd"):
            for k in ("error_range", "error_rate_range"):
                if isinstance(fz.get(rb), dict) and k in fz[rb]:
                    return f"{key}.{rb}.{k}", fz[rb][k]
    m = re.search(r"\bfuzzy\.(kp|kd)\b", msg)
    if m and isinstance(fz.get(m.group(1)), dict):
        return f"{key}.{m.group(1)}", "<table>"
    return key, "<table>"


def controller_blocks(cfg, preset: str, scenario: str = "ideal", **extra: Any) -> dict[str, Any]:
    """The seven controller blocks of a preset, built by the controllers package.

    The global tables (``[controller]``, ``[fuzzy]``), then the preset's own
    ``[presets.<preset>]`` on top: its ``kp`` and ``kd``, its ``attitude`` and
    ``thrust`` gains over ``[controller.attitude]`` and ``[controller.thrust]``,
    and its ``fuzzy`` rule bases in place of ``[fuzzy]`` when not empty.
    ``scenario``: the controllers' model copy is that of the scenario
    (:func:`controller_parameters`). ``extra``: further overrides of
    ``build_controller_blocks``, over all of these (e.g. ``gains="fixed"``,
    used by the configuration's validation).
    """
    ctl = cfg["controller"]
    own = cfg["presets"].get(preset, {}) if isinstance(preset, str) else {}
    prefix = f"presets.{preset}"
    dt = cfg.step * cfg["simulation"]["controller_period"]
    overrides: dict[str, Any] = {"signs": ctl["signs"]}
    where = {"signs": "controller.signs"}
    if ctl["max_tilt"]:
        overrides["max_tilt"] = ctl["max_tilt"]
        where["max_tilt"] = "controller.max_tilt"
    for table in ("attitude", "thrust", "reference_derivatives", "adaptive"):
        overrides.update(ctl[table])
        where.update({k: f"controller.{table}.{k}" for k in ctl[table]})
    for table in ("attitude", "thrust"):
        overrides.update(own.get(table, {}))
        where.update({k: f"{prefix}.{table}.{k}" for k in own.get(table, {})})
    for gain in ("kp", "kd"):
        if gain in own:
            overrides[gain] = own[gain]
            where[gain] = f"{prefix}.{gain}"
    overrides.update(extra)
    for name in extra:
        where.pop(name, None)
    fuzzy = own.get("fuzzy") or cfg["fuzzy"]  # the preset's rule bases replace [fuzzy]
    fuzzy_key = f"{prefix}.fuzzy" if own.get("fuzzy") else "fuzzy"
    try:
        params = controller_parameters(cfg)
    except (ValueError, TypeError) as exc:
        raise ConfigError("controller.model", ctl["model"], f"rejected: {exc}") from None
    if cfg["scenarios"][check_scenario(scenario)]["mismatch"]:
        try:
            params = controller_parameters(cfg, scenario)
        except (ValueError, TypeError) as exc:
            raise ConfigError("mismatch", cfg["mismatch"], f"gives no physical model copy: "
                                                           f"{exc}") from None
    try:
        return build_controller_blocks(preset, dt, params, fuzzy or None, **overrides)
    except ArithmeticError as exc:  # e.g. a parameter whose square overflows
        model = {**{k: v for k, v in cfg["plant"].items() if k in MODEL_PARAMETERS},
                 **ctl["model"]}
        raise ConfigError("controller.model" if ctl["model"] else "controller", model or overrides,
                          f"a value overflows in the controller blocks ({exc}): out of any "
                          "physical range") from None
    except (ValueError, TypeError) as exc:
        msg = str(exc)
        if fuzzy and ("fuzzy." in msg or "rule base" in msg):
            key, value = _fuzzy_key(fuzzy, fuzzy_key, msg)
            raise ConfigError(key, value, "rejected by the fuzzy gain scheduler: "
                                          f"{_renamed(msg, fuzzy_key)}") from None
        for name, key in where.items():
            if msg.startswith(name + " ") or f" {name} " in msg:
                raise ConfigError(key, overrides[name], f"rejected by the controller blocks: {msg}") from None
        raise ConfigError("controller", overrides, f"rejected by the controller blocks: {msg}") from None


@dataclass
class Config:
    """A validated configuration (nested dicts of plain values).

    ``data`` holds every table with the defaults filled in; ``source`` is the
    file it came from (None for the defaults).
    """

    data: dict[str, Any] = field(default_factory=lambda: copy.deepcopy(DEFAULTS))
    source: str | None = None

    def __getitem__(self, table: str) -> Any:
        return self.data[table]

    @property
    def start_time(self) -> float:
        return self.data["simulation"]["start_time"]

    @property
    def stop_time(self) -> float:
        return self.data["simulation"]["stop_time"]

    @property
    def step(self) -> float:
        return self.data["simulation"]["step"]

    @property
    def seed(self) -> int:
        return self.data["simulation"]["seed"]

    @property
    def n_steps(self) -> int:
        return int(round((self.stop_time - self.start_time) / self.step))

    def to_dict(self) -> dict[str, Any]:
        return copy.deepcopy(self.data)

    def replace(self, **changes: Any) -> "Config":
        """A new validated configuration with ``table__key=value`` changes.

        ``cfg.replace(simulation__stop_time=2.0, trajectory__kind="hover")``
        """
        data = copy.deepcopy(self.data)
        override: dict[str, Any] = {}
        for dotted, value in changes.items():
            parts = dotted.split("__")
            d = override
            for p in parts[:-1]:
                d = d.setdefault(p, {})
            d[parts[-1]] = value
        _deep_update(data, override)
        return _config(data, self.source, controllers_checked=_controller_inputs(self.data))

    def with_values(self, values: dict[str, Any]) -> "Config":
        """:meth:`replace` with dotted keys, as an ensemble spec names them:
        ``cfg.with_values({"plant.m": 1.6, "simulation.seed": 3})``."""
        return self.replace(**{k.replace(".", "__"): v for k, v in values.items()})


def _deep_update(base: dict, upd: dict) -> None:
    for k, v in upd.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            _deep_update(base[k], v)
        else:
            base[k] = v


def config_from_dict(data: dict[str, Any], source: str | None = None) -> Config:
    """Validate a configuration given as nested dicts (the TOML schema)."""
    return _config(data, source)


def _config(data: dict[str, Any], source: str | None, controllers_checked: str | None = None
            ) -> Config:
    """``config_from_dict``; the controller blocks are not built again when
    what they are built from is ``controllers_checked`` (:func:`_controller_inputs`
    of a configuration whose blocks were): a change of a seed or a trajectory
    (``Config.replace``, ``simulate_many``) does not rebuild every preset."""
    merged = _merge("", DEFAULTS, data)
    _validate(merged)
    cfg = Config(merged, source)
    if controllers_checked is None or _controller_inputs(merged) != controllers_checked:
        _validate_controllers(cfg)
    return cfg


def _controller_inputs(data: dict[str, Any]) -> str:
    """Everything :func:`controller_blocks` reads, exactly (``repr`` keeps -0.0)."""
    sim = data["simulation"]
    return repr((data["plant"], data["controller"], data["fuzzy"], data["presets"],
                 data["mismatch"],
                 {name: table["mismatch"] for name, table in data["scenarios"].items()},
                 sim["step"], sim["controller_period"]))


def _validate_controllers(cfg: "Config") -> None:
    """Build the controller blocks of every preset once, so that a gain, model
    or rule-base value the blocks refuse is reported on load, naming its key.

    Every preset can be run (``quadcosim run --preset``), so all are built;
    the fuzzy presets with fixed gains in place of the gain scheduler, whose
    lookup table takes about 1.4 s to build: what the scheduler refuses of a
    configuration's rule bases is checked without it (:func:`_check_rule_bases`).
    """
    mismatched = [s for s in SCENARIOS if cfg["scenarios"][s]["mismatch"]]
    if mismatched:  # the [mismatch] model copy (the same in every such scenario)
        controller_blocks(cfg, "pd_adaptive", scenario=mismatched[0])
    for name, preset in PRESETS.items():
        controller_blocks(cfg, name, **({"gains": "fixed"} if preset.gains == "fuzzy" else {}))


def default_config() -> Config:
    """The built-in configuration: the paper's experiment."""
    return config_from_dict({})


def load_config(path: str | Path | None, key: str = "config") -> Config:
    """Load and validate a TOML configuration file (None: the defaults).

    ``key`` names the file in a :class:`ConfigError` about the file itself
    (missing, unreadable, not TOML): ``config`` from Python, ``--config``
    from the command line.
    """
    if path is None:
        return default_config()
    try:
        data = tomllib.loads(read_text(path, key))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(key, str(path), f"not valid TOML: {exc}") from None
    return config_from_dict(data, source=str(path))


