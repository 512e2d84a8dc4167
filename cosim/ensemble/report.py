"""The figures and ``report.md`` of an ensemble.

:func:`ensemble_figures` draws, per scenario, one figure of each kind (its
panels are subplots, so the count stays bounded whatever the ensemble):

``distributions_<scenario>``
    box plots per preset of :data:`~cosim.ensemble.statistics.MAIN_METRICS`
    over the complete runs;
``vs_keys_<scenario>``
    each main metric (rows) against each varied key (columns), one colour
    per preset; a key with string values as categories; the runs that did
    not complete marked by a black x on the top edge at their key's value;
``sobol_<scenario>`` (with Sobol indices)
    S1 and ST of each key (bars, with their confidence half-widths) per
    preset (rows) and main metric (columns).

:func:`write_report` writes ``report.md`` from the summary the ensemble
command writes as ``summary.json``.
"""
from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..results import save_figure
from .statistics import (MAIN_METRICS, check_table, ensemble_statistics, fmt_num, fmt_pct,
                         restore_nan)

__all__ = ["FIGURE_KINDS", "ensemble_figures", "write_report", "render_report"]

#: the figures of one scenario are named ``<kind>_<scenario>``
FIGURE_KINDS = ("distributions", "vs_keys", "sobol")

#: the paper's colours for its two controllers; other presets take the cycle
_PAPER_COLORS = {"fuzzy": "tab:red", "pd": "tab:green"}
_CYCLE = ("tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
          "tab:cyan", "tab:gray")


def _colors(presets: list[str]) -> dict[str, str]:
    others = iter(_CYCLE * (1 + len(presets) // len(_CYCLE)))
    return {p: _PAPER_COLORS.get(p) or next(others) for p in presets}


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _save(fig, out_dir: Path, name: str) -> str:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    try:
        return save_figure(fig, out_dir / f"{name}.png", dpi=100)
    finally:
        plt.close(fig)


def _distributions(cols, sc: str, presets: list[str], colors, out_dir: Path) -> str:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(MAIN_METRICS), figsize=(3.2 * len(MAIN_METRICS),
                                                             3.2 + 0.1 * len(presets)))
    for ax, m in zip(axes, MAIN_METRICS):
        data = []
        for p in presets:
            x = cols[m][cols["_done"] & (cols["scenario"] == sc) & (cols["preset"] == p)]
            data.append(x[np.isfinite(x)])
        box = ax.boxplot([d if d.size else [math.nan] for d in data], patch_artist=True,
                         showfliers=True, widths=0.6)
        for patch, p in zip(box["boxes"], presets):
            patch.set_facecolor(colors[p])
            patch.set_alpha(0.5)
        ax.set_xticks(range(1, len(presets) + 1), presets, rotation=45, ha="right")
        ax.set_title(m)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"{sc}: distributions over the complete runs")
    return _save(fig, out_dir, f"distributions_{_slug(sc)}")


def _key_axis(values: np.ndarray) -> tuple[np.ndarray, list[str] | None]:
    """A key's values as x positions: numbers as they are, strings as the
    positions of their categories (and the categories' labels)."""
    if values.dtype.kind in "iufb":
        return values.astype(float), None
    labels = sorted(set(values.astype(str).tolist()))
    at = {v: i for i, v in enumerate(labels)}
    return np.array([at[v] for v in values.astype(str)], dtype=float), labels


