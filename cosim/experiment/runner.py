"""The whole experiment into one folder: :func:`run_experiment`.

The runs of :func:`cosim.experiment.comparison.run_comparison` (one
signals file each, Parquet or CSV, every ``[compare] record_every``-th row),
the figures (:mod:`cosim.experiment.figures`), ``summary.json`` with
the robustness rows, the ensemble of disturbance seeds in ``seeds/``
(:mod:`cosim.experiment.seeds`), the linearisation reports
(:func:`cosim.analysis.report.linearization_report`) and ``report.md``
(:mod:`cosim.experiment.report`): what ``quadcosim compare`` writes.

The figures and the linearisation are drawn in a forked child process
while this one runs the seeds' ensemble (:class:`_Beside`): the ensemble's
threads spend most of their time in the compiled loop, and Matplotlib's
text layout would otherwise take the GIL and a core from them, one after
the other. That child draws the figures in a process of its own
(:class:`_Forked`) and runs the linearisation once it has ended, so that
what Matplotlib kept is handed back before the linearisation allocates.
"""
from __future__ import annotations

import gc
import multiprocessing
import time
from pathlib import Path
from typing import Any, Callable

from ..config import Config
from ..results import write_json
from .comparison import (all_scenarios, comparison_summary, default_jobs, load_changes,
                         option_scenarios, overall_status, robustness_summary, run_comparison)
from .memory import release_memory
from .report import write_report
from .seeds import FOLDER, seed_ensemble

__all__ = ["run_experiment"]


def _release_rows(*groups) -> None:
    """Each run's recorded rows (``results[scenario][preset].data``) replaced
    by none of them: its file keeps them. Forked, the child that draws the
    figures shares the parent's rows until either lets them go; once the
    parent has, they are the child's alone, so it drops each scenario's once
    its figures are drawn (about 105 MB in all for the default experiment)."""
    for results in groups:
        for runs in results.values():
            for r in runs.values():
                r.data = r.data[:0].copy()


def _drawn_signals(results) -> dict[str, dict[str, Any]]:
    """Each run with only the columns the figures read (``figures.SIGNALS``):
    what the child inherits and holds alone once this process has let the
    runs go (about 45 of their 105 MB in the default experiment)."""
    from ..results.runs import kept_signals
    from .figures import SIGNALS
    return {s: {p: kept_signals(r, list(SIGNALS)) for p, r in runs.items()}
            for s, runs in results.items()}


def _drawn_scenario(runs) -> None:
    """A scenario whose figures are drawn: its runs' rows let go, their memory
    handed back."""
    _release_rows({"": runs})
    release_memory()


def _figures(cfg: Config, main_runs, robust_runs, out: Path) -> dict[str, str]:
    """The figures of the main and the robustness scenarios: key -> file name
    (each main scenario's rows released once its figures are drawn)."""
    from .figures import compare_figures, robustness_figures
    figures = compare_figures(main_runs, out, drawn=_drawn_scenario)
    figures.update(robustness_figures(
        robust_runs, out, cfg["compare"]["altitude_tolerance"],
        {sc: load_changes(cfg, sc) for sc in robust_runs}))
    return figures


def _linearization(cfg: Config, out: Path, fmu_path, summary: dict[str, Any],
                   plots: bool) -> None:
    """The linearisation reports in ``out`` (with their figures if ``plots``),
    linked from ``summary``: of the paper's plant, and of each compared
    scenario with a rotor lag or Newton-Euler dynamics."""
    from ..analysis.report import linearization_report
    report = linearization_report(cfg, out / "linearization", fmu_path=fmu_path, plots=plots)
    summary["linearization"] = str(report.relative_to(out))
    for s in option_scenarios(cfg):  # their plant too: rotor lag, Newton-Euler
        release_memory()  # the last analysis's arrays, before the next one's
        report = linearization_report(cfg, out / f"linearization_{s}", fmu_path=fmu_path,
                                      scenario=s, plots=plots)
        summary.setdefault("linearization_scenarios", {})[s] = str(report.relative_to(out))


