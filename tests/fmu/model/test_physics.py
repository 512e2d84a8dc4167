"""The FMU's physics against an independent model and analytic results."""
from __future__ import annotations

import math

import numpy as np
import pytest

from tests.fixtures import unmeasured
from tests.fmu_helpers import (INPUTS, OMEGAS, STATES, U_OUT, VR, Params, applied_inputs, fly_spiral,
                         get, make_instance, reference_trajectory)

P = Params()
HOVER = math.sqrt(P.m * P.g / (4 * P.Ct))
LEVEL = {f"{s}_0": 0.0 for s in STATES}


def test_spiral_matches_dop853_reference_over_30_s():
    """Closed-loop spiral at 1 ms steps, rotor speeds replayed into DOP853."""
    fmu, _ = make_instance()
    with unmeasured():  # the FMU through fmpy, the tests' tracker and model: nothing measured
        times, states, omegas = fly_spiral(fmu, dt=1e-3, t_end=30.0)
        ref = reference_trajectory(states[0], times, omegas)
    assert np.ptp(omegas, axis=0).min() > 50.0  # genuinely time-varying speeds
    assert abs(states[-1, 2] - 15.0) < 0.1  # it did fly the helix up to z = 15 m
    err = np.abs(states - ref).max(axis=0)
    assert err[0:3].max() < 1e-7, f"position error {err[0:3]} m"
    assert err[3:6].max() < 1e-7, f"angle error {err[3:6]} rad"


def test_drag_and_disturbances_match_reference():
    params = Params(drag_x=5.567e-4, drag_y=5.567e-4, drag_z=6.354e-4, m=1.2, Ix=0.002)
    start = {"drag_x": params.drag_x, "drag_y": params.drag_y, "drag_z": params.drag_z,
             "m": params.m, "Ix": params.Ix}
    fmu, _ = make_instance(start=start)
    rng = np.random.default_rng(1)
    dt, n = 0.01, 200
    times = np.arange(n + 1) * dt
    omegas = HOVER * (1.0 + 0.002 * rng.standard_normal((n, 4)))
    dU = 0.01 * rng.standard_normal((n, 4))
    states = [get(fmu, STATES)]
    for k in range(n):
        fmu.setReal([VR[i] for i in INPUTS], list(omegas[k]) + list(dU[k]))
        fmu.doStep(times[k], dt)
        states.append(get(fmu, STATES))
        np.testing.assert_allclose(get(fmu, U_OUT), applied_inputs(params, omegas[k], dU[k]),
                                   rtol=1e-14, atol=1e-15)
    ref = reference_trajectory(states[0], times, omegas, params, dU)
    np.testing.assert_allclose(np.array(states), ref, rtol=0, atol=1e-9)


def test_hover_from_level_rest_stays_put():
    start = dict(LEVEL, z_0=2.0, x_0=0.3, psi_0=0.4)
    fmu, _ = make_instance(start=start)
    fmu.setReal([VR[o] for o in OMEGAS], [HOVER] * 4)
    t = 0.0
    for h in [1e-3] * 500 + [0.01] * 50 + [0.25] * 4:
        fmu.doStep(t, h)
        t += h
    s = get(fmu, STATES)
    expected = np.zeros(12)
    expected[[0, 2, 5]] = 0.3, 2.0, 0.4
    np.testing.assert_allclose(s, expected, rtol=0, atol=1e-12)
    assert get(fmu, ["U1"])[0] == pytest.approx(P.m * P.g, rel=1e-15)


def test_zero_rotor_speed_is_free_fall():
    z0, vz0 = 100.0, 0.5
    fmu, _ = make_instance(start=dict(LEVEL, z_0=z0, vz_0=vz0))
    t = 0.0
    for k in range(300):
        h = 0.001 * (1 + k % 7)  # variable communication steps
        fmu.doStep(t, h)
        t += h
        z, vz = get(fmu, ["z", "vz"])
        assert z == pytest.approx(z0 + vz0 * t - P.g * t * t / 2, abs=1e-11)
        assert vz == pytest.approx(vz0 - P.g * t, abs=1e-11)
    assert abs(get(fmu, ["x", "y", "phi", "theta", "psi"])).max() == 0.0


