"""The altitude loop under the adaptive thrust law (not from the paper).

The law of ``fuzzy_adaptive`` and ``pd_adaptive``
(controllers/thrust_adaptive.py) has two states of its own, the reference
model's S3 and the mass estimate; it is linearised through its own
``step()`` (discrete, or its continuous-time limit) and closed around the
altitude loop of :data:`~cosim.analysis.linear_loops.INNER_LOOPS`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..signals import STATES
from .linear_controllers import ControllerLinearization, thrust_args
from .linear_loops import INNER_LOOPS, LinearLoop, delayed, generalized_plant, loop_states, zoh
from .linear_plant import GENERALIZED, OperatingPoint, PlantLinearization

#: The sample period at which the law's continuous-time limit is taken (s).
CONTINUOUS_LIMIT_STEP = 1e-6


def adaptive_law_matrices(block, point: OperatingPoint, refs: dict, T: float | None = None,
                          rel_step: float = 1e-4):
    """The adaptive thrust law linearised through its own ``step()`` at the
    point (reference model at S3, estimate at the model's mass):
    ``U1 = J x + H w`` and ``w[k+1] = F w[k] + G x[k]`` at the sample period
    ``T`` (the block resampled), ``w = (S3m, m_hat)``, ``x`` the twelve
    states. ``T=None``: the continuous-time law ``w' = F w + G x``, the limit
    of the discrete one (the matrix logarithm of its update at
    :data:`CONTINUOUS_LIMIT_STEP`). Returns ``(J, H, F, G)``. The law is
    linear in z, ż, S3m and m_hat near the point (|S3| < 1), so the central
    differences (step ``rel_step``, larger than the blocks' usual 1e-6 to
    keep the rounding of the 1 µs update small) are exact there."""
    from scipy.linalg import logm

    law = block.resampled(CONTINUOUS_LIMIT_STEP if T is None else T)
    x = dict(zip(STATES, map(float, point.x)))
    args = thrust_args(x, refs)
    names = tuple(law.inputs)
    law.start_at(0.0, law.params.m)
    y0 = law.step(0.0, *[args[n] for n in names])
    S3_0 = y0[law.outputs.index("S3")]
    w0 = np.array([S3_0, law.params.m])

    def call(v: dict, w: np.ndarray):
        law.start_at(*w)
        u = law.step(0.0, *[v[n] for n in names])[0]
        return u, np.array(law.law_state)

    J = np.zeros((1, 12))
    G = np.zeros((2, 12))
    for j, n in enumerate(STATES):
        if n not in names:
            continue
        h = rel_step * max(1.0, abs(args[n]))
        (up, wp), (um, wm) = (call(dict(args, **{n: args[n] + d}), w0) for d in (h, -h))
        J[0, j] = (up - um) / (2 * h)
        G[:, j] = (wp - wm) / (2 * h)
    H = np.zeros((1, 2))
    F = np.zeros((2, 2))
    for i in range(2):
        h = rel_step * max(1.0, abs(w0[i]))
        dw = np.zeros(2)
        dw[i] = h
        (up, wp), (um, wm) = call(args, w0 + dw), call(args, w0 - dw)
        H[0, i] = (up - um) / (2 * h)
        F[:, i] = (wp - wm) / (2 * h)
    if T is not None:
        return J, H, F, G
    M = np.zeros((14, 14))
    M[:2, :2], M[:2, 2:], M[2:, 2:] = F, G, np.eye(12)
    L = np.real(logm(M)) / law.dt
    return J, H, L[:2, :2], L[:2, 2:]


@dataclass
class AdaptiveAltitudeLoop(LinearLoop):
    """The altitude loop (z, ż; U1) under the adaptive thrust law: the loop
    of :class:`LinearLoop` whose ``w`` are the law's states (S3m, m_hat),
    ``u = Mx x + Mw w``. Loop transfers and gain margins are those of the
    whole dynamic law (``gain`` scales its output)."""

    gain: float = 1.0

    def closed_loop_matrix(self) -> np.ndarray:
        Mx, Mw, Af, Bf = self.ref_path(None)
        return np.vstack([np.hstack([self.A + self.gain * self.B @ Mx, self.gain * self.B @ Mw]),
                          np.hstack([Bf, Af])])

    def discrete_matrix(self, T: float, extra_delay: int = 0) -> np.ndarray:
        Ad, Bd = zoh(self.A, self.B, T)
        Aa, Ba, Ca = delayed(Ad, Bd, extra_delay)
        Mx, Mw, Fd, Fb = self.ref_path(T)
        k = self.gain
        return np.vstack([np.hstack([Aa + k * Ba @ Mx @ Ca, k * Ba @ Mw]),
                          np.hstack([Fb @ Ca, Fd])])

    def loop_transfer(self):
        """L(s) = -(law)(plant), broken at the plant input U1."""
        import control
        Mx, Mw, Af, Bf = self.ref_path(None)
        n, nw = self.A.shape[0], Af.shape[0]
        A = np.block([[self.A, np.zeros((n, nw))], [Bf, Af]])
        B = np.vstack([self.B, np.zeros((nw, 1))])
        return control.ss(A, B, -self.gain * np.hstack([Mx, Mw]), np.zeros((1, 1)),
                          name=f"L_{self.name}")

    def discrete_loop_transfer(self, T: float, extra_delay: int = 0):
        import control
        Ad, Bd = zoh(self.A, self.B, T)
        Aa, Ba, Ca = delayed(Ad, Bd, extra_delay)
        Mx, Mw, Fd, Fb = self.ref_path(T)
        n, nw = Aa.shape[0], Fd.shape[0]
        A = np.block([[Aa, np.zeros((n, nw))], [Fb @ Ca, Fd]])
        B = np.vstack([Ba, np.zeros((nw, 1))])
        return control.ss(A, B, -self.gain * np.hstack([Mx @ Ca, Mw]), np.zeros((1, 1)), dt=T,
                          name=f"Ld_{self.name}")

    def scaled(self, k: float) -> "AdaptiveAltitudeLoop":
        """The loop with the law's whole output (static and dynamic part) scaled by ``k``."""
        import copy
        lp = copy.copy(self)
        lp.gain = k * self.gain
        return lp


def adaptive_altitude_loop(plant: PlantLinearization, ctrl: ControllerLinearization, block,
                           point: OperatingPoint, name: str = "altitude_adaptive"
                           ) -> AdaptiveAltitudeLoop:
    """The altitude loop of :data:`INNER_LOOPS` closed with the adaptive
    thrust law ``block`` (AdaptiveThrustHSMC) and its two states, the
    attitude references held: 4 closed-loop states (z, ż, S3m, m_hat), and
    U1's lag state with a rotor lag (:func:`generalized_plant`)."""
    gp = generalized_plant(plant, ctrl)
    states, u, _ = INNER_LOOPS["altitude"]
    states = loop_states(gp, states, (u,))
    idx = gp.index(states)
    j = GENERALIZED.index(u)
    refs = ctrl.refs

    def ref_path(T: float | None):
        J, H, F, G = adaptive_law_matrices(block, point, refs, T)
        return gp.over(J)[:, idx], H, F, gp.over(G)[:, idx]

    return AdaptiveAltitudeLoop(name=name, states=states, inputs=(u,),
                                A=gp.A[np.ix_(idx, idx)], B=gp.B[idx, j:j + 1],
                                Mx=ref_path(None)[0], ref_path=ref_path)
