"""Hostile input for ensembles (issue 24): every resume checks what it
resumes, one command per ensemble folder, and an FMU that crashes mid-run.

The resume cases damage a copy of one interrupted ensemble (made once, on
threads: no cluster) and run the real command line on it: exit 2, one line
naming the file, nothing changed; each is refused before any chunk runs, so
no cluster is started either.
"""
import hashlib
import json
import os
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from cosim.commands import cli
from cosim.ensemble import store as store_module
from cosim.ensemble.runner import run_ensemble
from cosim.ensemble.spec import spec_from_dict
from tests.commands.test_hostile import SHORT, refused, refusing_dask_setting
from tests.crashing_fmu import crashing_fmu

SPEC = {"ensemble": {"runs": 3, "presets": ["pd"], "scenarios": ["ideal"], "chunk_size": 1,
                     "vary": {"plant.m": {"uniform": [1.4, 1.6]}}},
        "simulation": {"stop_time": 0.2}}
RESUME = ["ensemble", "--resume", "e", "--no-plots"]


class Stop(Exception):
    pass


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory) -> Path:
    """``e.partial``: an ensemble of 3 chunks stopped after its first two."""
    from fmu import build_fmu
    root = tmp_path_factory.mktemp("interrupted")

    def stop(done, total, elapsed):
        if done >= 2:
            raise Stop
    with pytest.raises(Stop):
        run_ensemble(spec_from_dict(SPEC), out=root / "e", fmu_path=build_fmu(), threads=True,
                     workers=1, figures=False, progress=stop)
    work = root / "e.partial"
    assert sorted(p.name for p in (work / "runs").iterdir()) == [
        "chunk-00000.parquet", "chunk-00001.parquet"]
    return work


@pytest.fixture
def here(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "c.toml").write_text(SHORT)
    return tmp_path


@pytest.fixture
def work(interrupted, here) -> Path:
    shutil.copytree(interrupted, here / "e.partial")
    return here / "e.partial"


def _edit_state(work: Path, **changes) -> None:
    state = json.loads((work / "ensemble.json").read_text())
    state.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del state[key]
    (work / "ensemble.json").write_text(json.dumps(state))


def _swap_fmu(work: Path) -> str:
    shutil.copy(crashing_fmu(150, "segfault"), work / "Quadcopter.fmu")
    return hashlib.sha256((work / "Quadcopter.fmu").read_bytes()).hexdigest()


def _damage(work: Path, case: str) -> None:
    runs = work / "runs"
    chunk = runs / "chunk-00000.parquet"
    if case == "another FMU":
        _swap_fmu(work)
    elif case == "no FMU":
        (work / "Quadcopter.fmu").unlink()
    elif case == "another format":
        _edit_state(work, format=2)
    elif case == "fmu_sha256 edited to it":
        _edit_state(work, fmu_sha256=_swap_fmu(work))
    elif case == "spec edited":
        state = json.loads((work / "ensemble.json").read_text())
        state["spec_data"]["simulation"]["stop_time"] = 0.3
        (work / "ensemble.json").write_text(json.dumps(state))
    elif case == "chunk of another schema":
        pq.write_table(pa.table({"a": [1]}), chunk)
    elif case == "chunk a folder":
        chunk.unlink()
        chunk.mkdir()
    elif case == "chunk a copy of another":
        shutil.copy(chunk, runs / "chunk-00001.parquet")
    elif case == "chunk not Parquet":
        chunk.write_bytes(b"PAR1 damaged")
    elif case == "chunk without metadata":  # this ensemble's columns, no owner recorded
        pq.write_table(pq.read_table(chunk).replace_schema_metadata(None), chunk)
    elif case == "runs missing":
        shutil.rmtree(runs)
    elif case == "runs a file":
        shutil.rmtree(runs)
        runs.write_text("x")
    elif case == "not JSON":
        (work / "ensemble.json").write_text("{not json")
    elif case == "a JSON list":
        (work / "ensemble.json").write_text("[1, 2]")
    elif case == "no fingerprint":
        _edit_state(work, fingerprint=None)
    elif case == "oversized":
        with open(work / "ensemble.json", "r+b") as fh:
            fh.truncate(store_module.MAX_STATE_BYTES + 1)  # sparse: no disk used
    elif case == "no marker":
        (work / ".quadcosim-output").unlink()


