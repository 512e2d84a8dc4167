"""The paper's comparison: its Tables 4 and 5, the runs of every preset in
every scenario, the summary of ``summary.json`` and its robustness rows.

:func:`run_comparison` runs ``[compare] presets`` in the scenarios of
``[compare] scenarios`` and ``[compare] robustness`` (in parallel: threads of
this process for the compiled engine, whose loop releases the GIL; worker
processes for the Python master); :func:`comparison_summary` is ``summary.json`` of the main
scenarios (the RMSE next to the paper's, the claim, :mod:`.claim`) and
:func:`robustness_summary` its ``robustness``, the altitude figures of every
preset under an unknown load.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..config import Config
from ..checks import fingerprint
from ..results import run_summary, save_run, versions
from ..diagram import POLICY_INNER
from ..schema import POLICY_DESCRIPTION, POLICY_KEY, policy_presets
from .claim import claim, improvement

__all__ = ["PAPER", "DESCRIPTIONS", "run_comparison", "all_scenarios", "default_jobs",
           "overall_status", "comparison_summary", "load_changes", "robustness_summary",
           "option_scenarios"]

# The paper's Tables 4 (ideal) and 5 (disturbed), RMSE in metres.
PAPER = {
    "ideal": {"pd": {"x": 0.7147, "y": 0.6936, "z": 0.0453},
              "fuzzy": {"x": 0.3527, "y": 0.3724, "z": 0.0410}},
    "disturbed": {"pd": {"x": 0.6722, "y": 0.8239, "z": 0.0460},
                  "fuzzy": {"x": 0.3557, "y": 0.3656, "z": 0.0410}},
}

DESCRIPTIONS = {
    "fuzzy": "Fuzzy-PD-SMC-HSMC (eq. 5 error-rate derivative, yaw rotation eq. 6)",
    "pd": "PD-SMC-HSMC as [3] published it (kp 0.1, kd 0.15, derivative on velocity, world frame)",
    "pd_error_rate": "ablation: the baseline gains with the derivative on the error rate",
    "fixed_mid": "ablation: fixed Kp 1.05, Kd 0.55 with the fuzzy preset's derivative form",
    "fuzzy_velocity": "ablation: the fuzzy scheduler with the derivative on the velocity",
    "fuzzy_adaptive": "NOT FROM THE PAPER: fuzzy's position loop with the adaptive thrust law "
                      "(HSMC with an online mass estimate)",
    "pd_adaptive": "NOT FROM THE PAPER: pd's position loop with the adaptive thrust law",
}


def default_jobs() -> int:
    """Worker processes when none are asked for: the number of CPUs, at most 4."""
    return min(4, os.cpu_count() or 1)


def _one(cfg: Config, preset: str, scenario: str, fmu_path: str, out_dir: str | None,
         engine: str = "auto", record_every: int = 1, fmt: str = "parquet"):
    """One run in a worker: its figures over every step, then its rows kept
    (every ``record_every``-th) and written to ``out_dir`` (None: not written)."""
    from ..metrics import summarize
    from ..simulation import simulate
    r = simulate(cfg, preset, scenario, fmu_path=fmu_path, engine=engine)
    if scenario in cfg["compare"]["robustness"]:  # the robustness table's, from every row
        r.meta["altitude"] = _altitude(cfg, scenario, r)
    if record_every > 1:  # the figures from every row, then the rows kept
        r.summary = summarize(r, cfg["simulation"]["max_position_error"])
        r.data = np.ascontiguousarray(r.data[::record_every])
        r.meta["record_every"] = record_every
    if out_dir is not None:  # written by the worker: formatting a CSV is slow
        r.meta["file"] = save_run(out_dir, r, f"{preset}-{scenario}", cfg, fmt).name
    return preset, scenario, r


def run_comparison(cfg: Config, fmu_path: str | Path, jobs: int | None = None,
                   log=None, out_dir: str | Path | None = None,
                   engine: str = "auto", record_every: int = 1, fmt: str = "parquet",
                   initializer: Callable[[], None] | None = None) -> dict[str, dict[str, Any]]:
    """Run every (scenario, preset) of the configuration; ``results[scenario][preset]``.

    Parameters
    ----------
    cfg : the configuration (``[compare]``: presets, scenarios, robustness;
        ``[output] signals``: the columns of the files)
    fmu_path : the plant FMU
    jobs : runs at once (default :func:`default_jobs`; 1 runs them one by
        one here): threads of this process, or worker processes with
        ``engine="python"``
    log : called with one line per finished run
    out_dir : each run's signals file is written there by the worker that
        ran it (its name is then in ``result.meta["file"]``)
    engine : as in :func:`cosim.simulate`
    record_every : keep every k-th row (k >= 1) in the results and their
        files; every figure (``result.metrics()``, and the altitude figures
        of a robustness scenario in ``result.meta["altitude"]``) is over
        every step
    fmt : the files' format, ``"parquet"`` or ``"csv"``
    initializer : called first in each worker process (the command's signal
        handling; threads need none: the command's handler is in this process)
    """
    out_dir = None if out_dir is None else str(out_dir)
    scenarios = all_scenarios(cfg)
    pairs = [(s, p) for s in scenarios for p in cfg["compare"]["presets"]]
    jobs = jobs or default_jobs()
    jobs = max(1, min(jobs, len(pairs)))
    results: dict[str, dict[str, Any]] = {s: {} for s in scenarios}
    t0 = time.perf_counter()

    def done(i: int, preset: str, scenario: str, r) -> None:
        results[scenario][preset] = r
        if log is not None:
            log(f"[{i}/{len(pairs)}] {preset}/{scenario} {r.status} "
                f"({time.perf_counter() - t0:.1f} s)")

    # Build each preset's blocks once here: the fuzzy lookup tables are cached
    # per process: threads share them, forked workers inherit them, none rebuilds.
    from ..scenario import controller_blocks
    policies = policy_presets(cfg["presets"])
    for p in cfg["compare"]["presets"]:
        controller_blocks(cfg, POLICY_INNER if p in policies else p)
    task = (str(fmu_path), out_dir, engine, record_every, fmt)
    if jobs == 1:
        for i, (s, p) in enumerate(pairs, start=1):
            done(i, *_one(cfg, p, s, *task))
    elif engine != "python":
        _in_threads(jobs, [(cfg, p, s, *task) for s, p in pairs], done)
    else:
        _in_processes(jobs, [(cfg, p, s, *task) for s, p in pairs], done, initializer)
    # keep the configured order
    return {s: {p: results[s][p] for p in cfg["compare"]["presets"]} for s in results}


def _in_threads(jobs: int, tasks: list[tuple], done: Callable) -> None:
    """:func:`_one` of each task on ``jobs`` threads, ``done(i, ...)`` in order;
    on the way out the runs not started are cancelled, those running end."""
    pool = ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="quadcosim-run")
    try:
        pending = [pool.submit(_one, *t) for t in tasks]
        for i, f in enumerate(pending, start=1):
            done(i, *f.result())
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _in_processes(jobs: int, tasks: list[tuple], done: Callable,
                  initializer: Callable[[], None] | None) -> None:
    """:func:`_one` of each task in ``jobs`` worker processes, ``done(i, ...)``
    in order (the Python master holds the GIL: threads would take turns)."""
    # A multiprocessing pool, which (unlike concurrent.futures) can end its
    # workers at once when the parent is interrupted; the command's
    # initializer has the workers ignore SIGINT themselves.
    pool = multiprocessing.get_context().Pool(jobs, initializer=_worker_start,
                                             initargs=(initializer,))
    try:
        pending = [pool.apply_async(_one, t) for t in tasks]
        for i, f in enumerate(pending, start=1):
            done(i, *f.get())
    except Exception:  # a run raised: the others end first (terminate() can hang then)
        pool.close()
        raise
    except BaseException:  # interrupted: the workers end at once
        pool.terminate()
        raise
    else:
        pool.close()
    finally:
        pool.join()


def _worker_start(initializer: Callable[[], None] | None) -> None:
    """A pool worker's start: SIGTERM's default action, so that ``terminate()``
    ends it whatever Python handler it inherited or was given (one that does
    not end it leaves the pool's ``join`` waiting: a suite run once hung there,
    a worker waiting on the pool's queue lock); then ``initializer``."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if initializer is not None:
        initializer()


def all_scenarios(cfg: Config) -> list[str]:
    """The scenarios a comparison runs: ``[compare] scenarios``, then those of
    ``[compare] robustness`` not among them."""
    main = list(cfg["compare"]["scenarios"])
    return main + [s for s in cfg["compare"]["robustness"] if s not in main]


def overall_status(results) -> str:
    """``complete`` when every run is; else ``partial`` if one stopped early,
    else ``diverged``."""
    statuses = [r.status for runs in results.values() for r in runs.values()]
    return ("complete" if all(s == "complete" for s in statuses)
            else "partial" if "partial" in statuses else "diverged")


def _statuses(results) -> dict[str, dict[str, str]]:
    return {s: {p: r.status for p, r in runs.items()} for s, runs in results.items()}


def _rmse_table(results) -> dict[str, dict[str, dict[str, float]]]:
    return {s: {p: r.rmse() for p, r in runs.items()} for s, runs in results.items()}


def _run_entry(r, files: dict[str, str] | None, scenario: str, preset: str) -> dict[str, Any]:
    """A run's summary in ``summary.json``, with its signals file from
    ``files["scenario/preset"]`` (``file``)."""
    entry = run_summary(r)
    if files:
        entry["file"] = files.get(f"{scenario}/{preset}")
    return entry


def comparison_summary(cfg: Config, results, fmu_path, files: dict[str, str] | None = None,
                       figures: dict[str, str] | None = None, wall: float | None = None) -> dict:
    """``summary.json`` of the main scenarios' ``results[scenario][preset]``:
    each run's summary (with its file from ``files["scenario/preset"]``), the
    improvement of fuzzy over pd (%), the claim, the paper's tables and our
    ratio to them, the ``figures`` (key -> file name), ``wall`` (s)."""
    rm = _rmse_table(results)
    summary: dict[str, Any] = {
        "command": "compare",
        "status": overall_status(results),
        "results": {},
        "improvement_percent": {},
        "claim": claim({s: r for s, r in rm.items() if s in PAPER}, _statuses(results)),
        "paper": {"tables": {"ideal": "Table 4", "disturbed": "Table 5"}, "rmse": PAPER,
                  "improvement_percent": {
                      s: {a: improvement(PAPER[s]["pd"][a], PAPER[s]["fuzzy"][a]) for a in "xyz"}
                      for s in PAPER}},
        "ratio_to_paper": {},
        "presets": {p: DESCRIPTIONS.get(p) or POLICY_DESCRIPTION.format(
            file=Path(cfg["presets"][p][POLICY_KEY]).name) for p in cfg["compare"]["presets"]},
        "engine": sorted({r.meta.get("engine") for runs in results.values()
                          for r in runs.values()}),
        "fmu": str(fmu_path),
        "wall_time": wall,
        "versions": versions(),
        "figures": figures or {},
        "config": cfg.to_dict(),
        "config_sha256": fingerprint(cfg.data),
    }
    for s, runs in results.items():
        summary["results"][s] = {p: _run_entry(r, files, s, p) for p, r in runs.items()}
        if "fuzzy" in rm[s] and "pd" in rm[s]:
            summary["improvement_percent"][s] = {
                a: improvement(rm[s]["pd"][a], rm[s]["fuzzy"][a]) for a in "xyz"}
        if s in PAPER:
            summary["ratio_to_paper"][s] = {
                p: {a: rm[s][p][a] / PAPER[s][p][a] for a in "xyz"}
                for p in ("pd", "fuzzy") if p in rm[s]}
    return summary


# --------------------------------------------------------------------------
# The robustness rows: every preset under an unknown load (issue 13)
# --------------------------------------------------------------------------

def load_changes(cfg: Config, scenario: str) -> list[float]:
    """When the load changes in ``scenario`` (s): the payload schedule's
    times in a scenario with a payload (``payload``); none otherwise
    (``mismatch`` is off from the start)."""
    return list(cfg["payload"]["times"]) if cfg["scenarios"][scenario]["payload"] else []


def _altitude(cfg: Config, scenario: str, r) -> dict[str, Any]:
    """The altitude figures of a run of a robustness scenario, from its rows
    (:func:`cosim.metrics.altitude_figures`)."""
    from ..metrics import altitude_figures
    cmp_ = cfg["compare"]
    return altitude_figures(r, cmp_["settle_time"], cmp_["altitude_tolerance"],
                            load_changes(cfg, scenario))


def robustness_summary(cfg: Config, results, files: dict[str, str] | None = None,
                       altitude: dict[str, dict] | None = None) -> dict:
    """``summary.json``'s ``robustness``: per scenario and preset the run's
    summary and its altitude figures: ``altitude["scenario/preset"]`` (those
    of :func:`run_comparison`, over every step), else from the run's rows."""
    cmp_ = cfg["compare"]
    out: dict[str, Any] = {"altitude_tolerance": cmp_["altitude_tolerance"],
                           "settle_time": cmp_["settle_time"], "scenarios": {}}
    for s, runs in results.items():
        out["scenarios"][s] = {}
        for p, r in runs.items():
            entry = _run_entry(r, files, s, p)
            entry["altitude"] = altitude[f"{s}/{p}"] if altitude else _altitude(cfg, s, r)
            out["scenarios"][s][p] = entry
    return out


def option_scenarios(cfg: Config) -> list[str]:
    """The compared scenarios whose plant has a rotor lag or Newton-Euler dynamics."""
    from ..scenario import plant_parameters
    out = []
    for s in all_scenarios(cfg):
        p = plant_parameters(cfg, s)
        if p.get("tau_motor", 0.0) > 0.0 or p.get("newton_euler", 0.0):
            out.append(s)
    return out
