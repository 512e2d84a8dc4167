"""Linearisation of the plant FMU through its ModelExchange interface (FMI 2.0 or 3.0).

The matrices come from the same ``Quadcopter.fmu`` the co-simulation runs:
``fmi2GetDirectionalDerivative`` (``fmi3GetDirectionalDerivative``) gives the
exact Jacobians, and central finite differences of ``fmi2GetDerivatives`` /
``fmi2GetReal`` (``fmi3GetContinuousStateDerivatives`` / ``fmi3GetFloat64``)
check them. An
independent analytic Jacobian of eq. (4) (:func:`analytic_jacobian`) is the
reference the tests hold both against; with the plant options (rotor lag,
Newton-Euler) the reference is :func:`reference_jacobian`, the complex-step
derivative of an independent model of them (:func:`option_derivative`).

With a rotor lag (``tau_motor > 0``) the actual rotor speeds are states:
the linearisation's states are then :data:`STATES` and :data:`LAGS`;
without, the FMU's inert lag states are left out.

State, input and output names are the contract of docs/architecture.md.
"""
from __future__ import annotations

import ctypes
import math
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..signals import STATES

#: The rotor-lag states (the actual rotor speeds), states after STATES with a lag.
LAGS = ("Omega1_lag", "Omega2_lag", "Omega3_lag", "Omega4_lag")
#: Rotor-speed inputs (rad/s).
ROTOR_INPUTS = ("Omega1", "Omega2", "Omega3", "Omega4")
#: Additive disturbance inputs on U1..U4 (N, N·m).
DISTURBANCE_INPUTS = ("dU1", "dU2", "dU3", "dU4")
#: All FMU inputs, in the order of :attr:`PlantLinearization.B`.
INPUTS = ROTOR_INPUTS + DISTURBANCE_INPUTS
#: Generalized inputs (N, N·m).
GENERALIZED = ("U1", "U2", "U3", "U4")
#: FMU outputs: the twelve states and the applied U1..U4.
OUTPUTS = STATES + GENERALIZED
#: Model parameters the analytic model needs (names as in the FMU).
PARAMETER_NAMES = ("m", "g", "Ix", "Iy", "Iz", "l", "Ct", "Cd",
                   "drag_x", "drag_y", "drag_z", "Omega_max")
#: The plant options (FMU parameters; an FMU without them has the paper's plant).
OPTION_NAMES = ("tau_motor", "newton_euler", "Jr")
#: Spin direction of each rotor about the body z axis (rotors 1, 3 counterclockwise).
SPIN = np.array([1.0, -1.0, 1.0, -1.0])


def lagged(p: dict) -> bool:
    """Has the plant ``p`` a rotor lag (its actual rotor speeds are states)?"""
    return p.get("tau_motor", 0.0) > 0.0


def plant_states(p: dict) -> tuple[str, ...]:
    """The linearisation's states for plant parameters ``p``."""
    return STATES + (LAGS if lagged(p) else ())


# --------------------------------------------------------------------------
# Analytic model, eq. (2) and eq. (4) with the corrected y-term and drag
# --------------------------------------------------------------------------

def mixer(p: dict, omega) -> np.ndarray:
    """Eq. (2): rotor speeds (clipped to [0, Omega_max]) to U1..U4."""
    w = np.clip(np.asarray(omega, float), 0.0, p["Omega_max"]) ** 2
    a = p["l"] / math.sqrt(2.0)
    ct, cd = p["Ct"], p["Cd"]
    return np.array([ct * w.sum(),
                     a * ct * (w[0] + w[1] - w[2] - w[3]),
                     a * ct * (w[0] - w[1] - w[2] + w[3]),
                     cd * (-w[0] + w[1] - w[2] + w[3])])


