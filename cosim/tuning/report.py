"""What a tuning writes: ``best.toml``, ``summary.json``, ``report.md``, ``history.png``.

The table (:func:`comparison_rows`) has one row per structure, parameters
(``published``, ``tuned``) and set (``train``, ``test``): the objective,
the x and y RMSE with the bootstrap 95 % confidence interval of their mean
(:mod:`cosim.ensemble.statistics`), the roll/pitch chattering and the runs
that did not complete. The pairs (:func:`tuned_pairs`) compare every two
tuned structures on the held-out test set, run by run (the same sample
points): the mean improvement of the x and y RMSE with its confidence
interval and the Wilcoxon signed-rank p-value.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from ..ensemble.report import markdown_table
from ..ensemble.runner import columns_of
from ..ensemble.statistics import ensemble_statistics, text_table
from ..results import save_figure, versions, write_json, write_toml
from .spec import TuneSpec
from .study import finished_trials, objective, public_url

__all__ = ["write_outputs", "comparison_rows", "tuned_pairs", "format_tables", "OBJECTIVE"]

OBJECTIVE = ("mean over the runs of (rmse_x + rmse_y) / 2 + chattering_weight * "
             "(chattering_U2 + chattering_U3) / 2; a run that does not complete counts "
             "divergence_penalty")


def _mean_ci(group: dict[str, Any], metric: str) -> dict[str, float]:
    m = group["metrics"][metric]
    return {"mean": m["mean"], "ci_low": m["ci_low"], "ci_high": m["ci_high"]}


def comparison_rows(spec: TuneSpec, ensembles: dict) -> list[dict[str, Any]]:
    """Per structure, parameters and set: the figures of the table."""
    rows = []
    for s in spec.structures:
        for name in ("train", "test"):
            for which in ("published", "tuned"):
                result = ensembles[name, which]
                cols = columns_of(result.table)
                mine = cols["preset"] == s.preset
                group = result.statistics["groups"][spec.scenario][s.preset]
                value = objective({k: v[mine] for k, v in cols.items()},
                                  spec.chattering_weight, spec.divergence_penalty)
                rows.append({"structure": s.name, "preset": s.preset, "parameters": which,
                             "set": name, "objective": value["objective"],
                             "rmse_x": _mean_ci(group, "rmse_x"),
                             "rmse_y": _mean_ci(group, "rmse_y"),
                             "chattering": value["chattering"],
                             "not_complete": value["not_complete"], "runs": value["runs"]})
    return rows


def tuned_pairs(spec: TuneSpec, ensembles: dict) -> list[dict[str, Any]]:
    """Every two tuned structures on the test set: how much lower the first's
    x and y RMSE are than the second's (%, paired by sample point)."""
    result = ensembles["test", "tuned"]
    cols = columns_of(result.table)
    out = []
    structures = list(spec.structures)
    for j, b in enumerate(structures):
        stats = None
        for a in structures[j + 1:]:
            if stats is None:
                stats = ensemble_statistics(cols, result.spec.varied, baseline=b.preset)
            paired = stats["paired"][spec.scenario][a.preset]
            out.append({"structure": a.name, "against": b.name,
                        **{m: {k: paired[m][k] for k in ("improvement_pct", "ci_low",
                                                        "ci_high", "wilcoxon_p", "pairs")}
                           for m in ("rmse_x", "rmse_y")}})
    return out


def _structure_summary(spec: TuneSpec, s, study) -> dict[str, Any]:
    import optuna
    trials = study.get_trials(deepcopy=False)
    complete = finished_trials(study)
    best = study.best_trial
    first = complete[0] if complete and complete[0].params == s.start() else None
    return {"preset": s.preset, "description": s.description,
            "sampler": "CMA-ES" if s.continuous else "TPE (multivariate)",
            "study": study.study_name, "budget": spec.budget, "trials": len(complete),
            "failed": sum(t.state == optuna.trial.TrialState.FAIL for t in trials),
            "parameters": {p.name: {"low": p.low, "high": p.high, "log": p.log,
                                    "choices": p.choices, "published": p.start}
                           for p in s.parameters},
            "best": {"trial": best.number, "objective": best.value, **best.user_attrs,
                     "params": dict(best.params)},
            "published_objective": first.value if first is not None else None,
            "history": [[t.number, t.value] for t in complete]}


def _fmt(v: float, digits: int = 4) -> str:
    return "-" if v is None or v != v else f"{v:.{digits}g}"


def _with_ci(d: dict[str, float]) -> str:
    return f"{_fmt(d['mean'])} [{_fmt(d['ci_low'])}, {_fmt(d['ci_high'])}]"