def test_pure_roll_torque_gives_expected_angular_acceleration():
    """Omega1,2 up and Omega3,4 down by the same square: U1 unchanged, U3 = U4 = 0."""
    delta = 2000.0  # rad^2/s^2
    w = [math.sqrt(HOVER**2 + delta)] * 2 + [math.sqrt(HOVER**2 - delta)] * 2
    fmu, _ = make_instance(kind="me", start=LEVEL)
    fmu.setReal([VR[o] for o in OMEGAS], w)
    U = get(fmu, U_OUT)
    a = P.l / math.sqrt(2)
    assert U[1] == pytest.approx(4 * a * P.Ct * delta, rel=1e-12)
    assert U[0] == pytest.approx(P.m * P.g, rel=1e-12)
    assert abs(U[2]) < 1e-15 and abs(U[3]) < 1e-15
    dx = get(fmu, [f"der({s})" for s in STATES])
    assert dx[9] == pytest.approx(U[1] / P.Ix, rel=1e-12)
    assert np.all(dx[[6, 7, 8, 10, 11]] == pytest.approx(0.0, abs=1e-13))
    # Over time: phi = alpha t^2 / 2 while the body stays level otherwise.
    cs, _ = make_instance(start=LEVEL)
    cs.setReal([VR[o] for o in OMEGAS], w)
    for k in range(10):
        cs.doStep(k * 0.01, 0.01)
    assert get(cs, ["phi"])[0] == pytest.approx(U[1] / P.Ix * 0.1**2 / 2, rel=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_mixer_matches_eq2_term_by_term(seed):
    rng = np.random.default_rng(seed)
    w = rng.uniform(0, P.Omega_max, 4)
    fmu, _ = make_instance(kind="me")
    fmu.setReal([VR[o] for o in OMEGAS], list(w))
    U = get(fmu, U_OUT)
    W = w**2
    a = P.l / math.sqrt(2)
    assert U[0] == pytest.approx(P.Ct * W[0] + P.Ct * W[1] + P.Ct * W[2] + P.Ct * W[3], rel=1e-14)
    assert U[1] == pytest.approx(a * P.Ct * W[0] + a * P.Ct * W[1] - a * P.Ct * W[2]
                                 - a * P.Ct * W[3], rel=1e-12, abs=1e-15)
    assert U[2] == pytest.approx(a * P.Ct * W[0] - a * P.Ct * W[1] - a * P.Ct * W[2]
                                 + a * P.Ct * W[3], rel=1e-12, abs=1e-15)
    assert U[3] == pytest.approx(-P.Cd * W[0] + P.Cd * W[1] - P.Cd * W[2] + P.Cd * W[3],
                                 rel=1e-12, abs=1e-18)
    # inverse round trip: U -> W -> Omega reproduces the rotor speeds
    w_back = np.sqrt(np.linalg.solve(P.mixer_matrix(), U))
    np.testing.assert_allclose(w_back, w, rtol=1e-9)


def test_rotor_speeds_are_limited_and_disturbances_added():
    fmu, _ = make_instance(kind="me")
    fmu.setReal([VR[i] for i in INPUTS], [-100.0, 5000.0, 300.0, 1e6, 1.0, 0.1, -0.2, 0.03])
    U = get(fmu, U_OUT)
    expected = applied_inputs(P, [0.0, P.Omega_max, 300.0, P.Omega_max], [1.0, 0.1, -0.2, 0.03])
    np.testing.assert_allclose(U, expected, rtol=1e-14)
    fmu.setReal([VR[o] for o in OMEGAS], [5000.0] * 4)
    fmu.setReal([VR[d] for d in ("dU1", "dU2", "dU3", "dU4")], [0.0] * 4)
    assert get(fmu, ["U1"])[0] == pytest.approx(50.0, rel=1e-14)  # [3]'s 50 N ceiling


def test_communication_step_lands_exactly_and_substeps_divide_it():
    """One 10 ms step equals ten 1 ms steps bit for bit when h_internal = 1 ms."""
    one, _ = make_instance(start={"h_internal": 1e-3})
    many, _ = make_instance(start={"h_internal": 1e-3})
    for f in (one, many):
        f.setReal([VR[o] for o in OMEGAS], [HOVER * 1.01, HOVER, HOVER * 0.99, HOVER])
    one.doStep(0.0, 0.01)
    t = 0.0
    for _ in range(10):
        many.doStep(t, 0.001)
        t += 0.001
    np.testing.assert_allclose(get(one, STATES), get(many, STATES), rtol=1e-13, atol=1e-15)
    assert one.getRealStatus(kind=2) == pytest.approx(0.01, abs=0)  # fmi2LastSuccessfulTime
