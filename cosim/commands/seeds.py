"""``quadcosim compare``'s robustness over disturbance seeds: the claim as a statistic.

The paper's Table 5 is one disturbance profile. :func:`seed_ensemble` runs
every preset of ``[compare] presets`` (and ``pd``, the baseline) in the
``disturbed`` scenario over seeds 0 .. N-1 (``simulation.seed``, from which
the disturbance's phases and noise are drawn) as an ensemble
(:mod:`cosim.ensemble`), and gives per preset the paired improvement over
``pd`` with its bootstrap confidence interval, the Wilcoxon signed-rank
p-value, and the share of seeds in which the paper's claim holds, with its
Wilson interval. Its outputs go to ``seeds/`` in compare's folder (the
ensemble's ``runs.parquet``, ``report.md``, ``summary.json``, figures).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..config import Config

__all__ = ["seed_ensemble", "format_seeds", "seeds_markdown", "SCENARIO", "FOLDER"]

#: The scenario whose seeds are drawn (the paper's disturbed runs).
SCENARIO = "disturbed"
#: compare's sub-folder of the seeds' ensemble.
FOLDER = "seeds"
AXES = ("rmse_x", "rmse_y", "rmse_z")


def seed_ensemble(cfg: Config, seeds: int, fmu_path: str | Path, out_dir: Path,
                  workers: int | None = None, engine: str = "auto",
                  figures: bool = True) -> dict[str, Any]:
    """Run the seeds' ensemble and write it into ``out_dir`` (made here).

    Returns compare's ``summary["seeds"]``: ``seeds``, ``scenario``,
    ``folder``, ``baseline``, and per preset ``presets[name]``:
    ``improvement_pct[axis]`` {``mean``, ``ci_low``, ``ci_high``,
    ``wilcoxon_p``}, ``claim_share``, ``claim_ci``, ``claim_held``,
    ``claim_samples``, ``divergence_rate``.
    """
    from ..ensemble.report import ensemble_figures, write_report
    from ..ensemble.runner import columns_of, run_ensemble
    from ..ensemble.spec import spec_from_dict
    from ..results import write_json
    import pyarrow.parquet as pq
    presets = list(cfg["compare"]["presets"])
    if "pd" not in presets:
        presets.append("pd")
    data = cfg.to_dict()
    data["ensemble"] = {"runs": seeds, "presets": presets, "scenarios": [SCENARIO],
                        "chunk_size": max(1, min(25, math.ceil(seeds / 4))),
                        "vary": {"simulation.seed": "per_run"}}
    spec = spec_from_dict(data, cfg.source)
    result = run_ensemble(spec, workers=workers, fmu_path=fmu_path, engine=engine)
    out_dir.mkdir(parents=True, exist_ok=True)
    pq.write_table(result.table, out_dir / "runs.parquet")
    summary = dict(result.summary)
    summary["figures"] = (ensemble_figures(columns_of(result.table), spec.varied, out_dir,
                                           result.statistics) if figures else {})
    write_json(out_dir / "summary.json", summary)
    write_report(out_dir / "report.md", summary)
    stats = result.statistics
    section: dict[str, Any] = {"seeds": seeds, "scenario": SCENARIO, "folder": out_dir.name,
                               "baseline": "pd", "wall_s": summary["wall_s"], "presets": {}}
    groups = stats["groups"][SCENARIO]
    for p, q in stats["paired"].get(SCENARIO, {}).items():
        section["presets"][p] = {
            "improvement_pct": {a[-1]: {"mean": q[a]["improvement_pct"], "ci_low": q[a]["ci_low"],
                                        "ci_high": q[a]["ci_high"],
                                        "wilcoxon_p": q[a]["wilcoxon_p"]} for a in AXES},
            "claim_share": q["claim_share"], "claim_ci": list(q["claim_ci"]),
            "claim_held": q["claim_held"], "claim_samples": q["claim_samples"],
            "divergence_rate": groups[p]["divergence_rate"]}
    return section


def _pct(v: float) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:+.1f}"


def _rows(section: dict[str, Any]) -> list[list[str]]:
    rows = []
    for p, e in section["presets"].items():
        cells = [p]
        for a in "xy":
            i = e["improvement_pct"][a]
            cells.append(f"{_pct(i['mean'])} [{_pct(i['ci_low'])}, {_pct(i['ci_high'])}]")
        lo, hi = e["claim_ci"]
        cells.append(f"{e['claim_held']}/{e['claim_samples']} "
                     f"[{100 * lo:.0f}, {100 * hi:.0f} %]")
        cells.append(f"{100 * e['divergence_rate']:.1f}")
        rows.append(cells)
    return rows


HEADER = ["preset", "x vs pd % [95 % CI]", "y vs pd % [95 % CI]", "claim holds [95 % CI]",
          "diverged %"]


def format_seeds(section: dict[str, Any]) -> str:
    """The seeds' table for the terminal."""
    rows = _rows(section)
    widths = [max(len(r[i]) for r in [HEADER, *rows]) for i in range(len(HEADER))]
    line = lambda r: "  ".join(c.ljust(w) if i == 0 else c.rjust(w)  # noqa: E731
                               for i, (c, w) in enumerate(zip(r, widths)))
    return "\n".join([f"Over {section['seeds']} disturbance seeds ({section['scenario']}, paired "
                      "by seed; positive: lower RMSE than pd):", line(HEADER),
                      "  ".join("-" * w for w in widths), *map(line, rows)])


def seeds_markdown(section: dict[str, Any]) -> list[str]:
    """The report's section on the seeds."""
    lines = ["", f"## Robustness: {section['seeds']} disturbance seeds", "",
             f"Every preset in `{section['scenario']}` with `simulation.seed` = 0 .. "
             f"{section['seeds'] - 1} (the disturbance's phases and noise), paired with `pd` "
             "seed by seed: the mean improvement of the RMSE with its bootstrap 95 % CI, and the "
             "seeds in which the paper's claim (x and y >= 40 % lower, z not > 10 % higher) "
             f"holds, with its Wilson 95 % interval. Details: [{section['folder']}/report.md]"
             f"({section['folder']}/report.md).", "",
             "| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in _rows(section)]
    return lines
