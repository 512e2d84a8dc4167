"""The position loop with the estimator's delay (cosim/analysis/estimator_delay.py):
its margins against python-control, a pure delay's analytic phase, the
exact time-domain loops (the continuous loop, an exact discrete delay, the
fix's sample-and-hold lifted to its period) scaled to their gain margin and
delayed to the delay margin; and the EKF's estimate, on the default sensors,
following a motion at the crossover without the fix's latency."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.analysis.estimator_delay import (delayed_margins, estimator_delay_section, hold_delay,
                                            measurement_loop, pade_margins)
from cosim.analysis.linear_controllers import linearize_controllers
from cosim.analysis.linear_loops import delayed, margins, position_loop, zoh
from cosim.analysis.linear_plant import ModelExchangePlant, hover_point
from cosim.analysis.linearize import _frozen_gains, controller_blocks_for
from cosim.config import default_config
from cosim.scenario import estimator_block, sensor_blocks
from cosim.signals import STATES

LATENCY, PERIOD = 0.05, 0.05  # the default fix: 50 ms latency, 20 Hz
H = 1e-3  # the controllers' step: the exact discrete delay's


@pytest.fixture(scope="module")
def loop():
    """The fuzzy preset's position loop at hover (psi 0.5 rad), its gains frozen there."""
    from fmu import build_fmu
    blocks = controller_blocks_for(default_config(), "fuzzy")
    with ModelExchangePlant(build_fmu()) as mp:
        plant = mp.linearize(hover_point(mp.parameters, psi=0.5))
    ctrl = linearize_controllers(blocks, plant.point)
    x = dict(zip(STATES, map(float, plant.point.x)))
    kp, kd = _frozen_gains(blocks["scheduler_x"], ctrl.refs, x, "x")
    return position_loop(plant, ctrl, blocks["reference_attitude"],
                         blocks["reference_derivatives"].omega_f, kp, kd, plant.point)


@pytest.fixture(scope="module")
def section(loop):
    return estimator_delay_section(loop, LATENCY, 1.0 / PERIOD)


def _stable_continuous(L, k: float) -> bool:
    """m = k x closed around L = -x/m (its C is -e_x)."""
    return bool(np.max(np.linalg.eigvals(L.A - k * L.B @ L.C).real) < 0)


def _stable_delayed(L, k: float, steps: int) -> bool:
    """The loop sampled at H with the measurement ``steps`` steps late (exact)."""
    Ad, Bd = zoh(np.asarray(L.A), np.asarray(L.B), H)
    Aa, Ba, Ca = delayed(Ad, Bd, steps)
    return bool(np.max(np.abs(np.linalg.eigvals(Aa - k * Ba @ L.C @ Ca))) < 1)


def _stable_held(L, k: float) -> bool:
    """The fix taken every PERIOD, held, and delivered LATENCY (= PERIOD)
    later, lifted to the period: x_{i+1} = Phi x_i + Gamma k x_meas_{i-1}."""
    Phi, Gamma = zoh(np.asarray(L.A), np.asarray(L.B), PERIOD)
    n = Phi.shape[0]
    lifted = np.zeros((n + 1, n + 1))
    lifted[:n, :n], lifted[:n, n:] = Phi, k * Gamma
    lifted[n, :n] = -np.asarray(L.C)[0]  # x_meas_i = x_i's position (L's C is -e_x)
    return bool(np.max(np.abs(np.linalg.eigvals(lifted))) < 1)


def test_breaking_at_the_measurement_keeps_the_loop(loop, section):
    L = measurement_loop(loop)
    closed = np.linalg.eigvals(L.A - L.B @ L.C)  # m = x
    assert np.sort_complex(closed) == pytest.approx(np.sort_complex(loop.poles()), abs=1e-9)
    none, ref = section["margins"]["none"], margins(L)
    for key in ("gain", "phase_deg", "gain_crossover_rad_s", "phase_crossover_rad_s"):
        assert none[key] == pytest.approx(ref[key], rel=1e-8), key
    assert 50 < none["phase_deg"] < 60 and 5 < none["gain"] < 10  # 56.3 deg, 7.35


def test_a_pure_delay_takes_omega_c_tau_of_phase(loop, section):
    none, late = section["margins"]["none"], section["margins"]["latency"]
    wc = none["gain_crossover_rad_s"]
    assert late["gain_crossover_rad_s"] == pytest.approx(wc, rel=1e-9)
    assert late["phase_taken_deg"] == pytest.approx(math.degrees(wc * LATENCY), rel=1e-9)
    assert section["delay_margin_s"] == pytest.approx(math.radians(none["phase_deg"]) / wc)
    held = section["margins"]["latency_and_hold"]  # the hold: T/2 more, and |sinc| < 1
    assert held["phase_taken_deg"] > late["phase_taken_deg"] and held["gain"] < late["gain"]
    w = np.array([0.0, 1.0, math.pi / PERIOD])
    d = hold_delay(w, LATENCY, PERIOD)
    assert d == pytest.approx([1.0, np.sinc(PERIOD / 2 / math.pi) * np.exp(-1j * 0.075),
                               2 / math.pi * np.exp(-1j * math.pi * 1.5)], abs=1e-12)


