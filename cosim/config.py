"""A configuration of a co-simulation: the TOML file, loaded and validated.

A configuration is a TOML file with the tables of ``cosim.schema`` (and
``docs/cosim.md``). Every key has a default, and the defaults reproduce the
paper's experiment, so an empty file (or no file) is a valid configuration.
Validation happens once, on load: an unknown key, a value of the wrong type,
a non-positive step, a stop time not after the start time or an unknown
preset name raises :class:`ConfigError`, whose message names the key and the
value. The CLI turns it into exit status 2. The validation builds every
preset's controller blocks once (``cosim.scenario.controller_blocks``; never
a fuzzy lookup table), so that a value the blocks refuse is reported naming
its key.
"""
from __future__ import annotations

import copy
import difflib
import math
from dataclasses import dataclass, field
from functools import reduce
from pathlib import Path
from typing import Any

from controllers.fuzzy import load_rule_bases
from controllers.presets import PRESETS

from .checks import ConfigError, check_distinct, read_toml
from .diagram import check_block_fmus, check_block_tables, resolve_policy_files
from .estimation.spec import check_estimation
from .scenario import controller_blocks, disturbance_duration, noise_duration
from .schema import (ALL_SIGNALS, BOOLEAN, DEFAULTS, FREE_TABLES, H_INTERNAL_DEFAULT, INTEGER,
                     LIST_OF_NUMBERS, LIST_OF_STRINGS, MAX_FREQUENCIES, MAX_FUZZY_RANGE,
                     MAX_HELD_SAMPLES, MAX_STEPS, MAX_SUBSTEPS, NUMBER, PLANT_MAXIMA, POINTS,
                     POLICY_KEY, SCENARIOS, SIGNALS, STRING,
                     TIME_RESOLUTION, TRAJECTORY_KINDS, TURBULENCE, TYPES, WIND_ALTITUDES,
                     check_preset, check_scenario, fuzzy_message)

__all__ = ["Config", "default_config", "load_config", "config_from_dict", "controller_inputs"]

#: TOML integers are 64-bit; tomllib reads larger ones, which are refused.
_INT64 = 2**63


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_type(key: str, value: Any, kind: str) -> Any:
    """Return the value in its canonical Python type or raise ConfigError."""
    for v in (value if isinstance(value, list) else [value]):
        for c in (v if isinstance(v, list) else [v]):
            if isinstance(c, int) and not isinstance(c, bool) and not -_INT64 <= c < _INT64:
                raise ConfigError(key, value, "integer outside the 64-bit range of TOML")
    if kind == NUMBER:
        if not _is_number(value):
            raise ConfigError(key, value, "must be a number")
        if not math.isfinite(value):
            raise ConfigError(key, value, "must be finite")
        return float(value)
    if kind == INTEGER:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(key, value, "must be an integer")
        return value
    if kind == BOOLEAN:
        if not isinstance(value, bool):
            raise ConfigError(key, value, "must be true or false")
        return value
    if kind == STRING:
        if not isinstance(value, str):
            raise ConfigError(key, value, "must be a string")
        return value
    if kind == LIST_OF_NUMBERS:
        if not isinstance(value, list) or not all(_is_number(v) and math.isfinite(v) for v in value):
            raise ConfigError(key, value, "must be a list of finite numbers")
        return [float(v) for v in value]
    if kind == LIST_OF_STRINGS:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ConfigError(key, value, "must be a list of strings")
        return list(value)
    if kind == POINTS:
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
        elif key == "presets" and isinstance(value, dict) and POLICY_KEY in value:
            out[name] = _policy_table(full, value)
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
        return (f"unknown preset (known: {', '.join(PRESETS)}; a table with {POLICY_KEY} = "
                "\"file.npz\" declares a learned policy)")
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


def _policy_table(key: str, value: dict) -> dict:
    """A policy preset's table: its file alone (``cosim.diagram.resolve_policy_files``)."""
    for k, v in value.items():
        if k != POLICY_KEY:
            raise ConfigError(f"{key}.{k}", v, f"unknown key (a policy preset has {POLICY_KEY} "
                                               "only: the inner loops are fuzzy's)")
    if not isinstance(value[POLICY_KEY], str) or not value[POLICY_KEY]:
        raise ConfigError(f"{key}.{POLICY_KEY}", value[POLICY_KEY],
                          "must be the path of a policy file (.npz)")
    return dict(value)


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
        out[name] = _check_type(full, v, NUMBER)
    return out


