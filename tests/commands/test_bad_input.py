"""Bad input on every command: exit status 2, one line naming the offending
value, no output folder, every input file still there and unchanged.

Each case runs the real command line (``cosim.commands.cli.main``) in a
folder holding only the inputs of the case; the folder's files and their
contents are compared before and after, so that "nothing created, nothing
deleted, nothing overwritten" is checked for every case, including the
default output folder ``results/`` under the current folder.
"""
import hashlib
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.commands import cli
from fmu import build_fmu

ROOT = Path(__file__).resolve().parents[2]
SHORT = "[simulation]\nstop_time = 0.2\n"


def _remake_fmu(src: Path, dst: Path, edit) -> Path:
    """A copy of the FMU with each member passed through ``edit(name, data)``
    (None drops it)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = edit(info.filename, zin.read(info.filename))
            if data is not None:
                zout.writestr(info.filename, data)
    return dst


def _xml(edit):
    return lambda name, data: edit(data) if name == "modelDescription.xml" else data


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """The built FMU and unusable variants of it, in a folder of their own."""
    d = tmp_path_factory.mktemp("fmus")
    good = build_fmu()
    out = {"good": good}
    (d / "notzip.fmu").write_text("this is not a zip archive\n")
    out["notzip"] = d / "notzip.fmu"
    (d / "truncated.fmu").write_bytes(good.read_bytes()[:4000])
    out["truncated"] = d / "truncated.fmu"
    out["badxml"] = _remake_fmu(good, d / "badxml.fmu", _xml(
        lambda x: x.replace(b"</fmiModelDescription>", b"</fmiModel>")))
    out["noplatform"] = _remake_fmu(good, d / "noplatform.fmu",
                                    lambda n, x: None if n.startswith("binaries/") else x)
    out["guid"] = _remake_fmu(good, d / "guid.fmu", _xml(lambda x: re.sub(
        rb'guid="[^"]*"', b'guid="{00000000-0000-0000-0000-000000000000}"', x)))
    out["nomd"] = _remake_fmu(good, d / "nomd.fmu",
                              lambda n, x: None if n == "modelDescription.xml" else x)
    out["novariable"] = _remake_fmu(good, d / "novariable.fmu", _xml(
        lambda x: x.replace(b'name="Omega1"', b'name="Rotor1"')))
    out["fmi1"] = _remake_fmu(good, d / "fmi1.fmu", _xml(
        lambda x: x.replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"')))
    out["fmi3"] = _remake_fmu(good, d / "fmi3.fmu", _xml(  # an FMI 2.0 FMU relabelled
        lambda x: x.replace(b'fmiVersion="2.0"', b'fmiVersion="3.0"')))
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """A CSV of a real 0.2 s run, written by the run command's writer."""
    from cosim import load_config, simulate
    from cosim.results import write_csv
    d = tmp_path_factory.mktemp("rec")
    (d / "c.toml").write_text(SHORT)
    r = simulate(load_config(d / "c.toml"), "fuzzy", "ideal")
    return write_csv(d / "fuzzy-ideal.csv", r)


class World:
    """The case's folder (the current folder too) and its input files."""

    def __init__(self, root: Path, fmus: dict[str, Path], recorded: Path):
        self.root = root
        self.fmus = fmus
        self.recorded = recorded

    def file(self, name: str, content: str | bytes) -> str:
        p = self.root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
        return name

    def fmu(self, kind: str) -> str:
        """A copy of an FMU variant in the case's folder (so it is checked to survive)."""
        return self.file(f"{kind}.fmu", self.fmus[kind].read_bytes())

    def csv(self, edit=lambda text: text, name: str = "run.csv") -> str:
        return self.file(name, edit(self.recorded.read_text()))

    def snapshot(self) -> dict[str, str]:
        out = {}
        for p in sorted(self.root.rglob("*")):
            rel = str(p.relative_to(self.root))
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "<dir>"
        return out


@pytest.fixture
def world(tmp_path, monkeypatch, fmus, recorded) -> World:
    monkeypatch.chdir(tmp_path)
    return World(tmp_path, fmus, recorded)


def refused(world: World, capsys, argv: list[str], *needles: str) -> str:
    """Run the command; assert exit 2, one line naming every needle, nothing changed."""
    before = world.snapshot()
    status = cli.main(argv)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith(f"quadcosim {argv[0]}: error: "), lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert out == ""
    assert world.snapshot() == before, "a file or folder appeared, vanished or changed"
    return lines[0]


# ---------------------------------------------------------------- the inputs

