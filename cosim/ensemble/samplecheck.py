"""The check of an ensemble's sample points: the first one the configuration refuses.

Building every sample point's configuration (``Config.with_values``: a copy,
a merge, every table's validation and every preset's controller blocks)
takes about a millisecond, so 10^6 sample points took minutes before the
first run. :func:`first_refused` finds the same sample with the same message
without building each one:

* a key whose rule is its own (:data:`OWN_RULES`: a bound on its value and
  nothing else of the validation reads it with another key of the sample)
  has that rule applied to its whole column at once (numpy), when its values
  are drawn (``uniform``, ``normal``, ``integers``, ``per_run``);
* every other varied key is checked by building the configuration once per
  distinct combination of their values (a ``choice``, a few levels);
* the controller blocks read some of those keys together
  (:data:`CONTROLLER_READ`: the plant's values, the controllers' tables, the
  mismatch ratios, the preset gains) and refuse what overflows there (a
  product or quotient of them out of the float range, largest at an end of
  each value's range), so each such combination is built with those keys at
  every corner of the box their columns span (their values each own rule
  keeps).

If every check passes, no sample is refused. If one fails, the samples it
can concern (those its rule refuses, those of a refused combination) are
built one by one in order, as before, and the first refused is named with
the configuration's own message. A design whose checks would outnumber its
samples (a continuous draw of a coupled key such as ``simulation.step``)
is checked sample by sample.
"""
from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from controllers.presets import PRESETS

from ..checks import ConfigError
from ..config import Config
from ..schema import (ATTITUDE_GAINS, DERIVATIVE_FILTER, FMU_PARAMETERS, MODEL_PARAMETERS,
                      PLANT_MAXIMA, THRUST_GAINS, TYPES)

#: The number keys of each trajectory kind's table.
TRAJECTORY_NUMBERS = {kind: [k.split(".")[2] for k, t in TYPES.items()
                             if k.startswith(f"trajectory.{kind}.") and t == "number"]
                      for kind in ("spiral", "figure_eight")}

__all__ = ["OWN_RULES", "first_refused", "refusal"]

#: Plant values that must be > 0, and >= 0 (``cosim.config._check_plant``).
_POSITIVE = ("m", "g", "Ix", "Iy", "Iz", "l", "Ct", "Cd", "Omega_max")
_NON_NEGATIVE = ("drag_x", "drag_y", "drag_z", "Jr", "Omega_0", "payload_Ix", "payload_Iy",
                 "payload_Iz")
#: The plant's keys the validation reads with another one: the RK4 substeps
#: (``h_internal``, ``tau_motor``) and a switch of two values.
_PLANT_COUPLED = ("h_internal", "tau_motor", "newton_euler")


def _number_rule(lower: float, strict: bool, upper: float = math.inf) -> Callable:
    def refused(v: np.ndarray) -> np.ndarray:
        low = (v <= lower) if strict else (v < lower)
        return ~np.isfinite(v) | low | (v > upper)
    return refused


def _seed_rule(lower: int) -> Callable:
    def refused(v: np.ndarray) -> np.ndarray:
        return (v < lower) | (v >= 2**63)
    return refused


def _plant_rules() -> dict[str, Callable]:
    rules = {}
    for name in FMU_PARAMETERS:
        if name in _PLANT_COUPLED:
            continue
        upper = PLANT_MAXIMA.get(name, math.inf)
        if name in _POSITIVE:
            rules[f"plant.{name}"] = _number_rule(0.0, True, upper)
        elif name in _NON_NEGATIVE:
            rules[f"plant.{name}"] = _number_rule(0.0, False, upper)
        else:  # an initial state: any finite number
            rules[f"plant.{name}"] = _number_rule(-math.inf, False, upper)
    return rules


def _table_rules(table: str, names, positive=(), non_negative=()) -> dict[str, Callable]:
    """Each ``table.name``: > 0 if in ``positive``, >= 0 if in ``non_negative``,
    else any finite number."""
    return {f"{table}.{name}": _number_rule(0.0, True) if name in positive else
            _number_rule(0.0, False) if name in non_negative else
            _number_rule(-math.inf, False) for name in names}


