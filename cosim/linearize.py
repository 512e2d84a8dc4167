"""``quadcosim linearize``: the classical linear view of the controller.

From the same plant FMU (ModelExchange interface, directional derivatives)
and the same controller block objects the co-simulation runs, at an operating
point (default: hover at the trajectory's yaw, 0.5 rad for the spiral; or any
row of a recorded run):

* the plant's A, B, C, D (checked against central finite differences), as
  python-control systems with rotor-speed and generalized inputs;
* the inner loops (roll, pitch, yaw under the attitude SMC, altitude under
  the HSMC) in their linear region: poles, damping, natural frequency, gain
  and phase margins at the plant input, Bode plots;
* the same loops sampled at the master's communication step (ZOH, the
  command computed at t_k first seen at t_k+1) and the largest stable step;
* a describing-function check of each sat() and of the U1 limit;
* the position loop with frozen PD gains over the fuzzy range (heat map of
  the least stable pole) and at the baseline's gains.

Writes ``linearization.md``, ``linearization.json`` and the figures into
``--out DIR`` (default ``results/linearize-<timestamp>``). Public API:
:func:`analyse` (returns the report as a dict) and :func:`write_report`.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .linear_loops import (INNER_LOOPS, ControllerLinearization, LinearLoop, block_jacobian,
                           damping, describing_function_check, full_inner_loop, generalized_B,
                           hover_references, inner_loop, linearize_controllers, margins,
                           position_loop, smc_sat_loop, thrust_limit_loop)
from .linear_plant import (GENERALIZED, INPUTS, OUTPUTS, STATES, ModelExchangePlant,
                           OperatingPoint, PlantLinearization, analytic_jacobian, hover_point)

__all__ = ["configure", "main", "analyse", "write_report", "linearization_report", "controller_blocks_for",
           "operating_point_from_run", "validate_report", "SCHEMA", "LOOPS", "KP_RANGE", "KD_RANGE"]

SCHEMA = "quadcosim.linearization/1"
LOOPS = tuple(INNER_LOOPS)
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
    exactly as the co-simulation builds them (``cosim.diagram.controller_blocks``)."""
    from .diagram import controller_blocks
    return controller_blocks(cfg, preset)


def trajectory_yaw(cfg) -> float:
    tr = cfg["trajectory"]
    return float(tr[tr["kind"]].get("yaw", 0.0))


def operating_point_from_run(path: str | Path, time: float, parameters: dict):
    """State, rotor speeds and references at the row of a recorded run (CSV
    written by ``quadcosim run``) nearest to ``time``. Returns
    ``(OperatingPoint, refs)``."""
    from .results import read_csv
    data = read_csv(path)
    if "time" not in data:
        raise ValueError(f"{path}: no 'time' column")
    t = data["time"]
    if not len(t):
        raise ValueError(f"{path}: no rows")
    if math.isfinite(time):
        # more than one communication step outside the run: an error, not the nearest end
        h = float(np.max(np.diff(t))) if len(t) > 1 else 0.0
        if time < t[0] - h * (1 + 1e-9) or time > t[-1] + h * (1 + 1e-9):
            from .config import ConfigError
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
    pt = OperatingPoint(x=x, omega=om, dU=dU,
                        label=f"{Path(path).name} at t = {data['time'][k]:.6g} s")
    refs = hover_references(pt)
    for n in list(refs):
        if n in data:
            refs[n] = float(data[n][k])
    return pt, refs


# --------------------------------------------------------------------------
# Analysis
# --------------------------------------------------------------------------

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
    return None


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