def _config_cases(w: World):
    """(argument to --config, needles) for every kind of bad configuration file."""
    w.file("folder.toml/inside.toml", SHORT)
    return [
        ("missing.toml", ["--config", "missing.toml", "file not found"]),
        ("folder.toml", ["--config", "folder.toml", "is a folder"]),
        (w.file("bom.toml", b"\xef\xbb\xbf" + SHORT.encode()), ["bom.toml", "byte-order mark"]),
        (w.file("utf16.toml", SHORT.encode("utf-16")), ["utf16.toml", "UTF-16"]),
        (w.file("latin1.toml", "[simulation]\n# r\xe9glage\nstop_time = 0.2\n".encode("latin-1")),
         ["latin1.toml", "not valid UTF-8 at byte 16", "0xE9", "line 2, column 4"]),
        (w.file("broken.toml", "[simulation\n"), ["broken.toml", "not valid TOML"]),
        (w.file("typo.toml", "[simulation]\nstepp = 0.001\n"), ["simulation.stepp", "unknown key"]),
        (w.file("dup.toml", SHORT + "[compare]\npresets = ['fuzzy', 'pd', 'fuzzy']\n"),
         ["compare.presets[2]", "listed twice", "compare.presets[0]"]),
        (w.file("dupscen.toml", SHORT + "[compare]\nscenarios = ['ideal', 'ideal']\n"),
         ["compare.scenarios[1]", "listed twice"]),
        (w.file("substeps.toml", "[plant]\nh_internal = 1e-9\n"),
         ["plant.h_internal", "1e-09", "RK4 substeps", "at most 1e+09"]),
        (w.file("bigint.toml", "[simulation]\nseed = 99999999999999999999999\n"),
         ["simulation.seed", "64-bit"]),
        (w.file("period.toml", SHORT + "controller_period = 1000\n"),
         ["simulation.controller_period", "1000", "200 communication steps"]),
        (w.file("nyquist.toml", "[simulation]\nstep = 0.5\n"),
         ["disturbance.frequencies[2]", "2.1", "Nyquist"]),
        (w.file("seed.toml", SHORT + "[disturbance]\nseed = -7\n"), ["disturbance.seed", "-7"]),
    ]


RUN = ["run", "--preset", "fuzzy", "--scenario", "ideal", "--no-plots"]


def test_run_bad_config_files(world, capsys):
    for name, needles in _config_cases(world):
        refused(world, capsys, RUN + ["--config", name, "--out", "o"], *needles)


@pytest.mark.parametrize("kind,needles", [
    ("notzip", ["notzip.fmu", "not a zip archive"]),
    ("truncated", ["truncated.fmu", "not a zip archive"]),
    ("badxml", ["badxml.fmu", "modelDescription.xml", "mismatch", "line"]),
    ("noplatform", ["noplatform.fmu", "no binary for this platform", "binaries/linux64/"]),
    ("guid", ["guid.fmu", "fmi2Instantiate", "does not match",
              "{00000000-0000-0000-0000-000000000000}"]),
    ("nomd", ["nomd.fmu", "no modelDescription.xml"]),
    ("novariable", ["novariable.fmu", "no variable 'Omega1'"]),
    ("fmi1", ["fmi1.fmu", "not an FMI 2.0 or 3.0 FMU (fmiVersion 1.0)"]),
    ("fmi3", ["fmi3.fmu", "modelDescription.xml is not a valid FMI model description"]),
])
@pytest.mark.parametrize("command", ["run", "compare"])
def test_an_unusable_fmu_is_bad_input_with_its_own_reason(world, capsys, command, kind, needles):
    cfg = world.file("c.toml", SHORT)
    argv = (RUN if command == "run" else ["compare", "--no-plots"])
    refused(world, capsys, argv + ["--config", cfg, "--fmu", world.fmu(kind), "--out", "o"],
            "'--fmu'", "cannot be used", *needles)


def test_an_fmu_that_fails_on_a_plant_value_gives_its_log_line(world, capsys):
    # finite, so the configuration takes it; the FMU's first step overflows
    cfg = world.file("c.toml", SHORT + "[plant]\nphi_dot_0 = 1e200\npsi_dot_0 = 1e200\n")
    refused(world, capsys, RUN + ["--config", cfg, "--out", "o"], "configuration key 'plant'",
            "cannot be run with these values", "fmi2DoStep", "FMU log",
            "the state became non-finite", "1e+200")


