"""The tune spec: what is tuned, on which training set, checked on which test set.

A tune spec is a configuration file (every table of ``docs/cosim.md``: the
base configuration of every run) with a ``[tune]`` table::

    [tune]
    structures = ["pd", "fixed", "fuzzy"]  # each tuned with the same budget
    budget = 100                 # trials per structure
    seed = 0                     # seeds the sampler
    scenario = "disturbed"       # the scenario of every run
    chattering_weight = 1.0      # m of objective per N*m/s of roll/pitch chattering
    divergence_penalty = 10.0    # m: a run that diverged or failed counts this
    rules = false                # fuzzy: tune the rule consequents too
    include_inner = false        # also tune the SMC and HSMC gains

    [tune.train]                 # an ensemble's sampling: runs, sampling, seed, vary
    runs = 20
    sampling = "lhs"
    [tune.train.vary]
    "simulation.seed" = {integers = [0, 9999]}
    "plant.m" = {uniform = [1.35, 1.65]}

    [tune.test]                  # held out: never seen by the optimiser
    runs = 100
    [tune.test.vary]
    "simulation.seed" = {integers = [10000, 19999]}

The objective of a trial (to be minimised) is the mean over the training
runs of ``(rmse_x + rmse_y) / 2 + chattering_weight * (chattering_U2 +
chattering_U3) / 2``, where a run that did not complete counts
``divergence_penalty`` instead (:func:`cosim.tuning.study.objective`).
``train`` and ``test`` take the keys ``runs``, ``sampling``, ``seed`` and
``vary`` of an ensemble spec (``docs/ensembles.md``); a test sample point
equal to a training one is refused, so the test set is held out.
"""
from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..config import Config
from ..schema import POLICY_KEY, check_scenario
from ..checks import ConfigError, check_distinct, check_integer, fingerprint, read_toml
from ..ensemble.spec import EnsembleSpec, spec_from_dict
from .structures import STRUCTURES, Structure, structure

__all__ = ["TuneSpec", "load_tune_spec", "tune_spec_from_dict", "spec_policies", "DEFAULT_TUNE",
           "MAX_BUDGET"]

#: Most trials of one structure.
MAX_BUDGET = 100_000
SET_KEYS = ("runs", "sampling", "seed", "vary")
TUNE_KEYS = ("structures", "budget", "seed", "scenario", "chattering_weight",
             "divergence_penalty", "rules", "include_inner", "train", "test")
#: The ``[tune]`` table of a spec that gives none of its keys.
DEFAULT_TUNE: dict[str, Any] = {
    "structures": ["pd", "fixed", "fuzzy"],
    "budget": 100,
    "seed": 0,
    "scenario": "disturbed",
    "chattering_weight": 1.0,
    "divergence_penalty": 10.0,
    "rules": False,
    "include_inner": False,
    # training: disturbance seeds, spiral shapes and unmodelled masses
    "train": {"runs": 20, "sampling": "lhs", "seed": 1, "vary": {
        "simulation.seed": {"integers": [0, 9999]},
        "trajectory.spiral.radius": {"uniform": [0.6, 1.4]},
        "trajectory.spiral.period": {"uniform": [8.0, 14.0]},
        "plant.m": {"uniform": [1.35, 1.65]}}},
    # held out: other seeds, spiral shapes and masses of the same ranges
    "test": {"runs": 100, "sampling": "lhs", "seed": 2, "vary": {
        "simulation.seed": {"integers": [10000, 19999]},
        "trajectory.spiral.radius": {"uniform": [0.6, 1.4]},
        "trajectory.spiral.period": {"uniform": [8.0, 14.0]},
        "plant.m": {"uniform": [1.35, 1.65]}}},
}