def _drawn(cfg: Config, main_runs, robust_runs, out: Path, fmu_path, figures: bool,
           linearize: bool, initializer: Callable[[], None] | None
           ) -> tuple[dict[str, str], dict[str, Any]]:
    """The child of :class:`_Beside`: the figures (key -> file name) and the
    linearisation's entries of the summary. The figures are drawn in a
    process of their own (:class:`_Forked`), which hands all it allocated
    back when it ends, so that the linearisation starts from this process's
    state at the fork, not beside what Matplotlib kept."""
    if initializer is not None:
        initializer()
    figs: dict[str, str] = {}
    if figures:
        apart = _Forked(_figures, (cfg, main_runs, robust_runs, out), "the figures")
        try:
            _release_rows(main_runs, robust_runs)  # the figures' process holds them now
            release_memory()
            figs = apart.result()
        finally:
            apart.close()
    _release_rows(main_runs, robust_runs)
    entries: dict[str, Any] = {}
    if linearize:
        _linearization(cfg, out, fmu_path, entries, figures)
    return figs, entries


def _call(send, function: Callable[..., Any], args: tuple, parent: int) -> None:
    """The body of a :class:`_Forked` process: ``function(*args)`` sent as
    ``("done", value)``, or ``("failed", exception)``. The process ends with
    the one that started it (``parent``, Linux's ``PR_SET_PDEATHSIG``), so
    that a child killed while it waits leaves none of its own drawing."""
    from ..fmi.isolation import die_with_parent
    die_with_parent(parent)
    try:
        send.send(("done", function(*args)))
    except Exception as exc:  # noqa: BLE001 - the parent raises it
        try:
            send.send(("failed", exc))
        except Exception:  # noqa: BLE001 - an exception that does not pickle: its text
            send.send(("failed", RuntimeError(f"{type(exc).__name__}: {exc}")))


def _preload(figures: bool, linearize: bool) -> None:
    """Import here, before the fork, what the child imports (Matplotlib,
    python-control and the scipy.stats and scipy.signal it imports, about
    60 MB): their pages are then shared, not the child's own; this process
    imports most of them for the seeds' statistics and figures anyway."""
    import importlib
    if figures:
        importlib.import_module("cosim.experiment.figures")
    if linearize:
        importlib.import_module("control")


class _Forked:
    """``function(*args)`` in a forked child process, started at
    construction (what it reads is inherited, not copied); :meth:`result`
    waits for its value, :meth:`close` ends it (at once if it is still
    working: the command was interrupted or the other work failed).
    ``what``: what it makes, for the error of a child that ends without a
    result; ``daemon``: ended by multiprocessing when this process exits
    (a daemonic process may not start one of its own)."""

    #: how long a child that has sent its result is given to exit by itself (s)
    EXIT_WAIT = 30.0
    #: how long a child still drawing is given to end on SIGTERM before SIGKILL (s)
    TERM_WAIT = 5.0

    def __init__(self, function: Callable[..., Any], args: tuple, what: str,
                 daemon: bool = True) -> None:
        import os
        context = multiprocessing.get_context("fork")
        self._what = what
        self._receive, send = context.Pipe(duplex=False)
        self._child = context.Process(target=_call, args=(send, function, args, os.getpid()),
                                      daemon=daemon, name="quadcosim-figures")
        self._start()
        send.close()

    def _start(self) -> None:
        self._child.start()

    def result(self) -> Any:
        """The function's value; what it raised is raised here."""
        try:
            kind, value = self._receive.recv()
        except EOFError:  # ended without a word: killed, or a crash in a library
            self._child.join()
            raise RuntimeError(f"the process drawing {self._what} ended without a result "
                               f"(exit status {self._child.exitcode})") from None
        self._child.join(self.EXIT_WAIT)
        if kind == "failed":
            raise value
        return value

    def close(self) -> None:
        self._receive.close()
        if self._child.is_alive():
            self._child.terminate()  # (a SIGTERM handler it inherited may defer it)
            self._child.join(self.TERM_WAIT)
            if self._child.is_alive():
                self._child.kill()
        self._child.join()


class _Beside(_Forked):
    """:func:`_drawn` in a forked child process beside this one's seeds'
    ensemble: :meth:`result` is ``(figures, entries)``."""

    def __init__(self, cfg: Config, main_runs, robust_runs, out: Path, fmu_path,
                 figures: bool, linearize: bool,
                 initializer: Callable[[], None] | None) -> None:
        _preload(figures, linearize)
        super().__init__(_drawn, (cfg, main_runs, robust_runs, out, fmu_path, figures,
                                  linearize, initializer), "the figures and the linearisation",
                         daemon=False)  # it starts the figures' own

    def _start(self) -> None:
        # the objects of this process out of the collector's reach, in both
        # processes until the child is done: a collection (of either) would
        # otherwise write to (and so copy) every page holding one
        gc.freeze()
        try:
            self._child.start()
        except BaseException:
            gc.unfreeze()
            raise

    def close(self) -> None:
        gc.unfreeze()
        super().close()


