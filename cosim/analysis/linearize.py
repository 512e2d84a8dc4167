"""The classical linear view of the controller: the linearisation report as data.

From the same plant FMU (ModelExchange interface, directional derivatives)
and the same controller block objects the co-simulation runs, at an operating
point (default: hover at the trajectory's yaw, 0.5 rad for the spiral; or any
row of a recorded run):

* the plant's A, B, C, D (checked against central finite differences), as
  python-control systems with rotor-speed and generalized inputs; with the
  plant options of a scenario (``scenario``: rotor lag, Newton-Euler) the
  rotor lags are states and every loop below includes them;
* the inner loops (roll, pitch, yaw under the attitude SMC, altitude under
  the HSMC) in their linear region: poles, damping, natural frequency, gain
  and phase margins at the plant input, Bode plots;
* the same loops sampled at the master's communication step (ZOH, the
  command computed at t_k first seen at t_k+1) and the largest stable step;
* a describing-function check of each sat() and of the U1 limit;
* the altitude loop under the adaptive thrust law of ``fuzzy_adaptive`` and
  ``pd_adaptive`` (not from the paper) with the law's two states: poles
  against its design, margins, the sampled loop and its largest stable step;
* the position loop with frozen PD gains over the fuzzy range (heat map of
  the least stable pole) and at the baseline's gains;
* the fuzzy position loop's margins with the position fix's latency and
  sample-and-hold (:mod:`cosim.analysis.estimator_delay`).

:func:`analyse` returns the report as a dict; :mod:`cosim.analysis.report`
writes it (``linearization.md``, ``linearization.json``, the figures) and the
command ``quadcosim linearize`` is :mod:`cosim.commands.linearize`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..signals import STATES
from .adaptive_loop import adaptive_altitude_loop
from .describing_functions import describing_function_check, smc_sat_loop, thrust_limit_loop
from .estimator_delay import estimator_delay_section
from .linear_controllers import (ControllerLinearization, block_jacobian, hover_references,
                                 linearize_controllers)
from .linear_loops import (INNER_LOOPS, LinearLoop, damping, full_inner_loop, generalized_B,
                           generalized_plant, inner_loop, margins, position_loop)
from .linear_plant import (GENERALIZED, INPUTS, OUTPUTS, ModelExchangePlant, OperatingPoint,
                           PlantLinearization, analytic_jacobian, hover_point,
                           lagged, reference_jacobian)

__all__ = ["analyse", "controller_blocks_for", "operating_point_from_run", "trajectory_yaw",
           "SCHEMA", "LOOPS", "KP_RANGE", "KD_RANGE"]

SCHEMA = "quadcosim.linearization/1"
LOOPS = tuple(INNER_LOOPS)
#: The altitude loop under the adaptive thrust law (not from the paper), in ``inner_loops``.
ADAPTIVE_LOOP = "altitude_adaptive"
#: The preset whose adaptive thrust law is analysed (pd_adaptive has the same).
ADAPTIVE_PRESET = "fuzzy_adaptive"
#: Fuzzy output ranges (Section 3.1 of the paper).
KP_RANGE = (0.8, 1.3)
KD_RANGE = (0.3, 0.8)
#: Extra input delay of the master on top of the ZOH (cosim/master.py: the
#: controllers read the plant outputs of t_k, the plant runs last and steps
#: t_k -> t_k+1 with those commands; nothing more is delayed).
MASTER_EXTRA_DELAY = 0


# --------------------------------------------------------------------------
# Inputs: configuration, controller blocks, operating point
# --------------------------------------------------------------------------

def controller_blocks_for(cfg, preset: str) -> dict:
    """The controller blocks of ``preset`` for configuration ``cfg``, built
    exactly as the co-simulation builds them (``cosim.scenario.controller_blocks``)."""
    from ..scenario import controller_blocks
    return controller_blocks(cfg, preset)


def trajectory_yaw(cfg) -> float:
    tr = cfg["trajectory"]
    return float(tr[tr["kind"]].get("yaw", 0.0))


def operating_point_from_run(path: str | Path, time: float, parameters: dict,
                             data: dict | None = None):
    """State, rotor speeds and references at the row of a recorded run (its
    signals file, Parquet or CSV, written by ``quadcosim run`` or ``compare``)
    nearest to ``time``. Returns ``(OperatingPoint, refs)``. ``data``: the
    file's columns, if already read."""
    from ..results import read_run
    data = read_run(path) if data is None else data
    if "time" not in data:
        raise ValueError(f"{path}: no 'time' column")
    t = data["time"]
    if not len(t):
        raise ValueError(f"{path}: no rows")
    if math.isfinite(time):
        # more than one communication step outside the run: an error, not the nearest end
        h = float(np.max(np.diff(t))) if len(t) > 1 else 0.0
        if time < t[0] - h * (1 + 1e-9) or time > t[-1] + h * (1 + 1e-9):
            from ..checks import ConfigError
            raise ConfigError("--time", time, f"outside the run {Path(path).name}, which covers "
                                              f"t = {t[0]:.6g} .. {t[-1]:.6g} s")
        k = int(np.argmin(np.abs(t - time)))
    elif time > 0:  # inf: the last row
        k = len(t) - 1
    else:
        raise ValueError(f"--time must be finite, got {time!r}")
    missing = [s for s in STATES if s not in data]
    if missing:
        raise ValueError(f"{path}: columns missing: {missing}")
    x = np.array([data[s][k] for s in STATES])
    if all(f"Omega{i}" in data for i in range(1, 5)):
        om = np.array([data[f"Omega{i}"][k] for i in range(1, 5)])
    else:
        raise ValueError(f"{path}: no Omega1..Omega4 columns")
    dU = np.array([data[f"dU{i}"][k] if f"dU{i}" in data else 0.0 for i in range(1, 5)])
    payload = float(data["m_payload"][k]) if "m_payload" in data else 0.0
    actual = [f"Omega{i}_actual" for i in range(1, 5)]  # a run with the plant options
    rotor = np.array([data[a][k] for a in actual]) if all(a in data for a in actual) else None
    pt = OperatingPoint(x=x, omega=om, dU=dU, rotor=rotor,
                        label=f"{Path(path).name} at t = {data['time'][k]:.6g} s"
                              + (f", payload {payload:g} kg" if payload else ""),
                        m_payload=payload)
    refs = hover_references(pt)
    for n in list(refs):
        if n in data:
            refs[n] = float(data[n][k])
    return pt, refs


