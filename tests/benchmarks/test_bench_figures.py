"""The ensembles' and the tuning's figures of `quadcosim bench` on a small
ensemble and a small study (benchmarks/ensemble.py, benchmarks/tuning.py):
their structure and counts; the figures themselves are the benchmark's output.
A file of their own: each starts Dask clusters, so that the suite's workers
share them out (test_bench.py has the rest of the suite's smoke tests)."""
import pytest

from benchmarks import suite


def test_the_ensembles_figures_on_a_small_ensemble():
    """benchmarks/ensemble.py on 4 runs of 0.1 s: the structure and the counts
    (the figures themselves are the benchmark's output, not asserted)."""
    from benchmarks import ensemble
    e2e = ensemble.end_to_end(4, 0.1, cold=False, fill=False)
    assert e2e["warm"]["complete"] == 4 and e2e["warm"]["wall_s"] > 0
    sc = ensemble.scaling(4, 0.1)
    for w in ("1", "2"):
        assert sc[w]["complete"] == 4 and sc[w]["worker_peak_mb"] > 50
        assert sc[w]["runs_per_s"] == pytest.approx(4 / sc[w]["wall_s"])
    assert sc["efficiency"] == pytest.approx(sc["2"]["runs_per_s"] / (2 * sc["1"]["runs_per_s"]))
    report = {"ensemble": {"runs": 4, "stop_time": 0.1, "preset": "fuzzy",
                           "scenario": "disturbed", "end_to_end": e2e, "scaling": sc}}
    lines = "\n".join(suite._ensemble_lines(report))
    assert "4 runs (fuzzy, disturbed, 0.1 s)" in lines and "parallel efficiency" in lines


def test_the_tunings_figures_on_a_small_study():
    """benchmarks/tuning.py on 3 trials of 0.2 s runs: the figures, consistent with
    each other, in the lines and the targets."""
    from benchmarks import tuning
    tuning.TRAIN_RUNS, old = 2, tuning.TRAIN_RUNS
    try:
        report = tuning.measure(3, 0.2)
    finally:
        tuning.TRAIN_RUNS = old
    for name in tuning.STRUCTURES:
        e = report[name]
        assert e["trials_s"] > 0 and e["s_per_trial"] == pytest.approx(e["trials_s"] / 3)
        assert 0 < e["trial_latency_s"] and e["best_objective"] <= e["published_objective"]
    text = "\n".join(tuning.lines(report))
    assert "3 trials of 2 runs" in text and "fuzzy:" in text
    targets = suite._targets({"work": {"stop_time": 0.2}, "tune": report})
    assert [t["target"] for t in targets] == ["tune_trial"]  # the 200-trial one needs 200
