"""The per-preset tables ``[presets.<name>]`` (cosim/config.py, docs/configuration.md):
each preset's own kp, kd, attitude and thrust gains and rule bases, over the
global tables and for that preset only; every refusal names its key; loading
builds no fuzzy lookup table; an ensemble can vary a preset's gain."""
from __future__ import annotations

import copy
import hashlib
from dataclasses import replace

import numpy as np
import pytest

from controllers.fuzzy import load_rule_bases, tables
from controllers.presets import PRESETS, build_controller_blocks
from cosim import simulate
from cosim.config import Config, config_from_dict
from cosim.scenario import controller_blocks
from cosim.schema import DEFAULTS, TYPES
from cosim.checks import ConfigError
from cosim.diagram import paper_diagram
from cosim.ensemble.spec import key_type, spec_from_dict

FIXED = [n for n, p in PRESETS.items() if p.gains == "fixed"]
FUZZY = [n for n, p in PRESETS.items() if p.gains == "fuzzy"]
#: a coarse grid keeps the schedulers these tests build fast (its build warns)
COARSE = {"grid": (9, 9)}
coarse_tables = pytest.mark.filterwarnings("ignore:fast fuzzy table")


def test_the_defaults_are_each_presets_own_gains():
    assert set(FIXED) == {"pd", "pd_error_rate", "fixed_mid", "pd_adaptive"}
    assert set(FUZZY) == {"fuzzy", "fuzzy_velocity", "fuzzy_adaptive"}
    cfg = config_from_dict({})
    assert set(cfg["presets"]) == set(PRESETS)
    for name in FIXED:
        table = cfg["presets"][name]
        assert (table["kp"], table["kd"]) == (PRESETS[name].kp, PRESETS[name].kd)
        assert set(table) == {"kp", "kd", "attitude", "thrust"}
        assert TYPES[f"presets.{name}.kp"] == TYPES[f"presets.{name}.kd"] == "number"
        gains = controller_blocks(cfg, name)["scheduler_x"]
        assert (gains.kp, gains.kd) == (PRESETS[name].kp, PRESETS[name].kd)
    for name in FUZZY:
        assert cfg["presets"][name] == {"fuzzy": {}, "attitude": {}, "thrust": {}}
    assert cfg["presets"]["pd"]["kp"] == 0.1 and DEFAULTS["presets"]["fixed_mid"]["kd"] == 0.55


def test_a_preset_kp_changes_that_preset_only():
    cfg = config_from_dict({"presets": {"pd": {"kp": 0.7}}})
    pd = controller_blocks(cfg, "pd")
    assert (pd["scheduler_x"].kp, pd["scheduler_y"].kp, pd["scheduler_x"].kd) == (0.7, 0.7, 0.15)
    for name, kp in (("pd_adaptive", 0.1), ("fixed_mid", 1.05), ("pd_error_rate", 0.1)):
        assert controller_blocks(cfg, name)["scheduler_x"].kp == kp, name
    # the reference attitude keeps pd's own derivative form and frame
    assert pd["reference_attitude"].derivative == "velocity"


def _rows(result) -> np.ndarray:
    return result.data[:, [result.names.index(s) for s in ("x", "y", "z", "phi", "theta")]]


def test_a_run_with_preset_gains_equals_the_preset_replaced_in_the_controllers(fmu_path):
    """The same run by another route: the Preset changed with dataclasses.replace
    and its blocks built by controllers.presets, put into the paper's diagram."""
    base = config_from_dict({"simulation": {"stop_time": 2.0}})
    tuned = config_from_dict({"simulation": {"stop_time": 2.0},
                              "presets": {"fixed_mid": {"kp": 0.8, "kd": 0.4}}})
    ours = simulate(tuned, "fixed_mid", "disturbed", fmu_path=fmu_path)
    blocks = build_controller_blocks(replace(PRESETS["fixed_mid"], kp=0.8, kd=0.4), base.step)
    diagram = paper_diagram(base, "fixed_mid", "disturbed", fmu_path=fmu_path, controllers=blocks)
    theirs = simulate(base, "fixed_mid", "disturbed", diagram=diagram)
    assert ours.meta["engine"] == theirs.meta["engine"] == "compiled"
    assert ours.status == theirs.status == "complete"
    assert np.array_equal(_rows(ours), _rows(theirs))
    assert np.array_equal(ours["kp_x"], np.full(len(ours.time), 0.8))
    default = simulate(base, "fixed_mid", "disturbed", fmu_path=fmu_path)
    assert not np.array_equal(_rows(ours), _rows(default))


