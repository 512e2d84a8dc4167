"""The command line: quadcosim run, bad input (exit 2), failed runs (exit 1), data safety."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.commands import cli
from cosim.results import read_run, run_description

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def short_cfg(tmp_path):
    p = tmp_path / "short.toml"
    p.write_text("[simulation]\nstop_time = 0.5\n")
    return p


def run_cli(argv, capsys):
    status = cli.main(argv)
    out, err = capsys.readouterr()
    return status, out, err


def test_run_writes_parquet_summary_and_figures(tmp_path, short_cfg, capsys):
    out = tmp_path / "out"
    status, stdout, err = run_cli(["run", "--preset", "fuzzy", "--scenario", "disturbed",
                                   "--config", str(short_cfg), "--out", str(out)], capsys)
    assert status == 0, err
    assert "RMSE x =" in stdout
    files = {p.name for p in out.iterdir()}
    assert {"fuzzy-disturbed.parquet", "summary.json", "trajectory_3d_disturbed.png",
            "error_x_disturbed.png", "disturbances.png", "report.html"} <= files
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "fuzzy" in page and page.count('class="plotly-graph-div"') >= 3
    assert not any(".tmp" in f for f in files)
    assert not list(tmp_path.glob("*.tmp-*"))
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "complete"
    rm = s["results"]["disturbed"]["fuzzy"]["rmse"]
    assert set(rm) == {"x", "y", "z"} and all(v > 0 for v in rm.values())
    assert s["config"]["simulation"]["stop_time"] == 0.5
    assert s["results"]["disturbed"]["fuzzy"]["file"] == "fuzzy-disturbed.parquet"
    data = read_run(out / "fuzzy-disturbed.parquet")
    assert len(data["time"]) == 501
    units = run_description(out / "fuzzy-disturbed.parquet")["units"]
    assert (units["x"], units["U1_applied"], units["kp_x"]) == ("m", "N", "rad/m")
    assert math.sqrt(((data["x_ref"] - data["x"]) ** 2).mean()) == pytest.approx(rm["x"], rel=1e-12)


def test_existing_output_folder_is_not_overwritten(tmp_path, short_cfg, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    argv = ["run", "--preset", "pd", "--scenario", "ideal", "--config", str(short_cfg),
            "--out", str(out), "--no-plots"]
    status, _, err = run_cli(argv, capsys)
    assert status == 2
    assert "already exists" in err and "--force" in err
    assert (out / "precious.txt").read_text() == "keep me"
    # --force replaces only a quadcosim output: this folder is not one
    status, _, err = run_cli(argv + ["--force"], capsys)
    assert status == 2
    assert "is not a quadcosim output" in err and ".quadcosim-output" in err
    assert (out / "precious.txt").read_text() == "keep me"
    assert not list(tmp_path.glob("out.tmp-*"))
    # a previous run's folder is replaced with --force
    (out / "precious.txt").unlink()
    status, _, err = run_cli(argv, capsys)
    assert status == 0, err
    (out / "old.txt").write_text("from before")
    status, _, err = run_cli(argv + ["--force"], capsys)
    assert status == 0, err
    assert not (out / "old.txt").exists() and (out / "pd-ideal.parquet").exists()


@pytest.mark.parametrize("lookalike", ["summary.json", "linearization.json", "surfaces.json"])
def test_force_replaces_a_folder_with_a_quadcosim_marker(tmp_path, lookalike):
    from cosim.results import MARKER, OutputDir, OutputError
    final = tmp_path / "r"
    final.mkdir()
    (final / "notes.txt").write_text("x")
    (final / lookalike).write_text("{}")  # the name of an output's file is not a marker
    with pytest.raises(OutputError, match="not a quadcosim output"):
        OutputDir(final, force=True)
    (final / "sub").mkdir()
    (final / "sub" / MARKER).write_text("{}")  # only at the top counts
    with pytest.raises(OutputError, match="not a quadcosim output"):
        OutputDir(final, force=True)
    (final / MARKER).write_text("{}")
    with OutputDir(final, force=True) as out:
        (out.tmp / "new.txt").write_text("1")
    assert sorted(p.name for p in final.iterdir()) == [MARKER, "new.txt"]


def test_force_never_replaces_the_home_folder(tmp_path, monkeypatch):
    from cosim.results import OutputDir, OutputError
    home = tmp_path / "home"
    home.mkdir()
    (home / ".bashrc").write_text("keep")
    monkeypatch.setenv("HOME", str(home))
    (home / "summary.json").write_text("{}")  # as `quadcosim run --out ~` leaves it
    with pytest.raises(OutputError, match="is your home folder: --force never replaces it"):
        OutputDir("~", force=True)
    assert (home / ".bashrc").exists()


def test_out_dot_and_dotdot_name_the_resolved_folder(tmp_path, short_cfg, capsys, monkeypatch):
    from cosim.results import OutputDir, OutputError
    work = tmp_path / "a" / "work"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    d = OutputDir(".")
    assert d.path == work and d.tmp.parent == work.parent and d.tmp.name.startswith("work.tmp-")
    with pytest.raises(OutputError, match="already exists") as info:
        OutputDir("..")  # "a" holds "work"
    assert str(tmp_path / "a") in str(info.value)
    with pytest.raises(OutputError, match="holds the working folder"):
        OutputDir("..", force=True)
    # the CLI: --out . into the (empty) current folder
    status, stdout, err = run_cli(["run", "--preset", "pd", "--scenario", "ideal", "--config",
                                   str(short_cfg), "--out", ".", "--no-plots"], capsys)
    assert status == 0, err
    assert (work / "pd-ideal.parquet").exists() and (work / "summary.json").exists()
    assert f"results in {work}" in stdout
    assert os.path.samefile(os.getcwd(), work)  # the current folder itself was filled, not replaced
    status, _, err = run_cli(["run", "--preset", "pd", "--scenario", "ideal", "--config",
                              str(short_cfg), "--out", "..", "--no-plots"], capsys)
    assert status == 2 and "already exists" in err and "Traceback" not in err


BAD_CONFIGS = [
    ("[simulation]\nstepp = 0.001\n", "simulation.stepp", "unknown key"),
    ("[simulation]\nstep = 'big'\n", "simulation.step", "must be a number"),
    ("[simulation]\nstep = -0.001\n", "simulation.step", "must be > 0"),
    ("[simulation]\nstep = 0.0\n", "simulation.step", "must be > 0"),
    ("[simulation]\nstart_time = 5.0\nstop_time = 5.0\n", "simulation.stop_time", "must be after"),
    ("[compare]\npresets = ['fuzzy', 'lqr']\n", "compare.presets[1]", "unknown preset"),
    ("[trajectory]\nkind = 'circle'\n", "trajectory.kind", "unknown trajectory"),
    ("[plant]\nmass = 2.0\n", "plant.mass", "unknown key"),
    ("[simulation\n", "--config", "not valid TOML"),
    ("[output]\nsignals = ['x', 'x_rf']\n", "output.signals[1]", "unknown signal (did you mean 'x_ref'?"),
    ("[output]\nsignals = ['all', 'x']\n", "output.signals", "'all' keeps every signal"),
    ("[output]\nsignals = []\n", "output.signals", "must name at least one signal"),
    ("[output]\nsignals = ['x', 'x']\n", "output.signals[1]", "listed twice"),
    ("[output]\nsignals = 'x'\n", "output.signals", "must be a list of strings"),
    ("[output]\nrecord_every = 0\n", "output.record_every", "must be >= 1"),
    ("[output]\nrecord_every = 2.5\n", "output.record_every", "must be an integer"),
    ("[output]\nformat = 'csv'\n", "output.format", "unknown key"),
    ("[compare]\nrecord_every = 0\n", "compare.record_every", "must be >= 1"),
]


@pytest.mark.parametrize("text,key,problem", BAD_CONFIGS, ids=[b[1] for b in BAD_CONFIGS])
@pytest.mark.parametrize("command", ["run", "compare"])
def test_bad_configuration_exit_2_with_message(tmp_path, capsys, command, text, key, problem):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    argv = [command, "--config", str(p), "--out", str(tmp_path / "o")]
    if command == "run":
        argv += ["--preset", "fuzzy", "--scenario", "ideal"]
    status, _, err = run_cli(argv, capsys)
    assert status == 2
    assert f"'{key}'" in err and problem in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("flag,value,problem", [("--preset", "lqr", "unknown preset"),
                                                ("--scenario", "windy", "unknown scenario")])
def test_bad_preset_or_scenario_exit_2(tmp_path, capsys, flag, value, problem):
    argv = ["run", "--preset", "fuzzy", "--scenario", "ideal", "--out", str(tmp_path / "o")]
    argv[argv.index(flag) + 1] = value
    status, _, err = run_cli(argv, capsys)
    assert status == 2 and problem in err and value in err


def test_missing_config_file_exit_2(tmp_path, capsys):
    status, _, err = run_cli(["compare", "--config", str(tmp_path / "none.toml")], capsys)
    assert status == 2 and "file not found" in err


def test_fmu_error_mid_run_exit_1_and_partial_files(tmp_path, short_cfg, capsys, monkeypatch):
    from cosim.sources import disturbances

    orig = disturbances.disturbance

    def bad(c, s, t):  # the disturbance law, with a NaN thrust disturbance from 0.25 s
        out = orig(c, s, t)
        return (math.nan,) + out[1:] if t >= 0.25 else out

    monkeypatch.setattr(disturbances.Disturbance, "law", staticmethod(bad))
    out = tmp_path / "out"
    status, _, err = run_cli(["run", "--preset", "fuzzy", "--scenario", "disturbed",
                              "--config", str(short_cfg), "--out", str(out)], capsys)
    assert status == 1
    assert "stopped at t = 0.25 s" in err and "not finite" in err and "FMU:" in err
    assert (out / "fuzzy-disturbed.partial.parquet").exists()
    assert not (out / "fuzzy-disturbed.parquet").exists()
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "partial"
    assert s["error"]["time"] == pytest.approx(0.25)
    assert "not finite" in s["error"]["message"]
    assert len(read_run(out / "fuzzy-disturbed.partial.parquet")["time"]) == 251
    assert run_description(out / "fuzzy-disturbed.partial.parquet")["status"] == "partial"


def test_diverged_run_exit_1_with_message_and_files(tmp_path, capsys):
    cfg = tmp_path / "strong.toml"
    cfg.write_text("[simulation]\nstop_time = 5.0\n"
                   "[disturbance]\namplitude = [1.5, 0.02, 0.02, 0.0005]\n")
    out = tmp_path / "out"
    status, stdout, err = run_cli(["run", "--preset", "pd", "--scenario", "disturbed",
                                   "--config", str(cfg), "--out", str(out), "--no-plots"], capsys)
    assert status == 1
    assert "RMSE x =" in stdout
    assert "quadcosim run: pd/disturbed diverged at t = " in err
    assert len(err.strip().splitlines()) == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "diverged"
    entry = s["results"]["disturbed"]["pd"]
    assert entry["status"] == "diverged" and entry["file"] == "pd-disturbed.diverged.parquet"
    assert 3.0 < s["error"]["time"] < 4.5 and s["error"]["message"].startswith("diverged at t =")
    assert len(read_run(out / "pd-disturbed.diverged.parquet")["time"]) == 5001


@pytest.mark.parametrize("command", ["run", "compare", "linearize"])
def test_fmu_build_error_one_line_exit_1(tmp_path, capsys, monkeypatch, command):
    import fmu

    def broken(*a, **kw):
        raise fmu.BuildError("compiling the FMU failed:\ngcc -o x\nmodel.c:1: error: boom")

    monkeypatch.setattr(fmu, "build_fmu", broken)
    argv = [command, "--out", str(tmp_path / "o")]
    if command == "run":
        argv += ["--preset", "fuzzy", "--scenario", "ideal"]
    status, _, err = run_cli(argv, capsys)
    assert status == 1
    assert err.strip() == (f"quadcosim {command}: error: cannot build the FMU: compiling the FMU "
                           "failed: gcc -o x model.c:1: error: boom")
    assert not (tmp_path / "o").exists()


def test_missing_compiler_in_a_real_process_exit_1(tmp_path, short_cfg):
    env = dict(os.environ, PYTHONPATH=str(ROOT), CC="nonexistcc")
    proc = subprocess.run([sys.executable, "-m", "cosim.commands.cli", "run", "--preset", "pd",
                           "--scenario", "ideal", "--config", str(short_cfg)],
                          capture_output=True, text=True, cwd=tmp_path, env=env)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        "quadcosim run: error: cannot build the FMU: the C compiler CC='nonexistcc' was not found"]
    assert "Traceback" not in proc.stderr


def test_installed_entry_point_or_module_exit_status(tmp_path):
    """A real process: bad input gives exit status 2 and one line on stderr."""
    p = tmp_path / "bad.toml"
    p.write_text("[simulation]\nstep = 0\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "cosim.commands.cli", "run", "--preset", "fuzzy",
                           "--scenario", "ideal", "--config", str(p)],
                          capture_output=True, text=True, cwd=tmp_path, env=env)
    assert proc.returncode == 2
    assert "simulation.step" in proc.stderr and proc.stdout == ""
    assert not (tmp_path / "results").exists()


def test_output_dir_commit_and_crash(tmp_path):
    from cosim.results import OutputDir, OutputError
    final = tmp_path / "r"
    with OutputDir(final) as out:
        assert out.tmp.name.startswith("r.tmp-")
        (out.tmp / "a.txt").write_text("1")
        assert not final.exists()
    assert (final / "a.txt").exists() and not out.tmp.exists()
    with pytest.raises(OutputError, match="already exists"):
        OutputDir(final)
    (final / ".quadcosim-output").write_text("{}")  # a quadcosim output: --force may replace it
    # a crash leaves the old folder alone and the new data in the temporary one
    with pytest.raises(KeyboardInterrupt):
        with OutputDir(final, force=True) as out2:
            (out2.tmp / "b.txt").write_text("2")
            raise KeyboardInterrupt
    assert (final / "a.txt").exists() and not (final / "b.txt").exists()
    assert (out2.tmp / "b.txt").exists()


def test_default_output_folder_is_fresh(tmp_path, monkeypatch):
    from cosim.results import default_out
    monkeypatch.chdir(tmp_path)
    a = default_out("run")
    assert a.parent == Path("results") and a.name.startswith("run-")
    a.mkdir(parents=True)
    b = default_out("run")
    assert b != a and not b.exists()