# --------------------------------------------------------------------------
# Analysis
# --------------------------------------------------------------------------

def loaded_parameters(params: dict, plant: dict, m_payload: float) -> dict:
    """The analytic model's parameters with a payload: m + m_payload, and
    I + payload_I* m_payload about each axis (``payload_I*`` from ``plant``,
    the configuration's ``[plant]``; the FMU's default 0)."""
    p = dict(params)
    p["m"] = params["m"] + m_payload
    for axis in ("x", "y", "z"):
        p[f"I{axis}"] = params[f"I{axis}"] + plant.get(f"payload_I{axis}", 0.0) * m_payload
    return p


def _pairs(poles) -> list[list[float]]:
    return [[float(p.real), float(p.imag)] for p in poles]


def _mat(M) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.atleast_2d(M)]


def _frozen_gains(block, refs: dict, x: dict, axis: str) -> tuple[float, float]:
    """The gain block's (kp, kd) at the operating point (fuzzy gains frozen)."""
    v = "vx" if axis == "x" else "vy"
    y0, _ = block_jacobian(block, {"ref": refs[f"{axis}_ref"], "ref_dot": refs[f"v{axis}_ref"],
                                   "pos": x[axis], "vel": x[v]}, wrt=())
    return float(y0["kp"]), float(y0["kd"])


def _loop_report(loop: LinearLoop, step: float, period: int, extra_delay: int,
                 design: list[float] | None = None) -> dict:
    import control
    poles = loop.poles()
    L = loop.loop_transfer()
    T = step * period
    Ld = loop.discrete_loop_transfer(T, extra_delay)
    zd = np.linalg.eigvals(loop.discrete_matrix(T, extra_delay))
    wn, zeta, _ = control.damp(loop.closed_loop_ss(), doprint=False)
    out = {
        "states": list(loop.states),
        "input": loop.inputs[0],
        "A": _mat(loop.A), "B": _mat(loop.B), "K": _mat(loop.Mx),
        "poles": _pairs(poles),
        "damping": [{"pole": [float(d["pole"].real), float(d["pole"].imag)],
                     "wn_rad_s": float(d["wn"]), "zeta": float(d["zeta"])} for d in damping(poles)],
        "control_damp": {"wn_rad_s": [float(v) for v in wn], "zeta": [float(v) for v in zeta]},
        "margins": margins(L),
        "discrete": {
            "sample_step_s": T,
            "poles_z": _pairs(zd),
            "spectral_radius": float(np.max(np.abs(zd))),
            "margins": {**margins(Ld), "gain_by_scaling": loop.gain_margin_by_scaling(T, extra_delay)},
        },
    }
    out["margins"]["gain_by_scaling"] = loop.gain_margin_by_scaling()
    if design is not None:
        out["design_poles"] = [[float(p), 0.0] for p in design]
    return out