def test_preset_attitude_and_thrust_gains_change_that_preset_only():
    cfg = config_from_dict({"controller": {"attitude": {"K_phi": 3.0}, "thrust": {"K": 0.5}},
                            "presets": {"pd": {"attitude": {"c_phi": 7.0, "K_phi": 2.0}},
                                        "pd_adaptive": {"thrust": {"K": 0.9, "c_z": 2.0}}}})
    pd = controller_blocks(cfg, "pd")["attitude_smc"]
    assert (pd.c_phi, pd.K_phi, pd.c_theta) == (7.0, 2.0, 3.5)  # over the global table
    for name in ("fuzzy", "pd_error_rate", "pd_adaptive"):
        smc = controller_blocks(cfg, name, gains="fixed")["attitude_smc"]
        assert (smc.c_phi, smc.K_phi) == (3.5, 3.0), name
    adaptive = controller_blocks(cfg, "pd_adaptive")["thrust_hsmc"]
    assert type(adaptive).__name__ == "AdaptiveThrustHSMC"
    assert (adaptive.K, adaptive.c_z, adaptive.c_x) == (0.9, 2.0, 0.05)
    for name in ("pd", "fuzzy_adaptive"):
        thrust = controller_blocks(cfg, name, gains="fixed")["thrust_hsmc"]
        assert (thrust.K, thrust.c_z) == (0.5, 1.0), name


@coarse_tables
def test_a_preset_fuzzy_table_replaces_the_global_one_for_that_preset_only():
    glob = {"kp": {"output_range": [0.5, 1.5]}}
    own = {"kd": {"output_range": [0.1, 0.9]}}
    cfg = config_from_dict({"fuzzy": glob, "presets": {"fuzzy_velocity": {"fuzzy": own}}})
    expected = load_rule_bases(own)  # replaces: kp is Table 1's, not the global table's
    velocity = controller_blocks(cfg, "fuzzy_velocity", **COARSE)["scheduler_x"].rule_bases
    assert velocity == expected and velocity["kp"].output_range == (0.8, 1.3)
    for name in ("fuzzy", "fuzzy_adaptive"):
        assert controller_blocks(cfg, name, **COARSE)["scheduler_y"].rule_bases == \
            load_rule_bases(glob), name


BAD = [
    ({"fuzzy": {"kp": 1.0}}, "presets.fuzzy.kp", "schedules its gains with its rule bases"),
    ({"fuzzy_adaptive": {"kd": 1.0}}, "presets.fuzzy_adaptive.kd", "fixed-gain presets (pd, "),
    ({"pd": {"fuzzy": {}}}, "presets.pd.fuzzy", "preset pd has fixed gains (kp, kd)"),
    ({"pid": {}}, "presets.pid", "unknown preset (known: fuzzy, pd"),
    ({"pd": {"attitude": {"c_phx": 1.0}}}, "presets.pd.attitude.c_phx", "unknown key (allowed"),
    ({"pd": {"thrust": {"c_phi": 1.0}}}, "presets.pd.thrust.c_phi", "unknown key (allowed"),
    ({"pd": {"derivative": "velocity"}}, "presets.pd.derivative", "unknown key (allowed"),
    ({"pd": {"kp": -0.1}}, "presets.pd.kp", "must be >= 0"),
    ({"fixed_mid": {"kd": "big"}}, "presets.fixed_mid.kd", "must be a number"),
    ({"pd": {"attitude": {"c_phi": 0.0}}}, "presets.pd.attitude.c_phi", "must be > 0"),
    ({"pd_adaptive": {"thrust": {"K": -1.0}}}, "presets.pd_adaptive.thrust.K", "must be > 0"),
    ({"pd": 3}, "presets.pd", "must be a table"),
    ({"fuzzy": {"fuzzy": {"kq": {}}}}, "presets.fuzzy.fuzzy",
     "invalid rule base: presets.fuzzy.fuzzy: unknown key(s) ['kq']"),
    ({"fuzzy": {"fuzzy": {"kp": {"output_range": [2.0, 1.0]}}}}, "presets.fuzzy.fuzzy",
     "presets.fuzzy.fuzzy.kp.output_range must have low < high"),
    ({"fuzzy_velocity": {"fuzzy": {"kd": {"output_range": [0.0, 2e6]}}}},
     "presets.fuzzy_velocity.fuzzy.kd.output_range", "must lie within +-1e+06"),
    ({"fuzzy": {"fuzzy": {"kp": {"error_range": [-2.0, 2.0]}}}},
     "presets.fuzzy.fuzzy.kp.error_range",
     "must equal presets.fuzzy.fuzzy.kd.error_range = [-1.0, 1.0]: the kp and kd rule bases "
     "must share input ranges"),
    ({"fuzzy": {"fuzzy": {"kp": {"error_range": [-2.0, 2.0]},
                          "kd": {"error_rate_range": [-5.0, 5.0]}}}},
     "presets.fuzzy.fuzzy.kp.error_range", "share input ranges"),
    ({"fuzzy": {"fuzzy": {"kp": {"error_range": [-2.0, 2.0]},
                          "kd": {"error_range": [-2.0, 2.0], "error_rate_range": [-5.0, 5.0]}}}},
     "presets.fuzzy.fuzzy.kd.error_rate_range",
     "must equal presets.fuzzy.fuzzy.kp.error_rate_range = [-10.0, 10.0]"),
]


