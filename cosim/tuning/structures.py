"""The controller structures a tuner can tune, and their parameters.

A structure is a preset of ``controllers.presets`` and the parameters the
optimiser may change, each with its bounds and its published value (the
study's first trial, and CMA-ES's starting point). A trial's values become
configuration tables with :meth:`Structure.tables`; those tables, put on top
of the tuning's base configuration, are what ``best.toml`` holds.

| structure        | preset           | parameters                                   |
|------------------|------------------|----------------------------------------------|
| `pd`             | `pd`             | kp, kd ([3]'s structure)                     |
| `fixed`          | `fixed_mid`      | kp, kd (the fuzzy preset's structure)        |
| `fuzzy`          | `fuzzy`          | membership centres and output ranges         |
| `fuzzy_adaptive` | `fuzzy_adaptive` | as `fuzzy` (with the adaptive thrust law)    |

Fixed gains range over [0.01, 8] (log scale); a fuzzy output range
[low, low + span] has low and span in [0.01, 4], so both reach the same
gains. The fuzzy membership functions are triangles with shoulders at the
range ends; the three inner centres of each input and output are kept in
order by their parameterisation (:func:`ordered_centres`), and the error
and error-rate inputs are shared by the Kp and Kd systems, as in the paper.
``rules=True`` adds the 2 x 25 rule consequents as categorical parameters.
``include_inner=True`` adds the SMC and HSMC gains, within a factor 5 of
Table 3's values (log scale).
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any

from controllers.attitude_smc import AttitudeSMC
from controllers.fuzzy import (ERROR_RANGE, ERROR_RATE_RANGE, INPUT_LABELS, KD_RANGE, KP_RANGE,
                               OUTPUT_LABELS, TABLE_KD, TABLE_KP)
from controllers.presets import PRESETS
from controllers.thrust_hsmc import ThrustHSMC

from ..schema import ATTITUDE_GAINS
from ..checks import ConfigError

__all__ = ["Parameter", "Structure", "STRUCTURES", "structure", "ordered_centres",
           "triangles"]

#: Bounds of a fixed gain; of a fuzzy output range's low end and of its span
#: (so that fuzzy gains reach the same [0.01, 8]).
GAIN_BOUNDS = (0.01, 8.0)
LOW_BOUNDS = (0.01, 4.0)
SPAN_BOUNDS = (0.01, 4.0)
#: Bounds of a centre parameter (a fraction of the room left, see ordered_centres).
CENTRE_BOUNDS = (0.1, 0.9)
#: The inner gains range over [value / INNER_FACTOR, value * INNER_FACTOR].
INNER_FACTOR = 5.0
THRUST_TUNED = ("c_x", "c_y", "c_z", "lambda1", "lambda2", "K", "eta")


@dataclass(frozen=True)
class Parameter:
    """One tuned parameter: a float in [low, high] (log scale if ``log``), or
    one of ``choices``; ``start`` is the published value."""

    name: str
    start: Any
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple | None = None

    def distribution(self):
        """The optuna distribution of this parameter."""
        import optuna
        if self.choices is not None:
            return optuna.distributions.CategoricalDistribution(self.choices)
        return optuna.distributions.FloatDistribution(self.low, self.high, log=self.log)


def ordered_centres(lo: float, hi: float, m: float, a: float, b: float) -> list[float]:
    """Five ordered centres over [lo, hi]: the ends, the middle one at the
    fraction ``m`` of the range, the second at the fraction ``a`` of the way
    from ``lo`` to it, the fourth at ``b`` of the way from it to ``hi``.
    Fractions in (0, 1) keep the centres strictly in order; m = a = b = 0.5
    gives the paper's evenly spaced centres."""
    mid = lo + m * (hi - lo)
    return [lo, lo + a * (mid - lo), mid, mid + b * (hi - mid), hi]


def triangles(centres: list[float], labels) -> dict[str, list[float]]:
    """Triangles peaking at ``centres``, each reaching 0 at its neighbours'
    centres, shoulders at the ends (a ``[fuzzy]`` membership table)."""
    n = len(centres)
    return {lab: [centres[max(k - 1, 0)], centres[k], centres[min(k + 1, n - 1)]]
            for k, lab in enumerate(labels)}


def _defaults(cls, names) -> dict[str, float]:
    sig = inspect.signature(cls.__init__).parameters
    return {n: float(sig[n].default) for n in names}


def _inner_parameters() -> tuple[Parameter, ...]:
    out = []
    for table, values in (("attitude", _defaults(AttitudeSMC, ATTITUDE_GAINS)),
                          ("thrust", _defaults(ThrustHSMC, THRUST_TUNED))):
        for name, v in values.items():
            out.append(Parameter(f"{table}.{name}", v, v / INNER_FACTOR, v * INNER_FACTOR,
                                 log=True))
    return tuple(out)


def _centre_parameters(prefix: str) -> tuple[Parameter, ...]:
    return tuple(Parameter(f"{prefix}_{p}", 0.5, *CENTRE_BOUNDS) for p in ("m", "a", "b"))