@pytest.mark.parametrize("case,needles", [
    ("another FMU", ["e.partial/Quadcopter.fmu is not the FMU the ensemble started with"]),
    ("no FMU", ["e.partial/Quadcopter.fmu is not the FMU", "(its SHA-256 is missing"]),
    ("another format", ["e.partial/ensemble.json is of format 2, not 1"]),
    ("fmu_sha256 edited to it", ["chunk-00000.parquet was not written by this ensemble"]),
    ("spec edited", ["e.partial/ensemble.json does not give the fingerprint recorded there"]),
    ("chunk of another schema", ["chunk-00000.parquet has other columns"]),
    ("chunk a folder", ["chunk-00000.parquet is a folder, not a file"]),
    ("chunk a copy of another", ["chunk-00001.parquet does not hold the runs of chunk 1",
                                 "a copy of another chunk?"]),
    ("chunk not Parquet", ["chunk-00000.parquet is not a Parquet chunk file"]),
    ("chunk without metadata", ["chunk-00000.parquet was not written by this ensemble"]),
    ("runs missing", ["e.partial/runs is missing"]),
    ("runs a file", ["e.partial/runs is not a folder"]),
    ("not JSON", ["e.partial/ensemble.json cannot be read as JSON"]),
    ("a JSON list", ["e.partial/ensemble.json is not a JSON object (a list)"]),
    ("no fingerprint", ["e.partial/ensemble.json has no 'fingerprint'"]),
    ("oversized", ["e.partial/ensemble.json larger than 16 MiB"]),
    ("no marker", ["e.partial is not a quadcosim ensemble folder (no .quadcosim-output"]),
])
def test_a_resume_checks_what_it_resumes(work, here, capsys, case, needles):
    _damage(work, case)
    refused(here, capsys, RESUME, "'--resume'", *needles)
    assert not (here / "e.lock").exists()


def test_a_read_only_ensemble_folder_is_refused_before_any_chunk_runs(work, here, capsys,
                                                                      monkeypatch):
    """(As root every folder can be written: the file system's refusal is simulated.)"""
    mkdtemp = store_module.tempfile.mkdtemp

    def read_only(prefix, dir):
        if Path(dir).resolve().is_relative_to(here):
            raise OSError(30, "Read-only file system")
        return mkdtemp(prefix=prefix, dir=dir)
    monkeypatch.setattr(store_module.tempfile, "mkdtemp", read_only)
    refused(here, capsys, RESUME, "e.partial cannot be written (Read-only file system)")


def test_a_folder_whose_lock_cannot_be_made_is_one_line(work, here, capsys, monkeypatch):
    def no_lock(path):
        raise OSError(30, "Read-only file system")
    monkeypatch.setattr(store_module, "lock_folder", no_lock)
    refused(here, capsys, RESUME, "e.lock cannot be made (Read-only file system)")


def test_resume_force_never_replaces_a_users_folder(work, here, capsys):
    (here / "e").mkdir()
    (here / "e" / "mine.txt").write_text("mine")
    refused(here, capsys, RESUME + ["--force"], "output folder e is not empty and is not a "
                                                "quadcosim output")
    refused(here, capsys, RESUME, "that folder exists and is not empty: pass --force")


@pytest.mark.parametrize("argv", [RESUME, ["ensemble", "--config", "e.toml", "--out", "e",
                                           "--force"],
                                  ["run", "--preset", "pd", "--scenario", "ideal", "--out", "e",
                                   "--force"]])
def test_one_command_at_a_time_on_an_ensemble_folder(work, here, capsys, argv):
    """A live other process holds ``e.lock`` (as a running ensemble does): a
    resume, a new ensemble and a run into the folder are refused at once."""
    (here / "e.toml").write_text("[ensemble]\nruns = 2\n")
    (here / "e.lock").write_text(f"{os.getppid()}\n")
    refused(here, capsys, argv, "output folder e is being written by another quadcosim command",
            f"process {os.getppid()}")


# ------------------------------------------------------- a crash mid-run

