"""The master algorithm on small diagrams of dummy blocks (no FMU needed)."""
import math
import re

import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.master import DiagramError, Schedule, execution_order, run_diagram


class Source:
    inputs = ()
    outputs = ("r",)

    def reset(self):
        pass

    def step(self, t):
        return (math.sin(t),)


class Gain:
    def __init__(self, k, inputs=("e",), outputs=("u",)):
        self.k = k
        self.inputs = inputs
        self.outputs = outputs

    def reset(self):
        pass

    def step(self, t, *u):
        return tuple(self.k * v for v in u)


class Error:
    inputs = ("r", "y")
    outputs = ("e",)

    def reset(self):
        pass

    def step(self, t, r, y):
        return (r - y,)


class Integrator:
    """A 'plant': y' = u, explicit Euler, delayed like the FMU."""

    inputs = ("u",)
    outputs = ("y",)

    def __init__(self, h):
        self.h = h
        self.y = 0.0
        self.started = 0
        self.finished = 0

    def reset(self):
        self.y = 0.0

    def start(self, t0, t1, h):
        self.started += 1
        self.h = h

    def initial_outputs(self):
        return (self.y,)

    def step(self, t, u):
        self.y += self.h * u
        return (self.y,)

    def finish(self):
        self.finished += 1


def loop(h=0.01, k=2.0):
    d = Diagram()
    d.add("src", Source()).add("err", Error()).add("ctl", Gain(k)).add("plant", Integrator(h))
    d.connect("src.r", "err.r")
    d.connect("plant.y", "err.y")
    d.connect("err.e", "ctl.e")
    d.connect("ctl.u", "plant.u")
    return d


def test_order_puts_plant_last_and_sources_first():
    d = loop()
    # declare in a scrambled order: the order must still follow the data flow
    d2 = Diagram()
    for name in ("plant", "ctl", "err", "src"):
        d2.add(name, d.blocks[name])
    d2.connections = list(d.connections)
    assert execution_order(d2) == ["src", "err", "ctl", "plant"]


def test_closed_loop_matches_hand_computed_euler():
    h, k = 0.01, 2.0
    r = run_diagram(loop(h, k), 0.0, 1.0, h)
    assert r.complete and len(r.time) == 101
    y = 0.0
    ys = []
    for i in range(101):
        t = i * h
        ys.append(y)
        y += h * k * (math.sin(t) - y)
    np.testing.assert_array_equal(r["y"], np.array(ys))
    np.testing.assert_array_equal(r["e"], np.sin(r.time) - r["y"])
    np.testing.assert_array_equal(r.time, np.arange(101) * h)


def test_lifecycle_hooks_called_once():
    d = loop()
    run_diagram(d, 0.0, 0.1, 0.01)
    assert d.blocks["plant"].started == 1 and d.blocks["plant"].finished == 1


def test_unconnected_input_is_named():
    d = loop()
    d.connections = [c for c in d.connections if c[1] != "err.y"]
    with pytest.raises(DiagramError, match=r"unconnected input: err\.y"):
        execution_order(d)


def test_doubly_connected_input_is_refused():
    d = loop()
    d.connect("src.r", "err.y")
    with pytest.raises(DiagramError, match="connected twice"):
        execution_order(d)


def test_unknown_port_is_named():
    d = loop()
    d.connect("src.nope", "ctl.e")
    with pytest.raises(DiagramError, match="no output 'nope'"):
        execution_order(d)


def test_algebraic_loop_is_refused_with_its_ports():
    d = Diagram(plant=None)
    d.add("a", Gain(1.0, inputs=("i",), outputs=("o",)))
    d.add("b", Gain(1.0, inputs=("i",), outputs=("o",)))
    d.connect("a.o", "b.i")
    d.connect("b.o", "a.i")
    with pytest.raises(DiagramError, match=r"algebraic loop.*a\.o -> b\.i.*b\.o -> a\.i|"
                                           r"algebraic loop.*b\.o -> a\.i.*a\.o -> b\.i"):
        execution_order(d)


def test_loop_through_the_plant_is_fine():
    assert execution_order(loop())[-1] == "plant"


