"""``quadcosim compare``'s robustness over disturbance seeds: the claim as a statistic.

The paper's Table 5 is one disturbance profile. :func:`seed_ensemble` runs
every preset of ``[compare] presets`` (and ``pd``, the baseline) in the
``disturbed`` scenario over seeds 0 .. N-1 (``simulation.seed``, from which
the disturbance's phases and noise are drawn) as an ensemble
(:mod:`cosim.ensemble`), and gives per preset the paired improvement over
``pd`` with its bootstrap confidence interval, the Wilcoxon signed-rank
p-value, and the share of seeds in which the paper's claim holds, with its
Wilson interval. Its folder is ``seeds/`` in compare's, as ``quadcosim ensemble`` writes
one (``runs.parquet``, ``report.md``, ``summary.json``, the figures). Its chunks
run on threads of compare's own process (``run_ensemble(threads=True)``), not
on a Dask cluster: the same rows, without a second set of processes.

When ``[compare] scenarios`` has ``estimated``, a second ensemble runs
``fuzzy`` and ``pd`` (the claim's two presets) in it over seeds 0 ..
min(N, :data:`ESTIMATED_SEEDS`) - 1, in ``seeds_estimated/``: the seed draws
the sensors' noise as well as the disturbance (``[sensors] seed = -1``), and
a run there costs about 2.3 times a ``disturbed`` one.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..config import Config
from .memory import release_memory

__all__ = ["seed_ensemble", "format_seeds", "seeds_markdown", "SCENARIO", "FOLDER",
           "ESTIMATED", "ESTIMATED_SEEDS"]

#: The scenario whose seeds are drawn (the paper's disturbed runs).
SCENARIO = "disturbed"
#: compare's sub-folder of the seeds' ensemble.
FOLDER = "seeds"
#: The scenario on the estimator whose seeds are drawn too, when compare runs it.
ESTIMATED = "estimated"
#: Most seeds of the ``estimated`` ensemble: a run there costs about 2.3 times
#: a ``disturbed`` one, and at 50 seeds the claim's Wilson interval at a share
#: of 1 is [92.9 %, 100 %], the improvement's bootstrap CI about 0.8 points wide.
ESTIMATED_SEEDS = 50
AXES = ("rmse_x", "rmse_y", "rmse_z")


def seed_ensemble(cfg: Config, seeds: int, fmu_path: str | Path, out_dir: Path,
                  workers: int | None = None, engine: str = "auto",
                  figures: bool = True) -> dict[str, Any]:
    """Run the seeds' ensemble into ``out_dir`` (an ensemble's folder,
    :mod:`cosim.ensemble.store`), and the ``estimated`` one beside it
    (``out_dir`` with ``_estimated`` appended) when ``[compare] scenarios``
    has ``estimated``.

    ``workers`` threads run the chunks (default: one per core).

    Returns compare's ``summary["seeds"]``: ``seeds``, ``scenario``,
    ``folder``, ``baseline``, ``wall_s`` (both ensembles), and per preset
    ``presets[name]``: ``improvement_pct[axis]`` {``mean``, ``ci_low``,
    ``ci_high``, ``wilcoxon_p``}, ``claim_share``, ``claim_ci``,
    ``claim_held``, ``claim_samples``, ``divergence_rate``; with
    ``estimated``, ``estimated`` is the same section of that ensemble
    (``fuzzy`` against ``pd``).
    """
    presets = list(cfg["compare"]["presets"])
    if "pd" not in presets:
        presets.append("pd")
    section = _ensemble(cfg, SCENARIO, seeds, presets, fmu_path, out_dir, workers, engine,
                        figures)
    if ESTIMATED in cfg["compare"]["scenarios"] and "fuzzy" in presets:
        release_memory()  # the first ensemble's heap, before the second one's runs
        folder = out_dir.with_name(out_dir.name + "_" + ESTIMATED)
        section[ESTIMATED] = _ensemble(cfg, ESTIMATED, min(seeds, ESTIMATED_SEEDS),
                                       ["fuzzy", "pd"], fmu_path, folder, workers, engine,
                                       figures)
        section["wall_s"] += section[ESTIMATED]["wall_s"]
    return section


def _ensemble(cfg: Config, scenario: str, seeds: int, presets: list[str],
              fmu_path: str | Path, out_dir: Path, workers: int | None, engine: str,
              figures: bool) -> dict[str, Any]:
    """One scenario's ensemble over ``seeds`` seeds and its section."""
    from ..ensemble.runner import run_ensemble
    from ..ensemble.spec import spec_from_dict
    data = cfg.to_dict()
    data["ensemble"] = {"runs": seeds, "presets": presets, "scenarios": [scenario],
                        "chunk_size": max(1, min(25, math.ceil(seeds / 4))),
                        "vary": {"simulation.seed": "per_run"}}
    result = run_ensemble(spec_from_dict(data, cfg.source), out=out_dir, workers=workers,
                          fmu_path=fmu_path, engine=engine, figures=figures, threads=True)
    stats = result.statistics
    section: dict[str, Any] = {"seeds": seeds, "scenario": scenario, "folder": out_dir.name,
                               "baseline": "pd", "wall_s": result.summary["wall_s"],
                               "presets": {}}
    groups = stats["groups"][scenario]
    for p, q in stats["paired"].get(scenario, {}).items():
        section["presets"][p] = {
            "improvement_pct": {a[-1]: {"mean": q[a]["improvement_pct"], "ci_low": q[a]["ci_low"],
                                        "ci_high": q[a]["ci_high"],
                                        "wilcoxon_p": q[a]["wilcoxon_p"]} for a in AXES},
            "claim_share": q["claim_share"], "claim_ci": list(q["claim_ci"]),
            "claim_held": q["claim_held"], "claim_samples": q["claim_samples"],
            "divergence_rate": groups[p]["divergence_rate"]}
    return section


