"""The linearisation of the altitude loop under the adaptive thrust law (not
from the paper): its poles against the design, its margins against the loop
transfer derived by hand, its sampling limit against the law flying a
vertical point mass just below and above it, and the payload in an operating
point taken from a run."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.analysis.adaptive_loop import adaptive_altitude_loop, adaptive_law_matrices
from cosim.analysis.linear_controllers import linearize_controllers
from cosim.analysis.linear_plant import ModelExchangePlant, hover_point
from cosim.analysis.linearize import controller_blocks_for, loaded_parameters
from cosim.config import default_config
from tests.controllers.test_thrust_adaptive import vertical_flight
from tests.fmu_helpers import fmu_path

GAINS = [({}, 3.0, 0.7, 1.0, 0.59),
         ({"controller": {"adaptive": {"omega_a": 2.0, "zeta_a": 1.2},
                          "thrust": {"c_z": 2.0, "K": 0.5}}}, 2.0, 1.2, 2.0, 0.75)]


@pytest.fixture(scope="module")
def hover():
    with ModelExchangePlant(fmu_path()) as mp:
        point = hover_point(mp.parameters, psi=0.5)
        yield mp.linearize(point), point


def loop_of(hover, data):
    plant, point = hover
    cfg = default_config() if not data else default_config().replace(
        **{f"controller__{t}": v for t, v in data["controller"].items()})
    blocks = controller_blocks_for(cfg, "fuzzy_adaptive")
    ctrl = linearize_controllers(blocks, point)
    return adaptive_altitude_loop(plant, ctrl, blocks["thrust_hsmc"], point), blocks["thrust_hsmc"]


@pytest.mark.parametrize("data,wa,za,cz,reach", GAINS)
def test_the_poles_are_where_the_design_puts_them(hover, data, wa, za, cz, reach):
    loop, law = loop_of(hover, data)
    poles = loop.poles()
    pair = np.roots([1.0, 2 * za * wa, wa * wa])
    design = np.array(sorted([-cz, -reach, *pair], key=lambda p: (p.real, p.imag)))
    got = np.array(sorted(poles, key=lambda p: (p.real, p.imag)))
    np.testing.assert_allclose(got, design, rtol=0, atol=2e-6)
    assert law.k_sigma == pytest.approx(2 * za * wa)


@pytest.mark.parametrize("data,wa,za,cz,reach", GAINS)
def test_the_margins_equal_the_loop_transfer_derived_by_hand(hover, data, wa, za, cz, reach):
    """At hover, loop broken at U1: U1 = -m [c_z z' + k_sigma (c_z z + z')] + g m_hat,
    m_hat' = -gamma g (c_z z + z'), z'' = U1 / m (S3m has no input: it drops
    out), so L(s) = [(c_z + k) s² + (k c_z + w²) s + w² c_z] / s³ with
    k = 2 zeta w, w² = gamma g² / m."""
    loop, law = loop_of(hover, data)
    k = 2 * za * wa
    num = [cz + k, k * cz + wa * wa, wa * wa * cz]
    w = np.geomspace(1e-2, 1e3, 200001)
    L = np.polyval(num, 1j * w) / (1j * w) ** 3
    cross = np.argmin(np.abs(np.abs(L) - 1.0))
    phase_margin = 180.0 + np.degrees(np.angle(L[cross]))
    from cosim.analysis.linear_loops import margins
    m = margins(loop.loop_transfer())
    assert m["gain_crossover_rad_s"] == pytest.approx(w[cross], rel=1e-4)
    assert m["phase_deg"] == pytest.approx(phase_margin, abs=1e-2)
    # Routh on s³ + q (c_z + k) s² + q (k c_z + w²) s + q w² c_z: stable iff q > the ratio
    lower = wa * wa * cz / ((cz + k) * (k * cz + wa * wa))
    gm = loop.gain_margin_by_scaling()
    assert gm["lower"] == pytest.approx(lower, rel=1e-5) and gm["upper"] == math.inf


def test_the_sampling_limit_is_real_for_the_law_itself(hover):
    """The sampled loop (the law's own discrete update at period T, the
    thrust held over T) against the law flying a vertical point mass:
    a 0.1 m offset dies out at 0.9 times the computed limit and grows at 1.1."""
    loop, law = loop_of(hover, {})
    T_lim = loop.max_stable_step()
    assert 0.2 < T_lim < 2.0
    assert loop.spectral_radius(1e-3) < 1.0
    for factor, stable in ((0.9, True), (1.1, False)):
        T = factor * T_lim
        sampled = law.resampled(T)
        out = vertical_flight(sampled, law.params.m, 60 * T, z_ref=lambda t: 0.1)
        e = np.abs(out[:, 1] - 0.1)
        tail = e[-10:].max()
        assert (tail < 0.01) if stable else (tail > 0.1), (factor, tail)


def test_the_discrete_law_is_its_continuous_limit_sampled(hover):
    plant, point = hover
    law = controller_blocks_for(default_config(), "fuzzy_adaptive")["thrust_hsmc"]
    refs = linearize_controllers(controller_blocks_for(default_config(), "fuzzy"), point).refs
    J, H, F, G = adaptive_law_matrices(law, point, refs)
    Jd, Hd, Fd, Gd = adaptive_law_matrices(law, point, refs, 1e-3)
    np.testing.assert_allclose(Jd, J, rtol=1e-9)
    np.testing.assert_allclose(Hd, H, rtol=1e-9)
    np.testing.assert_allclose((Fd - np.eye(2)) / 1e-3, F, rtol=0, atol=1e-3)
    np.testing.assert_allclose(Gd / 1e-3, G, rtol=0, atol=1e-3)
    # the reference model's rate: -(K + eta); the estimate's gain: -gamma g
    assert F[0, 0] == pytest.approx(-(law.K + law.eta), rel=1e-6)
    assert G[1, 2] == pytest.approx(-law.gamma * law.params.g * law.c_z, rel=1e-6)


def test_a_row_with_a_payload_linearises_the_loaded_plant(tmp_path):
    """``linearize --run`` at a payload row: the FMU carries the payload (and
    the analytic check uses the loaded model)."""
    from cosim.analysis.linearize import operating_point_from_run
    from cosim.results import write_csv
    from cosim.simulation import simulate
    cfg = default_config().replace(simulation__stop_time=1.0, payload__times=[0.5],
                                   payload__masses=[0.4], plant__payload_Ix=0.01)
    path = write_csv(tmp_path / "run.csv", simulate(cfg, "fuzzy", "payload", fmu_path=fmu_path()))
    with ModelExchangePlant(fmu_path(), parameters={"payload_Ix": 0.01}) as mp:
        point, _ = operating_point_from_run(path, 0.8, mp.parameters)
        assert point.m_payload == 0.4 and "payload 0.4 kg" in point.label
        lin = mp.linearize(point)
        from cosim.analysis.linear_plant import analytic_jacobian
        A, B, _ = analytic_jacobian(loaded_parameters(mp.parameters, cfg["plant"], 0.4),
                                    point.x, point.omega, point.dU)
        np.testing.assert_allclose(lin.A, A, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(lin.B, B, rtol=1e-6, atol=1e-9)
        # the vertical acceleration per N of thrust is 1 / (m + m_payload)
        row = lin.B[8, 4]  # d vz' / d dU1
        assert row == pytest.approx(math.cos(point.x[3]) * math.cos(point.x[4]) / 1.9, rel=1e-12)
