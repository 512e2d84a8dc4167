"""Hostile inputs (issue 24): each case a clear one-line error with exit status
2 (or the documented behaviour), nothing written, no input changed.

The cases run the real command line (``cosim.commands.cli.main``) in a
folder of their own, and a few in a real process (a traceback, a signal or a
hang would show there as it does to a user).
"""
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from cosim.commands import cli, inputs
from tests.commands.test_bad_input import refused as refused_in
from tests.crashing_fmu import crashing_fmu

ROOT = Path(__file__).resolve().parents[2]
SHORT = "[simulation]\nstop_time = 0.2\n"
RUN = ["run", "--preset", "pd", "--scenario", "ideal", "--no-plots"]


def _files(root: Path) -> dict[str, tuple | None]:
    """Each file's size, time stamp and (up to 1 MiB, the sparse giants are not read)
    content; None for a folder, a FIFO."""
    out = {}
    for p in sorted(root.rglob("*")):
        st = p.stat()
        small = p.is_file() and st.st_size <= 2**20
        out[str(p.relative_to(root))] = ((st.st_size, st.st_mtime_ns,
                                          p.read_bytes() if small else None)
                                         if p.is_file() else None)
    return out


@pytest.fixture
def here(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "c.toml").write_text(SHORT)
    return tmp_path


def refused(here: Path, capsys, argv: list[str], *needles: str) -> str:
    """Run the command; assert exit 2, one line naming every needle, no file
    under ``here`` changed (test_bad_input's check, on this folder)."""
    return refused_in(SimpleNamespace(snapshot=lambda: _files(here)), capsys, argv, *needles)


def refusing_dask_setting(monkeypatch) -> None:
    """A Dask setting the local cluster cannot start with. (Dask reads its
    environment once, at import: the cluster's failure is the one a real process
    gets, a KeyError from its time parser under a RuntimeError.)"""
    import distributed

    def fails(*args, **kwargs):
        try:
            raise KeyError("Invalid time unit: notatime")
        except KeyError as exc:
            raise RuntimeError("Nanny failed to start.") from exc

    monkeypatch.setattr(distributed, "LocalCluster", fails)
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "notatime")


