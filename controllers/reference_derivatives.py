"""First and second derivatives of phi_ref and theta_ref for eq. (11)-(12).

Differentiator: per angle, a critically damped second-order state-variable
filter with bandwidth omega_f (rad/s),

    x1' = x2,   x2' = omega_f² (u - x1) - 2 omega_f x2,

i.e. X1(s)/U(s) = omega_f² / (s + omega_f)². Its states give the filtered
first derivative ``x2`` and second derivative ``omega_f² (u - x1) - 2 omega_f x2``
of the input u. It is discretised exactly (matrix exponential) for an input
held constant over each sample period dt (zero-order hold). At step k the
outputs are computed from the state and the current input u_k, then the state
advances to k+1, so the outputs respond to u_k without a sample of delay.

Start-up: at the first sample after construction or ``reset()`` the state is
set to x1 = u_0, x2 = 0, so both derivatives start at 0 (no start-up kick from
a non-zero initial angle).

Behaviour (tested in tests/test_reference_derivatives.py):
* exact (to rounding) on ramps after the transient: first derivative = slope,
  second derivative = 0; the transient decays like (1 + omega_f t) e^(-omega_f t);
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

from ._validate import bad_input, positive

_isfinite = math.isfinite


def discretize(omega_f: float, dt: float):
    """Exact ZOH discretisation of the filter: returns (Ad, Bd) as 2x2, 2-vectors."""
    w = omega_f
    A = np.array([[0.0, 1.0], [-w * w, -2.0 * w]])
    B = np.array([0.0, w * w])
    M = np.zeros((3, 3))
    M[:2, :2] = A
    M[:2, 2] = B
    E = expm(M * dt)
    return E[:2, :2], E[:2, 2]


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

    def __init__(self, dt: float, omega_f: float = 40.0) -> None:
        self.dt = positive("dt", dt)
        self.omega_f = positive("omega_f", omega_f)
        Ad, Bd = discretize(self.omega_f, self.dt)
        self._Ad = Ad
        self._Bd = Bd
        self._a11, self._a12 = float(Ad[0, 0]), float(Ad[0, 1])
        self._a21, self._a22 = float(Ad[1, 0]), float(Ad[1, 1])
        self._b1, self._b2 = float(Bd[0]), float(Bd[1])
        self._w2 = self.omega_f ** 2
        self._2w = 2.0 * self.omega_f
        self.reset()

    def reset(self) -> None:
        self._started = False
        self._p1 = self._p2 = self._q1 = self._q2 = 0.0

    def noise_gain(self) -> tuple[float, float]:
        """Std of (first, second) derivative output per unit std of white input noise.

        From the discrete model: with state covariance P solving
        P = Ad P Adᵀ + Bd Bdᵀ, the outputs y = C x + D u have variance
        C P Cᵀ + D², C = [[0, 1], [-w², -2w]], D = [0, w²].
        """
        P = solve_discrete_lyapunov(self._Ad, np.outer(self._Bd, self._Bd))
        w = self.omega_f
        out = []
        for C, D in (((0.0, 1.0), 0.0), ((-w * w, -2.0 * w), w * w)):
            C = np.array(C)
            out.append(float(math.sqrt(C @ P @ C + D * D)))
        return out[0], out[1]

    def step(self, t, phi_ref, theta_ref):
        if not self._started:
            if not _isfinite(phi_ref + theta_ref):
                raise bad_input("ReferenceDerivatives", self.inputs, (phi_ref, theta_ref))
            self._p1, self._p2 = phi_ref, 0.0
            self._q1, self._q2 = theta_ref, 0.0
            self._started = True
        p1, p2, q1, q2 = self._p1, self._p2, self._q1, self._q2
        w2, w2w = self._w2, self._2w
        p_dd = w2 * (phi_ref - p1) - w2w * p2
        q_dd = w2 * (theta_ref - q1) - w2w * q2
        if not _isfinite(p_dd + q_dd):
            raise bad_input("ReferenceDerivatives", self.inputs, (phi_ref, theta_ref))
        a11, a12, a21, a22, b1, b2 = (self._a11, self._a12, self._a21, self._a22,
                                      self._b1, self._b2)
        self._p1 = a11 * p1 + a12 * p2 + b1 * phi_ref
        self._p2 = a21 * p1 + a22 * p2 + b2 * phi_ref
        self._q1 = a11 * q1 + a12 * q2 + b1 * theta_ref
        self._q2 = a21 * q1 + a22 * q2 + b2 * theta_ref
        return (p2, p_dd, q2, q_dd)
