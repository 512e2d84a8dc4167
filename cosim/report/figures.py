"""The interactive figures of runs (plotly): the 3D trajectories, the error
per axis, the scheduled gains, the inputs, the rotor speeds and the altitude
error of the robustness scenarios, each from the runs of one scenario
(preset -> :class:`~.recorded.Drawn`), with the colours and names of the
PNGs (:mod:`cosim.experiment.figures`)."""
from __future__ import annotations

from typing import Mapping

import plotly.graph_objects as go
from matplotlib.colors import to_hex
from plotly.subplots import make_subplots

from ..experiment.figures import COLORS, LABELS, PAPER_FIG, SCENARIO_TITLE
from .recorded import AXES, GAINS, Drawn

__all__ = ["trajectory_3d", "errors", "gains", "inputs", "rotors", "altitude_error",
           "ordered", "color", "MAIN"]

Runs = Mapping[str, Drawn]
#: the paper's two controllers: the inputs and rotor speeds of compare show these
MAIN = ("pd", "fuzzy")
_LAYOUT = {"template": "plotly_white", "margin": {"l": 60, "r": 20, "t": 60, "b": 40},
           "legend": {"orientation": "h", "y": -0.12}}


def color(preset: str) -> str | None:
    """The preset's colour in the PNGs (hex), None for one they do not name."""
    return to_hex(COLORS[preset]) if preset in COLORS else None


def ordered(presets) -> list[str]:
    """pd and fuzzy first (as the PNGs), then the others in their order."""
    first = [p for p in MAIN if p in presets]
    return first + [p for p in presets if p not in first]


def _label(preset: str, r: Drawn) -> str:
    name = LABELS.get(preset, preset)
    return name if r.status == "complete" else f"{name} ({r.status})"


def _line(preset: str, dash: str | None = None) -> dict:
    main = preset in MAIN
    return {"color": color(preset), "width": 1.6 if main else 1.1,
            "dash": dash or ("solid" if main else "dash")}


def _title(what: str, scenario: str, paper: str | None = None) -> str:
    n = PAPER_FIG.get(scenario, {}).get(paper) if paper else None
    return (f"{what}, {SCENARIO_TITLE.get(scenario, scenario)}"
            + (f" (paper Fig. {n})" if n else ""))


def trajectory_3d(runs: Runs, scenario: str) -> go.Figure | None:
    """The reference and every preset's path in 3D (m); None when no run
    recorded its path and reference."""
    presets = [p for p in ordered(runs) if runs[p].path and runs[p].reference]
    if not presets:
        return None
    ref = runs[presets[0]].reference
    fig = go.Figure(go.Scatter3d(x=ref[0], y=ref[1], z=ref[2], mode="lines", name="reference",
                                 line={"color": "#1f77b4", "width": 4}))
    for p in presets:
        x, y, z = runs[p].path
        fig.add_trace(go.Scatter3d(x=x, y=y, z=z, mode="lines", name=_label(p, runs[p]),
                                   line={"color": color(p), "width": 3 if p in MAIN else 2}))
    fig.update_layout(**_LAYOUT, height=560, title=_title("Trajectory tracking", scenario, "3d"),
                      scene={"xaxis_title": "x (m)", "yaxis_title": "y (m)",
                             "zaxis_title": "z (m)"})
    return fig


def _stacked(rows: int, titles: list[str], height: int) -> go.Figure:
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True, subplot_titles=titles,
                        vertical_spacing=0.06)
    fig.update_layout(**_LAYOUT, height=height)
    fig.update_xaxes(title_text="time (s)", row=rows, col=1)
    return fig


def _drawn(runs: Runs, names) -> list[str]:
    """The presets whose runs recorded any of ``names``, in the figures' order."""
    return [p for p in ordered(runs) if any(n in runs[p].series for n in names)]


def errors(runs: Runs, scenario: str) -> go.Figure | None:
    """The position error per axis (reference minus position, m) of every
    preset; None when no run recorded a position and its reference."""
    names = [f"e_{a}" for a in AXES]
    if not _drawn(runs, names):
        return None
    fig = _stacked(3, [f"{a}_ref - {a}" for a in AXES], 780)
    for p in _drawn(runs, names):
        r = runs[p]
        for row, a in enumerate(AXES, start=1):
            if f"e_{a}" not in r.series:
                continue
            t, e = r.series[f"e_{a}"]
            fig.add_trace(go.Scatter(x=t, y=e, mode="lines", name=_label(p, r), legendgroup=p,
                                     showlegend=row == 1, line=_line(p)), row=row, col=1)
            fig.update_yaxes(title_text="m", row=row, col=1)
    fig.update_layout(title=_title("Position errors", scenario))
    return fig


