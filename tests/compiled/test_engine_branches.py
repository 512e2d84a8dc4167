"""The compiled engine's and the engines' choice's less travelled branches:
bad arguments, a diagram without a plant, progress in chunks, a failing
terminate, a failure at the first step, the cache folder, constants numba
cannot take, numba missing, and the figures of a run without the paper's
signals."""
from __future__ import annotations

import math
import sys
from array import array
from pathlib import Path

import numpy as np
import pytest

from controllers.block import LawBlock, NonFiniteInput
from cosim import default_config, simulate
from cosim.compiled import codegen
from cosim.compiled.engine import run_compiled
from cosim.compiled.laws import numba_value
from cosim.diagram import Diagram
from cosim.master import DiagramError, run_diagram
from cosim.metrics import summarize
from cosim.recorder import SimulationResult
from cosim.simulation import build_diagram, choose_engine, simulate_many
from cosim.sources.trajectories import Spiral
from tests.compiled.test_engine import NaNSpiral, PlainPython, assert_same
from tests.fmu_helpers import fmu_path


def ramp(c, s, t):
    """A source law: (t, its running sum of t)."""
    s[0] += t
    return (t, s[0])


def gain(c, s, t, u, w):
    """u * c[0], and w passed on; raises on a non-finite u."""
    if not math.isfinite(u):
        raise NonFiniteInput("Gain", u, w)
    return (c[0] * u,)


class Ramp(LawBlock):
    outputs = ("u", "w")
    law = staticmethod(ramp)

    def __init__(self):
        self.bind((), state=(0.0,))


class Gain(LawBlock):
    inputs = ("u", "w")
    outputs = ("y",)
    law = staticmethod(gain)

    def __init__(self, k):
        self.bind((float(k),))


def no_plant_diagram(rate: int = 1) -> Diagram:
    d = Diagram(plant=None)
    d.add("src", Ramp())
    d.add("gain", Gain(2.0), rate=rate)
    d.connect("src.u", "gain.u")
    d.connect("src.w", "gain.w")
    return d


def test_a_diagram_without_a_plant_runs_alike_in_both_engines():
    for rate in (1, 2):
        rp = run_diagram(no_plant_diagram(rate), 0.0, 0.01, 1e-3)
        rc = run_compiled(no_plant_diagram(rate), 0.0, 0.01, 1e-3)
        assert rc.names == rp.names == ["time", "u", "w", "y"]
        assert np.array_equal(rc.data, rp.data)
        assert rc.meta["order"] == ["src", "gain"]
    d = no_plant_diagram()
    run_compiled(d, 0.0, 0.01, 1e-3)
    assert d.blocks["src"].state == [sum(k * 1e-3 for k in range(11))]  # copied back


def test_the_figures_of_signals_a_diagram_does_not_record_are_nan_or_zero_in_both_forms():
    rows = run_compiled(no_plant_diagram(), 0.0, 0.01, 1e-3)
    summ = run_compiled(no_plant_diagram(), 0.0, 0.01, 1e-3, record="summary")
    for figures in (summarize(rows), summ.summary):
        assert figures["rows"] == 11 and figures["divergence"] is None
        assert all(math.isnan(figures[key][c]) for key in ("rmse", "max_abs_error")
                   for c in "xyz")
        assert all(math.isnan(figures[key][f"U{i}"]) for key in ("rms_applied", "chattering")
                   for i in range(1, 5))
        assert figures["saturated_steps"] == figures["guarded_steps"] == 0


def test_bad_recording_and_a_block_without_compiled_form_are_refused():
    d = no_plant_diagram()
    with pytest.raises(ValueError, match="record must be one of .*'rows'"):
        run_compiled(d, 0.0, 0.01, 1e-3, record="rows")
    with pytest.raises(ValueError, match="record_every must be an integer >= 1, got 0"):
        run_compiled(d, 0.0, 0.01, 1e-3, record_every=0)
    with pytest.raises(ValueError, match="record_every must be an integer >= 1, got True"):
        run_compiled(d, 0.0, 0.01, 1e-3, record_every=True)
    d.blocks["gain"] = PlainPython()
    d.blocks["gain"].inputs = ("u", "w")
    with pytest.raises(DiagramError, match=r"cannot run block 'gain' \(PlainPython\)"):
        run_compiled(d, 0.0, 0.01, 1e-3)


def test_progress_comes_every_chunk_and_at_the_end():
    calls = []
    cfg = default_config().replace(simulation__stop_time=2.5)
    r = simulate(cfg, "pd", "ideal", fmu_path=fmu_path(), engine="compiled",
                 progress=lambda k, n: calls.append((k, n)))
    ref = simulate(cfg, "pd", "ideal", fmu_path=fmu_path(), engine="compiled")
    assert calls == [(999, 2500), (1999, 2500), (2500, 2500)]
    assert np.array_equal(r.data, ref.data, equal_nan=True)


def test_a_failing_terminate_is_the_runs_error(monkeypatch):
    cfg = default_config().replace(simulation__stop_time=0.1)
    d = build_diagram(cfg, "pd", "ideal", fmu_path())
    plant = d.blocks["plant"]
    real = plant.finish

    def finish():  # fails only when it has an instance to terminate
        running = plant._slave is not None
        real()
        if running:
            raise RuntimeError("the instance would not terminate")

    monkeypatch.setattr(plant, "finish", finish)
    r = run_compiled(d, 0.0, 0.1, 1e-3)
    monkeypatch.undo()
    plant.close()
    assert r.status == "partial" and len(r.time) == 101
    assert r.error["message"] == "while terminating the plant: the instance would not terminate"