def _design_poles(name: str, blocks: dict) -> list[float] | None:
    """The poles the SMC design places: s = -c and s = -(1 + K) (attitude),
    s = -c_z and s = -(K + eta) (HSMC, z-only loop)."""
    smc, hs = blocks["attitude_smc"], blocks["thrust_hsmc"]
    if name == "roll":
        return [-smc.c_phi, -(1.0 + smc.K_phi)]
    if name == "pitch":
        return [-smc.c_theta, -(1.0 + smc.K_theta)]
    if name == "yaw":
        return [-smc.c_psi, -(1.0 + smc.K_psi)]
    if name == "altitude":
        return [-hs.c_z, -(hs.K + hs.eta)]
    return None  # pragma: no cover - LOOPS holds only these four names


def _sampling(loop: LinearLoop, step: float, period: int, extra_delay: int) -> dict:
    """A loop's ``sampling`` entry: its largest stable step (of the
    communication step and of the controller period), and its spectral
    radius at the configured one."""
    Tmax = loop.max_stable_step(extra_delay)
    return {"max_stable_step_s": Tmax / period, "max_stable_controller_period_s": Tmax,
            "spectral_radius_at_step": loop.spectral_radius(step * period, extra_delay)}


def _adaptive_report(loop, law, step: float, period: int, extra_delay: int) -> dict:
    """The report of the altitude loop under the adaptive thrust law: that of
    an inner loop, with the law's states and its design poles -c_z, -(K +
    eta) (the surface and the reference model) and the roots of s² + 2
    zeta_a omega_a s + omega_a² (sigma and the estimate at hover)."""
    wa, za = law.omega_a, law.zeta_a
    pair = np.roots([1.0, 2.0 * za * wa, wa * wa])
    rep = _loop_report(loop, step, period, extra_delay, None)
    rep["design_poles"] = ([[-law.c_z, 0.0], [-(law.K + law.eta), 0.0]]
                           + [[float(p.real), float(p.imag)] for p in pair])
    rep["law_states"] = ["S3m", "m_hat"]
    rep["law"] = {"preset": ADAPTIVE_PRESET, "omega_a": wa, "zeta_a": za,
                  "k_sigma": law.k_sigma, "gamma": law.gamma, "m_hat": law.params.m,
                  "note": "not from the paper: the HSMC with an online mass estimate "
                          "(controllers/thrust_adaptive.py), linearised through its own step() "
                          "at the model's mass"}
    rep["_L"] = loop.loop_transfer()
    rep["_Ld"] = loop.discrete_loop_transfer(step * period, extra_delay)
    return rep


def outer_grid(plant: PlantLinearization, ctrl: ControllerLinearization, ref_attitude,
               omega_f: float, point: OperatingPoint, kp_values, kd_values,
               step_limits: bool = False, period: int = 1, extra_delay: int = 0) -> dict:
    """Least stable pole and smallest damping of the position loop on a grid
    (rows: kd, columns: kp); with ``step_limits`` also the largest stable
    communication step at each point (relative accuracy 1e-4)."""
    nr, nc = len(kd_values), len(kp_values)
    mrp = np.zeros((nr, nc))
    mdz = np.zeros((nr, nc))
    tmax = np.full((nr, nc), np.nan)
    for i, kd in enumerate(kd_values):
        for j, kp in enumerate(kp_values):
            loop = position_loop(plant, ctrl, ref_attitude, omega_f, kp, kd, point)
            p = loop.poles()
            mrp[i, j] = float(np.max(p.real))
            mdz[i, j] = float(min(-q.real / abs(q) for q in p if abs(q) > 0))
            if step_limits:
                tmax[i, j] = loop.max_stable_step(extra_delay, T_min=1e-4, rel_tol=1e-4,
                                                  n_scan=50) / period
    out = {"kp": [float(v) for v in kp_values], "kd": [float(v) for v in kd_values],
           "max_real_pole": _mat(mrp), "min_damping": _mat(mdz),
           "stable": [[bool(v < 0) for v in row] for row in mrp],
           "all_stable": bool(np.all(mrp < 0)),
           "worst_max_real_pole": float(np.max(mrp)),
           "worst_min_damping": float(np.min(mdz))}
    if step_limits:
        i, j = np.unravel_index(np.nanargmin(tmax), tmax.shape)
        out["max_stable_step_s"] = _mat(tmax)
        out["smallest_max_stable_step"] = {"step_s": float(tmax[i, j]), "kp": float(kp_values[j]),
                                           "kd": float(kd_values[i])}
    return out


