"""`quadcosim bench`: the suite on a tiny horizon (structure, RMSE checks), bad input.

No timing is asserted: the figures are the benchmark's output, not a test.
The suite's sizes are small too: the fuzzy evaluators timed on
:data:`FUZZY_POINTS` inputs, the table build on a :data:`TABLE_GRID` grid
(the 401 x 401 build takes seconds in NumPy). The ensembles' and the
tuning's figures are tested in test_bench_figures.py.
"""
import functools
import json
import statistics
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import compiled, fuzzy_costs, memory, suite
from cosim.commands import bench, cli

STOP = 0.1  # s: 100 steps
REPEAT = 2
#: inputs of the fuzzy evaluators' per-call figures (scikit-fuzzy gets its least, 20)
FUZZY_POINTS = 400
#: the grid of the table build's figure
TABLE_GRID = (101, 101)


@pytest.fixture(scope="module")
def bench_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "report.json"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fuzzy_costs, "measure",
                   functools.partial(fuzzy_costs.measure, points=FUZZY_POINTS))
        mp.setattr(fuzzy_costs, "table_build",
                   functools.partial(fuzzy_costs.table_build, TABLE_GRID))
        status = cli.main(["bench", "--stop-time", str(STOP), "--repeat", str(REPEAT),
                           "--out", str(out), "--ensemble-runs", "0", "--tune-trials", "0",
                           "--gym-steps", "0"])
    return status, out


