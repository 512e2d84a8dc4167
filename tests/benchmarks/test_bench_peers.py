"""The benchmark's peers (benchmarks/peers) against the project and against references.

The peers re-implement the closed loop; the only intended difference from the
co-simulation is the fuzzy evaluator (the project interpolates a 401 x 401 table of
the exact outputs, within 3.3e-4 of the output range; the peers run a Mamdani
inference over 1001 output points, within 3e-6 of it). Measured over 1 s of the
spiral: positions within 1.2e-6 m of the project's (the same 1.2e-6 m with the
project's exact evaluator in the peer, 6e-16 m with its table: the table's error is
the whole difference); over 30 s 1.7e-6 m, RMSE within 1e-6 m.
"""
from __future__ import annotations

import inspect
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import cosim
from benchmarks.peers import equations as eq
from benchmarks.peers import numpy_loop, numpy_loop_table, python_control
from benchmarks.suite import rmse
from controllers.attitude_smc import AttitudeSMC
from controllers.fuzzy import FastEvaluator, default_rule_bases
from controllers.parameters import QuadcopterParameters
from controllers.reference_derivatives import ReferenceDerivatives
from controllers.thrust_hsmc import ThrustHSMC
from fmu import start_values
from tests.fixtures import unmeasured
from tests.fmu_helpers import OMEGAS, STATES, VR, get, make_instance

PEERS = {"numpy_loop": numpy_loop, "python_control": python_control}
HORIZON = 1.0  # s
#: |x_peer - x_project| over HORIZON; measured 1.2e-6 m (x), 1.0e-6 m (y), 4e-8 m (z).
POSITION_TOLERANCE = 1e-5


@pytest.fixture(scope="module")
def project():
    cfg = cosim.default_config().replace(simulation__stop_time=HORIZON)
    return cosim.simulate(cfg, "fuzzy", "ideal", raise_on_error=True)


@pytest.fixture(scope="module")
def peer_runs():
    with unmeasured():  # the peers run no measured code (benchmarks/peers)
        return {name: peer.prepare(HORIZON)() for name, peer in PEERS.items()}


def test_constants_are_the_projects_defaults():
    spiral = cosim.default_config()["trajectory"]["spiral"]
    assert {k: (tuple(v) if k == "center" else v) for k, v in spiral.items()} == eq.SPIRAL
    start = start_values()
    params = QuadcopterParameters()
    for name in QuadcopterParameters.__dataclass_fields__:
        assert getattr(params, name) == start[name], name
    table3 = {"c_phi": eq.C_PHI, "c_theta": eq.C_THETA, "c_psi": eq.C_PSI, "K_phi": eq.K_PHI,
              "K_theta": eq.K_THETA, "K_psi": eq.K_PSI, "c_x": eq.C_X, "c_y": eq.C_Y,
              "c_z": eq.C_Z, "lambda1": eq.LAMBDA1, "lambda2": eq.LAMBDA2, "K": eq.K_REACH,
              "eta": eq.ETA, "U1_max": eq.U1_MAX, "denominator_min": eq.DENOMINATOR_MIN,
              "omega_f": eq.OMEGA_F}
    for cls in (AttitudeSMC, ThrustHSMC, ReferenceDerivatives):
        for name, p in inspect.signature(cls).parameters.items():
            if name in table3:
                assert p.default == table3[name], (cls.__name__, name)


@pytest.mark.parametrize("name", PEERS)
def test_peer_reproduces_the_cosimulation(name, project, peer_runs):
    run = peer_runs[name]
    assert set(run) == {"time", "x", "y", "z", "x_ref", "y_ref", "z_ref"}
    assert all(v.shape == (round(HORIZON / 1e-3) + 1,) for v in run.values())
    np.testing.assert_array_equal(run["time"], project.time)
    for a in "xyz":
        np.testing.assert_allclose(run[f"{a}_ref"], project[f"{a}_ref"], rtol=0, atol=1e-15)
        np.testing.assert_allclose(run[a], project[a], rtol=0, atol=POSITION_TOLERANCE)
        assert run[a][0] == 0.01
    for a, value in project.rmse().items():
        assert abs(rmse(run)[a] - value) < 1e-3


def test_the_two_peers_compute_the_same_numbers(peer_runs):
    for a in ("x", "y", "z"):
        np.testing.assert_array_equal(peer_runs["numpy_loop"][a], peer_runs["python_control"][a])


@pytest.mark.parametrize("name", PEERS)
def test_with_the_projects_fuzzy_table_the_peer_matches_to_rounding(name, project, monkeypatch):
    """Everything but the fuzzy evaluator is the same arithmetic to rounding."""
    rbs = default_rule_bases()
    monkeypatch.setattr(eq, "fuzzy_gains", lambda: FastEvaluator((rbs["kp"], rbs["kd"])))
    horizon = 0.3
    run = PEERS[name].prepare(horizon)()
    n = len(run["time"])
    assert n == round(horizon / 1e-3) + 1
    for a in "xyz":
        np.testing.assert_allclose(run[a], project[a][:n], rtol=0, atol=1e-12)