def _positive(d: dict, key: str, name: str, strict: bool = True) -> None:
    v = d[name]
    if (v <= 0) if strict else (v < 0):
        raise ConfigError(f"{key}.{name}", v, "must be > 0" if strict else "must be >= 0")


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
    """The FMU parameter values ``values`` (``key``: their table, ``given``: the keys set there,
    default all), and the RK4 substeps they give over the run (``n`` communication steps)."""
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
        if v > PLANT_MAXIMA.get(name, math.inf):
            raise ConfigError(f"{key}.{name}", v, f"must be at most {PLANT_MAXIMA[name]:g} "
                                                  "(cosim.schema.PLANT_MAXIMA: no multirotor "
                                                  "comes near it)")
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


def _validate(data: dict) -> None:
    """Every table of ``data`` (the defaults merged in), in the order of the
    tables; the controller blocks are :func:`_validate_controllers`'."""
    sim = data["simulation"]
    n = _validate_simulation(sim)
    _validate_trajectory(data["trajectory"])
    _validate_controller(data["controller"])
    _check_plant(data["plant"], "plant", sim, n)
    _check_scenarios(data, sim, n)
    _validate_disturbance(data["disturbance"], sim)
    _validate_noise(data["noise"], sim)
    check_estimation(data["sensors"], data["estimator"], data["scenarios"])
    _validate_compare(data["compare"], data["presets"])
    _validate_output(data["output"])
    _validate_load(data)
    check_block_tables(data["blocks"])
    if data["fuzzy"]:
        _check_rule_bases(data["fuzzy"], "fuzzy")
    _validate_presets(data)


def _validate_simulation(sim: dict) -> float:
    """``[simulation]``; returns the run's number of communication steps."""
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
    return n


def _validate_trajectory(tr: dict) -> None:
    """``[trajectory]``: its kind, and the periods and points of every kind."""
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
        _, sub, name = key.split(".")
        if len(tr[sub][name]) != length:
            raise ConfigError(key, tr[sub][name], f"must have {length} numbers")


def _validate_controller(ctl: dict) -> None:
    """``[controller]``: its limits, and the values of its sub-tables."""
    if ctl["max_tilt"] < 0:
        raise ConfigError("controller.max_tilt", ctl["max_tilt"], "must be >= 0 (0: no limit)")
    if ctl["signs"] not in ("consistent", "printed"):
        raise ConfigError("controller.signs", ctl["signs"], "must be 'consistent' or 'printed'")
    for table in ("model", "attitude", "thrust", "reference_derivatives"):
        for name, v in ctl[table].items():
            if name not in ("drag_x", "drag_y", "drag_z") and v <= 0:
                raise ConfigError(f"controller.{table}.{name}", v, "must be > 0")


def _validate_disturbance(dist: dict, sim: dict) -> None:
    """``[disturbance]``: the profile, sampled at ``simulation.step``."""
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


def _validate_noise(noise: dict, sim: dict) -> None:
    """``[noise]``: the standard deviations, the hold time, the seed."""
    for name in ("std_position", "std_angle", "std_velocity", "std_rate"):
        _positive(noise, "noise", name, strict=False)
    _positive(noise, "noise", "hold_time")
    _held_samples("noise", noise_duration(sim), noise["hold_time"])
    _seed_or_derived(noise, "noise")


def _validate_compare(cmp_: dict, presets: dict) -> None:
    """The presets (``presets``: the ``[presets]`` table, for its policy presets) and scenarios of
    ``[compare]`` (its robustness keys: :func:`_validate_load`)."""
    if not cmp_["presets"]:
        raise ConfigError("compare.presets", cmp_["presets"], "must name at least one preset")
    for i, name in enumerate(cmp_["presets"]):
        check_preset(name, f"compare.presets[{i}]", presets)
    check_distinct("compare.presets", cmp_["presets"])
    if not cmp_["scenarios"]:
        raise ConfigError("compare.scenarios", cmp_["scenarios"], "must name at least one scenario")
    for i, name in enumerate(cmp_["scenarios"]):
        check_scenario(name, f"compare.scenarios[{i}]")
    check_distinct("compare.scenarios", cmp_["scenarios"])
    _record_every(cmp_, "compare")


def _record_every(table: dict, key: str) -> None:
    if table["record_every"] < 1:
        raise ConfigError(f"{key}.record_every", table["record_every"],
                          "must be >= 1 (1 keeps every communication step, k every k-th)")


