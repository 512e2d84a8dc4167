"""cosim.ensemble.statistics against independent references: numpy's
figures, the coverage of a normal mean's CI, analytic paired improvements,
scipy's Wilcoxon test, the Wilson interval's defining equation, the
Ishigami function's analytic Sobol indices."""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from scipy import stats as st

from cosim.ensemble.statistics import (METRICS, PAIRED_METRICS, ensemble_statistics,
                                       format_statistics, restore_nan, unit_problem,
                                       wilson_interval)
from cosim.experiment.claim import CLAIM_XY, CLAIM_Z, claim_holds
from cosim.results import write_json


def make_table(samples, presets=("pd", "fuzzy"), scenarios=("disturbed",), *, values=None,
               status=None, extra=None, fill=1.0):
    """An ensemble table of every (scenario, preset, sample), in that order.

    ``values[metric]`` (arrays over the rows) and ``status`` (one str per row)
    override the defaults (every metric ``fill``, every run complete);
    ``extra`` adds columns (varied keys)."""
    rows = [(s, p, c) for c in scenarios for p in presets for s in samples]
    n = len(rows)
    table = {"sample": np.array([r[0] for r in rows], dtype=np.int64),
             "preset": np.array([r[1] for r in rows], dtype=object),
             "scenario": np.array([r[2] for r in rows], dtype=object),
             "status": np.array(status if status is not None else ["complete"] * n, dtype=object),
             "message": np.array([""] * n, dtype=object),
             "wall_s": np.full(n, 0.5), "divergence_time": np.full(n, math.nan)}
    for m in METRICS:
        table[m] = np.full(n, fill)
    for k, v in {**(values or {}), **(extra or {})}.items():
        table[k] = np.asarray(v)
    return table


def test_group_figures_are_numpys_over_the_complete_finite_runs():
    rng = np.random.default_rng(3)
    x = rng.gamma(2.0, 0.1, 12)
    x[3] = math.nan  # not measured
    status = ["complete"] * 12
    status[5], status[7] = "diverged", "failed"
    s = ensemble_statistics(make_table(range(12), ("fuzzy",), values={"rmse_x": x},
                                       status=status), [])
    g = s["groups"]["disturbed"]["fuzzy"]
    assert (g["runs"], g["complete"], g["diverged"], g["failed"]) == (12, 10, 1, 1)
    assert g["divergence_rate"] == pytest.approx(1 / 12)
    assert g["failure_rate"] == pytest.approx(1 / 12)
    used = np.delete(x, [3, 5, 7])
    f = g["metrics"]["rmse_x"]
    assert f["n"] == 9
    assert f["mean"] == pytest.approx(np.mean(used), rel=1e-12)
    assert f["median"] == pytest.approx(np.median(used), rel=1e-12)
    assert f["std"] == pytest.approx(np.std(used, ddof=1), rel=1e-12)
    assert f["p5"] == pytest.approx(np.percentile(used, 5), rel=1e-12)
    assert f["p95"] == pytest.approx(np.percentile(used, 95), rel=1e-12)
    assert f["ci_low"] < f["mean"] < f["ci_high"]
    # a constant metric: its CI is the value; the overall counts
    assert g["metrics"]["rmse_y"]["ci_low"] == g["metrics"]["rmse_y"]["ci_high"] == 1.0
    o = s["overall"]
    assert (o["runs"], o["samples"], o["complete"], o["diverged"], o["failed"]) == (12, 12, 10, 1, 1)
    assert o["wall_s_total"] == pytest.approx(6.0) and o["wall_s_mean"] == pytest.approx(0.5)
    assert o["presets"] == ["fuzzy"] and o["scenarios"] == ["disturbed"]
    assert s["paired"] == {} and "sobol" not in s  # no baseline, not a Sobol study


def test_a_group_of_one_or_no_value_has_no_ci():
    x = np.array([2.0, math.nan])
    g = ensemble_statistics(make_table(range(2), ("pd",), values={"rmse_x": x}), [])
    f = g["groups"]["disturbed"]["pd"]["metrics"]["rmse_x"]
    assert f["n"] == 1 and f["mean"] == f["median"] == f["p5"] == f["p95"] == 2.0
    assert math.isnan(f["std"]) and math.isnan(f["ci_low"]) and math.isnan(f["ci_high"])
    g = ensemble_statistics(make_table(range(2), ("pd",), values={"rmse_x": [math.nan] * 2}), [])
    f = g["groups"]["disturbed"]["pd"]["metrics"]["rmse_x"]
    assert f["n"] == 0 and all(math.isnan(f[k]) for k in ("mean", "median", "std", "p5", "ci_low"))


