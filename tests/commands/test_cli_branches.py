"""The command line's branches that test_cli.py and test_compare.py do not reach
(coverage: docs/coverage.md): bad arguments, sequential runs, a failed run in
``compare``, output folders that cannot be used, JSON of numpy values."""
from __future__ import annotations

import json

import numpy as np
import pytest

from cosim import default_config
from cosim.commands import cli
from cosim.experiment import figures as figures_module
from cosim.experiment.claim import claim
from cosim.experiment.comparison import run_comparison
from cosim.experiment.figures import compare_figures, fig_gains, run_figures
from cosim.results import OutputDir, OutputError, write_json


@pytest.fixture(scope="module")
def fmu_path():
    from fmu import build_fmu
    return build_fmu()


@pytest.mark.parametrize("argv, key", [
    (["compare", "--jobs", "0"], "'--jobs': must be >= 1 (got 0)"),
    (["run", "--preset", "pd", "--scenario", "ideal", "--fmu", "nowhere.fmu"],
     "'--fmu': file not found (got 'nowhere.fmu')"),
    (["linearize", "--grid", "1"], "'--grid': must be >= 2 (got 1)"),
])
def test_bad_arguments_exit_2_naming_them(tmp_path, capsys, argv, key):
    assert cli.main(argv + ["--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and key in err
    assert not (tmp_path / "out").exists()


def test_compare_reports_a_diverged_run_and_exits_1(tmp_path, capsys, fmu_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[simulation]\nstop_time = 5.0\n[disturbance]\namplitude = [1.5, 0.02, 0.02, 0.0005]\n'
                   '[compare]\npresets = ["pd"]\nscenarios = ["disturbed"]\nsettle_time = 2.0\n')
    status = cli.main(["compare", "--config", str(cfg), "--out", str(tmp_path / "out"), "--seeds", "0",
                       "--fmu", str(fmu_path), "--no-plots", "--no-linearize"])
    assert status == 1
    err = capsys.readouterr().err
    assert "quadcosim compare: pd/disturbed diverged at t = " in err
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] != "complete"


def test_sequential_comparison_logs_each_run(fmu_path):
    cfg = default_config().replace(simulation__stop_time=0.05, compare__presets=["pd", "fuzzy"],
                                   compare__scenarios=["ideal"], compare__robustness=[])
    lines: list[str] = []
    results = run_comparison(cfg, fmu_path, jobs=1, log=lines.append)
    assert list(results["ideal"]) == ["pd", "fuzzy"]
    assert [line.split(" (")[0] for line in lines] == ["[1/2] pd/ideal complete",
                                                      "[2/2] fuzzy/ideal complete"]
    # a scenario without both presets leaves the claim undetermined, and is not
    # part of the main figures
    assert claim({"ideal": {"pd": results["ideal"]["pd"].rmse()}})["holds"] is None


def test_figures_skip_what_a_comparison_lacks(tmp_path, fmu_path, monkeypatch):
    cfg = default_config().replace(simulation__stop_time=0.05, compare__presets=["pd_error_rate"],
                                   compare__scenarios=["ideal"], compare__robustness=[])
    runs = run_comparison(cfg, fmu_path, jobs=1)
    assert "trajectory_ideal" not in compare_figures(runs, tmp_path)  # neither pd nor fuzzy
    fuzzy = run_comparison(cfg.replace(compare__presets=["fuzzy"]), fmu_path, jobs=1)["ideal"]
    fig_gains({"ideal": fuzzy, "disturbed": runs["ideal"]}, tmp_path / "gains.png")
    assert (tmp_path / "gains.png").is_file()  # the scenario without fuzzy is skipped
    rows, drawn = len(fuzzy["fuzzy"].data), []

    def let_go(scenario_runs):  # what compare's child does once a scenario is drawn
        drawn.append(len(scenario_runs["fuzzy"].data))
        scenario_runs["fuzzy"].data = scenario_runs["fuzzy"].data[:0]

    gains = []  # the rows the gains' figure is drawn from: every scenario's, before any goes
    monkeypatch.setattr(figures_module, "fig_gains", lambda results, path: gains.append(
        [len(r["fuzzy"].data) for r in results.values()]) or path.name)
    files = compare_figures({"ideal": fuzzy, "disturbed": dict(fuzzy)}, tmp_path, drawn=let_go)
    assert gains == [[rows, rows]] and drawn == [rows, 0] and rows > 0  # one run: let go once
    assert list(files)[-1] == "gains"


def test_output_folders_that_cannot_be_used(tmp_path):
    with pytest.raises(OutputError, match="output folder / is a file system root"):
        OutputDir("/")
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="exists and is not a folder"):
        OutputDir(tmp_path / "file")
    out = OutputDir(tmp_path / "new")
    out.tmp.mkdir()  # a stale temporary folder of the same process is replaced
    (out.tmp / "stale").write_text("x")
    with out:
        (out.tmp / "summary.json").write_text("{}")
        assert out.commit() == out.path and out.commit() == out.path  # committing twice is fine
    assert sorted(p.name for p in out.path.iterdir()) == [".quadcosim-output", "summary.json"]
    failed = OutputDir(tmp_path / "failed")
    with pytest.raises(RuntimeError):
        with failed:
            raise RuntimeError("before anything was written")
    assert not failed.tmp.exists() and not failed.path.exists()  # nothing left behind


def test_json_of_numpy_values_and_paths(tmp_path):
    write_json(tmp_path / "v.json", {"n": np.int64(3), "a": np.array([1.5, np.nan]), "o": None,
                                     "p": tmp_path})
    assert json.loads((tmp_path / "v.json").read_text()) == {"n": 3, "a": [1.5, None], "o": None,
                                                             "p": str(tmp_path)}


def test_figures_of_a_scenario_without_runs(tmp_path):
    assert run_figures({"ideal": {}}, tmp_path) == {} and not any(tmp_path.iterdir())

