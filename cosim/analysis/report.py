"""The linearisation report as files: figures, ``linearization.md``,
``linearization.json``, and the check of that JSON against its documented
structure (docs/linearization.md).

:func:`linearization_report` analyses and writes in one call (the hook of
``quadcosim compare``); :func:`write_report` writes a report that
:func:`cosim.analysis.linearize.analyse` returned.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..results import save_figure
from ..signals import STATES
from .describing_functions import frequency_response
from .linear_plant import GENERALIZED
from .linearize import ADAPTIVE_LOOP, KD_RANGE, KP_RANGE, LOOPS, SCHEMA, analyse

__all__ = ["write_report", "linearization_report", "validate_report", "make_figures", "pole_str",
           "render_markdown"]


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


def pole_str(pair) -> str:
    re, im = pair
    if abs(im) < 1e-12:
        return f"{re:.6g}"
    return f"{re:.6g} {'+' if im > 0 else '-'} {abs(im):.6g}j"


def make_figures(report: dict, out: Path) -> list[str]:
    """Write the report's figures into ``out``; returns their file names."""
    import matplotlib
    matplotlib.use("Agg")

    names = [_inner_poles_figure(report, out)]
    names += _bode_figures(report, out)
    names.append(_sampling_figure(report, out))
    names.append(_describing_functions_figure(report, out))
    outer = report["outer_loop"]
    for key, fname, title in (("grid", "outer_heatmap.png", "fuzzy gain range"),
                              ("extended_grid", "outer_heatmap_extended.png", "extended range")):
        names.append(_heatmap_figure(outer, key, out / fname, title))
    if "max_stable_step_s" in outer["grid"]:
        names.append(_step_limit_figure(outer["grid"], out))
    return names


def _inner_poles_figure(report: dict, out: Path) -> str:
    """The inner loops' closed-loop poles (``inner_poles.png``)."""
    import matplotlib.pyplot as plt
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
    save_figure(fig, out / "inner_poles.png", dpi=120)
    plt.close(fig)
    return "inner_poles.png"


def _bode_figures(report: dict, out: Path) -> list[str]:
    """Bode plots of each inner loop's transfer, continuous and sampled (``bode_<loop>.png``)."""
    import control
    import matplotlib.pyplot as plt
    names = []
    for name, rep in report["inner_loops"].items():
        fig = plt.figure(figsize=(7, 5))
        T = rep["discrete"]["sample_step_s"]
        w = np.geomspace(1e-2, min(1e3, 0.99 * math.pi / T), 500)
        control.bode_plot([rep["_L"], rep["_Ld"]], w, label=["continuous", f"sampled, T = {T:g} s"],
                          display_margins=False, title=f"{name}: loop broken at {rep['input']}")
        fig = plt.gcf()
        save_figure(fig, out / f"bode_{name}.png", dpi=110)
        plt.close("all")
        names.append(f"bode_{name}.png")
    return names


def _sampling_figure(report: dict, out: Path) -> str:
    """The sampled loops' spectral radius against the sample period (``sampling.png``)."""
    import matplotlib.pyplot as plt
    sampling = report["sampling"]
    fig, ax = plt.subplots(figsize=(7, 4))
    Ts = np.geomspace(1e-4, 3.0, 160)
    for name in list(report["inner_loops"]) + ["position_fuzzy", "position_pd"]:
        if name not in sampling:  # analyse(compute_sampling=False), which no command runs
            continue  # pragma: no cover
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
    save_figure(fig, out / "sampling.png", dpi=120)
    plt.close(fig)
    return "sampling.png"


def _describing_functions_figure(report: dict, out: Path) -> str:
    """Nyquist of each saturation's H against the -1/N locus (``describing_functions.png``)."""
    import matplotlib.pyplot as plt
    sats = report["saturation"]
    fig, axes = plt.subplots(1, len(sats), figsize=(3.2 * len(sats), 3.4))
    for ax, (name, rep) in zip(np.atleast_1d(axes), sats.items()):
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
    save_figure(fig, out / "describing_functions.png", dpi=110)
    plt.close(fig)
    return "describing_functions.png"