def _fuzzy_parameters(rules: bool) -> tuple[Parameter, ...]:
    out = [*_centre_parameters("error"), *_centre_parameters("error_rate")]
    for gain, (lo, hi) in (("kp", KP_RANGE), ("kd", KD_RANGE)):
        out += [Parameter(f"{gain}_low", lo, *LOW_BOUNDS, log=True),
                Parameter(f"{gain}_span", hi - lo, *SPAN_BOUNDS, log=True),
                *_centre_parameters(gain)]
    if rules:
        for gain, table in (("kp", TABLE_KP), ("kd", TABLE_KD)):
            out += [Parameter(f"{gain}_rule_{i}{j}", table[i][j], choices=OUTPUT_LABELS)
                    for i in range(len(INPUT_LABELS)) for j in range(len(INPUT_LABELS))]
    return tuple(out)


def _fuzzy_table(v: dict[str, Any], rules: bool) -> dict[str, Any]:
    """The ``[fuzzy]`` table of a trial's fuzzy values."""
    def centres(prefix, lo, hi):
        return ordered_centres(lo, hi, v[f"{prefix}_m"], v[f"{prefix}_a"], v[f"{prefix}_b"])

    inputs = {"error_mf": triangles(centres("error", *ERROR_RANGE), INPUT_LABELS),
              "error_rate_mf": triangles(centres("error_rate", *ERROR_RATE_RANGE), INPUT_LABELS)}
    table = {}
    for gain in ("kp", "kd"):
        lo = v[f"{gain}_low"]
        hi = lo + v[f"{gain}_span"]
        table[gain] = {**inputs, "output_range": [lo, hi],
                       "output_mf": triangles(centres(gain, lo, hi), OUTPUT_LABELS)}
        if rules:
            n = len(INPUT_LABELS)
            table[gain]["rules"] = [[v[f"{gain}_rule_{i}{j}"] for j in range(n)]
                                    for i in range(n)]
    return table


@dataclass(frozen=True)
class Structure:
    """A tunable structure: its preset and its parameters."""

    name: str
    preset: str
    description: str
    rules: bool = False
    include_inner: bool = False

    @property
    def gains(self) -> str:
        return PRESETS[self.preset].gains

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        if self.gains == "fixed":
            p = PRESETS[self.preset]
            own = (Parameter("kp", p.kp, *GAIN_BOUNDS, log=True),
                   Parameter("kd", p.kd, *GAIN_BOUNDS, log=True))
        else:
            own = _fuzzy_parameters(self.rules)
        return own + (_inner_parameters() if self.include_inner else ())

    @property
    def continuous(self) -> bool:
        """No categorical parameter (CMA-ES applies)."""
        return all(p.choices is None for p in self.parameters)

    def start(self) -> dict[str, Any]:
        """The published values (the first trial)."""
        return {p.name: p.start for p in self.parameters}

    def tables(self, values: dict[str, Any]) -> dict[str, Any]:
        """The configuration tables of ``values`` (``{"presets": {preset: ...}}``)."""
        own: dict[str, Any] = {}
        if self.gains == "fixed":
            own.update(kp=float(values["kp"]), kd=float(values["kd"]))
        else:
            own["fuzzy"] = _fuzzy_table(values, self.rules)
        for name, v in values.items():
            table, dot, gain = name.partition(".")
            if dot:
                own.setdefault(table, {})[gain] = float(v)
        return {"presets": {self.preset: own}}


_DESCRIPTIONS = {
    "pd": ("pd", "[3]'s PD-SMC-HSMC: fixed kp, kd, derivative on the velocity, no yaw rotation"),
    "fixed": ("fixed_mid", "the fuzzy preset's structure with fixed kp, kd (error-rate "
                           "derivative, yaw rotation)"),
    "fuzzy": ("fuzzy", "Fuzzy-PD-SMC-HSMC: the membership centres and output ranges of the "
                       "Kp and Kd systems"),
    "fuzzy_adaptive": ("fuzzy_adaptive", "as fuzzy, with the adaptive thrust law (not from "
                                         "the paper)"),
}
#: The structure names, in the order they are tuned and reported.
STRUCTURES = tuple(_DESCRIPTIONS)


def structure(name: Any, *, rules: bool = False, include_inner: bool = False,
              key: str = "--structure", policies: dict[str, str] | None = None) -> Structure:
    """The structure ``name``; an unknown name, or ``rules`` for a structure
    without a rule base, is a ConfigError naming ``key``, and so is a policy
    preset of ``policies`` (its name -> its file): a learned policy has no
    gains to tune."""
    if isinstance(name, str) and name in (policies or {}):
        raise ConfigError(key, name, f"preset {name} is a learned policy ({policies[name]}): it "
                                     f"has no gains to tune (structures: {', '.join(STRUCTURES)}"
                                     "; compare and ensemble run it beside them)")
    if not isinstance(name, str) or name not in _DESCRIPTIONS:
        raise ConfigError(key, name, f"unknown structure (known: {', '.join(STRUCTURES)})")
    preset, text = _DESCRIPTIONS[name]
    return Structure(name, preset, text, rules=rules and PRESETS[preset].gains == "fuzzy",
                     include_inner=include_inner)