def test_smoke_report_structure(bench_run):
    status, out = bench_run
    assert status == 0
    report = json.loads(out.read_text())
    assert report["schema"] == suite.SCHEMA
    assert report["complete"] is True
    n = report["work"]["n_steps"]
    assert n == round(STOP / 1e-3)
    p = report["project"]
    for key in ("wall_s", "us_per_step", "peak_rss_mb", "setup_s"):
        assert p[key] > 0
    assert len(p["wall_s_all"]) == REPEAT
    assert p["wall_s"] == pytest.approx(statistics.median(p["wall_s_all"]))
    assert p["wall_s_min"] <= p["wall_s"] <= p["wall_s_max"]
    assert p["us_per_step"] == pytest.approx(p["wall_s"] / n * 1e6)
    assert p["baseline_rss_mb"] <= p["peak_rss_mb"]
    split = p["split"]
    for key in ("fmu_s", "controllers_s", "sources_s", "master_s"):
        assert split[key] >= 0
    assert split["fmu_s"] > 0 and split["controllers_s"] > 0
    assert set(split["per_block_us"]) >= {"plant", "scheduler_x", "thrust_hsmc"}
    assert set(report["peers"]) == {"c_loop", "numpy_loop", "numpy_loop_table", "python_control"}
    for name in report["peers"]:
        peer = report["peers"][name]
        assert peer["wall_s"] > 0 and peer["peak_rss_mb"] > 0
        assert len(peer["wall_s_all"]) == REPEAT
        assert peer["rmse_matches"] is True
        assert max(peer["rmse_diff"].values()) <= 1e-3
        # the peers fly the same loop: positions agree closely, not only the RMSE
        assert peer["max_position_diff_m"] < 1e-4
        pairs = report["ratios_all"][name]
        assert pairs == pytest.approx([a / b for a, b in zip(peer["wall_s_all"],
                                                             p["wall_s_all"])])
        assert report["ratios"][name] == pytest.approx(statistics.median(pairs))
    # with the project's fuzzy table the NumPy loop and the C loop are the
    # project's arithmetic (to rounding)
    assert report["peers"]["numpy_loop_table"]["max_position_diff_m"] < 1e-12
    assert report["peers"]["c_loop"]["max_position_diff_m"] < 1e-12
    # the compiled engine: the project's rows, timed against every peer and the master
    c = report["compiled"]
    assert c["rmse_matches"] is True and c["max_position_diff_m"] == 0.0
    assert len(c["wall_s_all"]) == REPEAT and c["peak_rss_mb"] > 0
    assert set(report["ratios_compiled"]) == set(report["peers"]) | {"project"}
    assert report["ratios_compiled"]["project"] == pytest.approx(statistics.median(
        [a / b for a, b in zip(p["wall_s_all"], c["wall_s_all"])]))
    st = c["startup"]
    assert st["cold"]["first_run_s"] > st["warm"]["first_run_s"] > 0  # the cache is used
    many = c["many"]
    assert many["runs"] == suite.MANY_RUNS and many["complete"] == suite.MANY_RUNS
    assert many["us_per_run_step"] == pytest.approx(many["wall_s"] / many["runs"] / n * 1e6)
    sm = c["summary_memory"]
    assert sm["short"]["stop_time"] == STOP and sm["long"]["stop_time"] == suite.LONG_STOP_TIME
    assert sm["long"]["peak_rss_mb"] > 0
    fz = report["fuzzy"]
    for key in ("fast_us", "exact_us", "skfuzzy_us", "scheduler_us", "numpy_mamdani_us"):
        assert fz[key] > 0
    assert fz["skfuzzy_run_s"] == pytest.approx(fz["skfuzzy_us"] * 1e-6 * 4 * n)
    tb = fz["table_build"]
    assert tb["grid"] == list(TABLE_GRID) and tb["numpy_s"] > 0 and tb["numba_s"] > 0
    assert tb["speedup"] == pytest.approx(tb["numpy_s"] / tb["numba_s"])
    assert "fuzzy table build (Kp + Kd, 101 x 101): NumPy" in suite.render(report)
    assert {t["target"] for t in report["targets"]} == {
        "project_wall", "ratio_numpy_loop", "ratio_python_control", "project_memory",
        "compiled_vs_c_loop", "compiled_speedup", "many_vs_c_loop", "summary_memory_growth",
        "run_command_wall", "run_command_vs_import", "help_wall"}
    assert not any(t["applies"] for t in report["targets"])  # set for the 30 s run
    one = report["single_run"]
    assert one["stop_time"] == STOP and one["engine"] == "auto"
    assert len(one["wall_s_all"]) == REPEAT and one["wall_s"] == min(one["wall_s_all"])
    b = one["breakdown"]
    parts = ("interpreter_s", "imports_s", "inputs_s", "tables_s", "simulation_s", "writing_s")
    assert all(b[k] > 0 for k in parts) and sum(b[k] for k in parts) == pytest.approx(
        one["wall_s"], rel=1e-9)
    assert 0 < b["reported_s"] < b["simulation_s"]
    assert one["tables_built"] == 0  # after the warm-up every process reads them
    assert set(one["imported"]) <= {"numba", "scipy"}  # no dask, optuna, matplotlib ...
    assert one["ratio_to_import"] == pytest.approx(one["wall_s"] / one["import_numpy_fmpy_s"])
    assert 0 < one["help_s"] < one["wall_s"]
    assert "quadcosim run --preset fuzzy --scenario ideal --no-plots" in suite.render(report)
    wall = next(t for t in report["targets"] if t["target"] == "run_command_wall")
    assert wall["value"] == one["wall_s"] and wall["limit"] == 0.8
    ratio = next(t for t in report["targets"] if t["target"] == "ratio_numpy_loop")
    assert ratio["value"] == report["ratios"]["numpy_loop"]
    assert ratio["met"] == (ratio["value"] >= 4)


def test_rmse_check_against_the_projects_own_run(bench_run):
    """The project's RMSE in the report is the co-simulation's, over all rows."""
    from cosim import default_config, simulate
    report = json.loads(bench_run[1].read_text())
    r = simulate(default_config().replace(simulation__stop_time=STOP), "fuzzy", "ideal")
    assert report["project"]["rmse"] == pytest.approx(r.rmse(), rel=1e-12)


def _run(t, shift=0.0):
    x = np.sin(t)
    return {"time": t, "x": x + shift, "y": np.cos(t), "z": t, "x_ref": x + 0.1,
            "y_ref": np.cos(t), "z_ref": t}


def test_a_peer_off_by_more_than_the_tolerance_is_void():
    t = np.linspace(0, 1, 101)
    ok = suite._check_rmse(_run(t, 1e-5), _run(t))
    assert ok["rmse_matches"] and ok["max_position_diff_m"] == pytest.approx(1e-5)
    bad = suite._check_rmse(_run(t, 0.01), _run(t))
    assert not bad["rmse_matches"]
    assert bad["rmse_diff"]["x"] == pytest.approx(0.01)
    other_rows = suite._check_rmse(_run(t[:-1]), _run(t))
    assert not other_rows["rmse_matches"] and "rows" in other_rows["problem"]