def test_a_run_that_crashes_its_fmu_mid_run_is_a_failed_row_the_others_kept(here, capsys):
    """On the command's Dask workers each run is isolated: the runs past 0.15 s
    crash (SIGSEGV), the shorter ones are the good plant's rows; exit 1, one line."""
    from cosim.simulation import simulate_many
    from fmu import build_fmu
    (here / "crash.toml").write_text(
        "[ensemble]\nruns = 3\nsampling = 'grid'\npresets = ['pd']\nscenarios = ['ideal']\n"
        "chunk_size = 3\n[ensemble.vary]\n'simulation.stop_time' = {choice = [0.1, 0.3, 0.12]}\n")
    fmu = crashing_fmu(-1, "segfault", 0.15)
    status = cli.main(["ensemble", "--config", "crash.toml", "--out", "o", "--workers", "1",
                       "--no-plots", "--fmu", str(fmu)])
    out, err = capsys.readouterr()
    assert status == 1, err
    assert err.splitlines() == [
        f"quadcosim ensemble: 1 of 3 runs crashed or hung (first: sample 1, pd in ideal: "
        f"{err.split('ideal: ')[1].split(')')[0]}); their rows are failed in o/runs.parquet"]
    rows = pq.read_table(here / "o" / "runs.parquet").to_pylist()
    assert rows[1]["status"] == "failed"
    assert rows[1]["message"].startswith("isolated run crashed with SIGSEGV after ")
    alone = simulate_many(base={"simulation": {"stop_time": 0.1}},
                          changes=[{"simulation.stop_time": 0.1}, {"simulation.stop_time": 0.12}],
                          preset="pd", scenario="ideal", fmu_path=build_fmu())
    for row, ref in zip([rows[0], rows[2]], alone):
        assert row["status"] == "complete" and row["rmse_x"] == ref["rmse_x"]
        assert row["max_err_z"] == ref["max_err_z"]


@pytest.mark.parametrize("how,words", [
    ("exit", "isolated run ended its process (exit status 3) after"),
    ("hang", "isolated run did not finish within 2 s (its process was stopped)"),
])
def test_an_isolated_chunk_names_an_exit_or_a_hang_and_runs_on(how, words):
    from cosim.ensemble.chunk import run_chunk
    blob = crashing_fmu(150, how).read_bytes()
    rows = run_chunk(blob, hashlib.sha256(blob).hexdigest(), {"simulation": {"stop_time": 0.2}},
                     "pd", "ideal", [(0, {}), (1, {"simulation.stop_time": 0.1})],
                     engine="python", isolate=2.0)
    assert rows[0]["status"] == "failed" and rows[0]["message"].startswith(words), rows[0]
    assert rows[1]["status"] == "complete"  # a new child: 100 steps, short of the 150th


def test_a_run_timeout_that_is_no_duration_is_refused(here, capsys, monkeypatch):
    monkeypatch.setenv("QUADCOSIM_RUN_TIMEOUT", "-1")
    (here / "e.toml").write_text("[ensemble]\nruns = 2\n")
    refused(here, capsys, ["ensemble", "--config", "e.toml"],
            "environment variable 'QUADCOSIM_RUN_TIMEOUT'", "a number of seconds > 0")


@pytest.mark.parametrize("how,words", [("segfault", "crashed with SIGSEGV after"),
                                       ("hang", "did not finish within 3 s")])
def test_run_isolate_keeps_the_rows_up_to_a_crash_as_a_partial_run(here, capsys, monkeypatch,
                                                                   how, words):
    """``run --isolate`` with an FMU that segfaults (or hangs) from t = 1.5 s
    on: exit 1, one line naming the signal (or the limit), the rows up to the
    last progress point (t = 1 s) kept, equal to the good plant's run bit for
    bit."""
    import numpy as np

    from cosim.results import read_run
    from cosim.simulation import simulate
    from fmu import build_fmu
    (here / "long.toml").write_text("[simulation]\nstop_time = 2.5\n")
    fmu = crashing_fmu(-1, how, 1.5)
    monkeypatch.setenv("QUADCOSIM_RUN_TIMEOUT", "3")
    status = cli.main(["run", "--preset", "pd", "--scenario", "ideal", "--config", "long.toml",
                       "--out", "o", "--no-plots", "--isolate", "--fmu", str(fmu)])
    out, err = capsys.readouterr()
    assert status == 1, err
    assert len(err.splitlines()) == 1, err
    rows = read_run(here / "o" / "pd-ideal.partial.parquet")
    t = rows["time"][-1]
    assert 0.99 < t <= 1.0  # the last progress point, a thousand steps in
    assert f"pd/ideal stopped at t = {t:g} s: isolated run {words}" in err
    assert f"its rows are kept up to t = {t:g} s" in err
    summary = json.loads((here / "o" / "summary.json").read_text())
    assert summary["status"] == "partial" and summary["error"]["time"] == t
    good = simulate({"simulation": {"stop_time": 2.5}}, "pd", "ideal", fmu_path=build_fmu())
    n = len(rows["time"])
    assert n > 900 and set(rows) > {"time", "x", "z"}
    for name in rows:  # the last row of a run that ends there has no applied inputs yet
        assert np.array_equal(rows[name][:-1], good[name][:n - 1]), name
        assert rows[name][-1] == good[name][n - 1] or np.isnan(rows[name][-1]), name
    assert rows["x"][-1] == good["x"][n - 1]


