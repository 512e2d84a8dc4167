"""The controller blocks linearised through their own ``step()`` code.

Nothing here hard-codes a controller gain: every gain is a central finite
difference of a block's outputs with respect to its inputs at the operating
point (the laws are piecewise linear in the states there, so the differences
are exact to rounding). Changing a gain in the configuration therefore moves
the poles computed from them (:mod:`cosim.analysis.linear_loops`).

A controller is linearised to ``u = u0 + K (x - x0)``: the attitude SMC and
the thrust HSMC to d(U1..U4)/d(state) and d(U2..U4)/d(attitude references),
the allocation to d Omega / d U.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..signals import STATES
from .linear_plant import GENERALIZED, OperatingPoint

#: The position of each state in :data:`~cosim.signals.STATES`.
IDX = {name: i for i, name in enumerate(STATES)}

#: Attitude reference signals the attitude SMC takes (order of its inputs).
ATT_REFS = ("phi_ref", "phi_ref_dot", "phi_ref_ddot", "theta_ref", "theta_ref_dot",
            "theta_ref_ddot", "psi_ref", "psi_ref_dot", "psi_ref_ddot")
#: Position reference signals the thrust HSMC takes.
POS_REFS = ("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref", "az_ref")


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


def jacobian_row(J_out: dict, names) -> np.ndarray:
    """One output's row of :func:`block_jacobian` over ``names`` (0 where it has no entry)."""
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


def thrust_args(x: dict, refs: dict) -> dict:
    """The thrust HSMC's inputs by port: the state ``x`` and the position references."""
    a = {n: x[n] for n in ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi")}
    a.update({n: refs[n] for n in POS_REFS})
    return a


def _attitude_rows(smc, x: dict, refs: dict):
    y0, J = block_jacobian(smc, _attitude_args(x, refs))
    K = np.array([jacobian_row(J[u], STATES) for u in ("U2", "U3", "U4")])
    Kr = np.array([jacobian_row(J[u], ATT_REFS) for u in ("U2", "U3", "U4")])
    S = {s: jacobian_row(J[s], STATES) for s in ("s_phi", "s_theta", "s_psi")}
    return y0, K, Kr, S


def _thrust_rows(hsmc, x: dict, refs: dict):
    y0, J = block_jacobian(hsmc, thrust_args(x, refs))
    return y0, jacobian_row(J["U1"], STATES), jacobian_row(J["S3"], STATES)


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
    J_alloc = np.array([jacobian_row(Jl[f"Omega{i}"], GENERALIZED) for i in range(1, 5)])
    Omega0 = np.array([ya[f"Omega{i}"] for i in range(1, 5)])
    return ControllerLinearization(U0=U0, K_U=K_U, K_ref=K_ref, S=S, J_alloc=J_alloc,
                                   Omega0=Omega0, refs=refs, blocks=blocks)

