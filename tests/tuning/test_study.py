"""The objective, and a study's trials: budget, published first trial, CMA-ES on an
analytic function, failures, interruption and continuation (real optuna, SQLite)."""
import math

import numpy as np
import optuna
import pytest

from cosim.checks import ConfigError
from cosim.tuning.spec import tune_spec_from_dict
from cosim.tuning.study import (_Sequence, finished_trials, objective, open_study, optimise,
                                recorded_trials, trial_changes)

from .test_spec import SMALL, _with


def test_the_objective_is_the_mean_with_a_penalty_for_runs_that_did_not_complete():
    cols = {"status": np.array(["complete", "diverged", "complete", "complete"]),
            "rmse_x": np.array([0.1, 5.0, 0.3, np.nan]),
            "rmse_y": np.array([0.3, 5.0, 0.1, 0.2]),
            "chattering_U2": np.array([0.02, 1.0, 0.04, 0.0]),
            "chattering_U3": np.array([0.04, 1.0, 0.02, 0.0])}
    got = objective(cols, chattering_weight=2.0, divergence_penalty=10.0)
    run0 = 0.2 + 2.0 * 0.03
    run2 = 0.2 + 2.0 * 0.03
    assert got["objective"] == pytest.approx((run0 + 10.0 + run2 + 10.0) / 4)
    assert got["rmse_xy"] == pytest.approx(0.2) and got["chattering"] == pytest.approx(0.03)
    assert (got["not_complete"], got["runs"]) == (2, 4)
    none = objective({**cols, "status": np.array(["failed"] * 4)}, 1.0, 3.0)
    assert none["objective"] == 3.0 and math.isnan(none["rmse_xy"])


def test_a_trials_changes_are_dotted_keys_of_its_preset():
    spec = tune_spec_from_dict(SMALL)
    s = spec.structures[0]
    assert trial_changes(s, {"kp": 0.5, "kd": 0.2}) == {"presets.pd.kp": 0.5,
                                                        "presets.pd.kd": 0.2}


def _bowl(params):
    """An analytic objective with its minimum at kp = 0.5, kd = 0.2 (log scale)."""
    v = math.log(params["kp"] / 0.5) ** 2 + math.log(params["kd"] / 0.2) ** 2
    return {"objective": v, "rmse_xy": v, "chattering": 0.0, "not_complete": 0, "runs": 1,
            "wall_s": 0.0}


def test_cma_es_finds_an_analytic_minimum_and_the_first_trial_is_published(tmp_path):
    spec = tune_spec_from_dict(_with(budget=60))
    s = spec.structures[0]
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    study = open_study(spec, s, storage, "t-pd")
    seen = []
    optimise(spec, s, study, _bowl, parallel=2, progress=lambda d, n, st, t: seen.append(d))
    trials = finished_trials(study)
    assert len(trials) == 60 and seen[-1] == 60 and seen == sorted(seen)
    assert trials[0].params == {"kp": 0.1, "kd": 0.15}
    assert trials[0].value == pytest.approx(_bowl(trials[0].params)["objective"])
    # random search would land this close with a chance of about 6 % in 60 trials
    assert study.best_trial.params["kp"] == pytest.approx(0.5, rel=0.1)
    assert study.best_trial.params["kd"] == pytest.approx(0.2, rel=0.1)
    assert type(_Sequence(spec, s, study, 1).mirror.sampler).__name__ == "CmaEsSampler"
    # the same command again: continued, nothing more to run at this budget
    again = open_study(spec, s, storage, "t-pd")
    optimise(spec, s, again, _bowl, parallel=2)
    assert len(finished_trials(again)) == 60


def _record(study):
    return [(t.number, t.state, t.params, t.value) for t in study.get_trials()]


def _rules_bowl(params):
    """An analytic objective over the fuzzy structure's floats and rule consequents."""
    v = sum((x - 0.4) ** 2 for x in params.values() if isinstance(x, float))
    v += sum(c != "M" for c in params.values() if isinstance(c, str)) / 50
    return {"objective": v, "rmse_xy": v, "chattering": 0.0, "not_complete": 0, "runs": 1,
            "wall_s": 0.0}


def _interrupted_at(calls: set[int], objective):
    """``objective`` that raises KeyboardInterrupt (as a signal does) at these calls, counted
    over the whole test; the trials in flight are cut short with it."""
    count = iter(range(10**6))

    def evaluate(params):
        if next(count) in calls:
            raise KeyboardInterrupt
        return objective(params)

    return evaluate


