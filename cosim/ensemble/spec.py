"""The ensemble spec: what to vary, how to sample it, which presets and scenarios run.

An ensemble spec is a configuration file (every table of ``docs/cosim.md``:
the base configuration of every run) with two more tables::

    [ensemble]
    runs = 1000                 # sample points
    sampling = "random"         # random | lhs | sobol | grid
    seed = 0                    # seeds the sampling
    presets = ["fuzzy", "pd"]   # every sample point runs every preset ...
    scenarios = ["disturbed"]   # ... in every scenario, with the same draws
    chunk_size = 25             # runs per task

    [ensemble.vary]
    "simulation.seed" = "per_run"
    "plant.m" = {uniform = [1.35, 1.65]}
    "plant.Ix" = {normal = [0.0015, 0.0001], clip = [0.001, 0.002]}
    "trajectory.kind" = {choice = ["spiral", "figure_eight"]}

The distributions (each maps a uniform number u in [0, 1) of the sampling
design through its inverse CDF, so that ``lhs`` and ``sobol`` stratify every
key):

``{uniform = [lo, hi]}``
    a number key; on a ``grid`` it needs ``levels = n`` (n points lo..hi).
``{normal = [mean, std]}``, optionally ``clip = [lo, hi]``
    a number key; ``clip`` truncates the normal to [lo, hi] (the normal
    conditioned on the interval, ``scipy.stats.truncnorm``): a draw is never
    moved onto a bound, so no probability piles up there. Not on a grid.
``{integers = [lo, hi]}``
    an integer key: every integer lo..hi equally likely.
``{choice = [a, b, ...]}``
    any key: one of the values, equally likely.
``"per_run"``
    a seed key (``simulation.seed``, ``disturbance.seed``, ...): the sample
    point's index 0, 1, 2, ... (not a draw; not a dimension of the design).

Sampling: ``random`` (independent uniform draws, ``numpy.random``),
``lhs`` (Latin hypercube, ``scipy.stats.qmc``), ``sobol`` (Saltelli's
design for Sobol indices, ``SALib.sample.sobol`` over scrambled Sobol'
points: ``runs`` must be N (D + 2) for D drawn keys and N a power of 2),
``grid`` (every combination of the keys' levels; ``runs`` is their product).

Every sample point is checked as a configuration before any run: a value a
key cannot take is refused naming the key, the distribution and the sample.
"""
from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config, config_from_dict
from ..schema import FREE_TABLES, TYPES, check_preset, check_scenario
from ..checks import ConfigError, check_distinct, check_integer, fingerprint, read_toml
from .samplecheck import first_refused

__all__ = ["EnsembleSpec", "load_spec", "spec_from_dict", "SAMPLINGS", "DISTRIBUTIONS",
           "MAX_RUNS"]

SAMPLINGS = ("random", "lhs", "sobol", "grid")
DISTRIBUTIONS = ("uniform", "normal", "integers", "choice")
#: Most sample points of one ensemble (each runs every preset and scenario).
MAX_RUNS = 1_000_000
#: Most runs in one task.
MAX_CHUNK = 10_000
ENSEMBLE_KEYS = ("runs", "sampling", "seed", "presets", "scenarios", "chunk_size", "vary")
DEFAULTS = {"runs": 100, "sampling": "random", "seed": 0, "presets": ["fuzzy", "pd"],
            "scenarios": ["disturbed"], "chunk_size": 25}


def _key(name: str) -> str:
    return f'ensemble.vary."{name}"'


def key_type(name: str) -> str:
    """The configuration type of a key a spec varies (``number``, ``integer``,
    ``string``, ...), or a ConfigError naming it."""
    if not isinstance(name, str):
        raise ConfigError("ensemble.vary", name, "a key must be a string")
    if name in TYPES:
        return TYPES[name]
    table, _, leaf = name.rpartition(".")
    if table in FREE_TABLES and FREE_TABLES[table] is not None and leaf in FREE_TABLES[table]:
        return "number"
    parts = name.split(".")
    own = parts[0] == "presets" and parts[2:3] == ["fuzzy"]  # presets.<name>.fuzzy...
    if own or (parts[0] == "fuzzy" and len(parts) > 1):
        raise ConfigError(_key(name), name, "the fuzzy rule bases cannot be varied by an "
                                             "ensemble (vary them in a [fuzzy] or "
                                             "[presets.<name>.fuzzy] table per file)")
    raise ConfigError(_key(name), name, "not a configuration key (docs/cosim.md lists them: "
                                         "e.g. plant.m, simulation.seed, trajectory.kind)")


