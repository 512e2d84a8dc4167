"""The nonlinear check of the loops: a describing function for each saturation.

Each inner loop is written around one saturation (:class:`SatLoop`): the
sliding-mode law's ``K sat(s)`` term (:func:`smc_sat_loop`) and the thrust
limit around the altitude loop (:func:`thrust_limit_loop`); a limit cycle is
predicted where the loop's linear element meets the -1/N(a) locus of the
saturation's describing function, continuous or sampled.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..signals import STATES
from .linear_controllers import IDX, linearize_controllers, thrust_args
from .linear_loops import INNER_LOOPS, LinearLoop, delayed, zoh
from .linear_plant import GENERALIZED, OperatingPoint


@dataclass
class SatLoop:
    """A loop written around one saturation: ``x' = A x + B (G0 x + k w)``,
    ``sigma = S x``, ``w = limit * sat(sigma / limit)``. The linear element
    seen by the nonlinearity in the form 1 + H N = 0 is H = -S (sI - A - B G0)^-1 B k.
    """

    name: str
    nonlinearity: str
    A: np.ndarray
    B: np.ndarray
    G0: np.ndarray
    k: np.ndarray
    S: np.ndarray
    limit: float

    def H(self):
        import control
        return control.ss(self.A + self.B @ self.G0, self.B @ self.k, -self.S,
                          np.zeros((1, 1)), name=f"H_{self.name}")

    def H_discrete(self, T: float, extra_delay: int = 0):
        """Sampled version: the command (G0 x + k w) held over each step."""
        import control
        Ad, Bd = zoh(self.A, self.B, T)
        Aa, Ba, Ca = delayed(Ad, Bd, extra_delay)
        return control.ss(Aa + Ba @ self.G0 @ Ca, Ba @ self.k, -self.S @ Ca,
                          np.zeros((1, 1)), dt=T, name=f"Hd_{self.name}")


def smc_sat_loop(loop: LinearLoop, blocks: dict, point: OperatingPoint, refs: dict,
                 s_name: str) -> SatLoop:
    """Split a SISO SMC loop into its linear part and the K sat(s) term, from
    the block itself: the gain with |s| > 1 (sat constant) is G0, the
    difference to the linear-region gain is k · dS/dx."""
    name = loop.name
    states, u, _ = INNER_LOOPS[name]
    idx = [IDX[s] for s in states]  # the controller's states (the loop may add a lag)
    x0 = np.asarray(point.x, float)
    ctrl0 = linearize_controllers(blocks, point, refs)
    S12 = ctrl0.S[s_name][idx]
    # move along S so that s = 2 (outside the linear region)
    shift = np.zeros(12)
    shift[idx] = 2.0 * S12 / float(S12 @ S12)
    p_sat = OperatingPoint(x=x0 + shift, omega=point.omega, dU=point.dU, label="sat",
                           m_payload=point.m_payload, rotor=point.rotor)
    ctrl1 = linearize_controllers(blocks, p_sat, refs)
    j = GENERALIZED.index(u)
    pad = np.zeros(len(loop.states) - len(idx))  # the lag state: read by no controller
    S = np.concatenate([S12, pad])
    G = np.concatenate([ctrl0.K_U[j, idx], pad])
    G0 = np.concatenate([ctrl1.K_U[j, idx], pad])
    k = float((G - G0) @ S / (S @ S))
    return SatLoop(name=name, nonlinearity=f"sat({s_name})", A=loop.A, B=loop.B,
                   G0=G0[None, :], k=np.array([[k]]), S=S[None, :], limit=1.0)


def thrust_limit_loop(loop: LinearLoop, blocks: dict, point: OperatingPoint,
                      refs: dict) -> SatLoop:
    """The U1 limit around the altitude loop: w = U1 applied deviation,
    sigma = commanded deviation. The limits come from the HSMC block (its
    output for a very large error); the saturation is taken symmetric with
    the nearer limit (conservative)."""
    hsmc = blocks["thrust_hsmc"]
    x = dict(zip(STATES, map(float, point.x)))
    args = thrust_args(x, refs)
    hsmc.reset()
    U0 = hsmc.step(0.0, *[args[n] for n in hsmc.inputs])[0]
    hi_args = dict(args, z_ref=args["z"] + 1e4)
    lo_args = dict(args, z_ref=args["z"] - 1e4)
    U_hi = hsmc.step(0.0, *[hi_args[n] for n in hsmc.inputs])[0]
    U_lo = hsmc.step(0.0, *[lo_args[n] for n in hsmc.inputs])[0]
    hsmc.reset()
    limit = min(U_hi - U0, U0 - U_lo)
    return SatLoop(name="altitude_U1", nonlinearity="U1 limit", A=loop.A, B=loop.B,
                   G0=np.zeros_like(loop.Mx), k=np.ones((1, 1)), S=loop.Mx.copy(), limit=float(limit))


def frequency_response(sys, points) -> np.ndarray:
    """SISO ``C (pI - A)^-1 B + D`` at the complex ``points`` (s or z),
    batched with numpy (python-control evaluates point by point)."""
    A, B, C, D = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
    pts = np.asarray(points, complex).ravel()
    n = A.shape[0]
    if n == 0:
        return np.full(pts.shape, complex(D[0, 0]))
    M = pts[:, None, None] * np.eye(n)[None] - A[None]
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (len(pts), n, 1)))
    return (C[None].astype(complex) @ X)[:, 0, 0] + D[0, 0]


def _sat_df(a, limit: float):
    import control
    F = control.saturation_nonlinearity(limit)
    return np.real(np.atleast_1d(control.describing_function(F, np.atleast_1d(a))))


def describing_function_check(sl: SatLoop, T: float | None = None, extra_delay: int = 0,
                              n_freq: int = 4000) -> dict:
    """Predict a limit cycle: intersections of H(jω) (or H(e^{jωT})) with
    -1/N(a), N the describing function of the saturation
    (``control.describing_function``). For a saturation N is real in (0, 1],
    so an intersection is a crossing of the negative real axis at Re H <= -1.
    """
    if T is None:
        H = sl.H()
        w = np.geomspace(1e-3, 1e4, n_freq)
        Hw = frequency_response(H, 1j * w)
    else:
        H = sl.H_discrete(T, extra_delay)
        w = np.geomspace(1e-3, math.pi / T, n_freq)
        Hw = frequency_response(H, np.exp(1j * w * T))
    found = []
    im = Hw.imag
    for i in range(len(w) - 1):
        if im[i] == 0.0 or im[i] * im[i + 1] < 0:
            f = 0.0 if im[i] == im[i + 1] else im[i] / (im[i] - im[i + 1])
            re = Hw[i].real + f * (Hw[i + 1].real - Hw[i].real)
            wc = w[i] + f * (w[i + 1] - w[i])
            if re <= -1.0:
                # amplitude with N(a) = -1/re
                target = -1.0 / re
                lo, hi = sl.limit, sl.limit * 1e6
                for _ in range(200):
                    mid = math.sqrt(lo * hi)
                    if _sat_df(mid, sl.limit)[0] > target:
                        lo = mid
                    else:
                        hi = mid
                found.append({"amplitude": float(math.sqrt(lo * hi)), "frequency_rad_s": float(wc),
                              "re_H": float(re)})
    # closest approach of H to the -1/N locus (the real axis left of -1)
    left = Hw.real <= -1.0
    dist = np.where(left, np.abs(Hw.imag), np.hypot(Hw.real + 1.0, Hw.imag))
    return {"nonlinearity": sl.nonlinearity, "limit": sl.limit,
            "sample_step_s": T, "limit_cycle_predicted": bool(found),
            "intersections": found,
            "min_distance_to_locus": float(np.min(dist)),
            "max_abs_H": float(np.max(np.abs(Hw)))}

