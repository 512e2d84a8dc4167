"""Reference roll and pitch from the horizontal position errors, eq. (5)-(6).

PD law, consistent signs (paper notes §3, decided), e = ref - measured:

    u_x =   Kp_x e_x + Kd_x D_x
    u_y = -(Kp_y e_y + Kd_y D_y)

where the derivative term D is

* ``derivative="error_rate"`` (eq. 5): D_x = x_ref' - x',  D_y = y_ref' - y';
* ``derivative="velocity"`` ([3]):      D_x = -x',          D_y = -y'
  (so that theta_ref = kp (x_ref - x) - kd x' as in [3]).

``signs="printed"`` reproduces the printed eq. (5) instead,
u_x = -Kp_x e_x + Kd_x D_x, u_y = Kp_y e_y - Kd_y D_y, which is positive
feedback on the position (kept for the test that shows it diverges).

Then eq. (6) with the measured yaw (``rotate_by_yaw=True``):

    phi_ref   =  u_y cos(psi) + u_x sin(psi)
    theta_ref = -u_y sin(psi) + u_x cos(psi)

or, in the world frame (``rotate_by_yaw=False``, [3]), phi_ref = u_y and
theta_ref = u_x. When ``max_tilt`` (rad) is set, each angle is limited to
[-max_tilt, max_tilt]; it is ``None`` (no limit) by default, as in the paper.
The gains arrive on ports (from a FuzzyGainScheduler or FixedGains block).
"""
from __future__ import annotations

import math

from ._validate import ReadOnly, bad_input, choice, init_readonly, positive

_cos = math.cos
_sin = math.sin
_isfinite = math.isfinite

DERIVATIVES = ("error_rate", "velocity")
SIGNS = ("consistent", "printed")


class ReferenceAttitude:
    """PD position loop producing phi_ref and theta_ref (rad)."""

    inputs = ("x_ref", "y_ref", "vx_ref", "vy_ref", "x", "y", "vx", "vy", "psi",
              "kp_x", "kd_x", "kp_y", "kd_y")
    outputs = ("phi_ref", "theta_ref")

    # Read-only: step() uses the factors derived from them at construction
    # (rotate_by_yaw and max_tilt are read by step() and may be reassigned).
    derivative = ReadOnly()
    signs = ReadOnly()

    def __init__(self, derivative: str = "error_rate", rotate_by_yaw: bool = True,
                 max_tilt: float | None = None, signs: str = "consistent") -> None:
        init_readonly(self, "derivative", choice("derivative", derivative, DERIVATIVES))
        if not isinstance(rotate_by_yaw, bool):
            raise ValueError(f"rotate_by_yaw must be True or False, got {rotate_by_yaw!r}")
        self.rotate_by_yaw = rotate_by_yaw
        if max_tilt is not None:
            max_tilt = positive("max_tilt", max_tilt)
            if max_tilt >= math.pi / 2:
                raise ValueError(f"max_tilt must be < pi/2 rad, got {max_tilt!r}")
        self.max_tilt = max_tilt
        init_readonly(self, "signs", choice("signs", signs, SIGNS))
        self._use_ref_rate = 1.0 if self.derivative == "error_rate" else 0.0
        self._sp = -1.0 if self.signs == "printed" else 1.0  # sign of the P terms

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def step(self, t, x_ref, y_ref, vx_ref, vy_ref, x, y, vx, vy, psi,
             kp_x, kd_x, kp_y, kd_y):
        r = self._use_ref_rate
        dx = r * vx_ref - vx
        dy = r * vy_ref - vy
        sp = self._sp
        u_x = sp * kp_x * (x_ref - x) + kd_x * dx
        u_y = -(sp * kp_y * (y_ref - y) + kd_y * dy)
        if self.rotate_by_yaw:
            c = _cos(psi)
            s = _sin(psi)
            phi_ref = u_y * c + u_x * s
            theta_ref = -u_y * s + u_x * c
        else:
            phi_ref = u_y
            theta_ref = u_x
        if not _isfinite(phi_ref + theta_ref + psi):
            raise bad_input("ReferenceAttitude", self.inputs,
                            (x_ref, y_ref, vx_ref, vy_ref, x, y, vx, vy, psi,
                             kp_x, kd_x, kp_y, kd_y))
        m = self.max_tilt
        if m is not None:
            if phi_ref > m:
                phi_ref = m
            elif phi_ref < -m:
                phi_ref = -m
            if theta_ref > m:
                theta_ref = m
            elif theta_ref < -m:
                theta_ref = -m
        return (phi_ref, theta_ref)
