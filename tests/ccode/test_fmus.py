"""The controller and scenario FMUs (cosim/ccode/fmus.py): fmpy's validation
(FMI 2.0 and 3.0), the FMU in quadcosim's master in place of the Python laws
(the controller's outputs applied in the same step, the sources read at
their time) giving the Python master's states bit for bit, the float build,
fmuCheck (when built), rebuilds skipped, refusals."""
from __future__ import annotations


import numpy as np
import pytest
from fmpy.validation import validate_fmu

from cosim import default_config
from cosim.ccode.fmus import (build_controller_fmu, build_scenario_fmu, controller_law,
                              scenario_law)
from cosim.ccode.ssp import loop_components
from cosim.master import run_diagram
from cosim.signals import STATES
from cosim.simulation import build_diagram
from fmu.build import PROJECT_ROOT, BuildError
from tests.ccode.fmu_blocks import FMUBlock, fmu_loop
from tests.ccode.test_blocks import bits
from tests.fmu.test_controller_fmucheck import FMUCHECK, assert_clean, fmucheck
from tests.fmu_helpers import fmu_path

STOP = 0.5


@pytest.fixture(scope="session")
def cfg():
    return default_config().replace(simulation__stop_time=STOP)


@pytest.fixture(scope="session")
def built(cfg):
    """Each FMU once (the build folders are cached by the FMUs' inputs)."""
    return {
        ("pd", 2): build_controller_fmu("pd", config=cfg),
        ("pd", 3): build_controller_fmu("pd", fmi_version=3, config=cfg),
        ("fuzzy", 2): build_controller_fmu("fuzzy", config=cfg),
        ("pd", "float"): build_controller_fmu("pd", precision="float", config=cfg,
                                              out_dir=PROJECT_ROOT / "build" / "controller-fmu-float"),
        ("disturbed", 2): build_scenario_fmu("disturbed", config=cfg),
        ("disturbed", 3): build_scenario_fmu("disturbed", fmi_version=3, config=cfg),
        ("realistic", 2): build_scenario_fmu("realistic", config=cfg),
        ("pd", "ticks"): build_controller_fmu("pd", config=cfg, ticks=10),
        ("disturbed", "ticks"): build_scenario_fmu("disturbed", config=cfg, ticks=10),
    }


def test_fmpy_validates_every_fmu(built):
    for key, path in built.items():
        assert validate_fmu(str(path)) == [], key
    assert built[("pd", 2)].name == "Controller_pd.fmu"
    assert built[("disturbed", 3)].name == "Scenario_disturbed.fmu"


def _loop(cfg, preset, scenario, replaced_paths: dict):
    d = build_diagram(cfg, preset, scenario, fmu_path=fmu_path())
    step = cfg["simulation"]["step"]
    controller, _ = controller_law(d, step)
    sources, _ = scenario_law(d, step, 0.0)
    comps = loop_components(d, controller, sources, preset, scenario)
    blocks = {name: FMUBlock(p, step, ahead=name == "scenario")
              for name, p in replaced_paths.items()}
    return d, fmu_loop(d, comps, blocks)


@pytest.mark.parametrize("preset, scenario, parts", [
    ("pd", "disturbed", ("controller", "scenario")), ("fuzzy", "ideal", ("controller",)),
    ("pd", "realistic", ("controller",))])
def test_the_fmus_in_the_master_give_the_python_laws_states_bit_for_bit(
        cfg, built, preset, scenario, parts):
    paths = {"controller": built[(preset, 2)], "scenario": built.get((scenario, 2))}
    d, loop = _loop(cfg, preset, scenario, {p: paths[p] for p in parts})
    own = run_diagram(d, 0.0, STOP, cfg["simulation"]["step"])
    fmus = run_diagram(loop, 0.0, STOP, cfg["simulation"]["step"])
    for s in STATES:
        np.testing.assert_array_equal(bits(fmus[s]), bits(own[s]), err_msg=s)
    assert np.ptp(own["x"]) > 1e-3  # it moved


def _instance(path, name):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), instanceName=name,
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vrs = {c: [v.valueReference for v in md.modelVariables if v.causality == c]
           for c in ("input", "output")}
    return fmu, vrs["input"], vrs["output"]


def test_ticks_take_a_tenth_of_the_period_and_sample_once_a_period(cfg, built):
    """An FMU built with ticks=10 stepped every period / 10 holds the outputs
    of the ticks=1 FMU stepped every period: a controller's change after the
    first tick of each period and come from the inputs set for that tick
    (the others' are ignored); a source's after the last."""
    period, tau = 1e-3, 1e-4
    for kind in ("pd", "disturbed"):
        one, i1, o1 = _instance(built[(kind, 2)], "one")
        ten, i10, o10 = _instance(built[(kind, "ticks")], "ten")
        held = ten.getReal(o10)
        assert held == one.getReal(o1)  # the same start (a source: its sample at t = 0)
        for k in range(40):
            u = [0.01 * np.sin(k + i) for i in range(len(i1))]
            if i1:
                one.setReal(i1, u)
            one.doStep(k * period, period)
            sample = one.getReal(o1)
            for j in range(10):
                if i10:  # only the first tick's inputs count
                    ten.setReal(i10, u if j == 0 else [5.0 * x for x in u])
                ten.doStep(k * period + j * tau, tau)
                now = ten.getReal(o10)
                first, last = j == 0, j == 9
                expected = sample if (first if kind == "pd" else last) else held
                assert now == expected, (kind, k, j)
                held = now
        assert len(set(held)) > 2  # it moved
        with pytest.raises(Exception):  # a step off the tick grid is refused
            ten.doStep(40 * period, 1.5 * tau)
        for fmu in (one, ten):
            fmu.terminate()
            fmu.freeInstance()


