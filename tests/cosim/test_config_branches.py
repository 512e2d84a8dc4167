"""Every validation branch of cosim/config.py that test_config.py does not reach.

Each bad value must give a ConfigError whose key is the offending key and whose
message names the key, the problem and the value; together with test_config.py
this runs every ``raise`` of the module (coverage: docs/coverage.md). The values
just inside each bound load.
"""
from __future__ import annotations

import copy
import subprocess
import sys

import numpy as np
import pytest

from cosim.config import Config, config_from_dict, load_config
from cosim.scenario import controller_blocks
from cosim.checks import ConfigError

BAD = [
    # the two holes: both used to crash later, in the source blocks
    ({"simulation": {"seed": -3}}, "simulation.seed", "must be >= 0", -3),
    ({"disturbance": {"amplitude": [1.0, -1e-3, 1e-3, 5e-4]}}, "disturbance.amplitude",
     "must be >= 0", [1.0, -1e-3, 1e-3, 5e-4]),
    ({"disturbance": {"seed": -2}}, "disturbance.seed", "must be >= 0, or -1 (derived from", -2),
    ({"noise": {"seed": -2}}, "noise.seed", "must be >= 0, or -1 (derived from", -2),
    ({"simulation": {"stop_time": 0.5, "step": 1.0}}, "simulation.step",
     "must not exceed stop_time - start_time", 1.0),
    ({"trajectory": {"kind": 3}}, "trajectory.kind", "must be a string", 3),
    ({"plant": 3}, "plant", "must be a table", 3),
    ({"controller": {"thrust": [1.0]}}, "controller.thrust", "must be a table", [1.0]),
    ({"trajectory": {"spiral": {"radius": -0.5}}}, "trajectory.spiral.radius", "must be >= 0", -0.5),
    ({"trajectory": {"figure_eight": {"period": 0.0}}}, "trajectory.figure_eight.period",
     "must be > 0", 0.0),
    ({"trajectory": {"figure_eight": {"rise_time": -1.0}}}, "trajectory.figure_eight.rise_time",
     "must be > 0", -1.0),
    ({"trajectory": {"square": {"segment_time": 0.0}}}, "trajectory.square.segment_time",
     "must be > 0", 0.0),
    ({"trajectory": {"spiral": {"center": [0.0, -1.0, 0.0]}}}, "trajectory.spiral.center",
     "must have 2 numbers", [0.0, -1.0, 0.0]),
    ({"trajectory": {"figure_eight": {"center": [1.0]}}}, "trajectory.figure_eight.center",
     "must have 2 numbers", [1.0]),
    ({"trajectory": {"square": {"start": [0.0, 0.0]}}}, "trajectory.square.start",
     "must have 3 numbers", [0.0, 0.0]),
    ({"controller": {"max_tilt": -0.1}}, "controller.max_tilt", "must be >= 0 (0: no limit)", -0.1),
    ({"controller": {"attitude": {"c_phi": 0.0}}}, "controller.attitude.c_phi", "must be > 0", 0.0),
    ({"controller": {"model": {"Ix": -1e-3}}}, "controller.model.Ix", "must be > 0", -1e-3),
    ({"controller": {"reference_derivatives": {"omega_f": 0.0}}},
     "controller.reference_derivatives.omega_f", "must be > 0", 0.0),
    ({"plant": {"drag_x": -1.0}}, "plant.drag_x", "must be >= 0", -1.0),
    ({"plant": {"h_internal": 0.0}}, "plant.h_internal", "must be > 0", 0.0),
    ({"disturbance": {"frequencies": []}}, "disturbance.frequencies",
     "must be a non-empty list of positive frequencies (Hz)", []),
    ({"disturbance": {"frequencies": [0.3, 0.0]}}, "disturbance.frequencies",
     "must be a non-empty list of positive frequencies (Hz)", [0.3, 0.0]),
    ({"disturbance": {"noise_fraction": -0.1}}, "disturbance.noise_fraction", "must be >= 0", -0.1),
    ({"noise": {"hold_time": 0.0}}, "noise.hold_time", "must be > 0", 0.0),
    ({"noise": {"std_position": -1e-3}}, "noise.std_position", "must be >= 0", -1e-3),
    ({"compare": {"presets": []}}, "compare.presets", "must name at least one preset", []),
    ({"compare": {"scenarios": []}}, "compare.scenarios", "must name at least one scenario", []),
    ({"compare": {"scenarios": ["ideal", 3]}}, "compare.scenarios", "must be a list of strings",
     ["ideal", 3]),
    # a value the controller blocks refuse that the schema lets through
    ({"controller": {"model": {"drag_x": -1.0}}}, "controller.model",
     "rejected: drag_x must be >= 0", {"drag_x": -1.0}),
    # the limits that keep a run from running for hours or losing its time axis
    ({"simulation": {"stop_time": 1e8, "step": 100.0}}, "plant.h_internal",
     "gives 2e+05 RK4 substeps per communication step of 100 s, 2e+11 over the run", 5e-4),
    ({"simulation": {"start_time": 1e7, "stop_time": 1e7 + 0.01, "step": 0.005}},
     "simulation.step", "must exceed 1e-09 of the largest time, 1e+07 s", 0.005),
    ({"disturbance": {"frequencies": [0.1] * 101}}, "disturbance.frequencies",
     "at most 100 (each adds four sines", "<101 frequencies>"),
    ({"fuzzy": {"kp": {"output_range": [0.0, 1e7]}}}, "fuzzy.kp.output_range",
     "must lie within +-1e+06", [0.0, 1e7]),
    # model copies out of any physical range: m / 1e-320 is inf, g² overflows
    ({"mismatch": {"mass_ratio": 1e-320}}, "mismatch",
     "gives no physical model copy: m must be a finite number, got inf",
     {"mass_ratio": 1e-320, "inertia_ratio": 1.0}),
    ({"controller": {"model": {"g": 1e200}}}, "controller.model",
     "a value overflows in the controller blocks", {"g": 1e200}),
    # a plant value past cosim.schema.PLANT_MAXIMA is refused before the controllers see it
    ({"plant": {"g": 1e200}}, "plant.g", "must be at most 1000 (cosim.schema.PLANT_MAXIMA", 1e200),
    ({"scenarios": {"ideal": {"plant": {"m": 2e4}}}}, "scenarios.ideal.plant.m",
     "must be at most 10000", 2e4),
]


