"""The summary, the table and report.md of a comparison (cosim.experiment.comparison,
cosim.experiment.report) on made-up runs: partial and diverged runs."""
from cosim.experiment.comparison import comparison_summary
from cosim.experiment.report import format_table, write_report


def _fake_result(err, status="complete", rows=11):
    """A SimulationResult whose tracking error is ``err`` on every axis and row."""
    import numpy as np
    from cosim.recorder import SimulationResult
    names = ["time", "x", "y", "z", "x_ref", "y_ref", "z_ref"]
    data = np.zeros((rows, len(names)))
    data[:, 0] = np.linspace(0.0, 1.0, rows)
    data[:, 4:] = err
    return SimulationResult(names=names, data=data, status=status,
                            error=None if status == "complete" else {"time": 0.5, "message": "x"})


def test_summary_and_table_of_a_partial_run_say_undetermined(tmp_path):
    from cosim import default_config
    cfg = default_config().replace(compare__presets=["fuzzy", "pd"])
    results = {"ideal": {"fuzzy": _fake_result(0.1), "pd": _fake_result(1.0)},
               "disturbed": {"fuzzy": _fake_result(0.1), "pd": _fake_result(1.0, "partial", 3)}}
    s = comparison_summary(cfg, results, "Quadcopter.fmu")
    assert s["claim"]["holds"] is None
    assert s["claim"]["scenarios"]["ideal"]["holds"] is True
    assert s["claim"]["reason"] == "run pd/disturbed did not complete"
    assert format_table(s).splitlines()[-1].endswith(
        ": UNDETERMINED (run pd/disturbed did not complete)")
    write_report(tmp_path / "report.md", s)
    assert "**undetermined (run pd/disturbed did not complete)**" in (tmp_path / "report.md").read_text()
    results["disturbed"]["pd"] = _fake_result(1.0)
    assert comparison_summary(cfg, results, "Quadcopter.fmu")["claim"]["holds"] is True


def test_summary_and_report_show_a_diverged_run(tmp_path):
    from cosim import default_config
    cfg = default_config().replace(compare__presets=["fuzzy", "pd"], compare__scenarios=["disturbed"])
    pd_run = _fake_result(1.0, "diverged")
    pd_run.error = {"time": 3.8, "message": "diverged at t = 3.8 s: |phi| = 1.6 rad >= pi/2"}
    s = comparison_summary(cfg, {"disturbed": {"fuzzy": _fake_result(0.1), "pd": pd_run}}, "Q.fmu")
    assert s["status"] == "diverged"
    assert s["results"]["disturbed"]["pd"]["status"] == "diverged"
    assert s["results"]["disturbed"]["pd"]["error"]["time"] == 3.8
    assert s["claim"]["holds"] is None
    assert "disturbed  pd" in format_table(s) and "(diverged)" in format_table(s)
    write_report(tmp_path / "report.md", s)
    text = (tmp_path / "report.md").read_text()
    assert "| disturbed | `pd` (diverged) |" in text
    assert "`pd/disturbed` diverged (diverged at t = 3.8 s: |phi| = 1.6 rad >= pi/2)" in text
