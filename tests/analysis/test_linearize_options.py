"""The linearisation with the plant options (rotor lag, Newton-Euler): the
FMU's A and B at hover against an independent model's complex-step Jacobian
and finite differences, the inner loops' poles against the closed-form
characteristic polynomials with the lag (and the rotors' reaction torque on
yaw), their margins against a direct frequency sweep, an operating point
from a realistic run, and the command with ``--scenario``."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.analysis.linear_controllers import linearize_controllers
from cosim.analysis.linear_loops import INNER_LOOPS, generalized_plant, inner_loop
from cosim.analysis.linear_plant import LAGS, ModelExchangePlant, analytic_jacobian, hover_point, reference_jacobian
from cosim.signals import STATES
from cosim.analysis.linearize import analyse, controller_blocks_for, operating_point_from_run
from cosim.analysis.report import _public, validate_report
from cosim.commands import cli
from cosim.config import default_config
from cosim.scenario import plant_parameters
from cosim.results.files import _jsonable
from tests.fmu_helpers import fmu_path

TAU = 0.02
OPTIONS = {"lag": {"tau_motor": TAU}, "newton_euler": {"newton_euler": 1.0},
           "both": {"tau_motor": TAU, "newton_euler": 1.0, "drag_x": 0.16, "drag_y": 0.16}}


def linearized(options, point=None):
    with ModelExchangePlant(fmu_path(), parameters=options) as mp:
        pt = point or hover_point(mp.parameters, psi=0.5)
        return mp.linearize(pt), mp.parameters


@pytest.fixture(scope="module", params=sorted(OPTIONS))
def option_lin(request):
    return request.param, *linearized(OPTIONS[request.param])


def test_A_and_B_at_hover_equal_the_independent_model(option_lin):
    name, lin, p = option_lin
    assert lin.states == (STATES + LAGS if "tau_motor" in OPTIONS[name] else STATES)
    A, B = reference_jacobian(p, lin.point.full_state(p), lin.point.omega, lin.point.dU)
    np.testing.assert_allclose(lin.A, A, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(lin.B, B, rtol=1e-9, atol=1e-9)
    assert lin.max_fd_deviation < 1e-6
    assert np.max(np.abs(lin.x_dot)) < 1e-10  # hover is an equilibrium with the options too


def test_the_independent_model_is_eq4_without_the_options():
    """The reference used with the options reduces to the analytic eq. (4)."""
    with ModelExchangePlant(fmu_path()) as mp:
        p = mp.parameters
    rng = np.random.default_rng(2)
    x = rng.uniform(-0.5, 0.5, 12)
    omega = rng.uniform(300, 700, 4)
    A, B = reference_jacobian(p, x, omega)
    A4, B4, _ = analytic_jacobian(p, x, omega)
    np.testing.assert_allclose(A, A4, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(B, B4, rtol=1e-12, atol=1e-12)


def test_newton_euler_away_from_hover_matches_the_independent_model():
    options = {"newton_euler": 1.0, "tau_motor": 0.03, "Jr": 3e-4, "Iy": 0.0017, "Iz": 0.004}
    rng = np.random.default_rng(4)
    x = rng.uniform(-0.6, 0.6, 12)
    omega = rng.uniform(300, 700, 4)
    from cosim.analysis.linear_plant import OperatingPoint
    point = OperatingPoint(x=x, omega=omega, rotor=rng.uniform(300, 700, 4), label="random")
    lin, p = linearized(options, point)
    A, B = reference_jacobian(p, point.full_state(p), omega, point.dU)
    np.testing.assert_allclose(lin.A, A, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(lin.B, B, rtol=1e-9, atol=1e-9)


def gains(blocks, name):
    """(k1, k2) of the loop's linear-region law U = -I (k1 x + k2 x'): the SMC
    design's s^2 + k2 s + k1 with poles at -c and -(1 + K) (-c_z, -(K + eta))."""
    smc, hs = blocks["attitude_smc"], blocks["thrust_hsmc"]
    c, K = {"roll": (smc.c_phi, 1 + smc.K_phi), "pitch": (smc.c_theta, 1 + smc.K_theta),
            "yaw": (smc.c_psi, 1 + smc.K_psi), "altitude": (hs.c_z, hs.K + hs.eta)}[name]
    return c * K, c + K


@pytest.mark.parametrize("name", list(INNER_LOOPS))
def test_inner_loop_poles_with_the_lag_are_the_roots_of_the_lagged_polynomial(name):
    """With a first-order actuator: tau s^3 + s^2 + k2 s + k1 (eq. 4); with
    Newton-Euler the rotors' reaction torque Jr spin' adds on yaw a direct
    part g tau = Jr / (2 Cd Omega0) of the command: tau s^3 + (1 + g tau k2) s^2
    + (k2 + g tau k1) s + k1."""
    blocks = controller_blocks_for(default_config(), "fuzzy")
    k1, k2 = gains(blocks, name)
    for options in (OPTIONS["lag"], OPTIONS["both"]):
        lin, p = linearized(options)
        loop = inner_loop(name, lin, linearize_controllers(blocks, lin.point))
        assert loop.states[-1] == f"{INNER_LOOPS[name][1]}_lag"
        g_tau = 0.0
        if options.get("newton_euler") and name == "yaw":
            g_tau = p["Jr"] / (2 * p["Cd"] * lin.point.omega[0])
        expected = np.sort(np.roots([TAU, 1 + g_tau * k2, k2 + g_tau * k1, k1]).real)
        np.testing.assert_allclose(np.sort(loop.poles().real), expected, rtol=1e-6)
        assert np.all(np.abs(loop.poles().imag) < 1e-9)


