"""The report page of each command's output folder, read from what the
command wrote there: ``summary.json``, the run files, an ensemble's
``runs.parquet``, a tuning's ensembles.

:func:`write_report_html` is the one call a command makes, at the end, on
its (still temporary) output folder.
"""
from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any, Callable

from ..ensemble.statistics import restore_nan
from . import figures, studies, tables
from .html import Page
from .recorded import load_run
from .traces import MAX_POINTS

__all__ = ["write_report_html", "KINDS", "REPORT"]

#: the outputs that get a report, by command
KINDS = ("run", "compare", "ensemble", "tune")
#: the report's file name in the output folder
REPORT = "report.html"


def _json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: not found (the report reads the command's summary)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a JSON summary ({exc})") from None


def _about(summary: dict[str, Any]) -> str:
    v = summary.get("versions", {})
    return ", ".join(f"{k} {v[k]}" for k in ("python", "numpy", "fmpy") if k in v)


def _files(page: Page, folder: Path) -> None:
    """Links to what the folder holds (the data files keep every row)."""
    page.section("Files")
    items = []
    for p in sorted(folder.iterdir()):
        if p.name.startswith(".") or p.name == REPORT or p.name.endswith(".tmp"):
            continue
        name = p.name + ("/" if p.is_dir() else "")
        size = "" if p.is_dir() else f" ({p.stat().st_size / 1e6:.2f} MB)"
        items.append(f'<li><a href="{html.escape(name)}">{html.escape(name)}</a>{size}</li>')
    page.html(f"<ul>{''.join(items)}</ul>")
    page.text("The figures draw at most each bin's extremes of a long trace, as float32; the "
              "run files keep every recorded row in full precision.", "note")


def _settings(page: Page, title: str, data: Any) -> None:
    page.section(title)
    page.html(f"<details><summary>show</summary><pre>"
              f"{html.escape(json.dumps(data, indent=2))}</pre></details>")


def _run_figures(page: Page, folder: Path, runs: dict[str, Any], scenario: str,
                 max_points: int, main_only: bool) -> None:
    """The figures of one scenario's runs (``runs``: preset -> its summary)."""
    drawn = {p: load_run(folder, p, scenario, e["status"], max_points) for p, e in runs.items()}
    chosen = [p for p in figures.MAIN if p in drawn] if main_only else None
    for fig in (figures.trajectory_3d(drawn, scenario), figures.errors(drawn, scenario),
                figures.gains(drawn, scenario), figures.inputs(drawn, scenario, chosen or None),
                figures.rotors(drawn, scenario, chosen or None)):
        if fig is not None:  # None: its signals were not recorded
            page.figure(fig)


def _run_page(folder: Path, summary: dict[str, Any], max_points: int) -> Page:
    (scenario, runs), = summary["results"].items()
    (preset, entry), = runs.items()
    page = Page(f"quadcosim run: {preset} in {scenario}",
                f"{entry['status']}, engine {summary.get('engine')}; {_about(summary)}")
    page.section("Results")
    page.html(tables.run_table(summary["results"]))
    if "error" in summary:
        page.text(f"The run stopped early: {summary['error']['message']}")
    page.section("Figures")
    _run_figures(page, folder, runs, scenario, max_points, main_only=False)
    _files(page, folder)
    _settings(page, "Configuration", summary.get("config"))
    return page


def _compare_page(folder: Path, summary: dict[str, Any], max_points: int) -> Page:
    rob = summary.get("robustness")
    groups = [*summary["results"].values(), *(rob["scenarios"].values() if rob else ())]
    page = Page("quadcosim compare: the paper's experiment",
                f"{summary['status']}, {sum(map(len, groups))} runs in "
                f"{summary['wall_time']:.1f} s; {_about(summary)}")
    page.section("RMSE next to the paper's Tables 4 and 5")
    page.html(tables.rmse_table(summary))
    if rob:
        page.section("Robustness: an unknown load")
        for s, t in zip(rob["scenarios"], tables.robustness_tables(rob)):
            runs = rob["scenarios"][s]
            page.html(t)
            drawn = {p: load_run(folder, p, s, e["status"], max_points) for p, e in runs.items()}
            changes = [c["time"] for c in next(iter(runs.values()))["altitude"]["changes"]]
            fig = figures.altitude_error(drawn, s, rob["altitude_tolerance"], changes)
            if fig is not None:
                page.figure(fig)
    seeds = summary.get("seeds")
    if seeds:
        page.section(f"Robustness: {seeds['seeds']} disturbance seeds")
        page.html(tables.seeds_table(seeds))
        _ensemble_sections(page, folder / seeds["folder"], level=3)
    for s, runs in summary["results"].items():
        page.section(f"Scenario {s}")
        _run_figures(page, folder, runs, s, max_points, main_only=True)
    _files(page, folder)
    _settings(page, "Configuration", summary.get("config"))
    return page


def _ensemble_sections(page: Page, folder: Path, level: int = 2) -> None:
    """An ensemble's tables and figures, per scenario."""
    import pyarrow.parquet as pq

    from ..ensemble.runner import columns_of
    summary = _json(folder / "summary.json")
    stats = restore_nan(summary["statistics"])
    cols = columns_of(pq.read_table(folder / summary["runs_file"]))
    o, st = stats["overall"], stats["settings"]
    page.text(f"{o['runs']} runs ({o['complete']} complete, {o['diverged']} diverged, "
              f"{o['failed']} failed) of {o['samples']} sample points, {st['sampling']} "
              f"sampling, {o['wall_s_total']:.1f} s of runs; the runs in "
              f"{folder.name}/{summary['runs_file']}.")
    varied = list(st["varied"])
    for sc, groups in stats["groups"].items():
        page.section(f"{folder.name}: {sc}" if level > 2 else f"Scenario {sc}", level)
        page.html(tables.group_table(groups, sc, st["confidence"]))
        if stats["paired"].get(sc):
            page.html(tables.paired_table(stats["paired"][sc], sc, st["baseline"]))
        page.figure(studies.distributions(cols, sc))
        if varied:
            page.figure(studies.versus_keys(cols, varied, sc))
        sobol = stats.get("sobol", {}).get(sc)
        if sobol:
            page.html(tables.sobol_table(sobol, varied, sc))
            page.figure(studies.sensitivities(sobol, varied, sc))


def _ensemble_page(folder: Path, summary: dict[str, Any], max_points: int) -> Page:
    page = Page("quadcosim ensemble", f"{summary['status']}, {summary['wall_s']:.1f} s; "
                                      f"{_about(summary)}")
    _ensemble_sections(page, folder)
    _files(page, folder)
    _settings(page, "Ensemble spec", summary["spec"])
    return page


def _tune_page(folder: Path, summary: dict[str, Any], max_points: int) -> Page:
    page = Page("quadcosim tune: the structures tuned on equal terms",
                f"{summary['status']}, {summary['wall_s']:.1f} s; {_about(summary)}")
    page.section("Tuned and published parameters, training and held-out sets")
    page.html(tables.tuning_table(summary))
    if summary["pairs"]:
        page.html(tables.pairs_table(summary))
    page.section("History")
    page.figure(studies.history(summary["structures"]))
    page.section("Parameters")
    for name, s in summary["structures"].items():
        page.html(tables.parameters_table(name, s))
    for name in summary["ensembles"]:
        page.section(f"Ensemble {name}")
        _ensemble_sections(page, folder / name, level=3)
    _files(page, folder)
    _settings(page, "Tune spec", summary["spec"])
    return page


_PAGES: dict[str, Callable[[Path, dict[str, Any], int], Page]] = {
    "run": _run_page, "compare": _compare_page, "ensemble": _ensemble_page, "tune": _tune_page}


def write_report_html(folder: str | Path, kind: str, max_points: int = MAX_POINTS) -> Path:
    """Write ``folder/report.html``: the tables and interactive figures of a
    command's output folder, one self-contained page (plotly.js embedded
    once; it opens offline).

    Parameters
    ----------
    folder : str or Path
        The output folder of ``quadcosim run``, ``compare``, ``ensemble`` or
        ``tune``, as the command wrote it (its ``summary.json`` first).
    kind : {"run", "compare", "ensemble", "tune"}
        The command that wrote it.
    max_points : int
        Most points of one drawn trace (:mod:`cosim.report.traces`).

    Returns
    -------
    Path
        The page written (under a temporary name first, then renamed).

    Raises
    ------
    ValueError
        An unknown ``kind``; a summary or run file missing or unreadable
        (naming the file).
    """
    if kind not in KINDS:
        raise ValueError(f"kind {kind!r} is not one of {', '.join(KINDS)}")
    folder = Path(folder)
    page = _PAGES[kind](folder, _json(folder / "summary.json"), max_points)
    return page.write(folder / REPORT)
