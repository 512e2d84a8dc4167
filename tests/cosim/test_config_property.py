"""The configuration loader on arbitrary input: a valid ``Config`` or a
``ConfigError``, never another exception.

Every key of the schema (tables, leaves, the free tables' names, the fuzzy
rule base's keys, and unknown ones) gets arbitrary TOML values (booleans,
integers beyond 64 bits, floats with inf and nan, strings, dates and times,
arrays, inline tables) or values of the key's own type at its edges; and
``load_config`` gets arbitrary bytes and mutations of ``configs/paper.toml``.
A configuration that loads must also be one a run can use: its numbers are
finite and its lists of presets and scenarios free of duplicates.
"""
import math
from pathlib import Path

from hypothesis import HealthCheck, given, settings, strategies as st

from cosim.config import Config, config_from_dict, load_config
from cosim.schema import ATTITUDE_GAINS, DEFAULTS, FMU_PARAMETERS, MODEL_PARAMETERS, THRUST_GAINS
from cosim.checks import ConfigError

PAPER_TOML = (Path(__file__).resolve().parents[2] / "configs" / "paper.toml").read_bytes()
RULE_BASE_KEYS = ("error_range", "error_rate_range", "output_range", "error_mf", "error_rate_mf",
                  "output_mf", "rules")


def _paths(table: dict, prefix: tuple = ()):
    for key, value in table.items():
        yield prefix + (key,)
        if isinstance(value, dict):
            yield from _paths(value, prefix + (key,))


KEYS = sorted(set(_paths(DEFAULTS))
              | {("plant", n) for n in FMU_PARAMETERS}
              | {("controller", "attitude", n) for n in ATTITUDE_GAINS}
              | {("controller", "thrust", n) for n in THRUST_GAINS}
              | {("controller", "model", n) for n in MODEL_PARAMETERS}
              | {("controller", "reference_derivatives", "omega_f")}
              | {("fuzzy", rb, k) for rb in ("kp", "kd") for k in RULE_BASE_KEYS}
              | {("fuzzy", "kx"), ("typo",), ("simulation", "typo"), ("plant", "mass")}
              | {("presets", p, "attitude", n) for p in ("pd", "fuzzy") for n in ATTITUDE_GAINS}
              | {("presets", "pd_adaptive", "thrust", n) for n in THRUST_GAINS}
              | {("presets", "fuzzy_velocity", "fuzzy", rb, k) for rb in ("kp", "kd")
                 for k in RULE_BASE_KEYS}
              | {("presets", "fuzzy", "kp"), ("presets", "pd", "fuzzy"), ("presets", "pid")})

EDGES = [0, 0.0, -0.0, -1, 1, 1e-12, 5e-324, 1e-300, 1e300, 1.7e308, 2**63 - 1, 2**63, 2**64,
         -(2**63) - 1, 10**30, 30.0, 1e-3, 1e-4, 0.5, 2.1, 1e6, 1e7, math.inf, -math.inf, math.nan]
NAMES = ["fuzzy", "pd", "fixed_mid", "ideal", "disturbed", "spiral", "hover", "square",
         "figure_eight", "consistent", "printed", "", "x"]

scalars = st.one_of(st.booleans(), st.integers(), st.integers(-10**30, 10**30),
                    st.floats(), st.floats(-1e3, 1e3), st.sampled_from(EDGES), st.text(max_size=8),
                    st.sampled_from(NAMES), st.datetimes(), st.dates(), st.times())
toml_values = st.recursive(
    scalars, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                     st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=12)
numbers = st.one_of(st.sampled_from(EDGES), st.floats(), st.integers(-3, 10**7),
                    st.floats(1e-6, 1e3))


def _default(path: tuple):
    node = DEFAULTS
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node