def real(here: Path, argv: list[str], **kwargs) -> subprocess.CompletedProcess:
    """The command in a real process, in ``here``."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), **kwargs.pop("env", {}))
    kwargs = {"capture_output": True, **kwargs}
    return subprocess.run([sys.executable, "-m", "cosim.commands.cli", *argv], cwd=here,
                          env=env, text=True, **kwargs)


# ------------------------------------------------------------ crashing FMUs

@pytest.mark.parametrize("at,how,needles", [
    (0, "abort", ["crashed with SIGABRT in fmi2Instantiate"]),
    (1, "segfault", ["crashed with SIGSEGV in fmi2DoStep (the first step)"]),
    (1, "exit", ["ended the process (exit status 3) in fmi2DoStep"]),
])
def test_an_fmu_that_crashes_in_the_probe_is_bad_input(here, capsys, at, how, needles):
    fmu = crashing_fmu(at, how)
    refused(here, capsys, RUN + ["--config", "c.toml", "--fmu", str(fmu), "--out", "o"],
            "'--fmu'", "cannot be used", fmu.name, *needles)


def test_an_fmu_that_never_returns_is_stopped(here, capsys, monkeypatch):
    # long enough for a forked child on a busy machine to reach its first step
    monkeypatch.setattr(inputs, "PROBE_TIMEOUT", 4.0)
    fmu = crashing_fmu(1, "hang")
    refused(here, capsys, ["compare", "--no-plots", "--config", "c.toml", "--fmu", str(fmu),
                           "--out", "o"],
            "'--fmu'", fmu.name, "did not return from fmi2DoStep (the first step) within 4 s")


def test_a_crashing_fmu_in_a_real_process(here):
    """The command itself survives: exit 2, one line, no core, no folder."""
    proc = real(here, RUN + ["--config", "c.toml", "--fmu", str(crashing_fmu(1, "segfault"))])
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "SIGSEGV" in proc.stderr, proc.stderr
    assert sorted(p.name for p in here.iterdir()) == ["c.toml"]


# ------------------------------------------------- files: kind, size, depth

def _deep(kind: str) -> str:
    return {"arrays": "[simulation]\nstop_time = " + "[" * 5000 + "]" * 5000 + "\n",
            "inline": "x = " + "{a=" * 3000 + "1" + "}" * 3000 + "\n",
            "tables": "[" + ".".join(["a"] * 20000) + "]\n"}[kind]


@pytest.mark.parametrize("command", [RUN, ["ensemble"], ["tune"], ["compare"], ["linearize"]])
def test_a_fifo_or_a_device_as_the_config_is_refused_not_read(here, capsys, command):
    os.mkfifo(here / "fifo.toml")  # nobody writes it: opening it would wait forever
    refused(here, capsys, command + ["--config", "fifo.toml"], "'--config'", "fifo.toml",
            "is a FIFO (a named pipe), not a regular file")
    refused(here, capsys, command + ["--config", "/dev/zero"], "'/dev/zero'",
            "is a character device, not a regular file")


@pytest.mark.parametrize("argv,needles", [
    (["linearize", "--run", "/dev/zero"], ["'--run'", "character device"]),
    (["export", "/dev/zero"], ["'RUN_FILE'", "character device"]),
    (RUN + ["--fmu", "/dev/zero"], ["'--fmu'", "character device"]),
    (RUN + ["--fmu", "big.fmu"], ["'--fmu'", "larger than 1 GiB (1073741825 bytes): not an FMU"]),
    (["linearize", "--run", "big.csv"], ["'--run'", "big.csv",
                                          f"({inputs.MAX_RUN_BYTES + 1} bytes): not a run file"]),
    (RUN + ["--config", "big.toml"], ["'--config'", "larger than 16 MiB"]),
])
def test_every_file_read_is_a_regular_file_within_a_bound(here, capsys, argv, needles):
    for name, size in (("big.fmu", 2**30 + 1), ("big.csv", inputs.MAX_RUN_BYTES + 1),
                       ("big.toml", 16 * 2**20 + 1)):
        with open(here / name, "wb") as fh:
            fh.truncate(size)  # sparse: no disk used
    refused(here, capsys, argv, *needles)


@pytest.mark.parametrize("kind", ["arrays", "inline", "tables"])
@pytest.mark.parametrize("command", [RUN, ["ensemble"], ["tune"]])
def test_a_deeply_nested_toml_is_one_line(here, capsys, command, kind):
    (here / "deep.toml").write_text(_deep(kind))
    refused(here, capsys, command + ["--config", "deep.toml"], "'--config'", "deep.toml",
            "nested too deep to be read" if kind != "tables" else "nested more than 32 deep")


def test_a_fifo_config_in_a_real_process_does_not_hang(here):
    os.mkfifo(here / "fifo.toml")
    proc = real(here, RUN + ["--config", "fifo.toml"], timeout=120)
    assert proc.returncode == 2 and "FIFO" in proc.stderr and proc.stderr.count("\n") == 1


def test_a_huge_value_is_shown_cut_in_the_one_line(here, capsys):
    (here / "long.toml").write_text(f"[simulation]\nstop_time = '{'x' * 100000}'\n")
    line = refused(here, capsys, RUN + ["--config", "long.toml"], "simulation.stop_time",
                   "... (100002 characters)")
    assert len(line) < 400


# ------------------------------------------------------ values and arguments

def test_a_settle_time_past_the_runs_end_is_refused(here, capsys):
    """The robustness table would show NaN for the largest |e_z| after it."""
    (here / "s.toml").write_text(SHORT + "[compare]\nsettle_time = 0.2\n")
    refused(here, capsys, ["compare", "--config", "s.toml", "--out", "o"],
            "configuration key 'compare.settle_time'", "(got 0.2)",
            "at or past the end of the runs (simulation.stop_time = 0.2 s)")
    (here / "s.toml").write_text(SHORT)  # the default, 10 s, past a 0.2 s run
    refused(here, capsys, ["compare", "--config", "s.toml", "--out", "o"],
            "'compare.settle_time'", "(got 10.0)")


@pytest.mark.parametrize("value,key", [("m = 1e308", "plant.m"), ("Ix = 1e30", "plant.Ix"),
                                       ("Omega_max = 1e300", "plant.Omega_max")])
def test_a_physically_absurd_plant_value_is_refused(here, capsys, value, key):
    (here / "p.toml").write_text(SHORT + f"[plant]\n{value}\n")
    refused(here, capsys, RUN + ["--config", "p.toml", "--out", "o"], f"'{key}'",
            "must be at most", "PLANT_MAXIMA")


@pytest.mark.parametrize("address,needles", [
    ("not a scheduler", ["not a Dask scheduler address (host:port)"]),
    ("", ["not a Dask scheduler address"]),
    ("tcp://host", ["not a Dask scheduler address"]),
    ("tcp://host:99999", ["a port within 1 .. 65535"]),
    ("http://host:8786", ["unknown scheme 'http'"]),
])
@pytest.mark.parametrize("command", ["ensemble", "tune"])
def test_a_bad_scheduler_address_is_refused_before_any_folder(here, capsys, command, address,
                                                              needles):
    (here / "e.toml").write_text(SHORT + "[ensemble]\nruns = 2\n")
    config = ["--config", "e.toml"] if command == "ensemble" else []
    refused(here, capsys, [command, *config, "--scheduler", address, "--out", "o"],
            "'--scheduler'", repr(address), *needles)


def test_the_schemes_without_host_and_port_keep_their_own_form():
    from cosim.commands.common import check_scheduler
    assert check_scheduler("inproc://192.168.1.2/1/2") is None
    assert check_scheduler("ucx://host:13337") is None
    assert check_scheduler("tls://host:8786") is None


@pytest.mark.parametrize("command", [RUN, ["compare"], ["ensemble", "--config", "e.toml"],
                                     ["tune"], ["linearize"], ["fuzzy-surfaces"]])
@pytest.mark.parametrize("out,needles", [("", ["is empty"]), (" ", ["is empty"]),
                                         ("/", ["is a file system root"])])
def test_an_empty_or_root_out_is_refused(here, capsys, command, out, needles):
    (here / "e.toml").write_text(SHORT + "[ensemble]\nruns = 2\n")
    refused(here, capsys, command + ["--out", out], "'--out'", *needles)


def test_a_very_long_file_name_is_one_line(here, capsys):
    refused(here, capsys, RUN + ["--config", "y" * 300 + ".toml"], "'--config'",
            "File name too long", "(307 characters)")


@pytest.mark.parametrize("command", [RUN + ["--engine", "compiled"],
                                     ["ensemble", "--config", "e.toml"]])
@pytest.mark.parametrize("where", ["file", "under a file"])
def test_a_cache_dir_that_cannot_be_a_folder_is_refused_up_front(here, capsys, monkeypatch,
                                                                 command, where):
    """Else an ensemble's every run fails in its worker, and the command exits 0."""
    (here / "e.toml").write_text(SHORT + "[ensemble]\nruns = 2\n")
    (here / "cache").write_text("mine\n")
    given = str(here / "cache") + ("/sub" if where == "under a file" else "")
    monkeypatch.setenv("QUADCOSIM_CACHE_DIR", given)
    refused(here, capsys, command + ["--out", "o"],
            "environment variable 'QUADCOSIM_CACHE_DIR'", f"{here / 'cache'} is a file")


