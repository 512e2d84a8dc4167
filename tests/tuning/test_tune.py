"""``tune`` end to end on a real local cluster: each trial's objective against
independent ``simulate()`` runs, the published fuzzy values against the
paper's rule bases, the outputs, continuing a study, and the command line."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import pytest

from cosim import simulate
from cosim.config import load_config
from cosim.checks import ConfigError
from cosim.commands import cli
from cosim.ensemble.runner import columns_of
from cosim.tuning import tune
from cosim.tuning.spec import tune_spec_from_dict

ROOT = Path(__file__).resolve().parents[2]
SHORT = {"simulation": {"stop_time": 4.0},
         "tune": {"structures": ["pd", "fuzzy"], "budget": 3, "chattering_weight": 2.0,
                  "train": {"runs": 3, "sampling": "lhs", "vary": {
                      "simulation.seed": {"integers": [0, 999]},
                      "plant.m": {"uniform": [1.4, 1.6]}}},
                  "test": {"runs": 4, "vary": {
                      "simulation.seed": {"integers": [1000, 1999]},
                      "plant.m": {"uniform": [1.4, 1.6]}}}}}


@pytest.fixture(scope="module")
def tuned(tmp_path_factory, client, fmu_path):
    out = tmp_path_factory.mktemp("tune") / "out"
    return tune(SHORT, client, out=out, fmu_path=fmu_path)


def _objective_by_hand(cfg, preset, samples, weight, penalty):
    """The objective from simulate() runs, one per training sample (not the ensemble engine)."""
    terms = []
    for sample in samples:
        r = simulate(cfg.with_values(sample), preset=preset, scenario="disturbed")
        m = r.metrics()
        if r.status != "complete" or m["divergence"] is not None:
            terms.append(penalty)
            continue
        terms.append((m["rmse"]["x"] + m["rmse"]["y"]) / 2
                     + weight * (m["chattering"]["U2"] + m["chattering"]["U3"]) / 2)
    return float(np.mean(terms))


def test_the_best_trials_objective_is_that_of_independent_runs_of_best_toml(tuned):
    spec = tuned.spec
    cfg = load_config(tuned.path / "best.toml")
    for s in spec.structures:
        best = tuned.summary["structures"][s.name]["best"]
        assert best["params"] == tuned.best[s.name]
        by_hand = _objective_by_hand(cfg, s.preset, spec.train.samples, 2.0, 10.0)
        assert best["objective"] == pytest.approx(by_hand, rel=1e-9)


def test_the_published_fuzzy_trial_is_the_papers_controller(tuned):
    """Trial 0 (the published parameterisation) scores what the built-in rule
    bases score on the training set."""
    s = tuned.summary["structures"]["fuzzy"]
    published = [r for r in tuned.summary["table"]
                 if (r["structure"], r["parameters"], r["set"]) == ("fuzzy", "published", "train")]
    assert s["history"][0][0] == 0
    assert s["published_objective"] == pytest.approx(published[0]["objective"], rel=1e-6)


def test_the_outputs_and_the_table_agree_with_the_ensembles_files(tuned):
    import pyarrow.parquet as pq
    out = tuned.path
    for name in ("best.toml", "summary.json", "report.md", "history.png", "study.db",
                 "tune.json"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["structures"]["pd"]["trials"] == 3
    assert summary["structures"]["pd"]["sampler"] == "CMA-ES"
    assert len(summary["table"]) == 2 * 2 * 2 and len(summary["pairs"]) == 1
    cols = columns_of(pq.read_table(out / "test-tuned" / "runs.parquet"))
    for row in summary["table"]:
        if (row["set"], row["parameters"]) == ("test", "tuned"):
            mine = cols["preset"] == {"pd": "pd", "fuzzy": "fuzzy"}[row["structure"]]
            assert row["rmse_x"]["mean"] == pytest.approx(cols["rmse_x"][mine].mean())
            assert row["runs"] == 4
    pair = summary["pairs"][0]
    assert (pair["structure"], pair["against"]) == ("fuzzy", "pd")
    base, fz = cols["rmse_y"][cols["preset"] == "pd"], cols["rmse_y"][cols["preset"] == "fuzzy"]
    assert pair["rmse_y"]["improvement_pct"] == pytest.approx(np.mean(100 * (base - fz) / base))
    report = (out / "report.md").read_text()
    assert "## Tuned against tuned" in report and "| kp |" in report
    from cosim.tuning.report import format_tables
    text = format_tables(summary)
    assert "tuned against tuned, held-out test set (4 sample points, paired):" in text
    assert text.count("\nfuzzy ") == 4 + 1  # published and tuned, train and test; the pair


def test_the_same_folder_continues_and_another_objective_is_refused(tuned, client, fmu_path):
    before = [t.value for t in optuna.load_study(
        study_name="quadcosim-pd", storage=f"sqlite:///{tuned.path / 'study.db'}").trials]
    stale = tuned.path / "test-tuned.partial"  # as an interrupted evaluation leaves it
    stale.mkdir()
    (stale / "ensemble.json").write_text("{}")
    more = {**SHORT, "tune": {**SHORT["tune"], "structures": ["pd"], "budget": 5}}
    again = tune(more, client, out=tuned.path, fmu_path=fmu_path, figures=False)
    trials = optuna.load_study(study_name="quadcosim-pd",
                               storage=f"sqlite:///{tuned.path / 'study.db'}").trials
    assert len(trials) == 5 and [t.value for t in trials[:3]] == before
    assert again.summary["structures"]["pd"]["trials"] == 5
    assert not stale.exists() and (tuned.path / "test-tuned" / "runs.parquet").is_file()
    other = {**SHORT, "tune": {**SHORT["tune"], "chattering_weight": 0.5}}
    with pytest.raises(ConfigError, match="'--out'.*another objective"):
        tune(other, client, out=tuned.path, fmu_path=fmu_path)


def test_a_folder_that_is_not_a_tuning_is_refused(tmp_path, client, fmu_path):
    from cosim.results import OutputError
    (tmp_path / "mine.txt").write_text("keep me")
    with pytest.raises(OutputError, match="not a quadcosim tuning folder"):
        tune(SHORT, client, out=tmp_path, fmu_path=fmu_path)
    assert (tmp_path / "mine.txt").read_text() == "keep me"


def _refused(capsys, *args) -> str:
    """``quadcosim tune ARGS`` in this process (the refusals come before any
    cluster or trial; the command's real processes are the signals' tests):
    exit status 2; returns what it wrote to stderr."""
    status = cli.main(["tune", *args])
    err = capsys.readouterr().err
    assert status == 2, err
    return err


def _cli(*args, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "cosim.commands.cli", "tune", *args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, **kw)


@pytest.mark.parametrize("args, key", [
    (["--budget", "0"], "--budget"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers"),
    (["--structure", "pd,pid"], "--structure"),
    (["--structure", "pd,"], "--structure"),
    (["--study", " "], "--study"),
    (["--config", "no-such.toml"], "--config"),
])
def test_bad_arguments_exit_2_naming_them(args, key, tmp_path, capsys):
    err = _refused(capsys, *args, "--out", str(tmp_path / "o"))
    assert f"'{key}'" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


TINY = ('[simulation]\nstop_time = 1.0\n[tune]\nstructures = ["pd"]\nbudget = 6\n'
        '[tune.train]\nruns = 2\n[tune.train.vary]\n"simulation.seed" = {integers = [0, 99]}\n'
        '[tune.test]\nruns = 2\n[tune.test.vary]\n"simulation.seed" = {integers = [100, 199]}\n')


def _trials(out: Path) -> list:
    study = optuna.load_study(study_name="quadcosim-pd", storage=f"sqlite:///{out / 'study.db'}")
    return [(t.number, t.state, t.params, t.value) for t in study.trials]


def _until(condition, proc, timeout: float = 300.0) -> None:
    deadline = time.time() + timeout
    while not condition():
        assert proc.poll() is None and time.time() < deadline, "never got there"
        time.sleep(0.05)


def test_a_tuning_interrupted_and_continued_is_the_tuning(tmp_path, client, fmu_path):
    """SIGINT while the local cluster starts, SIGTERM mid-study (trials running), then
    the same command to its end: the trials and best.toml of the tuning never
    interrupted (the same seed; the two workers of ``client`` as ``--workers 2``)."""
    spec = tmp_path / "tune.toml"
    spec.write_text(TINY)
    reference = tune(spec, client, out=tmp_path / "reference", fmu_path=fmu_path, figures=False)
    out = tmp_path / "out"
    args = ["--config", str(spec), "--out", str(out), "--workers", "2", "--fmu", str(fmu_path)]
    proc = _cli(*args, "--no-plots")
    _until(lambda: (out / "tune.json").is_file(), proc)  # then the cluster starts
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and len(err.splitlines()) == 1, err
    assert "every finished trial is kept in" in err and _trials(out) == []
    proc = _cli(*args, "--no-plots")
    _until(lambda: (out / "study.db").is_file() and len(_trials(out)) >= 2, proc)
    os.killpg(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143 and len(err.splitlines()) == 1, err
    assert 2 <= len(_trials(out)) < 6 and not (out / "best.toml").exists()
    proc = _cli(*args)
    stdout, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert _trials(out) == _trials(reference.path)
    assert load_config(out / "best.toml")["presets"] == \
        load_config(reference.path / "best.toml")["presets"]
    assert "tuned against tuned" not in stdout and "pd" in stdout
    assert f"and {out / 'report.html'}" in stdout
    assert "plotly" in (out / "report.html").read_text(encoding="utf-8")[:20000].lower()


@pytest.mark.parametrize("url", [
    "postgresql+psycopg2://user:PASS%2Fw0rd@127.0.0.1:1/db",  # no driver here, or no server
    "mysql+pymysql://user:PASS%2Fw0rd@127.0.0.1:1/db",
    "sqlite:////no/such/folder/study.db",
])
def test_a_storage_that_cannot_be_opened_shows_no_password_and_leaves_no_folder(url, tmp_path,
                                                                             capsys):
    err = _refused(capsys, "--storage", url, "--budget", "1", "--workers", "1", "--out",
                   str(tmp_path / "o" / "deeper"))
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "cannot open the study there" in lines[0], err
    assert "PASS" not in err and "w0rd" not in err and "Traceback" not in err
    if "user" in url:
        assert "user:***@127.0.0.1" in err
    assert not (tmp_path / "o").exists()


def test_out_tilde_is_the_home_folder_as_everywhere(tuned, client, fmu_path, tmp_path,
                                                    monkeypatch):
    """``out="~/<name>"``: the folder under the home folder (here the tuning
    already made, which the same spec continues), never a literal ``./~``."""
    monkeypatch.setenv("HOME", str(tuned.path.parent))
    monkeypatch.chdir(tmp_path)
    again = tune(SHORT, client, out=f"~/{tuned.path.name}", fmu_path=fmu_path, figures=False)
    assert again.path == tuned.path and (tuned.path / "best.toml").is_file()
    assert list(tmp_path.iterdir()) == []


def test_the_spec_s_structures_and_the_bad_storage_are_checked_before_any_trial(tmp_path,
                                                                               client, fmu_path):
    with pytest.raises(ConfigError, match="'--storage'"):
        tune(SHORT, client, out=tmp_path / "o", storage="nosuchdb://x", fmu_path=fmu_path)
    assert tune_spec_from_dict(SHORT).budget == 3
