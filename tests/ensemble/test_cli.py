"""``quadcosim ensemble`` as a user runs it: interrupted by SIGINT or SIGTERM and
resumed to the same table; on a real ``dask scheduler`` with two ``dask worker``
processes, one killed mid-chunk; bad arguments refused before any work."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pyarrow.parquet as pq
import pytest

from cosim.commands import cli
from cosim.ensemble import runner as runner_module
from cosim.ensemble.runner import columns_of, run_ensemble
from cosim.ensemble.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
# 8 sample points of about half a second each (500 RK4 substeps a step), one per chunk
SLOW = """[ensemble]
runs = 8
presets = ["fuzzy"]
scenarios = ["disturbed"]
chunk_size = 1
[ensemble.vary]
"simulation.seed" = "per_run"
"plant.m" = {uniform = [1.4, 1.6]}
[simulation]
stop_time = 4.0
[plant]
h_internal = 2e-6
"""


@pytest.fixture(scope="module")
def slow_spec(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "slow.toml"
    path.write_text(SLOW)
    return path


@pytest.fixture(scope="module")
def reference(slow_spec, fmu_path):
    """The slow spec run uninterrupted, on an in-process cluster."""
    from distributed import Client
    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=":0") as c:
        return columns_of(run_ensemble(load_spec(slow_spec), c, fmu_path=fmu_path).table)


def same_as(table, reference):
    t = columns_of(table)
    for name, ref in reference.items():
        if name == "wall_s":
            continue
        if ref.dtype == object:
            assert list(t[name]) == list(ref), name
        else:
            assert np.array_equal(t[name], ref, equal_nan=True), name


def _start(argv, cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "cosim.commands.cli", *argv], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for(condition, proc=None, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not condition():
        assert proc is None or proc.poll() is None, "exited before it got mid-way"
        assert time.monotonic() - t0 < timeout, "never got mid-way"
        time.sleep(0.02)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_ensemble_keeps_its_chunks_and_resumes_to_the_same_table(
        sig, slow_spec, reference, fmu_path, tmp_path):
    proc = _start(["ensemble", "--config", str(slow_spec), "--out", "e", "--workers", "2",
                   "--fmu", str(fmu_path), "--no-plots"], tmp_path)
    runs = tmp_path / "e.partial" / "runs"
    _wait_for(lambda: runs.is_dir() and any(runs.glob("*.parquet")), proc)
    children = psutil.Process(proc.pid).children(recursive=True)
    if sig == signal.SIGINT:  # as a terminal's Ctrl-C: to the command and its workers
        os.killpg(proc.pid, sig)
    else:  # as `kill PID`: to the command only, which ends its workers
        proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err
    lines = err.strip().splitlines()
    assert lines[-1].startswith(f"quadcosim ensemble: interrupted by {signal.Signals(sig).name}")
    assert "continue with quadcosim ensemble --resume e" in lines[-1]
    assert "Traceback" not in err
    _, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, "worker processes left behind"
    kept = sorted(runs.glob("*.parquet"))
    assert 1 <= len(kept) < 8 and not (tmp_path / "e").exists()
    assert not list(runs.glob("*.tmp"))
    if sig == signal.SIGINT:  # resumed from the command line
        proc = _start(["ensemble", "--resume", "e", "--workers", "2"], tmp_path)
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert "8 runs in" in out and "results in e" in out
    else:  # resumed from Python, on another cluster
        from distributed import Client
        with Client(processes=False, n_workers=1, threads_per_worker=1,
                    dashboard_address=":0") as c:
            run_ensemble(None, c, out=tmp_path / "e", resume=True, figures=False)
    same_as(pq.read_table(tmp_path / "e" / "runs.parquet"), reference)
    assert json.loads((tmp_path / "e" / "summary.json").read_text())["status"] == "complete"


def _dask(*args) -> list[str]:
    return [str(Path(sys.executable).parent / "dask"), *args]


def test_a_worker_killed_mid_chunk_has_its_chunk_run_again_every_run_once(
        slow_spec, reference, fmu_path, tmp_path):
    from distributed import Client
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = [subprocess.Popen(_dask("scheduler", "--host", "127.0.0.1", "--port", "0",
                                    "--no-dashboard", "--scheduler-file", str(sched_file)),
                              cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        def written():  # the scheduler writes the file in more than one step
            try:
                return json.loads(sched_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                return None

        _wait_for(written)
        address = written()
        # a scheduler without workers: refused after the wait, naming it
        from cosim.checks import ConfigError
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(runner_module, "WORKER_TIMEOUT", 0.5)
            with pytest.raises(ConfigError, match="no worker joined the scheduler within 0.5 s"):
                run_ensemble(load_spec(slow_spec), scheduler=address, fmu_path=fmu_path)
        for _ in range(2):
            procs.append(subprocess.Popen(
                _dask("worker", address, "--nthreads", "1", "--nworkers", "1",
                      "--no-dashboard"), cwd=tmp_path, env=env,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(address) as watcher:
            watcher.wait_for_workers(2, timeout=120)
            killed = []
            stop = threading.Event()

            def kill_a_worker_mid_chunk():
                """Kill -9 the first worker seen running the same chunk 0.3 s apart."""
                while not stop.is_set() and not killed:
                    before = watcher.processing()
                    time.sleep(0.3)
                    after = watcher.processing()
                    for w, keys in after.items():
                        same = [k for k in keys if "chunk" in str(k) and k in before.get(w, ())]
                        if same:
                            pid = watcher.run(os.getpid, workers=[w])[w]
                            os.kill(pid, signal.SIGKILL)
                            killed.append((pid, same))
                            return

            killer = threading.Thread(target=kill_a_worker_mid_chunk)
            killer.start()
            try:
                result = run_ensemble(load_spec(slow_spec), scheduler=address,
                                      fmu_path=fmu_path)
            finally:
                stop.set()
                killer.join()
        assert killed, "no worker was busy with a chunk"
        t = columns_of(result.table)
        assert sorted(t["sample"].tolist()) == list(range(8))
        assert set(t["status"]) == {"complete"}
        same_as(result.table, reference)
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            p.wait(timeout=60)


def test_an_unreachable_scheduler_is_refused_naming_it(slow_spec, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(runner_module, "WORKER_TIMEOUT", 1.0)
    status = cli.main(["ensemble", "--config", str(slow_spec), "--out", str(tmp_path / "e"),
                       "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert status == 2 and "'--scheduler': cannot reach the Dask scheduler" in err
    assert not (tmp_path / "e").exists()


@pytest.mark.parametrize("argv, words", [
    (["--workers", "2", "--scheduler", "tcp://h:1"], "'--workers': sets the size"),
    (["--out", "x", "--resume", "y"], "'--out': has no effect with --resume"),
    (["--runs", "3", "--resume", "y"], "'--runs': cannot change with --resume"),
    (["--force"], "'--force': has no effect without --out"),
    (["--runs", "0"], "'--runs': must be >= 1"),
    (["--workers", "0"], "'--workers': must be >= 1"),
])
def test_bad_arguments_are_refused_before_any_work(argv, words, slow_spec, tmp_path, capsys,
                                                    monkeypatch):
    monkeypatch.chdir(tmp_path)
    status = cli.main(["ensemble", "--config", str(slow_spec), *argv])
    err = capsys.readouterr().err
    assert status == 2 and words in err and err.count("\n") == 1
    assert not any(tmp_path.iterdir())


def test_no_spec_and_a_missing_spec_are_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["ensemble"]) == 2
    assert "'--config': an ensemble needs its spec" in capsys.readouterr().err
    assert cli.main(["ensemble", "--config", "none.toml"]) == 2
    assert "'--config': file not found (got 'none.toml')" in capsys.readouterr().err
    assert cli.main(["ensemble", "--resume", "none"]) == 2
    assert "no unfinished ensemble there" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_force_refuses_to_replace_the_folder_of_its_own_spec(slow_spec, tmp_path, capsys):
    out = tmp_path / "e"
    out.mkdir()
    (out / ".quadcosim-output").write_text("{}")  # a quadcosim output: --force may replace it
    spec = out / "spec.toml"
    spec.write_text(slow_spec.read_text())
    assert cli.main(["ensemble", "--config", str(spec), "--out", str(out), "--force"]) == 2
    assert "--force would replace this folder and delete --config" in capsys.readouterr().err
    assert spec.is_file()


def test_a_short_ensemble_from_the_command_line_with_runs_and_progress(tmp_path, capsys,
                                                                       fmu_path):
    spec = tmp_path / "s.toml"
    spec.write_text('[ensemble]\nruns = 50\n[ensemble.vary]\n"simulation.seed" = "per_run"\n'
                    "[simulation]\nstop_time = 0.5\n")
    out = tmp_path / "e"  # --force on a folder that does not exist yet: nothing to replace
    assert cli.main(["ensemble", "--config", str(spec), "--runs", "3", "--out", str(out),
                     "--force", "--workers", "1", "--fmu", str(fmu_path), "--no-plots"]) == 0
    printed = capsys.readouterr().out
    assert "6 runs in" in printed and f"results in {out}" in printed
    t = pq.read_table(out / "runs.parquet").to_pydict()
    assert sorted(set(t["sample"])) == [0, 1, 2] and set(t["preset"]) == {"fuzzy", "pd"}
    assert not (out / "report.html").exists()  # --no-plots: no figures, no page
    # resuming the complete ensemble reads it, runs nothing, and writes its page
    assert cli.main(["ensemble", "--resume", str(out)]) == 0
    assert "6 runs in" in capsys.readouterr().out
    assert "plotly" in (out / "report.html").read_text(encoding="utf-8")[:20000].lower()


def test_the_progress_line_says_runs_rate_and_time_left():
    import io
    from cosim.commands.ensemble import tty_progress
    stream = io.StringIO()
    show = tty_progress(stream)
    show(0, 10, 0.5)
    show(4, 10, 2.5)
    show(10, 10, 5.5)
    text = stream.getvalue()
    assert "\rensemble: 0/10 runs, 0.0 runs/s, starting" in text
    assert "\rensemble: 4/10 runs, 2.0 runs/s, 3 s left" in text
    assert text.endswith("\rensemble: 10/10 runs, 2.0 runs/s, 0 s left   \n")