def _rows(section: dict[str, Any]) -> list[list[str]]:
    from ..ensemble.statistics import fmt_pct
    rows = []
    for p, e in section["presets"].items():
        cells = [p]
        for a in "xy":
            i = e["improvement_pct"][a]
            cells.append(f"{fmt_pct(i['mean'])} [{fmt_pct(i['ci_low'])}, {fmt_pct(i['ci_high'])}]")
        lo, hi = e["claim_ci"]
        cells.append(f"{e['claim_held']}/{e['claim_samples']} "
                     f"[{100 * lo:.0f}, {100 * hi:.0f} %]")
        cells.append(f"{100 * e['divergence_rate']:.1f}")
        rows.append(cells)
    return rows


HEADER = ["preset", "x vs pd % [95 % CI]", "y vs pd % [95 % CI]", "claim holds [95 % CI]",
          "diverged %"]


def format_seeds(section: dict[str, Any]) -> str:
    """The seeds' table for the terminal (and the ``estimated`` one's after it)."""
    from ..ensemble.statistics import text_table
    lines = [f"Over {section['seeds']} disturbance seeds ({section['scenario']}, paired "
             "by seed; positive: lower RMSE than pd):", *text_table(HEADER, _rows(section))]
    e = section.get(ESTIMATED)
    if e:
        lines += ["", f"Over {e['seeds']} seeds of the sensors' noise and the disturbance "
                  f"({e['scenario']}: on the EKF's estimate, paired by seed):",
                  *text_table(HEADER, _rows(e))]
    return "\n".join(lines)


def seeds_markdown(section: dict[str, Any]) -> list[str]:
    """The report's section on the seeds."""
    from ..ensemble.report import markdown_table
    lines = ["", f"## Robustness: {section['seeds']} disturbance seeds", "",
             f"Every preset in `{section['scenario']}` with `simulation.seed` = 0 .. "
             f"{section['seeds'] - 1} (the disturbance's phases and noise), paired with `pd` "
             "seed by seed: the mean improvement of the RMSE with its bootstrap 95 % CI, and the "
             "seeds in which the paper's claim (x and y >= 40 % lower, z not > 10 % higher) "
             f"holds, with its Wilson 95 % interval. Details: [{section['folder']}/report.md]"
             f"({section['folder']}/report.md).", ""]
    lines += markdown_table(HEADER, _rows(section))
    e = section.get(ESTIMATED)
    if e:
        lines += ["", f"### On the estimator: {e['seeds']} seeds of `{e['scenario']}`", "",
                  f"`fuzzy` and `pd` on the EKF's estimate with `simulation.seed` = 0 .. "
                  f"{e['seeds'] - 1} (the sensors' noise and the disturbance), as above. "
                  f"Details: [{e['folder']}/report.md]({e['folder']}/report.md).", ""]
        lines += markdown_table(HEADER, _rows(e))
    return lines