def _position_point(name, plant, ctrl, blocks, point, refs, step, period, extra_delay) -> dict:
    x = dict(zip(STATES, map(float, point.x)))
    kx = _frozen_gains(blocks["scheduler_x"], refs, x, "x")
    ky = _frozen_gains(blocks["scheduler_y"], refs, x, "y")
    omega_f = float(blocks["reference_derivatives"].omega_f)
    ra = blocks["reference_attitude"]
    loop = position_loop(plant, ctrl, ra, omega_f, kx[0], kx[1], point, name=name)
    poles = loop.poles()
    T = step * period
    Tmax = loop.max_stable_step(extra_delay)
    return {
        "kp": kx[0], "kd": kx[1], "kp_y": ky[0], "kd_y": ky[1],
        "derivative": getattr(ra, "derivative", None),
        "rotate_by_yaw": getattr(ra, "rotate_by_yaw", None),
        "omega_f": omega_f,
        "poles": _pairs(poles),
        "max_real_pole": float(np.max(poles.real)),
        "min_damping": float(min(-q.real / abs(q) for q in poles if abs(q) > 0)),
        "discrete_spectral_radius": loop.spectral_radius(T, extra_delay),
        "max_stable_step_s": Tmax / period,
        "max_stable_controller_period_s": Tmax,
        "_loop": loop,
    }


def reference_check(plant: PlantLinearization, plant_cfg: dict) -> tuple[np.ndarray, np.ndarray]:
    """The independent A and B the FMU's are checked against: the analytic
    Jacobian of eq. (4), or with the plant options the complex-step Jacobian
    of their independent model; with the point's payload (its inertia per kg
    from the FMU parameters ``plant_cfg``)."""
    point = plant.point
    p = loaded_parameters(plant.parameters, plant_cfg, point.m_payload)
    if not lagged(p) and not p.get("newton_euler", 0.0):
        A, B, _ = analytic_jacobian(p, point.x, point.omega, point.dU)
        return A, B
    return reference_jacobian(p, point.full_state(p), point.omega, point.dU)


def allocation_deviation(plant: PlantLinearization, ctrl: ControllerLinearization) -> float:
    """How far the allocation is from inverting the mixer: max |B_Omega J_alloc
    - B_dU| (the commanded U acts as an added dU), or with a rotor lag
    max |M J_alloc - I|, M = dU/dw over the actual rotor speeds."""
    n = len(STATES)
    if len(plant.states) == n:
        return float(np.max(np.abs(generalized_B(plant, ctrl) - plant.B[:, 4:])))
    M = plant.C[n:n + 4, n:]
    return float(np.max(np.abs(M @ ctrl.J_alloc - np.eye(4))))


@dataclass
class _Setting:
    """What the steps of :func:`analyse` share: the configuration, the fuzzy
    preset's blocks, the plant and controllers linearised at the point; the
    master's sampling follows from the configuration (communication step in
    s, controller period in steps, extra input delay in steps)."""

    cfg: Any
    blocks: dict
    plant: PlantLinearization
    ctrl: ControllerLinearization
    point: OperatingPoint

    @property
    def refs(self) -> dict:
        return self.ctrl.refs

    @property
    def step(self) -> float:
        """The communication step (s)."""
        return float(self.cfg.step)

    @property
    def period(self) -> int:
        """The controller period (communication steps)."""
        return int(self.cfg["simulation"]["controller_period"])

    @property
    def extra_delay(self) -> int:
        """The master's extra input delay (steps, :data:`MASTER_EXTRA_DELAY`)."""
        return MASTER_EXTRA_DELAY

    @property
    def sample_step(self) -> float:
        """The controllers' sample period (s)."""
        return self.step * self.period