@pytest.mark.parametrize("argv,needles", [
    (["--preset", "lqr"], ["'--preset'", "lqr", "unknown preset"]),
    (["--scenario", "windy"], ["'--scenario'", "windy", "unknown scenario"]),
    (["--fmu", "none.fmu"], ["'--fmu'", "none.fmu", "file not found"]),
    (["--out", "plain.txt/sub"], ["'--out'", "plain.txt is a file"]),
    (["--out", "plain.txt"], ["plain.txt", "not a folder"]),
    (["--out", "/proc/quadcosim-out"], ["'--out'", "/proc/quadcosim-out", "cannot be created"]),
    (["--out", "x" * 250], ["'--out'", "longer than"]),
    (["--out", "x" * 300], ["'--out'", "longer than"]),  # more than the system's NAME_MAX
    (["--out", "full"], ["full", "already exists", "--force"]),
    (["--out", "full", "--force"], ["full", "not a quadcosim output"]),
    (["--force"], ["'--force'", "has no effect without --out"]),
])
def test_run_bad_arguments(world, capsys, argv, needles):
    world.file("plain.txt", "mine\n")
    world.file("full/notes.txt", "mine\n")
    cfg = world.file("c.toml", SHORT)
    base = RUN + ["--config", cfg]  # a flag given twice: argparse takes the last
    if "--out" not in argv and argv != ["--force"]:
        base += ["--out", "o"]
    refused(world, capsys, base + argv, *needles)


@pytest.mark.parametrize("command", ["run", "compare"])
@pytest.mark.parametrize("which", ["--config", "--fmu"])
def test_force_never_deletes_an_input_inside_the_folder(world, capsys, command, which):
    world.file("prev/.quadcosim-output", "{}\n")  # a quadcosim output: --force could replace it
    world.file("prev/pd-ideal.csv", "time [s]\n0\n")
    cfg = world.file("prev/my.toml" if which == "--config" else "c.toml", SHORT)
    fmu = world.fmu("good") if which == "--config" else world.file(
        "prev/Quadcopter.fmu", world.fmus["good"].read_bytes())
    argv = (RUN if command == "run" else ["compare", "--no-plots"])
    path = cfg if which == "--config" else fmu
    refused(world, capsys, argv + ["--config", cfg, "--fmu", fmu, "--out", "prev", "--force"],
            "'--out'", "prev", f"delete {which} {path}", "--force")
    # reached through another spelling of the folder, or a link to it
    os.symlink("prev", world.root / "link")
    refused(world, capsys, argv + ["--config", cfg, "--fmu", fmu, "--out", "link/.", "--force"],
            f"delete {which} {path}")


@pytest.mark.parametrize("argv,needles", [
    (["--jobs", "0"], ["'--jobs'", "must be >= 1", "got 0"]),
    (["--jobs", "1000"], ["'--jobs'", "at most 64", "got 1000"]),
    (["--out", "plain.txt/sub"], ["plain.txt is a file"]),
    (["--force"], ["'--force'", "has no effect without --out"]),
])
def test_compare_bad_arguments(world, capsys, argv, needles):
    world.file("plain.txt", "mine\n")
    cfg = world.file("c.toml", SHORT)
    base = ["compare", "--config", cfg, "--no-plots"]
    if "--out" not in argv and "--force" not in argv:
        base += ["--out", "o"]
    refused(world, capsys, base + argv, *needles)


def test_compare_bad_config_files(world, capsys):
    for name, needles in _config_cases(world):
        refused(world, capsys, ["compare", "--config", name, "--out", "o"], *needles)


def _truncate(text: str) -> str:
    return text[: len(text) - 37]


def _bad_number(text: str) -> str:
    lines = text.split("\n")
    values = lines[5].split(",")
    values[1] = "abc"
    lines[5] = ",".join(values)
    return "\n".join(lines)


def _short_row(text: str) -> str:
    lines = text.split("\n")
    lines[3] = ",".join(lines[3].split(",")[:10])
    return "\n".join(lines)