def test_the_95_percent_ci_covers_a_normal_mean_about_95_percent_of_the_time():
    # 400 groups (scenarios) of 40 normal draws of mean 3: the CI of each
    # group's mean covers 3 in about 95 % of them (binomial sd 1.1 %)
    groups, n, mu = 400, 40, 3.0
    x = np.random.default_rng(11).normal(mu, 0.5, groups * n)
    scenarios = [f"s{k}" for k in range(groups)]
    s = ensemble_statistics(make_table(range(n), ("pd",), scenarios, values={"rmse_x": x}), [])
    covered = [g["pd"]["metrics"]["rmse_x"]["ci_low"] <= mu <= g["pd"]["metrics"]["rmse_x"]["ci_high"]
               for g in s["groups"].values()]
    assert 0.91 <= np.mean(covered) <= 0.98
    # and the CI's width matches the t interval's to within 15 %
    g0 = s["groups"]["s0"]["pd"]["metrics"]["rmse_x"]
    t = st.t.ppf(0.975, n - 1) * g0["std"] / math.sqrt(n)
    assert (g0["ci_high"] - g0["ci_low"]) / (2 * t) == pytest.approx(1.0, abs=0.15)


def test_the_figures_are_reproducible_and_follow_the_seed():
    x = np.random.default_rng(5).normal(1.0, 0.2, 30)
    table = make_table(range(30), ("pd",), values={"rmse_x": x})
    a, b = ensemble_statistics(table, []), ensemble_statistics(table, [])
    c = ensemble_statistics(table, [], seed=1)
    fa = a["groups"]["disturbed"]["pd"]["metrics"]["rmse_x"]
    fc = c["groups"]["disturbed"]["pd"]["metrics"]["rmse_x"]
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert fa["ci_low"] != fc["ci_low"] and fa["mean"] == fc["mean"]
    wide = ensemble_statistics(table, [], confidence=0.99)["groups"]["disturbed"]["pd"]
    assert wide["metrics"]["rmse_x"]["ci_low"] < fa["ci_low"]


def test_paired_improvement_on_constructed_data():
    # preset = base (1 - f_i): the improvement of sample i is 100 f_i exactly
    n = 20
    f = np.linspace(-0.2, 0.6, n)
    base = np.random.default_rng(2).uniform(0.5, 2.0, n)
    rmse_x = np.r_[base, base * (1 - f)]
    s = ensemble_statistics(make_table(range(n), values={"rmse_x": rmse_x}), [])
    q = s["paired"]["disturbed"]["fuzzy"]["rmse_x"]
    assert q["pairs"] == n
    assert q["improvement_pct"] == pytest.approx(100 * np.mean(f), rel=1e-10)
    assert q["median_pct"] == pytest.approx(100 * np.median(f), rel=1e-10)
    assert q["ci_low"] < q["improvement_pct"] < q["ci_high"]
    assert q["wilcoxon_p"] == pytest.approx(st.wilcoxon(base - base * (1 - f)).pvalue, rel=1e-12)
    assert set(s["paired"]["disturbed"]) == {"fuzzy"}  # not the baseline against itself
    assert set(s["paired"]["disturbed"]["fuzzy"]) == {*PAIRED_METRICS, "claim_share", "claim_ci",
                                                     "claim_held", "claim_samples"}
    # the equal metrics: 0 %, no test
    same = s["paired"]["disturbed"]["fuzzy"]["rmse_y"]
    assert same["improvement_pct"] == 0.0 and math.isnan(same["wilcoxon_p"])


