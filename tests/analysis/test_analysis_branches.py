"""The linearisation's branches that test_linearize.py does not reach
(coverage: docs/coverage.md): the loop algorithms' edge cases on small loops
with known answers, the analytic plant against the FMU's, bad FMUs, bad runs."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest

from cosim.analysis.describing_functions import frequency_response
from cosim.analysis.linear_controllers import block_jacobian
from cosim.analysis.linear_loops import LinearLoop
from cosim.analysis.linear_plant import (ModelExchangePlant, analytic_linearization, hover_point,
                                         linearize_plant)
from cosim.analysis.linearize import operating_point_from_run
from cosim.analysis.report import _fmt, pole_str, validate_report
from controllers.fuzzy import FixedGains


def scalar_loop(a: float, k: float) -> LinearLoop:
    """x' = a x + u, u = k x: closed-loop pole a + k, sampled pole e^(aT) + (e^(aT) - 1) k / a."""
    return LinearLoop(name="scalar", states=("x",), inputs=("u",), A=np.array([[a]]),
                      B=np.array([[1.0]]), Mx=np.array([[k]]))


def test_gain_margins_of_loops_with_known_edges():
    assert scalar_loop(1.0, 1.0).gain_margin_by_scaling() == {"upper": 0.0, "lower": math.inf}
    m = scalar_loop(1.0, -2.0).gain_margin_by_scaling()  # stable for k scaled above 1/2
    assert m["lower"] == pytest.approx(0.5, rel=1e-9) and m["upper"] == math.inf


def test_sampling_limits_of_loops_with_known_answers():
    assert scalar_loop(1.0, 1.0).max_stable_step() == 0.0  # unstable at any step
    assert scalar_loop(-1.0, 0.0).max_stable_step() == math.inf  # stable at every step
    # an extra step of delay adds the (nilpotent) delay chain: the poles of the
    # open loop stay, the spectral radius is e^-T
    T = 0.1
    assert scalar_loop(-1.0, 0.0).discrete_matrix(T, extra_delay=2).shape == (3, 3)
    assert scalar_loop(-1.0, 0.0).spectral_radius(T, extra_delay=2) == pytest.approx(math.exp(-T))


def test_loop_transfer_is_for_siso_loops_and_a_static_system_has_its_gain():
    mimo = LinearLoop(name="mimo", states=("x",), inputs=("u", "v"), A=np.array([[-1.0]]),
                      B=np.array([[1.0, 1.0]]), Mx=np.zeros((2, 1)))
    with pytest.raises(ValueError, match="mimo: loop transfer only for SISO inner loops"):
        mimo.loop_transfer()
    static = control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[2.0]])
    assert np.all(frequency_response(static, [1j, 10j]) == 2.0)


def test_block_jacobian_names_missing_inputs():
    with pytest.raises(ValueError, match=r"FixedGains: no value for inputs \['pos', 'vel'\]"):
        block_jacobian(FixedGains(0.1, 0.15), {"ref": 0.0, "ref_dot": 0.0})


def test_analytic_model_equals_the_fmus_linearisation_at_hover():
    """Eq. (4) and its Jacobian (linear_plant) against the FMU through Model
    Exchange and directional derivatives, with a parameter changed."""
    fmu_lin = linearize_plant(parameters={"m": 1.6})
    p = fmu_lin.parameters
    assert p["m"] == 1.6
    ref = analytic_linearization(p, hover_point(p))
    for name in ("A", "B", "C", "D"):
        np.testing.assert_allclose(getattr(fmu_lin, name), getattr(ref, name), rtol=1e-9,
                                   atol=1e-9, err_msg=name)
    np.testing.assert_allclose(fmu_lin.x_dot, ref.x_dot, atol=1e-12)
    assert np.abs(ref.x_dot).max() < 1e-12  # hover: at rest
    np.testing.assert_allclose(fmu_lin.y, ref.y, rtol=1e-12, atol=1e-12)
    assert analytic_linearization(p).point.omega == pytest.approx(hover_point(p).omega)


@pytest.fixture(scope="module")
def fmu_path():
    from fmu import build_fmu
    return build_fmu()