@pytest.mark.parametrize("data,key,problem,value", BAD, ids=[f"{b[1]}={b[3]!r}" for b in BAD])
def test_bad_value_names_key_problem_and_value(data, key, problem, value):
    with pytest.raises(ConfigError) as info:
        config_from_dict(data)
    assert info.value.key == key
    assert info.value.value == value
    assert str(info.value).startswith(f"configuration key '{key}': {problem}"), str(info.value)
    assert str(info.value).endswith(f"(got {value!r})")


GOOD = [  # on the bound itself: valid
    {"simulation": {"seed": 0}},
    {"disturbance": {"amplitude": [0.0, 0.0, 0.0, 0.0], "seed": -1, "noise_fraction": 0.0}},
    {"noise": {"seed": -1, "std_position": 0.0}},
    {"disturbance": {"seed": 0}, "noise": {"seed": 0}},
    {"simulation": {"stop_time": 1.0, "step": 1.0}, "disturbance": {"frequencies": [0.3]}},
    {"trajectory": {"spiral": {"radius": 0.0}}},
    {"controller": {"max_tilt": 0.0, "model": {"drag_x": 0.0}}},
    {"plant": {"drag_x": 0.0, "x_0": -3.0}},
]


@pytest.mark.parametrize("data", GOOD)
def test_values_on_the_bounds_load(data):
    config_from_dict(data)


def test_the_root_must_be_a_table():
    with pytest.raises(ConfigError, match=r"^configuration key '<root>': must be a table \(got \[1\]\)$"):
        config_from_dict([1])