def test_replace_block_keeps_ports():
    d = loop()
    d.replace("ctl", Gain(3.0))
    r = run_diagram(d, 0.0, 0.1, 0.01)
    assert r.complete
    with pytest.raises(ValueError, match="same ports"):
        d.replace("ctl", Gain(3.0, inputs=("x",)))


def test_multirate_block_holds_its_output():
    d = loop()
    d.rates["ctl"] = 5
    r = run_diagram(d, 0.0, 0.2, 0.01)
    u = r["u"]
    for k in range(len(u)):
        assert u[k] == u[k - k % 5]


def test_block_error_gives_partial_result():
    class Boom(Gain):
        def step(self, t, *u):
            if t >= 0.5:
                raise RuntimeError("boom")
            return super().step(t, *u)

    d = loop()
    d.replace("ctl", Boom(2.0))
    r = run_diagram(d, 0.0, 1.0, 0.01)
    assert r.status == "partial"
    assert r.error["message"] == "boom"
    assert r.error["time"] == pytest.approx(0.5)
    assert len(r.time) == 50 and r.time[-1] == pytest.approx(0.49)
    assert d.blocks["plant"].finished == 1


def test_lead_columns_are_shifted():
    d = loop()
    d.lead = {"plant.y"}
    r = run_diagram(d, 0.0, 0.1, 0.01)
    r0 = run_diagram(loop(), 0.0, 0.1, 0.01)
    np.testing.assert_array_equal(r["y"][:-1], r0["y"][1:])
    # the last row starts no interval: nothing was applied after it
    assert math.isnan(r["y"][-1]) and np.all(np.isfinite(r["y"][:-1]))
    assert np.all(np.isfinite(np.delete(r.data, r.names.index("y"), axis=1)))


def test_lead_column_of_a_partial_run_ends_with_nan():
    class Failing(Integrator):
        def step(self, t, u):
            if t >= 0.05 - 1e-12:
                raise RuntimeError("plant failed")
            return super().step(t, u)

    d = loop()
    d.blocks["plant"] = Failing(0.01)
    d.lead = {"plant.y"}
    r = run_diagram(d, 0.0, 0.1, 0.01)
    r0 = run_diagram(loop(), 0.0, 0.1, 0.01)
    assert r.status == "partial" and len(r.time) == 6
    np.testing.assert_array_equal(r["y"][:-1], r0["y"][1:6])
    assert math.isnan(r["y"][-1])


def test_recorder_last_lead_row_is_nan_and_rmse_unaffected():
    from cosim.recorder import Recorder
    rec = Recorder(["x", "x_ref", "y", "y_ref", "z", "z_ref", "U1_applied"], 3)
    rec.buf[:, :] = [[0.0, 1, 1.5, 2, 2, 3, 3, 10.0],
                     [0.1, 1, 1.5, 2, 2, 3, 3, 11.0],
                     [0.2, 1, 1.5, 2, 2, 3, 3, 12.0]]
    r = rec.result(3, [7])
    assert r["U1_applied"][:2].tolist() == [11.0, 12.0] and math.isnan(r["U1_applied"][2])
    assert r.rmse() == {"x": 0.5, "y": 0.0, "z": 0.0}
    one = Recorder(["U1_applied"], 1)
    one.buf[0] = [0.0, 5.0]
    assert math.isnan(one.result(1, [1])["U1_applied"][0])


def test_schedule_slices_are_contiguous():
    schedule = Schedule(loop())
    assert schedule.names[0] == "time"
    assert sorted(schedule.slices.values()) == [(1, 2), (2, 3), (3, 4), (4, 5)]


def test_wrong_number_of_outputs_is_named():
    class Short(Gain):
        outputs = ("u",)

        def step(self, t, *u):
            return ()

    d = loop()
    d.blocks["ctl"] = Short(1.0)
    r = run_diagram(d, 0.0, 0.1, 0.01)
    assert r.status == "partial" and "block 'ctl' returned 0 values for its 1 outputs" in r.error["message"]
    assert r.error["type"] == "DiagramError"