@dataclass(frozen=True)
class TuneSpec:
    """A checked tune spec.

    ``train`` and ``test`` are ensemble specs over every structure's preset
    (a trial runs ``train`` with its structure's preset only).
    """

    base: Config
    structures: tuple[Structure, ...]
    budget: int
    seed: int
    scenario: str
    chattering_weight: float
    divergence_penalty: float
    rules: bool
    include_inner: bool
    train: EnsembleSpec
    test: EnsembleSpec
    source: str | None = None
    #: the base configuration's tables as given (best.toml starts from them)
    base_tables: dict = field(default_factory=dict, repr=False)
    given: dict = field(default_factory=dict, repr=False)

    def objective_fingerprint(self, s: Structure) -> str:
        """A digest of what a trial's objective depends on, as the spec gives
        it: the base configuration's tables, the training set, the scenario,
        the weights and the structure's parameters. A study continues only
        with the same (defaults that a later version adds do not count)."""
        data = {"base": self.base_tables, "train": self.given.get("tune", {}).get(
                    "train", DEFAULT_TUNE["train"]),
                "scenario": self.scenario, "chattering_weight": self.chattering_weight,
                "divergence_penalty": self.divergence_penalty, "structure": s.name,
                "parameters": [(p.name, p.low, p.high, p.log, p.choices) for p in s.parameters]}
        return fingerprint(data)

    def trial_spec(self, s: Structure, changes: dict[str, Any]) -> EnsembleSpec:
        """The training ensemble of one trial: ``s``'s preset, the base with ``changes``."""
        return replace(self.train, base=self.base.with_values(changes), presets=[s.preset])

    def tuned_tables(self, best: dict[str, dict[str, Any]]) -> dict[str, Any]:
        """The base configuration's tables with the tables of every structure
        in ``best`` (structure name -> its parameters) on top: ``best.toml``."""
        tables = copy.deepcopy(self.base_tables)
        for name in spec_policies(tables):  # found from the output folder too: its absolute path
            tables["presets"][name][POLICY_KEY] = self.base["presets"][name][POLICY_KEY]
        for s in self.structures:
            if s.name in best:
                _merge(tables, s.tables(best[s.name]))
        return tables

    def with_options(self, *, structures=None, budget=None, rules=None,
                     include_inner=None) -> "TuneSpec":
        """The spec with the command line's choices in place of the file's."""
        data = copy.deepcopy(self.given)
        tune = data.setdefault("tune", {})
        for key, value in (("structures", structures), ("budget", budget), ("rules", rules),
                           ("include_inner", include_inner)):
            if value is not None:
                tune[key] = value
        return tune_spec_from_dict(data, self.source)

    def describe(self) -> dict[str, Any]:
        """The spec as plain data (tune.json, summary.json, the report)."""
        return {"structures": [s.name for s in self.structures], "budget": self.budget,
                "seed": self.seed, "scenario": self.scenario,
                "chattering_weight": self.chattering_weight,
                "divergence_penalty": self.divergence_penalty, "rules": self.rules,
                "include_inner": self.include_inner,
                "train": self.train.describe(), "test": self.test.describe(),
                "source": self.source}


def _merge(base: dict, upd: dict) -> None:
    for k, v in upd.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            _merge(base[k], v)
        else:
            base[k] = copy.deepcopy(v)