def test_a_non_finite_input_at_the_first_step_and_with_decimated_rows():
    cfg = default_config().replace(simulation__stop_time=0.5)
    for every in (1, 5):
        rs = [simulate(cfg, "fuzzy", "ideal", fmu_path=fmu_path(), engine=e,
                       replace={"trajectory": NaNSpiral(Spiral())}, record_every=every)
              for e in ("python", "compiled")]
        assert_same(*rs)
        assert rs[0].status == "partial" and rs[0].error["step"] == 250
        assert np.isnan(rs[1]["U1_applied"][-1]) == (every == 1 or 249 % every == 0)

    first = [simulate(cfg, "fuzzy", "ideal", fmu_path=fmu_path(), engine=e,
                      replace={"trajectory": _nan_from_start()}) for e in ("python", "compiled")]
    assert_same(*first)
    assert first[0].error["step"] == 0 and len(first[0].time) == 0


def nan_spiral(c, s, t):
    """x_ref NaN from the start."""
    return (math.nan,) + (0.0,) * 11


def _nan_from_start():
    class NaNAtZero(LawBlock):
        outputs = Spiral.outputs
        law = staticmethod(nan_spiral)

        def __init__(self):
            self.bind(())
    return NaNAtZero()


def test_the_cache_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("QUADCOSIM_CACHE_DIR", str(tmp_path / "c"))
    assert codegen.cache_dir() == tmp_path / "c"
    monkeypatch.delenv("QUADCOSIM_CACHE_DIR")
    root = Path(codegen.__file__).resolve().parents[2]
    assert codegen.cache_dir() == root / "build" / "compiled"  # the source checkout
    monkeypatch.setattr(codegen.os, "access", lambda path, mode: False)  # a read-only install
    assert codegen.cache_dir() == Path.home() / ".cache" / "quadcosim" / "compiled"


def test_constants_as_numba_takes_them():
    out = numba_value((3, 1.5, array("d", [1.0, 2.0]), b"\x01\x00", [0.5, 0.25]))
    assert out[:2] == (3, 1.5)
    assert out[2].dtype == np.float64 and out[2].tolist() == [1.0, 2.0]
    assert out[3].dtype == np.uint8 and out[3].tolist() == [1, 0]
    assert out[4].tolist() == [0.5, 0.25]
    with pytest.raises(TypeError, match="a law constant must be .*got 'text'"):
        numba_value("text")


def test_without_numba_auto_runs_the_python_master_and_compiled_says_why(monkeypatch):
    d = no_plant_diagram()
    with pytest.raises(ValueError, match="engine must be one of .*'fast'"):
        choose_engine(d, "fast")
    monkeypatch.setitem(sys.modules, "cosim.compiled.engine", None)  # the import fails
    assert choose_engine(d, "auto") == "python"
    with pytest.raises(DiagramError, match="the compiled engine needs numba"):
        choose_engine(d, "compiled")
    with pytest.raises(ValueError, match="engine must be one of .*'fast'"):
        simulate_many([default_config()], engine="fast")


def test_simulate_many_from_configurations_with_progress():
    cfg = default_config().replace(simulation__stop_time=0.2)
    done = []
    rows = simulate_many([cfg, cfg.replace(simulation__seed=4)], "fuzzy", "disturbed",
                         fmu_path=fmu_path(), engine="python",
                         progress=lambda i, n: done.append((i, n)))
    assert done == [(1, 2), (2, 2)]
    assert [r["engine"] for r in rows] == ["python", "python"]
    assert rows[0]["rmse_x"] != rows[1]["rmse_x"]


def test_the_figures_of_a_run_without_the_papers_signals():
    r = SimulationResult(names=["time", "u"], data=np.array([[0.0, 1.0], [0.1, 2.0]]))
    m = r.metrics()  # computed from the rows
    assert m["rows"] == 2 and all(math.isnan(v) for v in m["rmse"].values())
    assert all(math.isnan(v) for v in m["rms_applied"].values())
    assert all(math.isnan(v) for v in m["chattering"].values())
    assert (m["saturated_steps"], m["guarded_steps"], m["divergence"]) == (0, 0, None)
    one = SimulationResult(names=["time", "x", "x_ref"], data=np.array([[0.0, 0.0, 1.0]]))
    assert summarize(one)["chattering"]["U1"] != summarize(one)["chattering"]["U1"]  # NaN
    assert summarize(one)["rmse"]["x"] == 1.0
    empty = SimulationResult(names=["time", "x", "x_ref"], data=np.zeros((0, 3)))
    assert math.isnan(summarize(empty)["rmse"]["x"])
    with_summary = SimulationResult(names=["time"], data=np.zeros((0, 1)),
                                    summary={"rmse": {"x": 0.5, "y": 0.25, "z": 0.0}})
    assert with_summary.rmse() == {"x": 0.5, "y": 0.25, "z": 0.0}


def test_non_finite_input_without_arguments_and_a_trajectory_called():
    assert str(NonFiniteInput()) == "non-finite input"
    s = Spiral()
    assert s(1.25) == s.step(1.25)
