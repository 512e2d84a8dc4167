"""The engine's checks that the other tests do not reach: the diagram, the master,
the plant block, the recorded result, ``simulate``, the source blocks.

Each bad argument gives an error naming it (coverage: docs/coverage.md).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import cosim
from cosim import default_config, simulate
from cosim.diagram import Diagram
from cosim.master import DiagramError, run_diagram
from cosim.fmi.instance import FMUError
from cosim.plant import FMUPlant
from cosim.recorder import SimulationResult
from cosim.simulation import as_config, divergence
from cosim.sources.disturbances import Disturbance
from cosim.sources.noise import MeasurementNoise
from cosim.sources.trajectories import make_trajectory
from tests.cosim.test_master import Gain, Integrator, Source, loop


def test_diagram_refuses_bad_blocks_ports_and_names():
    d = Diagram().add("src", Source())
    with pytest.raises(ValueError, match="block 'src' is already in the diagram"):
        d.add("src", Source())
    with pytest.raises(ValueError, match="block names must be non-empty and contain no '.', got 'a.b'"):
        d.add("a.b", Source())
    with pytest.raises(TypeError, match=r"block 'x' \(object\) has no 'inputs'"):
        d.add("x", object())
    with pytest.raises(ValueError, match="rate of block 'g' must be an integer >= 1, got 0"):
        d.add("g", Gain(1.0), rate=0)
    with pytest.raises(ValueError, match="a port is written 'block.port', got 'src'"):
        d.connect("src", "g.e")
    with pytest.raises(KeyError, match=r"no block 'nope' in the diagram \(blocks: src\)"):
        d.replace("nope", Source())
    d.add("a", Gain(1.0, outputs=("r_out",))).aliases["a.r_out"] = "r"
    with pytest.raises(ValueError, match=r"recorded column names are not unique: \['r'\]"):
        d.column_names()


def test_master_refuses_unknown_blocks_and_inputs_and_a_missing_plant():
    d = loop()
    d.connect("ghost.r", "err.r")
    with pytest.raises(DiagramError, match="connection ghost.r -> err.r: no block 'ghost'"):
        run_diagram(d, 0.0, 0.1, 0.01)
    d = loop()
    d.connections[0] = ("src.r", "err.q")
    with pytest.raises(DiagramError, match="block 'err' has no input 'q' \\(inputs: r, y\\)"):
        run_diagram(d, 0.0, 0.1, 0.01)
    d = loop()
    d.plant = "fmu"
    with pytest.raises(DiagramError, match="the plant 'fmu' is not a block of the diagram"):
        run_diagram(d, 0.0, 0.1, 0.01)
    with pytest.raises(ValueError, match="step must be > 0, got 0.0"):
        run_diagram(loop(), 0.0, 0.1, 0.0)
    with pytest.raises(ValueError, match="stop_time 0.0 must be after start_time 0.1"):
        run_diagram(loop(), 0.1, 0.0, 0.01)


def test_a_block_returning_no_sequence_is_named_on_the_first_step():
    class Scalar(Gain):
        def step(self, t, e):
            return 1.0

    d = loop()
    d.blocks["ctl"] = Scalar(1.0)
    r = run_diagram(d, 0.0, 0.1, 0.01)
    assert r.status == "partial"
    assert r.error["message"] == "block 'ctl' returned float, not a sequence of 1 outputs"


def test_a_plant_failing_to_terminate_is_reported():
    class Stubborn(Integrator):
        def finish(self):
            raise RuntimeError("cannot free")

    d = loop()
    d.blocks["plant"] = Stubborn(0.01)
    r = run_diagram(d, 0.0, 0.1, 0.01)
    assert r.status == "partial" and len(r.time) == 11
    assert r.error["message"] == "while terminating the plant: cannot free"


@pytest.fixture(scope="module")
def fmu_path():
    from fmu import build_fmu
    return build_fmu()


def test_plant_block_refuses_a_missing_or_foreign_fmu(tmp_path, fmu_path):
    import re
    import zipfile

    from cosim.fmi.archive import FMULoadError
    with pytest.raises(FileNotFoundError, match="no FMU at"):
        FMUPlant(tmp_path / "none.fmu")
    me_only = tmp_path / "me_only.fmu"  # the model description without <CoSimulation>
    with zipfile.ZipFile(fmu_path) as zin, zipfile.ZipFile(me_only, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = re.sub(rb"<CoSimulation .*?</CoSimulation>\s*", b"", data, flags=re.S)
            zout.writestr(info.filename, data)
    with pytest.raises(FMULoadError, match="me_only.fmu: has no co-simulation interface"):
        FMUPlant(me_only)
    with pytest.raises(RuntimeError, match="the FMU is not running"):
        FMUPlant(fmu_path).get(["m"])


@pytest.mark.parametrize("which", [3, 4], ids=["fmi2DoStep", "fmi2GetReal"])
def test_plant_block_names_a_failing_step_call(fmu_path, which):
    """A real FMU never fails these two after a good fmi2SetReal; a stand-in
    function returning fmi2Error shows what the block reports."""
    p = FMUPlant(fmu_path)
    p.start(0.0, 1.0, 1e-3)
    fails = list(p._per_step)
    fails[which] = lambda *args: 3
    p._per_step = tuple(fails)
    name = "fmi2DoStep" if which == 3 else "fmi2GetReal"
    with pytest.raises(FMUError, match=f"^{name} returned Error at t = 0 s") as info:
        p.step(0.0, *([495.0] * 4 + [0.0] * (len(p.inputs) - 4)))  # rotors, then 0s
    assert info.value.time == 0.0
    p.close()


def test_result_names_a_missing_signal_and_gives_units_and_arrays():
    r = SimulationResult(names=["time", "x", "x_ref"], data=np.zeros((3, 3)))
    with pytest.raises(KeyError, match=r"no signal 'y' \(signals: time, x, x_ref\)"):
        r["y"]
    assert r.units() == ["s", "m", "m"]
    assert set(r.to_dict()) == {"time", "x", "x_ref"}
    assert divergence(SimulationResult(names=["time"], data=np.zeros((0, 1))), 10.0) is None


def test_simulate_takes_a_file_a_table_or_nothing_and_raises_a_partial_run(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[simulation]\nstop_time = 0.01\n")
    assert as_config(p).stop_time == 0.01 and as_config(str(p)).source == str(p)
    assert as_config({"simulation": {"stop_time": 0.02}}).stop_time == 0.02
    assert as_config(None).stop_time == 30.0
    cfg = default_config().replace(simulation__stop_time=0.1)
    cfg.data["plant"]["h_internal"] = -1.0  # past the validation: the FMU refuses it
    with pytest.raises(RuntimeError, match=r"pd/ideal stopped at t = 0 s: .*h_internal"):
        simulate(cfg, "pd", "ideal", raise_on_error=True)


def test_the_package_lists_its_lazy_names():
    assert {"simulate", "FMUPlant", "Disturbance", "make_trajectory"} <= set(dir(cosim))
    with pytest.raises(AttributeError, match="module 'cosim' has no attribute 'nothing'"):
        cosim.nothing


@pytest.mark.parametrize("make, message", [
    (lambda: Disturbance(noise_fraction=-0.1), "noise_fraction must be >= 0, got -0.1"),
    (lambda: Disturbance(hold_time=0.0), "hold_time must be > 0, got 0.0"),
    (lambda: Disturbance(duration=math.inf), "duration must be > 0, got inf"),
    (lambda: MeasurementNoise(hold_time=-1.0), "hold_time must be > 0, got -1.0"),
    (lambda: MeasurementNoise(seed=-1), "seed must be a non-negative integer, got -1"),
    (lambda: make_trajectory("hover", position=(0.0, math.nan, 1.0)), "position must be finite, got nan"),
    (lambda: make_trajectory("square", waypoints=[]), "waypoints must be a non-empty list of \\[x, y, z\\]"),
    (lambda: make_trajectory("square", start=(0.0, 0.0)), "start must be \\[x, y, z\\], got \\(0.0, 0.0\\)"),
])
def test_source_blocks_refuse_bad_parameters(make, message):
    with pytest.raises(ValueError, match=message):
        make()




# ---- the master's bookkeeping that mutation testing found unchecked ---------------

class Started(Integrator):
    """The integrator starting at y0 (its initial outputs are what the master shows)."""

    def __init__(self, h, y0):
        super().__init__(h)
        self.y0 = y0

    def reset(self):
        self.y = self.y0


def test_the_plants_initial_outputs_are_the_first_row_and_the_first_inputs():
    d = loop(h=0.01, k=2.0)
    d.blocks["plant"] = Started(0.01, 2.0)
    r = run_diagram(d, 0.0, 0.02, 0.01)
    assert r["y"][0] == 2.0 and r["e"][0] == math.sin(0.0) - 2.0
    assert r["y"][1] == 2.0 + 0.01 * 2.0 * r["e"][0]


def test_a_plant_without_initial_outputs_starts_at_zero():
    class Bare:
        inputs, outputs = ("u",), ("y",)

        def reset(self):
            pass

        def step(self, t, u):
            return (7.0,)

    d = loop()
    d.blocks["plant"] = Bare()
    r = run_diagram(d, 0.0, 0.02, 0.01)
    assert list(r["y"]) == [0.0, 7.0, 7.0]


def test_a_run_from_a_later_start_time_and_its_meta():
    r = run_diagram(loop(h=0.01), 1.0, 1.05, 0.01, meta={"label": "x"})
    assert len(r.time) == 6 and r.time[0] == 1.0 and r.time[-1] == pytest.approx(1.05)
    assert r["r"][0] == math.sin(1.0)
    m = r.meta
    assert (m["label"], m["start_time"], m["stop_time"], m["step"], m["n_steps"], m["rows"]) == (
        "x", 1.0, 1.05, 0.01, 5, 6)
    assert m["order"] == ["src", "err", "ctl", "plant"] and 0.0 < m["wall_time"] < 60.0


def test_a_plant_refusing_to_start_gives_an_empty_partial_result_with_its_log():
    class Refuses(Integrator):
        def start(self, t0, t1, h):
            error = RuntimeError("fmi2EnterInitializationMode returned Error")
            error.messages = ["[Error] m = -1 must be > 0"]
            raise error

    d = loop()
    plant = d.blocks["plant"] = Refuses(0.01)
    r = run_diagram(d, 0.5, 0.6, 0.01)
    assert r.status == "partial" and len(r.time) == 0 and plant.finished == 0
    assert r.error == {"time": 0.5, "step": 0, "type": "RuntimeError",
                       "message": "fmi2EnterInitializationMode returned Error",
                       "fmu_log": ["[Error] m = -1 must be > 0"]}
    assert r.meta["rows"] == 0


def test_a_failing_step_reports_its_time_step_and_rows():
    class FailsLate(Gain):
        def step(self, t, e):
            if t >= 0.025 - 1e-12:
                raise ArithmeticError("no")
            return (e,)

    d = loop()
    d.blocks["ctl"] = FailsLate(1.0)
    r = run_diagram(d, 0.0, 0.1, 0.005, chunk=2)
    assert (r.error["time"], r.error["step"], r.error["type"]) == (pytest.approx(0.025), 5,
                                                                  "ArithmeticError")
    assert len(r.time) == 5 and r.meta["rows"] == 5


@pytest.mark.parametrize("stop, calls", [(0.05, [(0, 5), (2, 5), (4, 5), (5, 5)]),
                                         (0.06, [(0, 6), (2, 6), (4, 6), (6, 6)])])
def test_progress_after_each_chunk_and_once_at_the_end(stop, calls):
    got = []
    run_diagram(loop(), 0.0, stop, 0.01, progress=lambda k, n: got.append((k, n)), chunk=2)
    assert got == calls
