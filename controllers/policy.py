"""A learned policy as a block: a small MLP's weights evaluated by a law.

:class:`MLPPolicy` maps the tracking environment's observation
(``cosim.gym.env.TrackEnv``, docs/gym.md: the position errors, the
velocities, the attitude, the rates and the position errors to three
reference points ahead, 21 values) to the inner loops' set points
``phi_ref theta_ref`` (rad) and ``U1`` (N), through two hidden layers of
tanh units and a tanh output scaled to the action's box:

    h1 = tanh(W0 x + b0),  h2 = tanh(W1 h1 + b1),
    a  = mid + half * tanh(W2 h2 + b2),  mid = (high + low) / 2,  half = (high - low) / 2

Its law is inside the subset of ``controllers/block.py`` (fixed-size
loops over the weights, the layers' values in the block's state, no
NumPy), so the compiled engine and the C target run it too. The weights
come from an ``.npz`` file (:func:`load_policy`) with the arrays ``W0 b0
W1 b1 W2 b2 low high`` (``Wi`` of shape (outputs, inputs)).
"""
from __future__ import annotations

import math
from array import array
from pathlib import Path
from typing import Mapping

import numpy as np

from .block import LawBlock, NonFiniteInput

__all__ = ["MLPPolicy", "PolicyObservation", "load_policy", "POLICY_INPUTS", "POLICY_OUTPUTS",
           "WEIGHTS", "LOOKAHEAD", "ERRORS"]

#: the observation's entries, in order (m, m/s, rad, rad/s; the three points ahead last)
POLICY_INPUTS = ("e_x", "e_y", "e_z", "vx", "vy", "vz", "phi", "theta", "psi",
                 "phi_dot", "theta_dot", "psi_dot",
                 "e_x1", "e_y1", "e_z1", "e_x2", "e_y2", "e_z2", "e_x3", "e_y3", "e_z3")
POLICY_OUTPUTS = ("phi_ref", "theta_ref", "U1")
#: the position errors of the observation: now, then at each of the three points ahead
ERRORS = ("e_x", "e_y", "e_z", "e_x1", "e_y1", "e_z1", "e_x2", "e_y2", "e_z2",
          "e_x3", "e_y3", "e_z3")
#: the times ahead (s) of the three reference points (``cosim.gym.env.TrackEnv``'s default)
LOOKAHEAD = (0.1, 0.2, 0.3)
#: the arrays of a policy file
WEIGHTS = ("W0", "b0", "W1", "b1", "W2", "b2", "low", "high")
_N_IN = len(POLICY_INPUTS)
_tanh = math.tanh
_isfinite = math.isfinite


def mlp_policy(c, s, t, e_x, e_y, e_z, vx, vy, vz, phi, theta, psi, phi_dot, theta_dot, psi_dot,
               e_x1, e_y1, e_z1, e_x2, e_y2, e_z2, e_x3, e_y3, e_z3):
    """The law of :class:`MLPPolicy`: ``s[0:21]`` the inputs, then the two
    hidden layers' values, then the three outputs' pre-activations."""
    n1, n2, w, mid, half = c
    if not _isfinite(e_x + e_y + e_z + vx + vy + vz + phi + theta + psi + phi_dot + theta_dot
                     + psi_dot + e_x1 + e_y1 + e_z1 + e_x2 + e_y2 + e_z2 + e_x3 + e_y3 + e_z3):
        raise NonFiniteInput("MLPPolicy", e_x, e_y, e_z, vx, vy, vz, phi, theta, psi, phi_dot,
                             theta_dot, psi_dot, e_x1, e_y1, e_z1, e_x2, e_y2, e_z2, e_x3, e_y3,
                             e_z3)
    s[0], s[1], s[2], s[3], s[4], s[5] = e_x, e_y, e_z, vx, vy, vz
    s[6], s[7], s[8], s[9], s[10], s[11] = phi, theta, psi, phi_dot, theta_dot, psi_dot
    s[12], s[13], s[14], s[15], s[16], s[17] = e_x1, e_y1, e_z1, e_x2, e_y2, e_z2
    s[18], s[19], s[20] = e_x3, e_y3, e_z3
    n_in = 21
    # w: W0 (n1 x 21), b0, W1 (n2 x n1), b1, W2 (3 x n2), b2, row by row
    w_layer = 0
    x_at = 0
    y_at = n_in
    n_x = n_in
    n_y = n1
    for layer in range(3):
        b_at = w_layer + n_y * n_x
        for j in range(n_y):
            z = w[b_at + j]
            for i in range(n_x):
                z += w[w_layer + j * n_x + i] * s[x_at + i]
            s[y_at + j] = _tanh(z) if layer < 2 else z
        w_layer = b_at + n_y
        x_at = y_at
        y_at += n_y
        n_x = n_y
        n_y = n2 if layer == 0 else 3
    out = n_in + n1 + n2
    return (mid[0] + half[0] * _tanh(s[out]), mid[1] + half[1] * _tanh(s[out + 1]),
            mid[2] + half[2] * _tanh(s[out + 2]))