def analyse(cfg=None, *, fmu_path=None, point: OperatingPoint | None = None,
            refs: dict | None = None, grid_n: int = 11, extended_n: int = 31,
            compute_sampling: bool = True) -> dict:
    """Run the whole analysis; returns the report (JSON-able except the keys
    starting with ``_``, which hold the python-control objects for plots)."""
    import control
    from .config import default_config

    cfg = default_config() if cfg is None else cfg
    step = float(cfg.step)
    period = int(cfg["simulation"]["controller_period"])
    extra_delay = MASTER_EXTRA_DELAY
    blocks = controller_blocks_for(cfg, "fuzzy")
    with ModelExchangePlant(fmu_path, parameters=cfg["plant"]) as mp:
        params = dict(mp.parameters)
        if point is None:
            point = hover_point(params, psi=trajectory_yaw(cfg))
        plant = mp.linearize(point)
    A_an, B_an, _ = analytic_jacobian(params, point.x, point.omega, point.dU)
    ctrl = linearize_controllers(blocks, point, refs)
    refs = ctrl.refs
    B_U = generalized_B(plant, ctrl)
    report: dict[str, Any] = {
        "schema": SCHEMA,
        "config": cfg.source,
        "operating_point": {**point.as_dict(), "U_commanded": dict(zip(GENERALIZED, map(float, ctrl.U0))),
                            "references": {k: float(v) for k, v in refs.items()},
                            "state_derivative_residual": float(np.max(np.abs(plant.x_dot)))},
        "plant": {
            "states": list(STATES), "inputs": list(INPUTS), "outputs": list(OUTPUTS),
            "generalized_inputs": list(GENERALIZED),
            "A": _mat(plant.A), "B": _mat(plant.B), "C": _mat(plant.C), "D": _mat(plant.D),
            "B_U": _mat(B_U),
            "parameters": params,
            "checks": {
                "directional_derivatives": bool(mp.directional_derivatives),
                "max_rel_deviation_finite_differences": plant.max_fd_deviation,
                "max_abs_deviation_analytic_A": float(np.max(np.abs(plant.A - A_an))),
                "max_abs_deviation_analytic_B": float(np.max(np.abs(plant.B - B_an))),
                "max_abs_deviation_B_U_vs_dU": float(np.max(np.abs(B_U - plant.B[:, 4:]))),
            },
            "_ss": plant.ss(), "_ss_U": plant.ss_generalized(ctrl.J_alloc),
        },
        "controller": {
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
        },
        "inner_loops": {},
        "sampling": {"communication_step_s": step, "controller_period_steps": period,
                     "extra_delay_steps": extra_delay,
                     "model": "x[k+1] = Ad x[k] + Bd u[k], u[k] = K x[k] (ZOH; the command "
                              "computed from the outputs at t_k is applied over [t_k, t_k+1] "
                              "and first seen at t_k+1)"},
        "saturation": {},
        "outer_loop": {},
    }
    loops = {}
    for name in LOOPS:
        loop = inner_loop(name, plant, ctrl)
        loops[name] = loop
        rep = _loop_report(loop, step, period, extra_delay, _design_poles(name, blocks))
        rep["_L"] = loop.loop_transfer()
        rep["_Ld"] = loop.discrete_loop_transfer(step * period, extra_delay)
        report["inner_loops"][name] = rep
        if compute_sampling:
            Tmax = loop.max_stable_step(extra_delay)
            report["sampling"][name] = {
                "max_stable_step_s": Tmax / period,
                "max_stable_controller_period_s": Tmax,
                "spectral_radius_at_step": loop.spectral_radius(step * period, extra_delay),
            }
        # describing functions
        s_name = INNER_LOOPS[name][2]
        sl = smc_sat_loop(loop, blocks, point, refs, s_name)
        report["saturation"][name] = {
            "k_sat": float(sl.k[0, 0]),
            "continuous": describing_function_check(sl),
            "discrete": describing_function_check(sl, step * period, extra_delay),
            "_H": sl.H(),
        }
        if name == "altitude":
            tl = thrust_limit_loop(loop, blocks, point, refs)
            report["saturation"]["altitude_U1_limit"] = {
                "continuous": describing_function_check(tl),
                "discrete": describing_function_check(tl, step * period, extra_delay),
                "_H": tl.H(),
            }
    # control.describing_function_response as an independent check (continuous)
    for name, rep in report["saturation"].items():
        H = rep["_H"]
        lim = rep["continuous"]["limit"]
        amps = np.geomspace(lim * 1.0001, lim * 1e3, 60)
        resp = control.describing_function_response(
            H, control.saturation_nonlinearity(lim), amps,
            omega=np.geomspace(1e-3, 1e4, 2000), refine=False)
        rep["continuous"]["python_control_intersections"] = [
            [float(a), float(w)] for a, w in (resp.intersections or [])]
    full = full_inner_loop(plant, ctrl)
    report["inner_loops_full"] = {"poles": _pairs(full.poles()),
                                  "note": "all 12 states, attitude references held: x and y "
                                          "(and their rates) are free integrators"}
    # Outer loop
    omega_f = float(blocks["reference_derivatives"].omega_f)
    kp_grid = np.linspace(*KP_RANGE, grid_n)
    kd_grid = np.linspace(*KD_RANGE, grid_n)
    outer = report["outer_loop"]
    outer["model"] = ("x-y position loop at the operating point: ReferenceAttitude with frozen "
                      "gains (both axes), ReferenceDerivatives filter (continuous model), "
                      "attitude SMC, plant x-y-roll-pitch sub-block; fuzzy preset's "
                      f"derivative form ({blocks['reference_attitude'].derivative}) and yaw "
                      f"rotation ({blocks['reference_attitude'].rotate_by_yaw})")
    outer["grid"] = outer_grid(plant, ctrl, blocks["reference_attitude"], omega_f, point,
                               kp_grid, kd_grid, step_limits=compute_sampling, period=period,
                               extra_delay=extra_delay)
    outer["extended_grid"] = outer_grid(plant, ctrl, blocks["reference_attitude"], omega_f,
                                        point, np.linspace(0.0, 2.0, extended_n),
                                        np.linspace(0.0, 1.2, extended_n))
    points = {}
    for preset in ("fuzzy", "pd", "fixed_mid"):
        b = blocks if preset == "fuzzy" else controller_blocks_for(cfg, preset)
        pr = _position_point(preset, plant, ctrl, b, point, refs, step, period, extra_delay)
        points[preset] = pr
    outer["points"] = points
    # The whole closed loop: all twelve states, every controller, the filter.
    fz = points["fuzzy"]
    whole = position_loop(plant, ctrl, blocks["reference_attitude"], omega_f, fz["kp"], fz["kd"],
                          point, name="closed_loop", full=True)
    wp = whole.poles()
    report["closed_loop"] = {
        "preset": "fuzzy", "kp": fz["kp"], "kd": fz["kd"],
        "note": "all 12 states and the 4 filter states under every controller block, fuzzy "
                "gains frozen at the operating point",
        "poles": _pairs(wp), "max_real_pole": float(np.max(wp.real)),
        "min_damping": float(min(-q.real / abs(q) for q in wp if abs(q) > 0)),
    }
    if compute_sampling:
        Tw = whole.max_stable_step(extra_delay)
        report["closed_loop"]["max_stable_step_s"] = Tw / period
        report["closed_loop"]["spectral_radius_at_step"] = whole.spectral_radius(step * period,
                                                                                 extra_delay)
    for preset, pr in points.items():
        loops[f"position_{preset}"] = pr["_loop"]
    report["_loops"] = loops
    if compute_sampling:
        for preset in ("fuzzy", "pd"):
            report["sampling"][f"position_{preset}"] = {
                "max_stable_step_s": points[preset]["max_stable_step_s"],
                "max_stable_controller_period_s": points[preset]["max_stable_controller_period_s"],
                "spectral_radius_at_step": points[preset]["discrete_spectral_radius"],
            }
        finite = {k: v["max_stable_step_s"] for k, v in report["sampling"].items()
                  if isinstance(v, dict) and "max_stable_step_s" in v}
        limiting = min(finite, key=finite.get)
        report["sampling"]["limiting_loop"] = limiting
        report["sampling"]["limiting_step_s"] = finite[limiting]
        sm = outer["grid"]["smallest_max_stable_step"]
        report["sampling"]["fuzzy_gain_range"] = {
            "max_stable_step_s": sm["step_s"], "at_kp": sm["kp"], "at_kd": sm["kd"],
            "note": "smallest step limit of the position loop over the frozen-gain grid"}
    return report


