"""The figures of many runs: boxes from hand-checked quartiles and whiskers,
the scatter thinned to its budget, a history's best so far."""
import numpy as np
import pytest

from cosim.report import studies
from cosim.report.studies import box_statistics, versus_keys


def test_box_statistics_by_hand():
    b = box_statistics(np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 50, np.nan], dtype=float))
    # ten finite values: the quartiles by linear interpolation at 2.25, 4.5, 6.75
    assert (b["q1"], b["median"], b["q3"]) == pytest.approx((3.25, 5.5, 7.75))
    # 1.5 IQR = 6.75 beyond the box: 50 is an outlier, the whiskers end at 1 and 9
    assert (b["lowerfence"], b["upperfence"]) == (1.0, 9.0)
    assert b["mean"] == pytest.approx(9.5) and b["n"] == 10
    assert box_statistics(np.array([np.nan, np.inf])) is None


def test_the_scatter_keeps_at_most_its_budget(monkeypatch):
    monkeypatch.setattr(studies, "MAX_SCATTER", 100)
    n = 1000
    cols = {"preset": np.array(["pd", "fuzzy"] * n, dtype=object),
            "scenario": np.array(["disturbed"] * 2 * n, dtype=object),
            "status": np.array(["complete"] * (2 * n - 1) + ["diverged"], dtype=object),
            "k": np.arange(2 * n, dtype=float), "rmse_x": np.arange(2 * n, dtype=float)}
    fig = versus_keys(cols, ["k"], "disturbed", metrics=("rmse_x",))
    sizes = {t.name: len(t.x) for t in fig.data}
    assert sizes == {"pd": 100, "fuzzy": 100}  # 1000 (999 complete) -> every 10th
    assert fig.data[0].x[0] == 0.0 and fig.data[0].x[1] == 20.0  # pd's rows 0, 2, 4, ...


def test_a_preset_without_a_complete_run_gets_no_box():
    cols = {"preset": np.array(["pd", "pd", "fuzzy"], dtype=object),
            "scenario": np.array(["disturbed"] * 3, dtype=object),
            "status": np.array(["complete", "complete", "diverged"], dtype=object),
            "rmse_x": np.array([0.1, 0.3, np.nan])}
    fig = studies.distributions(cols, "disturbed", metrics=("rmse_x",))
    box, = fig.data
    assert box.name == "pd" and box.median == (0.2,) and box.lowerfence == (0.1,)


def test_the_seeds_table_of_an_ensemble_whose_every_run_failed():
    """No complete pair: the section's figures are NaN, or None once read back
    from summary.json; the table says n/a, it does not raise."""
    import json
    import math

    from cosim.report.tables import seeds_table
    nan = {"mean": math.nan, "ci_low": math.nan, "ci_high": math.nan, "wilcoxon_p": math.nan}
    section = {"seeds": 3, "scenario": "disturbed", "presets": {"fuzzy": {
        "improvement_pct": {a: nan for a in "xyz"}, "claim_ci": [math.nan, math.nan],
        "claim_held": 0, "claim_samples": 0, "divergence_rate": 0.0}}}
    read_back = json.loads(json.dumps(section).replace("NaN", "null"))
    for s in (section, read_back):
        text = seeds_table(s)
        assert "n/a [n/a, n/a]" in text and "0/0" in text, text
