"""Linear loop analysis: the controller blocks linearised through their own
``step()`` code, closed around the FMU's A and B.

Nothing here hard-codes a controller gain: every gain is a central finite
difference of a block's outputs with respect to its inputs at the operating
point (the laws are piecewise linear in the states there, so the differences
are exact to rounding). Changing a gain in the configuration therefore moves
the poles computed here.

Conventions
-----------
* A controller is linearised to ``u = u0 + K (x - x0)``; the loop is broken
  at the plant input, so the loop transfer function is
  ``L(s) = -K (sI - A)^-1 B`` and the closed loop is ``A + B K``.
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
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from ..signals import STATES
from .linear_plant import GENERALIZED, OperatingPoint, PlantLinearization

IDX = {name: i for i, name in enumerate(STATES)}
#: The lag states in generalized coordinates: U1..U4 as the actual rotor speeds give them.
U_LAGS = tuple(f"{u}_lag" for u in GENERALIZED)

#: Attitude reference signals the attitude SMC takes (order of its inputs).
ATT_REFS = ("phi_ref", "phi_ref_dot", "phi_ref_ddot", "theta_ref", "theta_ref_dot",
            "theta_ref_ddot", "psi_ref", "psi_ref_dot", "psi_ref_ddot")
#: Position reference signals the thrust HSMC takes.
POS_REFS = ("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref", "az_ref")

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
# Finite differences of a block's step()
# --------------------------------------------------------------------------

def block_jacobian(block, args, rel_step: float = 1e-6, t: float = 0.0,
                   wrt: tuple[str, ...] | None = None):
    """Outputs and d outputs / d inputs of a block at ``args`` (dict by port).

    Central differences with step ``rel_step * max(1, |v|)``; ``block.reset()``
    before every call (the blocks used here are static). Returns ``(y0, J)``
    with ``y0`` a dict by output name and ``J`` a dict ``J[out][inp]``.
    """
    names = tuple(block.inputs)
    missing = [n for n in names if n not in args]
    if missing:
        raise ValueError(f"{type(block).__name__}: no value for inputs {missing}")
    v0 = [float(args[n]) for n in names]

    def call(v):
        block.reset()
        return dict(zip(block.outputs, block.step(t, *v)))

    y0 = call(v0)
    J = {o: {} for o in block.outputs}
    for j, n in enumerate(names):
        if wrt is not None and n not in wrt:
            continue
        h = rel_step * max(1.0, abs(v0[j]))
        vp, vm = list(v0), list(v0)
        vp[j] += h
        vm[j] -= h
        yp, ym = call(vp), call(vm)
        for o in block.outputs:
            J[o][n] = (yp[o] - ym[o]) / (2.0 * h)
    block.reset()
    return y0, J


def _row(J_out: dict, names) -> np.ndarray:
    return np.array([J_out.get(n, 0.0) for n in names])


# --------------------------------------------------------------------------
# Controller linearisation
# --------------------------------------------------------------------------

def hover_references(point: OperatingPoint) -> dict:
    """References that make ``point`` an equilibrium of the controllers:
    position and yaw references at the state, every derivative zero."""
    x = dict(zip(STATES, point.x))
    refs = {n: 0.0 for n in ATT_REFS + POS_REFS}
    refs.update(x_ref=x["x"], y_ref=x["y"], z_ref=x["z"], psi_ref=x["psi"],
                phi_ref=x["phi"], theta_ref=x["theta"])
    return refs


@dataclass
class ControllerLinearization:
    """Gains of the attitude SMC, the thrust HSMC and the allocation at one
    operating point, all from finite differences of their ``step()``.

    ``K_U`` (4x12): d(U1..U4)/d(state) with the references held;
    ``K_ref`` (4x9): d(U1..U4)/d(attitude references, order :data:`ATT_REFS`);
    ``S`` (dict): the sliding variables' rows d s / d state;
    ``J_alloc`` (4x4): d Omega / d U of the allocation block; ``U0`` the
    commanded U1..U4 at the point; ``refs`` the references used.
    """

    U0: np.ndarray
    K_U: np.ndarray
    K_ref: np.ndarray
    S: dict
    J_alloc: np.ndarray
    Omega0: np.ndarray
    refs: dict
    blocks: dict = field(repr=False, default_factory=dict)


def _attitude_args(x: dict, refs: dict) -> dict:
    a = {n: x[n] for n in ("phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot")}
    a.update({n: refs[n] for n in ATT_REFS})
    return a


def _thrust_args(x: dict, refs: dict) -> dict:
    a = {n: x[n] for n in ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi")}
    a.update({n: refs[n] for n in POS_REFS})
    return a


def _attitude_rows(smc, x: dict, refs: dict):
    y0, J = block_jacobian(smc, _attitude_args(x, refs))
    K = np.array([_row(J[u], STATES) for u in ("U2", "U3", "U4")])
    Kr = np.array([_row(J[u], ATT_REFS) for u in ("U2", "U3", "U4")])
    S = {s: _row(J[s], STATES) for s in ("s_phi", "s_theta", "s_psi")}
    return y0, K, Kr, S


def _thrust_rows(hsmc, x: dict, refs: dict):
    y0, J = block_jacobian(hsmc, _thrust_args(x, refs))
    return y0, _row(J["U1"], STATES), _row(J["S3"], STATES)


def linearize_controllers(blocks: dict, point: OperatingPoint,
                          refs: dict | None = None) -> ControllerLinearization:
    """Linearise ``blocks['attitude_smc']``, ``['thrust_hsmc']`` and
    ``['allocation']`` (the co-simulation's own block objects) at ``point``."""
    refs = dict(hover_references(point) if refs is None else refs)
    x = dict(zip(STATES, map(float, point.x)))
    ya, Ka, Kra, S = _attitude_rows(blocks["attitude_smc"], x, refs)
    yt, Kt, S3 = _thrust_rows(blocks["thrust_hsmc"], x, refs)
    S["S3"] = S3
    U0 = np.array([yt["U1"], ya["U2"], ya["U3"], ya["U4"]])
    K_U = np.vstack([Kt, Ka])
    K_ref = np.vstack([np.zeros(len(ATT_REFS)), Kra])
    alloc = blocks["allocation"]
    ya, Jl = block_jacobian(alloc, dict(zip(GENERALIZED, U0)))
    J_alloc = np.array([_row(Jl[f"Omega{i}"], GENERALIZED) for i in range(1, 5)])
    Omega0 = np.array([ya[f"Omega{i}"] for i in range(1, 5)])
    return ControllerLinearization(U0=U0, K_U=K_U, K_ref=K_ref, S=S, J_alloc=J_alloc,
                                   Omega0=Omega0, refs=refs, blocks=blocks)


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
        N = Aa.shape[0]
        if self.ref_path is None:
            return Aa + Ba @ self.Mx @ Ca
        Mx, Mw, Fd, Fb = self.ref_path(T)
        top = np.hstack([Aa + Ba @ Mx @ Ca, Ba @ Mw])
        bottom = np.hstack([Fb @ Ca, Fd])
        del N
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
    return np.array([_row(J["phi_ref"], STATES), _row(J["theta_ref"], STATES)])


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


# --------------------------------------------------------------------------
# Describing functions
# --------------------------------------------------------------------------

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
    args = _thrust_args(x, refs)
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


# --------------------------------------------------------------------------
# The altitude loop under the adaptive thrust law (not from the paper)
# --------------------------------------------------------------------------

#: The adaptive thrust law's own states: the reference model's S3 and the mass estimate.
ADAPTIVE_LAW_STATES = ("S3m", "m_hat")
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
    args = _thrust_args(x, refs)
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