def mixer_jacobian(p: dict, omega) -> np.ndarray:
    """dU/dOmega (4x4) of eq. (2); zero columns for a rotor at or beyond a limit."""
    om = np.asarray(omega, float)
    a = p["l"] / math.sqrt(2.0)
    ct, cd = p["Ct"], p["Cd"]
    M = np.array([[ct, ct, ct, ct],
                  [a * ct, a * ct, -a * ct, -a * ct],
                  [a * ct, -a * ct, -a * ct, a * ct],
                  [-cd, cd, -cd, cd]])
    inside = (om > 0.0) & (om < p["Omega_max"])
    return M * (2.0 * om * inside)[None, :]


def state_derivative(p: dict, x, U) -> np.ndarray:
    """Right-hand side of eq. (4) (y-term corrected, linear drag) for the
    state order :data:`STATES` and generalized inputs ``U`` (applied)."""
    X, Y, Z, ph, th, ps, vx, vy, vz, dph, dth, dps = np.asarray(x, float)
    U1, U2, U3, U4 = np.asarray(U, float)
    m, g = p["m"], p["g"]
    Ix, Iy, Iz = p["Ix"], p["Iy"], p["Iz"]
    cf, sf, ct, st, cp, sp = (math.cos(ph), math.sin(ph), math.cos(th),
                              math.sin(th), math.cos(ps), math.sin(ps))
    return np.array([
        vx, vy, vz, dph, dth, dps,
        (cf * st * cp + sf * sp) * U1 / m - p["drag_x"] * vx / m,
        (cf * st * sp - sf * cp) * U1 / m - p["drag_y"] * vy / m,
        cf * ct * U1 / m - g - p["drag_z"] * vz / m,
        dth * dps * (Iy - Iz) / Ix + U2 / Ix,
        dph * dps * (Iz - Ix) / Iy + U3 / Iy,
        dph * dth * (Ix - Iy) / Iz + U4 / Iz,
    ])


def analytic_jacobian(p: dict, x, omega, dU=(0.0, 0.0, 0.0, 0.0)):
    """Analytic Jacobian of eq. (4) with the mixer of eq. (2).

    Parameters
    ----------
    p : dict
        Parameters by FMU name (:data:`PARAMETER_NAMES`).
    x : array_like, 12
        State in the order :data:`STATES`.
    omega : array_like, 4
        Rotor speeds (rad/s).
    dU : array_like, 4
        Additive disturbances on U1..U4.

    Returns
    -------
    A : ndarray (12, 12)
        d x' / d x.
    B : ndarray (12, 8)
        d x' / d (Omega1..4, dU1..4).
    B_U : ndarray (12, 4)
        d x' / d U (the generalized inputs as applied).
    """
    X, Y, Z, ph, th, ps, vx, vy, vz, dph, dth, dps = np.asarray(x, float)
    U = mixer(p, omega) + np.asarray(dU, float)
    U1 = U[0]
    m = p["m"]
    Ix, Iy, Iz = p["Ix"], p["Iy"], p["Iz"]
    cf, sf, ct, st, cp, sp = (math.cos(ph), math.sin(ph), math.cos(th),
                              math.sin(th), math.cos(ps), math.sin(ps))
    A = np.zeros((12, 12))
    for i in range(6):
        A[i, 6 + i] = 1.0
    # vx' = (cf st cp + sf sp) U1/m - drag_x vx/m
    A[6, 3] = (-sf * st * cp + cf * sp) * U1 / m
    A[6, 4] = (cf * ct * cp) * U1 / m
    A[6, 5] = (-cf * st * sp + sf * cp) * U1 / m
    A[6, 6] = -p["drag_x"] / m
    # vy' = (cf st sp - sf cp) U1/m - drag_y vy/m
    A[7, 3] = (-sf * st * sp - cf * cp) * U1 / m
    A[7, 4] = (cf * ct * sp) * U1 / m
    A[7, 5] = (cf * st * cp + sf * sp) * U1 / m
    A[7, 7] = -p["drag_y"] / m
    # vz' = cf ct U1/m - g - drag_z vz/m
    A[8, 3] = -sf * ct * U1 / m
    A[8, 4] = -cf * st * U1 / m
    A[8, 8] = -p["drag_z"] / m
    # rotational
    A[9, 10] = dps * (Iy - Iz) / Ix
    A[9, 11] = dth * (Iy - Iz) / Ix
    A[10, 9] = dps * (Iz - Ix) / Iy
    A[10, 11] = dph * (Iz - Ix) / Iy
    A[11, 9] = dth * (Ix - Iy) / Iz
    A[11, 10] = dph * (Ix - Iy) / Iz
    B_U = np.zeros((12, 4))
    B_U[6, 0] = (cf * st * cp + sf * sp) / m
    B_U[7, 0] = (cf * st * sp - sf * cp) / m
    B_U[8, 0] = cf * ct / m
    B_U[9, 1] = 1.0 / Ix
    B_U[10, 2] = 1.0 / Iy
    B_U[11, 3] = 1.0 / Iz
    B = np.hstack([B_U @ mixer_jacobian(p, omega), B_U])
    return A, B, B_U