def test_the_lag_costs_phase_margin_as_a_direct_sweep_says():
    """Roll loop L(jw) = (k2 jw + k1) / ((jw)^2 (tau jw + 1)): the phase
    margin at |L| = 1, found here on a dense grid, against the report's."""
    blocks = controller_blocks_for(default_config(), "fuzzy")
    k1, k2 = gains(blocks, "roll")
    w = np.geomspace(0.1, 100.0, 200001)
    jw = 1j * w
    L = (k2 * jw + k1) / (jw ** 2 * (TAU * jw + 1))
    i = np.argmin(np.abs(np.abs(L) - 1.0))
    pm = 180.0 + math.degrees(np.angle(L[i]))
    report = analyse(default_config().replace(scenarios__realistic__plant={"newton_euler": 0.0}),
                     fmu_path=fmu_path(), grid_n=2, extended_n=2, compute_sampling=False,
                     scenario="realistic")
    roll = report["inner_loops"]["roll"]
    assert roll["margins"]["phase_deg"] == pytest.approx(pm, abs=0.01)
    assert roll["margins"]["gain_crossover_rad_s"] == pytest.approx(w[i], rel=1e-3)
    # without the lag the margin is larger (78 degrees, docs/linearization.md)
    ideal = analyse(default_config(), fmu_path=fmu_path(), grid_n=2, extended_n=2,
                    compute_sampling=False)
    assert ideal["inner_loops"]["roll"]["margins"]["phase_deg"] > pm + 3.0


def test_generalized_coordinates_give_the_lag_its_own_first_order_dynamics():
    lin, p = linearized(OPTIONS["lag"])
    blocks = controller_blocks_for(default_config(), "fuzzy")
    gp = generalized_plant(lin, linearize_controllers(blocks, lin.point))
    n = len(STATES)
    np.testing.assert_allclose(gp.A[n:, n:], -np.eye(4) / TAU, atol=1e-9)
    np.testing.assert_allclose(gp.B[n:], np.eye(4) / TAU, atol=1e-9)
    np.testing.assert_allclose(gp.B[:n], 0.0, atol=1e-12)  # eq. 4: U acts through the lag only


def test_report_of_the_realistic_scenario(tmp_path):
    out = tmp_path / "lin"
    assert cli.main(["linearize", "--scenario", "realistic", "--grid", "3", "--no-plots",
                     "--out", str(out)]) == 0  # its figures: compare's (tests/commands)
    data = json.loads((out / "linearization.json").read_text())
    assert validate_report(data) == []
    assert data["scenario"] == "realistic"
    assert data["plant"]["states"] == list(STATES + LAGS)
    assert data["plant"]["parameters"]["tau_motor"] == 0.02
    assert data["plant"]["checks"]["max_abs_deviation_analytic_A"] < 1e-9
    assert len(data["inner_loops"]["roll"]["poles"]) == 3
    text = (out / "linearization.md").read_text()
    assert "Scenario `realistic`: tau_motor = 0.02 s, Newton-Euler rigid body" in text


def test_operating_point_from_a_realistic_run_takes_the_actual_rotor_speeds(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[simulation]\nstop_time = 0.5\n")
    out = tmp_path / "run"
    assert cli.main(["run", "--preset", "fuzzy", "--scenario", "realistic", "--config", str(cfg),
                     "--out", str(out), "--no-plots"]) == 0
    run = out / "fuzzy-realistic.parquet"
    point, _ = operating_point_from_run(run, 0.02, {})
    from cosim.results import read_run
    data = read_run(run)
    k = int(np.argmin(np.abs(data["time"] - 0.02)))
    assert point.rotor.tolist() == [data[f"Omega{i}_actual"][k] for i in range(1, 5)]
    assert point.rotor.tolist() != point.omega.tolist()  # the lag: actual behind commanded
    p = plant_parameters(default_config(), "realistic")
    with ModelExchangePlant(fmu_path(), parameters=p) as mp:
        lin = mp.linearize(point)
    assert lin.states == STATES + LAGS
    # not an equilibrium: the lags move towards the commands at (command - actual) / tau
    np.testing.assert_allclose(lin.x_dot[12:], (point.omega - point.rotor) / TAU, rtol=1e-9)
    # the report's operating point names both: commanded as inputs, actual as the lag states
    shown = point.as_dict()
    assert shown["rotor_speeds"] == point.rotor.tolist()
    assert [shown["inputs"][f"Omega{i}"] for i in range(1, 5)] == point.omega.tolist()


def test_report_json_is_serializable_with_the_options():
    report = analyse(default_config(), fmu_path=fmu_path(), grid_n=2, extended_n=2,
                     compute_sampling=False, scenario="realistic")
    json.dumps(_jsonable(_public(report)))