# --------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------

def _public(obj):
    if isinstance(obj, dict):
        return {k: _public(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, list):
        return [_public(v) for v in obj]
    return obj


def _fmt(v, digits=4) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        if math.isinf(v):
            return "∞"
        if math.isnan(v):
            return "n/a"
        return f"{v:.{digits}g}"
    return str(v)


def _pole_str(pair) -> str:
    re, im = pair
    if abs(im) < 1e-12:
        return f"{re:.6g}"
    return f"{re:.6g} {'+' if im > 0 else '-'} {abs(im):.6g}j"


def make_figures(report: dict, out: Path) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import control
    import matplotlib.pyplot as plt

    names = []
    # 1. inner-loop pole map
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, rep in report["inner_loops"].items():
        p = np.array(rep["poles"])
        ax.plot(p[:, 0], p[:, 1], "x", ms=9, mew=2, label=name)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("Re (1/s)")
    ax.set_ylabel("Im (rad/s)")
    ax.set_title("Inner-loop closed-loop poles (continuous, linear region)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "inner_poles.png", dpi=120)
    plt.close(fig)
    names.append("inner_poles.png")
    # 2. Bode plots of the loop transfer functions
    for name, rep in report["inner_loops"].items():
        fig = plt.figure(figsize=(7, 5))
        T = rep["discrete"]["sample_step_s"]
        w = np.geomspace(1e-2, min(1e3, 0.99 * math.pi / T), 500)
        control.bode_plot([rep["_L"], rep["_Ld"]], w, label=["continuous", f"sampled, T = {T:g} s"],
                          display_margins=False, title=f"{name}: loop broken at {rep['input']}")
        fig = plt.gcf()
        fig.savefig(out / f"bode_{name}.png", dpi=110)
        plt.close("all")
        names.append(f"bode_{name}.png")
    # 3. spectral radius vs step
    sampling = report["sampling"]
    fig, ax = plt.subplots(figsize=(7, 4))
    Ts = np.geomspace(1e-4, 3.0, 160)
    for name in list(report["inner_loops"]) + ["position_fuzzy", "position_pd"]:
        if name not in sampling:
            continue
        loop = report["_loops"][name]
        rho = [loop.spectral_radius(T, report["sampling"]["extra_delay_steps"]) for T in Ts]
        line, = ax.semilogx(Ts, rho, label=f"{name} (limit {_fmt(sampling[name]['max_stable_controller_period_s'])} s)")
        lim = sampling[name]["max_stable_controller_period_s"]
        if lim and math.isfinite(lim):
            ax.axvline(lim, color=line.get_color(), ls=":", lw=1)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.axvline(sampling["communication_step_s"] * sampling["controller_period_steps"],
               color="grey", ls="--", lw=1, label="configured step")
    ax.set_ylim(0, 2)
    ax.set_xlabel("controller sample period T (s)")
    ax.set_ylabel("spectral radius of the sampled loop")
    ax.set_title("Sampling: ZOH loops, stable below 1")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "sampling.png", dpi=120)
    plt.close(fig)
    names.append("sampling.png")
    # 4. describing functions: Nyquist of H vs the -1/N locus
    sats = report["saturation"]
    fig, axes = plt.subplots(1, len(sats), figsize=(3.2 * len(sats), 3.4))
    for ax, (name, rep) in zip(np.atleast_1d(axes), sats.items()):
        from .linear_loops import frequency_response
        H = rep["_H"]
        w = np.geomspace(1e-3, 1e4, 3000)
        Hw = frequency_response(H, 1j * w)
        ax.plot(Hw.real, Hw.imag, label="H(jω)")
        ax.plot(Hw.real, -Hw.imag, color="C0", ls=":", lw=0.8)
        re_lo = max(float(np.min(Hw.real)), -5.0)
        xl = min(-1.5, re_lo * 1.1)
        ax.plot([xl, -1.0], [0, 0], color="C3", lw=3, label="−1/N(a)")
        ax.set_xlim(xl, max(0.5, float(np.max(Hw.real)) * 1.1))
        ylim = min(max(float(np.max(np.abs(Hw.imag))), 0.5), 5.0) * 1.1
        ax.set_ylim(-ylim, ylim)
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        verdict = "limit cycle" if rep["continuous"]["limit_cycle_predicted"] else "no limit cycle"
        ax.set_title(f"{name}: {verdict}", fontsize=9)
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.suptitle("Describing-function check (continuous)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "describing_functions.png", dpi=110)
    plt.close(fig)
    names.append("describing_functions.png")
    # 5. heat maps
    outer = report["outer_loop"]
    for key, fname, title in (("grid", "outer_heatmap.png", "fuzzy gain range"),
                              ("extended_grid", "outer_heatmap_extended.png", "extended range")):
        g = outer[key]
        kp, kd = np.array(g["kp"]), np.array(g["kd"])
        M = np.array(g["max_real_pole"])
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        if M.max() < 0 and key == "grid":
            im = ax.pcolormesh(kp, kd, M, shading="nearest", cmap="viridis")
        else:
            vmax = max(abs(M.min()), abs(M.max()), 1e-3)
            im = ax.pcolormesh(kp, kd, M, shading="nearest", cmap="RdYlGn_r",
                               vmin=-vmax, vmax=vmax)
        fig.colorbar(im, ax=ax, label="max Re(pole) (1/s)")
        if M.min() < 0 < M.max():
            cs = ax.contour(kp, kd, M, levels=[0.0], colors="k", linewidths=2)
            ax.clabel(cs, fmt="stable boundary", fontsize=7)
        if key == "extended_grid":
            from matplotlib.patches import Rectangle
            ax.add_patch(Rectangle((KP_RANGE[0], KD_RANGE[0]), KP_RANGE[1] - KP_RANGE[0],
                                   KD_RANGE[1] - KD_RANGE[0], fill=False, ec="b", lw=1.5,
                                   label="fuzzy range"))
        elif len(kp) <= 11 and len(kd) <= 11:
            for i, kdv in enumerate(kd):
                for j, kpv in enumerate(kp):
                    ax.text(kpv, kdv, f"{M[i, j]:.2f}", ha="center", va="center", fontsize=5,
                            color="w")
        outside = []
        for pname, mk in (("fuzzy", "o"), ("fixed_mid", "s"), ("pd", "^")):
            pt = outer["points"][pname]
            inside = (kp[0] - 1e-9 <= pt["kp"] <= kp[-1] + 1e-9
                      and kd[0] - 1e-9 <= pt["kd"] <= kd[-1] + 1e-9)
            form = "" if (pt["derivative"], pt["rotate_by_yaw"]) == (
                outer["points"]["fuzzy"]["derivative"], outer["points"]["fuzzy"]["rotate_by_yaw"]) \
                else f", own loop: {pt['derivative']}, yaw rotation {pt['rotate_by_yaw']}"
            if inside:
                ax.plot(pt["kp"], pt["kd"], mk, color="k", mfc="w", ms=8,
                        label=f"{pname} (max Re {pt['max_real_pole']:.3g}{form})")
            else:
                outside.append(f"{pname} ({pt['kp']:.3g}, {pt['kd']:.3g}): max Re "
                               f"{pt['max_real_pole']:.3g}")
        if outside:
            ax.text(0.01, 0.01, "outside the map: " + "; ".join(outside), transform=ax.transAxes,
                    fontsize=6, va="bottom", bbox={"fc": "w", "alpha": 0.8})
        ax.set_xlabel("Kp")
        ax.set_ylabel("Kd")
        state = "all stable" if g["all_stable"] else "stable where max Re < 0"
        ax.set_title(f"Position loop, frozen gains, {title}: {state}", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
        fig.tight_layout()
        fig.savefig(out / fname, dpi=120)
        plt.close(fig)
        names.append(fname)
    g = outer["grid"]
    if "max_stable_step_s" in g:
        kp, kd = np.array(g["kp"]), np.array(g["kd"])
        M = np.array(g["max_stable_step_s"], float)
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        im = ax.pcolormesh(kp, kd, M, shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=ax, label="max stable communication step (s)")
        sm = g["smallest_max_stable_step"]
        ax.plot(sm["kp"], sm["kd"], "x", color="r", ms=10, mew=2,
                label=f"smallest: {sm['step_s']:.4g} s")
        ax.set_xlabel("Kp")
        ax.set_ylabel("Kd")
        ax.set_title("Position loop: sampling limit over the fuzzy gain range", fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / "outer_step_limit.png", dpi=120)
        plt.close(fig)
        names.append("outer_step_limit.png")
    return names


def render_markdown(report: dict, figures: list[str]) -> str:
    op = report["operating_point"]
    pl = report["plant"]
    lines = ["# Linearisation report", ""]
    lines += [f"Configuration: `{report['config'] or 'defaults'}`. Operating point: "
              f"**{op['label']}**; rotor speeds "
              + ", ".join(f"{v:.6g}" for k, v in op["inputs"].items() if k.startswith("Omega"))
              + " rad/s; commanded U = "
              + ", ".join(f"{k} = {v:.6g}" for k, v in op["U_commanded"].items())
              + f"; max |x'| at the point = {op['state_derivative_residual']:.3g}.", ""]
    ck = pl["checks"]
    lines += ["## Plant (from the FMU)", "",
              "A and B from `fmi2GetDirectionalDerivative` through fmpy's ModelExchange "
              "interface; checked against central finite differences and the analytic "
              "Jacobian of eq. (4).", "",
              "| check | value |", "|---|---|",
              f"| directional derivatives provided | {ck['directional_derivatives']} |",
              f"| max relative deviation, finite differences | {ck['max_rel_deviation_finite_differences']:.3g} |",
              f"| max deviation from analytic A | {ck['max_abs_deviation_analytic_A']:.3g} |",
              f"| max deviation from analytic B | {ck['max_abs_deviation_analytic_B']:.3g} |",
              f"| max deviation B_Omega·J_alloc vs B_dU | {ck['max_abs_deviation_B_U_vs_dU']:.3g} |",
              ""]
    nz = [(STATES[i], pl["states"][j] if j < 12 else "", v) for i, row in enumerate(pl["A"])
          for j, v in enumerate(row) if abs(v) > 0]
    lines += ["Non-zero entries of A (d row / d column):", "",
              "| row | column | value |", "|---|---|---|"]
    lines += [f"| {r}' | {c} | {v:.6g} |" for r, c, v in nz]
    lines += ["", "Non-zero entries of B_U (generalized inputs through the allocation):", "",
              "| row | input | value |", "|---|---|---|"]
    lines += [f"| {STATES[i]}' | {GENERALIZED[j]} | {v:.6g} |" for i, row in enumerate(pl["B_U"])
              for j, v in enumerate(row) if abs(v) > 1e-12]
    lines += ["", "## Inner loops (continuous, linear region |s| < 1)", "",
              "| loop | poles | design poles | ωn (rad/s) | ζ | gain margin | phase margin (deg) | crossover (rad/s) |",
              "|---|---|---|---|---|---|---|---|"]
    for name, rep in report["inner_loops"].items():
        m = rep["margins"]
        lines.append(
            f"| {name} | {', '.join(_pole_str(p) for p in rep['poles'])} | "
            f"{', '.join(_pole_str(p) for p in rep.get('design_poles', []))} | "
            f"{', '.join(_fmt(d['wn_rad_s']) for d in rep['damping'])} | "
            f"{', '.join(_fmt(d['zeta']) for d in rep['damping'])} | {_fmt(m['gain'])} | "
            f"{_fmt(m['phase_deg'])} | {_fmt(m['gain_crossover_rad_s'])} |")
    lines += ["", "Gain margin ∞: the loop's phase never reaches −180° (a PD-like "
              "state feedback around a double integrator).", ""]
    s = report["sampling"]
    T = s["communication_step_s"] * s["controller_period_steps"]
    lines += ["## Sampling", "",
              f"Model: {s['model']}. Communication step {s['communication_step_s']:g} s, "
              f"controllers every {s['controller_period_steps']} step(s).", "",
              "| loop | max stable communication step (s) | spectral radius at the configured step | "
              "discrete gain margin (loop-gain scaling) | discrete phase margin (deg) |", "|---|---|---|---|---|"]
    for name, v in s.items():
        if not isinstance(v, dict):
            continue
        dm = report["inner_loops"].get(name, {}).get("discrete", {}).get("margins", {})
        gs = dm.get("gain_by_scaling", {}).get("upper")
        lines.append(f"| {name} | {_fmt(v['max_stable_step_s'], 6)} | {_fmt(v.get('spectral_radius_at_step'), 8)} | "
                     f"{_fmt(gs)} | {_fmt(dm.get('phase_deg'))} |")
    if "limiting_loop" in s:
        ok = all(v.get("spectral_radius_at_step", 0.0) < 1.0 for v in s.values() if isinstance(v, dict))
        lines += ["", f"At the operating point the limiting loop is **{s['limiting_loop']}**: above a "
                      f"communication step of **{s['limiting_step_s']:.6g} s** it is unstable. At the "
                      f"configured step T = {T:g} s every loop is "
                      f"{'stable' if ok else '**not** stable'}."]
    cl = report.get("closed_loop")
    if cl and "max_stable_step_s" in cl:
        lines += ["", f"The whole closed loop (all {len(cl['poles'])} states, every block, fuzzy gains "
                      f"frozen) has its least stable pole at {cl['max_real_pole']:.4g} 1/s and loses "
                      f"stability above a step of {cl['max_stable_step_s']:.6g} s."]
    if "fuzzy_gain_range" in s:
        fr = s["fuzzy_gain_range"]
        lines += ["", f"Over the fuzzy gain range (frozen gains, grid below) the position loop needs a "
                      f"step below **{fr['max_stable_step_s']:.4g} s** (smallest at Kp = {fr['at_kp']:.3g}, "
                      f"Kd = {fr['at_kd']:.3g})."]
    lines += ["", "## Saturation (describing functions)", "",
              "| nonlinearity | loop | limit | continuous: limit cycle? | sampled: limit cycle? | min distance of H to the −1/N locus |",
              "|---|---|---|---|---|---|"]
    for name, rep in report["saturation"].items():
        c, d = rep["continuous"], rep["discrete"]
        lines.append(f"| {c['nonlinearity']} | {name} | {_fmt(c['limit'])} | "
                     f"{'yes' if c['limit_cycle_predicted'] else 'no'} | "
                     f"{'yes' if d['limit_cycle_predicted'] else 'no'} | {_fmt(c['min_distance_to_locus'])} |")
    o = report["outer_loop"]
    g = o["grid"]
    lines += ["", "## Outer loop across the fuzzy gain range", "", o["model"] + ".", "",
              f"Grid {len(g['kp'])}×{len(g['kd'])} over Kp ∈ [{g['kp'][0]:g}, {g['kp'][-1]:g}], "
              f"Kd ∈ [{g['kd'][0]:g}, {g['kd'][-1]:g}]: "
              f"{'**stable everywhere**' if g['all_stable'] else '**not stable everywhere**'}; "
              f"least stable pole {g['worst_max_real_pole']:.4g} 1/s, smallest damping "
              f"{g['worst_min_damping']:.4g}.", "",
              "Max real pole (1/s), rows Kd, columns Kp:", "",
              "| Kd \\ Kp | " + " | ".join(f"{v:.3g}" for v in g["kp"]) + " |",
              "|---|" + "---|" * len(g["kp"])]
    for kd, row in zip(g["kd"], g["max_real_pole"]):
        lines.append(f"| {kd:.3g} | " + " | ".join(f"{v:.3f}" for v in row) + " |")
    lines += ["", "| point | kp | kd | derivative | yaw rotation | max Re (1/s) | min ζ | max stable step (s) |",
              "|---|---|---|---|---|---|---|---|"]
    for name, p in o["points"].items():
        lines.append(f"| {name} | {p['kp']:.4g} | {p['kd']:.4g} | {p['derivative']} | "
                     f"{p['rotate_by_yaw']} | {p['max_real_pole']:.4g} | {p['min_damping']:.4g} | "
                     f"{_fmt(p['max_stable_step_s'], 6)} |")
    lines += ["", "## Figures", ""]
    for f in figures:
        lines += [f"![{f}]({f})", ""]
    return "\n".join(lines) + "\n"


def write_report(report: dict, out: Path) -> list[str]:
    """Write figures, linearization.json and linearization.md into ``out``."""
    from .results import write_json
    figures = make_figures(report, out)
    public = _public(report)
    public["figures"] = figures
    write_json(out / "linearization.json", public)
    text = render_markdown(report, figures)
    tmp = out / "linearization.md.tmp"
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(out / "linearization.md")
    return figures


def linearization_report(cfg=None, out_dir: str | Path = "linearization", *, force: bool = False,
                         fmu_path=None, grid_n: int = 11) -> Path:
    """Analyse and write the report into ``out_dir`` (written under a
    temporary name, renamed when complete; an existing non-empty folder is
    refused unless ``force``). Returns the path of ``linearization.md``: the
    hook for ``quadcosim compare`` to link to."""
    from .results import OutputDir
    report = analyse(cfg, fmu_path=fmu_path, grid_n=grid_n)
    out = OutputDir(out_dir, force=force)
    with out:
        write_report(report, out.tmp)
        out.commit()
    return Path(out_dir) / "linearization.md"


# --------------------------------------------------------------------------
# The documented structure of linearization.json (docs/linearization.md)
# --------------------------------------------------------------------------

def _is_num(v, allow_none: bool = False) -> bool:
    if v is None:
        return allow_none
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_matrix(v, rows: int | None = None, cols: int | None = None) -> bool:
    if not isinstance(v, list) or (rows is not None and len(v) != rows):
        return False
    for r in v:
        if not isinstance(r, list) or (cols is not None and len(r) != cols):
            return False
        if not all(_is_num(x, allow_none=True) for x in r):
            return False
    return True


def validate_report(data: dict) -> list[str]:
    """Problems of a ``linearization.json`` document against its documented
    structure (empty list: valid). Infinite values are stored as ``null``."""
    errs: list[str] = []

    def need(cond: bool, what: str) -> None:
        if not cond:
            errs.append(what)

    need(isinstance(data, dict), "document is an object")
    if errs:
        return errs
    need(data.get("schema") == SCHEMA, f"schema == {SCHEMA!r}")
    pl = data.get("plant", {})
    need(isinstance(pl.get("states"), list) and all(isinstance(s, str) for s in pl.get("states", [None]))
         and len(pl.get("states", [])) == 12, "plant.states: 12 names")
    need(isinstance(pl.get("inputs"), list) and all(isinstance(s, str) for s in pl.get("inputs", [None])),
         "plant.inputs: names")
    n, m = len(pl.get("states", [])), len(pl.get("inputs", []))
    need(_is_matrix(pl.get("A"), n, n), "plant.A: n x n list of rows")
    need(_is_matrix(pl.get("B"), n, m), "plant.B: n x m list of rows")
    need(_is_matrix(pl.get("B_U"), n, 4), "plant.B_U: n x 4 list of rows")
    il = data.get("inner_loops", {})
    sm = data.get("sampling", {})
    for loop in LOOPS:
        lp = il.get(loop)
        need(isinstance(lp, dict), f"inner_loops.{loop}")
        if not isinstance(lp, dict):
            continue
        poles = lp.get("poles")
        need(isinstance(poles, list) and len(poles) > 0 and all(
            isinstance(p, list) and len(p) == 2 and all(_is_num(x) for x in p) for p in poles),
            f"inner_loops.{loop}.poles: [re, im] pairs")
        mg = lp.get("margins", {})
        need(isinstance(mg, dict) and _is_num(mg.get("gain"), allow_none=True) and "gain" in mg,
             f"inner_loops.{loop}.margins.gain: number or null (infinite)")
        need(_is_num(mg.get("phase_deg"), allow_none=True) and "phase_deg" in mg,
             f"inner_loops.{loop}.margins.phase_deg: number or null")
        s = sm.get(loop, {})
        need(isinstance(s, dict) and "max_stable_step_s" in s
             and _is_num(s.get("max_stable_step_s"), allow_none=True),
             f"sampling.{loop}.max_stable_step_s: number or null (no limit found)")
    g = data.get("outer_loop", {}).get("grid", {})
    kp, kd = g.get("kp"), g.get("kd")
    need(isinstance(kp, list) and all(_is_num(v) for v in kp) and len(kp) >= 2, "outer_loop.grid.kp")
    need(isinstance(kd, list) and all(_is_num(v) for v in kd) and len(kd) >= 2, "outer_loop.grid.kd")
    if isinstance(kp, list) and isinstance(kd, list):
        need(_is_matrix(g.get("max_real_pole"), len(kd), len(kp)),
             "outer_loop.grid.max_real_pole: len(kd) rows x len(kp) columns")
    return errs


# --------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------

def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE", help="TOML configuration (default: built-in)")
    parser.add_argument("--out", metavar="DIR", help="output folder (default results/linearize-<timestamp>)")
    parser.add_argument("--force", action="store_true", help="replace an existing output folder")
    parser.add_argument("--run", metavar="CSV", help="linearise at a row of a recorded run instead of hover")
    parser.add_argument("--time", type=float, default=None, metavar="T",
                        help="time of the row of --run (s; default: the last row)")
    parser.add_argument("--grid", type=int, default=11, metavar="N",
                        help="grid points per axis of the gain map (>= 2, default 11)")


def main(args: argparse.Namespace) -> int:
    from fmu import BuildError

    from .config import ConfigError, load_config
    from .results import OutputDir, OutputError, default_out
    try:
        cfg = load_config(args.config, "--config")
        if args.grid < 2:
            raise ConfigError("--grid", args.grid, "must be >= 2")
    except ConfigError as exc:
        print(f"quadcosim linearize: {exc}", file=sys.stderr)
        return 2
    out_path = Path(args.out) if args.out else default_out("linearize")
    try:
        out = OutputDir(out_path, force=args.force)
    except OutputError as exc:
        print(f"quadcosim linearize: {exc}", file=sys.stderr)
        return 2
    point = refs = None
    try:
        if args.run:
            from .diagram import controller_parameters
            params = dataclasses.asdict(controller_parameters(cfg))
            t = args.time if args.time is not None else math.inf
            point, refs = operating_point_from_run(args.run, t, params)
        report = analyse(cfg, point=point, refs=refs, grid_n=args.grid)
    except BuildError as exc:
        print(f"quadcosim linearize: error: cannot build the FMU: {' '.join(str(exc).split())}",
              file=sys.stderr)
        return 1
    except (ConfigError, ValueError, OSError) as exc:
        print(f"quadcosim linearize: {exc}", file=sys.stderr)
        return 2
    with out:
        figures = write_report(report, out.tmp)
        out.commit()
    s = report["sampling"]
    print(f"linearization report: {out_path / 'linearization.md'}")
    for name, rep in report["inner_loops"].items():
        print(f"  {name:9s} poles {', '.join(_pole_str(p) for p in rep['poles']):28s} "
              f"PM {rep['margins']['phase_deg']:6.2f} deg  "
              f"max step {s[name]['max_stable_step_s']:.6g} s")
    for name in ("position_fuzzy", "position_pd"):
        print(f"  {name:15s} max step {s[name]['max_stable_step_s']:.6g} s")
    g = report["outer_loop"]["grid"]
    print(f"  gain map: {'all stable' if g['all_stable'] else 'NOT all stable'}, "
          f"worst max Re {g['worst_max_real_pole']:.4g} 1/s; limiting loop "
          f"{s.get('limiting_loop')} at {s.get('limiting_step_s', float('nan')):.6g} s")
    del figures
    return 0