def _euler_matrices(phi, theta):
    """W (body rates = W eta_dot) and its partial derivatives in phi, theta."""
    c, s = np.cos, np.sin
    W = np.array([[1.0, 0.0, -s(theta)], [0.0, c(phi), s(phi) * c(theta)],
                  [0.0, -s(phi), c(phi) * c(theta)]])
    W_phi = np.array([[0.0, 0.0, 0.0], [0.0, -s(phi), c(phi) * c(theta)],
                      [0.0, -c(phi), -s(phi) * c(theta)]])
    W_theta = np.array([[0.0, 0.0, -c(theta)], [0.0, 0.0, -s(phi) * s(theta)],
                        [0.0, 0.0, -c(phi) * s(theta)]])
    return W, W_phi, W_theta


def option_derivative(p: dict, x, omega, dU=(0.0, 0.0, 0.0, 0.0), wind=(0.0, 0.0, 0.0)):
    """The plant's state derivative with its options, for the states
    :func:`plant_states` (``x``), commanded rotor speeds ``omega`` inside
    [0, Omega_max], disturbances and wind; complex arguments allowed (for
    :func:`reference_jacobian`). Newton-Euler is written with the body rates
    omega = W eta_dot: I omega' = tau - omega x (I omega + Jr spin e3) -
    Jr spin' e3, eta'' = W^-1 (omega' - W' eta_dot)."""
    x = np.asarray(x)
    omega = np.asarray(omega)
    tau = p.get("tau_motor", 0.0)
    rotors = x[12:16] if lagged(p) else omega
    rotor_rate = (omega - rotors) / tau if lagged(p) else np.zeros(4)
    a = p["l"] / math.sqrt(2.0)
    M = np.array([[p["Ct"]] * 4, [a * p["Ct"], a * p["Ct"], -a * p["Ct"], -a * p["Ct"]],
                  [a * p["Ct"], -a * p["Ct"], -a * p["Ct"], a * p["Ct"]],
                  [-p["Cd"], p["Cd"], -p["Cd"], p["Cd"]]])
    U = M @ rotors ** 2 + np.asarray(dU)
    ph, th, ps = x[3], x[4], x[5]
    eta_dot = x[9:12]
    c, s = np.cos, np.sin
    thrust_direction = np.array([c(ph) * s(th) * c(ps) + s(ph) * s(ps),
                                 c(ph) * s(th) * s(ps) - s(ph) * c(ps), c(ph) * c(th)])
    drag = np.array([p["drag_x"], p["drag_y"], p["drag_z"]])
    acc = thrust_direction * U[0] / p["m"] - np.array([0.0, 0.0, p["g"]]) \
        - drag * (x[6:9] - np.asarray(wind)) / p["m"]
    I = np.array([p["Ix"], p["Iy"], p["Iz"]])
    if p.get("newton_euler", 0.0):
        W, W_phi, W_theta = _euler_matrices(ph, th)
        w = W @ eta_dot
        Jr = p.get("Jr", 0.0)
        h = np.array([0.0, 0.0, Jr * (SPIN @ rotors)])
        torque = U[1:] - np.cross(w, I * w + h) - np.array([0.0, 0.0, Jr * (SPIN @ rotor_rate)])
        W_dot = W_phi * eta_dot[0] + W_theta * eta_dot[1]
        eta_ddot = np.linalg.solve(W, torque / I - W_dot @ eta_dot)
    else:
        dph, dth, dps = eta_dot
        eta_ddot = np.array([dth * dps * (p["Iy"] - p["Iz"]) / p["Ix"] + U[1] / p["Ix"],
                             dph * dps * (p["Iz"] - p["Ix"]) / p["Iy"] + U[2] / p["Iy"],
                             dph * dth * (p["Ix"] - p["Iy"]) / p["Iz"] + U[3] / p["Iz"]])
    out = np.concatenate([x[6:9], eta_dot, acc, eta_ddot])
    return np.concatenate([out, rotor_rate]) if lagged(p) else out


