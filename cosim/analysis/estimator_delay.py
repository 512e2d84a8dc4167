"""The position loop with the estimator's delay: how much phase and gain
margin the position fix's latency and its sample-and-hold take.

The horizontal position loop (:func:`~cosim.analysis.linear_loops.position_loop`,
the fuzzy gains frozen at the operating point) is broken at the x position
measurement: the controllers (ReferenceAttitude, the thrust HSMC, the
reference-derivative filter) read x through an input m, everything else is
closed, P(s) = x(s) / m(s) and L(s) = -P(s) (closing m = x gives the loop
back; the y axis is decoupled from x at the point, so breaking one axis
while the other is delayed alike changes nothing). A position measurement
taken ``latency`` seconds ago and held over the fix period T_f multiplies
L by

    D(s) = exp(-s latency) (1 - exp(-s T_f)) / (s T_f),
    |D(jw)| = |sinc(w T_f / 2)|,   arg D(jw) = -w (latency + T_f / 2),

so the delay alone lowers the phase margin by w_c latency at an unchanged
gain crossover w_c. The margins of L D are found on L's exact frequency
response (no approximation of the delay) and checked by python-control on L
times a Padé approximant of the whole delay latency + T_f / 2.

Through the EKF the latency does not reach the loop: the estimate is
propagated with the IMU, and a delayed fix only corrects its error (its
innovation is taken against the estimate of the fix's time), so to first
order the estimate follows the loop's own motion without delay (x_est =
x + e, with e independent of the motion) and the loop keeps the margins it
has without delay. The rows with the delay are the loop flying on the fix
itself: what the latency would take without the IMU's bridge.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.optimize import brentq

from .linear_loops import LinearLoop

__all__ = ["measurement_loop", "hold_delay", "delayed_margins", "pade_margins",
           "estimator_delay_section"]

#: the frequency grid the crossings are searched on (rad/s)
OMEGA = np.geomspace(1e-3, 1e3, 2001)
#: the order of the Padé approximant of the python-control check
PADE_ORDER = 6


def measurement_loop(loop: LinearLoop, state: str = "x"):
    """L(s) = -x(s) / m(s) of ``loop`` (a position loop with its
    reference-derivative filter) broken at the measurement of ``state``:
    a python-control state-space system."""
    import control
    Mx, Mw, Af, Bf = loop.ref_path(None)
    i = loop.states.index(state)
    Mx0, Bf0 = Mx.copy(), Bf.copy()
    Mx0[:, i] = 0.0
    Bf0[:, i] = 0.0
    A = np.block([[loop.A + loop.B @ Mx0, loop.B @ Mw], [Bf0, Af]])
    B = np.concatenate([loop.B @ Mx[:, i], Bf[:, i]])[:, None]
    C = np.zeros((1, A.shape[0]))
    C[0, i] = -1.0
    return control.ss(A, B, C, np.zeros((1, 1)), name=f"L_{loop.name}_{state}")


def hold_delay(omega, latency: float, period: float = 0.0) -> np.ndarray:
    """D(jw) of a measurement delayed by ``latency`` (s) and held over
    ``period`` (s; 0: not held) at the frequencies ``omega`` (rad/s)."""
    w = np.asarray(omega, dtype=float)
    hold = np.sinc(w * period / (2.0 * math.pi))  # numpy's sinc(x) = sin(pi x) / (pi x)
    return hold * np.exp(-1j * w * (latency + period / 2.0))


def _response(L, omega: np.ndarray) -> np.ndarray:
    """L(jw) over ``omega`` (rad/s)."""
    A, B, C = (np.asarray(m) for m in (L.A, L.B, L.C))
    w = np.asarray(omega, dtype=float)[:, None, None]
    return (C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B))[:, 0, 0]


def delayed_margins(L, latency: float = 0.0, period: float = 0.0,
                    response: np.ndarray | None = None) -> dict:
    """The gain margin (ratio; inf without a phase crossover), the phase
    margin (deg) and their crossover frequencies (rad/s) of L(s) D(s)
    (:func:`hold_delay`), from the exact frequency response: the smallest
    phase margin over the gain crossovers and the smallest gain margin over
    the phase crossovers of :data:`OMEGA`, each refined by root finding
    (``response``: L's over :data:`OMEGA`, if already computed)."""
    def value(w: float) -> complex:
        return complex(_response(L, [w])[0] * hold_delay([w], latency, period)[0])

    resp = (_response(L, OMEGA) if response is None else response) * hold_delay(
        OMEGA, latency, period)
    mag = np.log(np.abs(resp))
    phase = np.unwrap(np.angle(resp))
    out = {"gain": math.inf, "phase_deg": math.inf, "gain_crossover_rad_s": math.nan,
           "phase_crossover_rad_s": math.nan}
    for k in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:])):
        w = brentq(lambda v: math.log(abs(value(v))), OMEGA[k], OMEGA[k + 1], xtol=1e-14)
        pm = math.degrees(math.atan2(value(w).imag, value(w).real)) % 360.0 - 180.0
        if pm < out["phase_deg"]:
            out["phase_deg"], out["gain_crossover_rad_s"] = pm, w
    turns = np.floor((phase + math.pi) / (2.0 * math.pi))  # phase crossings of -180 deg (mod 360)
    for k in np.flatnonzero(turns[:-1] != turns[1:]):
        target = (2.0 * max(turns[k], turns[k + 1]) - 1.0) * math.pi
        w = brentq(lambda v: _unwrapped(value(v), phase[k]) - target, OMEGA[k], OMEGA[k + 1],
                   xtol=1e-14)
        gm = 1.0 / abs(value(w))
        if gm < out["gain"]:
            out["gain"], out["phase_crossover_rad_s"] = gm, w
    return out


