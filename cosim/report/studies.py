"""The interactive figures of many runs (plotly): an ensemble's distributions,
its metrics against the varied keys, its Sobol sensitivities, and a
tuning's history.

Their size does not grow with the runs: a box is drawn from its quartiles
and whiskers (computed here over the complete runs, as the PNGs' box plots:
whiskers at the last value within 1.5 IQR of the box), and the metrics
against the keys show at most :data:`MAX_SCATTER` runs per preset and
scenario (every k-th sample)."""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from ..ensemble.statistics import MAIN_METRICS
from .figures import color, ordered

__all__ = ["distributions", "versus_keys", "sensitivities", "history", "box_statistics",
           "MAX_SCATTER"]

#: Most runs per preset and scenario drawn against the varied keys.
MAX_SCATTER = 2000
_LAYOUT = {"template": "plotly_white", "margin": {"l": 60, "r": 20, "t": 70, "b": 40}}


def box_statistics(x: np.ndarray) -> dict[str, float] | None:
    """Quartiles, mean and whiskers (the extreme values within 1.5 IQR of the
    box) of the finite values of ``x``; None when it has none."""
    x = np.sort(x[np.isfinite(x)])
    if not x.size:
        return None
    q1, median, q3 = np.percentile(x, [25, 50, 75])
    iqr = q3 - q1
    inside = x[(x >= q1 - 1.5 * iqr) & (x <= q3 + 1.5 * iqr)]
    return {"q1": q1, "median": median, "q3": q3, "mean": float(np.mean(x)),
            "lowerfence": inside[0], "upperfence": inside[-1], "n": int(x.size)}


def _done(cols: Mapping[str, np.ndarray], scenario: str, preset: str) -> np.ndarray:
    return ((cols["status"] == "complete") & (cols["scenario"] == scenario)
            & (cols["preset"] == preset))


def distributions(cols: Mapping[str, np.ndarray], scenario: str,
                  metrics=MAIN_METRICS) -> go.Figure:
    """Per metric, a box of each preset over its complete runs in ``scenario``."""
    presets = ordered(list(dict.fromkeys(cols["preset"][cols["scenario"] == scenario])))
    fig = make_subplots(rows=1, cols=len(metrics), subplot_titles=list(metrics))
    for k, m in enumerate(metrics, start=1):
        for p in presets:
            b = box_statistics(np.asarray(cols[m][_done(cols, scenario, p)], dtype=float))
            if b is None:
                continue
            n = b.pop("n")
            fig.add_trace(go.Box(x=[p], **{key: [v] for key, v in b.items()}, name=p,
                                 legendgroup=p, showlegend=k == 1, marker_color=color(p),
                                 hovertext=[f"{p}: {n} complete runs"], boxpoints=False),
                          row=1, col=k)
    fig.update_layout(**_LAYOUT, height=430, title=f"Distributions over the complete runs, "
                                                    f"{scenario}")
    return fig


def _thinned(rows: np.ndarray) -> np.ndarray:
    return rows[::-(-rows.size // MAX_SCATTER)] if rows.size > MAX_SCATTER else rows


def versus_keys(cols: Mapping[str, np.ndarray], varied: list[str], scenario: str,
                metrics=MAIN_METRICS) -> go.Figure:
    """Each metric (rows) against each varied key (columns), one colour per
    preset; the runs that did not complete are left out (their count is in
    the tables)."""
    presets = ordered(list(dict.fromkeys(cols["preset"][cols["scenario"] == scenario])))
    fig = make_subplots(rows=len(metrics), cols=len(varied), shared_xaxes="columns",
                        horizontal_spacing=0.06, vertical_spacing=0.05)
    for i, m in enumerate(metrics, start=1):
        for j, key in enumerate(varied, start=1):
            for p in presets:
                rows = _thinned(np.flatnonzero(_done(cols, scenario, p)))
                fig.add_trace(go.Scattergl(x=cols[key][rows], y=cols[m][rows], mode="markers",
                                           name=p, legendgroup=p,
                                           showlegend=i == 1 and j == 1,
                                           marker={"color": color(p), "size": 4,
                                                   "opacity": 0.6}), row=i, col=j)
            if j == 1:
                fig.update_yaxes(title_text=m, row=i, col=j)
            if i == len(metrics):
                fig.update_xaxes(title_text=key, row=i, col=j)
    fig.update_layout(**_LAYOUT, height=230 * len(metrics) + 120,
                      title=f"Metrics against the varied keys, {scenario}")
    return fig


def sensitivities(sobol: Mapping[str, Any], varied: list[str], scenario: str,
                  metrics=MAIN_METRICS) -> go.Figure:
    """First-order (S1) and total (ST) Sobol indices of each key with their
    confidence half-widths: one row per preset, one column per metric."""
    presets = ordered(list(sobol))
    fig = make_subplots(rows=len(presets), cols=len(metrics), shared_yaxes=True,
                        subplot_titles=[f"{p}: {m}" for p in presets for m in metrics],
                        vertical_spacing=0.12 / max(1, len(presets) - 1) + 0.05)
    for i, p in enumerate(presets, start=1):
        for j, m in enumerate(metrics, start=1):
            for index, shade in (("S1", "#1f77b4"), ("ST", "#ff7f0e")):
                d = sobol[p][m]
                fig.add_trace(go.Bar(x=varied, y=[d[k][index] for k in varied], name=index,
                                     legendgroup=index, showlegend=i == 1 and j == 1,
                                     marker_color=shade,
                                     error_y={"type": "data",
                                              "array": [d[k][f"{index}_conf"] for k in varied]}),
                              row=i, col=j)
    fig.update_layout(**_LAYOUT, height=300 * len(presets) + 120, barmode="group",
                      title=f"Sobol indices (S1 first order, ST total), {scenario}")
    return fig


def history(structures: Mapping[str, Any]) -> go.Figure:
    """Each structure's training objective per finished trial (points), the
    best so far (line) and its published parameters' objective (dotted)."""
    fig = make_subplots(rows=1, cols=2, subplot_titles=["every trial", "best so far"])
    for name, s in structures.items():
        h = np.array(s["history"], dtype=float).reshape(-1, 2)
        k = np.arange(1, len(h) + 1)
        common = {"legendgroup": name, "marker_color": color(s["preset"])}
        fig.add_trace(go.Scatter(x=k, y=h[:, 1], mode="markers", name=name, **common,
                                 customdata=h[:, 0], hovertemplate="trial %{customdata}: "
                                                                   "%{y:.4g} m"), row=1, col=1)
        fig.add_trace(go.Scatter(x=k, y=np.minimum.accumulate(h[:, 1]), mode="lines",
                                 name=f"{name} best", **common, line={"color": color(s["preset"])}),
                      row=1, col=2)
        if s.get("published_objective") is not None:
            fig.add_hline(y=s["published_objective"], line={"dash": "dot", "width": 1},
                          row=1, col=2)
    fig.update_yaxes(type="log", title_text="training objective (m)")
    fig.update_xaxes(title_text="finished trial")
    fig.update_layout(**_LAYOUT, height=460, title="Tuning history (dotted: the published "
                                                   "parameters' objective)")
    return fig
