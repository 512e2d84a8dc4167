"""Hostile inputs to ``quadcosim tune`` (issue 24, second pass): storage URLs
whose password must never show, settings of the environment that do not
parse, a scheduler that cannot be reached or is not Dask, flags without
effect, a working folder that is gone. Each a clear one-line error with exit
status 2 and no folder left (the real command line, ``cli.main``, in a
folder of its own)."""
import os
import socket
import threading
import time
from pathlib import Path

import pytest

from cosim.checks import ConfigError
from cosim.commands import cli
from tests.commands.test_hostile import refused, refusing_dask_setting

TINY = ('[simulation]\nstop_time = 0.5\n[tune]\nstructures = ["pd"]\nbudget = 1\n'
        '[tune.train]\nruns = 1\n[tune.train.vary]\n"simulation.seed" = {integers = [0, 9]}\n'
        '[tune.test]\nruns = 1\n[tune.test.vary]\n"simulation.seed" = {integers = [10, 19]}\n')
TUNE = ["tune", "--config", "t.toml", "--out", "o", "--no-plots"]
SECRET = "PASS%2Fw0rd"  # the password "PASS/w0rd", URL-encoded


@pytest.fixture
def here(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.toml").write_text(TINY)
    return tmp_path


# ------------------------------------------------------------------ secrets

def _unreachable(*args, **kwargs):
    """What SQLAlchemy raises for a server that refuses the password: the URL's
    password in the driver's words, and its "Background on this error" line."""
    from sqlalchemy.exc import OperationalError
    raise OperationalError("connect", {}, Exception(
        f'connection to server at "db.example" failed: FATAL: password "PASS/w0rd" '
        f"({SECRET}) refused for user \"me\""))


@pytest.mark.parametrize("url", [f"postgresql+psycopg2://me:{SECRET}@db.example/q",
                                 f"mysql+pymysql://me:{SECRET}@db.example:3306/q"])
def test_a_storage_that_refuses_the_password_shows_it_nowhere(here, capsys, monkeypatch, url):
    import optuna
    monkeypatch.setattr(optuna, "create_study", _unreachable)
    line = refused(here, capsys, TUNE + ["--storage", url], "'--storage'",
                   "OperationalError", "me:***@db.example", "FATAL: password")
    assert "PASS" not in line and "w0rd" not in line and "Background" not in line


def test_the_interruption_line_and_the_state_file_hide_the_password(here, capsys, monkeypatch):
    from cosim.tuning import runner
    from cosim.tuning.spec import load_tune_spec

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "tune", interrupted)
    url = f"postgresql://me:{SECRET}@db.example/q"
    assert cli.main(TUNE + ["--storage", url]) == 130
    err = capsys.readouterr().err
    assert err == ("quadcosim tune: interrupted by SIGINT; every finished trial is kept in "
                   "postgresql://me:***@db.example/q: run the same command again to continue\n")
    (here / "state").mkdir()
    runner._write_state(here / "state", load_tune_spec(here / "t.toml"), url, "s")
    assert "me:***@db.example" in (here / "state" / "tune.json").read_text()
    assert "PASS" not in (here / "state" / "tune.json").read_text()


# ------------------------------------------------------------- environment

@pytest.mark.parametrize("value", ["abc", "-1", "inf"])
def test_a_worker_timeout_that_is_not_a_duration_is_refused_without_a_scheduler(
        here, capsys, monkeypatch, value):
    monkeypatch.setenv("QUADCOSIM_WORKER_TIMEOUT", value)
    refused(here, capsys, TUNE, "environment variable 'QUADCOSIM_WORKER_TIMEOUT'",
            f"(got '{value}')", "must be a number of seconds > 0")


def test_a_dask_setting_the_cluster_cannot_start_with_is_named(here, capsys, monkeypatch):
    refusing_dask_setting(monkeypatch)
    refused(here, capsys, TUNE + ["--workers", "1"],
            "environment variable 'DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT'",
            "the local Dask cluster did not start (KeyError: 'Invalid time unit: notatime')",
            "(got 'notatime')")
    for name in [k for k in os.environ if k.startswith("DASK_")]:
        monkeypatch.delenv(name)
    with pytest.raises(RuntimeError, match="Nanny failed"):  # not a setting: as it is
        cli.main(TUNE + ["--workers", "1"])