def _linearized_plant(cfg, fmu_path, plant_cfg: dict, point: OperatingPoint | None):
    """The FMU's parameters, the operating point (default: hover at the
    trajectory's yaw), the plant linearised there, and whether the FMU
    provides directional derivatives."""
    with ModelExchangePlant(fmu_path, parameters=plant_cfg) as mp:
        params = dict(mp.parameters)
        if point is None:
            point = hover_point(params, psi=trajectory_yaw(cfg))
        plant = mp.linearize(point)
    return params, point, plant, bool(mp.directional_derivatives)


def _operating_point_section(st: _Setting) -> dict:
    return {**st.point.as_dict(), "U_commanded": dict(zip(GENERALIZED, map(float, st.ctrl.U0))),
            "references": {k: float(v) for k, v in st.refs.items()},
            "state_derivative_residual": float(np.max(np.abs(st.plant.x_dot)))}


def _plant_section(st: _Setting, params: dict, plant_cfg: dict, directional: bool) -> dict:
    """The ``plant`` entry: A, B, C, D, B_U and their checks against finite
    differences, the independent model and the allocation."""
    plant, ctrl = st.plant, st.ctrl
    A_an, B_an = reference_check(plant, plant_cfg)
    return {
        "states": list(plant.states), "inputs": list(INPUTS), "outputs": list(OUTPUTS),
        "loop_states": list(generalized_plant(plant, ctrl).states),
        "generalized_inputs": list(GENERALIZED),
        "A": _mat(plant.A), "B": _mat(plant.B), "C": _mat(plant.C), "D": _mat(plant.D),
        "B_U": _mat(generalized_B(plant, ctrl)),
        "parameters": params,
        "checks": {
            "directional_derivatives": directional,
            "max_rel_deviation_finite_differences": plant.max_fd_deviation,
            "max_abs_deviation_analytic_A": float(np.max(np.abs(plant.A - A_an))),
            "max_abs_deviation_analytic_B": float(np.max(np.abs(plant.B - B_an))),
            "max_abs_deviation_B_U_vs_dU": allocation_deviation(plant, ctrl),
        },
        "_ss": plant.ss(), "_ss_U": plant.ss_generalized(ctrl.J_alloc),
    }


def _controller_section(st: _Setting) -> dict:
    blocks, ctrl = st.blocks, st.ctrl
    return {
        "blocks": {n: type(b).__name__ for n, b in blocks.items()},
        "K_U": _mat(ctrl.K_U), "K_ref": _mat(ctrl.K_ref), "J_alloc": _mat(ctrl.J_alloc),
        "U0": [float(v) for v in ctrl.U0],
        "gains": {
            "attitude": {k: float(getattr(blocks["attitude_smc"], k)) for k in
                         ("c_phi", "c_theta", "c_psi", "K_phi", "K_theta", "K_psi")},
            "thrust": {k: float(getattr(blocks["thrust_hsmc"], k)) for k in
                       ("c_x", "c_y", "c_z", "lambda1", "lambda2", "K", "eta", "U1_max")},
            "omega_f": float(blocks["reference_derivatives"].omega_f),
        },
    }


def _sampling_model(st: _Setting) -> dict:
    return {"communication_step_s": st.step, "controller_period_steps": st.period,
            "extra_delay_steps": st.extra_delay,
            "model": "x[k+1] = Ad x[k] + Bd u[k], u[k] = K x[k] (ZOH; the command "
                     "computed from the outputs at t_k is applied over [t_k, t_k+1] "
                     "and first seen at t_k+1)"}


def _saturation_entries(st: _Setting, name: str, loop: LinearLoop) -> dict:
    """The describing-function checks of one inner loop: its sat(s), and for
    the altitude loop the U1 limit too."""
    T, delay = st.sample_step, st.extra_delay
    sl = smc_sat_loop(loop, st.blocks, st.point, st.refs, INNER_LOOPS[name][2])
    out = {name: {"k_sat": float(sl.k[0, 0]),
                  "continuous": describing_function_check(sl),
                  "discrete": describing_function_check(sl, T, delay),
                  "_H": sl.H()}}
    if name == "altitude":
        tl = thrust_limit_loop(loop, st.blocks, st.point, st.refs)
        out["altitude_U1_limit"] = {"continuous": describing_function_check(tl),
                                    "discrete": describing_function_check(tl, T, delay),
                                    "_H": tl.H()}
    return out


