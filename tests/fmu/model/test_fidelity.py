"""The plant options of the FMU (rotor lag, Newton-Euler rigid body, wind with
drag on the air-relative velocity) against independent references: an
independent Python model integrated with scipy's DOP853 (Newton-Euler in body
rates with the Euler-angle kinematics solved as a linear system, the rotation
as a matrix product), analytic solutions (the lag's exponential, the drift
to the wind speed), conservation laws of the torque-free rigid body, central
finite differences, CVODE on the Model Exchange interface; and the defaults
against the FMU before the options, bit for bit."""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

from tests.baseline_fmu import baseline_fmu
from tests.fmi_api import APIS
from tests.fixtures import unmeasured
from tests.fmu.api.test_errors import expect_error
from tests.fmu.model.test_payload import GYRATION, loaded
from tests.fmu_helpers import (ALL_STATES, INPUTS, LAGS, NX, OMEGA_0, OMEGAS, STATES, U_OUT, VR,
                               Params, checked_jacobian, fly_spiral, fmu_path, get,
                               make_instance, tracker_rotor_speeds)

P = Params()
WIND = ("wind_x", "wind_y", "wind_z")
ACTUAL = ("Omega1_actual", "Omega2_actual", "Omega3_actual", "Omega4_actual")
RATES = ("p", "q", "r")
SPIN = np.array([1.0, -1.0, 1.0, -1.0])  # rotors 1 and 3 counterclockwise (the sign in U4)
JR = 1.676e-5
#: the drag of the realistic scenario (N s/m): four rotors' drag at hover (docs/fmu.md)
DRAG = {"drag_x": 0.16, "drag_y": 0.16, "drag_z": 6.354e-4}
OPTIONS = {"lag": {"tau_motor": 0.02}, "newton_euler": {"newton_euler": 1.0},
           "both": {"tau_motor": 0.02, "newton_euler": 1.0}}


# ---- an independent model --------------------------------------------------------

