"""The reference-angle differentiator: exactness, start-up, noise."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from controllers.reference_derivatives import ReferenceDerivatives

DT = 1e-3
W = 40.0


def run(block, phi, theta):
    return np.array([block.step(k * block.dt, float(p), float(q))
                     for k, (p, q) in enumerate(zip(phi, theta))])


def test_ports_and_defaults():
    b = ReferenceDerivatives(DT)
    assert b.inputs == ("phi_ref", "theta_ref")
    assert b.outputs == ("phi_ref_dot", "phi_ref_ddot", "theta_ref_dot", "theta_ref_ddot")
    assert b.omega_f == 40.0


def test_exact_on_ramps_after_transient():
    t = np.arange(0, 2.0, DT)
    out = run(ReferenceDerivatives(DT, W), 0.2 + 0.7 * t, -0.1 - 0.3 * t)
    late = t > 1.0                       # (1 + w t) e^(-w t) < 1e-15 there
    assert np.abs(out[late, 0] - 0.7).max() < 1e-9
    assert np.abs(out[late, 2] + 0.3).max() < 1e-9
    assert np.abs(out[late][:, [1, 3]]).max() < 1e-7


def test_parabola_second_derivative_and_lag():
    t = np.arange(0, 2.0, DT)
    c = 0.3
    out = run(ReferenceDerivatives(DT, W), c * t ** 2 / 2, 0 * t)
    late = t > 1.0
    # second derivative exact to 2e-4 relative; first derivative lags by 2 / w
    assert np.abs(out[late, 1] - c).max() < 2e-4 * c
    assert np.abs(out[late, 0] - c * (t[late] - 2 / W)).max() < 1e-6


@pytest.mark.parametrize("w", [math.pi / 5, 2.0, 10.0])
def test_sinusoid_follows_frequency_response_and_true_derivative(w):
    b = ReferenceDerivatives(DT, W)
    t = np.arange(0, 3.0, DT)
    out = run(b, np.sin(w * t), np.cos(w * t))
    late = t > 1.0
    h1, h2 = b.frequency_response(w)
    z = np.exp(1j * w * t[late])
    # steady state equals the discrete filter's response exactly (to rounding)
    assert np.abs(out[late, 0] - (h1 * z).imag).max() < 1e-9
    assert np.abs(out[late, 1] - (h2 * z).imag).max() < 1e-9 * max(1.0, w * w)
    # and the true derivatives within the stated lag: |error| <= 2.2 (w / w_f) * amplitude
    tol1 = 2.2 * (w / W) * w
    tol2 = 2.2 * (w / W) * w * w
    assert np.abs(out[late, 0] - w * np.cos(w * t[late])).max() < tol1
    assert np.abs(out[late, 1] + w * w * np.sin(w * t[late])).max() < tol2
    assert np.abs(out[late, 2] + w * np.sin(w * t[late])).max() < tol1


def test_start_up_has_no_kick():
    b = ReferenceDerivatives(DT, W)
    # a non-zero constant from the first sample: derivatives exactly zero
    out = run(b, np.full(500, 0.3), np.full(500, -0.2))
    assert np.abs(out).max() < 1e-12
    # a ramp from the first sample: first derivative rises monotonically to the slope,
    # second derivative bounded by the continuous filter's peak a w / e (+ 2 %)
    b.reset()
    t = np.arange(0, 1.0, DT)
    a = 0.5
    out = run(b, 0.1 + a * t, 0 * t)
    assert out[0, 0] == 0.0 and out[0, 1] == 0.0
    assert np.all(np.diff(out[:, 0]) >= -1e-12) and out[:, 0].max() <= a + 1e-12
    assert np.abs(out[:, 1]).max() <= 1.02 * a * W / math.e
    cont = a * (1 - (1 + W * t) * np.exp(-W * t))          # continuous filter
    assert np.abs(out[:, 0] - cont).max() < 0.02 * a


def test_reset_restarts_at_the_next_sample():
    b = ReferenceDerivatives(DT, W)
    run(b, np.linspace(0, 1, 100), np.linspace(0, -1, 100))
    b.reset()
    assert b.step(0.0, 5.0, -5.0) == (0.0, 0.0, 0.0, 0.0)
    assert b.step(DT, 5.0, -5.0) == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-12)


def test_noise_amplification_matches_the_stated_gain():
    b = ReferenceDerivatives(DT, W)
    g1, g2 = b.noise_gain()
    # stated in the docstring (continuous estimate: sqrt(dt w^3 / 4) = 4 for g1)
    assert g1 == pytest.approx(3.92, abs=0.01)
    assert g2 == pytest.approx(1576, rel=0.01)
    sigma = 1e-3
    rng = np.random.default_rng(5)
    n = 200_000
    out = run(b, sigma * rng.standard_normal(n), sigma * rng.standard_normal(n))
    steady = out[1000:]
    for col, g in ((0, g1), (1, g2), (2, g1), (3, g2)):
        assert steady[:, col].std() == pytest.approx(g * sigma, rel=0.03)


def test_bad_parameters_and_inputs():
    with pytest.raises(ValueError, match="dt.*0"):
        ReferenceDerivatives(0.0)
    with pytest.raises(ValueError, match="omega_f.*-1"):
        ReferenceDerivatives(DT, omega_f=-1.0)
    b = ReferenceDerivatives(DT)
    with pytest.raises(ValueError, match="theta_ref.*nan"):
        b.step(0.0, 0.0, float("nan"))
    b.step(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="phi_ref.*inf"):
        b.step(DT, float("inf"), 0.0)


@pytest.mark.parametrize("name", ["dt", "omega_f"])
def test_parameters_are_read_only(name):
    """The filter coefficients are computed at construction: reassigning dt or
    omega_f would be silently ignored, so it raises, naming the attribute."""
    f = ReferenceDerivatives(0.001)
    with pytest.raises(AttributeError,
                       match=f"ReferenceDerivatives.{name} is read-only.*construct a new"):
        setattr(f, name, 0.5)
    assert (f.dt, f.omega_f) == (0.001, 40.0)


def test_scipy_is_imported_only_for_other_than_the_default_filter():
    """Importing the module (and the presets, which every command's configuration
    imports) and building the default filter do not import SciPy; another
    filter does."""
    code = ("import sys; import controllers.presets; a = 'scipy' in sys.modules; "
            "from controllers.reference_derivatives import ReferenceDerivatives as R; "
            "R(dt=1e-3); b = 'scipy' in sys.modules; R(dt=2e-3); "
            "print(a, b, 'scipy.linalg' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout.split()
    assert out == ["False", "False", "True"]


def test_the_default_filter_has_scipys_numbers_bit_for_bit():
    from scipy.linalg import expm

    from controllers import reference_derivatives as rd
    for (w, dt), entries in rd.DEFAULT_DISCRETISATION.items():
        M = np.array([[0, 1, 0, 0], [-w * w, -2 * w, w * w, 0], [0, 0, 0, 1], [0, 0, 0, 0]])
        E = expm(M * dt)
        assert entries == (E[0, 0], E[0, 1], E[1, 0], E[1, 1], E[0, 2], E[1, 2],
                           E[0, 3] / dt, E[1, 3] / dt)
        assert rd.discretisation_entries(w, dt) == entries
        assert ReferenceDerivatives(dt=dt, omega_f=w).constants == entries + (w * w, 2 * w)
    assert list(rd.DEFAULT_DISCRETISATION) == [(ReferenceDerivatives(dt=1e-3).omega_f, 1e-3)]