def _inner_loops(st: _Setting, report: dict, compute_sampling: bool) -> dict:
    """The four inner loops into ``report``'s ``inner_loops``, ``sampling``
    and ``saturation``; returns the loops by name."""
    loops = {}
    for name in LOOPS:
        loop = inner_loop(name, st.plant, st.ctrl)
        loops[name] = loop
        rep = _loop_report(loop, st.step, st.period, st.extra_delay,
                           _design_poles(name, st.blocks))
        rep["_L"] = loop.loop_transfer()
        rep["_Ld"] = loop.discrete_loop_transfer(st.sample_step, st.extra_delay)
        report["inner_loops"][name] = rep
        if compute_sampling:
            report["sampling"][name] = _sampling(loop, st.step, st.period, st.extra_delay)
        report["saturation"].update(_saturation_entries(st, name, loop))
    return loops


def _python_control_check(saturation: dict) -> None:
    """``control.describing_function_response`` as an independent check of
    each continuous describing-function entry (its intersections)."""
    import control
    for rep in saturation.values():
        H = rep["_H"]
        lim = rep["continuous"]["limit"]
        amps = np.geomspace(lim * 1.0001, lim * 1e3, 60)
        resp = control.describing_function_response(
            H, control.saturation_nonlinearity(lim), amps,
            omega=np.geomspace(1e-3, 1e4, 2000), refine=False)
        rep["continuous"]["python_control_intersections"] = [
            [float(a), float(w)] for a, w in (resp.intersections or [])]


def _adaptive_loop(st: _Setting, report: dict, compute_sampling: bool) -> LinearLoop:
    """The altitude loop under :data:`ADAPTIVE_PRESET`'s thrust law into
    ``report``'s ``inner_loops`` and ``sampling``; returns the loop."""
    law = controller_blocks_for(st.cfg, ADAPTIVE_PRESET)["thrust_hsmc"]
    loop = adaptive_altitude_loop(st.plant, st.ctrl, law, st.point, name=ADAPTIVE_LOOP)
    report["inner_loops"][ADAPTIVE_LOOP] = _adaptive_report(loop, law, st.step, st.period,
                                                            st.extra_delay)
    if compute_sampling:
        report["sampling"][ADAPTIVE_LOOP] = _sampling(loop, st.step, st.period, st.extra_delay)
    return loop


def _outer_loop(st: _Setting, grid_n: int, extended_n: int, compute_sampling: bool) -> dict:
    """The ``outer_loop`` entry: the frozen-gain grids over the fuzzy range
    and the extended range, and the presets' own points (``_loop`` each)."""
    blocks = st.blocks
    ra = blocks["reference_attitude"]
    omega_f = float(blocks["reference_derivatives"].omega_f)
    outer = {"model": ("x-y position loop at the operating point: ReferenceAttitude with frozen "
                       "gains (both axes), ReferenceDerivatives filter (continuous model), "
                       "attitude SMC, plant x-y-roll-pitch sub-block; fuzzy preset's "
                       f"derivative form ({ra.derivative}) and yaw rotation ({ra.rotate_by_yaw})")}
    outer["grid"] = outer_grid(st.plant, st.ctrl, ra, omega_f, st.point,
                               np.linspace(*KP_RANGE, grid_n), np.linspace(*KD_RANGE, grid_n),
                               step_limits=compute_sampling, period=st.period,
                               extra_delay=st.extra_delay)
    outer["extended_grid"] = outer_grid(st.plant, st.ctrl, ra, omega_f, st.point,
                                        np.linspace(0.0, 2.0, extended_n),
                                        np.linspace(0.0, 1.2, extended_n))
    outer["points"] = {
        preset: _position_point(preset, st.plant, st.ctrl,
                                blocks if preset == "fuzzy" else controller_blocks_for(st.cfg, preset),
                                st.point, st.refs, st.step, st.period, st.extra_delay)
        for preset in ("fuzzy", "pd", "fixed_mid")}
    return outer