class ChangesOutputs(Gain):
    """Returns the declared number of values until ``t_bad``, then ``bad``."""

    def __init__(self, t_bad, bad):
        super().__init__(1.0)
        self.t_bad = t_bad
        self.bad = bad

    def step(self, t, e):
        return self.bad if t >= self.t_bad - 1e-12 else (e,)


@pytest.mark.parametrize("bad, detail", [((1.0, 2.0), "too many values"), ((), "not enough"),
                                         (1.0, "non-iterable")])
@pytest.mark.parametrize("t_bad", [0.05, 0.25])  # in the first chunk of 1000 steps / a later one
def test_block_changing_its_number_of_outputs_mid_run_is_named(bad, detail, t_bad):
    """After the checked first step the loop does not count outputs; a wrong
    count then fails the unpacking, which becomes a DiagramError naming the block."""
    d = loop()
    d.blocks["ctl"] = ChangesOutputs(t_bad, bad)
    r = run_diagram(d, 0.0, 0.3, 0.001, chunk=100)
    assert r.status == "partial" and r.error["type"] == "DiagramError", r.error
    assert re.fullmatch(r"block 'ctl' changed its number of outputs during the run "
                        rf"\(.*{detail}.*\)", r.error["message"]), r.error["message"]
    assert r.error["time"] == pytest.approx(t_bad)
    assert len(r.time) == round(t_bad / 0.001)  # rows up to the failing step kept
    assert np.all(np.isfinite(r["u"]))


def test_unpack_error_inside_a_block_is_not_blamed_on_the_diagram():
    """A block's own unpacking error (innermost frame inside the block) keeps its type."""
    class Buggy(Gain):
        def step(self, t, e):
            if t >= 0.05 - 1e-12:
                a, b = (e,)  # the block's own bug
            return (e,)

    d = loop()
    d.blocks["ctl"] = Buggy(1.0)
    r = run_diagram(d, 0.0, 0.1, 0.001)
    assert r.status == "partial" and r.error["type"] == "ValueError", r.error
    assert "not enough values to unpack" in r.error["message"]
    assert "changed its number of outputs" not in r.error["message"]


def test_progress_is_reported_per_chunk():
    seen = []
    run_diagram(loop(), 0.0, 1.0, 0.001, progress=lambda k, n: seen.append((k, n)), chunk=250)
    assert seen[-1] == (1000, 1000) and len(seen) == 5


from hypothesis import given, settings, strategies as st


class Sum:
    def __init__(self, n_in, c):
        self.inputs = tuple(f"i{j}" for j in range(n_in))
        self.outputs = ("o",)
        self.c = c

    def reset(self):
        pass

    def step(self, t, *u):
        return (self.c + 0.5 * sum(u),)


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 9).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.lists(st.integers(0, n - 1), max_size=3), min_size=n, max_size=n),
    st.permutations(range(n)))))
def test_random_dags_order_and_results_do_not_depend_on_declaration(case):
    n, parents, perm = case
    # block j may only read blocks < j (a DAG), plus the plant
    parents = [sorted({p for p in ps if p < j}) for j, ps in enumerate(parents)]

    def build(order):
        d = Diagram()
        for j in order:
            d.add(f"b{j}", Sum(len(parents[j]) + 1, float(j)))
        d.add("plant", Integrator(0.01))
        for j in order:
            for m, p in enumerate(parents[j]):
                d.connect(f"b{p}.o", f"b{j}.i{m}")
            d.connect("plant.y", f"b{j}.i{len(parents[j])}")
        d.connect(f"b{n - 1}.o", "plant.u")
        return d

    d1, d2 = build(range(n)), build(perm)
    order = execution_order(d2)
    pos = {b: i for i, b in enumerate(order)}
    for j in range(n):
        for p in parents[j]:
            assert pos[f"b{p}"] < pos[f"b{j}"]
    assert order[-1] == "plant"
    r1 = run_diagram(d1, 0.0, 0.05, 0.01)
    r2 = run_diagram(d2, 0.0, 0.05, 0.01)
    for j in range(n):
        assert np.array_equal(r1[f"b{j}.o"], r2[f"b{j}.o"])