def test_model_exchange_plant_refuses_what_it_cannot_linearise(fmu_path, monkeypatch, tmp_path):
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where the FMU is extracted
    with pytest.raises(ValueError, match=r"unknown FMU parameters: \['mass'\]"):
        ModelExchangePlant(fmu_path, {"mass": 1.6})
    assert list(tmp_path.iterdir()) == []  # a refusal leaves no extracted FMU behind
    import fmpy

    import cosim.fmi.archive as archive
    md = fmpy.read_model_description(str(fmu_path))
    monkeypatch.setattr(archive, "read_model_description", lambda path: md)
    me, md.modelExchange = md.modelExchange, None
    with pytest.raises(ValueError, match="has no ModelExchange interface"):
        ModelExchangePlant(fmu_path)
    md.modelExchange = me
    derivatives, md.derivatives = md.derivatives, md.derivatives[:-1]
    with pytest.raises(ValueError, match="FMU states .* differ from"):
        ModelExchangePlant(fmu_path)
    md.derivatives = derivatives
    md.modelVariables = [v for v in md.modelVariables if v.name != "U4"]
    with pytest.raises(ValueError, match=r"variables missing: \['U4'\]"):
        ModelExchangePlant(fmu_path)
    assert list(tmp_path.iterdir()) == []


def test_closing_frees_the_instance_even_if_terminate_fails(fmu_path):
    plant = ModelExchangePlant(fmu_path)

    def fails():
        raise RuntimeError("terminate failed")

    plant.fmu.terminate = fails
    plant.close()
    assert plant.fmu is None


def test_a_payload_on_an_fmu_without_the_payload_input_is_refused():
    from dataclasses import replace

    from tests.baseline_fmu import baseline_fmu
    with ModelExchangePlant(baseline_fmu()) as plant:  # the FMU before m_payload
        point = hover_point(plant.parameters)
        assert plant.linearize(point).A.shape == (12, 12)
        with pytest.raises(ValueError, match=r"Quadcopter.fmu has no payload input m_payload"):
            plant.linearize(replace(point, m_payload=0.3))


def write_run(path, columns: dict) -> None:
    """A CSV as ``quadcosim run`` writes it (``name [unit]`` headers)."""
    from cosim.signals import unit_of
    names = list(columns)
    rows = np.column_stack([columns[n] for n in names]) if names else np.zeros((0, 0))
    path.write_text(",".join(f"{n} [{unit_of(n)}]" for n in names) + "\n"
                    + "".join(",".join(map(str, r)) + "\n" for r in rows))


STATES = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "phi_dot", "theta_dot", "psi_dot")


def test_a_recorded_run_without_what_the_operating_point_needs(tmp_path):
    full = {"time": [0.0, 0.001], **{s: [0.0, 0.0] for s in STATES},
            **{f"Omega{i}": [495.0, 495.0] for i in range(1, 5)}}
    cases = [({k: v for k, v in full.items() if k != "time"}, "no 'time' column"),
             ({k: v for k, v in full.items() if not k.startswith("Omega")}, "no Omega1..Omega4 columns")]
    for columns, message in cases:
        write_run(tmp_path / "r.csv", columns)
        with pytest.raises(ValueError, match=message):
            operating_point_from_run(tmp_path / "r.csv", 0.0, {})
    write_run(tmp_path / "empty.csv", {k: [] for k in full})  # a run stopped at its start
    with pytest.raises(ValueError, match="empty.csv: a header and no rows"):
        operating_point_from_run(tmp_path / "empty.csv", 0.0, {})
    columns = {k: np.array([]) for k in full}  # the same, given as columns already read
    with pytest.raises(ValueError, match="given.csv: no rows"):
        operating_point_from_run("given.csv", 0.0, {}, data=columns)
    from cosim.commands.cli import main  # was an IndexError traceback from read_csv
    assert main(["linearize", "--run", str(tmp_path / "empty.csv"), "--out",
                 str(tmp_path / "out")]) == 2
    write_run(tmp_path / "r.csv", full)
    with pytest.raises(ValueError, match="--time must be finite, got -inf"):
        operating_point_from_run(tmp_path / "r.csv", -math.inf, {})


def test_report_formatting_and_validation_of_what_is_not_a_report():
    assert (_fmt(math.nan), _fmt(3), _fmt(None), _fmt(math.inf)) == ("n/a", "3", "—", "∞")
    assert pole_str((-1.5, 2.0)) == "-1.5 + 2j" and pole_str((-1.5, -2.0)) == "-1.5 - 2j"
    assert validate_report([]) == ["document is an object"]
    problems = validate_report({"inner_loops": {"roll": {"poles": [[None, 0.0]]}},
                                "plant": {"states": ["x"] * 12, "inputs": ["u"], "A": [["a"] * 12] * 12}})
    assert "inner_loops.roll.poles: [re, im] pairs" in problems and "inner_loops.pitch" in problems
    assert "plant.A: n x n list of rows" in problems and "plant.states: 12 names" not in problems