def _vs_keys(cols, varied: list[str], sc: str, presets: list[str], colors,
             out_dir: Path) -> str:
    import matplotlib.pyplot as plt

    n_m, n_k = len(MAIN_METRICS), len(varied)
    fig, axes = plt.subplots(n_m, n_k, figsize=(3.4 * n_k + 1, 2.6 * n_m), squeeze=False)
    in_sc = cols["scenario"] == sc
    for j, key in enumerate(varied):
        x, labels = _key_axis(cols[key])
        offsets = np.linspace(-0.2, 0.2, len(presets)) if labels and len(presets) > 1 \
            else np.zeros(len(presets))
        for i, m in enumerate(MAIN_METRICS):
            ax = axes[i, j]
            for p, dx in zip(presets, offsets):
                rows = in_sc & (cols["preset"] == p)
                ok = rows & cols["_done"]
                ax.scatter(x[ok] + dx, cols[m][ok], s=8, alpha=0.6, color=colors[p],
                           label=p, linewidths=0)
                bad = rows & ~cols["_done"]
                if np.any(bad):
                    ax.scatter(x[bad] + dx, np.ones(int(np.sum(bad))), marker="x", s=18,
                               color="k", transform=ax.get_xaxis_transform(), clip_on=False,
                               label=None)
            if labels:
                ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
            if i == n_m - 1:
                ax.set_xlabel(key)
            if j == 0:
                ax.set_ylabel(m)
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize="small", markerscale=2)
    fig.suptitle(f"{sc}: metrics against the varied keys\n(x on the top edge: a run not complete)")
    return _save(fig, out_dir, f"vs_keys_{_slug(sc)}")


def _sobol_bars(sobol: Mapping[str, Any], varied: list[str], sc: str, out_dir: Path) -> str:
    import matplotlib.pyplot as plt

    presets = list(sobol)
    # the indices' keys: the drawn ones (a per_run seed is not a dimension)
    varied = [k for k in varied if k in sobol[presets[0]][MAIN_METRICS[0]]]
    fig, axes = plt.subplots(len(presets), len(MAIN_METRICS), squeeze=False,
                             figsize=(3.2 * len(MAIN_METRICS), 2.6 * len(presets) + 0.6))
    at = np.arange(len(varied))
    for i, p in enumerate(presets):
        for j, m in enumerate(MAIN_METRICS):
            ax = axes[i, j]
            ind = sobol[p][m]
            for dx, name, color in ((-0.2, "S1", "tab:blue"), (0.2, "ST", "tab:orange")):
                ax.bar(at + dx, [ind[k][name] for k in varied], width=0.4, color=color,
                       yerr=[ind[k][f"{name}_conf"] for k in varied], capsize=2, label=name)
            note = ind[varied[0]].get("note") if varied else None
            if note:
                ax.text(0.5, 0.5, "n/a", ha="center", va="center", transform=ax.transAxes)
            ax.set_xticks(at, varied, rotation=30, ha="right")
            ax.set_title(f"{p}: {m}", fontsize="medium")
            ax.grid(True, axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize="small")
    fig.suptitle(f"{sc}: Sobol indices (first order S1, total ST)")
    return _save(fig, out_dir, f"sobol_{_slug(sc)}")


def ensemble_figures(table: Mapping[str, Any], varied, out_dir: str | Path,
                     stats: Mapping[str, Any] | None = None) -> dict[str, str]:
    """Draw the figures of the module docstring into ``out_dir``.

    Parameters
    ----------
    table : mapping of column name to 1-D array
        The ensemble's table (:mod:`cosim.ensemble.statistics`; checked by
        :func:`~cosim.ensemble.statistics.check_table`).
    varied : iterable of str
        The varied keys, in the spec's order.
    out_dir : path
        An existing folder; every figure is written atomically.
    stats : dict, optional
        :func:`~cosim.ensemble.statistics.ensemble_statistics` of the table
        (computed when not given); its Sobol indices, if any, are drawn.

    Returns
    -------
    dict
        Figure name -> file name in ``out_dir``.
    """
    import matplotlib
    matplotlib.use("Agg")

    varied = [str(k) for k in varied]
    cols = check_table(table, varied)
    if stats is None:
        stats = ensemble_statistics(table, varied)
    out_dir = Path(out_dir)
    cols["_done"] = cols["status"] == "complete"
    presets = stats["overall"]["presets"]
    colors = _colors(presets)
    figures = {}
    for sc in stats["overall"]["scenarios"]:
        here = [p for p in presets if p in stats["groups"][sc]]
        name = f"distributions_{_slug(sc)}"
        figures[name] = _distributions(cols, sc, here, colors, out_dir)
        if varied:
            name = f"vs_keys_{_slug(sc)}"
            figures[name] = _vs_keys(cols, varied, sc, here, colors, out_dir)
        if sc in stats.get("sobol", {}) and varied:
            name = f"sobol_{_slug(sc)}"
            figures[name] = _sobol_bars(stats["sobol"][sc], varied, sc, out_dir)
    return figures