@dataclass(frozen=True)
class Distribution:
    """One varied key: its distribution, parameters and grid levels."""

    key: str
    kind: str  # uniform | normal | integers | choice | per_run
    params: tuple = ()
    clip: tuple | None = None
    levels: int | None = None

    def describe(self) -> Any:
        """The distribution as the spec gives it (for ensemble.json and the report)."""
        if self.kind == "per_run":
            return "per_run"
        out: dict[str, Any] = {self.kind: list(self.params)}
        if self.clip is not None:
            out["clip"] = list(self.clip)
        if self.levels is not None:
            out["levels"] = self.levels
        return out

    def from_unit(self, u: np.ndarray) -> list:
        """The values at the uniform numbers ``u`` in [0, 1) (the inverse CDF)."""
        u = np.asarray(u, dtype=float)
        if self.kind == "uniform":
            lo, hi = self.params
            return (lo + u * (hi - lo)).tolist()
        if self.kind == "normal":
            from scipy import stats
            mean, std = self.params
            # u = 0 exactly (a probability-zero draw) would give -inf: the smallest float
            u = np.clip(u, np.nextafter(0.0, 1.0), np.nextafter(1.0, 0.0))
            if self.clip is None:
                return np.asarray(stats.norm.ppf(u, mean, std), dtype=float).tolist()
            a, b = ((c - mean) / std for c in self.clip)
            v = stats.truncnorm.ppf(u, a, b, loc=mean, scale=std)
            return np.clip(v, *self.clip).astype(float).tolist()  # rounding only: ppf is inside
        n = self.params[1] - self.params[0] + 1 if self.kind == "integers" else len(self.params)
        k = np.minimum((u * n).astype(np.int64), n - 1)
        if self.kind == "integers":
            return [self.params[0] + i for i in k.tolist()]
        if all(isinstance(v, (str, int, float)) for v in self.params):  # immutable: shared
            return [self.params[i] for i in k.tolist()]
        return [copy.deepcopy(self.params[i]) for i in k.tolist()]

    def grid_size(self) -> int:
        """How many levels :meth:`grid` has, without building them."""
        if self.kind == "uniform":
            return self.levels
        if self.kind == "integers":
            return self.params[1] - self.params[0] + 1
        return len(self.params)

    def grid(self) -> list:
        """The levels of this key on a ``grid``."""
        if self.kind == "uniform":
            return [float(v) for v in np.linspace(*self.params, self.levels)]
        if self.kind == "integers":
            return list(range(self.params[0], self.params[1] + 1))
        return list(copy.deepcopy(self.params))  # choice (normal is refused on a grid)

    def extremes(self) -> list:
        """The values at the ends of the support (checked as configurations first)."""
        if self.kind in ("uniform", "integers"):
            return list(self.params)
        if self.kind == "normal":
            return list(self.clip) if self.clip is not None else [self.params[0]]
        return list(self.params)


