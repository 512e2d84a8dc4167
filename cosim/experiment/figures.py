"""The paper's figures (and a few more) from recorded results: those of
``quadcosim run`` and ``quadcosim compare``.

``results[scenario][preset]`` is a :class:`~cosim.recorder.SimulationResult`.
Colours follow the paper: blue the reference, red Fuzzy-PD-SMC-HSMC
(``fuzzy``), green PD-SMC-HSMC (``pd``); the ablation presets get other
colours and dashed lines.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..recorder import SimulationResult  # noqa: E402
from ..results import save_figure  # noqa: E402

__all__ = ["run_figures", "compare_figures", "robustness_figures", "SIGNALS"]

Results = Mapping[str, Mapping[str, SimulationResult]]

COLORS = {"fuzzy": "tab:red", "pd": "tab:green", "pd_error_rate": "tab:purple",
          "fixed_mid": "tab:orange", "fuzzy_velocity": "tab:brown",
          "fuzzy_adaptive": "tab:pink", "pd_adaptive": "tab:olive"}
LABELS = {"fuzzy": "Fuzzy-PD-SMC-HSMC", "pd": "PD-SMC-HSMC [3]"}
SCENARIO_TITLE = {"ideal": "ideal conditions", "disturbed": "disturbances on U1..U4",
                  "payload": "unknown payload picked up and dropped",
                  "mismatch": "model copy lighter than the plant",
                  "wind": "wind and drag", "realistic": "realistic plant and wind",
                  "estimated": "disturbances, controllers on the EKF's estimate"}
#: Every signal the figures of :func:`compare_figures` and
#: :func:`robustness_figures` read (``time`` aside): what compare's child keeps.
SIGNALS = ("x", "y", "z", "x_ref", "y_ref", "z_ref",
           *(f"U{i}_{kind}" for i in range(1, 5) for kind in ("applied", "cmd")),
           *(f"Omega{i}{kind}" for i in range(1, 5) for kind in ("", "_actual")),
           *(f"dU{i}" for i in range(1, 5)), "wind_x", "wind_y", "wind_z",
           "kp_x", "kd_x", "kp_y", "kd_y")
# Figure numbers of the paper per scenario.
PAPER_FIG = {"ideal": {"3d": 8, "x": 9, "y": 10, "z": 11},
             "disturbed": {"3d": 13, "x": 14, "y": 15, "z": 16}}


def _style(preset: str) -> dict:
    main = preset in ("fuzzy", "pd")
    return {"color": COLORS.get(preset, None), "lw": 1.2 if main else 0.9,
            "ls": "-" if main else "--", "label": LABELS.get(preset, preset)}


def _dec(r: SimulationResult, n: int = 3000) -> slice:
    return slice(None, None, max(1, len(r.data) // n))


def _order(presets) -> list[str]:
    first = [p for p in ("pd", "fuzzy") if p in presets]
    return first + [p for p in presets if p not in first]


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    name = save_figure(fig, path, dpi=110)
    plt.close(fig)
    return name


def fig_trajectory_3d(runs: Mapping[str, SimulationResult], scenario: str, path: Path,
                      presets=None) -> str:
    fig = plt.figure(figsize=(6.4, 5.4))
    ax = fig.add_subplot(projection="3d")
    presets = _order(presets or runs)
    ref = runs[presets[0]]
    s = _dec(ref)
    ax.plot(ref["x_ref"][s], ref["y_ref"][s], ref["z_ref"][s], color="tab:blue", lw=1.5,
            label="reference")
    for p in presets:
        r = runs[p]
        s = _dec(r)
        ax.plot(r["x"][s], r["y"][s], r["z"][s], **_style(p))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    n = PAPER_FIG.get(scenario, {}).get("3d")
    ax.set_title(f"Trajectory tracking, {SCENARIO_TITLE.get(scenario, scenario)}"
                 + (f" (paper Fig. {n})" if n else ""), fontsize=10)
    ax.legend(fontsize=8)
    return _save(fig, path)


def fig_error(runs: Mapping[str, SimulationResult], scenario: str, axis: str, path: Path,
              presets=None) -> str:
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for p in _order(presets or runs):
        r = runs[p]
        s = _dec(r)
        ax.plot(r.time[s], (r[f"{axis}_ref"] - r[axis])[s], **_style(p))
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{axis}_ref - {axis} (m)")
    n = PAPER_FIG.get(scenario, {}).get(axis)
    ax.set_title(f"{axis.upper()}-position error, {SCENARIO_TITLE.get(scenario, scenario)}"
                 + (f" (paper Fig. {n})" if n else ""), fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    return _save(fig, path)


def _stacked(r: SimulationResult, columns: dict[str, str], title: str, path: Path) -> str:
    """One panel per recorded column (name -> unit) over time, one figure."""
    fig, axes = plt.subplots(len(columns), 1, figsize=(7, 1.5 * len(columns) + 0.5), sharex=True)
    s = _dec(r, 6000)
    for ax, (name, unit) in zip(axes, columns.items()):
        ax.plot(r.time[s], r[name][s], lw=0.7, color="tab:gray")
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(title, fontsize=10)
    return _save(fig, path)


def fig_disturbances(r: SimulationResult, path: Path) -> str:
    return _stacked(r, {f"dU{i}": "N" if i == 1 else "N·m" for i in range(1, 5)},
                    "Disturbances added to U1..U4 (the paper's Fig. 12, profile ours)", path)


def fig_wind(r: SimulationResult, path: Path) -> str:
    """The wind the plant saw (the wind block's outputs), world frame."""
    return _stacked(r, {f"wind_{a}": "m/s" for a in "xyz"},
                    "Wind: mean plus Dryden turbulence (MIL-HDBK-1797, low altitude)", path)


def fig_gains(results: Results, path: Path, preset: str = "fuzzy") -> str:
    fig, axes = plt.subplots(2, 2, figsize=(8, 5), sharex=True)
    for scenario, runs in results.items():
        r = runs.get(preset)
        if r is None or "kp_x" not in r:
            continue
        s = _dec(r)
        ls = "-" if scenario == "ideal" else "--"
        for ax, name in zip(axes.flat, ("kp_x", "kd_x", "kp_y", "kd_y")):
            ax.plot(r.time[s], r[name][s], ls=ls, lw=0.9, label=scenario)
            ax.set_ylabel(name)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Scheduled PD gains ({preset})", fontsize=10)
    return _save(fig, path)


def fig_inputs(runs: Mapping[str, SimulationResult], scenario: str, path: Path, presets=None) -> str:
    fig, axes = plt.subplots(4, 1, figsize=(7, 7), sharex=True)
    for p in [q for q in _order(presets or runs) if q in ("fuzzy", "pd")] or _order(runs)[:1]:
        r = runs[p]
        s = _dec(r)
        st = _style(p)
        for i, ax in enumerate(axes, start=1):
            ax.plot(r.time[s], r[f"U{i}_applied"][s], color=st["color"], lw=0.8,
                    label=f"{st['label']} applied")
            ax.plot(r.time[s], r[f"U{i}_cmd"][s], color=st["color"], lw=0.6, ls=":",
                    label=f"{st['label']} commanded")
            ax.set_ylabel(f"U{i} ({'N' if i == 1 else 'N·m'})")
            ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"Control inputs, {SCENARIO_TITLE.get(scenario, scenario)}", fontsize=10)
    return _save(fig, path)