# ---------------------------------------------------------------- report.md

def _p(v: float) -> str:
    return fmt_num(v, 2)


def markdown_table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A Markdown table and the blank line after it."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *("| " + " | ".join(r) + " |" for r in rows), ""]


def _distribution(d: Any) -> str:
    if isinstance(d, str):
        return d
    return ", ".join(f"{k} = {v}" for k, v in d.items())


def _spec_section(spec: Mapping[str, Any]) -> list[str]:
    """Every entry of the spec; its ``vary`` as a table of key and distribution."""
    lines = ["## Spec", ""]
    for key, v in spec.items():
        if key != "vary":
            lines.append(f"- {key}: {', '.join(map(str, v)) if isinstance(v, list) else v}")
    lines.append("")
    if spec.get("vary"):
        lines += markdown_table(["key", "distribution"],
                           [[f"`{k}`", _distribution(d)] for k, d in spec["vary"].items()])
    return lines


def _groups_section(stats, sc: str) -> list[str]:
    conf = f"{100 * stats['settings']['confidence']:g} %"
    groups = stats["groups"][sc]
    lines = ["### Runs and rates", ""]
    lines += markdown_table(
        ["preset", "runs", "complete", "diverged", "failed", "divergence rate", "failure rate"],
        [[p, str(g["runs"]), str(g["complete"]), str(g["diverged"]), str(g["failed"]),
          f"{100 * g['divergence_rate']:.1f} %", f"{100 * g['failure_rate']:.1f} %"]
         for p, g in groups.items()])
    lines += [f"### Metrics over the complete runs: mean [{conf} CI], median, p5–p95", ""]
    rows = []
    for p, g in groups.items():
        cells = [p]
        for m in MAIN_METRICS:
            f = g["metrics"][m]
            cells.append(f"{fmt_num(f['mean'])} [{fmt_num(f['ci_low'])}, {fmt_num(f['ci_high'])}], "
                         f"{fmt_num(f['median'])}, {fmt_num(f['p5'])}–{fmt_num(f['p95'])} "
                         f"(n = {f['n']})")
        rows.append(cells)
    lines += markdown_table(["preset", *MAIN_METRICS], rows)
    return lines


def _paired_section(stats, sc: str) -> list[str]:
    s = stats["settings"]
    paired = stats["paired"].get(sc)
    if not paired:
        return []
    conf = f"{100 * s['confidence']:g} %"
    metrics = list(next(iter(paired.values())))
    metrics = [m for m in metrics if not m.startswith("claim")]
    lines = [f"### Paired improvement over {s['baseline']} (%, mean [{conf} CI], "
             "median, Wilcoxon p, pairs)", "",
             f"100 ({s['baseline']} - preset) / {s['baseline']} per sample, over the samples "
             "where both runs completed: positive is better.", ""]
    rows = []
    for p, q in paired.items():
        rows.append([p] + [f"{fmt_pct(q[m]['improvement_pct'])} [{fmt_pct(q[m]['ci_low'])}, "
                           f"{fmt_pct(q[m]['ci_high'])}], {fmt_pct(q[m]['median_pct'])}, "
                           f"p = {_p(q[m]['wilcoxon_p'])}, {q[m]['pairs']}" for m in metrics])
    lines += markdown_table(["preset", *metrics], rows)
    lines += [f"### The paper's claim against {s['baseline']}", "",
              f"x and y RMSE at least {s['claim_xy_pct']:g} % lower and z RMSE at most "
              f"{s['claim_z_pct']:g} % higher than {s['baseline']}'s, per sample. A sample where "
              f"the preset did not complete does not hold; one where only {s['baseline']} did "
              f"not complete holds. Interval: Wilson score, {conf}.", ""]
    lines += markdown_table(
        ["preset", "held", "samples", "share", f"{conf} interval"],
        [[p, str(q["claim_held"]), str(q["claim_samples"]),
          f"{fmt_num(100 * q['claim_share'], 3)} %",
          f"[{fmt_num(100 * q['claim_ci'][0], 3)} %, {fmt_num(100 * q['claim_ci'][1], 3)} %]"]
         for p, q in paired.items()])
    return lines