@pytest.mark.parametrize("args, message", [
    (["--repeat", "0"], "--repeat must be >= 1, got 0"),
    (["--stop-time", "-1"], "--stop-time must be a finite number"),
    (["--stop-time", "nan"], "got nan"),
    (["--stop-time", "0.0005"], "got 0.0005"),
    (["--stop-time", "0.0015"], "whole number of 0.001 s steps, got 0.0015"),
    (["--peers", "matlab"], "got 'matlab'"),
    (["--peers", ""], "got ''"),
    (["--peers", " , "], "got ' , '"),
    (["--peers", "numpy_loop,numpy_loop"], "listed twice"),
    (["--ensemble-runs", "-1"], "--ensemble-runs must be within 0 .. 100000, got -1"),
    (["--tune-trials", "10001"], "--tune-trials must be within 0 .. 10000, got 10001"),
    (["--gym-steps", "-1"], "--gym-steps must be within 0 .. 100000000, got -1"),
])
def test_bad_arguments_exit_2_naming_the_value(args, message, tmp_path, capsys):
    out = tmp_path / "r.json"
    assert cli.main(["bench", "--out", str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_an_existing_file_is_kept(tmp_path, capsys):
    out = tmp_path / "notes.json"
    out.write_text('{"mine": 1}\n')
    assert cli.main(["bench", "--out", str(out)]) == 2
    assert "exists; use --force" in capsys.readouterr().err
    assert cli.main(["bench", "--out", str(out), "--force"]) == 2
    assert "not a report of quadcosim bench" in capsys.readouterr().err
    assert out.read_text() == '{"mine": 1}\n'
    assert cli.main(["bench", "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


@pytest.mark.parametrize("text", ["not json\n", "[1, 2]\n"])
def test_an_existing_file_that_is_not_a_json_object_is_kept(text, tmp_path, capsys):
    out = tmp_path / "notes.json"
    out.write_text(text)
    assert cli.main(["bench", "--out", str(out), "--force"]) == 2
    assert "not a report of quadcosim bench" in capsys.readouterr().err
    assert out.read_text() == text


def test_an_fmu_that_cannot_be_built_is_one_line_and_status_1(tmp_path, capsys, monkeypatch):
    import fmu

    def fail():
        raise fmu.BuildError("cc: error:\n   no such file")

    monkeypatch.setattr(fmu, "build_fmu", fail)
    assert cli.main(["bench", "--out", str(tmp_path / "r.json")]) == 1
    assert capsys.readouterr().err == ("quadcosim bench: cannot build the FMU: "
                                       "cc: error: no such file\n")
    assert not (tmp_path / "r.json").exists()


def test_a_report_that_cannot_be_written_keeps_the_table(tmp_path, capsys, monkeypatch):
    import fmu
    from cosim import results

    def full(path, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fmu, "build_fmu", lambda: None)
    monkeypatch.setattr(suite, "measure", lambda *a, **k: {"complete": True})
    monkeypatch.setattr(suite, "render", lambda report: "the table")
    monkeypatch.setattr(results, "write_json", full)
    assert cli.main(["bench", "--out", str(tmp_path / "r.json")]) == 1
    captured = capsys.readouterr()
    assert captured.out == "the table\n"
    assert captured.err.endswith(f"quadcosim bench: error: cannot write the report "
                                 f"{tmp_path / 'r.json'}: No space left on device "
                                 f"(the table above has its figures)\n")


def test_bench_outside_a_source_checkout_is_one_line(monkeypatch):
    monkeypatch.setattr(bench, "__file__", "/nowhere/cosim/commands/bench.py")
    with pytest.raises(SystemExit, match="the benchmark suite is part of the source checkout"):
        cli.main(["bench", "--help"])


def test_bench_puts_the_checkout_on_the_path(monkeypatch):
    root = str(Path(bench.__file__).resolve().parents[2])
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p != root])
    bench._checkout()
    assert sys.path[0] == root
    assert str(Path(suite.__file__).resolve().parents[1]) == root  # the checkout's suite


def test_without_scikit_fuzzy_its_figures_are_none(monkeypatch):
    """scikit-fuzzy is a test-only dependency: the suite reports it missing, not a crash."""
    import builtins

    from benchmarks import fuzzy_costs
    real_import = builtins.__import__

    def no_skfuzzy(name, *args, **kwargs):
        if name.split(".")[0] == "skfuzzy":
            raise ImportError("No module named 'skfuzzy'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_skfuzzy)
    fz = fuzzy_costs.measure(n_steps=100, points=400)
    assert fz["skfuzzy_us"] is None and fz["skfuzzy_run_s"] is None
    assert "pip install" in fz["skfuzzy_missing"]
    assert fz["fast_us"] > 0 and fz["exact_us"] > 0
    report = {"work": {"stop_time": 0.1, "trajectory": "spiral", "preset": "fuzzy",
                       "scenario": "ideal", "n_steps": 100, "step": 1e-3,
                       "fuzzy_evaluations_per_step": 4},
              "repeat": 1, "fuzzy": fz, "targets": [], "peers": {},
              "project": {"wall_s": 0.1, "wall_s_min": 0.1, "wall_s_max": 0.1,
                          "us_per_step": 1000.0, "rmse": {"x": 0.0, "y": 0.0, "z": 0.0},
                          "split": {"fmu_s": 0.01, "controllers_s": 0.01, "sources_s": 0.01,
                                    "master_s": 0.01, "fmu_us_per_step": 1.0,
                                    "controllers_us_per_step": 1.0,
                                    "sources_us_per_step": 1.0, "master_us_per_step": 1.0,
                                    "stub_master_s": 0.01}}}
    assert "scikit-fuzzy not measured" in suite.render(report)


def test_default_report_name_is_fresh(tmp_path, monkeypatch):
    from cosim.results import default_out
    monkeypatch.chdir(tmp_path)
    a = default_out("bench", ".json")
    assert a.parent.name == "results" and a.name.startswith("bench-") and a.suffix == ".json"
    a.parent.mkdir()
    a.write_text("{}")
    b = default_out("bench", ".json")
    assert b != a and not b.exists() and b.suffix == ".json"
    # within the same second the counter goes before the suffix
    assert b.name in (a.name[:-len(".json")] + "-2.json",) or b.name[6:21] != a.name[6:21]


def test_engine_compiled_times_only_the_compiled_engine(bench_run, tmp_path, monkeypatch):
    """The figures that do not depend on the engines chosen (the compiled
    engine's cold and warm start-up, the fuzzy evaluators', each
    contender's peak memory in a fresh interpreter) are the smoke run's,
    measured once in this module."""
    smoke = json.loads(bench_run[1].read_text())

    def peak_memory(contender, stop_time, step=1e-3, record=None):
        """The smoke run's peak memory of the same contender and horizon."""
        if record == "summary":
            entry = next(e for e in smoke["compiled"]["summary_memory"].values()
                         if e["stop_time"] == stop_time)
        else:
            entry = smoke["compiled"] if contender == "compiled" else smoke["peers"][contender]
        return {k: entry[k] for k in ("baseline_rss_mb", "peak_rss_mb", "run_rss_mb")}

    monkeypatch.setattr(memory, "measure", peak_memory)
    monkeypatch.setattr(compiled, "startup", lambda: smoke["compiled"]["startup"])
    monkeypatch.setattr(fuzzy_costs, "measure", lambda n_steps: dict(smoke["fuzzy"]))
    monkeypatch.setattr(fuzzy_costs, "table_build", lambda repeat: smoke["fuzzy"]["table_build"])
    out = tmp_path / "r.json"
    assert cli.main(["bench", "--stop-time", "0.1", "--repeat", "1", "--peers", "c_loop",
                     "--engine", "compiled", "--out", str(out), "--ensemble-runs", "0",
                     "--tune-trials", "0", "--gym-steps", "0"]) == 0
    report = json.loads(out.read_text())
    assert report["engine"] == "compiled" and "project" not in report
    assert "rmse_diff" not in report["compiled"]  # the reference of the RMSE checks
    assert report["peers"]["c_loop"]["rmse_matches"] is True
    assert set(report["ratios_compiled"]) == {"c_loop"} and "ratios" not in report
    assert {t["target"] for t in report["targets"]} == {
        "compiled_vs_c_loop", "many_vs_c_loop", "summary_memory_growth", "run_command_wall",
        "run_command_vs_import", "help_wall"}
    assert report["single_run"]["engine"] == "compiled"
    sm = report["compiled"]["summary_memory"]
    assert (sm["short"]["stop_time"], sm["long"]["stop_time"]) == (0.1, suite.LONG_STOP_TIME)