def fig_rotors(runs: Mapping[str, SimulationResult], scenario: str, path: Path, presets=None) -> str:
    chosen = [q for q in _order(presets or runs) if q in ("fuzzy", "pd")] or _order(runs)[:1]
    fig, axes = plt.subplots(len(chosen), 1, figsize=(7, 2.6 * len(chosen)), sharex=True,
                             squeeze=False)
    for ax, p in zip(axes[:, 0], chosen):
        r = runs[p]
        s = _dec(r)
        actual = "Omega1_actual" in r  # the plant's own speeds (rotor lag): solid
        for i in range(1, 5):
            line, = ax.plot(r.time[s], r[f"Omega{i}"][s], lw=0.7, ls=":" if actual else "-",
                            label=f"Omega{i}" + (" commanded" if actual else ""))
            if actual:
                ax.plot(r.time[s], r[f"Omega{i}_actual"][s], lw=0.7, color=line.get_color(),
                        label=f"Omega{i} actual")
        ax.set_ylabel("rad/s")
        ax.set_title(f"Rotor speeds, {LABELS.get(p, p)}, {SCENARIO_TITLE.get(scenario, scenario)}",
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=4)
    axes[-1, 0].set_xlabel("time (s)")
    return _save(fig, path)


def run_figures(results: Results, out: Path) -> dict[str, str]:
    """Figures of any set of runs: 3D trajectory and x/y/z errors per scenario."""
    out = Path(out)
    files: dict[str, str] = {}
    for scenario, runs in results.items():
        if not runs:
            continue
        files[f"trajectory_{scenario}"] = fig_trajectory_3d(
            runs, scenario, out / f"trajectory_3d_{scenario}.png")
        for axis in ("x", "y", "z"):
            files[f"error_{axis}_{scenario}"] = fig_error(
                runs, scenario, axis, out / f"error_{axis}_{scenario}.png")
        if scenario == "disturbed":
            r = next(iter(runs.values()))
            files["disturbances"] = fig_disturbances(r, out / "disturbances.png")
        r = next(iter(runs.values()))
        if "wind" not in files and "wind_x" in r:
            files["wind"] = fig_wind(r, out / "wind.png")
    return files