def _number(key: str, value: Any, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(key, value, "must be a finite number")
    if value < 0 or (positive and value == 0):
        raise ConfigError(key, value, "must be > 0" if positive else "must be >= 0")
    return float(value)


def _flag(key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(key, value, "must be true or false")
    return value


def _set(name: str, given: Any, base: dict, presets: list[str], scenario: str,
         source: str | None) -> EnsembleSpec:
    """The ensemble spec of ``[tune.<name>]``; its errors name ``tune.<name>.*``."""
    key = f"tune.{name}"
    if not isinstance(given, dict):
        raise ConfigError(key, given, "must be a table (runs, sampling, seed, vary)")
    for k in given:
        if k not in SET_KEYS:
            raise ConfigError(f"{key}.{k}", given[k], f"unknown key (allowed here: "
                                                      f"{', '.join(SET_KEYS)})")
    ensemble = {**given, "presets": presets, "scenarios": [scenario]}
    if name == "train":  # a trial is one task per worker: one chunk
        runs = given.get("runs", 1)
        ensemble["chunk_size"] = runs if isinstance(runs, int) and 1 <= runs <= 10_000 else 1
    try:
        return spec_from_dict({**base, "ensemble": ensemble}, source)
    except ConfigError as exc:
        if not exc.key.startswith("ensemble"):
            raise
        where = key + exc.key[len("ensemble"):]
        raise ConfigError(where, exc.value, exc.problem) from None


def tune_spec_from_dict(data: dict[str, Any], source: str | None = None) -> TuneSpec:
    """Check a tune spec given as nested dicts (the TOML schema)."""
    data = copy.deepcopy(data)
    given = copy.deepcopy(data)
    tune = data.pop("tune", {})
    if not isinstance(tune, dict):
        raise ConfigError("tune", tune, "must be a table")
    for k in tune:
        if k not in TUNE_KEYS:
            raise ConfigError(f"tune.{k}", tune[k], f"unknown key (allowed here: "
                                                    f"{', '.join(TUNE_KEYS)})")
    t = {**DEFAULT_TUNE, **tune}
    rules = _flag("tune.rules", t["rules"])
    include_inner = _flag("tune.include_inner", t["include_inner"])
    names = t["structures"]
    if not isinstance(names, list) or not names:
        raise ConfigError("tune.structures", names, f"must be a non-empty list of structures "
                                                    f"(known: {', '.join(STRUCTURES)})")
    policies = spec_policies(data)
    structures = tuple(structure(n, rules=rules, include_inner=include_inner,
                                 key=f"tune.structures[{i}]", policies=policies)
                       for i, n in enumerate(names))
    check_distinct("tune.structures", [s.name for s in structures])
    if rules and all(s.continuous for s in structures):
        raise ConfigError("tune.rules", rules, "tunes the rule consequents of the fuzzy "
                                               "structures, and tune.structures has none")
    scenario = check_scenario(t["scenario"], "tune.scenario")
    presets = [s.preset for s in structures]
    train = _set("train", t["train"], data, presets, scenario, source)
    test = _set("test", t["test"], data, presets, scenario, source)
    held = {json.dumps(p, sort_keys=True): i for i, p in enumerate(train.samples)}
    for i, p in enumerate(test.samples):
        j = held.get(json.dumps(p, sort_keys=True))
        if j is not None:
            raise ConfigError(f"tune.test sample {i}", p, f"equals training sample {j}: the "
                                                          "test set must be held out (draw its "
                                                          "seeds from another range)")
    return TuneSpec(base=train.base, structures=structures,
                    budget=check_integer("tune.budget", t["budget"], 1, MAX_BUDGET),
                    seed=check_integer("tune.seed", t["seed"], 0, 2**32 - 1),
                    scenario=scenario,
                    chattering_weight=_number("tune.chattering_weight", t["chattering_weight"],
                                              False),
                    divergence_penalty=_number("tune.divergence_penalty",
                                               t["divergence_penalty"], True),
                    rules=rules, include_inner=include_inner, train=train, test=test,
                    source=source, base_tables=data, given=given)


def spec_policies(data: dict[str, Any]) -> dict[str, str]:
    """The policy presets of a tune spec's tables (``[presets.<name>] policy``):
    name -> its file as written (none where the tables are not yet checked)."""
    presets = data.get("presets")
    return {name: t[POLICY_KEY] for name, t in presets.items()
            if isinstance(t, dict) and POLICY_KEY in t} if isinstance(presets, dict) else {}


def load_tune_spec(path: str | Path | None, key: str = "--config") -> TuneSpec:
    """Load and check a tune spec file (None: the defaults, :data:`DEFAULT_TUNE`)."""
    if path is None:
        return tune_spec_from_dict({})
    data = read_toml(path, key)
    if "ensemble" in data:
        raise ConfigError(key, str(path), "is an ensemble spec ([ensemble]); a tune spec has "
                                          "[tune], [tune.train] and [tune.test]")
    return tune_spec_from_dict(data, source=str(path))
