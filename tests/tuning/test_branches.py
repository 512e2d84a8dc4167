"""The tuning's smaller paths: best.toml's TOML writer, the progress line,
damaged state, samplers and storages, the package's lazy API."""
import io
import json
import math
import os
import tomllib

import numpy as np
import optuna
import pytest

import cosim.tuning as tuning
from cosim.checks import ConfigError
from cosim.results import OutputError, toml_text, write_toml
from cosim.tuning import runner
from cosim.tuning.spec import tune_spec_from_dict
from cosim.tuning.structures import structure
from cosim.tuning.study import _Sequence, open_study, public_text, public_url

from .test_spec import SMALL, _with


def test_toml_text_reads_back_to_the_same_tables(tmp_path):
    tables = {"tune": {"structures": ["pd", "fuzzy"], "budget": np.int64(3), "rules": True,
                       "weight": np.float64(0.25)},
              "presets": {"fuzzy": {"fuzzy": {"kp": {"rules": [["VL", "L"], ["M", "S"]],
                                                     "output_mf": {"VS": [0.1, 0.1, 0.3]}}}}},
              "odd keys": {"a.b": "x\"y", "list of tables": [{"k": 1}]}, "empty": {}}
    text = toml_text(tables, "first\nsecond")
    assert text.startswith("# first\n# second\n")
    back = tomllib.loads(text)
    assert back["tune"] == {"structures": ["pd", "fuzzy"], "budget": 3, "rules": True,
                            "weight": 0.25}
    assert back["presets"] == tables["presets"] and back["empty"] == {}
    assert back["odd keys"] == {"a.b": 'x"y', "list of tables": [{"k": 1}]}
    path = write_toml(tmp_path / "b.toml", {"a": {"b": 1.5}})
    assert tomllib.loads(path.read_text()) == {"a": {"b": 1.5}}
    assert not list(tmp_path.glob("*.tmp"))
    for bad in (math.nan, object()):
        with pytest.raises(ValueError, match="TOML has no value"):
            toml_text({"a": {"b": bad}})


def test_the_progress_line_shows_the_best_and_the_time_left():
    from cosim.commands.tune import _names, _Progress
    study = optuna.create_study()
    study.add_trial(optuna.trial.create_trial(value=0.25, params={},
                                              distributions={}))
    stream = io.StringIO()
    show = _Progress(stream)
    show("pd", 1, 4, study, 2.0)
    show("pd", 4, 4, study, 8.0)
    lines = stream.getvalue()
    assert "\rtune pd: 1/4 trials, best 0.25 m (trial 0), 2.00 s/trial, 6 s left" in lines
    assert lines.endswith("\n") and "0 s left" in lines
    spec = tune_spec_from_dict(SMALL)
    assert _names(["pd,fixed", " fuzzy"], spec) == ["pd", "fixed", "fuzzy"]
    with pytest.raises(ConfigError, match="'--structure': an empty structure name"):
        _names(["pd,"], spec)


def test_a_damaged_state_file_is_refused(tmp_path):
    (tmp_path / "tune.json").write_text("{not json")
    with pytest.raises(OutputError, match="is damaged"):
        runner._check_out(tmp_path, tune_spec_from_dict(SMALL))


def test_the_workers_warning_filter_is_added_to_the_users(monkeypatch):
    monkeypatch.setenv("PYTHONWARNINGS", "ignore::DeprecationWarning")
    seen = []

    class FakeCluster:
        def __init__(self, *args):
            seen.append(os.environ["PYTHONWARNINGS"])

        def __enter__(self):
            return "client"

        def __exit__(self, *exc):
            seen.append("closed")

    with runner._quiet_tables(FakeCluster, None, 2) as c:
        assert c == "client"
    assert seen == [f"ignore::DeprecationWarning,{runner.QUIET_TABLES}", "closed"]
    assert os.environ["PYTHONWARNINGS"] == "ignore::DeprecationWarning"