def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body to world, ZYX: Rz(psi) Ry(theta) Rx(phi)."""
    c, s = math.cos, math.sin
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    return rz @ ry @ rx


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """W with body rates = W eta_dot: the columns are the Euler axes in the body frame."""
    e_psi = rotation(phi, theta, 0.0).T @ [0, 0, 1]  # yaw axis (world z) in the body frame
    e_theta = rotation(phi, 0.0, 0.0).T @ [0, 1, 0]  # pitch axis after the roll
    return np.column_stack([[1.0, 0.0, 0.0], e_theta, e_psi])


class Reference:
    """The plant with the options, in its own state: position, Euler angles,
    world velocity, *body rates* (Newton-Euler) or Euler-angle rates (eq. 4),
    rotor speeds."""

    def __init__(self, p: Params = P, tau_motor=0.0, newton_euler=False, Jr=JR,
                 drag=(0.0, 0.0, 0.0)):
        self.p, self.tau, self.ne, self.Jr = p, tau_motor, newton_euler, Jr
        self.drag = np.asarray(drag, float)
        self.I = np.array([p.Ix, p.Iy, p.Iz])

    def from_fmu(self, x16) -> np.ndarray:
        s = np.array(x16, float)
        if self.ne:
            s[9:12] = euler_rate_matrix(s[3], s[4]) @ s[9:12]
        return s

    def to_fmu(self, s) -> np.ndarray:
        x = np.array(s, float)
        if self.ne:
            x[9:12] = np.linalg.solve(euler_rate_matrix(x[3], x[4]), x[9:12])
        return x

    def rhs(self, s, command, dU, wind) -> np.ndarray:
        p = self.p
        eta, v, rates, rotors = s[3:6], s[6:9], s[9:12], s[12:16]
        limited = np.clip(command, 0.0, p.Omega_max)
        actual = rotors if self.tau > 0 else limited
        rotor_rate = (limited - rotors) / self.tau if self.tau > 0 else np.zeros(4)
        U = p.mixer_matrix() @ np.clip(actual, 0.0, p.Omega_max) ** 2 + dU
        R = rotation(*eta)
        acc = R @ [0.0, 0.0, U[0]] / p.m - [0.0, 0.0, p.g] - self.drag * (v - wind) / p.m
        if self.ne:
            h = self.Jr * (SPIN @ actual) * np.array([0.0, 0.0, 1.0])
            torque = U[1:] - np.cross(rates, self.I * rates + h)
            torque[2] -= self.Jr * (SPIN @ rotor_rate)
            rates_dot = torque / self.I
            eta_dot = np.linalg.solve(euler_rate_matrix(eta[0], eta[1]), rates)
        else:  # eq. (4) on the Euler-angle rates
            a, b, c = rates
            rates_dot = np.array([b * c * (p.Iy - p.Iz) / p.Ix + U[1] / p.Ix,
                                  a * c * (p.Iz - p.Ix) / p.Iy + U[2] / p.Iy,
                                  a * b * (p.Ix - p.Iy) / p.Iz + U[3] / p.Iz])
            eta_dot = rates
        return np.concatenate([v, eta_dot, acc, rates_dot, rotor_rate])

    def integrate(self, s0, times, commands, dUs, winds) -> np.ndarray:
        """States at ``times``, inputs k held over [times[k], times[k+1])."""
        out = [np.asarray(s0, float)]
        for k in range(len(times) - 1):
            sol = solve_ivp(lambda t, s: self.rhs(s, commands[k], dUs[k], winds[k]),
                            (times[k], times[k + 1]), out[-1], method="DOP853", rtol=1e-12,
                            atol=1e-12)
            assert sol.success, sol.message
            out.append(sol.y[:, -1])
        return np.array(out)


def wind_at(t: float) -> np.ndarray:
    return np.array([3.0 + math.sin(t), -1.0 + 0.5 * math.cos(2.0 * t), 0.3 * math.sin(3.0 * t)])


def fly(fmu, dt: float, t_end: float):
    """The test tracker's closed loop (tests/fmu_helpers.py) with a varying wind
    and disturbance; returns (times, FMU states, commands, dU, wind)."""
    n = int(round(t_end / dt))
    times = np.arange(n + 1) * dt
    states = [fmu.get([VR[s] for s in ALL_STATES])]
    commands, dUs, winds = [], [], []
    for k in range(n):
        t = times[k]
        commands.append(tracker_rotor_speeds(t, np.array(states[-1][:12])))
        dUs.append(np.array([0.2 * math.sin(t), 1e-3 * math.cos(t), 0.0, 2e-4]))
        winds.append(wind_at(t))
        fmu.set([VR[i] for i in INPUTS + WIND], list(commands[-1]) + list(dUs[-1]) + list(winds[-1]))
        fmu.do_step(t, dt)
        states.append(fmu.get([VR[s] for s in ALL_STATES]))
    return times, np.array(states), commands, dUs, winds


# ---- the options against the independent model ---------------------------------------

@pytest.mark.parametrize("name, payload", [(n, 0.0) for n in sorted(OPTIONS)] + [("both", 0.3)])
def test_options_match_an_independent_dop853_integration(name, payload):
    """Each option, and all of them with a payload (issue 13: the heavier
    vehicle, its inertia in Euler's equations too)."""
    options = OPTIONS[name]
    # RK4 substeps of 0.125 ms, so that its error (fourth order: 1.6e-7 m over these 4 s
    # at the default 0.5 ms with the lag) stays far below the tolerances
    fmu = APIS[2](start={**options, **DRAG, "h_internal": 1.25e-4, "m_payload": payload,
                         **GYRATION})
    times, states, commands, dUs, winds = fly(fmu, dt=4e-3, t_end=4.0)
    assert np.ptp(np.array(commands), axis=0).min() > 20.0  # genuinely varying commands
    ref = Reference(loaded(P, payload, GYRATION), tau_motor=options.get("tau_motor", 0.0),
                    newton_euler=bool(options.get("newton_euler")),
                    drag=[DRAG["drag_x"], DRAG["drag_y"], DRAG["drag_z"]])
    expected = np.array([ref.to_fmu(s) for s in ref.integrate(ref.from_fmu(states[0]), times,
                                                              commands, dUs, winds)])
    err = np.abs(states - expected).max(axis=0)
    assert err[0:3].max() < 5e-9 and err[6:9].max() < 5e-9, f"position/velocity error {err}"
    assert err[3:6].max() < 5e-10 and err[9:12].max() < 5e-10, f"angle/rate error {err}"
    assert err[12:].max() < 2e-8, f"rotor-speed error {err[12:]}"
    # and the outputs: actual speeds, body rates, U as applied
    s = ref.from_fmu(states[-1])
    limited = np.clip(commands[-1], 0.0, P.Omega_max)
    actual = s[12:] if ref.tau > 0 else limited
    np.testing.assert_allclose(fmu.get([VR[n] for n in ACTUAL]), actual, rtol=1e-14)
    rates = s[9:12] if ref.ne else euler_rate_matrix(s[3], s[4]) @ s[9:12]
    np.testing.assert_allclose(fmu.get([VR[n] for n in RATES]), rates, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(fmu.get([VR[n] for n in U_OUT]),
                               P.mixer_matrix() @ actual ** 2 + dUs[-1], rtol=1e-12, atol=1e-15)


def test_both_fmi_versions_fly_the_options_alike():
    runs = [fly(APIS[v](start={**OPTIONS["both"], **DRAG}), dt=1e-3, t_end=1.0)[1] for v in (2, 3)]
    assert np.array_equal(runs[0], runs[1])


# ---- analytic cases ------------------------------------------------------------------

@pytest.mark.parametrize("command, target", [(600.0, 600.0), (2000.0, P.Omega_max),
                                              (-50.0, 0.0)])
def test_rotor_lag_is_the_exponential_to_the_limited_command(command, target):
    tau = 0.02
    fmu = APIS[2](start={"tau_motor": tau, "z_0": 100.0})
    fmu.set([VR["Omega1"]], [command])
    t = 0.0
    for h in [1e-3] * 50 + [0.01] * 5:  # variable communication steps
        fmu.do_step(t, h)
        t += h
        w = fmu.get([VR["Omega1_actual"], VR["Omega1_lag"]])
        expected = target + (OMEGA_0 - target) * math.exp(-t / tau)
        assert w[0] == w[1] == pytest.approx(expected, rel=5e-8)  # RK4's error, 0.5 ms
    # the other rotors stay where they started (command 0 is their limit, 0)
    assert fmu.get([VR["Omega2_actual"]])[0] == pytest.approx(OMEGA_0 * math.exp(-t / tau), rel=5e-8)


def test_a_very_fast_lag_stays_accurate():
    """tau_motor below 2 h_internal: the FMU shortens its substep to tau_motor / 2."""
    tau = 1e-4
    fmu = APIS[2](start={"tau_motor": tau})
    fmu.set([VR["Omega1"]], [600.0])
    fmu.do_step(0.0, 2e-4)
    expected = 600.0 + (OMEGA_0 - 600.0) * math.exp(-2.0)
    assert fmu.get([VR["Omega1_actual"]])[0] == pytest.approx(expected, rel=2e-3)


def test_constant_wind_drags_the_vehicle_to_the_wind_speed():
    """Level hover with drag: v(t) = w + (v0 - w) exp(-drag t / m) on each axis."""
    level = {f"{s}_0": 0.0 for s in STATES}
    fmu = APIS[2](start={**level, **DRAG, "drag_z": 0.1, "vx_0": 0.5})
    hover = math.sqrt(P.m * P.g / (4 * P.Ct))
    wind = [4.0, -2.0, 1.0]
    fmu.set([VR[o] for o in OMEGAS] + [VR[w] for w in WIND], [hover] * 4 + wind)
    t = 0.0
    for _ in range(20):
        fmu.do_step(t, 0.1)
        t += 0.1
    v = fmu.get([VR[s] for s in ("vx", "vy", "vz")])
    for axis, (d, w, v0) in enumerate(zip((0.16, 0.16, 0.1), wind, (0.5, 0.0, 0.0))):
        assert v[axis] == pytest.approx(w + (v0 - w) * math.exp(-d * t / P.m), rel=1e-10)
    assert fmu.get([VR[s] for s in ("phi", "theta", "psi")]) == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("spinning", [False, True])
def test_torque_free_rigid_body_conserves_energy_and_angular_momentum(spinning):
    """No thrust or rotor torque (Ct = Cd = 0): Newton-Euler conserves the
    kinetic energy and the magnitude of the angular momentum, with the rotors'
    own momentum Jr (w1 - w2 + w3 - w4) along the body z axis (Ix != Iy != Iz,
    so eq. 4 applied to the Euler-angle rates would not)."""
    start = {"newton_euler": 1.0, "Ct": 0.0, "Cd": 0.0, "Ix": 0.0015, "Iy": 0.0025,
             "Iz": 0.004, "phi_0": 0.3, "theta_0": -0.2, "psi_0": 0.1, "phi_dot_0": 2.0,
             "theta_dot_0": -1.0, "psi_dot_0": 3.0}
    I = np.array([0.0015, 0.0025, 0.004])
    w = [600.0, 400.0, 600.0, 400.0] if spinning else [0.0] * 4
    h_rotors = JR * (SPIN @ w)
    fmu = APIS[2](start=start)
    fmu.set([VR[o] for o in OMEGAS], w)

    def invariants():
        rates = np.array(fmu.get([VR[r] for r in RATES]))
        return 0.5 * rates @ (I * rates), np.linalg.norm(I * rates + [0.0, 0.0, h_rotors])

    before = invariants()
    t = 0.0
    for _ in range(200):
        fmu.do_step(t, 5e-3)
        t += 5e-3
    after = invariants()
    np.testing.assert_allclose(after, before, rtol=1e-9)
    assert np.ptp(fmu.get([VR[r] for r in RATES])) > 0.5  # the body tumbles: a real test


# ---- the defaults: today's plant, bit for bit ---------------------------------------------

def test_defaults_fly_the_spiral_of_the_fmu_before_the_options_bit_for_bit():
    """The closed-loop spiral (test tracker, 30 s, 1 ms) on the FMU built from
    the commit before the options and on today's FMU with its defaults: every
    state at every step identical (the wind inputs and the lag states unused)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    path = baseline_fmu()
    md = read_model_description(str(path))
    old = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier="Quadcopter")
    old.instantiate()
    old.setupExperiment(startTime=0.0)
    old.enterInitializationMode()
    old.exitInitializationMode()
    new, _ = make_instance()
    with unmeasured():  # the FMUs through fmpy and the tests' tracker: nothing measured
        runs = [fly_spiral(fmu, dt=1e-3, t_end=30.0) for fmu in (old, new)]
    assert np.array_equal(runs[0][1], runs[1][1]) and np.array_equal(runs[0][2], runs[1][2])
    assert abs(runs[1][1][-1, 2] - 15.0) < 0.1  # the helix was flown
    assert get(new, U_OUT).tolist() == old.getReal([VR[u] for u in U_OUT])


# ---- Model Exchange, Jacobian, FMU state -------------------------------------------------

def test_model_exchange_with_cvode_matches_co_simulation_with_every_option():
    start = {**OPTIONS["both"], **DRAG, "Omega1": OMEGA_0 * 1.01, "Omega2": OMEGA_0 * 0.995,
             "Omega3": OMEGA_0 * 1.002, "Omega4": OMEGA_0 * 0.998, "wind_x": 3.0, "wind_y": -1.0,
             "psi_dot_0": 0.3, "h_internal": 1.25e-4}  # CS: RK4's error far below CVODE's
    common = dict(start_values=start, stop_time=2.0, output_interval=0.01,
                  output=list(STATES) + list(ACTUAL) + list(RATES))
    me = simulate_fmu(str(fmu_path()), fmi_type="ModelExchange", solver="CVode",
                      relative_tolerance=1e-12, **common)
    cs = simulate_fmu(str(fmu_path()), fmi_type="CoSimulation", **common)
    assert abs(cs["Omega1_actual"][-1] - OMEGA_0 * 1.01) < 1e-3 < abs(cs["Omega1_actual"][0] - OMEGA_0 * 1.01)
    for name in STATES + ACTUAL + RATES:
        scale = max(1.0, np.abs(cs[name]).max())
        np.testing.assert_allclose(me[name], cs[name], rtol=0, atol=1e-8 * scale, err_msg=name)


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_directional_derivatives_match_central_differences_with_every_option(api, name):
    """With a payload: its column with the lag states and Newton-Euler too."""
    fmu = api(kind="me", start={**OPTIONS[name], **DRAG, "Iy": 0.0017, "Iz": 0.004, "Jr": 3e-4,
                                **GYRATION})
    rng = np.random.default_rng(11)
    x = np.concatenate([rng.uniform(-0.8, 0.8, 12), rng.uniform(200, 850, 4)])
    u = np.concatenate([rng.uniform(200, 850, 4), rng.uniform(-0.5, 0.5, 4), [0.4],
                        rng.uniform(-4, 4, 3)])
    inputs = INPUTS + ("m_payload",) + WIND
    knowns = ALL_STATES + inputs
    unknowns = (tuple(f"der({s})" for s in ALL_STATES) + U_OUT + ACTUAL + RATES + STATES)
    checked_jacobian(fmu, np.concatenate([x, u]), knowns, unknowns, NX)


def test_fmu_state_with_the_lag_continues_bit_for_bit(api):
    fmu = api(start={**OPTIONS["both"], **DRAG})

    def run(k0, k1):
        for k in range(k0, k1):
            fmu.set([VR[o] for o in OMEGAS] + [VR["wind_x"]],
                    [OMEGA_0 * (1.0 + 0.01 * math.sin(0.01 * k + i)) for i in range(4)] + [2.0])
            fmu.do_step(k * 1e-3, 1e-3)
        return fmu.get([VR[s] for s in ALL_STATES + ACTUAL])

    run(0, 100)
    state = fmu.get_state()
    blob = fmu.serialize(state)
    first = run(100, 300)
    assert first[12] != OMEGA_0  # the lags moved
    fmu.set_state(fmu.deserialize(blob))
    assert run(100, 300) == first


@pytest.mark.parametrize("name, value, message", [
    ("tau_motor", -0.01, "tau_motor = -0.01 must be >= 0"),
    ("newton_euler", 0.5, "newton_euler = 0.5 must be 0 \\(eq. 4\\) or 1 \\(Newton-Euler\\)"),
    ("Jr", -1e-5, "Jr = -1e-05 must be >= 0"),
    ("Omega_0", -1.0, "Omega_0 = -1 must be >= 0"),
    ("wind_x", math.nan, "wind_x = nan is not finite"),
])
def test_bad_option_values_are_refused(api, name, value, message):
    fmu = api(init=False)
    expect_error(fmu, fmu.set, [VR[name]], [value], match=message)


def test_the_lag_states_are_not_settable_as_variables(api):
    fmu = api()
    expect_error(fmu, fmu.set, [VR[LAGS[0]]], [1.0],
                 match=r"Omega1_lag \(value reference \d+\) is not settable: it is a computed")