@pytest.mark.parametrize("presets, key, problem", BAD, ids=[b[1] for b in BAD])
def test_each_refusal_names_its_key(presets, key, problem):
    with pytest.raises(ConfigError) as info:
        config_from_dict({"presets": presets})
    assert info.value.key == key, str(info.value)
    assert problem in str(info.value) and f"'{key}'" in str(info.value)


def test_the_global_fuzzy_table_is_refused_by_the_same_rules():
    with pytest.raises(ConfigError) as info:
        config_from_dict({"fuzzy": {"kp": {"error_rate_range": [-5, 5]}}})
    assert (info.value.key, info.value.value) == ("fuzzy.kp.error_rate_range", [-5, 5])
    assert "must equal fuzzy.kd.error_rate_range = [-10.0, 10.0]" in str(info.value)
    with pytest.raises(ConfigError, match=r"'fuzzy': invalid rule base: fuzzy: unknown key"):
        config_from_dict({"fuzzy": {"kq": {}}})
    # a preset's own table does not excuse a bad global one, nor the other way round
    with pytest.raises(ConfigError, match="'fuzzy.kp.error_range'"):
        config_from_dict({"fuzzy": {"kp": {"error_range": [-2, 2]}},
                          "presets": {"fuzzy": {"fuzzy": {"kp": {"output_range": [1, 2]}}}}})


def test_loading_builds_no_fuzzy_lookup_table(monkeypatch):
    monkeypatch.setattr(tables, "_TABLE_CACHE", {})
    monkeypatch.setattr(tables, "_TABLE_FOLDER", None)
    monkeypatch.setattr(tables, "exact_grid", lambda *a: pytest.fail("a table was built"))
    same = {"error_range": [-2.0, 2.0]}
    cfg = config_from_dict({"fuzzy": {"kp": {"output_range": [0.5, 1.5]}},
                            "presets": {"fuzzy_velocity": {"fuzzy": {"kp": dict(same),
                                                                     "kd": dict(same)}}}})
    cfg.with_values({"presets.fuzzy.attitude.c_phi": 4.0, "fuzzy.kd.output_range": [0.2, 0.9]})
    assert tables._TABLE_CACHE == {}


def test_with_values_sets_a_preset_gain_and_checks_the_blocks_again(monkeypatch):
    from cosim import scenario
    cfg = config_from_dict({})
    built = []
    real = scenario.build_controller_blocks
    monkeypatch.setattr(scenario, "build_controller_blocks",
                        lambda preset, *a, **kw: built.append(preset) or real(preset, *a, **kw))
    cfg.with_values({"simulation.seed": 3})
    assert built == []  # nothing the controllers read changed
    tuned = cfg.with_values({"presets.pd.kp": 0.3})
    assert set(built) == set(PRESETS)  # every preset checked again
    assert tuned["presets"]["pd"]["kp"] == 0.3 and tuned["presets"]["pd"]["kd"] == 0.15
    assert controller_blocks(tuned, "pd")["scheduler_x"].kp == 0.3
    assert cfg["presets"]["pd"]["kp"] == 0.1  # the original is unchanged
    with pytest.raises(ConfigError, match="'presets.pd.kp': must be >= 0"):
        cfg.with_values({"presets.pd.kp": -0.3})


def _unvalidated(presets: dict) -> Config:
    data = copy.deepcopy(config_from_dict({}).data)
    for name, table in presets.items():
        data["presets"][name].update(table)
    return Config(data)