def test_a_pair_needs_two_complete_runs_finite_values_and_a_nonzero_baseline():
    n = 8
    base = np.full(n, 2.0)
    base[2] = 0.0        # baseline 0: no ratio
    pre = np.full(n, 1.0)
    pre[3] = math.nan    # not measured
    status = ["complete"] * (2 * n)
    status[4] = "diverged"       # the baseline's run of sample 4
    status[n + 5] = "failed"     # the preset's run of sample 5
    # the pairs left: samples 0, 1, 6, 7
    s = ensemble_statistics(make_table(range(n), values={"rmse_x": np.r_[base, pre]},
                                       status=status), [])
    q = s["paired"]["disturbed"]["fuzzy"]["rmse_x"]
    assert q["pairs"] == 4 and q["improvement_pct"] == 50.0
    assert q["wilcoxon_p"] == pytest.approx(st.wilcoxon(np.ones(4)).pvalue)
    # one pair only: no CI, no test
    t = make_table(range(1), values={"rmse_x": [2.0, 1.0]})
    q = ensemble_statistics(t, [])["paired"]["disturbed"]["fuzzy"]["rmse_x"]
    assert q["pairs"] == 1 and q["improvement_pct"] == 50.0
    assert math.isnan(q["ci_low"]) and math.isnan(q["wilcoxon_p"])
    # no pair at all
    t = make_table(range(2), values={"rmse_x": [0.0, 0.0, 1.0, 1.0]})
    q = ensemble_statistics(t, [])["paired"]["disturbed"]["fuzzy"]["rmse_x"]
    assert q["pairs"] == 0 and math.isnan(q["improvement_pct"]) and math.isnan(q["median_pct"])


def test_presets_pair_by_sample_not_by_row():
    # the preset's rows in another order and a sample the baseline lacks
    t = make_table(range(3), ("pd",), values={"rmse_x": [1.0, 2.0, 4.0]})
    u = make_table([2, 0, 1, 9], ("fuzzy",), values={"rmse_x": [2.0, 0.5, 1.0, 7.0]})
    table = {k: np.concatenate([t[k], u[k]]) for k in t}
    q = ensemble_statistics(table, [])["paired"]["disturbed"]["fuzzy"]
    assert q["rmse_x"]["pairs"] == 3 and q["rmse_x"]["improvement_pct"] == pytest.approx(50.0)
    assert q["claim_samples"] == 3


@pytest.mark.parametrize("bx, by, bz, px, py, pz, held", [
    (1.0, 1.0, 1.0, 0.6, 0.6, 1.1, True),    # exactly 40 % and -10 %: held
    (1.0, 1.0, 1.0, 0.5, 0.7, 1.0, False),   # y only 30 % better
    (1.0, 1.0, 1.0, 0.5, 0.5, 1.15, False),  # z 15 % worse
    (1.0, 1.0, 1.0, 0.1, 0.1, 0.5, True),
    (1.0, 1.0, 0.0, 0.1, 0.1, 0.0, False),   # z: pd's RMSE 0, not comparable
    (1.0, math.nan, 1.0, 0.1, 0.1, 0.1, False),  # y not measured
])
def test_the_claim_on_complete_pairs(bx, by, bz, px, py, pz, held):
    t = make_table(range(1), values={"rmse_x": [bx, px], "rmse_y": [by, py], "rmse_z": [bz, pz]})
    q = ensemble_statistics(t, [])["paired"]["disturbed"]["fuzzy"]
    assert (q["claim_held"], q["claim_samples"], q["claim_share"]) == (int(held), 1, float(held))


@pytest.mark.parametrize("base, preset, held", [
    ("complete", "diverged", False), ("complete", "failed", False),
    ("diverged", "complete", True), ("failed", "complete", True),
    ("diverged", "diverged", False), ("failed", "diverged", False),
])
def test_the_claim_rule_for_incomplete_runs(base, preset, held):
    # the figures say the claim fails (preset worse): only the statuses decide
    t = make_table(range(1), values={"rmse_x": [1.0, 2.0]}, status=[base, preset])
    q = ensemble_statistics(t, [])["paired"]["disturbed"]["fuzzy"]
    assert q["claim_held"] == int(held)
    assert claim_holds(base == "complete", preset == "complete",
                       {"rmse_x": -100.0, "rmse_y": 0.0, "rmse_z": 0.0}) is held


def test_the_claim_share_and_its_wilson_interval():
    n = 50
    px = np.where(np.arange(n) < 15, 0.5, 0.9)  # 15 of 50 samples 50 % better in x and y
    t = make_table(range(n), values={"rmse_x": np.r_[np.ones(n), px],
                                     "rmse_y": np.r_[np.ones(n), px]})
    q = ensemble_statistics(t, [])["paired"]["disturbed"]["fuzzy"]
    assert (q["claim_held"], q["claim_samples"], q["claim_share"]) == (15, 50, 0.3)
    assert q["claim_ci"] == list(wilson_interval(15, 50))
    assert CLAIM_XY == 40.0 and CLAIM_Z == 10.0


