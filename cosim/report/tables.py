"""The report's tables as HTML, from the summaries the commands write: a
run's figures, compare's RMSE table next to the paper's with the claim, the
robustness and seed tables, an ensemble's statistics and a tuning's table.
The cells are formatted as in the terminal's tables."""
from __future__ import annotations

import html
import math
from typing import Any, Mapping

from ..ensemble.statistics import MAIN_METRICS, fmt_num, fmt_pct
from ..experiment.claim import claim_verdict

__all__ = ["table", "run_table", "rmse_table", "robustness_tables", "seeds_table",
           "group_table", "paired_table", "sobol_table", "tuning_table", "pairs_table",
           "parameters_table"]


def table(header: list[str], rows: list[list[Any]], caption: str | None = None,
          text_columns: int = 2) -> str:
    """An HTML table, every cell escaped: the first ``text_columns`` columns
    text, the others right-aligned numbers."""
    esc = lambda v: html.escape(str(v))  # noqa: E731
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f'<td class="{"t" if i < text_columns else "n"}">{esc(c)}</td>'
                                    for i, c in enumerate(r)) + "</tr>" for r in rows)
    cap = f"<caption>{esc(caption)}</caption>" if caption else ""
    return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _named(preset: str, status: str) -> str:
    """The preset, marked when its run did not complete."""
    return preset if status == "complete" else f"{preset} ({status})"


def _f(v: float | None, fmt: str = ".4f") -> str:
    return "n/a" if v is None or not math.isfinite(v) else format(v, fmt)


def run_table(results: Mapping[str, Mapping[str, Any]]) -> str:
    """One row per run: status, RMSE and largest error per axis (m), the share
    of steps with a saturated rotor, the rows recorded and the simulated time."""
    header = ["scenario", "preset", "status", "RMSE x", "RMSE y", "RMSE z", "max |e_x|",
              "max |e_y|", "max |e_z|", "saturated %", "rows", "simulated (s)"]
    rows = []
    for s, runs in results.items():
        for p, e in runs.items():
            worst = e.get("max_abs_error", {})
            sat = e.get("saturated_fraction")
            rows.append([s, p, e["status"], *(_f(e["rmse"][a]) for a in "xyz"),
                         *(_f(worst.get(a)) for a in "xyz"),
                         "n/a" if sat is None else f"{100 * sat:.1f}", e["rows"],
                         f"{e['simulated_time']:g}"])
    return table(header, rows, "RMSE and largest error per axis (m)")


def rmse_table(summary: Mapping[str, Any]) -> str:
    """compare's RMSE table (m) next to the paper's Tables 4 and 5, the
    improvement of fuzzy over pd (%) and the claim's verdict."""
    paper = summary["paper"]
    rows = []
    for s, runs in summary["results"].items():
        for p, e in runs.items():
            theirs = paper["rmse"].get(s, {}).get(p)
            rows.append([s, _named(p, e["status"]), *(_f(e["rmse"][a]) for a in "xyz"),
                         *((_f(theirs[a]) for a in "xyz") if theirs else ("",) * 3)])
        imp = summary["improvement_percent"].get(s)
        if imp:
            theirs = paper["improvement_percent"].get(s)
            rows.append([s, "improvement fuzzy vs pd (%)", *(_f(imp[a], ".1f") for a in "xyz"),
                         *((_f(theirs[a], ".1f") for a in "xyz") if theirs else ("",) * 3)])
    c = summary["claim"]
    return table(["scenario", "preset", "x (m)", "y (m)", "z (m)", "paper x", "paper y",
                  "paper z"], rows, f"claim ({c['criterion']}): {claim_verdict(c)}")


def _seconds(v: float) -> str:
    return "never" if v is None or not math.isfinite(v) else f"{v:.2f} s"


def robustness_tables(rob: Mapping[str, Any]) -> list[str]:
    """The altitude error of every preset, one table per robustness scenario."""
    settle, tol = rob["settle_time"], rob["altitude_tolerance"]
    out = []
    for s, runs in rob["scenarios"].items():
        changes = next(iter(runs.values()))["altitude"]["changes"] if runs else []
        head = ["scenario", "preset", "z RMSE (m)", f"max abs(e_z) from {settle:g} s (m)"]
        for c in changes:
            head += [f"peak after {c['time']:g} s (m)", f"back within {tol:g} m after"]
        rows = []
        for p, e in runs.items():
            a = e["altitude"]
            cells = [s, _named(p, e["status"]), _f(a["rmse_z"]), _f(a["max_abs_z_after"])]
            for c in a["changes"]:
                cells += [_f(c["peak"]), _seconds(c["recovery_s"])]
            rows.append(cells)
        out.append(table(head, rows, f"altitude error e_z = z_ref - z, {s}"))
    return out


def _ci(d: Mapping[str, float], key: str = "mean") -> str:
    return f"{fmt_pct(d[key])} [{fmt_pct(d['ci_low'])}, {fmt_pct(d['ci_high'])}]"


