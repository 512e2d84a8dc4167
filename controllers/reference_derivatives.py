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

import math

import numpy as np
from scipy.linalg import expm, solve_discrete_lyapunov

from ._validate import ReadOnly, bad_input, init_readonly, positive

_isfinite = math.isfinite


def discretize(omega_f: float, dt: float):
    """Exact first-order-hold discretisation of the filter.

    Returns (Phi, Gamma_a, Gamma_b): Phi = e^(A dt), Gamma_a = int_0^dt e^(A s) ds B,
    Gamma_b = (1/dt) int_0^dt e^(A (dt - s)) B s ds, from one matrix exponential
    of the block matrix [[A, B, 0], [0, 0, 1], [0, 0, 0]] dt.
    """
    w = omega_f
    M = np.zeros((4, 4))
    M[:2, :2] = [[0.0, 1.0], [-w * w, -2.0 * w]]
    M[1, 2] = w * w
    M[2, 3] = 1.0
    E = expm(M * dt)
    return E[:2, :2], E[:2, 2], E[:2, 3] / dt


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


class ReferenceDerivatives:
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

    # Read-only: step() uses the coefficients computed at construction.
    dt = ReadOnly()
    omega_f = ReadOnly()

    def __init__(self, dt: float, omega_f: float = 40.0) -> None:
        init_readonly(self, "dt", positive("dt", dt))
        init_readonly(self, "omega_f", positive("omega_f", omega_f))
        Phi, Ga, Gb = discretize(self.omega_f, self.dt)
        self._a11, self._a12 = float(Phi[0, 0]), float(Phi[0, 1])
        self._a21, self._a22 = float(Phi[1, 0]), float(Phi[1, 1])
        self._g1, self._g2 = float(Ga[0]), float(Ga[1])
        self._h1, self._h2 = float(Gb[0]), float(Gb[1])
        self._w2 = self.omega_f ** 2
        self._2w = 2.0 * self.omega_f
        # step() reads all its coefficients with one attribute lookup
        self._coefficients = (self._a11, self._a12, self._a21, self._a22, self._g1, self._g2,
                              self._h1, self._h2, self._w2, self._2w)
        self.reset()

    def reset(self) -> None:
        self._started = False
        self._p1 = self._p2 = self._q1 = self._q2 = 0.0
        self._up = self._uq = 0.0

    def noise_gain(self) -> tuple[float, float]:
        """Std of (first, second) derivative output per unit std of white input noise.

        From the discrete model in :func:`standard_form`: the state covariance P
        solves P = A P Aᵀ + B Bᵀ and each output has variance c P cᵀ + d².
        For dt = 1 ms and omega_f = 40 rad/s: about (4.0, 1.64e3) (the second
        derivative has a direct feed-through of about omega_f² from the input).
        """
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

    def step(self, t, phi_ref, theta_ref):
        if not self._started:
            if not _isfinite(phi_ref + theta_ref):
                raise bad_input("ReferenceDerivatives", self.inputs, (phi_ref, theta_ref))
            self._p1, self._p2, self._up = phi_ref, 0.0, phi_ref
            self._q1, self._q2, self._uq = theta_ref, 0.0, theta_ref
            self._started = True
            return (0.0, 0.0, 0.0, 0.0)
        a11, a12, a21, a22, g1, g2, h1, h2, w2, w2w = self._coefficients
        # the two angles are unrolled on purpose for speed (no loop, no calls)
        p1, p2, u0 = self._p1, self._p2, self._up
        du = phi_ref - u0
        p1, p2 = (a11 * p1 + a12 * p2 + g1 * u0 + h1 * du,
                  a21 * p1 + a22 * p2 + g2 * u0 + h2 * du)
        q1, q2, v0 = self._q1, self._q2, self._uq
        dv = theta_ref - v0
        q1, q2 = (a11 * q1 + a12 * q2 + g1 * v0 + h1 * dv,
                  a21 * q1 + a22 * q2 + g2 * v0 + h2 * dv)
        p_dd = w2 * (phi_ref - p1) - w2w * p2
        q_dd = w2 * (theta_ref - q1) - w2w * q2
        if not _isfinite(p_dd + q_dd):
            raise bad_input("ReferenceDerivatives", self.inputs, (phi_ref, theta_ref))
        self._p1, self._p2, self._up = p1, p2, phi_ref
        self._q1, self._q2, self._uq = q1, q2, theta_ref
        return (p2, p_dd, q2, q_dd)