#: key -> the rule of its value alone, vectorised: a function of a column
#: (a float or int64 array) giving the mask of the refused values. Each must
#: refuse exactly what ``Config.with_values`` refuses of that key alone
#: (tests/ensemble/test_samplecheck.py compares them at every bound).
OWN_RULES: dict[str, Callable] = {
    "simulation.seed": _seed_rule(0),
    **{f"{t}.seed": _seed_rule(-1) for t in ("disturbance", "noise", "wind", "sensors")},
    **{f"noise.{name}": _number_rule(0.0, False)
       for name in ("std_position", "std_angle", "std_velocity", "std_rate")},
    "disturbance.noise_fraction": _number_rule(0.0, False),
    **_table_rules("trajectory.spiral", TRAJECTORY_NUMBERS["spiral"], ("period",), ("radius",)),
    **_table_rules("trajectory.figure_eight", TRAJECTORY_NUMBERS["figure_eight"],
                   ("period", "rise_time")),
    **_table_rules("trajectory.square", ("segment_time", "yaw"), ("segment_time",)),
    "trajectory.hover.yaw": _number_rule(-math.inf, False),
    **_plant_rules(),
    # read by the controller blocks too
    **_table_rules("controller.model", MODEL_PARAMETERS,
                   [n for n in MODEL_PARAMETERS if not n.startswith("drag_")],
                   [n for n in MODEL_PARAMETERS if n.startswith("drag_")]),
    **{f"controller.{t}.{n}": _number_rule(0.0, True)
       for t, names in (("attitude", ATTITUDE_GAINS), ("thrust", THRUST_GAINS),
                        ("reference_derivatives", DERIVATIVE_FILTER)) for n in names},
    **{f"mismatch.{n}": _number_rule(0.0, True) for n in ("mass_ratio", "inertia_ratio")},
    **{f"presets.{p}.{g}": _number_rule(0.0, False)
       for p in PRESETS for g in ("kp", "kd") if f"presets.{p}.{g}" in TYPES},
}
#: The keys of :data:`OWN_RULES` the controller blocks read together.
CONTROLLER_READ = tuple(k for k in OWN_RULES
                         if k.split(".")[0] in ("plant", "controller", "mismatch", "presets"))
#: Most keys of :data:`CONTROLLER_READ` whose corners are checked (2^8 per combination).
_MAX_CORNER_KEYS = 8


def refusal(base: Config, sample: dict[str, Any], index: int) -> ConfigError | None:
    """The error of sample ``index`` as the configuration refuses it, or None."""
    try:
        base.with_values(sample)
    except ConfigError as exc:
        return ConfigError(f"ensemble sample {index}", sample, f"is refused: {exc}")
    return None


def _scan(base: Config, samples: list[dict], indices) -> ConfigError | None:
    for i in indices:
        error = refusal(base, samples[int(i)], int(i))
        if error is not None:
            return error
    return None


def _codes(column: list) -> np.ndarray:
    """Each value's number among the column's distinct values."""
    values = np.asarray(column) if column and isinstance(column[0], (int, float)) else None
    if values is not None and values.dtype.kind in "fiu":
        return np.unique(values, return_inverse=True)[1]
    codes: dict[str, int] = {}
    return np.asarray([codes.setdefault(v if isinstance(v, str) else repr(v), len(codes))
                       for v in column], dtype=np.int64)


def _combinations(columns: dict[str, list], runs: int) -> tuple[np.ndarray, list[int]]:
    """Each sample's combination number of the ``columns``' values, and the
    first sample of each combination."""
    ids = np.zeros(runs, dtype=np.int64)
    for column in columns.values():
        code = _codes(column)
        ids = np.unique(ids * (int(code.max()) + 1) + code, return_inverse=True)[1]
    _, first = np.unique(ids, return_index=True)
    return ids, first.tolist()


def first_refused(base: Config, samples: list[dict], columns: dict[str, list],
                  drawn: set[str]) -> ConfigError | None:
    """The error naming the first of ``samples`` the configuration ``base``
    refuses, or None.

    ``columns`` holds each varied key's values (one per sample), ``drawn``
    the keys whose values come from a continuous or integer draw (not a
    ``choice``).
    """
    runs = len(samples)
    own = [k for k in columns if k in OWN_RULES and k in drawn]
    coupled = {k: v for k, v in columns.items() if k not in own}
    corner_keys = [k for k in own if k in CONTROLLER_READ]
    ids, firsts = _combinations(coupled, runs)
    n_corners = 2 ** len(corner_keys)
    if len(corner_keys) > _MAX_CORNER_KEYS or len(firsts) * n_corners >= runs:
        return _scan(base, samples, range(runs))
    suspect = np.zeros(runs, dtype=bool)
    for k in own:
        suspect |= OWN_RULES[k](np.asarray(columns[k]))
    kept = ~suspect if not suspect.all() else suspect  # the values their own rules keep
    ends = [(float(np.min(np.asarray(columns[k])[kept])),
             float(np.max(np.asarray(columns[k])[kept]))) for k in corner_keys]
    refused = []
    for c, first in enumerate(firsts):
        values = {k: samples[first][k] for k in coupled}
        for corner in range(n_corners):
            point = {k: ends[j][(corner >> j) & 1] for j, k in enumerate(corner_keys)}
            try:
                base.with_values({**values, **point})
            except ConfigError:
                refused.append(c)
                break
    if refused:
        suspect |= np.isin(ids, refused)
    return _scan(base, samples, np.flatnonzero(suspect))