def reference_jacobian(p: dict, x, omega, dU=(0.0, 0.0, 0.0, 0.0)):
    """``(A, B)`` of :func:`option_derivative` by complex-step differentiation
    (exact to rounding: no difference is taken): A over the states
    :func:`plant_states`, B over :data:`INPUTS`."""
    x = np.asarray(x, float)
    z0 = np.concatenate([x, np.asarray(omega, float), np.asarray(dU, float)])
    n = len(x)
    h = 1e-30
    columns = []
    for j in range(len(z0)):
        z = z0.astype(complex)
        z[j] += 1j * h
        columns.append(option_derivative(p, z[:n], z[n:n + 4], z[n + 4:]).imag / h)
    J = np.array(columns).T
    return J[:, :n], J[:, n:]


def hover_rotor_speed(p: dict) -> float:
    """Rotor speed (rad/s) at which four equal rotors carry m g."""
    return math.sqrt(p["m"] * p["g"] / (4.0 * p["Ct"]))


# --------------------------------------------------------------------------
# Operating point and result
# --------------------------------------------------------------------------

@dataclass
class OperatingPoint:
    """A plant operating point: state (order :data:`STATES`), commanded rotor
    speeds and disturbances, with a label for the report; ``m_payload``: the
    payload carried (kg, the FMU's ``m_payload``: part of the plant there,
    not an input of the linearisation); ``rotor``: the actual rotor speeds
    (the lag states; None: the commanded ones, the lag's equilibrium)."""

    x: np.ndarray
    omega: np.ndarray
    dU: np.ndarray = field(default_factory=lambda: np.zeros(4))
    label: str = "hover"
    m_payload: float = 0.0
    rotor: np.ndarray | None = None

    def full_state(self, p: dict) -> np.ndarray:
        """The state over :func:`plant_states` of plant ``p``."""
        if not lagged(p):
            return np.asarray(self.x, float)
        rotor = (np.clip(self.omega, 0.0, p["Omega_max"]) if self.rotor is None
                 else np.asarray(self.rotor, float))
        return np.concatenate([np.asarray(self.x, float), rotor])

    def as_dict(self) -> dict:
        out = {"label": self.label,
               "state": dict(zip(STATES, map(float, self.x))),
               "inputs": dict(zip(INPUTS, map(float, np.concatenate([self.omega, self.dU])))),
               "m_payload": float(self.m_payload)}
        if self.rotor is not None:
            out["rotor_speeds"] = [float(v) for v in self.rotor]
        return out


def hover_point(p: dict, psi: float = 0.5, position=(0.0, 0.0, 0.0)) -> OperatingPoint:
    """Hover at yaw ``psi`` (default: the spiral's 0.5 rad), all rates zero."""
    x = np.zeros(12)
    x[0:3] = position
    x[5] = psi
    om = np.full(4, hover_rotor_speed(p))
    return OperatingPoint(x=x, omega=om, label=f"hover, psi = {psi:g} rad")


