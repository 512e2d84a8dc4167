"""The closed loop of the ``fuzzy`` preset, written anew as plain functions.

The peers' one re-implementation of the work that ``quadcosim`` co-simulates: the
spiral reference, the plant (mixer eq. 2 with the rotor-speed limit, equations of
motion eq. 4, classical RK4 with the FMU's substep), a textbook Mamdani inference for
the fuzzy gains (Tables 1, 2), the reference attitude (eq. 5-6), the state-variable
filter that differentiates it, the attitude SMC (eq. 8-13, 16), the thrust HSMC
(eq. 17-27) and the allocation (eq. 2 inverted); for the other presets fixed gains,
the derivative on the velocity and no yaw rotation, and the disturbed scenario's
profile (written from the formula of docs/configuration.md). Functions take and return
floats (the plant: numpy arrays of 12 states). Nothing here calls code of ``controllers/``,
``cosim/`` or ``fmu/``: only their physical parameters and the FMU's start values are
imported, so that both sides compute the same work; the rule tables, Table 3 and the
presets are typed in from the paper and the docs, so that this is also the end-to-end
oracle of the co-simulation (tests/cosim/test_end_to_end_oracle.py).
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np
from scipy.linalg import expm

from controllers.parameters import QuadcopterParameters
from fmu import start_values

STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi",
               "vx", "vy", "vz", "phi_dot", "theta_dot", "psi_dot")
REFERENCE_NAMES = ("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref",
                   "ax_ref", "ay_ref", "az_ref", "psi_ref", "psi_ref_dot", "psi_ref_ddot")

# Physical parameters (equal to the FMU's defaults), SI units.
_P = QuadcopterParameters()
M, G, IX, IY, IZ = _P.m, _P.g, _P.Ix, _P.Iy, _P.Iz
CT, CD, OMEGA_MAX = _P.Ct, _P.Cd, _P.Omega_max
DRAG_X, DRAG_Y, DRAG_Z = _P.drag_x, _P.drag_y, _P.drag_z
ARM = _P.l / math.sqrt(2.0)  # a = l / sqrt(2), eq. (2)

_START = start_values()
#: Initial state of the plant (the FMU's start values x_0 ... psi_dot_0).
INITIAL_STATE = np.array([_START[f"{s}_0"] for s in STATE_NAMES])
#: Largest RK4 substep of the FMU (s).
H_INTERNAL = _START["h_internal"]

# Table 3 of the paper.
C_PHI, C_THETA, C_PSI = 3.5, 3.5, 0.5
K_PHI, K_THETA, K_PSI = 0.4, 0.4, 0.2
C_X, C_Y, C_Z = 0.05, 0.05, 1.0
LAMBDA1, LAMBDA2 = 0.05, 0.05
K_REACH, ETA = 0.34, 0.25
U1_MAX = 50.0
DENOMINATOR_MIN = 1e-3  # guard of the HSMC denominator (1/kg)

# Tables 1 and 2 of the paper, typed in from its text: rows = error-rate label,
# columns = error label ("De/e"); the universes from its text.
INPUT_LABELS = ("NB", "NS", "Z", "PS", "PB")
OUTPUT_LABELS = ("VS", "S", "M", "L", "VL")
TABLE_1_KP = (
    ("VL", "VL", "L", "M", "S"),
    ("VL", "L", "M", "S", "M"),
    ("L", "M", "VS", "M", "L"),
    ("M", "S", "M", "L", "VL"),
    ("S", "M", "L", "VL", "VL"),
)
TABLE_2_KD = (
    ("VL", "L", "M", "L", "VL"),
    ("L", "M", "S", "M", "L"),
    ("M", "S", "VS", "S", "M"),
    ("L", "M", "S", "M", "L"),
    ("VL", "L", "M", "L", "VL"),
)
ERROR_RANGE, ERROR_RATE_RANGE = (-1.0, 1.0), (-10.0, 10.0)   # m, m/s
KP_RANGE, KD_RANGE = (0.8, 1.3), (0.3, 0.8)

#: The presets of docs/controllers.md: (fixed (Kp, Kd), or None for the fuzzy gains of
#: Tables 1 and 2; the derivative term of eq. (5) on the error rate (True) or on the
#: measured velocity (False); eq. (6) rotates by the yaw (True) or not ([3])).
PRESETS = {
    "fuzzy": (None, True, True),
    "pd": ((0.1, 0.15), False, False),
    "pd_error_rate": ((0.1, 0.15), True, False),
    "fixed_mid": ((1.05, 0.55), True, True),
    "fuzzy_velocity": (None, False, True),
}

#: The disturbed scenario's profile (docs/configuration.md, ``[disturbance]``): RMS of
#: the sinusoids on U1 (N) and U2..U4 (N·m), frequencies (Hz), held-noise std relative to
#: the amplitude, its hold time (s).
DISTURBANCE = {"amplitude": (1.0, 1e-3, 1e-3, 5e-4), "frequencies": (0.3, 0.8, 2.1),
               "noise_fraction": 0.3, "hold_time": 0.01}

#: Bandwidth of the state-variable filter (rad/s).
OMEGA_F = 40.0

#: Points of the discretised output universe of the Mamdani inference.
N_OUTPUT = 1001

# The spiral of the default configuration: radius (m), period (s), centre (m),
# phase (rad), climb rate (m/s), start height (m), yaw (rad).
SPIRAL = {"radius": 1.0, "period": 10.0, "center": (0.0, -1.0), "phase": 0.0,
          "climb_rate": 0.5, "z_start": 0.0, "yaw": 0.5}


def time_grid(stop_time: float, step: float) -> np.ndarray:
    """Communication points t_k = k step, k = 0 ... n, n = round(stop_time / step).

    Parameters
    ----------
    stop_time : float
        End of the run (s), finite and >= step.
    step : float
        Communication step (s), finite and > 0.

    Returns
    -------
    numpy.ndarray
        The n + 1 times (s).
    """
    try:
        h = float(step)
    except (TypeError, ValueError):
        raise ValueError(f"step must be a finite number > 0, got {step!r}") from None
    if not (math.isfinite(h) and h > 0.0):
        raise ValueError(f"step must be a finite number > 0, got {step!r}")
    try:
        t_end = float(stop_time)
    except (TypeError, ValueError):
        raise ValueError(f"stop_time must be a finite number >= step, got {stop_time!r}") from None
    if not (math.isfinite(t_end) and t_end >= h):
        raise ValueError(f"stop_time must be a finite number >= step = {h!r} s, "
                         f"got {stop_time!r}")
    return np.arange(round(t_end / h) + 1) * h


def spiral(t: np.ndarray) -> np.ndarray:
    """The helix reference and its derivatives at the times t.

    x = cx + r sin(w t + phase), y = cy + r cos(w t + phase), z = z_start + climb t,
    w = 2 pi / period, psi = yaw.

    Parameters
    ----------
    t : numpy.ndarray
        Times (s).

    Returns
    -------
    numpy.ndarray, shape (12, len(t))
        Rows in the order of :data:`REFERENCE_NAMES`: position (m), velocity (m/s),
        acceleration (m/s²), yaw (rad) and its two derivatives (rad/s, rad/s²).
    """
    t = np.asarray(t, dtype=float)
    r = SPIRAL["radius"]
    w = 2.0 * math.pi / SPIRAL["period"]
    cx, cy = SPIRAL["center"]
    climb = SPIRAL["climb_rate"]
    s = np.sin(w * t + SPIRAL["phase"])
    c = np.cos(w * t + SPIRAL["phase"])
    zero = np.zeros_like(t)
    return np.array([cx + r * s, cy + r * c, SPIRAL["z_start"] + climb * t,
                     r * w * c, -r * w * s, climb + zero,
                     -r * w * w * s, -r * w * w * c, zero,
                     SPIRAL["yaw"] + zero, zero, zero])


# ---------------------------------------------------------------------- plant
def applied_inputs(omega1: float, omega2: float, omega3: float,
                   omega4: float) -> tuple[float, float, float, float]:
    """Eq. (2): rotor speeds (rad/s), each limited to [0, Omega_max], to U1 (N), U2..U4 (N·m)."""
    o1, o2, o3, o4 = (min(max(o, 0.0), OMEGA_MAX) for o in (omega1, omega2, omega3, omega4))
    w1, w2, w3, w4 = o1 * o1, o2 * o2, o3 * o3, o4 * o4
    return (CT * (w1 + w2 + w3 + w4),
            ARM * CT * (w1 + w2 - w3 - w4),
            ARM * CT * (w1 - w2 - w3 + w4),
            CD * (-w1 + w2 - w3 + w4))


def plant_derivative(state: np.ndarray, U: Sequence[float]) -> np.ndarray:
    """Eq. (4) (y term corrected) with linear drag: the time derivative of the state.

    Parameters
    ----------
    state : numpy.ndarray, shape (12,)
        x, y, z (m), phi, theta, psi (rad), their rates (m/s, rad/s).
    U : (U1, U2, U3, U4)
        Applied thrust (N) and torques (N·m).

    Returns
    -------
    numpy.ndarray, shape (12,)
    """
    x, y, z, phi, theta, psi, vx, vy, vz, p, q, r = state.tolist()
    U1, U2, U3, U4 = U
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    return np.array([
        vx, vy, vz, p, q, r,
        (cph * sth * cps + sph * sps) * U1 / M - DRAG_X * vx / M,
        (cph * sth * sps - sph * cps) * U1 / M - DRAG_Y * vy / M,
        cph * cth * U1 / M - G - DRAG_Z * vz / M,
        q * r * (IY - IZ) / IX + U2 / IX,
        p * r * (IZ - IX) / IY + U3 / IY,
        p * q * (IX - IY) / IZ + U4 / IZ,
    ])


def plant_step(state: np.ndarray, omega: Sequence[float], step: float,
               dU: Sequence[float] | None = None) -> np.ndarray:
    """The state one communication step later, rotor speeds held: classical RK4.

    The step is split like the FMU's doStep: n = ceil(step / h_internal) equal
    substeps (at least one).

    Parameters
    ----------
    state : numpy.ndarray, shape (12,)
        State at the start of the step.
    omega : (Omega1, Omega2, Omega3, Omega4)
        Rotor-speed commands (rad/s).
    step : float
        Communication step (s).
    dU : (dU1, dU2, dU3, dU4), optional
        Disturbances added to the applied U1 (N), U2..U4 (N·m), held over the step.

    Returns
    -------
    numpy.ndarray, shape (12,)
    """
    n = max(1, math.ceil(step / H_INTERNAL - 1e-9))
    dt = step / n
    U = applied_inputs(*omega)
    if dU is not None:
        U = tuple(u + d for u, d in zip(U, dU))
    x = state
    for _ in range(n):
        k1 = plant_derivative(x, U)
        k2 = plant_derivative(x + 0.5 * dt * k1, U)
        k3 = plant_derivative(x + 0.5 * dt * k2, U)
        k4 = plant_derivative(x + dt * k3, U)
        x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def disturbance(times: np.ndarray, seed: int, amplitude: Sequence[float] | None = None
                ) -> np.ndarray:
    """The disturbed scenario's dU1..dU4 at the times t (s) from 0 (docs/configuration.md,
    ``[disturbance]``).

    dU_i(t) = A_i [ sum_k sin(2 pi f_k t + phi_ik) / sqrt(n_f / 2)
                    + noise_fraction n_i(floor(t / hold_time)) ]

    with ``numpy.random.default_rng(seed)`` drawing first the phases phi (4 x n_f,
    uniform in [0, 2 pi)), then the held samples n (one row of 4 standard normals per
    hold interval); floor with a tolerance of 1e-9 for the rounding of t / hold_time.

    Parameters
    ----------
    times : numpy.ndarray
        Times (s), >= 0.
    seed : int
        The disturbance seed.
    amplitude : 4 floats, optional
        A_i (N, N·m); default ``DISTURBANCE["amplitude"]``.

    Returns
    -------
    numpy.ndarray, shape (len(times), 4)
        dU1 (N), dU2..dU4 (N·m).
    """
    amplitude = np.asarray(DISTURBANCE["amplitude"] if amplitude is None else amplitude)
    freqs = np.asarray(DISTURBANCE["frequencies"])
    hold = DISTURBANCE["hold_time"]
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * math.pi, size=(4, freqs.size))
    sample = np.floor(np.asarray(times) / hold + 1e-9).astype(int)
    held = rng.standard_normal(size=(sample.max() + 1, 4))[sample]
    sines = np.sin(2.0 * math.pi * freqs[None, None, :] * np.asarray(times)[:, None, None]
                   + phases[None, :, :]).sum(axis=2) / math.sqrt(freqs.size / 2.0)
    return amplitude * (sines + DISTURBANCE["noise_fraction"] * held)


# ---------------------------------------------------------------------- fuzzy gains
def _grades(x, centres: np.ndarray, width: float) -> np.ndarray:
    """Grades of evenly spaced triangles (centres ``width`` apart) at x.

    Inside the range, 1 - |x - centre| / width clipped at 0 is the triangle, and at
    the two ends the shoulder, of each label. x: a float or an array (then one row
    per label).
    """
    return np.maximum(0.0, 1.0 - np.abs(x - centres) / width)


def make_mamdani(tables: Sequence[Sequence[Sequence[str]]],
                 output_ranges: Sequence[tuple[float, float]],
                 n_points: int = N_OUTPUT) -> Callable[[float, float], list[float]]:
    """Mamdani systems sharing the inputs, evaluated over a discretised output universe.

    Each system has five even triangles per input over ``ERROR_RANGE`` (error, m) and
    ``ERROR_RATE_RANGE`` (error rate, m/s), inputs clipped to them, five over its
    output range, min for AND and for the implication, max aggregation, and the
    centroid of the aggregated set sampled at ``n_points`` evenly spaced points
    (trapezoid rule).

    Parameters
    ----------
    tables : sequence of 5 x 5 tables of output labels
        ``table[i][j]``: output label for error-rate label i and error label j
        (Tables 1, 2 orientation), labels of ``INPUT_LABELS`` and ``OUTPUT_LABELS``.
    output_ranges : sequence of (low, high)
        Output universe of each system.
    n_points : int
        Points of each output universe (>= 2).

    Returns
    -------
    evaluate(e, de) -> list of float
        The outputs of every system at the error e and the error rate de.
    """
    n_in, n_out = len(INPUT_LABELS), len(OUTPUT_LABELS)
    e_lo, e_hi = ERROR_RANGE
    d_lo, d_hi = ERROR_RATE_RANGE
    e_centres = np.linspace(e_lo, e_hi, n_in)
    d_centres = np.linspace(d_lo, d_hi, n_in)
    e_width = (e_hi - e_lo) / (n_in - 1)
    d_width = (d_hi - d_lo) / (n_in - 1)
    # rules[s, L, i * n_in + j] = 1 where system s maps (de label i, e label j) to label L
    rules = np.array([[[float(label == out) for row in table for label in row]
                       for out in OUTPUT_LABELS] for table in tables])
    universe = np.array([np.linspace(lo, hi, n_points) for lo, hi in output_ranges])
    output_grades = np.array([
        _grades(y, np.linspace(lo, hi, n_out)[:, None], (hi - lo) / (n_out - 1))
        for y, (lo, hi) in zip(universe, output_ranges)])           # systems x labels x points
    weights = np.ones(n_points)
    weights[[0, -1]] = 0.5                                           # trapezoid rule
    moment_weights = weights * universe

    def evaluate(e: float, de: float) -> list[float]:
        e = min(max(e, e_lo), e_hi)
        de = min(max(de, d_lo), d_hi)
        firing = np.minimum.outer(_grades(de, d_centres, d_width),
                                  _grades(e, e_centres, e_width)).ravel()  # AND = min
        alpha = (rules * firing).max(axis=2)                          # strongest rule per label
        aggregated = np.minimum(alpha[:, :, None], output_grades).max(axis=1)  # min, then max
        # the grades of either input sum to 1, so some rule fires at >= 1/2: area > 0
        return ((aggregated * moment_weights).sum(axis=1) / (aggregated @ weights)).tolist()

    return evaluate


def fuzzy_gains(n_points: int = N_OUTPUT) -> Callable[[float, float], list[float]]:
    """Tables 1 and 2 in one pass: ``evaluate(e, de) -> [Kp, Kd]``."""
    return make_mamdani((TABLE_1_KP, TABLE_2_KD), (KP_RANGE, KD_RANGE), n_points)


def mamdani(rule_base_name: str, n_points: int = N_OUTPUT) -> Callable[[float, float], float]:
    """One system, ``"kp"`` (Table 1) or ``"kd"`` (Table 2): ``evaluate(e, de) -> float``."""
    systems = {"kp": (TABLE_1_KP, KP_RANGE), "kd": (TABLE_2_KD, KD_RANGE)}
    if rule_base_name not in systems:
        raise ValueError(f"rule_base_name must be 'kp' or 'kd', got {rule_base_name!r}")
    table, output_range = systems[rule_base_name]
    both = make_mamdani((table,), (output_range,), n_points)

    def evaluate(e: float, de: float) -> float:
        return both(e, de)[0]

    return evaluate


# ---------------------------------------------------------------------- position loop
def reference_attitude(x_ref: float, y_ref: float, vx_ref: float, vy_ref: float,
                       x: float, y: float, vx: float, vy: float, psi: float,
                       kp_x: float, kd_x: float, kp_y: float, kd_y: float,
                       error_rate: bool = True, rotate: bool = True) -> tuple[float, float]:
    """Eq. (5) and eq. (6) with the measured yaw.

    Positions in m, velocities in m/s, psi in rad, gains in rad/m and rad·s/m. The
    derivative term is on the error rate (``error_rate``, eq. 5) or on the measured
    velocity alone ([3]: kd (0 - v)); without ``rotate`` phi_ref = u_y, theta_ref = u_x
    (world frame, [3]). Returns (phi_ref, theta_ref) in rad.
    """
    r = 1.0 if error_rate else 0.0
    u_x = kp_x * (x_ref - x) + kd_x * (r * vx_ref - vx)   # eq. (5), consistent signs
    u_y = -(kp_y * (y_ref - y) + kd_y * (r * vy_ref - vy))
    if not rotate:
        return u_y, u_x
    c, s = math.cos(psi), math.sin(psi)
    return u_y * c + u_x * s, -u_y * s + u_x * c          # eq. (6)


# ---------------------------------------------------------------------- reference derivatives
#: Memory of :func:`reference_derivatives` before its first sample: (x1, x2) of the
#: phi_ref filter, (x1, x2) of the theta_ref filter, the previous phi_ref and
#: theta_ref, and the "started" flag.
SVF_RESET = (0.0,) * 7


def svf_coefficients(omega_f: float, dt: float) -> tuple[float, ...]:
    """The state-variable filter x1' = x2, x2' = w² (u - x1) - 2 w x2, discretised exactly
    for an input linear between samples (first-order hold).

    With the augmented state (x1, x2, u, u') the held ramp is itself a linear system,
    so one matrix exponential gives x_k = Phi x_{k-1} + Ga u_{k-1} + Gb (u_k - u_{k-1}).

    Parameters
    ----------
    omega_f : float
        Filter bandwidth w (rad/s).
    dt : float
        Sample period (s).

    Returns
    -------
    tuple of float
        (Phi11, Phi12, Phi21, Phi22, Ga1, Ga2, Gb1, Gb2, w², 2 w).
    """
    w = omega_f
    augmented = np.array([[0.0, 1.0, 0.0, 0.0],
                          [-w * w, -2.0 * w, w * w, 0.0],
                          [0.0, 0.0, 0.0, 1.0],
                          [0.0, 0.0, 0.0, 0.0]])
    E = expm(augmented * dt)
    # the u' column gives the response to a unit slope, i.e. to u_k - u_{k-1} = dt
    return (E[0, 0], E[0, 1], E[1, 0], E[1, 1], E[0, 2], E[1, 2],
            E[0, 3] / dt, E[1, 3] / dt, w * w, 2.0 * w)


def _svf_sample(f: tuple[float, ...], x1: float, x2: float, u_prev: float,
                u: float) -> tuple[float, float, float]:
    """One filter advanced to the input u: (x1, x2, second derivative)."""
    a11, a12, a21, a22, ga1, ga2, gb1, gb2, w2, two_w = f
    du = u - u_prev
    x1, x2 = (a11 * x1 + a12 * x2 + ga1 * u_prev + gb1 * du,
              a21 * x1 + a22 * x2 + ga2 * u_prev + gb2 * du)
    return x1, x2, w2 * (u - x1) - two_w * x2


def reference_derivatives(f: tuple[float, ...], memory: Sequence[float], phi_ref: float,
                          theta_ref: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """First and second derivatives of phi_ref and theta_ref (inputs of eq. 11, 12).

    At the first sample (``memory[6] == 0``) each filter starts at rest on its input
    (x1 = u, x2 = 0) and both derivatives are 0; afterwards each filter advances from
    the previous input to the new one and the outputs are read from the new state and
    input (no sample of delay).

    Parameters
    ----------
    f : tuple of float
        :func:`svf_coefficients`.
    memory : sequence of 7 floats
        :data:`SVF_RESET` at the start, then the memory returned by the previous call.
    phi_ref, theta_ref : float
        Reference angles (rad).

    Returns
    -------
    (memory, (phi_ref_dot, phi_ref_ddot, theta_ref_dot, theta_ref_ddot))
        The new memory and the derivatives (rad/s, rad/s²).
    """
    if not memory[6]:
        return (phi_ref, 0.0, theta_ref, 0.0, phi_ref, theta_ref, 1.0), (0.0, 0.0, 0.0, 0.0)
    p1, p2, p_dd = _svf_sample(f, memory[0], memory[1], memory[4], phi_ref)
    q1, q2, q_dd = _svf_sample(f, memory[2], memory[3], memory[5], theta_ref)
    return (p1, p2, q1, q2, phi_ref, theta_ref, 1.0), (p2, p_dd, q2, q_dd)


# ---------------------------------------------------------------------- attitude and thrust
def _sat(s: float) -> float:
    """Eq. (16): the unit saturation."""
    return min(max(s, -1.0), 1.0)


def _smc_axis(c: float, K: float, a: float, a_dot: float, ref: float, ref_dot: float,
              ref_ddot: float, f: float, b: float) -> float:
    """Eq. (11)-(13) for one angle: the torque that gives s' = -s - K sat(s)."""
    s = c * (a - ref) + (a_dot - ref_dot)                  # eq. (8)-(10)
    return (-c * a - (c + 1.0) * a_dot + c * ref + (c + 1.0) * ref_dot
            - f - K * _sat(s) + ref_ddot) / b


def attitude_smc(phi: float, theta: float, psi: float,
                 phi_dot: float, theta_dot: float, psi_dot: float,
                 phi_ref: float, phi_ref_dot: float, phi_ref_ddot: float,
                 theta_ref: float, theta_ref_dot: float, theta_ref_ddot: float,
                 psi_ref: float, psi_ref_dot: float,
                 psi_ref_ddot: float) -> tuple[float, float, float]:
    """Attitude sliding-mode control, eq. (8)-(13): (U2, U3, U4) in N·m.

    Angles in rad, rates in rad/s, reference accelerations in rad/s²; f and b of
    eq. (7) from the nominal inertias.
    """
    return (_smc_axis(C_PHI, K_PHI, phi, phi_dot, phi_ref, phi_ref_dot, phi_ref_ddot,
                      theta_dot * psi_dot * (IY - IZ) / IX, 1.0 / IX),
            _smc_axis(C_THETA, K_THETA, theta, theta_dot, theta_ref, theta_ref_dot,
                      theta_ref_ddot, phi_dot * psi_dot * (IZ - IX) / IY, 1.0 / IY),
            _smc_axis(C_PSI, K_PSI, psi, psi_dot, psi_ref, psi_ref_dot, psi_ref_ddot,
                      phi_dot * theta_dot * (IX - IY) / IZ, 1.0 / IZ))


def thrust_hsmc(x: float, y: float, z: float, vx: float, vy: float, vz: float,
                phi: float, theta: float, psi: float,
                x_ref: float, y_ref: float, z_ref: float,
                vx_ref: float, vy_ref: float, vz_ref: float,
                ax_ref: float, ay_ref: float, az_ref: float) -> float:
    """Aggregated hierarchical SMC, eq. (17)-(27) without the divisions by b_x, b_y: U1 (N).

    Positions in m, velocities in m/s, angles in rad, accelerations in m/s².
    U1 = [l1 l2 n_x + l2 n_y + n_z - K S3 - eta sat(S3)] / (l1 l2 b_x + l2 b_y + b_z)
    with n_i = -c_i (i' - i_ref') + i_ref'' - f_i; a denominator smaller than
    ``DENOMINATOR_MIN`` in magnitude is replaced by that bound with its sign, and U1
    is limited to [0, U1_MAX].
    """
    s1 = C_X * (x - x_ref) + (vx - vx_ref)                 # eq. (17)-(19)
    s2 = C_Y * (y - y_ref) + (vy - vy_ref)
    s3 = C_Z * (z - z_ref) + (vz - vz_ref)
    S3 = LAMBDA2 * (LAMBDA1 * s1 + s2) + s3                # eq. (20)-(22)
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    b_x = (cph * sth * cps + sph * sps) / M                # eq. (7)
    b_y = (cph * sth * sps - sph * cps) / M
    b_z = cph * cth / M
    n_x = -C_X * (vx - vx_ref) + ax_ref + DRAG_X * vx / M
    n_y = -C_Y * (vy - vy_ref) + ay_ref + DRAG_Y * vy / M
    n_z = -C_Z * (vz - vz_ref) + az_ref + G + DRAG_Z * vz / M
    den = LAMBDA1 * LAMBDA2 * b_x + LAMBDA2 * b_y + b_z
    if abs(den) < DENOMINATOR_MIN:
        den = math.copysign(DENOMINATOR_MIN, den) if den != 0.0 else DENOMINATOR_MIN
    U1 = (LAMBDA1 * LAMBDA2 * n_x + LAMBDA2 * n_y + n_z - K_REACH * S3 - ETA * _sat(S3)) / den
    return min(max(U1, 0.0), U1_MAX)


def allocation(U1: float, U2: float, U3: float,
               U4: float) -> tuple[float, float, float, float]:
    """Eq. (2) inverted: U1 (N), U2..U4 (N·m) to rotor speeds (rad/s), limited."""
    A = U1 / CT
    B = U2 / (ARM * CT)
    C = U3 / (ARM * CT)
    D = U4 / CD
    w_max = OMEGA_MAX * OMEGA_MAX
    return tuple(math.sqrt(min(max(w, 0.0), w_max)) for w in
                 ((A + B + C - D) / 4.0, (A + B - C + D) / 4.0,
                  (A - B - C - D) / 4.0, (A - B + C + D) / 4.0))