@pytest.mark.parametrize("k, n, conf", [(15, 50, 0.95), (1, 7, 0.95), (99, 100, 0.9), (40, 40, 0.95)])
def test_the_wilson_interval_solves_its_defining_equation(k, n, conf):
    # the Wilson interval's ends are the p with (k/n - p)^2 = z^2 p (1 - p) / n
    lo, hi = wilson_interval(k, n, conf)
    z = st.norm.ppf(0.5 + conf / 2)
    for p in (lo, hi):
        assert (k / n - p) ** 2 == pytest.approx(z * z * p * (1 - p) / n, abs=1e-12)
    assert lo <= k / n <= hi
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(0, 300)[0] == 0.0
    assert wilson_interval(10, 10)[1] == 1.0 and wilson_interval(300, 300)[1] == 1.0


def test_the_wilson_interval_of_no_sample_is_undefined():
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def _saltelli_table(n_base, fn, varied, presets=("pd",)):
    from SALib.sample import sobol as salib_sample

    problem = unit_problem(varied)
    u = salib_sample.sample(problem, n_base, calc_second_order=False, scramble=True, seed=7)
    x = -math.pi + 2 * math.pi * u
    n = len(u)
    values = {m: np.tile(v, len(presets)) for m, v in fn(x).items()}
    extra = {k: np.tile(x[:, j], len(presets)) for j, k in enumerate(varied)}
    return make_table(range(n), presets, values=values, extra=extra, fill=0.0)


def _ishigami(x):
    a, b = 7.0, 0.1
    f = np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])
    return {"rmse_x": f, "rmse_y": x[:, 0] + 2 * x[:, 1]}


def test_sobol_indices_of_the_ishigami_function():
    varied = ["plant.m", "plant.Ix", "plant.Iz"]
    table = _saltelli_table(1024, _ishigami, varied)
    order = np.random.default_rng(0).permutation(len(table["sample"]))  # rows in any order
    table = {k: v[order] for k, v in table.items()}
    s = ensemble_statistics(table, varied, sampling="sobol")
    ind = s["sobol"]["disturbed"]["pd"]
    for key, s1, total in zip(varied, (0.3139, 0.4424, 0.0), (0.5576, 0.4424, 0.2437)):
        assert ind["rmse_x"][key]["S1"] == pytest.approx(s1, abs=0.05)
        assert ind["rmse_x"][key]["ST"] == pytest.approx(total, abs=0.05)
        assert 0 < ind["rmse_x"][key]["ST_conf"] < 0.1
    # x1 + 2 x2 of uniform inputs: S1 = ST = 1/5, 4/5, 0
    for key, s1 in zip(varied, (0.2, 0.8, 0.0)):
        assert ind["rmse_y"][key]["S1"] == pytest.approx(s1, abs=0.05)
        assert ind["rmse_y"][key]["ST"] == pytest.approx(s1, abs=0.05)
    assert "does not vary" in ind["rms_U1"]["plant.m"]["note"]
    assert math.isnan(ind["rms_U1"]["plant.m"]["S1"])
    # the same indices run to run (SALib's bootstrap seeded, seed 0 included)
    again = ensemble_statistics(table, varied, sampling="sobol")["sobol"]["disturbed"]["pd"]
    assert again["rmse_x"] == ind["rmse_x"]
    text = format_statistics(s)
    i = ind["rmse_x"]
    assert re.search(rf"pd rmse_x +{i['plant.m']['S1']:.2g} / {i['plant.m']['ST']:.2g} +"
                     rf"{i['plant.Ix']['S1']:.2g} / {i['plant.Ix']['ST']:.2g}", text)
    assert "pd chattering_U1" in text and "pd rms_U1" not in text


def test_a_sobol_study_with_an_incomplete_run_gives_nan_and_says_why():
    varied = ["plant.m", "plant.Ix", "plant.Iz"]
    table = _saltelli_table(64, _ishigami, varied, presets=("pd", "fuzzy"))
    table["status"][70] = "diverged"  # a pd run
    table["rmse_y"][400] = math.nan   # a fuzzy run's metric
    s = ensemble_statistics(table, varied, sampling="sobol")["sobol"]["disturbed"]
    assert "1 of 320 runs not complete or rmse_x not finite" in s["pd"]["rmse_x"]["plant.m"]["note"]
    assert all(math.isnan(s["pd"]["rmse_x"][k][i]) for k in varied
               for i in ("S1", "S1_conf", "ST", "ST_conf"))
    assert "note" in s["fuzzy"]["rmse_y"]["plant.Ix"]
    assert "note" not in s["fuzzy"]["rmse_x"]["plant.Ix"]


