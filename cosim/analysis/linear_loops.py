"""The linear loops: the linearised controllers closed around the FMU's A and B.

The inner loops (roll, pitch, yaw under the attitude SMC, altitude under the
HSMC), the horizontal position loop (ReferenceAttitude with frozen gains and
the ReferenceDerivatives filter around them), continuous and sampled: poles,
damping, margins, the largest stable step.

Conventions
-----------
* A controller is linearised to ``u = u0 + K (x - x0)``
  (:mod:`cosim.analysis.linear_controllers`); the loop is broken at the
  plant input, so the loop transfer function is ``L(s) = -K (sI - A)^-1 B``
  and the closed loop is ``A + B K``.
* Sampled loops: the controller reads the plant outputs of communication
  point t_k, its command is held (zero-order hold) over [t_k, t_k + T] while
  the plant FMU steps, and first shows in the plant outputs at t_{k+1}: this
  is ``x_{k+1} = Ad x_k + Bd u_k``, ``u_k = K x_k`` (the master runs the plant
  last in each step). ``extra_delay`` adds whole steps of input delay on top.
* With a rotor lag the loops see the plant in generalized coordinates
  (:func:`generalized_plant`): the actual rotor speeds as the applied
  U1..U4 they give, one first-order lag state ``U<i>_lag`` per input; each
  inner loop has its own, the position loop those of U2 and U3.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ..signals import STATES
from .linear_controllers import ControllerLinearization, block_jacobian, jacobian_row
from .linear_plant import GENERALIZED, OperatingPoint, PlantLinearization

#: The lag states in generalized coordinates: U1..U4 as the actual rotor speeds give them.
U_LAGS = tuple(f"{u}_lag" for u in GENERALIZED)

#: The SISO inner loops: states, generalized input, controller output of
#: the sliding variable used by the describing-function check.
INNER_LOOPS = {
    "roll": (("phi", "phi_dot"), "U2", "s_phi"),
    "pitch": (("theta", "theta_dot"), "U3", "s_theta"),
    "yaw": (("psi", "psi_dot"), "U4", "s_psi"),
    "altitude": (("z", "vz"), "U1", "S3"),
}

#: States and inputs of the horizontal position loop (x, y through roll/pitch).
HORIZONTAL_STATES = ("x", "y", "phi", "theta", "vx", "vy", "phi_dot", "theta_dot")
HORIZONTAL_INPUTS = ("U2", "U3")


# --------------------------------------------------------------------------
# The plant the loops see: driven by the commanded U1..U4
# --------------------------------------------------------------------------

def generalized_B(plant: PlantLinearization, ctrl: ControllerLinearization) -> np.ndarray:
    """B with respect to the commanded U1..U4: B_Omega · dOmega/dU."""
    return plant.B[:, :4] @ ctrl.J_alloc


@dataclass
class GeneralizedPlant:
    """The plant driven by the commanded U1..U4 (through the allocation):
    ``x' = A x + B U_cmd`` over ``states``: the twelve of eq. (7), and with a
    rotor lag :data:`U_LAGS`, the applied U1..U4 as the actual rotor speeds w
    give them (U_lag = M w, M = dU/dw at the point, so that
    U_lag' = (U_cmd - U_lag) / tau_motor)."""

    states: tuple[str, ...]
    A: np.ndarray
    B: np.ndarray

    def over(self, row: np.ndarray) -> np.ndarray:
        """A row over :data:`STATES` (a controller's gains) over :attr:`states`
        (0 for the lag states, which no controller reads)."""
        row = np.atleast_2d(row)
        out = np.zeros((row.shape[0], len(self.states)))
        out[:, :len(STATES)] = row
        return out

    def index(self, names) -> list[int]:
        return [self.states.index(n) for n in names]


def generalized_plant(plant: PlantLinearization,
                      ctrl: ControllerLinearization) -> GeneralizedPlant:
    """The :class:`GeneralizedPlant` of ``plant`` under ``ctrl``'s allocation."""
    B_U = generalized_B(plant, ctrl)
    n = len(STATES)
    if len(plant.states) == n:
        return GeneralizedPlant(STATES, plant.A, B_U)
    M = plant.C[n:n + 4, n:]  # dU/dw: the applied U1..U4 over the lag states
    T = np.eye(n + 4)
    T[n:, n:] = M
    T_inv = np.eye(n + 4)
    T_inv[n:, n:] = np.linalg.inv(M)
    return GeneralizedPlant(STATES + U_LAGS, T @ plant.A @ T_inv, T @ B_U)


def loop_states(gp: GeneralizedPlant, states: tuple[str, ...],
                inputs: tuple[str, ...]) -> tuple[str, ...]:
    """A loop's states in ``gp``: ``states``, and the lag states of its
    ``inputs`` when the plant has a rotor lag."""
    lags = tuple(f"{u}_lag" for u in inputs if f"{u}_lag" in gp.states)
    return tuple(states) + lags


# --------------------------------------------------------------------------
# Discretisation
# --------------------------------------------------------------------------

def zoh(A: np.ndarray, B: np.ndarray, T: float):
    """Exact zero-order-hold discretisation (Ad, Bd)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:]


def delayed(Ad: np.ndarray, Bd: np.ndarray, delay: int):
    """Discrete plant with ``delay`` whole steps of input delay: augmented
    (Aa, Ba, Ca) with state [x; u_{k-1}; ...; u_{k-delay}] and output x."""
    n, m = Bd.shape
    N = n + delay * m
    Aa = np.zeros((N, N))
    Ba = np.zeros((N, m))
    Aa[:n, :n] = Ad
    if delay == 0:
        Ba[:n] = Bd
    else:
        Aa[:n, n + (delay - 1) * m:] = Bd
        Ba[n:n + m] = np.eye(m)
        for j in range(1, delay):
            Aa[n + j * m:n + (j + 1) * m, n + (j - 1) * m:n + j * m] = np.eye(m)
    Ca = np.zeros((n, N))
    Ca[:, :n] = np.eye(n)
    return Aa, Ba, Ca


# --------------------------------------------------------------------------
# A loop: plant sub-block closed with a static linearised controller,
# optionally with the reference-attitude path and its derivative filter
# --------------------------------------------------------------------------

@dataclass
class LinearLoop:
    """``x' = A x + B u``, ``u = Mx x + Mw w``, ``w' = Af w + Bf x``.

    ``w`` are the states of the reference-derivative filters (none for the
    inner loops). ``ref_path(T)`` returns ``(Mx, Mw, Af, Bf)`` for the
    continuous model (``T=None``) or for the sampled loop at step ``T``
    (then ``w[k+1] = Af w[k] + Bf x[k]``), using the ReferenceDerivatives
    block's own discrete model; ``Mx`` is the continuous value.
    """

    name: str
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    A: np.ndarray
    B: np.ndarray
    Mx: np.ndarray
    ref_path: object = None

    @property
    def nw(self) -> int:
        return 0 if self.ref_path is None else self.ref_path(None)[2].shape[0]

    def closed_loop_matrix(self) -> np.ndarray:
        if self.ref_path is None:
            return self.A + self.B @ self.Mx
        Mx, Mw, Af, Bf = self.ref_path(None)
        top = np.hstack([self.A + self.B @ Mx, self.B @ Mw])
        bottom = np.hstack([Bf, Af])
        return np.vstack([top, bottom])

    def poles(self) -> np.ndarray:
        return _sorted(np.linalg.eigvals(self.closed_loop_matrix()))

    def closed_loop_ss(self):
        import control
        Acl = self.closed_loop_matrix()
        n = Acl.shape[0]
        names = list(self.states) + [f"w{i}" for i in range(self.nw)]
        return control.ss(Acl, np.zeros((n, 1)), np.eye(n), np.zeros((n, 1)),
                          name=f"{self.name}_closed", states=names, outputs=names,
                          inputs=["none"])

    def loop_transfer(self):
        """SISO loop broken at the plant input: L(s) = -Mx (sI - A)^-1 B."""
        import control
        if self.nw or self.B.shape[1] != 1:
            raise ValueError(f"{self.name}: loop transfer only for SISO inner loops")
        return control.ss(self.A, self.B, -self.Mx, np.zeros((1, 1)), name=f"L_{self.name}",
                          states=list(self.states), inputs=[self.inputs[0]],
                          outputs=[f"-{self.inputs[0]}"])

    # -- discrete time ------------------------------------------------------

    def discrete_matrix(self, T: float, extra_delay: int = 0) -> np.ndarray:
        """Closed-loop transition matrix of the sampled loop at step ``T``."""
        Ad, Bd = zoh(self.A, self.B, T)
        Aa, Ba, Ca = delayed(Ad, Bd, extra_delay)
        if self.ref_path is None:
            return Aa + Ba @ self.Mx @ Ca
        Mx, Mw, Fd, Fb = self.ref_path(T)
        top = np.hstack([Aa + Ba @ Mx @ Ca, Ba @ Mw])
        bottom = np.hstack([Fb @ Ca, Fd])
        return np.vstack([top, bottom])

    def discrete_loop_transfer(self, T: float, extra_delay: int = 0):
        import control
        Ad, Bd = zoh(self.A, self.B, T)
        Aa, Ba, Ca = delayed(Ad, Bd, extra_delay)
        return control.ss(Aa, Ba, -self.Mx @ Ca, np.zeros((1, 1)), dt=T,
                          name=f"Ld_{self.name}")

    def gain_margin_by_scaling(self, T: float | None = None, extra_delay: int = 0,
                               k_max: float = 1e4) -> dict:
        """Gain margins by scaling the controller gain ``Mx -> k Mx`` (inner
        loops): the largest k >= 1 and the smallest k <= 1 between which the
        loop stays stable (continuous: max Re < 0; sampled: |z| < 1)."""

        def stable(k: float) -> bool:
            lp = self.scaled(k)
            if T is None:
                return bool(np.max(np.linalg.eigvals(lp.closed_loop_matrix()).real) < 0)
            return lp.spectral_radius(T, extra_delay) < 1.0

        def edge(lo: float, hi: float, stable_side_lo: bool) -> float:
            for _ in range(80):
                mid = math.sqrt(lo * hi)
                if stable(mid) == stable_side_lo:
                    lo = mid
                else:
                    hi = mid
            return lo if stable_side_lo else hi

        if not stable(1.0):
            return {"upper": 0.0, "lower": math.inf}
        upper = math.inf
        k = 1.0
        while k < k_max:
            k2 = k * 1.5
            if not stable(k2):
                upper = edge(k, k2, True)
                break
            k = k2
        lower = 0.0
        k = 1.0
        while k > 1.0 / k_max:
            k2 = k / 1.5
            if not stable(k2):
                lower = edge(k2, k, False)
                break
            k = k2
        return {"upper": float(upper), "lower": float(lower)}

    def scaled(self, k: float) -> "LinearLoop":
        """The loop with the controller gain ``Mx`` scaled by ``k``."""
        import copy
        lp = copy.copy(self)
        lp.Mx = k * self.Mx
        return lp

    def spectral_radius(self, T: float, extra_delay: int = 0) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.discrete_matrix(T, extra_delay)))))

    def max_stable_step(self, extra_delay: int = 0, T_min: float = 1e-5, T_max: float = 10.0,
                        rel_tol: float = 1e-6, n_scan: int = 120):
        """Smallest step at which the sampled loop loses stability (the
        largest step below which every step is stable): a log scan from
        ``T_min`` then bisection to ``rel_tol``. ``math.inf`` if stable up to
        ``T_max``; 0.0 if unstable already at ``T_min``."""
        grid = np.geomspace(T_min, T_max, n_scan)
        if self.spectral_radius(grid[0], extra_delay) >= 1.0:
            return 0.0
        lo = grid[0]
        hi = None
        for T in grid[1:]:
            if self.spectral_radius(T, extra_delay) >= 1.0:
                hi = T
                break
            lo = T
        if hi is None:
            return math.inf
        while hi - lo > rel_tol * lo:
            mid = 0.5 * (lo + hi)
            if self.spectral_radius(mid, extra_delay) >= 1.0:
                hi = mid
            else:
                lo = mid
        return float(lo)


def _sorted(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, complex)
    # tidy rounding: tiny imaginary parts of real poles
    p = np.where(np.abs(p.imag) < 1e-12 * np.maximum(1.0, np.abs(p)), p.real + 0j, p)
    return p[np.lexsort((p.imag, -p.real))]


def inner_loop(name: str, plant: PlantLinearization, ctrl: ControllerLinearization) -> LinearLoop:
    """One SISO inner loop of :data:`INNER_LOOPS` (sub-block of the full
    model; with a rotor lag, its input's lag state too)."""
    gp = generalized_plant(plant, ctrl)
    states, u, _ = INNER_LOOPS[name]
    states = loop_states(gp, states, (u,))
    idx = gp.index(states)
    j = GENERALIZED.index(u)
    return LinearLoop(name=name, states=states, inputs=(u,), A=gp.A[np.ix_(idx, idx)],
                      B=gp.B[idx, j:j + 1], Mx=gp.over(ctrl.K_U[j])[:, idx])


def full_inner_loop(plant: PlantLinearization, ctrl: ControllerLinearization) -> LinearLoop:
    """All twelve states (and the lag states) under the attitude SMC and the
    HSMC with the attitude references held (no position loop: x and y drift)."""
    gp = generalized_plant(plant, ctrl)
    return LinearLoop(name="inner_full", states=gp.states, inputs=GENERALIZED, A=gp.A,
                      B=gp.B, Mx=gp.over(ctrl.K_U))


# --------------------------------------------------------------------------
# The position loop: reference attitude + derivative filter + inner loops
# --------------------------------------------------------------------------

def derivative_filter(omega_f: float, T: float | None = None):
    """The ReferenceDerivatives filter of one angle as (F, G, C, D):
    ``w' = F w + G u`` (continuous, ``T=None``) or ``w[k+1] = F w[k] + G u[k]``
    (the block's own discrete model at period ``T``), outputs
    ``(u', u'') = C w + D u``. The continuous model is the block's documented
    state-variable filter; the discrete one is
    ``controllers.reference_derivatives.standard_form``."""
    from controllers import reference_derivatives as rd
    w = float(omega_f)
    if T is None:
        F = np.array([[0.0, 1.0], [-w * w, -2.0 * w]])
        G = np.array([0.0, w * w])
        C, D = rd.output_matrices(w)
    else:
        F, G, C, D = rd.standard_form(w, T)
    return (np.asarray(F, float), np.asarray(G, float).reshape(2),
            np.asarray(C, float), np.asarray(D, float).reshape(2))


def reference_attitude_rows(block, point: OperatingPoint, refs: dict, kp_x: float, kd_x: float,
                            kp_y: float, kd_y: float) -> np.ndarray:
    """d(phi_ref, theta_ref)/d(state) (2x12) of the ReferenceAttitude block
    with frozen gains."""
    x = dict(zip(STATES, map(float, point.x)))
    args = {n: x[n] for n in ("x", "y", "vx", "vy", "psi")}
    args.update(x_ref=refs["x_ref"], y_ref=refs["y_ref"], vx_ref=refs["vx_ref"],
                vy_ref=refs["vy_ref"], kp_x=kp_x, kd_x=kd_x, kp_y=kp_y, kd_y=kd_y)
    _, J = block_jacobian(block, args, wrt=("x", "y", "vx", "vy", "psi"))
    return np.array([jacobian_row(J["phi_ref"], STATES), jacobian_row(J["theta_ref"], STATES)])


def position_loop(plant: PlantLinearization, ctrl: ControllerLinearization, ref_attitude,
                  omega_f: float, kp: float, kd: float, point: OperatingPoint,
                  name: str = "position", full: bool = False) -> LinearLoop:
    """The horizontal position loop with frozen PD gains (both axes): the
    ReferenceAttitude block, the ReferenceDerivatives filter (continuous
    model / exact discretisation) and the attitude SMC, around the plant's
    x-y-roll-pitch sub-block (``full=True``: all twelve states with U1..U4).
    """
    gp = generalized_plant(plant, ctrl)
    R = gp.over(reference_attitude_rows(ref_attitude, point, ctrl.refs, kp, kd, kp, kd))
    if full:
        states, inputs = gp.states, GENERALIZED
    else:
        states = loop_states(gp, HORIZONTAL_STATES, HORIZONTAL_INPUTS)
        inputs = HORIZONTAL_INPUTS
    idx = gp.index(states)
    jdx = [GENERALIZED.index(u) for u in inputs]
    A = gp.A[np.ix_(idx, idx)]
    B = gp.B[np.ix_(idx, jdx)]
    Kx = gp.over(ctrl.K_U)[np.ix_(jdx, idx)]
    Kr = ctrl.K_ref[jdx]  # columns ATT_REFS
    Rs = R[:, idx]  # phi_ref, theta_ref rows over the loop states
    nx, nu = len(idx), len(jdx)

    def ref_path(T: float | None):
        F, G, C, D = derivative_filter(omega_f, T)
        Mx = Kx.copy()
        Mw = np.zeros((nu, 4))
        Af = np.zeros((4, 4))
        Bf = np.zeros((4, nx))
        for ch in range(2):  # phi_ref (refs 0..2), theta_ref (refs 3..5)
            k0, k1, k2 = Kr[:, 3 * ch], Kr[:, 3 * ch + 1], Kr[:, 3 * ch + 2]
            r = Rs[ch]
            sl = slice(2 * ch, 2 * ch + 2)
            Mx = Mx + np.outer(k0 + k1 * D[0] + k2 * D[1], r)
            Mw[:, sl] = np.outer(k1, C[0]) + np.outer(k2, C[1])
            Af[sl, sl] = F
            Bf[sl] = np.outer(G, r)
        return Mx, Mw, Af, Bf

    return LinearLoop(name=name, states=states, inputs=inputs, A=A, B=B,
                      Mx=ref_path(None)[0], ref_path=ref_path)


# --------------------------------------------------------------------------
# Pole summaries and margins
# --------------------------------------------------------------------------

def damping(poles) -> list[dict]:
    """Natural frequency (rad/s) and damping ratio of each pole."""
    out = []
    for p in poles:
        wn = abs(p)
        zeta = -p.real / wn if wn > 0 else (1.0 if p.real <= 0 else -1.0)
        out.append({"pole": p, "wn": wn, "zeta": zeta})
    return out


def margins(L) -> dict:
    """Gain margin (ratio; inf when the phase never crosses -180°), phase
    margin (deg), the crossover frequencies, and the stability margin."""
    import warnings

    import control
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        gm, pm, sm, wpc, wgc, wms = control.stability_margins(L)
    return {"gain": float(gm), "gain_db": float(20 * math.log10(gm)) if np.isfinite(gm) and gm > 0 else float(gm),
            "phase_deg": float(pm), "phase_crossover_rad_s": float(wpc),
            "gain_crossover_rad_s": float(wgc), "stability_margin": float(sm)}

