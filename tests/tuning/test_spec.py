"""The tune spec: defaults, refusals naming their key, the held-out check, fingerprints."""
import copy

import pytest

from cosim.checks import ConfigError
from cosim.tuning.spec import DEFAULT_TUNE, load_tune_spec, tune_spec_from_dict

SMALL = {"tune": {"structures": ["pd"], "budget": 3,
                  "train": {"runs": 3, "vary": {"simulation.seed": {"integers": [0, 99]}}},
                  "test": {"runs": 4, "vary": {"simulation.seed": {"integers": [100, 199]}}}}}


def _with(**tune):
    data = copy.deepcopy(SMALL)
    data["tune"].update(tune)
    return data


def test_the_defaults_hold_out_other_seeds_and_run_every_structure_on_both_sets():
    spec = load_tune_spec(None)
    assert [s.name for s in spec.structures] == DEFAULT_TUNE["structures"]
    assert spec.train.presets == spec.test.presets == ["pd", "fixed_mid", "fuzzy"]
    assert spec.train.chunk_size == spec.train.runs == 20  # a trial is one task
    train = {p["simulation.seed"] for p in spec.train.samples}
    test = {p["simulation.seed"] for p in spec.test.samples}
    assert max(train) < 10000 <= min(test)
    assert spec.scenario == "disturbed" and spec.train.scenarios == ["disturbed"]


@pytest.mark.parametrize("tune, key", [
    ({"budgets": 3}, "tune.budgets"),
    ({"budget": 0}, "tune.budget"),
    ({"budget": 2.5}, "tune.budget"),
    ({"structures": []}, "tune.structures"),
    ({"structures": ["pd", "pid"]}, "tune.structures[1]"),
    ({"structures": ["pd", "pd"]}, "tune.structures[1]"),
    ({"scenario": "storm"}, "tune.scenario"),
    ({"chattering_weight": -1}, "tune.chattering_weight"),
    ({"divergence_penalty": 0}, "tune.divergence_penalty"),
    ({"rules": "yes"}, "tune.rules"),
    ({"include_inner": 1}, "tune.include_inner"),
    ({"seed": -1}, "tune.seed"),
    ({"train": 3}, "tune.train"),
    ({"train": {"runs": 0}}, "tune.train.runs"),
    ({"train": {"presets": ["pd"]}}, "tune.train.presets"),
    ({"test": {"vary": {"plant.mass": {"uniform": [1, 2]}}}}, 'tune.test.vary."plant.mass"'),
    ({"train": {"sampling": "grid", "vary": {"simulation.seed": {"integers": [0, 2**62]}}}},
     "tune.train.vary"),  # refused before 2^62 levels are built
])
def test_a_bad_value_is_refused_naming_its_key(tune, key):
    with pytest.raises(ConfigError) as info:
        tune_spec_from_dict(_with(**tune))
    assert info.value.key == key


def test_a_test_sample_equal_to_a_training_sample_is_refused():
    same = {"runs": 3, "vary": {"simulation.seed": {"integers": [0, 99]}}}
    with pytest.raises(ConfigError, match="equals training sample 0: the test set must be "
                                          "held out"):
        tune_spec_from_dict(_with(train=same, test=same))


def test_a_base_configuration_error_names_its_own_key():
    with pytest.raises(ConfigError) as info:
        tune_spec_from_dict({**SMALL, "simulation": {"stop_time": -1.0}})
    assert info.value.key == "simulation.stop_time"


def test_files_an_ensemble_spec_and_bad_toml_are_refused(tmp_path):
    good = tmp_path / "tune.toml"
    good.write_text('[tune]\nstructures = ["fixed"]\nbudget = 2\n[simulation]\nstop_time = 5.0\n')
    spec = load_tune_spec(good)
    assert spec.source == str(good) and spec.base.stop_time == 5.0
    assert spec.base_tables == {"simulation": {"stop_time": 5.0}}
    ens = tmp_path / "ens.toml"
    ens.write_text("[ensemble]\nruns = 2\n")
    with pytest.raises(ConfigError, match="is an ensemble spec"):
        load_tune_spec(ens)
    bad = tmp_path / "bad.toml"
    bad.write_text("[tune\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_tune_spec(bad)
    with pytest.raises(ConfigError, match="'tune': must be a table"):
        tune_spec_from_dict({"tune": 3})


def test_the_command_lines_options_replace_the_files():
    spec = tune_spec_from_dict(SMALL).with_options(structures=["fuzzy", "pd"], budget=7,
                                                   rules=True, include_inner=None)
    assert [s.name for s in spec.structures] == ["fuzzy", "pd"]
    assert spec.budget == 7 and spec.rules and spec.structures[0].rules
    assert not spec.include_inner


def test_the_objective_fingerprint_follows_the_objective_only():
    spec = tune_spec_from_dict(SMALL)
    s = spec.structures[0]
    fp = spec.objective_fingerprint(s)
    assert tune_spec_from_dict(_with(budget=50)).objective_fingerprint(s) == fp
    other_test = _with(test={"runs": 5, "vary": {"simulation.seed": {"integers": [500, 599]}}})
    assert tune_spec_from_dict(other_test).objective_fingerprint(s) == fp
    for change in ({"chattering_weight": 2.0}, {"divergence_penalty": 5.0},
                   {"train": {"runs": 4, "vary": {"simulation.seed": {"integers": [0, 99]}}}}):
        assert tune_spec_from_dict(_with(**change)).objective_fingerprint(s) != fp
    inner = tune_spec_from_dict(_with(include_inner=True))
    assert inner.objective_fingerprint(inner.structures[0]) != fp


def test_configs_tune_toml_is_the_built_in_spec_written_out():
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / "configs" / "tune.toml"
    written, built_in = load_tune_spec(path), load_tune_spec(None)
    described = written.describe()
    for name in ("train", "test"):  # the sets' configurations are the file's too
        assert described[name]["source"] == str(path)
        described[name]["source"] = None
    assert {**described, "source": None} == built_in.describe()
    assert written.train.samples == built_in.train.samples
    assert written.test.samples == built_in.test.samples