@dataclass
class PlantLinearization:
    """A, B, C, D of the plant at one operating point.

    ``A`` rows and columns are ``states`` (:data:`STATES`, then :data:`LAGS`
    with a rotor lag); ``B``/``D`` columns are :data:`INPUTS` (Omega1..4,
    dU1..4); ``C``/``D`` rows are :data:`OUTPUTS`. ``B_fd`` etc. are the
    central finite-difference counterparts, ``x_dot`` the state derivative at
    the point (zero at an equilibrium).
    """

    point: OperatingPoint
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    A_fd: np.ndarray
    B_fd: np.ndarray
    C_fd: np.ndarray
    D_fd: np.ndarray
    x_dot: np.ndarray
    y: np.ndarray
    parameters: dict
    states: tuple[str, ...] = STATES

    @property
    def max_fd_deviation(self) -> float:
        """Largest |directional derivative - finite difference|, relative to
        max(1, |entry|)."""
        dev = 0.0
        for exact, fd in ((self.A, self.A_fd), (self.B, self.B_fd),
                          (self.C, self.C_fd), (self.D, self.D_fd)):
            dev = max(dev, float(np.max(np.abs(exact - fd) / np.maximum(1.0, np.abs(exact)))))
        return dev

    def ss(self, name: str = "plant"):
        """The plant as a ``control.StateSpace`` with named signals
        (inputs Omega1..4, dU1..4; outputs the states and U1..U4)."""
        import control
        return control.ss(self.A, self.B, self.C, self.D, name=name,
                          states=list(self.states), inputs=list(INPUTS), outputs=list(OUTPUTS))

    def ss_generalized(self, allocation_jacobian: np.ndarray, name: str = "plant_U"):
        """The plant driven by commanded U1..U4 through the allocation
        block: B_U = B_Omega · dOmega/dU (``allocation_jacobian``, 4x4)."""
        import control
        J = np.asarray(allocation_jacobian, float)
        B_U = self.B[:, :4] @ J
        D_U = self.D[:, :4] @ J
        return control.ss(self.A, B_U, self.C, D_U, name=name, states=list(self.states),
                          inputs=list(GENERALIZED), outputs=list(OUTPUTS))


# --------------------------------------------------------------------------
# The FMU through fmpy's ModelExchange interface
# --------------------------------------------------------------------------