def test_a_working_folder_that_is_gone_is_one_line(tmp_path, capsys, monkeypatch):
    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    gone.rmdir()
    assert cli.main(["tune", "--out", "o"]) == 2
    assert capsys.readouterr().err == ("quadcosim tune: error: the working folder is gone (No "
                                       "such file or directory): change to an existing folder "
                                       "first\n")


# --------------------------------------------------------------- scheduler

def test_a_scheduler_that_refuses_is_refused_at_once(here, capsys):
    t0 = time.monotonic()
    refused(here, capsys, TUNE + ["--scheduler", "tcp://127.0.0.1:1"], "'--scheduler'",
            "cannot reach the Dask scheduler: Connection refused")
    assert time.monotonic() - t0 < 30  # Dask alone retries for QUADCOSIM_WORKER_TIMEOUT (60 s)


def test_a_scheduler_address_that_is_not_dask_is_refused(here, capsys):
    """A peer that answers with something else (Dask read a frame length of
    exabytes from one: a MemoryError)."""
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]

    def answer():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            conn.sendall(b"\xff" * 64)
            conn.close()

    threading.Thread(target=answer, daemon=True).start()
    try:
        refused(here, capsys, TUNE + ["--scheduler", f"tcp://127.0.0.1:{port}"],
                "'--scheduler'", "cannot reach the Dask scheduler: ")
    finally:
        server.close()


def test_the_probe_leaves_other_schemes_to_dask():
    from cosim.ensemble.runner import _probe
    assert _probe("inproc://192.168.1.2/1/2", 1.0) is None


# ------------------------------------------------------------ no effect

def test_a_policy_preset_has_no_gains_to_tune(here, capsys):
    """A learned policy ([presets.<name>] policy) is refused as a structure,
    naming it; beside a tuned structure its file is found from the spec's
    folder, and best.toml names it by its absolute path (it is written elsewhere)."""
    from cosim.tuning.spec import load_tune_spec
    root = Path(__file__).resolve().parents[2]
    (here / "sub").mkdir()
    (here / "sub" / "clone.npz").write_bytes((root / "configs/policies/ppo_spiral.clone.npz")
                                             .read_bytes())
    policy = '[presets.clone]\npolicy = "clone.npz"\n'
    (here / "sub" / "t.toml").write_text(TINY + policy)
    (here / "sub" / "c.toml").write_text(TINY.replace('["pd"]', '["pd", "clone"]') + policy)
    for argv, key in ((["--structure", "clone"], "'--structure'"), ([], "'tune.structures[1]'")):
        config = "sub/t.toml" if argv else "sub/c.toml"
        refused(here, capsys, ["tune", "--config", config, "--out", "o", *argv], key,
                "preset clone is a learned policy (clone.npz): it has no gains to tune")
    spec = load_tune_spec(here / "sub" / "t.toml")
    file = str((here / "sub" / "clone.npz").absolute())
    assert spec.base["presets"]["clone"]["policy"] == file
    assert spec.tuned_tables({})["presets"]["clone"]["policy"] == file


def test_rules_without_a_fuzzy_structure_are_refused(here, capsys):
    refused(here, capsys, TUNE + ["--rules"], "'--rules'", "none is tuned")
    refused(here, capsys, ["tune", "--rules", "--structure", "fixed,pd", "--out", "o"],
            "'--rules'")
    from cosim.tuning.spec import tune_spec_from_dict
    with pytest.raises(ConfigError, match="'tune.rules'.*tune.structures has none"):
        tune_spec_from_dict({"tune": {"structures": ["pd"], "rules": True}})
    assert tune_spec_from_dict({"tune": {"structures": ["pd", "fuzzy"], "rules": True}}).rules