def gains(runs: Runs, scenario: str) -> go.Figure | None:
    """The PD gains of the position loops over time (scheduled by the fuzzy
    presets, constant for the others); None when no run recorded them."""
    with_gains = [p for p in ordered(runs) if all(g in runs[p].series for g in GAINS)]
    if not with_gains:
        return None
    fig = make_subplots(rows=2, cols=2, shared_xaxes=True, subplot_titles=GAINS,
                        vertical_spacing=0.12)
    fig.update_layout(**_LAYOUT, height=560, title=_title("PD gains of the position loops",
                                                          scenario))
    units = {"kp": "rad/m", "kd": "rad·s/m"}
    for p in with_gains:
        for k, name in enumerate(GAINS):
            t, g = runs[p].series[name]
            fig.add_trace(go.Scatter(x=t, y=g, mode="lines", name=_label(p, runs[p]),
                                     legendgroup=p, showlegend=k == 0, line=_line(p)),
                          row=k // 2 + 1, col=k % 2 + 1)
            fig.update_yaxes(title_text=units[name[:2]], row=k // 2 + 1, col=k % 2 + 1)
    fig.update_xaxes(title_text="time (s)", row=2)
    return fig


def inputs(runs: Runs, scenario: str, presets=None) -> go.Figure | None:
    """U1..U4 applied (solid) and commanded (dotted) of ``presets`` (default
    all), those recorded; None when none was."""
    names = [f"U{i}_{kind}" for i in range(1, 5) for kind in ("applied", "cmd")]
    chosen = [p for p in _drawn(runs, names) if presets is None or p in presets]
    if not chosen:
        return None
    fig = _stacked(4, ["U1 (N)", "U2 (N·m)", "U3 (N·m)", "U4 (N·m)"], 900)
    for p in chosen:
        r = runs[p]
        for i in range(1, 5):
            for kind, dash in (("applied", "solid"), ("cmd", "dot")):
                if f"U{i}_{kind}" not in r.series:
                    continue
                t, u = r.series[f"U{i}_{kind}"]
                name = f"{_label(p, r)} {'commanded' if kind == 'cmd' else kind}"
                fig.add_trace(go.Scatter(x=t, y=u, mode="lines", name=name,
                                         legendgroup=f"{p}-{kind}", showlegend=i == 1,
                                         line=_line(p, dash)), row=i, col=1)
    fig.update_layout(title=_title("Control inputs", scenario))
    return fig


def rotors(runs: Runs, scenario: str, presets=None) -> go.Figure | None:
    """The rotor speeds (rad/s) of ``presets`` (default all), one panel each:
    the commands, and the plant's own speeds where it has a rotor lag; None
    when no run recorded the four commands."""
    chosen = [p for p in ordered(runs) if (presets is None or p in presets)
              and all(f"Omega{i}" in runs[p].series for i in range(1, 5))]
    if not chosen:
        return None
    fig = _stacked(len(chosen), [f"Rotor speeds, {LABELS.get(p, p)} (rad/s)" for p in chosen],
                   260 * len(chosen) + 120)
    palette = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")
    for row, p in enumerate(chosen, start=1):
        series = runs[p].series
        actual = all(f"Omega{i}_actual" in series for i in range(1, 5))
        for i in range(1, 5):
            t, w = series[f"Omega{i}"]
            style = {"color": palette[i - 1], "width": 1.0}
            fig.add_trace(go.Scatter(x=t, y=w, mode="lines", legendgroup=f"Omega{i}",
                                     name=f"Omega{i}" + (" commanded" if actual else ""),
                                     showlegend=row == 1,
                                     line={**style, "dash": "dot" if actual else "solid"}),
                          row=row, col=1)
            if actual:
                t, w = series[f"Omega{i}_actual"]
                fig.add_trace(go.Scatter(x=t, y=w, mode="lines", name=f"Omega{i} actual",
                                         legendgroup=f"Omega{i}_actual", showlegend=row == 1,
                                         line=style), row=row, col=1)
    fig.update_layout(title=_title("Rotor speeds", scenario))
    return fig


def altitude_error(runs: Runs, scenario: str, tolerance: float,
                   changes: list[float]) -> go.Figure | None:
    """z_ref - z (m) of every preset, the tolerance band shaded and the load
    changes (s) marked; None when no run recorded z and z_ref."""
    if not _drawn(runs, ["e_z"]):
        return None
    fig = go.Figure()
    for p in _drawn(runs, ["e_z"]):
        t, e = runs[p].series["e_z"]
        fig.add_trace(go.Scatter(x=t, y=e, mode="lines", name=_label(p, runs[p]),
                                 line=_line(p)))
    fig.add_hrect(y0=-tolerance, y1=tolerance, fillcolor="green", opacity=0.12, line_width=0)
    for c in changes:
        fig.add_vline(x=c, line={"color": "grey", "dash": "dot"})
    fig.update_layout(**_LAYOUT, height=460,
                      title=_title(f"Altitude error (band: ±{tolerance:g} m)", scenario),
                      xaxis_title="time (s)", yaxis_title="z_ref - z (m)")
    return fig