def run_experiment(cfg: Config, fmu_path: str | Path, out: Path, *, jobs: int | None = None,
                   engine: str = "auto", fmt: str = "parquet", seeds: int = 0,
                   figures: bool = True,
                   linearize: bool = True, log: Callable[[str], None] | None = None,
                   stage: Callable[[str], None] | None = None,
                   initializer: Callable[[], None] | None = None) -> tuple[dict, dict[str, Any]]:
    """Run the paper's experiment of ``cfg`` and write its files into ``out``.

    Parameters
    ----------
    cfg : the configuration (``[compare]``: presets, scenarios, robustness)
    fmu_path : the plant FMU
    out : the folder to write into (it exists)
    jobs : worker processes of the runs and of the seeds' ensemble (default
        :func:`cosim.experiment.comparison.default_jobs`)
    engine : as in :func:`cosim.simulate`
    fmt : the runs' signals files, ``"parquet"`` or ``"csv"`` (their rows:
        every ``[compare] record_every``-th; the figures of the tables over
        every step)
    seeds : disturbance seeds of the ensemble in ``seeds/`` (0: none)
    figures : write the figures
    linearize : write the linearisation reports (``linearization/``; their
        figures too when ``figures``)
    log : called with one line per finished run
    stage : called with what is being done now (for an interruption's message)
    initializer : called first in each worker process of the runs

    Returns
    -------
    results, summary
        ``results[scenario][preset]`` (every run's
        :class:`~cosim.recorder.SimulationResult`, its status, error and
        figures; its rows are released once the figures and the summary are
        made: its file keeps them) and the content of ``summary.json``.
    """
    stage = stage or (lambda text: None)
    t0 = time.perf_counter()
    stage(f"running {len(cfg['compare']['presets']) * len(all_scenarios(cfg))} runs")
    results = run_comparison(cfg, fmu_path, jobs=jobs, log=log, out_dir=out, engine=engine,
                             record_every=cfg["compare"]["record_every"], fmt=fmt,
                             initializer=initializer)
    release_memory()  # the full-rate rows of the runs, kept every k-th
    wall = time.perf_counter() - t0
    files = {f"{s}/{p}": r.meta.pop("file") for s, runs in results.items()
             for p, r in runs.items()}
    main_runs = {s: results[s] for s in cfg["compare"]["scenarios"]}
    robust_runs = {s: results[s] for s in cfg["compare"]["robustness"]}
    altitude = {f"{s}/{p}": r.meta.pop("altitude") for s, runs in robust_runs.items()
                for p, r in runs.items()}
    summary = comparison_summary(cfg, main_runs, fmu_path, files, None, wall)
    if robust_runs:
        summary["robustness"] = robustness_summary(cfg, robust_runs, files, altitude)
        summary["status"] = overall_status(results)
    drawn = _drawn_signals(results) if figures else {s: {} for s in results}
    _release_rows(results)  # summed up; before the fork, so that the child holds none
    release_memory()
    side = (_Beside(cfg, {s: drawn[s] for s in main_runs}, {s: drawn[s] for s in robust_runs},
                    out, fmu_path, figures, linearize, initializer)
            if figures or linearize else None)
    _release_rows(drawn)  # drawn by the child
    release_memory()
    try:
        if seeds:
            stage(f"running the ensemble of {seeds} disturbance seeds")
            summary["seeds"] = seed_ensemble(cfg, seeds, fmu_path, out / FOLDER,
                                             workers=jobs or default_jobs(), engine=engine,
                                             figures=figures)
            release_memory()
        if side is not None:
            stage("writing the figures and the linearisation report")
            figs, entries = side.result()
            summary["figures"].update(figs)
            summary.update(entries)
    finally:
        if side is not None:
            side.close()
    write_json(out / "summary.json", summary)
    write_report(out / "report.md", summary)
    return results, summary