def _of_its_type(path: tuple):
    """Values of the key's own type (numbers at their edges, lists of every
    length, the known names), so that the checks past the type check run."""
    d = _default(path)
    if isinstance(d, bool):
        return st.booleans()
    if (isinstance(d, (int, float)) or path[0] in ("plant", "controller")
            or (path[0] == "presets" and len(path) == 4)):
        return numbers
    if isinstance(d, str):
        return st.sampled_from(NAMES)
    if isinstance(d, list) and d and isinstance(d[0], str):
        return st.lists(st.sampled_from(NAMES), max_size=4)
    if isinstance(d, list) and d and isinstance(d[0], list):
        return st.lists(st.lists(numbers, min_size=2, max_size=4), max_size=4)
    if isinstance(d, list):
        return st.lists(numbers, max_size=6)
    if (path[0] == "fuzzy" and len(path) == 3) or (path[0] == "presets" and len(path) == 5):
        labels = st.sampled_from(["NB", "NS", "Z", "PS", "PB"])
        return st.one_of(st.lists(numbers, min_size=2, max_size=2),
                         st.dictionaries(labels, st.lists(numbers, min_size=3, max_size=4),
                                         max_size=5),
                         st.lists(st.lists(labels, max_size=5), max_size=5))
    return toml_values


@st.composite
def configurations(draw) -> dict:
    data: dict = {}
    for path in draw(st.lists(st.sampled_from(KEYS), min_size=1, max_size=5)):
        node = data
        for key in path[:-1]:
            node = node.setdefault(key, {})
            if not isinstance(node, dict):  # an earlier draw put a value here
                break
        else:
            node[path[-1]] = draw(st.one_of(toml_values, _of_its_type(path)))
    return data


def _usable(cfg: Config) -> None:
    """What every run relies on, for a configuration that loaded."""
    assert cfg.n_steps >= 1 and math.isfinite(cfg.step) and cfg.step > 0
    for table in ("simulation", "disturbance", "noise"):
        for key, value in cfg[table].items():
            if isinstance(value, float):
                assert math.isfinite(value), (table, key, value)
    for key in ("presets", "scenarios"):
        assert len(set(cfg["compare"][key])) == len(cfg["compare"][key])
    for name, table in cfg["presets"].items():
        for gain in ("kp", "kd"):
            if gain in table:
                assert math.isfinite(table[gain]) and table[gain] >= 0, (name, gain)


@settings(max_examples=600, deadline=None, suppress_health_check=list(HealthCheck))
@given(configurations())
def test_any_values_at_any_keys_give_a_config_or_a_config_error(data):
    try:
        cfg = config_from_dict(data)
    except ConfigError as exc:
        assert str(exc).startswith("configuration key '") and "(got " in str(exc)
        return
    _usable(cfg)


@st.composite
def mutated_paper_toml(draw) -> bytes:
    raw = bytearray(PAPER_TOML)
    for _ in range(draw(st.integers(1, 6))):
        i = draw(st.integers(0, len(raw) - 1))
        kind = draw(st.sampled_from(["replace", "delete", "insert"]))
        if kind == "replace":
            raw[i] = draw(st.integers(0, 255))
        elif kind == "delete":
            del raw[i:i + draw(st.integers(1, 40))]
        else:
            raw[i:i] = draw(st.binary(min_size=1, max_size=8))
    return bytes(raw)


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.one_of(st.binary(max_size=300), mutated_paper_toml(),
                 st.text(max_size=200).map(lambda t: t.encode("utf-8"))))
def test_any_file_gives_a_config_or_a_config_error(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp("cfg") / "c.toml"
    path.write_bytes(raw)
    try:
        cfg = load_config(path)
    except ConfigError as exc:
        assert exc.key in ("config",) or str(exc).startswith("configuration key '")
        return
    _usable(cfg)


def test_the_unmutated_paper_toml_loads():
    """The mutations start from a valid file (else the test above proves little)."""
    assert isinstance(load_config(Path(__file__).resolve().parents[2] / "configs" / "paper.toml"),
                      Config)