def _number(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(key, v, "must be a finite number")
    return float(v)


def _pair(key: str, v: Any, what: str) -> tuple:
    if not isinstance(v, list) or len(v) != 2:
        raise ConfigError(key, v, f"must be [{what}]")
    return tuple(v)


def distribution(name: str, given: Any, sampling: str) -> Distribution:
    """Parse and check one ``[ensemble.vary]`` entry."""
    kind_of_key = key_type(name)
    key = _key(name)
    if given == "per_run":
        if not name.split(".")[-1] == "seed":
            raise ConfigError(key, given, "per_run is for a seed key (simulation.seed, "
                                          "disturbance.seed, noise.seed, wind.seed)")
        return Distribution(name, "per_run")
    if not isinstance(given, dict):
        raise ConfigError(key, given, "must be a distribution table, e.g. {uniform = [lo, hi]}, "
                                      "or \"per_run\" for a seed")
    kinds = [k for k in given if k in DISTRIBUTIONS]
    extra = [k for k in given if k not in DISTRIBUTIONS + ("clip", "levels")]
    if extra:
        raise ConfigError(f"{key}.{extra[0]}", given[extra[0]],
                          f"unknown distribution or option (known: {', '.join(DISTRIBUTIONS)}; "
                          "options clip, levels)")
    if len(kinds) != 1:
        raise ConfigError(key, given, f"must give exactly one distribution of "
                                      f"{', '.join(DISTRIBUTIONS)}")
    kind = kinds[0]
    value = given[kind]
    clip = levels = None
    for option, allowed in (("clip", "normal"), ("levels", "uniform")):
        if option in given and kind != allowed:
            raise ConfigError(f"{key}.{option}", given[option], f"applies to {allowed} only")
    numeric = kind_of_key in ("number", "integer")
    if kind in ("uniform", "normal") and kind_of_key != "number":
        raise ConfigError(key, given, f"{kind} needs a number key; {name} is a {kind_of_key} "
                                      "(use choice" + (" or integers" if kind_of_key == "integer"
                                                       else "") + ")")
    if kind == "integers" and kind_of_key != "integer":
        raise ConfigError(key, given, f"integers needs an integer key; {name} is a "
                                      f"{kind_of_key}" + (" (use uniform)" if numeric else ""))
    if kind == "uniform":
        lo, hi = (_number(f"{key}.uniform", v) for v in _pair(f"{key}.uniform", value, "lo, hi"))
        if not lo < hi:
            raise ConfigError(f"{key}.uniform", value, "must be [lo, hi] with lo < hi")
        params: tuple = (lo, hi)
        if "levels" in given:
            levels = given["levels"]
            if isinstance(levels, bool) or not isinstance(levels, int) or levels < 2:
                raise ConfigError(f"{key}.levels", levels, "must be an integer >= 2")
        elif sampling == "grid":
            raise ConfigError(key, given, "a uniform key on a grid needs levels = n "
                                          "(n points from lo to hi)")
    elif kind == "normal":
        mean, std = (_number(f"{key}.normal", v) for v in _pair(f"{key}.normal", value,
                                                                "mean, std"))
        if not std > 0:
            raise ConfigError(f"{key}.normal", value, "the standard deviation must be > 0")
        params = (mean, std)
        if sampling == "grid":
            raise ConfigError(key, given, "a normal has no grid levels: on a grid use uniform "
                                          "with levels, or choice")
        if "clip" in given:
            lo, hi = (_number(f"{key}.clip", v) for v in _pair(f"{key}.clip", given["clip"],
                                                               "lo, hi"))
            if not lo < hi:
                raise ConfigError(f"{key}.clip", given["clip"], "must be [lo, hi] with lo < hi")
            if not lo <= mean <= hi:
                raise ConfigError(f"{key}.clip", given["clip"],
                                  f"must contain the mean {mean:g}")
            clip = (lo, hi)
    elif kind == "integers":
        pair = _pair(f"{key}.integers", value, "lo, hi")
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in pair) or \
                pair[0] > pair[1]:
            raise ConfigError(f"{key}.integers", value, "must be [lo, hi], integers, lo <= hi")
        params = pair
    else:
        if not isinstance(value, list) or not value:
            raise ConfigError(f"{key}.choice", value, "must be a non-empty list of values")
        for i, v in enumerate(value):
            if value.index(v) != i:
                raise ConfigError(f"{key}.choice[{i}]", v, "listed twice")
        params = tuple(float(v) if kind_of_key == "number" and isinstance(v, int)
                       and not isinstance(v, bool) else v for v in value)
    return Distribution(name, kind, params, clip, levels)


