"""First and second derivatives of phi_ref and theta_ref for eq. (11)-(12).

Differentiator: per angle, a critically damped second-order state-variable
filter with bandwidth omega_f (rad/s),

    x1' = x2,   x2' = omega_f² (u - x1) - 2 omega_f x2,

i.e. X1(s)/U(s) = omega_f² / (s + omega_f)². Its states give the filtered
first derivative ``x2`` and second derivative ``omega_f² (u - x1) - 2 omega_f x2``
of the input u. It is discretised exactly (matrix exponential) for an input
that varies linearly between samples (first-order hold, "triangle hold"):
at step k the state advances from k-1 to k with the inputs u_{k-1} and u_k,

    x_k = Phi x_{k-1} + Gamma_a u_{k-1} + Gamma_b (u_k - u_{k-1}),

and the outputs are read from x_k and u_k, so they respond to u_k in the same
step (no sample of delay). A zero-order hold would bias the second derivative
of a ramp by omega_f² slope dt / 2; with the linear hold a ramp gives the
exact slope and zero second derivative.

Start-up: at the first sample after construction or ``reset()`` the state is
set to x1 = u_0, x2 = 0, so both derivatives start at 0 (no start-up kick from
a non-zero initial angle).

Behaviour (tested in tests/test_reference_derivatives.py):
* exact (to rounding) on ramps after the transient: first derivative = slope,
  second derivative = 0; the transient decays like (1 + omega_f t) e^(-omega_f t);
* on a parabola c t²/2: second derivative c, first derivative c (t - 2/omega_f)
  (the filter's lag of 2/omega_f s);
* on a sinusoid of frequency w the derivatives follow the filter's frequency
  response, i.e. the true derivative times omega_f²/(jw + omega_f)² (a lag of
  about 2 w / omega_f rad);
* white measurement noise of standard deviation sigma at the sample rate gives
  derivative noise of standard deviation ``noise_gain()[0] * sigma`` (first)
  and ``noise_gain()[1] * sigma`` (second), computed from the discrete model.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from ._validate import ReadOnly, init_readonly, positive
from .block import LawBlock, NonFiniteInput

_isfinite = math.isfinite


def reference_derivatives(c, s, t, phi_ref, theta_ref):
    """The law of :class:`ReferenceDerivatives`.

    ``c`` = (Phi, Gamma_a, Gamma_b entries, omega_f², 2 omega_f); ``s`` =
    [started, phi filter x1, x2, last phi_ref, theta filter x1, x2, last theta_ref].
    """
    if s[0] == 0.0:
        if not _isfinite(phi_ref + theta_ref):
            raise NonFiniteInput("ReferenceDerivatives", phi_ref, theta_ref)
        s[0] = 1.0
        s[1] = phi_ref
        s[2] = 0.0
        s[3] = phi_ref
        s[4] = theta_ref
        s[5] = 0.0
        s[6] = theta_ref
        return (0.0, 0.0, 0.0, 0.0)
    a11, a12, a21, a22, g1, g2, h1, h2, w2, w2w = c
    # the two angles are unrolled on purpose for speed (no loop, no calls)
    p1 = s[1]
    p2 = s[2]
    u0 = s[3]
    du = phi_ref - u0
    p1, p2 = (a11 * p1 + a12 * p2 + g1 * u0 + h1 * du,
              a21 * p1 + a22 * p2 + g2 * u0 + h2 * du)
    q1 = s[4]
    q2 = s[5]
    v0 = s[6]
    dv = theta_ref - v0
    q1, q2 = (a11 * q1 + a12 * q2 + g1 * v0 + h1 * dv,
              a21 * q1 + a22 * q2 + g2 * v0 + h2 * dv)
    p_dd = w2 * (phi_ref - p1) - w2w * p2
    q_dd = w2 * (theta_ref - q1) - w2w * q2
    if not _isfinite(p_dd + q_dd):
        raise NonFiniteInput("ReferenceDerivatives", phi_ref, theta_ref)
    s[1] = p1
    s[2] = p2
    s[3] = phi_ref
    s[4] = q1
    s[5] = q2
    s[6] = theta_ref
    return (p2, p_dd, q2, q_dd)


def discretize(omega_f: float, dt: float):
    """Exact first-order-hold discretisation of the filter.

    Returns (Phi, Gamma_a, Gamma_b): Phi = e^(A dt), Gamma_a = int_0^dt e^(A s) ds B,
    Gamma_b = (1/dt) int_0^dt e^(A (dt - s)) B s ds, from one matrix exponential
    of the block matrix [[A, B, 0], [0, 0, 1], [0, 0, 0]] dt (SciPy's
    ``expm``, imported here: importing this module does not import SciPy).
    """
    from scipy.linalg import expm
    w = omega_f
    M = np.zeros((4, 4))
    M[:2, :2] = [[0.0, 1.0], [-w * w, -2.0 * w]]
    M[1, 2] = w * w
    M[2, 3] = 1.0
    E = expm(M * dt)
    return E[:2, :2], E[:2, 2], E[:2, 3] / dt


#: :func:`discretize`'s entries of Phi, Gamma_a and Gamma_b (the law's first
#: eight constants) for the defaults, omega_f = 40 rad/s and dt = 1 ms, as SciPy's
#: ``expm`` gives them (tests/controllers/test_reference_derivatives.py checks
#: them bit for bit): a run with the defaults does not import SciPy (0.13-0.4 s).
DEFAULT_DISCRETISATION = {(40.0, 1e-3): tuple(float.fromhex(h) for h in (
    "0x1.ff99e5a8901c6p-1", "0x1.f7baf9c189f48p-11", "-0x1.898a131f33c71p+0",
    "0x1.d83f4a2571554p-1", "0x1.98695dbf8e76cp-11", "0x1.898a131f33c70p+0",
    "0x1.1218292692f5ap-12", "0x1.8ed6e58d11200p-1"))}


def discretisation_entries(omega_f: float, dt: float) -> tuple[float, ...]:
    """Phi[0, 0], Phi[0, 1], Phi[1, 0], Phi[1, 1], Gamma_a, Gamma_b of
    :func:`discretize` as floats."""
    Phi, Ga, Gb = discretize(omega_f, dt)
    return (float(Phi[0, 0]), float(Phi[0, 1]), float(Phi[1, 0]), float(Phi[1, 1]),
            float(Ga[0]), float(Ga[1]), float(Gb[0]), float(Gb[1]))


@functools.lru_cache(maxsize=64)
def _law_constants(omega_f: float, dt: float) -> tuple[float, ...]:
    """The law's constants for (omega_f, dt): Phi, Gamma_a, Gamma_b entries
    (:data:`DEFAULT_DISCRETISATION` for the defaults), omega_f², 2 omega_f
    (cached: each block of a run has the same)."""
    entries = DEFAULT_DISCRETISATION.get((omega_f, dt))
    if entries is None:
        entries = discretisation_entries(omega_f, dt)
    return entries + (omega_f ** 2, 2.0 * omega_f)


def output_matrices(omega_f: float):
    """(C, D) of y = C x + D u for y = (first derivative, second derivative)."""
    w = omega_f
    return np.array([[0.0, 1.0], [-w * w, -2.0 * w]]), np.array([0.0, w * w])


def standard_form(omega_f: float, dt: float):
    """The discrete filter as x'_{k+1} = A x'_k + B u_k, y_k = C x'_k + D u_k.

    With x'_k = x_k - Gamma_b u_k (so that x'_k depends on u_{k-1}, u_{k-2}, ...):
    A = Phi, B = Phi Gamma_b + Gamma_a - Gamma_b, C = C, D = C Gamma_b + D.
    Used for the frequency response and the noise gains.
    """
    Phi, Ga, Gb = discretize(omega_f, dt)
    C, D = output_matrices(omega_f)
    return Phi, Phi @ Gb + Ga - Gb, C, C @ Gb + D


class ReferenceDerivatives(LawBlock):
    """State-variable-filter differentiator for phi_ref and theta_ref.

    Parameters
    ----------
    dt : float
        Sample period (s), > 0.
    omega_f : float
        Filter bandwidth (rad/s), > 0. Default 40 rad/s (derivative lag about
        2 / omega_f = 50 ms; bandwidth well above the 0.1 Hz spiral and well
        below the 1 kHz loop rate).
    """

    inputs = ("phi_ref", "theta_ref")
    outputs = ("phi_ref_dot", "phi_ref_ddot", "theta_ref_dot", "theta_ref_ddot")
    law = staticmethod(reference_derivatives)

    # Read-only: step() uses the coefficients computed at construction.
    dt = ReadOnly()
    omega_f = ReadOnly()

    def __init__(self, dt: float, omega_f: float = 40.0) -> None:
        init_readonly(self, "dt", positive("dt", dt))
        init_readonly(self, "omega_f", positive("omega_f", omega_f))
        self.bind(_law_constants(self.omega_f, self.dt), state=(0.0,) * 7)

    def noise_gain(self) -> tuple[float, float]:
        """Std of (first, second) derivative output per unit std of white input noise.

        From the discrete model in :func:`standard_form`: the state covariance P
        solves P = A P Aᵀ + B Bᵀ and each output has variance c P cᵀ + d².
        For dt = 1 ms and omega_f = 40 rad/s: about (4.0, 1.64e3) (the second
        derivative has a direct feed-through of about omega_f² from the input).
        """
        from scipy.linalg import solve_discrete_lyapunov
        A, B, C, D = standard_form(self.omega_f, self.dt)
        P = solve_discrete_lyapunov(A, np.outer(B, B))
        return tuple(float(math.sqrt(C[i] @ P @ C[i] + D[i] ** 2)) for i in range(2))

    def frequency_response(self, w: float) -> tuple[complex, complex]:
        """Complex gains (u -> first derivative, u -> second derivative) at w rad/s."""
        A, B, C, D = standard_form(self.omega_f, self.dt)
        z = np.exp(1j * w * self.dt)
        x = np.linalg.solve(z * np.eye(2) - A, B)
        h = C @ x + D
        return complex(h[0]), complex(h[1])
