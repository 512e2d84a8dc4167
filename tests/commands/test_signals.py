"""SIGINT and SIGTERM sent to ``quadcosim run`` and ``quadcosim compare`` mid-way.

Real processes: exit status 130 (SIGINT) or 143 (SIGTERM), one line on
stderr saying what was interrupted and where the output is, no traceback,
no worker process left, the final folder absent (or, with ``--force``, the
previous output untouched), and in the marked temporary folder only
complete files, each listed in its ``incomplete.json``.

"Mid-way" is observed, not guessed: ``run`` is started on a pseudo-terminal
and signalled once its progress line shows; ``compare`` once its first run's
signals file is in the temporary folder.
"""
import json
import os
import pty
import select
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from types import SimpleNamespace

import pytest

from cosim.config import config_from_dict
from cosim.results import read_run

ROOT = Path(__file__).resolve().parents[2]
# 10 s at 1 ms with 500 RK4 substeps a step: about a second a run (compare's ten
# take five times the first one's time on two threads), 10001 steps of which
# compare's files keep every 10th ([compare] record_every): 1001 rows.
SLOW = ("[simulation]\nstop_time = 10.0\n[plant]\nh_internal = 2e-6\n"
        "[compare]\npresets = [\"fuzzy\", \"pd\", \"pd_error_rate\", \"fixed_mid\", \"fuzzy_velocity\"]\n"
        "robustness = []\n")
ROWS = 1001


def _start(argv, cwd: Path, stderr=subprocess.PIPE) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "cosim.commands.cli", *argv], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=stderr,
                            start_new_session=True)