@pytest.mark.parametrize("argv,needles", [
    (["--grid", "1"], ["'--grid'", "must be >= 2"]),
    (["--grid", "1000"], ["'--grid'", "at most 101", "got 1000"]),
    (["--time", "3"], ["'--time'", "has no effect without --run"]),
    (["--run", "none.csv"], ["'--run'", "none.csv", "file not found"]),
    (["--run", "c.toml"], ["'--run'", "c.toml", "not the header of a quadcosim CSV"]),
    (["--run", "{truncated}"], ["'--run'", "truncated.csv", "row 201", "truncated"]),
    (["--run", "{short}"], ["'--run'", "short.csv", "row 3 (line 4) has 10 values"]),
    (["--run", "{number}"], ["'--run'", "number.csv", "row 5 (line 6), column 2",
                              "'abc' is not a number"]),
    (["--run", "{bom}"], ["'--run'", "bom.csv", "byte-order mark"]),
    (["--run", "{empty}"], ["'--run'", "empty.csv", "no header"]),
    (["--run", "{ok}", "--time", "99"], ["'--time'", "99", "outside the run"]),
    (["--run", "{ok}", "--time", "nan"], ["'--time'", "nan", "finite"]),
    (["--force"], ["'--force'", "has no effect without --out"]),
])
def test_linearize_bad_arguments(world, capsys, argv, needles):
    cfg = world.file("c.toml", SHORT)
    names = {"truncated": world.csv(_truncate, "truncated.csv"),
             "short": world.csv(_short_row, "short.csv"),
             "number": world.csv(_bad_number, "number.csv"),
             "bom": world.file("bom.csv", "\ufeff" + world.recorded.read_text()),
             "empty": world.file("empty.csv", ""),
             "ok": world.csv()}
    argv = [a.format(**names) for a in argv]
    base = ["linearize", "--config", cfg, "--grid", "2"]
    if "--force" not in argv:
        base += ["--out", "o"]
    refused(world, capsys, base + argv, *needles)


def test_linearize_force_keeps_the_recorded_run(world, capsys):
    world.file("prev/.quadcosim-output", "{}\n")
    run = world.file("prev/fuzzy-ideal.csv", world.recorded.read_text())
    refused(world, capsys, ["linearize", "--run", run, "--out", "prev", "--force", "--grid", "2"],
            f"delete --run {run}")


def test_linearize_bad_config_files(world, capsys):
    for name, needles in _config_cases(world):
        refused(world, capsys, ["linearize", "--config", name, "--out", "o"], *needles)


@pytest.mark.parametrize("argv,needles", [
    (["--grid", "40"], ["'--grid'", "must be >= 41"]),
    (["--grid", "5000"], ["'--grid'", "at most 1001"]),
    (["--force"], ["'--force'", "has no effect without --out"]),
    (["--config", "typo.toml"], ["simulation.stop_tim", "unknown key"]),
    (["--config", "bom.toml"], ["bom.toml", "byte-order mark"]),
])
def test_fuzzy_surfaces_bad_arguments(world, capsys, argv, needles):
    world.file("typo.toml", "[simulation]\nstop_tim = 3\n")
    world.file("bom.toml", b"\xef\xbb\xbf[fuzzy.kp]\n")
    base = ["fuzzy-surfaces"] + ([] if "--force" in argv else ["--out", "o"])
    refused(world, capsys, base + argv, *needles)


def test_fuzzy_surfaces_force_keeps_the_config(world, capsys):
    world.file("prev/.quadcosim-output", "{}\n")
    cfg = world.file("prev/rules.toml", "[fuzzy.kp]\noutput_range = [1.0, 2.0]\n")
    refused(world, capsys, ["fuzzy-surfaces", "--config", cfg, "--out", "prev", "--force"],
            f"delete --config {cfg}")


@pytest.mark.parametrize("argv,needles", [
    (["--repeat", "1000"], ["--repeat must be at most 100", "got 1000"]),
    (["--stop-time", "1e4"], ["--stop-time must be at most 300 s", "got 10000"]),
    (["--out", "plain.txt/r.json"], ["'--out'", "plain.txt is a file"]),
    (["--out", "/proc/quadcosim-bench/r.json"], ["'--out'", "cannot be created"]),
    (["--force"], ["'--force'", "has no effect without --out"]),
    (["--peers", "numpy_loop,python_control,numpy_loop"], ["'--peers[2]'", "listed twice"]),
])
def test_bench_bad_arguments_before_any_work(world, capsys, argv, needles):
    world.file("plain.txt", "mine\n")
    refused(world, capsys, ["bench"] + argv, *needles)


@pytest.mark.parametrize("argv,needles", [
    (["linearize", "--grid", "abc"], ["quadcosim linearize: error: argument --grid",
                                      "invalid int value: 'abc'"]),
    (["run", "--preset", "fuzzy"], ["quadcosim run: error:", "required: --scenario"]),
    (["compare", "--jobs", "2.5"], ["argument --jobs", "'2.5'"]),
    (["simulate"], ["quadcosim: error:", "invalid choice: 'simulate'"]),
])
def test_argument_errors_are_one_line_too(world, capsys, argv, needles):
    before = world.snapshot()
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2 and len(err.strip().splitlines()) == 1, err
    assert all(n in err for n in needles) and "--help" in err
    assert world.snapshot() == before