@dataclass
class EnsembleSpec:
    """A checked ensemble spec: the base configuration, the sampling, the runs.

    ``samples`` holds one dict ``{key: value}`` per sample point, every one
    checked as a configuration; ``varied`` the keys, in the spec's order.
    """

    base: Config
    runs: int
    sampling: str
    seed: int
    presets: list[str]
    scenarios: list[str]
    chunk_size: int
    vary: dict[str, Distribution] = field(default_factory=dict)
    samples: list[dict[str, Any]] = field(default_factory=list)
    source: str | None = None
    #: the spec's tables as given (a resumed ensemble checks them again)
    given: dict = field(default_factory=dict, repr=False)

    @property
    def varied(self) -> list[str]:
        return list(self.vary)

    @property
    def drawn(self) -> list[str]:
        """The keys that are dimensions of the sampling design (not per_run)."""
        return [k for k, d in self.vary.items() if d.kind != "per_run"]

    @property
    def n_runs(self) -> int:
        """Runs in all: sample points x presets x scenarios."""
        return self.runs * len(self.presets) * len(self.scenarios)

    def describe(self) -> dict[str, Any]:
        """The spec as plain data (ensemble.json, summary.json, the report)."""
        return {"runs": self.runs, "sampling": self.sampling, "seed": self.seed,
                "presets": list(self.presets), "scenarios": list(self.scenarios),
                "chunk_size": self.chunk_size,
                "vary": {k: d.describe() for k, d in self.vary.items()},
                "source": self.source}

    def fingerprint(self) -> str:
        """A digest of everything the runs depend on but the FMUs: the base
        configuration (its ``[blocks]`` without their files, which are
        hashed as the plant is), the spec and the sample points."""
        base = dict(self.base.data)
        base["blocks"] = {name: {k: v for k, v in table.items() if k != "fmu"}
                          for name, table in base.get("blocks", {}).items()}
        data = {"base": base, **self.describe(), "samples": self.samples}
        data.pop("source")
        return fingerprint(data)

    def config_of(self, sample: int) -> Config:
        """The configuration of one sample point."""
        return self.base.with_values(self.samples[sample])

    def with_runs(self, runs: int) -> "EnsembleSpec":
        """The same spec with another number of sample points (``--runs``)."""
        data = copy.deepcopy(self.given)
        data["ensemble"]["runs"] = runs
        return spec_from_dict(data, self.source)



def _names(key: str, value: Any, default: list[str], check) -> list[str]:
    if value is None:
        return list(default)
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ConfigError(key, value, "must be a non-empty list of names")
    for i, v in enumerate(value):
        check(v, f"{key}[{i}]")
    return check_distinct(key, list(value))


def _unit_design(spec: dict, drawn: list[Distribution], runs: int) -> np.ndarray:
    """The uniform numbers of the design: one row per sample, one column per drawn key."""
    d, seed, sampling = len(drawn), spec["seed"], spec["sampling"]
    if sampling == "random":
        return np.random.default_rng(seed).random((runs, d))
    if sampling == "lhs":
        from scipy.stats import qmc
        return qmc.LatinHypercube(d=d, rng=np.random.default_rng(seed)).random(runs)
    from SALib.sample import sobol
    from .statistics import unit_problem
    base = runs // (d + 2)
    return sobol.sample(unit_problem([x.key for x in drawn]), base, calc_second_order=False,
                        scramble=True, seed=seed)