class ModelExchangePlant:
    """The plant FMU (FMI 2.0 or 3.0) instantiated for ModelExchange: evaluate
    derivatives, outputs and directional derivatives at any (state, input) point.

    The FMU is extracted into a folder of its own, removed on :meth:`close`
    (``cosim.fmi.archive.extract_to``); instantiation, parameters and the
    initialisation go through the FMU access layer (``cosim.fmi.instance``).
    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, fmu_path: str | Path | None = None, parameters: dict | None = None):
        from ..fmi.archive import model_exchange_description  # fmpy: not on importing this

        if fmu_path is None:
            import fmu as fmu_pkg
            fmu_path = fmu_pkg.build_fmu()
        self.fmu_path = Path(fmu_path)
        self.md = model_exchange_description(self.fmu_path)
        self.fmu = None
        self._tmp = tempfile.mkdtemp(prefix="quadcosim-lin-")
        try:
            self._open(parameters)
        except BaseException:
            self.close()  # a refused FMU leaves no instance and no extracted folder behind
            raise

    def _open(self, parameters: dict | None) -> None:
        """Extract, check and instantiate the FMU, and initialise it with ``parameters``."""
        from ..fmi.archive import extract_to

        unzip = extract_to(self.fmu_path, self._tmp)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        missing = [n for n in STATES + INPUTS + OUTPUTS if n not in self.vr]
        if missing:
            raise ValueError(f"{self.fmu_path}: variables missing: {missing}")
        # States as the FMU orders them (the paper's plant's FMU has no lag states).
        fmu_states = [d.variable.derivative.name for d in self.md.derivatives]
        if sorted(fmu_states) not in (sorted(STATES), sorted(STATES + LAGS)):
            raise ValueError(f"FMU states {fmu_states} differ from {STATES} (and {LAGS})")
        self.directional_derivatives = _provides_directional_derivatives(self.md, unzip)
        self.parameters = {}
        for v in self.md.modelVariables:
            if v.name in PARAMETER_NAMES + OPTION_NAMES:
                self.parameters[v.name] = float(v.start)
        overrides = dict(parameters or {})
        unknown = [k for k in overrides if k not in self.vr]
        if unknown:
            raise ValueError(f"unknown FMU parameters: {unknown}")
        self.parameters.update({k: float(v) for k, v in overrides.items()
                                if k in PARAMETER_NAMES + OPTION_NAMES})
        self.states = plant_states(self.parameters)  # the lag states only when they act
        self._perm = [fmu_states.index(n) for n in self.states]  # ours -> FMU index
        self._der_vr = [d.variable.valueReference for d in self.md.derivatives]
        self._der_vr_ours = [self._der_vr[i] for i in self._perm]
        self._start(unzip, overrides)

    def _start(self, unzip: str, overrides: dict) -> None:
        """Instantiate, set ``overrides``, initialise at t = 0 and enter continuous-time mode."""
        from ..fmi.archive import variables
        from ..fmi.instance import calls_for

        self.fmi = calls_for(self.md, "modelExchange")
        self.fmu = self.fmi.load(self.md, unzip, "linearize")
        self.fmi.start_instance(self.fmu, self.fmu_path.name)
        # the calls that differ between the versions
        self._set_real, self._get_real, self._get_derivatives, update = \
            self.fmi.model_calls(self.fmu)
        self.fmi.set_parameters(self.fmu, variables(self.md), overrides, 0.0)
        self.fmi.initialize(self.fmu, 0.0)
        while True:
            res = update()
            needed = res[0] if isinstance(res, tuple) else getattr(res, "newDiscreteStatesNeeded", False)
            if not needed:
                break
        self.fmu.enterContinuousTimeMode()
        self.nx = len(self._der_vr)
        self._xbuf = (ctypes.c_double * self.nx)()
        self._dxbuf = (ctypes.c_double * self.nx)()
        self.fmu.getContinuousStates(self._xbuf, self.nx)  # the states not ours keep these

    # -- evaluation -------------------------------------------------------

    def set_point(self, x, u) -> None:
        """Set the state (order :attr:`states`) and the eight inputs."""
        for i_ours, i_fmu in enumerate(self._perm):
            self._xbuf[i_fmu] = float(x[i_ours])
        self.fmu.setTime(0.0)
        self.fmu.setContinuousStates(self._xbuf, self.nx)
        self._set_real([self.vr[n] for n in INPUTS], [float(v) for v in u])

    def derivatives(self, x, u) -> np.ndarray:
        self.set_point(x, u)
        self._get_derivatives(self._dxbuf, self.nx)
        return np.array([self._dxbuf[i] for i in self._perm])

    def outputs(self, x, u) -> np.ndarray:
        self.set_point(x, u)
        return np.array(self._get_real([self.vr[n] for n in OUTPUTS]))

    def directional(self, x, u):
        """A, B, C, D from the FMU's directional derivatives, one known at a time."""
        self.set_point(x, u)
        unknown = self._der_vr_ours + [self.vr[n] for n in OUTPUTS]
        knowns = [self.vr[n] for n in self.states] + [self.vr[n] for n in INPUTS]
        J = np.zeros((len(unknown), len(knowns)))
        for j, k in enumerate(knowns):
            J[:, j] = self.fmu.getDirectionalDerivative(unknown, [k], [1.0])
        n = len(self.states)
        return J[:n, :n], J[:n, n:], J[n:, :n], J[n:, n:]

    def finite_differences(self, x, u, rel_step: float = 1e-6):
        """A, B, C, D from central differences; step rel_step * max(1, |v|)."""
        x = np.asarray(x, float)
        u = np.asarray(u, float)
        z0 = np.concatenate([x, u])
        n = len(self.states)
        cols_f, cols_g = [], []
        for j in range(len(z0)):
            h = rel_step * max(1.0, abs(z0[j]))
            zp, zm = z0.copy(), z0.copy()
            zp[j] += h
            zm[j] -= h
            cols_f.append((self.derivatives(zp[:n], zp[n:]) - self.derivatives(zm[:n], zm[n:])) / (2 * h))
            cols_g.append((self.outputs(zp[:n], zp[n:]) - self.outputs(zm[:n], zm[n:])) / (2 * h))
        F = np.array(cols_f).T
        G = np.array(cols_g).T
        return F[:, :n], F[:, n:], G[:, :n], G[:, n:]

    def linearize(self, point: OperatingPoint) -> PlantLinearization:
        if "m_payload" in self.vr:
            self._set_real([self.vr["m_payload"]], [float(point.m_payload)])
        elif point.m_payload:
            raise ValueError(f"{self.fmu_path} has no payload input m_payload")
        u = np.concatenate([point.omega, point.dU])
        x = point.full_state(self.parameters)
        A_fd, B_fd, C_fd, D_fd = self.finite_differences(x, u)
        if self.directional_derivatives:
            A, B, C, D = self.directional(x, u)
        else:  # pragma: no cover - the project's FMU provides them
            A, B, C, D = A_fd, B_fd, C_fd, D_fd
        return PlantLinearization(point=point, A=A, B=B, C=C, D=D, A_fd=A_fd, B_fd=B_fd,
                                  C_fd=C_fd, D_fd=D_fd, x_dot=self.derivatives(x, u),
                                  y=self.outputs(x, u), parameters=dict(self.parameters),
                                  states=self.states)

    # -- lifetime ---------------------------------------------------------

    def close(self) -> None:
        if self.fmu is not None:
            try:
                self.fmu.terminate()
            except Exception:  # noqa: BLE001 - best effort on teardown
                pass
            self.fmu.freeInstance()
            self.fmu = None
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _provides_directional_derivatives(md, unzip: str) -> bool:
    """The ModelExchange capability flag. fmpy 0.3 reads FMI 2.0's
    ``providesDirectionalDerivative`` but not FMI 3.0's
    ``providesDirectionalDerivatives``, which is read from the XML here."""
    if not md.fmiVersion.startswith("3."):
        return bool(md.modelExchange.providesDirectionalDerivative)
    import xml.etree.ElementTree as ET
    me = ET.parse(Path(unzip) / "modelDescription.xml").getroot().find("ModelExchange")
    return me is not None and me.get("providesDirectionalDerivatives") in ("true", "1")


