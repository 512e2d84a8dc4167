"""Configuration loading and validation: every bad value names key and value."""
import math
import re

import pytest

from cosim.config import config_from_dict, default_config, load_config
from cosim.checks import ConfigError


def test_defaults_reproduce_the_paper():
    c = default_config()
    assert c.stop_time == 30.0 and c.start_time == 0.0 and c.step == 1e-3
    assert c.n_steps == 30000
    assert c["trajectory"]["kind"] == "spiral"
    sp = c["trajectory"]["spiral"]
    assert sp["radius"] == 1.0 and sp["period"] == 10.0 and sp["center"] == [0.0, -1.0]
    assert sp["climb_rate"] == 0.5 and sp["yaw"] == 0.5
    assert c["compare"]["scenarios"] == ["ideal", "disturbed", "wind", "realistic", "estimated"]
    assert set(c["compare"]["presets"]) >= {"fuzzy", "pd"}


def test_load_toml(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[simulation]\nstop_time = 5\nstep = 0.01\n[trajectory]\nkind = "hover"\n'
                 '[trajectory.hover]\nposition = [1, 2, 3]\n[plant]\nm = 1.6\n')
    c = load_config(p)
    assert c.stop_time == 5.0 and isinstance(c.stop_time, float)
    assert c.step == 0.01 and c.n_steps == 500
    assert c["trajectory"]["hover"]["position"] == [1.0, 2.0, 3.0]
    assert c["plant"] == {"m": 1.6}
    assert c.source == str(p)
    # the other defaults are still there
    assert c["trajectory"]["spiral"]["period"] == 10.0


BAD = [
    ({"simulation": {"stepp": 1e-3}}, "simulation.stepp", "unknown key"),
    ({"simulaton": {}}, "simulaton", "unknown key"),
    ({"simulation": {"step": "fast"}}, "simulation.step", "must be a number"),
    ({"simulation": {"step": 0.0}}, "simulation.step", "must be > 0"),
    ({"simulation": {"step": -1e-3}}, "simulation.step", "must be > 0"),
    ({"simulation": {"stop_time": 0.0}}, "simulation.stop_time", "must be after"),
    ({"simulation": {"start_time": 40.0}}, "simulation.stop_time", "must be after"),
    ({"simulation": {"seed": 1.5}}, "simulation.seed", "must be an integer"),
    ({"simulation": {"seed": True}}, "simulation.seed", "must be an integer"),
    ({"simulation": {"controller_period": 0}}, "simulation.controller_period", "must be >= 1"),
    ({"simulation": {"step": 0.0007}}, "simulation.step",
     "must divide stop_time - start_time into a whole number of steps"),
    ({"simulation": {"max_position_error": 0.0}}, "simulation.max_position_error", "must be > 0"),
    ({"trajectory": {"kind": "circle"}}, "trajectory.kind", "unknown trajectory"),
    ({"trajectory": {"spiral": {"period": -2}}}, "trajectory.spiral.period", "must be > 0"),
    ({"trajectory": {"hover": {"position": [1, 2]}}}, "trajectory.hover.position", "must have 3 numbers"),
    ({"trajectory": {"square": {"waypoints": [[1, 2]]}}}, "trajectory.square.waypoints",
     "must be a non-empty list of [x, y, z] points"),
    ({"plant": {"mass": 1.0}}, "plant.mass", "unknown key"),
    ({"plant": {"m": -1.0}}, "plant.m", "must be > 0"),
    ({"plant": {"m": "heavy"}}, "plant.m", "must be a number"),
    ({"controller": {"attitude": {"K_phii": 1.0}}}, "controller.attitude.K_phii", "unknown key"),
    ({"controller": {"thrust": {"K": 0.0}}}, "controller.thrust.K", "must be > 0"),
    ({"controller": {"signs": "mine"}}, "controller.signs", "must be 'consistent' or 'printed'"),
    ({"disturbance": {"amplitude": [1, 2]}}, "disturbance.amplitude",
     "must have 4 numbers (U1 in N, U2..U4 in N*m)"),
    ({"disturbance": {"hold_time": 0}}, "disturbance.hold_time", "must be > 0"),
    ({"noise": {"enabled": 1}}, "noise.enabled", "must be true or false"),
    ({"noise": {"std_angle": -1.0}}, "noise.std_angle", "must be >= 0"),
    ({"compare": {"presets": ["fuzzy", "pid"]}}, "compare.presets[1]", "unknown preset"),
    ({"compare": {"scenarios": ["windy"]}}, "compare.scenarios[0]", "unknown scenario"),
    ({"compare": {"presets": "fuzzy"}}, "compare.presets", "must be a list of strings"),
    ({"simulation": 3}, "simulation", "must be a table"),
    ({"simulation": {"step": math.nan}}, "simulation.step", "must be finite"),
    ({"simulation": {"stop_time": math.inf}}, "simulation.stop_time", "must be finite"),
    ({"simulation": {"start_time": -math.inf}}, "simulation.start_time", "must be finite"),
    ({"simulation": {"max_position_error": math.nan}}, "simulation.max_position_error",
     "must be finite"),
    ({"plant": {"m": math.nan}}, "plant.m", "must be finite"),
    ({"controller": {"thrust": {"K": math.inf}}}, "controller.thrust.K", "must be finite"),
    ({"trajectory": {"spiral": {"center": [0.0, math.nan]}}}, "trajectory.spiral.center",
     "must be a list of finite numbers"),
    ({"trajectory": {"square": {"waypoints": [[0, 0, math.inf]]}}},
     "trajectory.square.waypoints", "must be a non-empty list of [x, y, z] points"),
    ({"disturbance": {"amplitude": [1.0, math.inf, 0.0, 0.0]}}, "disturbance.amplitude",
     "must be a list of finite numbers"),
    ({"disturbance": {"hold_time": math.nan}}, "disturbance.hold_time", "must be finite"),
    ({"noise": {"std_rate": -math.inf}}, "noise.std_rate", "must be finite"),
    # values that used to pass and then crash or try to allocate TiBs
    ({"disturbance": {"hold_time": 1e-300}}, "disturbance.hold_time", "gives 3.1e+301 held samples"),
    ({"noise": {"hold_time": 1e-9}}, "noise.hold_time", "gives 3.1e+10 held samples"),
    ({"simulation": {"stop_time": 1e7}}, "simulation.stop_time", "gives 1e+10 communication steps"),
    ({"simulation": {"stop_time": 1e308, "start_time": -1e308}}, "simulation.stop_time",
     "gives inf communication steps"),
]


