"""Measurement noise reaches every state input of every controller, and only them.

The ports that read a state are listed here from docs/architecture.md (Fig. 3):
which state each one is. With ``[noise] enabled`` each of them must receive the
noise block's output for that state (the plant's state plus the held noise), and
with the noise off the plant's state itself. Two checks: spies on the blocks
record what they are called with; and, independently of how the engine calls the
blocks, the recorded outputs of every controller are recomputed from the measured
states with the paper's formulas (and differ from those of the true states).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim import default_config, simulate
from cosim.scenario import controller_blocks

STATE_PORTS = {
    "scheduler_x": {"pos": "x", "vel": "vx"},
    "scheduler_y": {"pos": "y", "vel": "vy"},
    "reference_attitude": {"x": "x", "y": "y", "vx": "vx", "vy": "vy", "psi": "psi"},
    "attitude_smc": {p: p for p in ("phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot")},
    "thrust_hsmc": {p: p for p in ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi")},
}
#: A different standard deviation per group, so that a mix-up of groups shows too.
STD = {"position": 4e-3, "angle": 1e-3, "velocity": 1.6e-2, "rate": 6.4e-2}
GROUP = {**dict.fromkeys(("x", "y", "z"), "position"),
         **dict.fromkeys(("phi", "theta", "psi"), "angle"),
         **dict.fromkeys(("vx", "vy", "vz"), "velocity"),
         **dict.fromkeys(("phi_dot", "theta_dot", "psi_dot"), "rate")}


class Spy:
    """Wraps a block and records the inputs of every call (one row per call)."""

    def __init__(self, inner):
        self.inner, self.inputs, self.outputs = inner, inner.inputs, inner.outputs
        self.calls: list[tuple[float, ...]] = []

    def reset(self):
        self.inner.reset()
        self.calls.clear()

    def step(self, t, *u):
        self.calls.append(u)
        return self.inner.step(t, *u)


def noisy_config(enabled: bool):
    return default_config().replace(
        simulation__stop_time=0.5, noise__enabled=enabled,
        **{f"noise__std_{g}": s for g, s in STD.items()})


@pytest.fixture(scope="module")
def spied():
    """noise on / off -> (the run, the spies on the controllers)."""
    runs = {}
    for noisy in (True, False):
        cfg = noisy_config(noisy)
        blocks = controller_blocks(cfg, "fuzzy")
        spies = {name: Spy(blocks[name]) for name in STATE_PORTS}
        r = simulate(cfg, "fuzzy", "disturbed", replace=spies)
        assert r.complete, r.error
        runs[noisy] = r, spies
    return runs


@pytest.mark.parametrize("noisy", [True, False], ids=["noise on", "noise off"])
def test_every_state_input_of_every_controller_is_the_measured_state(spied, noisy):
    r, spies = spied[noisy]
    for block, ports in STATE_PORTS.items():
        calls = np.array(spies[block].calls)
        assert len(calls) == len(r.time), block
        for port, state in ports.items():
            got = calls[:, spies[block].inputs.index(port)]
            want = r[f"{state}_meas"] if noisy else r[state]
            assert np.array_equal(got, want), f"{block}.{port} is not the measured {state}"
            if noisy:  # ... and not the true state
                assert np.count_nonzero(got == r[state]) == 0, f"{block}.{port} got the true {state}"


def test_the_noise_is_the_configured_one_held_for_10_ms(spied):
    assert not any(n.endswith("_meas") for n in spied[False][0].names)  # off: no noise block
    r = spied[True][0]
    for group, std in STD.items():
        noise = np.concatenate([r[f"{s}_meas"] - r[s] for s in GROUP if GROUP[s] == group])
        assert 0.75 < np.std(noise) / std < 1.3, (group, np.std(noise))
    start = np.arange(len(r.time)) // 10 * 10  # hold_time = 10 communication steps of 1 ms
    for s in GROUP:
        n = r[f"{s}_meas"] - r[s]
        np.testing.assert_allclose(n, n[start], rtol=0, atol=1e-12, err_msg=s)
        new = np.unique(start)[1:]
        assert np.all(np.abs(n[new] - n[new - 1]) > 1e-9), s


def sat(v):
    return np.clip(v, -1.0, 1.0)


def test_recorded_controller_outputs_are_computed_from_the_measured_states(spied):
    """Eq. (5)-(6) (fuzzy preset), the sliding variables of eq. (8)-(10) and the
    thrust of eq. (17)-(27) in docs/deviations.md's division-free form, with Table 3's
    gains, from the recorded ``*_meas`` columns: what the engine fed the blocks."""
    r = spied[True][0]

    def outputs(m):  # m(state) -> the signal the controllers are meant to see
        ex, ey = r["x_ref"] - m("x"), r["y_ref"] - m("y")
        dex, dey = r["vx_ref"] - m("vx"), r["vy_ref"] - m("vy")
        ux = r["kp_x"] * ex + r["kd_x"] * dex
        uy = -(r["kp_y"] * ey + r["kd_y"] * dey)
        c, s = np.cos(m("psi")), np.sin(m("psi"))
        out = {"e_x": np.clip(ex, -1, 1), "e_dot_x": np.clip(dex, -10, 10),
               "e_y": np.clip(ey, -1, 1), "e_dot_y": np.clip(dey, -10, 10),
               "phi_ref": uy * c + ux * s, "theta_ref": -uy * s + ux * c}
        for a, c_a in (("phi", 3.5), ("theta", 3.5), ("psi", 0.5)):
            out[f"s_{a}"] = c_a * (m(a) - r[f"{a}_ref"]) + (m(f"{a}_dot") - r[f"{a}_ref_dot"])
        s1 = 0.05 * (m("x") - r["x_ref"]) + (m("vx") - r["vx_ref"])
        s2 = 0.05 * (m("y") - r["y_ref"]) + (m("vy") - r["vy_ref"])
        s3 = 1.0 * (m("z") - r["z_ref"]) + (m("vz") - r["vz_ref"])
        S3 = 0.05 * (0.05 * s1 + s2) + s3
        ph, th, ps = m("phi"), m("theta"), m("psi")
        bx = (np.cos(ph) * np.sin(th) * np.cos(ps) + np.sin(ph) * np.sin(ps)) / 1.5
        by = (np.cos(ph) * np.sin(th) * np.sin(ps) - np.sin(ph) * np.cos(ps)) / 1.5
        bz = np.cos(ph) * np.cos(th) / 1.5
        nx = -0.05 * (m("vx") - r["vx_ref"]) + r["ax_ref"]
        ny = -0.05 * (m("vy") - r["vy_ref"]) + r["ay_ref"]
        nz = -1.0 * (m("vz") - r["vz_ref"]) + r["az_ref"] + 9.81
        U1 = (0.05 * 0.05 * nx + 0.05 * ny + nz - 0.34 * S3 - 0.25 * sat(S3)) / (
            0.05 * 0.05 * bx + 0.05 * by + bz)
        out.update(S3=S3, U1_cmd=np.clip(U1, 0.0, 50.0))
        return out

    measured = outputs(lambda s: r[f"{s}_meas"])
    true = outputs(lambda s: r[s])
    assert not r["guarded"].any()
    for name, want in measured.items():
        scale = max(1.0, float(np.abs(want).max()))
        np.testing.assert_allclose(r[name], want, rtol=0, atol=1e-9 * scale, err_msg=name)
        assert np.abs(r[name] - true[name]).max() > 1e-6 * scale, f"{name} ignores the noise"
    assert math.isfinite(float(np.sum(r["U1_cmd"])))