def test_standard_output_on_a_full_device_is_one_line(here):
    with open("/dev/full", "w") as full:
        proc = real(here, RUN + ["--config", "c.toml", "--out", "o"], stdout=full,
                    stderr=subprocess.PIPE, capture_output=False)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == ("quadcosim run: error: cannot write to standard output: "
                           "No space left on device\n")
    assert (here / "o" / "summary.json").is_file()  # the results themselves are complete


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"]])
def test_the_help_on_a_full_device_is_one_line_too(here, argv):
    with open("/dev/full", "w") as full:  # argparse itself would drop the failed write
        proc = real(here, argv, stdout=full, stderr=subprocess.PIPE, capture_output=False)
    command = "" if argv[0] == "--help" else f" {argv[0]}"
    assert (proc.returncode, proc.stderr) == (2, f"quadcosim{command}: error: cannot write to "
                                                 f"standard output: No space left on device\n")


def test_the_parsers_own_messages_keep_argparses_rules(capsys):
    """Only a failed write to standard output becomes the one line: nothing
    is written for an empty message, and a failed standard error is raised as
    it is (there is nowhere to say it)."""
    class Failing:
        def write(self, text):
            raise OSError(28, "No space left on device")

        def flush(self):
            pass
    parser = cli._Parser(prog="quadcosim")
    parser._print_message("", Failing())  # nothing to write: no write at all
    with pytest.raises(OSError, match="No space left"):
        parser._print_message("usage: ...\n", Failing())