def test_pade_check_agrees_with_the_exact_delay(loop, section):
    late, L = section["margins"]["latency"], measurement_loop(loop)
    pade = pade_margins(L, LATENCY)
    assert pade["phase_deg"] == pytest.approx(late["phase_deg"], abs=0.01)
    assert pade["gain"] == pytest.approx(late["gain"], rel=1e-3)
    p, held = section["pade_check"], section["margins"]["latency_and_hold"]
    assert p["delay_s"] == pytest.approx(LATENCY + PERIOD / 2)
    assert p["phase_deg"] == pytest.approx(held["phase_deg"], abs=0.1)  # the hold's sinc aside
    assert p["gain"] == pytest.approx(held["gain"], rel=0.01)


def test_gain_and_delay_margins_bound_the_time_domain_loops(loop, section):
    L, rows = measurement_loop(loop), section["margins"]
    gm = rows["none"]["gain"]
    assert _stable_continuous(L, 0.98 * gm) and not _stable_continuous(L, 1.02 * gm)
    steps = round(LATENCY / H)
    gm = rows["latency"]["gain"]  # the sampling at H adds H/2 of delay: within 1 %
    assert _stable_delayed(L, 0.98 * gm, steps) and not _stable_delayed(L, 1.02 * gm, steps)
    gm = rows["latency_and_hold"]["gain"]  # the averaged hold against the exact sampled one
    assert _stable_held(L, 0.97 * gm) and not _stable_held(L, 1.03 * gm)
    tau = section["delay_margin_s"]
    assert _stable_delayed(L, 1.0, int(0.97 * tau / H))
    assert not _stable_delayed(L, 1.0, int(1.03 * tau / H))


def test_a_delayed_margin_without_crossings_is_infinite(loop):
    L = measurement_loop(loop)
    tiny = delayed_margins(L * 1e-9)
    assert tiny["phase_deg"] == math.inf and math.isnan(tiny["gain_crossover_rad_s"])


def test_the_ekf_follows_the_motion_without_the_fixs_latency(section):
    """x = x0 + v0 t + a (1 - cos w t) at the crossover w, the other states
    at their start: the default sensors (noise, biases, the fix's latency,
    hold and dropouts) into the EKF. The fundamental of the estimate is
    within 2 ms of the truth's (-0.6 ms: its own few-mm error seen as phase
    against the 2 m motion), that of the fix lags by latency + T/2 (74.5 ms)."""
    cfg = default_config().replace(simulation__stop_time=6.0)
    sensors, ekf = sensor_blocks(cfg), estimator_block(cfg, "estimated")
    x0 = dict(zip(("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi"), ekf.x0[:9]))
    w, a, g = section["margins"]["none"]["gain_crossover_rad_s"], 2.0, ekf.constants[2]
    cph, sph, cth, sth = (math.cos(x0["phi"]), math.sin(x0["phi"]), math.cos(x0["theta"]),
                          math.sin(x0["theta"]))
    cps, sps = math.cos(x0["psi"]), math.sin(x0["psi"])
    R = np.array([[cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps],
                  [cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps],
                  [-sth, sph * cth, cph * cth]])
    n = int(round(2 * 2 * math.pi / w / H))
    t = np.arange(n) * H
    x, est, fix = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        pos = [x0[s] + x0["v" + s] * t[k] for s in "xyz"]
        pos[0] += a * (1.0 - math.cos(w * t[k]))
        f = R.T @ np.array([a * w * w * math.cos(w * t[k]), 0.0, g])
        truth = dict(p=0.0, q=0.0, r=0.0, f_x=f[0], f_y=f[1], f_z=f[2], x=pos[0], y=pos[1],
                     z=pos[2], psi=x0["psi"])
        u = [v for b in sensors.values() for v in b.step(float(t[k]), *(truth[i] for i in b.inputs))]
        x[k], est[k], fix[k] = pos[0], ekf.step(float(t[k]), *u)[0], u[7]
    keep = t > 0.5  # the first fix is in
    basis = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones(n), t])[keep]

    def lag(signal):  # s, the fundamental's phase against the truth's
        (c0, c1, *_), (d0, d1, *_) = (np.linalg.lstsq(basis, v[keep], rcond=None)[0]
                                      for v in (signal, x))
        return math.remainder(math.atan2(c1, c0) - math.atan2(d1, d0), 2 * math.pi) / w

    assert abs(lag(est)) < 2e-3
    assert lag(fix) == pytest.approx(LATENCY + PERIOD / 2, abs=3e-3)
