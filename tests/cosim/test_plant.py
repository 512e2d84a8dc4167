"""The plant block on either FMI version: the version is read from the FMU,
the recorded results of an FMI 3.0 run equal the FMI 2.0 run's, errors name
the version's calls, the command line takes either FMU."""
from __future__ import annotations

import json
import math
import zipfile

import numpy as np
import pytest

from cosim import default_config, simulate
from cosim.commands import cli
from cosim.diagram import paper_diagram
from cosim.fmi.instance import FMI2Calls, FMI3Calls, FMUError
from cosim.plant import FMUPlant
from fmu import build_fmu


@pytest.fixture(scope="module")
def fmus():
    return {2: build_fmu(fmi_version=2), 3: build_fmu(fmi_version=3)}


def test_the_version_is_read_from_the_model_description(fmus):
    for version, calls in ((2, FMI2Calls), (3, FMI3Calls)):
        plant = FMUPlant(fmus[version])
        assert isinstance(plant.fmi, calls) and plant.fmi.version == version
        plant.start(0.0, 1.0, 1e-3)
        assert plant.initial_outputs()[:3] == (0.01, 0.01, 0.01)
        plant.close()


@pytest.mark.parametrize("preset, scenario", [("fuzzy", "disturbed"), ("pd", "ideal")])
def test_fmi3_run_records_what_the_fmi2_run_records(fmus, preset, scenario):
    """Either version, either engine: the same rows bit for bit."""
    cfg = default_config()  # the paper's 30 s spiral
    r2 = simulate(cfg, preset, scenario, fmu_path=fmus[2], engine="python")
    for engine in ("python", "compiled"):
        r3 = simulate(cfg, preset, scenario, fmu_path=fmus[3], engine=engine)
        assert r3.meta["engine"] == engine
        assert r3.status == r2.status == "complete" and r3.names == r2.names
        assert r3.data.shape == r2.data.shape == (30001, len(r2.names))
        assert np.array_equal(r3.data, r2.data, equal_nan=True)  # bit for bit
        assert r3.rmse() == r2.rmse()


def test_an_fmi3_error_mid_run_stops_the_compiled_engine_like_the_master(fmus):
    from tests.compiled.test_engine import NaNDisturbance, assert_same
    cfg = default_config().replace(simulation__stop_time=1.0)
    rp, rc = (simulate(cfg, "fuzzy", "ideal", fmu_path=fmus[3], engine=engine,
                       replace={"disturbance": NaNDisturbance()})
              for engine in ("python", "compiled"))
    assert rp.status == "partial" and rp.error["message"].startswith(
        "fmi3SetFloat64 returned Error at t = 0.25")
    assert_same(rp, rc)


def test_fmi3_errors_name_the_fmi3_calls(fmus):
    plant = FMUPlant(fmus[3], parameters={"m": -1.0})
    with pytest.raises(FMUError) as info:
        plant.start(0.0, 1.0, 1e-3)
    assert str(info.value) == ("fmi3SetFloat64 (parameters) returned Error at t = 0 s; FMU log: "
                               "[Error] fmi3SetFloat64: m = -1 must be > 0")
    plant = FMUPlant(fmus[3])
    plant.start(0.0, 1.0, 1e-3)
    plant.step(0.0, *[495.0] * 4, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(FMUError, match=r"fmi3DoStep returned Error at t = 0.001 s; FMU log: "
                                       r"\[Error\] fmi3DoStep: the state became non-finite"):
        plant.step(0.001, *[495.0] * 4, 0.0, 1e308, 0.0, 0.0)
    assert plant.get(["dU2"]) == [1e308]  # the instance lives on, its state unchanged
    plant.close()


def test_fmi3_error_mid_run_leaves_a_partial_result(fmus):
    cfg = default_config().replace(simulation__stop_time=1.0)
    d = paper_diagram(cfg, "fuzzy", "disturbed", fmu_path=fmus[3])
    step = d.blocks["disturbance"].step
    d.blocks["disturbance"].step = lambda t, *u: ((math.nan,) + step(t, *u)[1:] if t >= 0.5
                                                  else step(t, *u))
    r = simulate(cfg, "fuzzy", "disturbed", diagram=d)
    d.blocks["plant"].close()
    assert r.status == "partial" and r.error["time"] == pytest.approx(0.5)
    assert "fmi3SetFloat64" in r.error["message"] and "not finite" in r.error["message"]
    assert any("dU1 = nan" in m for m in r.error["fmu_log"]) and len(r.time) == 501


def test_an_fmu_of_another_fmi_version_is_refused(tmp_path):
    fmi1 = tmp_path / "Quadcopter.fmu"
    with zipfile.ZipFile(fmi1, "w") as zf:
        zf.writestr("modelDescription.xml",
                    '<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="1.0" '
                    'modelName="Quadcopter" modelIdentifier="Quadcopter" guid="{x}" '
                    'numberOfContinuousStates="0" numberOfEventIndicators="0"><ModelVariables/>'
                    '<Implementation><CoSimulation_StandAlone><Capabilities/>'
                    '</CoSimulation_StandAlone></Implementation></fmiModelDescription>')
    with pytest.raises(ValueError, match=r"not an FMI 2.0 or 3.0 FMU \(fmiVersion 1.0\)"):
        FMUPlant(fmi1)


def test_run_command_takes_an_fmi3_fmu(fmus, tmp_path, capsys):
    config = tmp_path / "short.toml"
    config.write_text("[simulation]\nstop_time = 0.5\n")
    out = {}
    for version in (2, 3):
        out[version] = tmp_path / f"fmi{version}"
        assert cli.main(["run", "--preset", "fuzzy", "--scenario", "ideal", "--config", str(config),
                         "--fmu", str(fmus[version]), "--out", str(out[version]),
                         "--no-plots"]) == 0
    capsys.readouterr()
    summaries = {v: json.loads((out[v] / "summary.json").read_text()) for v in out}
    assert summaries[3]["fmu"] == str(fmus[3])
    runs = {v: summaries[v]["results"]["ideal"]["fuzzy"] for v in out}
    assert runs[3]["run"].pop("engine") == "compiled"
    for run in runs.values():
        run["run"].pop("wall_time")  # the only figure that may differ
        run["run"].pop("engine", None)
    assert runs[3] == runs[2] and runs[3]["status"] == "complete"
    signals = "fuzzy-ideal.parquet"
    assert (out[3] / signals).read_bytes() == (out[2] / signals).read_bytes()


def _unpack_in_worker(path):
    from cosim.fmi.archive import unpacked
    return unpacked(path)[1]


def test_a_forked_workers_unpacked_copy_is_removed_when_it_ends(fmus, tmp_path):
    """A forked pool worker ends without running ``atexit``: the folder it
    extracted is removed all the same; the one it inherited stays its parent's."""
    import multiprocessing
    import os
    import shutil

    from cosim.fmi.archive import unpacked
    own = tmp_path / "own.fmu"  # a file version this process has not unpacked
    shutil.copy(fmus[2], own)
    inherited = unpacked(fmus[3])[1]
    with multiprocessing.get_context("fork").Pool(1) as pool:
        made, shared = pool.map(_unpack_in_worker, [own, fmus[3]])
        assert os.path.isdir(made) and shared == inherited
        pool.close()
        pool.join()
    assert not os.path.exists(made) and os.path.isdir(inherited)