def _heatmap_figure(outer: dict, key: str, path: Path, title: str) -> str:
    """The position loop's least stable pole over one frozen-gain grid
    (``outer_loop[key]``), with the presets' points (``outer_heatmap*.png``)."""
    import matplotlib.pyplot as plt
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
    _mark_points(ax, outer["points"], kp, kd)
    ax.set_xlabel("Kp")
    ax.set_ylabel("Kd")
    state = "all stable" if g["all_stable"] else "stable where max Re < 0"
    ax.set_title(f"Position loop, frozen gains, {title}: {state}", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path.name


def _mark_points(ax, points: dict, kp: np.ndarray, kd: np.ndarray) -> None:
    """The presets' frozen gains on a heat map; those outside it in a note."""
    outside = []
    for pname, mk in (("fuzzy", "o"), ("fixed_mid", "s"), ("pd", "^")):
        pt = points[pname]
        inside = (kp[0] - 1e-9 <= pt["kp"] <= kp[-1] + 1e-9
                  and kd[0] - 1e-9 <= pt["kd"] <= kd[-1] + 1e-9)
        form = "" if (pt["derivative"], pt["rotate_by_yaw"]) == (
            points["fuzzy"]["derivative"], points["fuzzy"]["rotate_by_yaw"]) \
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


def _step_limit_figure(g: dict, out: Path) -> str:
    """The position loop's largest stable step over the fuzzy gain grid ``g``
    (``outer_step_limit.png``)."""
    import matplotlib.pyplot as plt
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
    save_figure(fig, out / "outer_step_limit.png", dpi=120)
    plt.close(fig)
    return "outer_step_limit.png"


def render_markdown(report: dict, figures: list[str]) -> str:
    """``linearization.md``: the report's sections, then the ``figures``."""
    lines = ["# Linearisation report", ""]
    lines += _scenario_lines(report)
    lines += _plant_lines(report)
    lines += _inner_loop_lines(report)
    lines += _sampling_lines(report)
    lines += _saturation_lines(report)
    lines += _outer_loop_lines(report)
    lines += _estimator_delay_lines(report)
    lines += ["", "## Figures", ""]
    for f in figures:
        lines += [f"![{f}]({f})", ""]
    return "\n".join(lines) + "\n"


def _plant_options(pl: dict) -> dict:
    """The plant options among the FMU parameters of the report's ``plant``."""
    return {k: pl["parameters"][k] for k in ("tau_motor", "newton_euler", "Jr")
            if k in pl["parameters"]}


def _scenario_lines(report: dict) -> list[str]:
    """The scenario's plant, the configuration and the operating point."""
    op = report["operating_point"]
    opts = _plant_options(report["plant"])
    plant = ("the paper's plant (eq. 4, no rotor lag)" if not opts.get("tau_motor")
             and not opts.get("newton_euler") else
             f"tau_motor = {opts.get('tau_motor', 0.0):g} s, "
             + ("Newton-Euler rigid body" if opts.get("newton_euler") else "eq. (4)")
             + (f" (Jr = {opts['Jr']:g} kg·m²)" if opts.get("newton_euler") else ""))
    return [f"Scenario `{report.get('scenario', 'ideal')}`: {plant}.", "",
            f"Configuration: `{report['config'] or 'defaults'}`. Operating point: "
            f"**{op['label']}**; rotor speeds "
            + ", ".join(f"{v:.6g}" for k, v in op["inputs"].items() if k.startswith("Omega"))
            + " rad/s; commanded U = "
            + ", ".join(f"{k} = {v:.6g}" for k, v in op["U_commanded"].items())
            + f"; max |x'| at the point = {op['state_derivative_residual']:.3g}.", ""]


def _plant_lines(report: dict) -> list[str]:
    """Section "Plant (from the FMU)": the checks, the non-zero entries of A and B_U."""
    pl = report["plant"]
    opts = _plant_options(pl)
    ck = pl["checks"]
    lag = len(pl["states"]) > len(STATES)
    reference = ("the analytic Jacobian of eq. (4)" if not lag and not opts.get("newton_euler")
                 else "the complex-step Jacobian of an independent model of the rotor lag and "
                      "Newton-Euler dynamics")
    lines = ["## Plant (from the FMU)", "",
             "A and B from the FMU's directional derivatives (`fmi2GetDirectionalDerivative` "
             "or `fmi3GetDirectionalDerivative`) through fmpy's ModelExchange interface; checked "
             f"against central finite differences and {reference}. States: "
             + ", ".join(pl["states"]) + "."
             + (" The loops below see the rotor lags as the applied U they give ("
                + ", ".join(pl["loop_states"][len(STATES):]) + ")." if lag else ""), "",
             "| check | value |", "|---|---|",
             f"| directional derivatives provided | {ck['directional_derivatives']} |",
             f"| max relative deviation, finite differences | {ck['max_rel_deviation_finite_differences']:.3g} |",
             f"| max deviation from analytic A | {ck['max_abs_deviation_analytic_A']:.3g} |",
             f"| max deviation from analytic B | {ck['max_abs_deviation_analytic_B']:.3g} |",
             f"| max deviation B_Omega·J_alloc vs B_dU | {ck['max_abs_deviation_B_U_vs_dU']:.3g} |",
             ""]
    nz = [(pl["states"][i], pl["states"][j], v) for i, row in enumerate(pl["A"])
          for j, v in enumerate(row) if abs(v) > 0]
    lines += ["Non-zero entries of A (d row / d column):", "",
              "| row | column | value |", "|---|---|---|"]
    lines += [f"| {r}' | {c} | {v:.6g} |" for r, c, v in nz]
    lines += ["", "Non-zero entries of B_U (generalized inputs through the allocation):", "",
              "| row | input | value |", "|---|---|---|"]
    lines += [f"| {pl['states'][i]}' | {GENERALIZED[j]} | {v:.6g} |"
              for i, row in enumerate(pl["B_U"]) for j, v in enumerate(row) if abs(v) > 1e-12]
    return lines


def _inner_loop_lines(report: dict) -> list[str]:
    """Section "Inner loops": poles, damping and margins, and the adaptive loop's note."""
    lines = ["", "## Inner loops (continuous, linear region |s| < 1)", "",
             "| loop | poles | design poles | ωn (rad/s) | ζ | gain margin | phase margin (deg) | crossover (rad/s) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, rep in report["inner_loops"].items():
        m = rep["margins"]
        lines.append(
            f"| {name} | {', '.join(pole_str(p) for p in rep['poles'])} | "
            f"{', '.join(pole_str(p) for p in rep.get('design_poles', []))} | "
            f"{', '.join(_fmt(d['wn_rad_s']) for d in rep['damping'])} | "
            f"{', '.join(_fmt(d['zeta']) for d in rep['damping'])} | {_fmt(m['gain'])} | "
            f"{_fmt(m['phase_deg'])} | {_fmt(m['gain_crossover_rad_s'])} |")
    lines += ["", "Gain margin ∞: the loop's phase never reaches −180° (a PD-like "
              "state feedback around a double integrator).", ""]
    ad = report["inner_loops"].get("altitude_adaptive")
    if ad:
        law = ad["law"]
        lines += [f"`altitude_adaptive` (**not from the paper**): the altitude loop under the "
                  f"adaptive thrust law of `{law['preset']}` and `pd_adaptive`, with the law's "
                  f"states S3m (reference model) and m_hat (mass estimate, at {law['m_hat']:g} kg); "
                  f"design: −c_z, −(K + η) and s² + 2ζ_a ω_a s + ω_a² with ω_a = "
                  f"{law['omega_a']:g} rad/s, ζ_a = {law['zeta_a']:g}. Its gain margin is a "
                  f"lower one ({_fmt(ad['margins']['gain_by_scaling']['lower'])}: the loop "
                  "needs that much of its gain), as for any loop with integral action.", ""]
    return lines


def _sampling_lines(report: dict) -> list[str]:
    """Section "Sampling": each loop's step limit, the limiting loop, the
    whole closed loop and the fuzzy gain range."""
    s = report["sampling"]
    T = s["communication_step_s"] * s["controller_period_steps"]
    lines = ["## Sampling", "",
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
    return lines


def _saturation_lines(report: dict) -> list[str]:
    """Section "Saturation (describing functions)"."""
    lines = ["", "## Saturation (describing functions)", "",
             "| nonlinearity | loop | limit | continuous: limit cycle? | sampled: limit cycle? | min distance of H to the −1/N locus |",
             "|---|---|---|---|---|---|"]
    for name, rep in report["saturation"].items():
        c, d = rep["continuous"], rep["discrete"]
        lines.append(f"| {c['nonlinearity']} | {name} | {_fmt(c['limit'])} | "
                     f"{'yes' if c['limit_cycle_predicted'] else 'no'} | "
                     f"{'yes' if d['limit_cycle_predicted'] else 'no'} | {_fmt(c['min_distance_to_locus'])} |")
    return lines


def _outer_loop_lines(report: dict) -> list[str]:
    """Section "Outer loop across the fuzzy gain range": the grid and the presets' points."""
    o = report["outer_loop"]
    g = o["grid"]
    lines = ["", "## Outer loop across the fuzzy gain range", "", o["model"] + ".", "",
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
    return lines


def _estimator_delay_lines(report: dict) -> list[str]:
    """Section "Position loop with the estimator's delay": the margins with and without."""
    e = report["estimator_delay"]
    names = {"none": "none (the true state; the EKF, propagated with the IMU)",
             "latency": f"the fix's latency, {e['latency_s'] * 1e3:g} ms",
             "latency_and_hold": f"its latency and hold at {1.0 / e['fix_period_s']:g} Hz"}
    lines = ["", "## Position loop with the estimator's delay", "", e["model"] + ".", "",
             "| delay on the x measurement | phase margin | gain crossover (rad/s) | gain margin "
             "| phase crossover (rad/s) | phase taken |", "|---|---|---|---|---|---|"]
    for key, m in e["margins"].items():
        lines.append(f"| {names[key]} | {m['phase_deg']:.2f}° | {_fmt(m['gain_crossover_rad_s'])} "
                     f"| {_fmt(m['gain'])} | {_fmt(m['phase_crossover_rad_s'])} "
                     f"| {m['phase_taken_deg']:.2f}° |")
    p = e["pade_check"]
    lines += ["", f"The loop tolerates a pure delay of up to {e['delay_margin_s']:.4g} s. "
              f"python-control with a Padé approximant (order {p['order']}) of "
              f"{p['delay_s'] * 1e3:g} ms: phase margin {p['phase_deg']:.2f}°, "
              f"gain margin {_fmt(p['gain'])}."]
    return lines


def write_report(report: dict, out: Path, plots: bool = True) -> list[str]:
    """Write figures (unless ``plots`` is false), linearization.json and
    linearization.md into ``out``; returns the figures' file names."""
    from ..results import write_json
    figures = make_figures(report, out) if plots else []
    public = _public(report)
    public["figures"] = figures
    write_json(out / "linearization.json", public)
    text = render_markdown(report, figures)
    tmp = out / "linearization.md.tmp"
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(out / "linearization.md")
    return figures


def linearization_report(cfg=None, out_dir: str | Path = "linearization", *, force: bool = False,
                         fmu_path=None, grid_n: int = 11, scenario: str = "ideal",
                         plots: bool = True) -> Path:
    """Analyse (the plant of ``scenario``) and write the report into
    ``out_dir`` (written under a temporary name, renamed when complete; an
    existing non-empty folder is refused unless ``force``; ``plots`` false:
    no figures). Returns the path
    of ``linearization.md``: the hook for ``quadcosim compare`` to link to."""
    from ..results import OutputDir
    report = analyse(cfg, fmu_path=fmu_path, grid_n=grid_n, scenario=scenario)
    out = OutputDir(out_dir, force=force, command="linearize")
    with out:
        write_report(report, out.tmp, plots)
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
         and len(pl.get("states", [])) in (12, 16),
         "plant.states: 12 names (16 with the rotor lags)")
    need(isinstance(pl.get("inputs"), list) and all(isinstance(s, str) for s in pl.get("inputs", [None])),
         "plant.inputs: names")
    n, m = len(pl.get("states", [])), len(pl.get("inputs", []))
    need(_is_matrix(pl.get("A"), n, n), "plant.A: n x n list of rows")
    need(_is_matrix(pl.get("B"), n, m), "plant.B: n x m list of rows")
    need(_is_matrix(pl.get("B_U"), n, 4), "plant.B_U: n x 4 list of rows")
    il = data.get("inner_loops", {})
    sm = data.get("sampling", {})
    for loop in LOOPS + (ADAPTIVE_LOOP,):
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
    ed = data.get("estimator_delay", {}).get("margins", {})
    for row in ("none", "latency", "latency_and_hold"):
        need(isinstance(ed.get(row), dict) and _is_num(ed[row].get("phase_deg"), allow_none=True),
             f"estimator_delay.margins.{row}.phase_deg: number or null")
    return errs