def linearize_plant(point: OperatingPoint | None = None, fmu_path=None,
                    parameters: dict | None = None) -> PlantLinearization:
    """Linearise the plant FMU at ``point`` (default: hover at psi = 0.5 rad)."""
    with ModelExchangePlant(fmu_path, parameters) as plant:
        if point is None:
            point = hover_point(plant.parameters)
        return plant.linearize(point)


def analytic_linearization(p: dict, point: OperatingPoint | None = None) -> PlantLinearization:
    """The analytic model of eq. (4) as a :class:`PlantLinearization`
    (no FMU; the finite-difference fields hold the same matrices). For
    tests and for comparing against the FMU."""
    if point is None:
        point = hover_point(p)
    A, B, B_U = analytic_jacobian(p, point.x, point.omega, point.dU)
    U = mixer(p, point.omega) + point.dU
    C = np.vstack([np.eye(12), np.zeros((4, 12))])
    D = np.vstack([np.zeros((12, 8)), np.hstack([mixer_jacobian(p, point.omega), np.eye(4)])])
    x_dot = state_derivative(p, point.x, U)
    y = np.concatenate([point.x, U])
    return PlantLinearization(point=point, A=A, B=B, C=C, D=D, A_fd=A, B_fd=B, C_fd=C, D_fd=D,
                              x_dot=x_dot, y=y, parameters=dict(p))