def compare_figures(results: Results, out: Path, main=("pd", "fuzzy"),
                    drawn: Callable[[Mapping[str, SimulationResult]], None] | None = None
                    ) -> dict[str, str]:
    """The paper's figures (main presets only, as the paper) plus the extras.

    ``drawn(runs)`` is called once a scenario's figures are drawn (its rows
    are not needed again: the gains' figure, which takes every scenario's,
    is drawn first).

    Returns figure key -> file name.
    """
    out = Path(out)
    files: dict[str, str] = {}
    gains = (fig_gains(results, out / "fuzzy_gains.png")
             if any("fuzzy" in runs for runs in results.values()) else None)
    for scenario, runs in results.items():
        files.update(_scenario_figures(runs, scenario, out, [p for p in main if p in runs],
                                       "wind" not in files))
        if drawn is not None:
            drawn(runs)
    if gains is not None:
        files["gains"] = gains
    return files


def _scenario_figures(runs: Mapping[str, SimulationResult], scenario: str, out: Path,
                      mains: list[str], wind: bool) -> dict[str, str]:
    """compare_figures' figures of one scenario (the wind's too if ``wind``)."""
    files: dict[str, str] = {}
    if not mains:
        return files
    files[f"trajectory_{scenario}"] = fig_trajectory_3d(
        runs, scenario, out / f"trajectory_3d_{scenario}.png", presets=mains)
    for axis in ("x", "y", "z"):
        files[f"error_{axis}_{scenario}"] = fig_error(
            runs, scenario, axis, out / f"error_{axis}_{scenario}.png", presets=mains)
    if len(runs) > len(mains):
        for axis in ("x", "y"):
            files[f"ablation_error_{axis}_{scenario}"] = fig_error(
                runs, scenario, axis, out / f"ablation_error_{axis}_{scenario}.png")
    files[f"inputs_{scenario}"] = fig_inputs(runs, scenario, out / f"inputs_{scenario}.png",
                                             presets=mains)
    files[f"rotors_{scenario}"] = fig_rotors(runs, scenario, out / f"rotors_{scenario}.png",
                                             presets=mains)
    if scenario == "disturbed":
        files["disturbances"] = fig_disturbances(runs[mains[0]], out / "disturbances.png")
    if wind and "wind_x" in runs[mains[0]]:  # the same [wind] everywhere
        files["wind"] = fig_wind(runs[mains[0]], out / "wind.png")
    return files


def fig_altitude_error(runs: Mapping[str, SimulationResult], scenario: str, path: Path,
                       tolerance: float = 0.05, changes=()) -> str:
    """z_ref - z of every preset: the whole range above, the tolerance band
    below; the load changes marked."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True)
    for ax in axes:
        for p in _order(runs):
            r = runs[p]
            s = _dec(r)
            ax.plot(r.time[s], (r["z_ref"] - r["z"])[s], **_style(p))
        for c in changes:
            ax.axvline(c, color="grey", ls=":", lw=1)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.grid(alpha=0.3)
        ax.set_ylabel("z_ref - z (m)")
    axes[1].axhspan(-tolerance, tolerance, color="tab:green", alpha=0.12,
                    label=f"±{tolerance:g} m")
    axes[1].set_ylim(-5 * tolerance, 5 * tolerance)
    axes[1].set_xlabel("time (s)")
    axes[0].set_title(f"Altitude error, {SCENARIO_TITLE.get(scenario, scenario)}", fontsize=10)
    axes[0].legend(fontsize=7, ncol=3)
    axes[1].legend(fontsize=7, loc="lower right")
    return _save(fig, path)


def robustness_figures(results: Results, out: Path, tolerance: float = 0.05,
                       changes: Mapping[str, list] | None = None) -> dict[str, str]:
    """The altitude error of every preset in each robustness scenario
    (``robustness_error_z_<scenario>.png``); ``changes[scenario]``: the load
    changes to mark (s)."""
    out = Path(out)
    return {f"robustness_error_z_{scenario}": fig_altitude_error(
        runs, scenario, out / f"robustness_error_z_{scenario}.png", tolerance,
        (changes or {}).get(scenario, ())) for scenario, runs in results.items() if runs}