def seeds_table(section: Mapping[str, Any]) -> str:
    """compare's disturbance seeds: each preset's improvement over pd (%) with
    its 95 % CI, the seeds where the claim holds with its Wilson interval."""
    rows = []
    for p, e in section["presets"].items():
        lo, hi = (math.nan if v is None else 100 * v for v in e["claim_ci"])  # None: JSON's NaN
        rows.append([p, _ci(e["improvement_pct"]["x"]), _ci(e["improvement_pct"]["y"]),
                     _ci(e["improvement_pct"]["z"]),
                     f"{e['claim_held']}/{e['claim_samples']} [{lo:.0f}, {hi:.0f} %]",
                     f"{100 * e['divergence_rate']:.1f}"])
    return table(["preset", "x vs pd % [95 % CI]", "y vs pd % [95 % CI]",
                  "z vs pd % [95 % CI]", "claim holds [95 % CI]", "diverged %"], rows,
                 f"over {section['seeds']} disturbance seeds ({section['scenario']}, paired by "
                 "seed; positive: lower RMSE than pd)", text_columns=1)


def _mean_ci(m: Mapping[str, float]) -> str:
    return f"{fmt_num(m['mean'])} [{fmt_num(m['ci_low'])}, {fmt_num(m['ci_high'])}]"


def group_table(groups: Mapping[str, Any], scenario: str, confidence: float) -> str:
    """Per preset: runs, divergence and failure rates (%), mean [CI] of the main metrics."""
    rows = [[p, g["runs"], f"{100 * g['divergence_rate']:.1f}", f"{100 * g['failure_rate']:.1f}",
             *(_mean_ci(g["metrics"][m]) for m in MAIN_METRICS)] for p, g in groups.items()]
    return table(["preset", "runs", "diverged %", "failed %", *MAIN_METRICS], rows,
                 f"{scenario}: means [{100 * confidence:g} % CI] over the complete runs",
                 text_columns=1)


def paired_table(paired: Mapping[str, Any], scenario: str, baseline: str) -> str:
    """Per preset: the improvement over the baseline (%) [CI] of the RMSE per
    axis, paired by sample, and the share of samples where the claim holds."""
    rows = []
    for p, q in paired.items():
        lo, hi = q["claim_ci"]
        rows.append([p, q["claim_samples"],
                     *(_ci(q[m], "improvement_pct") for m in ("rmse_x", "rmse_y", "rmse_z")),
                     f"{q['claim_held']}/{q['claim_samples']} = {100 * q['claim_share']:.0f} % "
                     f"[{100 * lo:.3g}, {100 * hi:.3g}]"])
    return table(["preset", "pairs", "rmse_x %", "rmse_y %", "rmse_z %", "claim held"], rows,
                 f"{scenario}: improvement over {baseline} (%, paired by sample)", text_columns=1)


def sobol_table(sobol: Mapping[str, Any], varied: list[str], scenario: str) -> str:
    """S1 / ST of each varied key on each main metric, per preset."""
    rows = [[p, m, *(f"{fmt_num(d[k]['S1'], 2)} / {fmt_num(d[k]['ST'], 2)}" for k in varied)]
            for p, by in sobol.items() for m, d in by.items() if m in MAIN_METRICS]
    return table(["preset", "metric", *varied], rows, f"{scenario}: Sobol indices S1 / ST")


def tuning_table(summary: Mapping[str, Any]) -> str:
    """Per structure, parameters and set: the objective, the x and y RMSE [CI],
    the chattering and the runs that did not complete."""
    rows = [[r["structure"], r["parameters"], r["set"], fmt_num(r["objective"]),
             _mean_ci(r["rmse_x"]), _mean_ci(r["rmse_y"]), fmt_num(r["chattering"], 3),
             f"{r['not_complete']}/{r['runs']}"] for r in summary["table"]]
    return table(["structure", "parameters", "set", "objective (m)", "x RMSE (m) [95 % CI]",
                  "y RMSE (m) [95 % CI]", "chattering (N*m/s)", "not complete"], rows,
                 summary["objective"])


def pairs_table(summary: Mapping[str, Any]) -> str:
    """Every two tuned structures on the held-out test set, paired by sample."""
    rows = [[p["structure"], p["against"],
             *(f"{_ci(p[m], 'improvement_pct')} (p = {fmt_num(p[m]['wilcoxon_p'], 2)})"
               for m in ("rmse_x", "rmse_y"))] for p in summary["pairs"]]
    return table(["tuned", "against tuned", "x RMSE lower by (%) [95 % CI]",
                  "y RMSE lower by (%) [95 % CI]"], rows,
                 "tuned against tuned, held-out test set")


def parameters_table(name: str, s: Mapping[str, Any]) -> str:
    """A structure's parameters: bounds, the published and the tuned values."""
    best = s["best"]["params"]
    rows = [[name, k, "log" if d["log"] else "linear",
             " / ".join(map(str, d["choices"])) if d["choices"] else
             f"[{fmt_num(d['low'])}, {fmt_num(d['high'])}]",
             fmt_num(d["published"]) if isinstance(d["published"], float) else d["published"],
             fmt_num(best[k]) if isinstance(best.get(k), float) else best.get(k, "")]
            for k, d in s["parameters"].items()]
    return table(["structure", "parameter", "scale", "range", "published", "tuned"], rows,
                 f"{name}: {s['description']} ({s['sampler']}, {s['trials']} trials, best "
                 f"trial {s['best']['trial']})")