def _table(summary: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    header = ["structure", "parameters", "set", "objective (m)", "x RMSE (m) [95 % CI]",
              "y RMSE (m) [95 % CI]", "chattering (N*m/s)", "not complete"]
    rows = [[r["structure"], r["parameters"], r["set"], _fmt(r["objective"]),
             _with_ci(r["rmse_x"]), _with_ci(r["rmse_y"]), _fmt(r["chattering"], 3),
             f"{r['not_complete']}/{r['runs']}"] for r in summary["table"]]
    return header, rows


def _pairs(summary: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    header = ["tuned", "against tuned", "x RMSE lower by (%) [95 % CI]", "p",
              "y RMSE lower by (%) [95 % CI]", "p"]
    rows = []
    for p in summary["pairs"]:
        row = [p["structure"], p["against"]]
        for m in ("rmse_x", "rmse_y"):
            d = p[m]
            row += [f"{_fmt(d['improvement_pct'], 3)} [{_fmt(d['ci_low'], 3)}, "
                    f"{_fmt(d['ci_high'], 3)}]", _fmt(d["wilcoxon_p"], 2)]
        rows.append(row)
    return header, rows


def format_tables(summary: dict[str, Any]) -> str:
    """The table and the pairs as text (what ``quadcosim tune`` prints)."""
    lines = [f"objective: {OBJECTIVE}", ""]
    lines += text_table(*_table(summary))
    if summary["pairs"]:
        lines += ["", f"tuned against tuned, held-out test set "
                      f"({summary['spec']['test']['runs']} sample points, paired):"]
        lines += text_table(*_pairs(summary))
    return "\n".join(lines)


def _history_figure(out: Path, summary: dict[str, Any]) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for name, s in summary["structures"].items():
        h = np.array(s["history"], dtype=float).reshape(-1, 2)
        k = np.arange(1, len(h) + 1)
        ax1.plot(k, h[:, 1], ".", alpha=0.5, label=name)
        ax2.plot(k, np.minimum.accumulate(h[:, 1]), label=name)
    for ax, title in ((ax1, "every trial"), (ax2, "best so far")):
        ax.set_yscale("log")
        ax.set_xlabel("finished trial")
        ax.set_ylabel("training objective (m)")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    name = save_figure(fig, out / "history.png", dpi=110)
    plt.close(fig)
    return name


def _report(summary: dict[str, Any]) -> str:
    spec = summary["spec"]
    lines = ["# Tuning on equal terms", "",
             f"Structures {', '.join(spec['structures'])}, each {spec['budget']} trials, "
             f"scenario `{spec['scenario']}`. Objective (minimised): {OBJECTIVE} "
             f"(chattering_weight = {spec['chattering_weight']:g} m per N*m/s, "
             f"divergence_penalty = {spec['divergence_penalty']:g} m).", "",
             f"Training set: {spec['train']['runs']} sample points "
             f"({spec['train']['sampling']}); held-out test set: {spec['test']['runs']} "
             f"({spec['test']['sampling']}). Varied on training: "
             + ", ".join(f"`{k}`" for k in spec["train"]["vary"]) + "; on test: "
             + ", ".join(f"`{k}`" for k in spec["test"]["vary"]) + ".", "",
             "## Training and held-out test, published and tuned", ""]
    lines += markdown_table(*_table(summary))
    if summary["pairs"]:
        lines += ["", "## Tuned against tuned (held-out test set, paired by sample point)", ""]
        lines += markdown_table(*_pairs(summary))
    lines += ["", "## The studies", ""]
    for name, s in summary["structures"].items():
        b = s["best"]
        lines += [f"### {name} (preset `{s['preset']}`)", "", s["description"] + ".", "",
                  f"{s['trials']} complete trials ({s['failed']} failed), sampler "
                  f"{s['sampler']}, study `{s['study']}`. Best: trial {b['trial']}, objective "
                  f"{_fmt(b['objective'])} m (published: {_fmt(s['published_objective'])} m).",
                  ""]
        lines += markdown_table(["parameter", "published", "tuned", "bounds"],
                                [[k, _fmt(p["published"]) if p["choices"] is None
                                  else p["published"],
                                  _fmt(b["params"][k]) if p["choices"] is None
                                  else b["params"][k],
                                  f"[{_fmt(p['low'])}, {_fmt(p['high'])}]"
                                  + (" log" if p["log"] else "") if p["choices"] is None
                                  else "choice"]
                                 for k, p in s["parameters"].items()])
        lines.append("")
    if summary["figures"]:
        lines += ["![history](history.png)", ""]
    lines += ["`best.toml` holds the tuned parameters of every structure on the base "
              "configuration: `quadcosim run`, `compare` and `ensemble` accept it with "
              "`--config`.", ""]
    return "\n".join(lines)


def write_outputs(out: Path, spec: TuneSpec, studies: dict, best: dict, ensembles: dict,
                  storage: str, study: str, wall_s: float, figures: bool) -> dict[str, Any]:
    """Write ``best.toml``, ``summary.json``, ``report.md`` and the figure; return the summary."""
    header = (f"quadcosim tune: the tuned parameters of {', '.join(best)} (report.md),\n"
              f"on the base configuration of {spec.source or 'the defaults'}.")
    write_toml(out / "best.toml", spec.tuned_tables(best), header)
    summary: dict[str, Any] = {
        "status": "complete", "spec": spec.describe(), "objective": OBJECTIVE,
        "storage": public_url(storage), "study": study,
        "structures": {s.name: _structure_summary(spec, s, studies[s.name])
                       for s in spec.structures},
        "table": comparison_rows(spec, ensembles), "pairs": tuned_pairs(spec, ensembles),
        "ensembles": {f"{n}-{w}": str(r.path) for (n, w), r in ensembles.items()},
        "best_toml": "best.toml", "figures": {}, "wall_s": wall_s, "versions": versions()}
    if figures:
        summary["figures"]["history"] = _history_figure(out, summary)
    write_json(out / "summary.json", summary)
    (out / "report.md.tmp").write_text(_report(summary), encoding="utf-8")
    (out / "report.md.tmp").replace(out / "report.md")
    return summary