def _unwrapped(v: complex, phase0: float) -> float:
    """The phase of ``v`` (rad) unwrapped next to ``phase0`` (the grid's,
    dense enough that the phase moves by less than pi between two points)."""
    p = math.atan2(v.imag, v.real)
    return p + 2.0 * math.pi * round((phase0 - p) / (2.0 * math.pi))


def pade_margins(L, delay: float, order: int = PADE_ORDER) -> dict:
    """python-control's margins of L(s) times a Padé approximant of
    exp(-s ``delay``) (the check of :func:`delayed_margins`)."""
    import control
    num, den = control.pade(delay, order)
    with warnings.catch_warnings(), np.errstate(over="ignore"):  # its polynomials far out
        warnings.simplefilter("ignore", UserWarning)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(L * control.tf(num, den))
    return {"gain": float(gm), "phase_deg": float(pm), "gain_crossover_rad_s": float(wgc),
            "phase_crossover_rad_s": float(wpc)}


def estimator_delay_section(loop: LinearLoop, latency: float, rate: float) -> dict:
    """The report's ``estimator_delay`` entry for the position ``loop`` and
    a position fix of ``latency`` (s) at ``rate`` (Hz): the margins without
    delay, with the latency, and with the latency and the sample-and-hold,
    what each takes, the largest pure delay the loop tolerates (its phase
    margin over its gain crossover), and the Padé check."""
    L = measurement_loop(loop)
    latency, period, response = float(latency), 1.0 / float(rate), _response(L, OMEGA)
    rows = {"none": delayed_margins(L, response=response),
            "latency": delayed_margins(L, latency, response=response),
            "latency_and_hold": delayed_margins(L, latency, period, response)}
    none = rows["none"]
    for row in rows.values():
        row["phase_taken_deg"] = none["phase_deg"] - row["phase_deg"]
    return {
        "model": ("x position loop broken at the x measurement (the fuzzy gains frozen at the "
                  "point), the measurement delayed by the fix's latency and held over its "
                  "period; through the EKF (IMU-propagated) the loop keeps the margins of the "
                  "row without delay, the delayed rows are the loop flying on the fix itself"),
        "latency_s": latency, "fix_period_s": period, "margins": rows,
        "delay_margin_s": math.radians(none["phase_deg"]) / none["gain_crossover_rad_s"],
        "pade_check": {"order": PADE_ORDER, "delay_s": latency + period / 2.0,
                       **pade_margins(L, latency + period / 2.0)},
    }