def test_an_unreadable_or_oversized_file_is_refused(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(ConfigError, match="'--config': cannot be read: Not a directory"):
        load_config(tmp_path / "f" / "c.toml", "--config")
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(16 * 2**20 + 1)  # one byte over the limit, sparse
    with pytest.raises(ConfigError) as info:
        load_config(big, "--config")
    assert (info.value.key, info.value.value) == ("--config", str(big))
    assert info.value.problem == "larger than 16 MiB (16777217 bytes): not a configuration file"


def test_a_folder_given_as_the_file_is_refused(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_config(tmp_path, "--config")
    assert info.value.key == "--config"
    assert f"'--config': is a folder, not a file (got '{tmp_path}')" in str(info.value)


def unvalidated(**tables) -> Config:
    """A Config built by hand around the defaults, past the validation."""
    data = copy.deepcopy(config_from_dict({}).data)
    for table, value in tables.items():
        data[table] = value
    return Config(data)


@pytest.mark.parametrize("fuzzy, key", [
    ({"kp": {"output_range": [2.0, 1.0]}}, "fuzzy.kp"),   # the error names fuzzy.kp: its table
    ({"kp": 3}, "fuzzy"),                                 # ... but fuzzy.kp is no table
])
def test_controller_blocks_name_the_fuzzy_key_of_a_hand_built_config(fuzzy, key):
    with pytest.raises(ConfigError) as info:
        controller_blocks(unvalidated(fuzzy=fuzzy), "fuzzy")
    assert info.value.key == key and "rejected by the fuzzy gain scheduler" in str(info.value)


def test_controller_blocks_fall_back_to_the_controller_key():
    """A refusal that names no configuration key (here the sample period of a
    hand-built step) is reported on ``controller``."""
    cfg = unvalidated(simulation={**config_from_dict({})["simulation"], "step": -1e-3})
    with pytest.raises(ConfigError) as info:
        controller_blocks(cfg, "pd")
    assert info.value.key == "controller"
    assert "rejected by the controller blocks: dt must be > 0" in str(info.value)


@pytest.mark.parametrize("table", ["[simulation]\nseed = -3\n",
                                   "[disturbance]\namplitude = [1.0, -0.001, 0.001, 0.0005]\n"])
def test_quadcosim_run_refuses_them_with_one_line_and_status_2(tmp_path, table):
    """The issue's symptom: with the check gone, ``quadcosim run`` crashed with a
    traceback from the disturbance block instead."""
    cfg = tmp_path / "bad.toml"
    cfg.write_text(table)
    p = subprocess.run([sys.executable, "-m", "cosim.commands.cli", "run", "--preset", "pd",
                        "--scenario", "disturbed", "--config", str(cfg), "--no-plots",
                        "--out", str(tmp_path / "out")], capture_output=True, text=True)
    key = table.splitlines()[0].strip("[]") + "." + table.splitlines()[1].split(" = ")[0]
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and f"'{key}'" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "out").exists()


def test_file_errors_carry_the_path_as_the_value(tmp_path):
    for path, problem in ((tmp_path / "none.toml", "file not found"),
                          (tmp_path / "bad.toml", "not valid TOML")):
        if path.name == "bad.toml":
            path.write_text("[simulation\n")
        with pytest.raises(ConfigError) as info:
            load_config(path, "--config")
        assert (info.value.key, info.value.value) == ("--config", str(path))
        assert info.value.problem.startswith(problem)


def test_replace_and_to_dict_leave_the_original_untouched(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[simulation]\nstop_time = 2.0\n")
    c = load_config(p)
    d = c.replace(trajectory__spiral__radius=2.0, simulation__step=0.002)
    assert d["trajectory"]["spiral"]["radius"] == 2.0 and d.step == 0.002 and d.stop_time == 2.0
    assert c["trajectory"]["spiral"]["radius"] == 1.0 and c.step == 1e-3
    assert d.source == c.source == str(p)
    copy_ = c.to_dict()
    copy_["trajectory"]["spiral"]["radius"] = 5.0
    assert c["trajectory"]["spiral"]["radius"] == 1.0


POSITIVE_PLANT = ("m", "g", "Ix", "Iy", "Iz", "l", "Ct", "Cd", "Omega_max", "h_internal")


@pytest.mark.parametrize("name", POSITIVE_PLANT + ("drag_x", "drag_y", "drag_z"))
def test_every_plant_parameter_is_checked_and_values_below_one_load(name):
    """Each name of the plant's check, one by one (a name missing from the check's
    list would let its bad value through to the FMU); the defaults are all below 1
    but g and Omega_max, so a bound of 1 instead of 0 shows too."""
    bad, problem = (0.0, "must be > 0") if name in POSITIVE_PLANT else (-1e-3, "must be >= 0")
    with pytest.raises(ConfigError, match=rf"^configuration key 'plant.{name}': {problem}"):
        config_from_dict({"plant": {name: bad}})
    config_from_dict({"plant": {name: 0.5 if name != "h_internal" else 5e-4}})


@pytest.mark.parametrize("table, name", [("model", "m"), ("attitude", "K_phi"), ("thrust", "eta"),
                                         ("reference_derivatives", "omega_f")])
def test_controller_values_below_one_load(table, name):
    cfg = config_from_dict({"controller": {table: {name: 0.5 if name != "omega_f" else 30.0}}})
    assert cfg["controller"][table][name] in (0.5, 30.0)


@pytest.mark.parametrize("name", ["drag_x", "drag_y", "drag_z"])
def test_the_controllers_model_may_have_no_drag(name):
    assert config_from_dict({"controller": {"model": {name: 0.0}}})["controller"]["model"] == {name: 0.0}


def test_the_printed_signs_load():
    assert config_from_dict({"controller": {"signs": "printed"}})["controller"]["signs"] == "printed"


def test_whole_number_of_steps_is_judged_to_a_relative_1e_6():
    # 30 s in steps 1e-8 too short for 30000: rounding, accepted (30000 steps)
    assert config_from_dict({"simulation": {"step": 30.0 / (30000 + 0.01)}}).n_steps == 30000
    # one step of 1 s, 1.5e-6 too short: not a whole number of steps
    with pytest.raises(ConfigError, match="'simulation.step': must divide"):
        config_from_dict({"simulation": {"stop_time": 1.0, "step": 1.0 / (1 + 1.5e-6)}})


def test_errors_list_the_known_names_and_carry_the_rule_base_error():
    with pytest.raises(ConfigError, match=r"unknown trajectory \(known: spiral, figure_eight, "
                                          r"square, hover\) \(got 'circle'\)$"):
        config_from_dict({"trajectory": {"kind": "circle"}})
    with pytest.raises(ConfigError) as info:
        config_from_dict({"fuzzy": {"kq": {}}})
    assert info.value.value == "<table>"
    assert info.value.problem.startswith("invalid rule base: fuzzy: unknown key(s) ['kq']")


def test_replace_rebuilds_the_controllers_only_when_what_they_read_changes(monkeypatch):
    """simulate_many's seeds and trajectories do not rebuild every preset's
    blocks; a change they read is still checked by building them."""
    import cosim.config as config
    base = config_from_dict({})
    built = []
    real = config._validate_controllers
    monkeypatch.setattr(config, "_validate_controllers", lambda cfg: built.append(cfg) or real(cfg))
    assert base.replace(simulation__seed=3, trajectory__kind="hover").seed == 3
    assert built == []
    for change in ({"controller__attitude__c_phi": 2.0}, {"plant__m": 1.6},
                   {"simulation__step": 2e-3}, {"mismatch__mass_ratio": 1.1},
                   {"simulation__controller_period": 2}):
        base.replace(**change)
        assert len(built) == 1, change
        built.clear()
    with pytest.raises(ConfigError) as info:
        base.replace(controller__model__drag_x=-1.0)
    assert info.value.key == "controller.model" and len(built) == 1


def test_replace_of_typed_keys_equals_the_full_merge(monkeypatch):
    """A change of typed keys only (a seed, a time, a preset's gain) is not
    merged with the defaults anew, and gives the same tables as the defaults
    merged with the changed dict (the reference); refusals are the full
    merge's, with its key and message; the base is left as it was."""
    import cosim.config as config
    base = config_from_dict({})
    before = base.to_dict()
    for change in ({"simulation__seed": 7}, {"simulation__stop_time": 3},
                   {"trajectory__spiral__radius": 2, "simulation__seed": 1},
                   {"presets__pd__kp": 1.5}, {"scenarios__ideal__noise": True},
                   {"plant__m": 1.6}, {"simulation": {"seed": 4}}):
        data = base.to_dict()
        for dotted, value in change.items():
            *path, name = dotted.split("__")
            d = data
            for p in path:
                d = d[p]
            d[name] = {**d[name], **value} if isinstance(value, dict) else value
        assert base.replace(**change).data == config_from_dict(data).data, change
    merged = []
    real = config._merge
    monkeypatch.setattr(config, "_merge", lambda *a: merged.append(a[0]) or real(*a))
    fast = base.replace(simulation__seed=7, simulation__stop_time=3)
    assert merged == [] and type(fast["simulation"]["stop_time"]) is float
    fast["trajectory"]["kind"] = "hover"  # its own tables
    assert base["trajectory"]["kind"] == "spiral"
    base.replace(plant__m=1.6)
    assert merged[:1] == [""]
    monkeypatch.undo()
    for change, given in (({"simulation__seed": 1.5}, {"seed": 1.5}),
                          ({"simulation__seed": -1}, {"seed": -1}),
                          ({"simulation__seed__x": 1}, {"seed": {"x": 1}}),
                          ({"simulation__seed": "a", "simulation__step": 0.3},
                           {"step": 0.3, "seed": "a"}),
                          ({"simulation__sed": 1}, {"sed": 1})):
        with pytest.raises(ConfigError) as info:
            base.replace(**change)
        with pytest.raises(ConfigError) as slow:
            config_from_dict({**before, "simulation": {**before["simulation"], **given}})
        assert (info.value.key, str(info.value)) == (slow.value.key, str(slow.value)), change
    assert base.to_dict() == before


def test_replace_of_a_gain_of_a_preset_made_a_policy_is_refused_as_the_full_merge_does(tmp_path):
    """``presets.pd.kp`` is a typed key, but a policy table has its file alone."""
    rng = np.random.default_rng(0)
    np.savez(tmp_path / "p.npz", W0=rng.normal(0, 0.3, (4, 21)), b0=np.zeros(4),
             W1=rng.normal(0, 0.3, (3, 4)), b1=np.zeros(3), W2=rng.normal(0, 0.2, (3, 3)),
             b2=np.zeros(3), low=[-0.4, -0.4, 0.0], high=[0.4, 0.4, 50.0])
    base = config_from_dict({"presets": {"pd": {"policy": str(tmp_path / "p.npz")}}})
    with pytest.raises(ConfigError, match="presets.pd.kp.*policy only") as info:
        base.replace(presets__pd__kp=1.5)
    assert info.value.key == "presets.pd.kp"