def test_build_fmu_bad_out(world, capsys):
    world.file("plain.txt", "mine\n")
    refused(world, capsys, ["build-fmu", "--out", "plain.txt/sub"], "'--out'", "plain.txt is a file")
    world.fmu("good")
    os.rename(world.root / "good.fmu", world.root / "Quadcopter.fmu")  # the user's own FMU
    refused(world, capsys, ["build-fmu", "--out", "."], "Quadcopter.fmu",
            "not written by quadcosim build-fmu")
    refused(world, capsys, ["build-fmu", "--out", ""], "'--out'", "is empty")  # not "."


@pytest.mark.parametrize("argv", [["export", "run.parquet"], ["export-ssp", "--preset", "pd"]])
def test_an_export_named_longer_than_the_system_allows_is_one_line(world, capsys, argv):
    world.file("run.parquet", "")
    suffix = ".csv" if argv[0] == "export" else ".ssp"
    refused(world, capsys, argv + ["--out", "x" * 300 + suffix], "'--out'", "longer than")


def test_a_real_process_with_an_unusable_fmu(world, fmus):
    """No traceback, exit 2, one line, no results/ folder: in a real process."""
    cfg = world.file("c.toml", SHORT)
    fmu = world.fmu("guid")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "cosim.commands.cli", "run", "--preset", "pd",
                           "--scenario", "ideal", "--config", cfg, "--fmu", fmu],
                          capture_output=True, text=True, cwd=world.root, env=env)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "does not match" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not (world.root / "results").exists()


def test_the_checks_pass_the_good_inputs(world, capsys, fmus):
    """The same inputs without the fault run: the battery refuses the faults, not the inputs."""
    cfg = world.file("c.toml", SHORT)
    assert cli.main(RUN + ["--config", cfg, "--fmu", world.fmu("good"), "--out", "o"]) == 0
    run = world.csv()
    assert cli.main(["linearize", "--config", cfg, "--run", run, "--time", "0.1", "--grid", "2",
                     "--out", "lin"]) == 0
    world.file("prev/.quadcosim-output", "{}\n")
    assert cli.main(RUN + ["--config", cfg, "--out", "prev", "--force"]) == 0
    assert (world.root / "prev" / "fuzzy-ideal.parquet").is_file()
    assert (world.root / cfg).is_file() and (world.root / run).is_file()


def test_simulate_with_an_unusable_fmu_raises_its_reason(fmus):
    """From Python too: the FMU's problem, before any step (not an empty partial run)."""
    from cosim import simulate
    from cosim.fmi.archive import FMULoadError
    with pytest.raises(FMULoadError, match="noplatform.fmu: no binary for this platform"):
        simulate({"simulation": {"stop_time": 0.2}}, fmu_path=fmus["noplatform"])


# ------------------------------------------- a claim the presets leave open

def test_compare_without_pd_says_undetermined_and_why(world, capsys):
    cfg = world.file("c.toml", SHORT + "[compare]\npresets = ['fuzzy', 'fixed_mid']\n"
                                       "settle_time = 0.1\n")
    # the Python master: 0.2 s runs of presets of their own, cheaper than compiling their loops
    assert cli.main(["compare", "--config", cfg, "--out", "o", "--no-plots", "--seeds", "2",
                     "--jobs", "1", "--no-linearize", "--engine", "python"]) == 0
    last = capsys.readouterr().out.strip().splitlines()
    verdict = next(line for line in last if line.startswith("claim ("))
    assert verdict.endswith("UNDETERMINED (the presets do not include pd: the claim compares "
                            "fuzzy with pd)")
    import json
    claim = json.loads((world.root / "o" / "summary.json").read_text())["claim"]
    assert claim["holds"] is None and "do not include pd" in claim["reason"]
    # the seeds' ensemble runs pd anyway: its claim is against pd
    seeds = json.loads((world.root / "o" / "summary.json").read_text())["seeds"]
    assert set(seeds["presets"]) == {"fuzzy", "fixed_mid"}


def test_claim_without_fuzzy_or_pd_is_undetermined():
    from cosim.experiment.claim import claim, claim_verdict
    rm = {"x": 0.1, "y": 0.1, "z": 0.1}
    c = claim({"ideal": {"fixed_mid": rm, "pd_error_rate": rm}})
    assert c["holds"] is None
    assert claim_verdict(c) == ("UNDETERMINED (the presets do not include fuzzy and pd: the claim "
                                "compares fuzzy with pd)")
    # both presets ran, but never in the same scenario (cannot happen from [compare], which
    # runs every preset in every scenario, but claim() is public)
    c = claim({"ideal": {"fuzzy": rm}, "disturbed": {"pd": rm}})
    assert c["holds"] is None and c["reason"] == "no scenario has both a fuzzy and a pd run"
