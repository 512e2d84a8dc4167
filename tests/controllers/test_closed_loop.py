"""All controller blocks wired as in Fig. 3 around a Python model of the plant.

Not the co-simulation (that is cosim/ with the FMU): a check that the blocks fit
together, with the decided signs, and track the spiral of [3]. The plant is
eq. (2) and eq. (4) (y term corrected), integrated with RK4 at the controller
period with the rotor speeds held.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.parameters import QuadcopterParameters
from controllers.presets import build_controller_blocks
from tests.fixtures import unmeasured

P = QuadcopterParameters()
W = math.pi / 5


def spiral(t):
    s, c = math.sin(W * t), math.cos(W * t)
    return (s, -1 + c, t / 2, W * c, -W * s, 0.5, -W * W * s, -W * W * c, 0.0)


def plant_rhs(x, U1, U2, U3, U4, p=P):
    _, _, _, phi, theta, psi, vx, vy, vz, pd, td, sd = x
    cph, sph, cth, sth, cps, sps = (math.cos(phi), math.sin(phi), math.cos(theta),
                                    math.sin(theta), math.cos(psi), math.sin(psi))
    return (vx, vy, vz, pd, td, sd,
            (cph * sth * cps + sph * sps) * U1 / p.m,
            (cph * sth * sps - sph * cps) * U1 / p.m,
            cph * cth * U1 / p.m - p.g,
            td * sd * (p.Iy - p.Iz) / p.Ix + U2 / p.Ix,
            pd * sd * (p.Iz - p.Ix) / p.Iy + U3 / p.Iy,
            pd * td * (p.Ix - p.Iy) / p.Iz + U4 / p.Iz)


#: steps of each run measured by coverage (the start, where the laws saturate and
#: the fuzzy inputs sweep their ranges); the rest runs with the tracer stopped,
#: which tripled the time of these pure-Python loops
MEASURED_STEPS = 2000


def simulate(preset, T=30.0, dt=1e-3, **overrides):
    b = build_controller_blocks(preset, dt, **overrides)
    for blk in b.values():
        blk.reset()
    x = [0.01] * 12
    err = []
    sat_steps = 0

    def step(k) -> bool:
        """One controller period; False once the vehicle is lost."""
        nonlocal x, sat_steps
        t = k * dt
        xr, yr, zr, vxr, vyr, vzr, axr, ayr, azr = spiral(t)
        X, Y, Z, phi, theta, psi, vx, vy, vz, pd, td, sd = x
        kp_x, kd_x, _, _ = b["scheduler_x"].step(t, xr, vxr, X, vx)
        kp_y, kd_y, _, _ = b["scheduler_y"].step(t, yr, vyr, Y, vy)
        phi_r, theta_r = b["reference_attitude"].step(t, xr, yr, vxr, vyr, X, Y, vx, vy, psi,
                                                      kp_x, kd_x, kp_y, kd_y)
        p_d, p_dd, t_d, t_dd = b["reference_derivatives"].step(t, phi_r, theta_r)
        U2, U3, U4, *_ = b["attitude_smc"].step(t, phi, theta, psi, pd, td, sd, phi_r, p_d,
                                                p_dd, theta_r, t_d, t_dd, 0.5, 0.0, 0.0)
        U1, *_ = b["thrust_hsmc"].step(t, X, Y, Z, vx, vy, vz, phi, theta, psi, xr, yr, zr,
                                      vxr, vyr, vzr, axr, ayr, azr)
        *om, sat = b["allocation"].step(t, U1, U2, U3, U4)
        sat_steps += sat
        U = P.mix(*om)
        err.append((X - xr, Y - yr, Z - zr))
        k1 = plant_rhs(x, *U)
        k2 = plant_rhs([a + dt / 2 * c for a, c in zip(x, k1)], *U)
        k3 = plant_rhs([a + dt / 2 * c for a, c in zip(x, k2)], *U)
        k4 = plant_rhs([a + dt * c for a, c in zip(x, k3)], *U)
        x = [a + dt / 6 * (c1 + 2 * c2 + 2 * c3 + c4)
             for a, c1, c2, c3, c4 in zip(x, k1, k2, k3, k4)]
        return all(math.isfinite(v) and abs(v) < 1e3 for v in x)

    n = int(round(T / dt))
    if all(step(k) for k in range(min(n, MEASURED_STEPS))):  # all() stops at a loss
        with unmeasured():
            all(step(k) for k in range(MEASURED_STEPS, n))
    err = np.array(err)
    return np.sqrt((err ** 2).mean(axis=0)), sat_steps, len(err)


@pytest.fixture(scope="module")
def results():
    return {name: simulate(name) for name in ("fuzzy", "pd")}


#: RMSE bound (m) of "tracks the spiral": measured fuzzy 0.045, 0.031, 0.063; the pd
#: baseline 0.57, 0.59, 0.068 (and pd_error_rate 0.28, fuzzy_velocity 0.19 in x).
TRACKS = (0.1, 0.1, 0.08)


def tracks(rmse) -> bool:
    return all(r < bound for r, bound in zip(rmse, TRACKS))


def test_fuzzy_preset_tracks_the_spiral(results):
    rmse, _, n = results["fuzzy"]
    assert n == 30000
    assert tracks(rmse), rmse
    assert not tracks(results["pd"][0])  # the bound separates the presets


def test_fuzzy_beats_the_baseline_in_x_and_y_by_the_papers_40_percent(results):
    (fx, fy, fz), _, _ = results["fuzzy"]
    (px, py, pz), _, n = results["pd"]
    assert n == 30000
    assert fx < 0.6 * px and fy < 0.6 * py, (results["fuzzy"][0], results["pd"][0])
    assert fz < 1.1 * pz


def test_printed_signs_lose_the_spiral():
    rmse, _, _ = simulate("fuzzy", T=10.0, signs="printed")
    ok, _, _ = simulate("fuzzy", T=10.0)
    assert rmse[0] > 3 * ok[0]
