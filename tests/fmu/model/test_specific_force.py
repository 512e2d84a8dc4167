"""The specific force f_x f_y f_z (what an accelerometer measures, body frame):
against the recorded velocity differentiated, gravity added and rotated into
the body by scipy's rotations; its analytic Jacobian against central
differences; on the FMI 2.0 and the FMI 3.0 FMU, in ME and CS."""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.spatial.transform import Rotation

from tests.fmu_helpers import INPUTS, OMEGA_0, STATES, VR, Params, fmu_path

P = Params()
HOVER = math.sqrt(P.m * P.g / (4 * P.Ct))
FORCE = ("f_x", "f_y", "f_z")
WIND = ("wind_x", "wind_y", "wind_z")
#: drag and wind (every term of f), a payload, a rotor lag and Newton-Euler
OPTIONS = {"drag_x": 0.16, "drag_y": 0.3, "drag_z": 0.05, "wind_x": 2.0, "wind_y": -1.0,
           "wind_z": 0.3, "m_payload": 0.2, "tau_motor": 0.02, "newton_euler": 1.0}


@pytest.mark.parametrize("version", [2, 3])
def test_specific_force_is_the_velocity_derivative_minus_gravity_in_the_body_frame(version):
    start = {"Omega1": HOVER * 1.02, "Omega2": HOVER * 0.99, "Omega3": HOVER * 1.0,
             "Omega4": HOVER * 1.01, "phi_0": 0.2, "theta_0": -0.15, "psi_0": 0.7, **OPTIONS}
    res = simulate_fmu(str(fmu_path(version)), fmi_type="CoSimulation", start_values=start,
                       stop_time=0.5, output_interval=1e-4, step_size=1e-4,
                       output=list(STATES) + list(FORCE))
    t = res["time"]
    v = np.column_stack([res[k] for k in ("vx", "vy", "vz")])
    accel = np.gradient(v, t, axis=0, edge_order=2)  # world frame, m/s^2
    world = accel + np.array([0.0, 0.0, P.g])
    angles = np.column_stack([res["psi"], res["theta"], res["phi"]])
    body = Rotation.from_euler("ZYX", angles).inv().apply(world)
    f = np.column_stack([res[k] for k in FORCE])
    assert np.abs(f[:, 0]).max() > 0.1 and np.abs(f[:, 1]).max() > 0.1  # drag in the body frame
    inner = slice(5, -5)
    np.testing.assert_allclose(f[inner], body[inner], rtol=0, atol=1e-5)


@pytest.mark.parametrize("newton_euler", [0.0, 1.0])
def test_specific_force_jacobian_matches_central_differences(api, newton_euler):
    rng = np.random.default_rng(7)
    fmu = api(kind="me", start={**OPTIONS, "tau_motor": 0.0, "newton_euler": newton_euler})
    knowns = STATES + INPUTS + WIND + ("m_payload",)
    point = np.concatenate((rng.uniform(-1, 1, 12) * np.r_[[1] * 3, [0.8] * 3, [1] * 6],
                            rng.uniform(200, 850, 4), rng.uniform(-0.5, 0.5, 4),
                            [2.0, -1.0, 0.3, 0.2]))

    def put(p):
        fmu.set_states(list(p[:12]) + [OMEGA_0] * 4)
        fmu.set([VR[k] for k in knowns[12:]], list(p[12:]))

    put(point)
    analytic = np.array([fmu.directional([VR[n] for n in FORCE], [VR[k]], [1.0])
                         for k in knowns]).T
    numeric = np.empty_like(analytic)
    for j in range(len(knowns)):
        h = 1e-6 * max(1.0, abs(point[j]))
        sides = []
        for sign in (1, -1):
            p = point.copy()
            p[j] += sign * h
            put(p)
            sides.append(np.array(fmu.get([VR[n] for n in FORCE])))
        numeric[:, j] = (sides[0] - sides[1]) / (2 * h)
    scale = np.abs(analytic).max(axis=1, keepdims=True)
    np.testing.assert_allclose(analytic / scale, numeric / scale, rtol=0, atol=1e-7)
    assert analytic[0, knowns.index("Omega1")] == 0.0  # thrust is along body z only


def test_the_outputs_asked_together_are_those_asked_one_by_one():
    """fmi2GetReal computes the body rates and the specific force once for all
    of them asked in one call: each the same asked alone or with the others,
    mid-flight with every option on; p q r the Euler-angle rates through
    W(phi, theta) (numpy, the ZYX kinematics)."""
    from tests.fmu_helpers import get, make_instance
    start = {"Omega1": HOVER * 1.03, "Omega2": HOVER * 0.98, "Omega3": HOVER, "Omega4": HOVER,
             "phi_0": 0.2, "theta_0": -0.15, "psi_0": 0.7, "phi_dot_0": 0.3,
             "theta_dot_0": -0.2, "psi_dot_0": 0.1, **OPTIONS}
    fmu, _ = make_instance("cs", start=start)
    try:
        for k in range(7):
            fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
        names = ["p", "U1", "f_x", "q", "Omega1_actual", "f_y", "r", "f_z", "x"]
        together = get(fmu, names)
        alone = np.array([get(fmu, [n])[0] for n in names])
        assert np.array_equal(together, alone) and np.all(together != 0.0), (together, alone)
        phi, theta, dphi, dtheta, dpsi = get(fmu, ["phi", "theta", "phi_dot", "theta_dot",
                                                   "psi_dot"])
        W = np.array([[1.0, 0.0, -math.sin(theta)],
                      [0.0, math.cos(phi), math.sin(phi) * math.cos(theta)],
                      [0.0, -math.sin(phi), math.cos(phi) * math.cos(theta)]])
        rates = dict(zip(names, together))
        np.testing.assert_allclose([rates["p"], rates["q"], rates["r"]],
                                   W @ [dphi, dtheta, dpsi], rtol=1e-14, atol=1e-15)
    finally:
        fmu.terminate()
        fmu.freeInstance()