@pytest.mark.parametrize("rules,objective,budget,calls", [
    (False, _bowl, 14, {1, 6, 9, 10, 15}),  # the first trials, mid-study, the last ones
    (True, _rules_bowl, 12, {2, 11}),  # TPE's random start, its model (n_startup_trials=10)
], ids=["CMA-ES", "TPE"])
def test_a_continued_study_is_the_study_never_interrupted(tmp_path, rules, objective, budget,
                                                          calls):
    """Interrupted several times, then continued (with another parallelism once):
    the same trials, parameters and values as the study never interrupted."""
    spec = tune_spec_from_dict(_with(budget=budget, structures=["fuzzy"], rules=True) if rules
                               else _with(budget=budget))
    s = spec.structures[0]
    reference = open_study(spec, s, f"sqlite:///{tmp_path / 'r.db'}", "t")
    optimise(spec, s, reference, objective, parallel=3)
    expected = _record(reference)
    assert len(expected) == budget and len({str(p) for _, _, p, _ in expected}) == budget
    storage = f"sqlite:///{tmp_path / 'c.db'}"
    evaluate = _interrupted_at(calls, objective)
    interrupted = 0
    for parallel in (3, 3, 3, 1, 3, 3, 3):  # the first start's 3 is kept
        study = open_study(spec, s, storage, "t")
        try:
            optimise(spec, s, study, evaluate, parallel=parallel)
            break
        except KeyboardInterrupt:
            interrupted += 1
            assert len(recorded_trials(study)) < budget
    assert interrupted >= len(calls) - 1  # two raised at once are one interruption
    assert _record(open_study(spec, s, storage, "t")) == expected


def test_a_larger_budget_continues_the_same_sequence(tmp_path):
    spec = tune_spec_from_dict(_with(budget=9))
    s = spec.structures[0]
    reference = open_study(spec, s, f"sqlite:///{tmp_path / 'r.db'}", "t")
    optimise(spec, s, reference, _bowl, parallel=2)
    storage = f"sqlite:///{tmp_path / 's.db'}"
    small = tune_spec_from_dict(_with(budget=4))
    optimise(small, s, open_study(small, s, storage, "t"), _bowl, parallel=2)
    study = open_study(spec, s, storage, "t")
    optimise(spec, s, study, _bowl, parallel=2)
    assert _record(study) == _record(reference)


def test_a_record_the_sampler_does_not_draw_is_refused(tmp_path):
    spec = tune_spec_from_dict(_with(budget=3))
    s = spec.structures[0]
    study = open_study(spec, s, f"sqlite:///{tmp_path / 'r.db'}", "t")
    study.add_trial(optuna.trial.create_trial(params={"kp": 0.2, "kd": 0.2},
                                              distributions={p.name: p.distribution()
                                                             for p in s.parameters},
                                              value=1.0))
    with pytest.raises(ConfigError, match="'--study'.*its trial 0 is not the one this sampler"):
        optimise(spec, s, study, _bowl, parallel=2)


def test_failed_evaluations_are_kept_as_failed_trials_and_three_in_a_row_stop(tmp_path):
    spec = tune_spec_from_dict(_with(budget=4))
    s = spec.structures[0]
    study = open_study(spec, s, f"sqlite:///{tmp_path / 'f.db'}", "t")
    calls = []

    def flaky(params):
        calls.append(params)
        if len(calls) == 2:
            raise RuntimeError("worker lost")
        return _bowl(params)

    optimise(spec, s, study, flaky, parallel=1)
    failed = study.get_trials(states=(optuna.trial.TrialState.FAIL,))
    assert len(finished_trials(study)) == 4 and len(failed) == 1
    assert failed[0].user_attrs["error"] == "RuntimeError: worker lost"
    before = [(t.number, t.state, t.params, t.value) for t in study.get_trials()]
    optimise(spec, s, open_study(spec, s, f"sqlite:///{tmp_path / 'f.db'}", "t"), flaky,
             parallel=1)  # the failure replayed as recorded: nothing runs again
    assert len(calls) == 5 and [(t.number, t.state, t.params, t.value)
                                for t in study.get_trials()] == before

    def broken(params):
        raise ValueError("no FMU")

    spec2 = tune_spec_from_dict(_with(budget=10))
    study2 = open_study(spec2, s, f"sqlite:///{tmp_path / 'g.db'}", "t")
    with pytest.raises(ValueError, match="no FMU"):
        optimise(spec2, s, study2, broken, parallel=1)
    assert len(study2.get_trials(states=(optuna.trial.TrialState.FAIL,))) == 3


def test_a_study_with_another_objective_or_a_bad_storage_is_refused(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    spec = tune_spec_from_dict(SMALL)
    open_study(spec, spec.structures[0], storage, "t")
    other = tune_spec_from_dict(_with(chattering_weight=3.0))
    with pytest.raises(ConfigError, match="'--study'.*another objective"):
        open_study(other, other.structures[0], storage, "t")
    with pytest.raises(ConfigError, match="'--storage'"):
        open_study(spec, spec.structures[0], "nosuchdb://x", "t")
    with pytest.raises(ConfigError, match="'--storage'"):
        open_study(spec, spec.structures[0], f"sqlite:///{tmp_path}/no/such/dir/s.db", "t")


def test_the_same_seed_gives_the_same_study_whatever_order_trials_finish_in(tmp_path):
    import random
    import time

    spec = tune_spec_from_dict(_with(budget=12))
    s = spec.structures[0]

    def jittery(params, rng=random.Random()):
        time.sleep(rng.uniform(0, 0.03))  # trials finish in a random order
        return _bowl(params)

    params = []
    for k in range(2):
        study = open_study(spec, s, f"sqlite:///{tmp_path / f'{k}.db'}", "t")
        optimise(spec, s, study, jittery, parallel=3)
        params.append([t.params for t in finished_trials(study)])
    assert params[0] == params[1] and len(params[0]) == 12