def test_the_float_controller_stays_close(cfg, built):
    d, loop = _loop(cfg, "pd", "ideal", {"controller": built[("pd", "float")]})
    own = run_diagram(d, 0.0, STOP, cfg["simulation"]["step"])
    fmus = run_diagram(loop, 0.0, STOP, cfg["simulation"]["step"])
    diff = max(np.max(np.abs(fmus[s] - own[s])) for s in ("x", "y", "z"))
    assert 0.0 < diff < 1e-4


def test_a_second_build_is_skipped_and_a_change_rebuilds(cfg, built, tmp_path):
    before = built[("pd", 2)].stat().st_mtime_ns
    assert build_controller_fmu("pd", config=cfg).stat().st_mtime_ns == before
    other = build_controller_fmu("pd", config=cfg.replace(simulation__step=2e-3),
                                 out_dir=tmp_path)
    assert other.parent == tmp_path and validate_fmu(str(other)) == []


def test_refusals(cfg):
    with pytest.raises(ValueError, match="precision must be one of double, float, got 'half'"):
        build_controller_fmu("pd", precision="half", config=cfg)
    with pytest.raises(BuildError, match="fmi_version must be 2 or 3, got 4"):
        build_scenario_fmu("ideal", fmi_version=4, config=cfg)
    with pytest.raises(ValueError, match="ticks must be a whole number >= 1, got 0"):
        build_controller_fmu("pd", config=cfg, ticks=0)


@pytest.mark.skipif(not FMUCHECK.is_file(), reason=f"no fmuCheck at {FMUCHECK}: build it with "
                                                   "scripts/fmucheck.sh or set $FMUCHECK")
@pytest.mark.parametrize("key", [("pd", 2), ("disturbed", 2), ("realistic", 2), ("pd", "ticks")])
def test_fmucheck_finds_nothing(built, key, tmp_path):
    assert_clean(fmucheck(built[key], tmp_path, "-h", "0.001", "-s", "0.2"))


@pytest.mark.parametrize("argv", [[], ["--controller", "pd"]])
def test_build_fmu_refuses_an_out_name_too_long_in_one_line(tmp_path, capsys, argv):
    from cosim.commands import cli
    out = tmp_path / ("a" * 300)
    assert cli.main(["build-fmu", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "argument '--out': the name aaaa" in err, err
    assert "is longer than" in err and list(tmp_path.iterdir()) == []


def test_the_fmi3_controller_fmu_from_c_under_sanitizers(cfg, tmp_path):
    """fmuCheck reads no FMI 3.0: the generated pd law's FMI 3.0 FMU, built
    with ASan + UBSan, driven by the C host (tests/fmu/c/controller_host.c:
    an FMU state saved, restored and serialized half-way, replayed bit for
    bit): at the period, and in ticks of a tenth of it (the last outputs the
    same sample's, bit for bit), with nothing reported."""
    import zipfile

    from fmpy import read_model_description

    from fmu.build import platform_folder
    from fmu.controller_build import package_controller_fmu
    from tests.fmu.api.test_c import SANITIZER_ENV
    from tests.fmu.test_controller_fmu_c import compile_host, run
    host = compile_host(tmp_path / "host", sanitize=True)
    d = build_diagram(cfg, "pd", "ideal", fmu_path=fmu_path())
    printed = {}
    for ticks, period, steps in ((1, 1e-3, 40), (10, 1e-4, 400)):
        law = tmp_path / f"law{ticks}"
        law.mkdir()
        for name, text in controller_law(d, cfg["simulation"]["step"], ticks=ticks)[1].items():
            (law / name).write_text(text)
        fmu = package_controller_fmu(law, "Controller_pd", tmp_path / f"fmu{ticks}",
                                     fmi_version=3, sanitize=True)
        binary = f"binaries/{platform_folder(3)[0]}/Controller_pd.so"
        with zipfile.ZipFile(fmu) as zf:
            zf.extract(binary, tmp_path / f"fmu{ticks}")
        md = read_model_description(str(fmu))
        kinds = [v.causality for v in md.modelVariables]
        result = run([str(host), str(tmp_path / f"fmu{ticks}" / binary), md.guid,
                      str(kinds.count("input")), str(kinds.count("output")), repr(period),
                      "run", str(steps)], env=SANITIZER_ENV)
        report = result.stdout + result.stderr
        assert result.returncode == 0, report
        assert "runtime error" not in report and "Sanitizer" not in report, report
        printed[ticks] = result.stdout.split()
    assert printed[10] == printed[1] and len(printed[1]) == 28
    assert all(np.isfinite(float(v)) for v in printed[1]) and len(set(printed[1])) > 3