def test_numpy_loop_table_is_the_projects_loop_to_rounding(project):
    run = numpy_loop_table.prepare(HORIZON)()
    np.testing.assert_array_equal(run["time"], project.time)
    for a in "xyz":
        np.testing.assert_allclose(run[a], project[a], rtol=0, atol=1e-12)


def test_mamdani_agrees_with_the_exact_evaluator():
    """Grid with the membership corners and the range edges (and beyond), plus random
    points; measured max error 1.5e-6 (Kp), 1.2e-6 (Kd) = 3e-6 of the output range."""
    rbs = default_rule_bases()
    e = np.concatenate([np.linspace(-1.0, 1.0, 41), [-1.5, -1.0 - 1e-9, 1.0 + 1e-9, 1.5]])
    de = np.concatenate([np.linspace(-10.0, 10.0, 41), [-15.0, -10.0 - 1e-9, 10.0 + 1e-9, 15.0]])
    E, D = (g.ravel() for g in np.meshgrid(e, de))
    rng = np.random.default_rng(1)
    E = np.concatenate([E, rng.uniform(-1.0, 1.0, 500)])
    D = np.concatenate([D, rng.uniform(-10.0, 10.0, 500)])
    both = eq.fuzzy_gains()
    with unmeasured():
        pairs = np.array([both(a, b) for a, b in zip(E, D)])
    for k, name in enumerate(("kp", "kd")):
        exact = np.array([rbs[name].evaluate(a, b) for a, b in zip(E, D)])
        one = eq.mamdani(name)
        with unmeasured():
            mine = np.array([one(a, b) for a, b in zip(E, D)])
        np.testing.assert_allclose(mine, pairs[:, k], rtol=0, atol=1e-13)  # sums' order
        lo, hi = rbs[name].output_range
        assert np.abs(mine - exact).max() < 5e-6 * (hi - lo), name
    with pytest.raises(ValueError, match="'ki'"):
        eq.mamdani("ki")


def test_rk4_plant_agrees_with_dop853_open_loop():
    """Constant rotor speeds near hover (roll, pitch and yaw torques: it tumbles), 1 s.

    Measured max difference 3.1e-10 (m, m/s), 1e-14 (rad, rad/s): DOP853's own error at
    rtol 1e-10; with rtol 1e-12 it falls to 3.5e-12."""
    omega = (497.0, 495.5, 493.0, 496.0)
    U = eq.applied_inputs(*omega)
    times = eq.time_grid(1.0, 1e-3)
    state = eq.INITIAL_STATE.copy()
    rk4 = [state]
    for _ in times[1:]:
        state = eq.plant_step(state, omega, 1e-3)
        rk4.append(state)
    ref = solve_ivp(lambda t, s: eq.plant_derivative(s, U), (0.0, 1.0), eq.INITIAL_STATE,
                    method="DOP853", rtol=1e-10, atol=1e-12, t_eval=times)
    assert ref.success
    error = np.abs(np.array(rk4) - ref.y.T).max(axis=0)
    assert abs(rk4[-1][3]) > 0.3  # it does rotate
    assert error.max() < 1e-9, error


def test_plant_step_matches_the_fmu():
    """One communication step at a time, rotor speeds changing (and beyond the limits).

    Measured: bit for bit (the same operations in the same order)."""
    fmu, _ = make_instance()
    try:
        state = get(fmu, STATES)
        np.testing.assert_array_equal(state, eq.INITIAL_STATE)
        rng = np.random.default_rng(2)
        omegas = rng.uniform(300.0, 700.0, (20, 4))
        omegas[5] = (-50.0, 1200.0, 495.0, 0.0)
        for k, omega in enumerate(omegas):
            fmu.setReal([VR[o] for o in OMEGAS], list(omega))
            fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
            state = eq.plant_step(state, omega, 1e-3)
            np.testing.assert_allclose(state, get(fmu, STATES), rtol=1e-12, atol=1e-12)
    finally:
        fmu.terminate()
        fmu.freeInstance()


@pytest.mark.parametrize("name", [*PEERS, "numpy_loop_table"])
def test_run_is_repeatable_and_prepare_validates(name):
    peer = {**PEERS, "numpy_loop_table": numpy_loop_table}[name]
    assert peer.NAME == name and peer.DESCRIPTION
    run = peer.prepare(0.02)
    first, second = run(), run()
    assert len(first["time"]) == 21 and first["time"][-1] == pytest.approx(0.02)
    for key in first:
        np.testing.assert_array_equal(first[key], second[key])
    for bad in (math.nan, math.inf, 0.0, 5e-4, "soon"):
        with pytest.raises(ValueError, match="stop_time"):
            peer.prepare(bad)
    for bad in (0.0, -1e-3, math.nan, math.inf, None):
        with pytest.raises(ValueError, match="step"):
            peer.prepare(1.0, bad)