def _sobol_section(stats, sc: str) -> list[str]:
    sobol = stats.get("sobol", {}).get(sc)
    if not sobol:
        return []
    lines = ["### Sobol indices (S1 ± conf, ST ± conf)", ""]
    for p, by_metric in sobol.items():
        keys = list(next(iter(by_metric.values())))
        rows, notes = [], []
        for m, by_key in by_metric.items():
            note = by_key[keys[0]].get("note") if keys else None
            if note:
                notes.append(f"- {m}: n/a, {note}")
                continue
            rows.append([m] + [f"{fmt_num(i['S1'], 3)} ± {fmt_num(i['S1_conf'], 2)}, "
                               f"{fmt_num(i['ST'], 3)} ± {fmt_num(i['ST_conf'], 2)}"
                               for i in by_key.values()])
        lines += [f"#### {p}", ""]
        if rows:
            lines += markdown_table(["metric", *(f"`{k}`" for k in keys)], rows)
        if notes:
            lines += [*notes, ""]
    return lines


def render_report(summary: Mapping[str, Any]) -> str:
    """``report.md``'s text from the ensemble's summary (``summary.json``:
    ``spec``, ``statistics``, ``figures``, ``runs_file``, ``wall_s``, ``status``)."""
    stats = restore_nan(summary["statistics"])
    o = stats["overall"]
    lines = ["# Ensemble report", ""]
    head = [f"- status: {summary['status']}"] if summary.get("status") else []
    head += [f"- runs: {o['runs']} ({o['complete']} complete, {o['diverged']} diverged, "
            f"{o['failed']} failed) over {o['samples']} samples",
            f"- the runs' wall time: {fmt_num(o['wall_s_total'])} s in all, "
            f"{fmt_num(o['wall_s_mean'])} s per run"]
    if summary.get("wall_s") is not None:
        head.append(f"- the ensemble's wall time: {fmt_num(summary['wall_s'])} s")
    if summary.get("runs_file"):
        head.append(f"- one row per run: [`{summary['runs_file']}`]({summary['runs_file']})")
    s = stats["settings"]
    head.append(f"- confidence intervals: {100 * s['confidence']:g} %, bootstrap of the mean "
                f"({s['bootstrap_method']} up to {s['bca_max_values']} values, percentile "
                f"above; {s['n_resamples']} resamples, seed {s['seed']})")
    lines += [*head, ""]
    if summary.get("spec"):
        lines += _spec_section(summary["spec"])
    figures = dict(summary.get("figures", {}))
    for sc in stats["groups"]:
        lines += [f"## Scenario {sc}", ""]
        lines += _groups_section(stats, sc) + _paired_section(stats, sc) + _sobol_section(stats, sc)
        mine = [f"{kind}_{_slug(sc)}" for kind in FIGURE_KINDS if f"{kind}_{_slug(sc)}" in figures]
        if mine:
            lines += ["### Figures", "", *(f"![{n}]({figures.pop(n)})" for n in mine), ""]
    if figures:  # figures of other names (drawn by the caller)
        lines += ["## Other figures", "", *(f"![{n}]({f})" for n, f in figures.items()), ""]
    return "\n".join(lines).rstrip("\n") + "\n"


def write_report(path: str | Path, summary: Mapping[str, Any]) -> None:
    """Write :func:`render_report` to ``path`` (``report.md``) atomically:
    to ``path.tmp`` first, renamed when complete."""
    path = Path(path)
    text = render_report(summary)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
