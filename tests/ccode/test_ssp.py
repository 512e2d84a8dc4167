"""The loop as an SSP 1.0 archive (cosim/ccode/ssp.py): the SSD and SSV
against the standard's schemas (fmpy's copies), the connections of the
diagram, and the archive run in libcosim and in fmpy at a tenth of the
communication step (ticks): each tool's x, y, z equal quadcosim's master
with the same one-tick delay to 1e-9 (fmpy's with its zero start), not the
undelayed run nor the one with a whole step's delay; the paper's comparison
(fuzzy vs pd, ideal and disturbed, the default 30 s) through libcosim within
1 % of quadcosim's RMSEs, the claim holding (benchmarks/export/ssp_loop.py
adds fmpy's 30 s runs)."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest

from benchmarks.export import ssp_loop
from cosim import default_config
from cosim.ccode.ssp import delayed_diagram, export_ssp
from cosim.master import run_diagram
from cosim.simulation import build_diagram
from tests.fixtures import unmeasured

pytest.importorskip("libcosimpy")
STOP = 0.5
TICKS = 10


@pytest.fixture(scope="module")
def cfg():
    return default_config().replace(simulation__stop_time=STOP, plant__x_0=0.02)


@pytest.fixture(scope="module")
def archive(cfg, tmp_path_factory):
    return export_ssp("pd", "disturbed", tmp_path_factory.mktemp("ssp") / "loop.ssp",
                      config=cfg, ticks=TICKS)


def test_the_archive_holds_what_the_standard_asks(archive):
    from fmpy.ssp.ssd import read_ssd, read_ssv
    names = zipfile.ZipFile(archive).namelist()
    assert set(names) == {"SystemStructure.ssd", "resources/plant.ssv",
                          "resources/Quadcopter.fmu", "resources/Controller_pd.fmu",
                          "resources/Scenario_disturbed.fmu"}
    ssd = read_ssd(str(archive))  # validated against SystemStructureDescription.xsd
    assert [c.name for c in ssd.system.elements] == ["scenario", "controller", "plant"]
    wires = {(c.startElement, c.startConnector, c.endElement, c.endConnector)
             for c in ssd.system.connections}
    assert ("controller", "Omega1", "plant", "Omega1") in wires
    assert ("plant", "x", "controller", "x") in wires
    assert ("scenario", "dU2", "plant", "dU2") in wires
    assert ("scenario", "x_ref", "controller", "x_ref") in wires
    assert len(wires) == 4 + 4 + 12 + 12  # rotor speeds, dU, states, references
    values = read_ssv(str(archive), "resources/plant.ssv")
    assert [(p.name, float(p.value)) for p in values.parameters] == [("x_0", 0.02)]
    text = zipfile.ZipFile(archive).read("SystemStructure.ssd").decode()
    assert 'stopTime="0.5"' in text and 'baseStepSize="0.0001"' in text


def _quadcosim(cfg, ticks: int = 0, zero_start: bool = False):
    """x, y, z of quadcosim's master, with the delay of an archive of
    ``ticks`` ticks when ``ticks`` > 0, at every archive step."""
    d = build_diagram(cfg, "pd", "disturbed")
    step = cfg["simulation"]["step"]
    if ticks:
        delayed_diagram(d, zero_start, ticks)
    r = run_diagram(d, 0.0, STOP, step / max(ticks, 1))
    return np.column_stack([r["x"], r["y"], r["z"]])


def test_libcosim_and_fmpy_give_the_delayed_master_to_1e9(cfg, archive):
    step = cfg["simulation"]["step"]
    n = int(round(STOP / step)) * TICKS
    libcosim = ssp_loop.run_libcosim(archive, n)
    fmpy = ssp_loop.run_fmpy(archive, 0.0, STOP, step / TICKS, n)
    assert libcosim.shape == fmpy.shape == (n, 3)
    own = _quadcosim(cfg)
    assert own[0, 0] == 0.02  # the .ssv's x_0 reached the plant in quadcosim
    for tool, rows, zero in (("libcosim", libcosim, False), ("fmpy", fmpy, True)):
        delayed = _quadcosim(cfg, TICKS, zero)
        assert np.max(np.abs(delayed[1:] - rows)) < 1e-9, tool
        at_steps = rows[TICKS - 1::TICKS]
        assert np.max(np.abs(own[1:] - at_steps)) > 1e-7, tool  # the delay is real
        whole = _quadcosim(cfg, 1, zero)[1:]  # a whole step's delay is another run
        assert np.max(np.abs(whole - at_steps)) > 1e-7, tool
    whole = _quadcosim(cfg, 1)[1:]  # libcosim: the tick's delay is a tenth of the step's
    assert np.max(np.abs(whole - own[1:])) > 5 * np.max(np.abs(libcosim[TICKS - 1::TICKS] - own[1:]))
    assert abs(libcosim[0, 0] - own[1, 0]) < 1e-4  # the .ssv's x_0 reached the plant


def test_a_controller_slower_than_the_step_runs_in_ticks_of_the_archive(tmp_path):
    """controller_period = 2: the controller FMU's tick (its period / 4) is
    the archive's step (the run's / 2), as the scenario FMU's (its period /
    2); libcosim gives the delayed master to 1e-9."""
    stop, ticks = 0.2, 2
    cfg = default_config().replace(simulation__stop_time=stop, simulation__controller_period=2)
    step = cfg["simulation"]["step"]
    archive = export_ssp("pd", "disturbed", tmp_path / "loop.ssp", config=cfg, ticks=ticks)
    rows = ssp_loop.run_libcosim(archive, int(round(stop / step)) * ticks)
    d = delayed_diagram(build_diagram(cfg, "pd", "disturbed"), ticks=ticks)
    r = run_diagram(d, 0.0, stop, step / ticks)
    assert np.max(np.abs(np.column_stack([r["x"], r["y"], r["z"]])[1:] - rows)) < 1e-9
    assert np.ptp(rows[:, 0]) > 1e-4


def test_the_delay_block_and_the_zero_start():
    from cosim.ccode.ssp import UnitDelay, ZeroStart
    delay, start = UnitDelay(), ZeroStart()
    assert delay.step(0.0, 1.0, 2.0, 3.0, 4.0) == (0.0, 0.0, 0.0, 0.0)
    assert delay.step(0.001, 5.0, 6.0, 7.0, 8.0) == (1.0, 2.0, 3.0, 4.0)
    assert start.step(0.0, 3.0) == (0.0,) and start.step(0.001, 3.0) == (3.0,)


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    """The paper's comparison, 30 s, through libcosim (5 ticks: the delay a
    fifth of a step, half the cost of the default 10)."""
    folder, cfg = tmp_path_factory.mktemp("comparison"), default_config()
    # with coverage's tracer stopped: the export and the Python master's 30 s runs
    # are this module's other tests' code, measured there (the tracer doubled them)
    with unmeasured():
        return {(p, s): ssp_loop.compare(p, s, cfg, folder, 5, ("libcosim",), check_delay=False)
                for s in ("ideal", "disturbed") for p in ("fuzzy", "pd")}


def test_the_comparison_in_libcosim_gives_the_rmses_within_1_percent_and_the_claim(comparison):
    for key, r in comparison.items():
        own, lib = r["rmse"]["quadcosim"], r["rmse"]["libcosim"]
        assert all(abs(a / b - 1) < 0.01 for a, b in zip(lib, own)), (key, lib, own)
        assert lib != own  # a run of its own
    for s in ("ideal", "disturbed"):
        for run in ("quadcosim", "libcosim"):
            fuzzy, pd = comparison[("fuzzy", s)]["rmse"][run], comparison[("pd", s)]["rmse"][run]
            assert fuzzy[0] < 0.2 * pd[0] and fuzzy[1] < 0.2 * pd[1], (s, run)  # 80-95 % lower
    table = ssp_loop.table(comparison)
    assert "| fuzzy | ideal | libcosim |" in table and "| pd | disturbed | quadcosim |" in table


def test_a_failed_export_leaves_nothing(cfg, tmp_path, monkeypatch):
    from cosim.ccode import fmus
    monkeypatch.setattr(fmus, "build_scenario_fmu", lambda *a, **k: tmp_path / "missing.fmu")
    with pytest.raises(FileNotFoundError):
        export_ssp("pd", "ideal", tmp_path / "out" / "loop.ssp", config=cfg)
    with pytest.raises(ValueError, match="ticks must be a whole number >= 1, got 0"):
        delayed_diagram(build_diagram(cfg, "pd", "ideal"), ticks=0)
    assert list((tmp_path / "out").iterdir()) == []


@pytest.mark.parametrize("ticks, message", [("0", "must be >= 1"), ("1001", "at most 1000")])
def test_export_ssp_refuses_ticks_out_of_bounds(tmp_path, capsys, ticks, message):
    from cosim.commands import cli
    out = tmp_path / "loop.ssp"
    assert cli.main(["export-ssp", "--preset", "pd", "--ticks", ticks, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "argument '--ticks'" in err and message in err and not out.exists()
