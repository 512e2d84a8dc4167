"""Peer "python_control": the closed loop as discrete-time python-control systems.

The plant and each controller are ``control.nlsys`` systems with ``dt = step``, split
as the project's block diagram: the plant (12 states, update = one RK4 communication
step, output = the state), ``scheduler_x``, ``scheduler_y``, ``reference_attitude``,
``attitude_smc``, ``thrust_hsmc`` and ``allocation`` (static), and
``reference_derivatives`` (7 states: the two filters, the previous inputs and the
"started" flag of :func:`equations.reference_derivatives`). ``control.interconnect``
joins them by signal name, the spiral is the exogenous input array, and
``control.input_output_response`` simulates over T = k step. The arithmetic is that of
:mod:`benchmarks.peers.equations`, as in the ``numpy_loop`` peer.
"""
from __future__ import annotations

from typing import Callable

import control as ct
import numpy as np

from . import equations as eq

NAME = "python_control"
DESCRIPTION = "python-control: nlsys blocks joined by interconnect, input_output_response"

ROTORS = ("Omega1", "Omega2", "Omega3", "Omega4")
SVF_STATES = ("phi_x1", "phi_x2", "theta_x1", "theta_x2", "phi_ref_prev", "theta_ref_prev",
              "started")


def _static(name: str, inputs: tuple[str, ...], outputs: tuple[str, ...],
            function: Callable[..., tuple[float, ...]], dt: float) -> ct.NonlinearIOSystem:
    """A static discrete-time system whose outputs are ``function(*inputs)``."""
    return ct.nlsys(None, lambda t, x, u, params: function(*u), inputs=inputs,
                    outputs=outputs, dt=dt, name=name)


def closed_loop(step: float) -> ct.InterconnectedSystem:
    """The closed loop as one interconnected system.

    Parameters
    ----------
    step : float
        Sample period of every system (s).

    Returns
    -------
    control.InterconnectedSystem
        Inputs: the reference signals ``equations.REFERENCE_NAMES``; outputs ``x y z``
        (m); states: the plant's 12, then the 7 of ``reference_derivatives``.
    """
    gains = eq.fuzzy_gains()
    svf = eq.svf_coefficients(eq.OMEGA_F, step)
    plant = ct.nlsys(lambda t, x, u, params: eq.plant_step(x, u, step), None,
                     inputs=ROTORS, outputs=eq.STATE_NAMES, states=eq.STATE_NAMES, dt=step,
                     name="plant")
    schedulers = [
        _static(f"scheduler_{a}", (f"{a}_ref", f"v{a}_ref", a, f"v{a}"), (f"kp_{a}", f"kd_{a}"),
                lambda ref, ref_dot, pos, vel: gains(ref - pos, ref_dot - vel), step)
        for a in ("x", "y")]
    reference_attitude = _static(
        "reference_attitude", ("x_ref", "y_ref", "vx_ref", "vy_ref", "x", "y", "vx", "vy",
                               "psi", "kp_x", "kd_x", "kp_y", "kd_y"),
        ("phi_ref", "theta_ref"), eq.reference_attitude, step)
    reference_derivatives = ct.nlsys(
        lambda t, x, u, params: eq.reference_derivatives(svf, x, *u)[0],
        lambda t, x, u, params: eq.reference_derivatives(svf, x, *u)[1],
        inputs=("phi_ref", "theta_ref"),
        outputs=("phi_ref_dot", "phi_ref_ddot", "theta_ref_dot", "theta_ref_ddot"),
        states=SVF_STATES, dt=step, name="reference_derivatives")
    attitude_smc = _static(
        "attitude_smc", ("phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot",
                         "phi_ref", "phi_ref_dot", "phi_ref_ddot",
                         "theta_ref", "theta_ref_dot", "theta_ref_ddot",
                         "psi_ref", "psi_ref_dot", "psi_ref_ddot"),
        ("U2", "U3", "U4"), eq.attitude_smc, step)
    thrust_hsmc = _static(
        "thrust_hsmc", ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi",
                        "x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref",
                        "ax_ref", "ay_ref", "az_ref"),
        ("U1",), lambda *u: (eq.thrust_hsmc(*u),), step)
    allocation = _static("allocation", ("U1", "U2", "U3", "U4"), ROTORS, eq.allocation, step)
    # the plant first and reference_derivatives the only other system with states:
    # the state vector is (plant, filter)
    return ct.interconnect(
        [plant, *schedulers, reference_attitude, reference_derivatives, attitude_smc,
         thrust_hsmc, allocation],
        inplist=list(eq.REFERENCE_NAMES), inputs=list(eq.REFERENCE_NAMES),
        outlist=["x", "y", "z"], outputs=["x", "y", "z"], dt=step, name="closed_loop")


def prepare(stop_time: float, step: float = 1e-3) -> Callable[[], dict[str, np.ndarray]]:
    """Build the interconnected system and the reference input array of one run.

    Parameters and result as :func:`benchmarks.peers.numpy_loop.prepare`; ``run()``
    is one ``control.input_output_response`` from the initial state.
    """
    times = eq.time_grid(stop_time, step)
    reference = eq.spiral(times)
    system = closed_loop(step)
    initial_state = np.concatenate([eq.INITIAL_STATE, eq.SVF_RESET])

    def run() -> dict[str, np.ndarray]:
        response = ct.input_output_response(system, times, reference, initial_state)
        x, y, z = response.outputs
        return {"time": response.time, "x": x, "y": y, "z": z,
                "x_ref": reference[0].copy(), "y_ref": reference[1].copy(),
                "z_ref": reference[2].copy()}

    return run