def _closed_loop(st: _Setting, fuzzy: dict, compute_sampling: bool) -> dict:
    """The ``closed_loop`` entry: all twelve states, every controller, the
    filter, the fuzzy gains frozen at the point (``fuzzy``: its position point)."""
    blocks = st.blocks
    omega_f = float(blocks["reference_derivatives"].omega_f)
    whole = position_loop(st.plant, st.ctrl, blocks["reference_attitude"], omega_f, fuzzy["kp"],
                          fuzzy["kd"], st.point, name="closed_loop", full=True)
    wp = whole.poles()
    out = {
        "preset": "fuzzy", "kp": fuzzy["kp"], "kd": fuzzy["kd"],
        "note": "all 12 states and the 4 filter states under every controller block, fuzzy "
                "gains frozen at the operating point",
        "poles": _pairs(wp), "max_real_pole": float(np.max(wp.real)),
        "min_damping": float(min(-q.real / abs(q) for q in wp if abs(q) > 0)),
    }
    if compute_sampling:
        out["max_stable_step_s"] = whole.max_stable_step(st.extra_delay) / st.period
        out["spectral_radius_at_step"] = whole.spectral_radius(st.sample_step, st.extra_delay)
    return out


def _sampling_summary(sampling: dict, outer: dict) -> None:
    """The position loops' step limits, the limiting loop over every loop,
    and the smallest limit over the fuzzy gain range, into ``sampling``."""
    points = outer["points"]
    for preset in ("fuzzy", "pd"):
        sampling[f"position_{preset}"] = {
            "max_stable_step_s": points[preset]["max_stable_step_s"],
            "max_stable_controller_period_s": points[preset]["max_stable_controller_period_s"],
            "spectral_radius_at_step": points[preset]["discrete_spectral_radius"],
        }
    finite = {k: v["max_stable_step_s"] for k, v in sampling.items()
              if isinstance(v, dict) and "max_stable_step_s" in v}
    limiting = min(finite, key=finite.get)
    sampling["limiting_loop"] = limiting
    sampling["limiting_step_s"] = finite[limiting]
    sm = outer["grid"]["smallest_max_stable_step"]
    sampling["fuzzy_gain_range"] = {
        "max_stable_step_s": sm["step_s"], "at_kp": sm["kp"], "at_kd": sm["kd"],
        "note": "smallest step limit of the position loop over the frozen-gain grid"}


def analyse(cfg=None, *, fmu_path=None, point: OperatingPoint | None = None,
            refs: dict | None = None, grid_n: int = 11, extended_n: int = 31,
            compute_sampling: bool = True, scenario: str = "ideal") -> dict:
    """Run the whole analysis; returns the report (JSON-able except the keys
    starting with ``_``, which hold the python-control objects for plots).
    ``scenario``: whose plant (``[plant]`` and the scenario's own FMU
    parameters, ``cosim.scenario.plant_parameters``)."""
    from ..config import default_config
    from ..estimation.grades import sensor_table
    from ..scenario import plant_parameters
    from ..schema import check_scenario

    cfg = default_config() if cfg is None else cfg
    check_scenario(scenario)
    blocks = controller_blocks_for(cfg, "fuzzy")
    plant_cfg = plant_parameters(cfg, scenario)
    params, point, plant, directional = _linearized_plant(cfg, fmu_path, plant_cfg, point)
    ctrl = linearize_controllers(blocks, point, refs)
    st = _Setting(cfg=cfg, blocks=blocks, plant=plant, ctrl=ctrl, point=point)
    report: dict[str, Any] = {
        "schema": SCHEMA, "config": cfg.source, "scenario": scenario,
        "operating_point": _operating_point_section(st),
        "plant": _plant_section(st, params, plant_cfg, directional),
        "controller": _controller_section(st),
        "inner_loops": {}, "sampling": _sampling_model(st), "saturation": {}, "outer_loop": {},
    }
    loops = _inner_loops(st, report, compute_sampling)
    _python_control_check(report["saturation"])
    loops[ADAPTIVE_LOOP] = _adaptive_loop(st, report, compute_sampling)
    full = full_inner_loop(plant, ctrl)
    report["inner_loops_full"] = {"poles": _pairs(full.poles()),
                                  "note": "all 12 states, attitude references held: x and y "
                                          "(and their rates) are free integrators"}
    outer = report["outer_loop"] = _outer_loop(st, grid_n, extended_n, compute_sampling)
    report["closed_loop"] = _closed_loop(st, outer["points"]["fuzzy"], compute_sampling)
    sn = sensor_table(cfg["sensors"])
    report["estimator_delay"] = estimator_delay_section(
        outer["points"]["fuzzy"]["_loop"], sn["position_latency"], sn["position_rate"])
    for preset, pr in outer["points"].items():
        loops[f"position_{preset}"] = pr["_loop"]
    report["_loops"] = loops
    if compute_sampling:
        _sampling_summary(report["sampling"], outer)
    return report
