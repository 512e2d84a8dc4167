"""The payload (issue 13): the input ``m_payload`` (a point mass at the centre
of mass) and the parameters ``payload_Ix/Iy/Iz`` (inertia added per kg),
against an independent DOP853 integration, central differences, the bad-input
rules, FMU states and Model Exchange, on the FMI 2.0 and FMI 3.0 FMU; and the
defaults against the FMU as it was before the payload, bit for bit."""
from __future__ import annotations

import math
import tempfile
from dataclasses import replace

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave

from tests.baseline_fmu import baseline_fmu
from tests.fixtures import unmeasured
from tests.fmu_helpers import (INPUTS, OMEGAS, STATES, U_OUT, VR, Params, callbacks,
                               checked_jacobian, fmu_path,
                               reference_trajectory, tracker_rotor_speeds, Log)
from tests.fmu.api.test_errors import expect_error

#: distinct increases, so that every inertia term of eq. (4) moves
GYRATION = {"payload_Ix": 0.01, "payload_Iy": 0.03, "payload_Iz": 0.02}
DERS = tuple(f"der({s})" for s in STATES)
P = Params()
HOVER = math.sqrt(P.m * P.g / (4 * P.Ct))


def loaded(p: Params, mass: float, gyration: dict) -> Params:
    """The independent model of a vehicle carrying ``mass``: a heavier vehicle
    (m + mass) with the inertia ``I + k mass`` about each axis."""
    return replace(p, m=p.m + mass, Ix=p.Ix + gyration["payload_Ix"] * mass,
                   Iy=p.Iy + gyration["payload_Iy"] * mass,
                   Iz=p.Iz + gyration["payload_Iz"] * mass)


def test_pick_up_and_drop_match_a_dop853_integration(api):
    """A payload picked up, changed and dropped during a closed-loop flight: the
    FMU's states against DOP853 on the loaded vehicle's equations, piecewise."""
    fmu = api(start=GYRATION)
    dt = 1e-3
    schedule = [(0.0, 0.0), (0.4, 0.5), (0.9, 0.2), (1.3, 0.0)]  # (from t, kg)
    n = 1600
    times = np.arange(n + 1) * dt
    states = np.empty((n + 1, 12))
    omegas = np.empty((n, 4))
    masses = np.empty(n)
    states[0] = fmu.get([VR[s] for s in STATES])
    for k in range(n):
        masses[k] = [mass for t0, mass in schedule if times[k] >= t0 - 1e-12][-1]
        omegas[k] = tracker_rotor_speeds(times[k], states[k])
        fmu.set([VR[o] for o in OMEGAS] + [VR["m_payload"]], list(omegas[k]) + [masses[k]])
        fmu.do_step(times[k], dt)
        states[k + 1] = fmu.get([VR[s] for s in STATES])
    assert np.ptp(states[:, 8]) > 0.3  # the payload moved the vehicle visibly
    reference = np.empty_like(states)
    reference[0] = states[0]
    cuts = [0] + [int(round(t0 / dt)) for t0, _ in schedule[1:]] + [n]
    with unmeasured():  # DOP853 on the tests' model
        for a, b in zip(cuts, cuts[1:]):
            p = loaded(P, masses[a], GYRATION)
            reference[a:b + 1] = reference_trajectory(reference[a], times[a:b + 1], omegas[a:b],
                                                      p)
    err = np.abs(states - reference).max(axis=0)
    assert err[:6].max() < 1e-9, f"position/angle error {err[:6]}"
    assert err[6:].max() < 1e-8, f"rate error {err[6:]}"


@pytest.mark.parametrize("seed", range(3))
def test_the_payload_column_of_the_jacobian_matches_central_differences(api, seed):
    rng = np.random.default_rng(seed)
    fmu = api(kind="me", start={"drag_x": 0.1, "drag_y": 0.2, "drag_z": 0.3, **GYRATION})
    x = rng.uniform(-1, 1, 12)
    x[3:6] *= 0.8
    u = np.concatenate((rng.uniform(200, 850, 4), rng.uniform(-0.5, 0.5, 4), [rng.uniform(0, 1)]))
    knowns = STATES + INPUTS + ("m_payload",)
    unknowns = DERS + U_OUT + STATES
    point = np.concatenate((x, u))
    analytic = checked_jacobian(fmu, point, knowns, unknowns, 12)
    payload = analytic[:, knowns.index("m_payload")]
    moved = {unknowns[i] for i in np.flatnonzero(payload)}
    assert moved == {f"der({s})" for s in ("vx", "vy", "vz", "phi_dot", "theta_dot", "psi_dot")}
    # z'' = cφ cθ U1 / (m + mp) - g - drag_z vz / (m + mp): d/dmp analytically
    U1 = fmu.get([VR["U1"]])[0]
    m = P.m + point[-1]
    expected = -(math.cos(x[3]) * math.cos(x[4]) * U1 - 0.3 * x[8]) / m ** 2
    assert payload[unknowns.index("der(vz)")] == pytest.approx(expected, rel=1e-13)