@pytest.mark.parametrize("at,at_time,period,kept", [(-1, 1.2, 1, 1.0), (5, -1.0, 10, 0.01)])
def test_run_isolate_keeps_the_rows_of_a_crash_that_does_not_come_again(here, capsys,
                                                                      monkeypatch, at, at_time,
                                                                      period, kept):
    """An FMU that segfaults the first time only (at 1.2 s, or at its 5th step
    in a run of controller period 10, the shortest run that configuration
    takes): the rows are made again up to the last progress point (or the
    first controller period) and kept, exit 1, one line."""
    from cosim.results import read_run
    (here / "c.toml").write_text(f"[simulation]\nstop_time = 1.3\ncontroller_period = {period}\n")
    monkeypatch.setenv("CRASHING_FMU_MARK", str(here / "crashed"))
    status = cli.main(["run", "--preset", "pd", "--scenario", "ideal", "--config", "c.toml",
                       "--out", "o", "--no-plots", "--isolate",
                       "--fmu", str(crashing_fmu(at, "once", at_time))])
    err = capsys.readouterr().err
    assert status == 1 and len(err.splitlines()) == 1, err
    assert "isolated run crashed with SIGSEGV after" in err and (here / "crashed").exists()
    rows = read_run(here / "o" / "pd-ideal.partial.parquet")
    assert abs(rows["time"][-1] - kept) < 1.5e-3 and len(rows["time"]) > kept * 900


def test_run_isolate_whose_rows_crash_again_when_made_again_is_one_line(here, capsys,
                                                                       monkeypatch):
    """The first run segfaults at 1.2 s, the run that makes its rows again at
    its 2nd step: exit 1, one line naming both crashes, no folder left."""
    (here / "c.toml").write_text("[simulation]\nstop_time = 1.3\n")
    monkeypatch.setenv("CRASHING_FMU_MARK", str(here / "crashed"))
    status = cli.main(["run", "--preset", "pd", "--scenario", "ideal", "--config", "c.toml",
                       "--out", "o", "--no-plots", "--isolate",
                       "--fmu", str(crashing_fmu(-1, "again", 1.2))])
    err = capsys.readouterr().err
    assert status == 1, err
    assert err.splitlines() == [err.strip()] and err.startswith(
        "quadcosim run: error: isolated run crashed with SIGSEGV after "), err
    assert ", and crashed with SIGSEGV after " in err and "when its rows up to t = 0.999 s were " \
        "made again in a new process: no rows are kept" in err
    left = sorted(p.name for p in here.iterdir() if not p.name.startswith(".coverage"))
    assert left == ["c.toml", "crashed"]  # (a measured run's children leave coverage data)


@pytest.mark.parametrize("value", ["abc", "-1"])
def test_ensemble_refuses_a_worker_timeout_that_is_not_a_duration(here, capsys, monkeypatch,
                                                                   value):
    """Without --scheduler too, as tune does: found before any folder exists."""
    monkeypatch.setenv("QUADCOSIM_WORKER_TIMEOUT", value)
    (here / "e.toml").write_text("[ensemble]\nruns = 2\npresets = [\"pd\"]\n")
    refused(here, capsys, ["ensemble", "--config", "e.toml", "--out", "E"],
            "environment variable 'QUADCOSIM_WORKER_TIMEOUT'", f"(got '{value}')")


def test_an_ensemble_whose_local_cluster_cannot_start_leaves_no_folder(here, capsys,
                                                                       monkeypatch):
    """A Dask setting the local cluster refuses: one line naming it, and no
    ``E.partial`` left to block the same --out."""
    refusing_dask_setting(monkeypatch)
    (here / "e.toml").write_text("[ensemble]\nruns = 2\npresets = [\"pd\"]\n")
    refused(here, capsys, ["ensemble", "--config", "e.toml", "--out", "E", "--workers", "1"],
            "environment variable 'DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT'", "(got 'notatime')")