def _check_sobol(runs: int, d: int) -> None:
    if d == 0:
        raise ConfigError("ensemble.sampling", "sobol", "needs at least one drawn key in "
                                                        "[ensemble.vary] (per_run is not drawn)")
    base, rest = divmod(runs, d + 2)
    if rest or base < 2 or base & (base - 1):
        lower = 2 ** max(1, int(math.log2(max(runs // (d + 2), 1))))
        raise ConfigError("ensemble.runs", runs,
                          f"sobol sampling of {d} drawn key{'s' * (d > 1)} needs runs = N x "
                          f"{d + 2} with N a power of 2 >= 2 (e.g. {lower * (d + 2)} or "
                          f"{2 * lower * (d + 2)})")


def spec_from_dict(data: dict[str, Any], source: str | None = None) -> EnsembleSpec:
    """Check an ensemble spec given as nested dicts (the TOML schema)."""
    data = copy.deepcopy(data)
    if "ensemble" not in data:
        raise ConfigError("ensemble", None, "an ensemble spec needs an [ensemble] table")
    ens = data.pop("ensemble")
    if not isinstance(ens, dict):
        raise ConfigError("ensemble", ens, "must be a table")
    for k in ens:
        if k not in ENSEMBLE_KEYS:
            raise ConfigError(f"ensemble.{k}", ens[k], f"unknown key (allowed here: "
                                                       f"{', '.join(ENSEMBLE_KEYS)})")
    spec = {**DEFAULTS, **{k: v for k, v in ens.items() if k != "vary"}}
    if spec["sampling"] not in SAMPLINGS:
        raise ConfigError("ensemble.sampling", spec["sampling"],
                          f"unknown sampling (known: {', '.join(SAMPLINGS)})")
    check_integer("ensemble.seed", spec["seed"], 0, 2**63 - 1)
    check_integer("ensemble.chunk_size", spec["chunk_size"], 1, MAX_CHUNK)
    base = config_from_dict(data, source)
    presets = _names("ensemble.presets", ens.get("presets"), DEFAULTS["presets"],
                     lambda v, k: check_preset(v, k, base["presets"]))
    scenarios = _names("ensemble.scenarios", ens.get("scenarios"), DEFAULTS["scenarios"],
                       lambda v, k: check_scenario(v, k))
    vary_given = ens.get("vary", {})
    if not isinstance(vary_given, dict):
        raise ConfigError("ensemble.vary", vary_given, "must be a table: key = distribution")
    vary = {name: distribution(name, d, spec["sampling"]) for name, d in vary_given.items()}
    drawn = [d for d in vary.values() if d.kind != "per_run"]

    if spec["sampling"] == "grid":
        runs = math.prod(d.grid_size() for d in drawn)  # bounded before a level is built
        if "runs" in ens and ens["runs"] != runs:
            raise ConfigError("ensemble.runs", ens["runs"],
                              f"a grid's runs are the product of its levels, {runs}: leave "
                              "runs out or set it to that")
        if runs > MAX_RUNS:
            sizes = ", ".join(f"{d.key} {d.grid_size()}" for d in drawn)
            raise ConfigError("ensemble.vary", runs, f"a grid of {runs} runs (the product of "
                                                     f"the levels: {sizes}); at most {MAX_RUNS}")
        grids = [d.grid() for d in drawn]
        drawn_columns = [list(c) for c in zip(*itertools.product(*grids))] if drawn else []
    else:
        runs = check_integer("ensemble.runs", spec["runs"], 1, MAX_RUNS)
        if spec["sampling"] == "sobol":
            _check_sobol(runs, len(drawn))
        u = _unit_design(spec, drawn, runs) if drawn else np.zeros((runs, 0))
        drawn_columns = [d.from_unit(u[:, j]) for j, d in enumerate(drawn)]
    for d in drawn:  # the ends of each distribution first: the message names it
        for v in d.extremes():
            try:
                base.with_values({d.key: v})
            except ConfigError as exc:
                raise ConfigError(_key(d.key), d.describe(),
                                  f"takes the value {v!r}, which is refused: {exc}") from None
    by_key = dict(zip([d.key for d in drawn], drawn_columns))
    columns = {k: by_key[k] if d.kind != "per_run" else list(range(runs)) for k, d in vary.items()}
    samples = [dict(zip(columns, values)) for values in zip(*columns.values())] if vary \
        else [{} for _ in range(runs)]
    refused = first_refused(base, samples, columns,
                            {k for k, d in vary.items() if d.kind != "choice"})
    if refused is not None:
        raise refused
    return EnsembleSpec(base=base, runs=runs, sampling=spec["sampling"], seed=spec["seed"],
                        presets=presets, scenarios=scenarios, chunk_size=spec["chunk_size"],
                        vary=vary, samples=samples, source=source,
                        given={"ensemble": ens, **data})


def load_spec(path: str | Path, key: str = "--config") -> EnsembleSpec:
    """Load and check an ensemble spec file (a configuration with ``[ensemble]``)."""
    data = read_toml(path, key)
    if "ensemble" not in data:
        raise ConfigError(key, str(path), "is not an ensemble spec: it has no [ensemble] table "
                                          "(docs/ensembles.md)")
    return spec_from_dict(data, source=str(path))