def test_bad_payload_values_are_refused_and_change_nothing(api):
    fmu = api(init=False)
    fmu.enter_init()  # parameters may still be set
    for name, value, reason in (("payload_Ix", -0.01, "must be >= 0"),
                                ("payload_Iz", math.inf, "is not finite"),
                                ("m_payload", -0.5, "must be >= 0")):
        before = fmu.get(list(range(len(VR))))
        expect_error(fmu, fmu.set, [VR[name]], [value],
                     match=rf"{name} = {value:g} {reason}".replace("+", r"\+"))
        assert fmu.get(list(range(len(VR)))) == before
    fmu.exit_init()
    fmu.set([VR["m_payload"]], [0.3])  # an input: it may change during the run
    fmu.do_step(0.0, 1e-3)
    for value, reason in ((-1e-9, "must be >= 0"), (math.nan, "is not finite")):
        before = fmu.get(list(range(len(VR))))
        expect_error(fmu, fmu.set, [VR["m_payload"], VR["Omega1"]], [value, 100.0],
                     match=rf"m_payload = {value:g} {reason}")
        assert np.array_equal(fmu.get(list(range(len(VR)))), before, equal_nan=True)
    expect_error(fmu, fmu.set, [VR["payload_Iy"]], [0.1],
                 match=r"cannot set fixed parameter payload_Iy")
    assert fmu.get([VR["m_payload"]]) == [0.3]


def test_the_fmu_state_carries_the_payload(api):
    a = api(name="a", start=GYRATION)
    a.set([VR["m_payload"]], [0.4])
    a.set([VR[o] for o in OMEGAS], [HOVER] * 4)
    a.do_step(0.0, 0.1)
    state = a.get_state()
    a.set([VR["m_payload"]], [0.0])
    a.do_step(0.1, 0.1)
    a.set_state(state)
    assert a.get([VR["m_payload"], VR["payload_Iy"]]) == [0.4, 0.03]
    blob = a.serialize(state)
    b = api(name="b")
    b.set_state(b.deserialize(blob))
    assert b.get([VR["m_payload"], VR["payload_Iy"]]) == [0.4, 0.03]
    a.do_step(0.1, 0.2)
    b.do_step(0.1, 0.2)
    assert a.get([VR[s] for s in STATES]) == b.get([VR[s] for s in STATES])
    offset = 8 + 2 * 4 + 8 * VR["m_payload"]  # fmi_common.c: tag, type and phase, the data
    corrupted = bytearray(blob)
    corrupted[offset:offset + 8] = np.float64(-1.0).tobytes()
    expect_error(b, b.deserialize, bytes(corrupted), match=r"serialized m_payload = -1 is invalid")


@pytest.mark.parametrize("version", [2, 3])
def test_model_exchange_with_a_payload_matches_co_simulation(version):
    start = {"Omega1": HOVER * 1.05, "Omega2": HOVER * 1.04, "Omega3": HOVER * 1.06,
             "Omega4": HOVER * 1.05, "m_payload": 0.25, "psi_dot_0": 0.3, **GYRATION}
    common = dict(start_values=start, stop_time=2.0, output_interval=0.01,
                  output=list(STATES))
    me = simulate_fmu(str(fmu_path(version)), fmi_type="ModelExchange", solver="CVode",
                      relative_tolerance=1e-12, **common)
    cs = simulate_fmu(str(fmu_path(version)), fmi_type="CoSimulation", **common)
    # with 0.25 kg more the same rotor speeds (5 % above hover) sink the vehicle
    assert cs["vz"][-1] < -0.5
    for name in STATES:
        scale = max(1.0, np.abs(cs[name]).max())
        np.testing.assert_allclose(me[name], cs[name], rtol=0, atol=1e-8 * scale, err_msg=name)


# ---------------------------------------------------------------------------
# The defaults reproduce the FMU before the payload, bit for bit

def test_the_defaults_reproduce_the_fmu_before_the_payload_bit_for_bit():
    """The paper's disturbed run with the payload input set to 0 at every step
    (a zero schedule) replayed into the FMU built from the sources before the
    payload existed: every recorded state and applied input is equal to the
    last bit, so (the controllers being the same functions of the same
    states) the closed loop is the same run."""
    from cosim import default_config, simulate
    cfg = default_config().replace(scenarios__disturbed__payload=True, payload__times=[0.0],
                                   payload__masses=[0.0])
    r = simulate(cfg, "fuzzy", "disturbed", engine="python")
    assert np.all(r["m_payload"] == 0.0)
    before = baseline_fmu()
    with tempfile.TemporaryDirectory() as tmp:
        old = FMU2Slave(guid=read_model_description(str(before)).guid,
                        unzipDirectory=extract(str(before), tmp), modelIdentifier="Quadcopter")
        old.instantiate(callbacks=callbacks(Log()))
        old.setupExperiment(startTime=0.0)
        old.enterInitializationMode()
        old.exitInitializationMode()
        inputs = np.column_stack([r[n] for n in INPUTS])
        state_vrs = [VR[s] for s in STATES]
        states = np.empty((len(r.time), 12))
        applied = np.empty((len(r.time) - 1, 4))
        states[0] = old.getReal(state_vrs)
        h = r.meta["step"]
        for k in range(len(r.time) - 1):
            old.setReal([VR[n] for n in INPUTS], list(inputs[k]))
            old.doStep(r.meta["start_time"] + k * h, h)
            states[k + 1] = old.getReal(state_vrs)
            applied[k] = old.getReal([VR[u] for u in U_OUT])
        old.terminate()
        old.freeInstance()
    assert np.array_equal(states, np.column_stack([r[s] for s in STATES]))
    assert np.array_equal(applied, np.column_stack([r[f"{u}_applied"][:-1] for u in U_OUT]))