def _wait_for(condition, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not condition():
        assert proc.poll() is None, f"exited with {proc.returncode} before the signal"
        assert time.monotonic() - t0 < timeout, "never got mid-way"
        time.sleep(0.02)


def _read_pty(fd: int, until=None, timeout: float = 120.0) -> str:
    """What the child wrote to the terminal: until ``until`` appears, or its end."""
    out, t0 = b"", time.monotonic()
    while time.monotonic() - t0 < timeout:
        ready, _, _ = select.select([fd], [], [], 0.1)
        if ready:
            try:
                chunk = os.read(fd, 4096)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            out += chunk
            if until is not None and until in out.decode(errors="replace"):
                break
    return out.decode(errors="replace")


def _alive_with(marker: str) -> list[int]:
    """Processes whose command line contains ``marker`` (a worker is a fork of
    the parent and has its command line)."""
    pids = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if marker in (p / "cmdline").read_bytes().decode(errors="replace"):
                    pids.append(int(p.name))
            except OSError:
                pass
    return pids


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_run_interrupted_mid_simulation(tmp_path, sig):
    (tmp_path / "slow.toml").write_text(SLOW)
    master, slave = pty.openpty()
    try:
        proc = _start(["run", "--preset", "fuzzy", "--scenario", "ideal", "--config",
                       "slow.toml", "--out", "out", "--no-plots"], tmp_path, stderr=slave)
        os.close(slave)
        seen = _read_pty(master, until="%")
        assert "fuzzy/ideal" in seen and "%" in seen, seen  # the progress line: simulating
        os.kill(proc.pid, sig)
        rest = _read_pty(master)
        assert proc.wait(timeout=60) == 128 + sig
    finally:
        os.close(master)
    name = signal.Signals(sig).name
    lines = [ln for ln in (seen + rest).replace("\r", "\n").splitlines() if ln.strip()]
    assert lines[-1] == (f"quadcosim run: interrupted by {name} while simulating fuzzy/ideal; "
                         "nothing was written")
    assert not any(ln.startswith("quadcosim") for ln in lines[:-1])
    assert "Traceback" not in rest
    assert sorted(p.name for p in tmp_path.iterdir()) == ["slow.toml"]


def _compare(tmp_path, sig, *, group: bool, force: bool):
    (tmp_path / "slow.toml").write_text(SLOW)
    out = tmp_path / "out"
    # the absolute --config marks the command line of the parent (and of any worker)
    argv = ["compare", "--config", str(tmp_path / "slow.toml"), "--out", "out", "--jobs", "2",
            "--no-plots", "--no-linearize", "--seeds", "0"] + (["--force"] if force else [])
    proc = _start(argv, tmp_path)
    tmp = out.with_name(f"out.tmp-{proc.pid}")
    _wait_for(lambda: tmp.is_dir() and any(p.suffix == ".parquet" for p in tmp.iterdir()), proc)
    assert len(_alive_with(str(tmp_path))) == 1  # the runs are threads of the one process
    if group:  # as a terminal sends Ctrl-C: to the whole process group
        os.killpg(proc.pid, sig)
    else:      # as `kill PID` does: to the process only
        os.kill(proc.pid, sig)
    stdout, stderr = proc.communicate(timeout=60)
    return proc, tmp, stdout.decode(), stderr.decode()


def _check_marked(tmp: Path) -> list[str]:
    """The temporary folder holds only complete files, and incomplete.json lists them."""
    marker = json.loads((tmp / "incomplete.json").read_text())
    files = sorted(str(p.relative_to(tmp)) for p in tmp.rglob("*")
                   if p.is_file() and p.name not in ("incomplete.json", ".quadcosim-output"))
    assert marker["status"] == "incomplete" and marker["complete_files"] == files
    assert files and not any(f.endswith(".tmp") for f in files)
    for f in files:
        data = read_run(tmp / f)  # complete: every kept row of the 10 s run
        assert len(data["time"]) == ROWS and data["time"][-1] == pytest.approx(10.0)
    return files


def test_compare_sigint_to_the_process_group(tmp_path):
    proc, tmp, stdout, stderr = _compare(tmp_path, signal.SIGINT, group=True, force=False)
    assert proc.returncode == 130, stderr
    compare = config_from_dict(tomllib.loads(SLOW))["compare"]  # the run's configuration
    runs = len(compare["presets"]) * len(compare["scenarios"] + compare["robustness"])
    assert stderr.splitlines() == [
        f"quadcosim compare: interrupted by SIGINT while running {runs} runs; the incomplete "
        f"output is in out.tmp-{proc.pid} (its incomplete.json lists the complete files)"]
    assert not (tmp_path / "out").exists()
    files = _check_marked(tmp)
    assert len(files) < runs
    assert _alive_with(str(tmp_path)) == []


def test_compare_sigterm_keeps_the_output_it_would_replace(tmp_path):
    """--force replaces the old output only when the new one is complete."""
    old = tmp_path / "out"
    old.mkdir()
    (old / "summary.json").write_text('{"old": true}\n')
    (old / ".quadcosim-output").write_text("{}")
    (old / "pd-ideal.csv").write_text("time [s]\n0\n")
    proc, tmp, stdout, stderr = _compare(tmp_path, signal.SIGTERM, group=False, force=True)
    assert proc.returncode == 143, stderr
    assert len(stderr.splitlines()) == 1 and "interrupted by SIGTERM" in stderr
    assert "Traceback" not in stderr
    assert sorted(p.name for p in old.iterdir()) == [".quadcosim-output", "pd-ideal.csv",
                                                     "summary.json"]
    assert (old / "summary.json").read_text() == '{"old": true}\n'
    _check_marked(tmp)
    time.sleep(0.5)  # the workers got SIGTERM from the parent before it exited
    assert _alive_with(str(tmp_path)) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_the_command_is_imported(tmp_path, sig):
    """Signalled once the interpreter reports (``-X importtime``) that the
    command's module is being imported: the one line, not a traceback."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONPROFILEIMPORTTIME="1")
    proc = subprocess.Popen([sys.executable, "-m", "cosim.commands.cli", "tune", "--out", "o"],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    for line in proc.stderr:
        if line.rstrip().endswith("cosim.checks"):  # imported by cosim.commands.tune
            break
    os.killpg(proc.pid, sig)
    rest = [ln for ln in proc.stderr.read().splitlines() if not ln.startswith("import time:")]
    assert proc.wait(timeout=60) == 128 + sig
    assert rest == [f"quadcosim tune: interrupted by {signal.Signals(sig).name} while starting; "
                    "nothing was written"]
    assert list(tmp_path.iterdir()) == []


def _signal_on_import(argv, cwd: Path, module: str, sig: int) -> tuple[int, list[str]]:
    """Start ``quadcosim`` (``-X importtime``), send ``sig`` as soon as the
    interpreter reports ``module`` imported (read as it comes: no read-ahead);
    its exit status and its lines but the import times."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONPROFILEIMPORTTIME="1")
    proc = subprocess.Popen([sys.executable, "-m", "cosim.commands.cli", *argv], cwd=cwd,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    seen = b""
    while not any(ln.rstrip().endswith(module.encode()) for ln in seen.splitlines()):
        chunk = os.read(proc.stderr.fileno(), 65536)
        assert chunk, f"never imported {module}"
        seen += chunk
    os.killpg(proc.pid, sig)
    seen += proc.stderr.read()
    lines = [ln for ln in seen.decode().splitlines() if not ln.startswith("import time:")]
    return proc.wait(timeout=60), lines


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_in_the_first_moments_of_the_program_is_the_one_line(tmp_path, sig):
    """Once the dispatcher's first import (argparse) is done, before main handles
    signals itself: the early handler keeps the signal for main (the window
    before it is the interpreter's own start and the two package __init__s)."""
    status, lines = _signal_on_import(["run", "--out", "o"], tmp_path, "argparse", sig)
    assert status == 128 + sig
    assert lines == [f"quadcosim run: interrupted by {signal.Signals(sig).name} while "
                     "starting; nothing was written"]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command,marker,sig", [
    ("ensemble", "o.partial/ensemble.json", signal.SIGINT),
    ("tune", "o/tune.json", signal.SIGTERM),
], ids=["ensemble-SIGINT", "tune-SIGTERM"])
def test_a_signal_while_the_local_cluster_starts(tmp_path, command, marker, sig):
    """Half a second after the last file written before the cluster starts: the
    command ends (it ran to its end before, or printed a Dask traceback), one line."""
    (tmp_path / "e.toml").write_text("[simulation]\nstop_time = 0.5\n[ensemble]\nruns = 4\n")
    config = ["--config", "e.toml"] if command == "ensemble" else []
    proc = _start([command, *config, "--out", "o", "--workers", "2", "--no-plots"], tmp_path)
    _wait_for((tmp_path / marker).is_file, proc)
    time.sleep(0.5)
    os.killpg(proc.pid, sig)
    _, stderr = proc.communicate(timeout=120)
    lines = stderr.decode().splitlines()
    assert proc.returncode == 128 + sig, stderr
    assert len(lines) == 1 and lines[0].startswith(
        f"quadcosim {command}: interrupted by {signal.Signals(sig).name}"), lines