def test_a_sobol_study_needs_the_whole_saltelli_matrix():
    varied = ["plant.m", "plant.Ix", "plant.Iz"]
    table = _saltelli_table(8, _ishigami, varied)
    cut = {k: v[:-1] for k, v in table.items()}
    with pytest.raises(ValueError, match=r"needs the samples 0 \.\. N \(3 \+ 2\) - 1.*'pd'.*39 "):
        ensemble_statistics(cut, varied, sampling="sobol")
    with pytest.raises(ValueError, match="over 0 keys"):
        ensemble_statistics(table, [], sampling="sobol")


def test_unit_problem():
    assert unit_problem(["a.b", "c.d"]) == {"num_vars": 2, "names": ["a.b", "c.d"],
                                            "bounds": [[0.0, 1.0], [0.0, 1.0]]}


def _good():
    return make_table(range(3), extra={"plant.m": [1.4, 1.5, 1.6] * 2})


@pytest.mark.parametrize("change, match", [
    (lambda t: t.pop("rmse_z"), "no column 'rmse_z'"),
    (lambda t: t.pop("plant.m"), "no column 'plant.m'"),
    (lambda t: t.update(rmse_x=np.ones(5)), "column 'rmse_x' .* 5 rows, column 'sample' 6"),
    (lambda t: t.update(wall_s=np.ones((6, 1))), "column 'wall_s' .* 2-D"),
    (lambda t: t["status"].__setitem__(2, "crashed"), "unknown status 'crashed'"),
    (lambda t: t.update(rmse_y=np.array(["a"] * 6)), "column 'rmse_y' .* not numeric"),
    (lambda t: t["sample"].__setitem__(1, 0), "more than one row of sample 0, preset 'pd'"),
    (lambda t: t.update(sample=t["sample"] + 0.5), "column 'sample' .* not of integers"),
])
def test_bad_tables_are_refused_naming_the_column_or_value(change, match):
    table = _good()
    change(table)
    with pytest.raises(ValueError, match=match):
        ensemble_statistics(table, ["plant.m"])


def test_bad_arguments_are_refused_naming_them():
    table = _good()
    with pytest.raises(ValueError, match="must map column names to arrays, not list"):
        ensemble_statistics([1, 2], [])
    with pytest.raises(ValueError, match="no rows"):
        ensemble_statistics({k: v[:0] for k, v in table.items()}, [])
    with pytest.raises(ValueError, match="sampling 'halton'"):
        ensemble_statistics(table, [], sampling="halton")
    with pytest.raises(ValueError, match="confidence 1.5"):
        ensemble_statistics(table, [], confidence=1.5)
    with pytest.raises(ValueError, match="n_resamples 10 "):
        ensemble_statistics(table, [], n_resamples=10)
    with pytest.raises(ValueError, match="n_resamples 200.5"):
        ensemble_statistics(table, [], n_resamples=200.5)


def test_format_statistics_shows_the_main_figures(tmp_path):
    n = 30
    rng = np.random.default_rng(4)
    base = rng.uniform(1.0, 2.0, n)
    t = make_table(range(n), values={"rmse_x": np.r_[base, 0.5 * base],
                                     "rmse_y": np.r_[base, 0.5 * base]})
    t["status"][n + 3] = "diverged"
    s = ensemble_statistics(t, [])
    text = format_statistics(s)
    g = s["groups"]["disturbed"]["pd"]["metrics"]["rmse_x"]
    assert f"{g['mean']:.4g} [{g['ci_low']:.4g}, {g['ci_high']:.4g}]" in text
    assert "+50.0 [+50.0, +50.0]" in text  # x: exactly half of pd's
    assert "29/30 = 96.7 %" in text         # the diverged sample does not hold
    assert "60 runs (59 complete, 1 diverged, 0 failed)" in text
    # the same table from the statistics' JSON (NaN written as null)
    write_json(tmp_path / "s.json", s)
    back = json.loads((tmp_path / "s.json").read_text())
    assert restore_nan(back)["groups"]["disturbed"]["pd"]["metrics"]["rmse_x"] == g
    assert format_statistics(back) == text
    one = ensemble_statistics(make_table(range(1), ("fuzzy",)), [])
    assert "fuzzy" in format_statistics(one) and "improvement" not in format_statistics(one)