def test_rules_take_the_tpe_sampler_and_categorical_distributions(tmp_path):
    spec = tune_spec_from_dict(_with(structures=["fuzzy"], rules=True))
    s = spec.structures[0]
    sequence = _Sequence(spec, s, open_study(spec, s, f"sqlite:///{tmp_path / 's.db'}", "t"), 2)
    assert type(sequence.mirror.sampler).__name__ == "TPESampler"
    rule = next(p for p in s.parameters if p.choices is not None)
    assert rule.distribution().choices == ("VS", "S", "M", "L", "VL")
    trial = sequence.slots[0].trial
    assert trial.params == s.start()  # the first trial: the published values, rules included
    assert trial.params["kp_rule_00"] == "VL"


def test_storage_urls_keep_their_password_out_of_files_and_bad_ones_are_refused(tmp_path):
    assert public_url("postgresql://me:secret@db.example/q") == "postgresql://me:***@db.example/q"
    assert public_url("not a url") == "not a url"
    url = "postgresql://me:s%40cret@db.example/q"  # the password "s@cret", URL-encoded
    said = "FATAL: password s@cret refused for s%40cret\n\n(Background on this error at: ...)"
    assert public_text(said, url) == "FATAL: password *** refused for ***"
    assert public_text("no such host\nmore", "not a url") == "no such host"
    assert public_text("", "sqlite:///x.db") == ""
    spec = tune_spec_from_dict(SMALL)
    with pytest.raises(ConfigError, match="'--storage'.*cannot open the study there"):
        open_study(spec, spec.structures[0], "postgresql+nosuchdriver://u@h/db", "t")


def test_a_non_number_weight_is_refused():
    with pytest.raises(ConfigError, match="'tune.chattering_weight': must be a finite number"):
        tune_spec_from_dict(_with(chattering_weight="1"))


def test_the_package_names_its_api_and_refuses_other_names():
    assert tuning.tune is runner.tune and tuning.STRUCTURES[0] == "pd"
    with pytest.raises(AttributeError, match="no attribute 'tuner'"):
        tuning.tuner  # noqa: B018
    assert structure("fixed").preset == "fixed_mid"


def test_tune_from_a_file_with_the_default_fmu(tmp_path, client, monkeypatch):
    """A spec path and no fmu_path: the spec is loaded and the FMU built."""
    spec = tmp_path / "t.toml"
    spec.write_text('[simulation]\nstop_time = 2.0\n[tune]\nstructures = ["pd"]\nbudget = 1\n'
                    '[tune.train]\nruns = 2\n[tune.train.vary]\n'
                    '"simulation.seed" = {integers = [0, 9]}\n[tune.test]\nruns = 2\n'
                    '[tune.test.vary]\n"simulation.seed" = {integers = [10, 19]}\n')
    result = runner.tune(spec, client, out=tmp_path / "out", figures=False)
    assert result.summary["spec"]["source"] == str(spec)
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["figures"] == {}
    assert "tuned against tuned" not in (tmp_path / "out" / "report.md").read_text()


def test_include_inner_puts_the_inner_gains_of_that_preset_only_into_best_toml(tmp_path, client,
                                                                              fmu_path):
    from cosim.config import load_config
    from cosim.scenario import controller_blocks
    spec = {"simulation": {"stop_time": 2.0},
            "tune": {"structures": ["fixed"], "budget": 2, "include_inner": True,
                     "train": {"runs": 2, "vary": {"simulation.seed": {"integers": [0, 9]}}},
                     "test": {"runs": 2, "vary": {"simulation.seed": {"integers": [10, 19]}}}}}
    result = runner.tune(spec, client, out=tmp_path / "out", fmu_path=fmu_path, figures=False)
    best = result.best["fixed"]
    cfg = load_config(tmp_path / "out" / "best.toml")
    tuned = controller_blocks(cfg, "fixed_mid")
    assert tuned["attitude_smc"].c_phi == best["attitude.c_phi"]
    assert tuned["thrust_hsmc"].K == best["thrust.K"]
    assert tuned["scheduler_x"].kp == best["kp"]
    assert controller_blocks(cfg, "pd")["attitude_smc"].c_phi == 3.5  # Table 3, untouched