def test_a_signal_before_main_is_raised_as_main_starts(capsys, monkeypatch):
    from cosim.commands import cli
    monkeypatch.setattr(cli._Early, "signum", None)
    cli._early(signal.SIGTERM, None)  # what the handler of the program's first moments does
    assert cli.main(["run", "--preset", "pd"]) == 143
    assert capsys.readouterr().err == ("quadcosim run: interrupted by SIGTERM while starting; "
                                       "nothing was written\n")
    monkeypatch.setattr(cli._Early, "signum", signal.SIGINT)
    assert cli.main(["--no-such-command"]) == 130  # before its name is known
    assert capsys.readouterr().err.startswith("quadcosim: interrupted by SIGINT while starting")


def test_a_signal_between_the_parsing_and_the_command_is_the_one_line(capsys, monkeypatch):
    """A signal in the few lines between main's parsing and the command's own
    handling (or after it, while the locks are released) is the one line too."""
    from cosim.commands import cli, interrupt

    def signalled(args):
        raise interrupt.Interrupted(signal.SIGTERM)
    monkeypatch.setattr(cli, "_run", signalled)
    assert cli.main(["run", "--preset", "pd", "--scenario", "ideal"]) == 143
    assert capsys.readouterr().err == ("quadcosim run: interrupted by SIGTERM while starting; "
                                       "nothing was written\n")


@pytest.mark.parametrize("where", ["_run", "_parse"])
def test_an_import_the_signal_cut_short_is_the_one_line(capsys, monkeypatch, where):
    """The handler raising inside an extension module's initialisation makes
    the import fail with an ImportError from the interruption (scipy's HiGHS
    did, as an ensemble imported it)."""
    from cosim.commands import cli, interrupt

    def cut_short(*args):
        try:
            raise interrupt.Interrupted(signal.SIGINT)
        except interrupt.Interrupted as exc:
            raise ImportError("initialization failed") from exc
    if where == "_run":
        import cosim.commands.run as run_command
        monkeypatch.setattr(run_command, "main", cut_short)
    else:
        monkeypatch.setattr(cli, "_parse", cut_short)
    assert cli.main(["run", "--preset", "pd", "--scenario", "ideal", "--out", "o"]) == 130
    err = capsys.readouterr().err
    assert err.startswith("quadcosim run: interrupted by SIGINT") and err.count("\n") == 1, err

    def broken(*args):
        raise ImportError("a module that is not there")
    monkeypatch.setattr(cli, "_parse", broken)
    with pytest.raises(ImportError, match="not there"):  # without a signal: not hidden
        cli.main(["run"])


def test_an_interruption_a_finalizer_swallowed_is_raised_again():
    """A handler that runs inside a finalizer raises there, and the interpreter only
    prints what a finalizer raises: the signal is handled once more."""
    import gc

    from cosim.commands import interrupt

    class Finalized:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the handler runs here

    with pytest.raises(interrupt.Interrupted, match="SIGINT"):
        with interrupt.handled():
            Finalized()
            gc.collect()
            for _ in range(200):
                time.sleep(0.01)
    seen = []  # what else a finalizer raises goes to the hook as before
    interrupt._unraisable(seen.append)(SimpleNamespace(exc_value=ValueError("not ours")))
    assert [str(s.exc_value) for s in seen] == ["not ours"]