def test_a_closed_pipe_is_one_line_too(here, capsys, monkeypatch):
    class Closed:
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            pass
    monkeypatch.setattr(sys, "stdout", Closed())
    assert cli.main(RUN + ["--config", "c.toml", "--out", "o"]) == 2
    assert capsys.readouterr().err == ("quadcosim run: error: cannot write to standard output: "
                                       "Broken pipe\n")


def test_a_flush_that_fails_is_one_line_too(here, capsys, monkeypatch):
    """The writes are buffered and accepted; the full disk shows when the
    buffer is flushed (an empty one, as at the FMU probe's fork, writes nothing)."""
    import errno
    import io

    class FullAtFlush(io.StringIO):
        def flush(self):
            if self.getvalue():
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(sys, "stdout", FullAtFlush())
    assert cli.main(RUN + ["--config", "c.toml", "--out", "o"]) == 2
    assert capsys.readouterr().err == ("quadcosim run: error: cannot write to standard output: "
                                       "No space left on device\n")
    assert (here / "o" / "summary.json").is_file()  # the results themselves are complete


def test_warnings_as_errors_do_not_break_a_run(here):
    proc = real(here, RUN + ["--config", "c.toml", "--out", "o"],
                env={"PYTHONWARNINGS": "error"})
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


# ------------------------------------------------------------ concurrent runs

def test_two_runs_into_the_same_new_out_one_is_refused(here):
    """Two real processes: the second is refused at once, the first's results are kept
    (the first's FMU waits from 0.5 s on until the second has been refused)."""
    import time

    from tests.crashing_fmu import crashing_fmu
    release = here.parent / f"{here.name}.release"
    env = dict(os.environ, PYTHONPATH=str(ROOT), CRASHING_FMU_RELEASE=str(release))
    (here / "long.toml").write_text("[simulation]\nstop_time = 1.0\n")
    first = subprocess.Popen([sys.executable, "-m", "cosim.commands.cli", *RUN, "--config",
                              "long.toml", "--out", "D", "--fmu", str(crashing_fmu(-1, "wait", 0.5))],
                             cwd=here, env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (here / "D.lock").exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    second = real(here, ["run", "--preset", "fuzzy", "--scenario", "ideal", "--no-plots",
                         "--config", "c.toml", "--out", "D"])
    release.touch()
    out, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert second.returncode == 2, second.stderr
    assert second.stderr.count("\n") == 1
    assert "output folder D is being written by another quadcosim command" in second.stderr
    assert f"process {first.pid}" in second.stderr
    assert sorted(p.name for p in (here / "D").iterdir()) == [
        ".quadcosim-output", "pd-ideal.parquet", "summary.json"]
    assert sorted(p.name for p in here.iterdir()) == ["D", "c.toml", "long.toml"]  # no lock left


def names(folder: Path) -> list[str]:
    """The files in ``folder`` but a measured run's coverage data."""
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith(".coverage"))


def test_the_lock_of_a_run_killed_by_sigkill_is_taken_over_without_a_word(here, capsys):
    """A real ``run`` killed (SIGKILL) while it holds ``D.lock`` leaves the lock
    and nothing else; the next command into ``D`` takes it over (its process
    is gone), exit 0, nothing on stderr: nothing of the killed run is there
    to tell (a live holder is refused: the test above)."""
    import signal
    import time
    env = dict(os.environ, PYTHONPATH=str(ROOT),
               CRASHING_FMU_RELEASE=str(here.parent / f"{here.name}.never"))
    first = subprocess.Popen([sys.executable, "-m", "cosim.commands.cli", *RUN, "--config",
                              "c.toml", "--out", "D", "--fmu", str(crashing_fmu(-1, "wait", 0.1))],
                             cwd=here, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not (here / "D.lock").exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(first.pid, signal.SIGKILL)
    assert first.wait(timeout=60) == -signal.SIGKILL
    assert names(here) == ["D.lock", "c.toml"]
    assert (here / "D.lock").read_text() == f"{first.pid}\n"
    assert cli.main([*RUN, "--config", "c.toml", "--out", "D"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and out.startswith("pd/ideal: RMSE x = ")
    assert names(here) == ["D", "c.toml"]
    assert sorted(p.name for p in (here / "D").iterdir()) == [
        ".quadcosim-output", "pd-ideal.parquet", "summary.json"]
