"""Control allocation: the inverse of the X-type mixer, eq. (2).

With Wi = Omega_i², a = l / sqrt(2), A = U1 / Ct, B = U2 / (a Ct),
C = U3 / (a Ct), D = U4 / Cd:

    W1 = (A + B + C - D) / 4      W2 = (A + B - C + D) / 4
    W3 = (A - B - C - D) / 4      W4 = (A - B + C + D) / 4

Each Wi is limited to [0, Omega_max²] and Omega_i = sqrt(Wi). The output
``saturated`` is 1.0 when any Wi was limited by more than rounding
(1e-9 Omega_max², about 0.0008 N of thrust) -- the commanded U1..U4 are then
not reproduced by the plant -- else 0.0.
"""
from __future__ import annotations

import math

from ._validate import ReadOnly, bad_input, init_readonly
from .parameters import QuadcopterParameters, as_parameters

_sqrt = math.sqrt
_isfinite = math.isfinite


class Allocation:
    """U1..U4 (N, N·m) to rotor-speed commands Omega1..Omega4 (rad/s)."""

    inputs = ("U1", "U2", "U3", "U4")
    outputs = ("Omega1", "Omega2", "Omega3", "Omega4", "saturated")

    #: read-only: step() uses the coefficients precomputed at construction.
    params = ReadOnly()

    def __init__(self, params: QuadcopterParameters | None = None) -> None:
        p = init_readonly(self, "params", as_parameters(params))
        a = p.arm
        self._kA = 0.25 / p.Ct
        self._kB = 0.25 / (a * p.Ct)
        self._kD = 0.25 / p.Cd
        self._wmax = p.Omega_max ** 2
        self._wtol = 1e-9 * self._wmax
        #: number of steps with a saturated command since the last reset.
        self.saturation_count = 0

    def reset(self) -> None:
        self.saturation_count = 0

    def step(self, t, U1, U2, U3, U4):
        A = U1 * self._kA
        B = U2 * self._kB
        C = U3 * self._kB
        D = U4 * self._kD
        w1 = A + B + C - D
        w2 = A + B - C + D
        w3 = A - B - C - D
        w4 = A - B + C + D
        if not _isfinite(w1 + w2 + w3 + w4 + B + D):
            raise bad_input("Allocation", self.inputs, (U1, U2, U3, U4))
        wmax = self._wmax
        tol = self._wtol
        sat = 0.0
        # the four rotors are unrolled on purpose for speed (no loop, no calls)
        if w1 < 0.0:
            if w1 < -tol:
                sat = 1.0
            w1 = 0.0
        elif w1 > wmax:
            if w1 > wmax + tol:
                sat = 1.0
            w1 = wmax
        if w2 < 0.0:
            if w2 < -tol:
                sat = 1.0
            w2 = 0.0
        elif w2 > wmax:
            if w2 > wmax + tol:
                sat = 1.0
            w2 = wmax
        if w3 < 0.0:
            if w3 < -tol:
                sat = 1.0
            w3 = 0.0
        elif w3 > wmax:
            if w3 > wmax + tol:
                sat = 1.0
            w3 = wmax
        if w4 < 0.0:
            if w4 < -tol:
                sat = 1.0
            w4 = 0.0
        elif w4 > wmax:
            if w4 > wmax + tol:
                sat = 1.0
            w4 = wmax
        if sat:
            self.saturation_count += 1
        return (_sqrt(w1), _sqrt(w2), _sqrt(w3), _sqrt(w4), sat)