def _validate_output(out: dict) -> None:
    """``[output]``: the signals a run's file keeps (known names, or ``all``
    alone) and its ``record_every``."""
    signals = out["signals"]
    if not signals:
        raise ConfigError("output.signals", signals,
                          f"must name at least one signal, or be [{ALL_SIGNALS!r}]")
    if ALL_SIGNALS in signals and len(signals) > 1:
        raise ConfigError("output.signals", signals, f"{ALL_SIGNALS!r} keeps every signal: "
                                                     "give it alone, or list the signals")
    known = ("time", *SIGNALS)
    for i, name in enumerate(signals):
        if name != ALL_SIGNALS and name not in known:
            close = difflib.get_close_matches(name, known, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ConfigError(f"output.signals[{i}]", name,
                              f"unknown signal ({hint}known: {', '.join(known)})")
    check_distinct("output.signals", signals)
    _record_every(out, "output")


def _validate_presets(data: dict) -> None:
    """``[presets]``: each preset's gains and its own rule bases."""
    for name, table in data["presets"].items():
        key = f"presets.{name}"
        if POLICY_KEY in table:  # its file: resolve_policy_files
            continue
        for gain in ("kp", "kd"):
            if gain in table:
                _positive(table, key, gain, strict=False)
        for sub in ("attitude", "thrust"):
            for gain, v in table[sub].items():
                if v <= 0:
                    raise ConfigError(f"{key}.{sub}.{gain}", v, "must be > 0")
        if table.get("fuzzy"):
            _check_rule_bases(table["fuzzy"], f"{key}.fuzzy")


def _check_rule_bases(table: dict, key: str) -> None:
    """A ``[fuzzy]`` table (``key``: where it is) as the fuzzy gain scheduler takes it, without
    building its lookup table: what ``load_rule_bases`` refuses, a universe beyond
    :data:`MAX_FUZZY_RANGE`, and kp and kd on different input ranges (one lookup of the scheduler
    serves both; the scheduler's dt and grid are not configurable)."""
    try:
        rule_bases = load_rule_bases(table)
    except (ValueError, TypeError, KeyError) as exc:
        raise ConfigError(key, "<table>", f"invalid rule base: {fuzzy_message(str(exc), key)}") from None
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


@dataclass
class Config:
    """A validated configuration (nested dicts of plain values).

    ``data`` holds every table with the defaults filled in; ``source`` is the
    file it came from (None for the defaults)."""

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
        """A new validated configuration with ``table__key=value`` changes:
        ``cfg.replace(simulation__stop_time=2.0, trajectory__kind="hover")``. Typed keys
        alone (a seed; not a policy's) are checked alone, not merged anew: 0.2 ms, not 0.4."""
        data, inputs = copy.deepcopy(self.data), controller_inputs(self.data)
        try:  # a key not typed (KeyError) or a value refused: the full merge, its message
            for dotted, value in changes.items():
                *path, name = dotted.split("__")
                key, d = ".".join(path + [name]), data
                kind = TYPES[key]  # KeyError: not a typed key
                for p in path:
                    d = d[p]
                if name not in d:  # a policy preset's table: its file alone
                    raise KeyError(key)
                d[name] = _check_type(key, value, kind)
            return _config(data, self.source, inputs, merged=True)
        except (ConfigError, KeyError):
            data = copy.deepcopy(self.data)
        for dotted, value in changes.items():  # one change after the other
            _deep_update(data, reduce(lambda v, p: {p: v}, reversed(dotted.split("__")), value))
        return _config(data, self.source, controllers_checked=inputs)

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


def _config(data: dict[str, Any], source: str | None, controllers_checked: str | None = None,
            merged: bool = False) -> Config:
    """``config_from_dict`` (``merged``: the defaults are in ``data`` already); the controller
    blocks are not built again when what they are built from is ``controllers_checked``
    (:func:`controller_inputs` of a configuration whose blocks were): a change of a seed or a
    trajectory (``Config.replace``, ``simulate_many``) does not rebuild every preset."""
    merged = data if merged else _merge("", DEFAULTS, data)
    _validate(merged)
    cfg = Config(merged, source)
    if controllers_checked is None or controller_inputs(merged) != controllers_checked:
        _validate_controllers(cfg)
    check_block_fmus(cfg)
    resolve_policy_files(cfg)
    return cfg


def controller_inputs(data: dict[str, Any]) -> str:
    """Everything :func:`controller_blocks` reads, exactly (``repr`` keeps -0.0)."""
    sim = data["simulation"]
    return repr((data["plant"], data["controller"], data["fuzzy"], data["presets"],
                 data["mismatch"],
                 {name: table["mismatch"] for name, table in data["scenarios"].items()},
                 sim["step"], sim["controller_period"]))


def _validate_controllers(cfg: "Config") -> None:
    """Build the controller blocks of every preset once, so that a gain, model
    or rule-base value the blocks refuse is reported on load, naming its key.

    Every preset can be run (``quadcosim run --preset``), so all are built; the fuzzy presets
    with fixed gains in place of the gain scheduler, whose lookup table takes about 1.4 s to
    build: what the scheduler refuses of a configuration's rule bases is checked without it
    (:func:`_check_rule_bases`)."""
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

    ``key`` names the file in a :class:`ConfigError` about the file itself (missing,
    unreadable, not TOML): ``config`` from Python, ``--config`` from the command line."""
    if path is None:
        return default_config()
    data = read_toml(path, key)
    return config_from_dict(data, source=str(path))