def lookahead_errors(c, s, t, x_ref, y_ref, z_ref, vx_ref, vy_ref, vz_ref, ax_ref, ay_ref, az_ref,
                     x, y, z):
    """The law of :class:`PolicyObservation`."""
    tau1, tau2, tau3 = c
    if not _isfinite(x_ref + y_ref + z_ref + vx_ref + vy_ref + vz_ref + ax_ref + ay_ref + az_ref
                     + x + y + z):
        raise NonFiniteInput("PolicyObservation", x_ref, y_ref, z_ref, vx_ref, vy_ref, vz_ref,
                             ax_ref, ay_ref, az_ref, x, y, z)
    h1 = 0.5 * tau1 * tau1
    h2 = 0.5 * tau2 * tau2
    h3 = 0.5 * tau3 * tau3
    return (x_ref - x, y_ref - y, z_ref - z,
            x_ref + tau1 * vx_ref + h1 * ax_ref - x, y_ref + tau1 * vy_ref + h1 * ay_ref - y,
            z_ref + tau1 * vz_ref + h1 * az_ref - z,
            x_ref + tau2 * vx_ref + h2 * ax_ref - x, y_ref + tau2 * vy_ref + h2 * ay_ref - y,
            z_ref + tau2 * vz_ref + h2 * az_ref - z,
            x_ref + tau3 * vx_ref + h3 * ax_ref - x, y_ref + tau3 * vy_ref + h3 * ay_ref - y,
            z_ref + tau3 * vz_ref + h3 * az_ref - z)


class PolicyObservation(LawBlock):
    """The position errors a policy observes (:data:`ERRORS`, m): to the
    reference now and to the reference's second-order extrapolation
    ``p_ref + tau v_ref + tau² a_ref / 2`` at each time ahead ``tau``
    (:data:`LOOKAHEAD`), from the trajectory's outputs and the (measured)
    position. ``cosim.gym.env.TrackEnv`` computes its observation by the
    same operations."""

    inputs = ("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref",
              "az_ref", "x", "y", "z")
    outputs = ERRORS
    law = staticmethod(lookahead_errors)

    def __init__(self) -> None:
        self.bind(LOOKAHEAD, ())


class MLPPolicy(LawBlock):
    """A two-hidden-layer MLP policy (module docstring).

    Parameters
    ----------
    weights : mapping of array-like
        ``W0 b0 W1 b1 W2 b2 low high`` (:data:`WEIGHTS`): ``W0`` of shape
        (n1, 21), ``W1`` (n2, n1), ``W2`` (3, n2), each ``bi`` the length of
        its layer, ``low < high`` the action's bounds (rad, rad, N).
    """

    inputs = POLICY_INPUTS
    outputs = POLICY_OUTPUTS
    law = staticmethod(mlp_policy)

    def __init__(self, weights: Mapping[str, object]):
        missing = [k for k in WEIGHTS if k not in weights]
        if missing:
            raise ValueError(f"policy weights: missing {', '.join(missing)} (a policy file has "
                             f"{', '.join(WEIGHTS)})")
        a = {k: np.asarray(weights[k], dtype=np.float64) for k in WEIGHTS}
        n1, n2 = (a["W0"].shape[0] if a["W0"].ndim == 2 else 0,
                  a["W1"].shape[0] if a["W1"].ndim == 2 else 0)
        shapes = {"W0": (n1, _N_IN), "b0": (n1,), "W1": (n2, n1), "b1": (n2,), "W2": (3, n2),
                  "b2": (3,), "low": (3,), "high": (3,)}
        for k, shape in shapes.items():
            if a[k].shape != shape or 0 in shape:
                raise ValueError(f"policy weights: {k} has shape {a[k].shape}, expected "
                                 f"{shape} (n1 and n2 >= 1)")
            if not np.all(np.isfinite(a[k])):
                raise ValueError(f"policy weights: {k} is not finite: {a[k].tolist()!r:.80}")
        if not np.all(a["low"] < a["high"]):
            raise ValueError(f"policy weights: low {a['low'].tolist()} must be below high "
                             f"{a['high'].tolist()}")
        self.n_hidden = (n1, n2)
        flat = np.concatenate([a[k].ravel() for k in WEIGHTS[:6]])
        mid = tuple(float(v) for v in (a["high"] + a["low"]) / 2)
        half = tuple(float(v) for v in (a["high"] - a["low"]) / 2)
        self.bind((n1, n2, array("d", flat.tolist()), mid, half),
                  [0.0] * (_N_IN + n1 + n2 + 3))

    def act(self, observation) -> np.ndarray:
        """The action for an observation of the tracking environment (21 values)."""
        return np.array(self.step(0.0, *(float(v) for v in observation)), dtype=np.float64)


def load_policy(path: str | Path) -> MLPPolicy:
    """The :class:`MLPPolicy` of a ``.npz`` file (:data:`WEIGHTS`); a missing
    file or a bad array is a ValueError naming the file."""
    path = Path(path)
    try:
        with np.load(path) as data:
            return MLPPolicy({k: data[k] for k in data.files})
    except FileNotFoundError:
        raise ValueError(f"policy file {path}: not found") from None
    except ValueError as exc:
        raise ValueError(f"policy file {path}: {exc}") from None