@coarse_tables
@pytest.mark.parametrize("presets, preset, key", [
    ({"pd": {"attitude": {"c_phi": -1.0}}}, "pd", "presets.pd.attitude.c_phi"),
    ({"pd_adaptive": {"thrust": {"eta": -1.0}}}, "pd_adaptive", "presets.pd_adaptive.thrust.eta"),
    ({"fixed_mid": {"kd": -1.0}}, "fixed_mid", "presets.fixed_mid.kd"),
    ({"fuzzy": {"fuzzy": {"kd": {"error_range": [-3.0, 3.0]}}}}, "fuzzy",
     "presets.fuzzy.fuzzy.kd.error_range"),
    ({"fuzzy": {"fuzzy": {"kd": {"output_range": [3.0, 1.0]}}}}, "fuzzy",
     "presets.fuzzy.fuzzy.kd"),
])
def test_the_blocks_refusals_name_the_preset_key(presets, preset, key):
    """A hand-built configuration, past the validation: the blocks refuse."""
    with pytest.raises(ConfigError) as info:
        controller_blocks(_unvalidated(presets), preset, **COARSE)
    assert info.value.key == key, str(info.value)
    if "fuzzy" in presets[preset]:  # the message names the preset's table too
        assert "rejected by the fuzzy gain scheduler: " in str(info.value)
        assert "presets.fuzzy.fuzzy.kd" in info.value.problem
        assert " fuzzy.kd" not in info.value.problem


def test_an_ensemble_spec_varies_a_preset_gain(fmu_path):
    from cosim.ensemble.chunk import run_chunk
    assert key_type("presets.pd.kp") == key_type("presets.fuzzy.thrust.K") == "number"
    spec = spec_from_dict({"ensemble": {"runs": 3, "presets": ["pd"], "scenarios": ["ideal"],
                                        "seed": 1, "vary": {"presets.pd.kp": {"uniform": [0.05,
                                                                                          0.3]}}},
                           "simulation": {"stop_time": 2.0}})
    kps = [spec.samples[i]["presets.pd.kp"] for i in range(3)]
    assert len(set(kps)) == 3 and all(0.05 <= kp <= 0.3 for kp in kps)
    blob = fmu_path.read_bytes()
    rows = run_chunk(blob, hashlib.sha256(blob).hexdigest(), spec.base.data, "pd", "ideal",
                     [(i, spec.samples[i]) for i in range(3)])
    assert [r["status"] for r in rows] == ["complete"] * 3
    # each row is the run of pd with that kp, its blocks built by the controllers
    base = spec.base
    for row, kp in zip(rows, kps):
        blocks = build_controller_blocks(replace(PRESETS["pd"], kp=kp), base.step)
        alone = simulate(base, "pd", "ideal", fmu_path=fmu_path, record="summary",
                         diagram=paper_diagram(base, "pd", "ideal", fmu_path=fmu_path,
                                               controllers=blocks)).metrics()
        assert row["rmse_x"] == alone["rmse"]["x"] and row["rmse_y"] == alone["rmse"]["y"]
    assert len({row["rmse_x"] for row in rows}) == 3


@pytest.mark.parametrize("name", ["presets.fuzzy.fuzzy.kp.output_range", "presets.fuzzy.fuzzy",
                                  "presets.fuzzy_adaptive.fuzzy.kd.rules"])
def test_an_ensemble_spec_refuses_to_vary_a_preset_rule_base(name):
    with pytest.raises(ConfigError, match="the fuzzy rule bases cannot be varied") as info:
        key_type(name)
    assert info.value.key == f'ensemble.vary."{name}"'
    with pytest.raises(ConfigError, match="not a configuration key"):
        key_type("presets.fuzzy.kp")  # a fuzzy preset has no fixed gains


def test_the_documented_example_loads_as_it_says():
    import re
    import tomllib
    from pathlib import Path
    text = (Path(__file__).resolve().parents[3] / "docs" / "configuration.md").read_text()
    section = text[text.index("### Per-preset tables"):]
    example = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    cfg = config_from_dict(tomllib.loads(example))
    pd = controller_blocks(cfg, "pd")
    assert (pd["scheduler_x"].kp, pd["scheduler_x"].kd) == (0.3, 0.25)
    assert (pd["attitude_smc"].c_phi, pd["attitude_smc"].K_phi) == (5.0, 0.5)
    assert controller_blocks(cfg, "pd_error_rate")["attitude_smc"].c_phi == 3.5
    rbs = cfg["presets"]["fuzzy_velocity"]["fuzzy"]
    assert load_rule_bases(rbs)["kd"].output_range == (0.2, 0.9)