def offending_value(data, key):
    """The value the error is about: the given one at ``key``, else its default."""
    from cosim.schema import DEFAULTS
    for table in (data, DEFAULTS):
        v = table
        for part in re.split(r"\.|\[", key):
            if part.endswith("]"):
                v = v[int(part[:-1])] if isinstance(v, list) else None
            else:
                v = v.get(part) if isinstance(v, dict) else None
        if v is not None:
            return v


@pytest.mark.parametrize("data,key,problem", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_values_name_key_and_value(data, key, problem):
    with pytest.raises(ConfigError) as info:
        config_from_dict(data)
    msg = str(info.value)
    assert msg.startswith(f"configuration key '{key}': {problem}"), msg
    assert info.value.key == key
    value = offending_value(data, key)  # (ints are reported as the floats they became)
    assert info.value.value == value or (value != value and info.value.value != info.value.value)
    assert msg.endswith(f"(got {info.value.value!r})")


@pytest.mark.parametrize("literal", ["nan", "inf", "-inf", "+nan"])
def test_toml_nan_and_inf_literals_are_refused(tmp_path, literal):
    p = tmp_path / "c.toml"
    p.write_text(f"[simulation]\nstep = {literal}\n")
    with pytest.raises(ConfigError, match="'simulation.step': must be finite"):
        load_config(p)


def test_size_limits_are_inclusive():
    from cosim.schema import MAX_HELD_SAMPLES, MAX_STEPS
    assert config_from_dict({"simulation": {"stop_time": MAX_STEPS * 1e-3}}).n_steps == MAX_STEPS
    with pytest.raises(ConfigError, match="simulation.step = 0.001"):
        config_from_dict({"simulation": {"stop_time": MAX_STEPS * 1e-3 + 1e-3}})
    # (stop_time - start_time + 1 s) / hold_time held samples
    config_from_dict({"noise": {"hold_time": 31.0 / MAX_HELD_SAMPLES}})
    with pytest.raises(ConfigError, match="'noise.hold_time'"):
        config_from_dict({"noise": {"hold_time": 31.0 / MAX_HELD_SAMPLES / 1.01}})


def test_disturbance_may_start_at_or_after_the_stop_time():
    """No disturbance before disturbance.start_time: a start at or after the
    stop time is a run without disturbance (validated, not a crash)."""
    c = config_from_dict({"simulation": {"stop_time": 1.0}, "disturbance": {"start_time": 100.0}})
    assert c["disturbance"]["start_time"] == 100.0
    config_from_dict({"simulation": {"stop_time": 1.0}, "disturbance": {"start_time": 1.0}})


def test_fuzzy_values_refused_by_the_scheduler_name_the_fuzzy_key():
    """The fuzzy presets' blocks are built on load, whatever compare.presets says."""
    for presets in (["fuzzy", "pd"], ["pd"]):
        with pytest.raises(ConfigError) as info:
            config_from_dict({"fuzzy": {"kp": {"error_range": [-2, 2]}},
                              "compare": {"presets": presets}})
        assert info.value.key == "fuzzy.kp.error_range", str(info.value)
        assert info.value.value == [-2, 2]
        assert "share input ranges" in str(info.value)
    with pytest.raises(ConfigError) as info:
        config_from_dict({"fuzzy": {"kd": {"error_rate_range": [-5, 5]}}})
    assert info.value.key == "fuzzy.kd.error_rate_range"
    # both changed alike: valid
    same = {"error_range": [-2.0, 2.0]}
    c = config_from_dict({"fuzzy": {"kp": dict(same), "kd": dict(same)}})
    from cosim.scenario import controller_blocks
    assert controller_blocks(c, "fuzzy")["scheduler_x"].evaluator.e_hi == 2.0


def test_every_preset_is_checked_on_load(monkeypatch):
    import controllers.presets as presets
    from cosim import config, scenario
    built = []
    orig = presets.build_controller_blocks

    def spy(preset, *a, **kw):
        built.append((preset, kw.get("gains")))
        return orig(preset, *a, **kw)

    monkeypatch.setattr(scenario, "build_controller_blocks", spy)
    config.default_config()
    assert {p for p, _ in built} == set(presets.PRESETS)
    # the built-in rule bases are not tabulated on load (they always build)
    assert all(g == "fixed" for p, g in built if presets.PRESETS[p].gains == "fuzzy")


def test_bad_toml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found") as info:
        load_config(tmp_path / "nope.toml")
    # from Python the file is the 'config' argument (the CLI names it --config)
    assert info.value.key == "config" and "'config'" in str(info.value)
    with pytest.raises(ConfigError) as info:
        load_config(tmp_path / "nope.toml", "--config")
    assert info.value.key == "--config"
    p = tmp_path / "bad.toml"
    p.write_text("[simulation\nstep = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(p)


def test_replace():
    c = default_config().replace(simulation__stop_time=2.0, trajectory__kind="hover")
    assert c.stop_time == 2.0 and c["trajectory"]["kind"] == "hover"
    with pytest.raises(ConfigError):
        default_config().replace(simulation__step=-1.0)


def test_to_dict_round_trip():
    c = default_config()
    assert config_from_dict(c.to_dict()).to_dict() == c.to_dict()
    assert not math.isnan(c.to_dict()["simulation"]["step"])


def test_example_configurations_load():
    from pathlib import Path
    from cosim.ensemble.spec import load_spec
    from cosim.tuning.spec import load_tune_spec
    files = sorted((Path(__file__).resolve().parents[2] / "configs").glob("*.toml"))
    assert len(files) >= 4
    for f in files:  # the ensemble and tune specs load as specs (docs/ensembles.md, tuning.md)
        if f.name.startswith("ensemble_"):
            load_spec(f)
        elif f.name.startswith("tune"):
            load_tune_spec(f)
        else:
            load_config(f)
    paper = load_config(files[[f.name for f in files].index("paper.toml")])
    assert paper.to_dict() == default_config().to_dict()


def test_paper_toml_writes_every_default_out():
    """configs/paper.toml has every table and key of the defaults, with the
    default value, and nothing else (compared key by key, not after merging)."""
    import tomllib
    from pathlib import Path
    from cosim.schema import DEFAULTS
    path = Path(__file__).resolve().parents[2] / "configs" / "paper.toml"
    written = tomllib.loads(path.read_text())

    def walk(default, given, where):
        assert isinstance(given, dict), where
        assert set(given) == set(default), (where, sorted(set(default) ^ set(given)))
        for k, v in default.items():
            if isinstance(v, dict):
                walk(v, given[k], f"{where}.{k}" if where else k)
            else:
                g = given[k]
                assert g == v and type(g) is type(v), (f"{where}.{k}", g, v)

    walk(DEFAULTS, written, "")


@pytest.mark.parametrize("data,key", [
    ({"controller": {"max_tilt": 2.0}}, "controller.max_tilt"),
    ({"controller": {"reference_derivatives": {"omega_f": -3.0}}},
     "controller.reference_derivatives.omega_f"),
    ({"controller": {"model": {"m": -1.0}}}, "controller.model.m"),
    ({"fuzzy": {"kp": {"output_range": [2.0, 1.0]}}}, "fuzzy"),
    ({"fuzzy": {"kq": {}}}, "fuzzy"),
])
def test_values_refused_by_the_controller_blocks_name_their_key(data, key):
    with pytest.raises(ConfigError) as info:
        config_from_dict(data)
    assert info.value.key == key, str(info.value)


def test_output_signals_are_the_columns_the_diagrams_record(fmu_path):
    """``cosim.schema.SIGNALS`` (the names ``[output] signals`` takes) is every
    column of every preset's diagram in every scenario, noise included."""
    from cosim.schema import PRESET_NAMES, SCENARIOS, SIGNALS
    from cosim.simulation import build_diagram
    cfg = default_config().replace(noise__enabled=True)
    recorded = set()
    for preset in PRESET_NAMES:
        for scenario in SCENARIOS:
            recorded.update(c for _, _, c in build_diagram(cfg, preset, scenario,
                                                           fmu_path=fmu_path).column_names())
    assert recorded == set(SIGNALS) and len(SIGNALS) == len(set(SIGNALS)) == 116
    assert default_config()["output"] == {"signals": ["all"], "record_every": 1}
    assert default_config()["compare"]["record_every"] == 10
