"""The suite of ``quadcosim bench``: the project against the peers a user would pick instead.

:func:`measure` runs it and returns the report (structure in
benchmarks/README.md), :func:`render` prints the report as a table; the
command (arguments, the report file, exit statuses) is
:mod:`cosim.commands.bench`.

The work: the 30 s spiral, preset ``fuzzy``, ideal scenario, 1 ms steps
(30 000 steps, four fuzzy evaluations a step). The contenders, each computing
that closed loop: the project's engines ``project`` (``benchmarks/project.py``:
``cosim.simulate`` with the Python master on the FMU) and ``compiled``
(``benchmarks/compiled.py``: the compiled engine), chosen by ``--engine``
(default both), and the peers ``c_loop``, ``numpy_loop``, ``numpy_loop_table``
and ``python_control`` (``benchmarks/peers``).

Procedure, in one process: every contender is set up (timed as ``setup_s``)
and run once as a warm-up, whose positions give its RMSE; then ``N`` rounds,
each running every contender once (the order rotated each round), so a
peer's time and the project's time of the same round form a pair measured
under the same machine load: ``ratios.<peer>`` is the median of the pairs'
peer / project ratios, ``ratios_compiled.<peer>`` the same against the
compiled engine. A peer whose RMSE (x, y, z) differs from the project's by
more than 1e-3 m voids its comparison (``rmse_matches`` false, exit status 1).
Then the project's time split, ``simulate_many`` of 100 summary runs, the
fuzzy evaluators' per-call costs, and each contender's peak memory, measured
in a fresh interpreter per contender (and for the compiled engine's summary
runs of 30 s and 300 s), the wall time of one ``quadcosim run`` in a fresh
process and where it goes (``benchmarks/single_run.py``), and the ensembles'
figures (``benchmarks/ensemble.py``: ``--ensemble-runs`` runs end to end, the
scaling from 1 to 2 workers, the workers' memory), and the tuning's (``benchmarks/tuning.py``: ``--tune-trials``
trials of each of ``pd`` and ``fuzzy``).
"""
from __future__ import annotations

import datetime as _dt
import math
import os
import platform
import statistics
import time
from typing import Any

import numpy as np

from benchmarks.contenders import ENGINES, PEERS, contender_module

SCHEMA = "quadcosim-bench/1"
STEP = 1e-3
#: a peer's RMSE must be within this of the project's on each axis (m)
RMSE_TOLERANCE = 1e-3
#: the horizon (s) the targets are set for: the paper's run
TARGET_STOP_TIME = 30.0
#: bounds of the work: python_control takes about 40 s a 30 s run here, so
#: 100 rounds of 300 s would take about 4 days
MAX_REPEAT = 100
MAX_STOP_TIME = 300.0
#: (key, description, limit, sense); checked on the report, printed, never asserted
TARGETS = (
    ("project_wall", "project run <= 0.3 s", 0.3, "max"),
    ("ratio_numpy_loop", "numpy_loop / project >= 4", 4.0, "min"),
    ("ratio_python_control", "python_control / project >= 20", 20.0, "min"),
    ("project_memory", "project peak memory <= 120 MB", 120.0, "max"),
    ("run_command_wall", "quadcosim run --no-plots, a fresh process <= 0.8 s", 0.8, "max"),
    ("run_command_vs_import", "quadcosim run / python -c \"import numpy, fmpy\" <= 4", 4.0,
     "max"),
    ("help_wall", "quadcosim --help <= 0.3 s", 0.3, "max"),
    ("compiled_vs_c_loop", "compiled / c_loop <= 2", 2.0, "max"),
    ("compiled_speedup", "project / compiled >= 8", 8.0, "min"),
    ("many_vs_c_loop", "simulate_many per run-step / c_loop per step <= 2", 2.0, "max"),
    ("summary_memory_growth", "summary run peak memory, 300 s minus 30 s <= 5 MB", 5.0, "max"),
    ("ensemble_wall", "1000 ensemble runs end to end on 2 workers, warm cache <= 20 s", 20.0,
     "max"),
    ("ensemble_efficiency", "ensemble parallel efficiency, 2 workers against 1 >= 0.8", 0.8,
     "min"),
    ("ensemble_worker_memory", "ensemble worker peak memory <= 300 MB", 300.0, "max"),
    ("tune_trial", "one tuning trial of 20 runs, slowest structure <= 1 s", 1.0, "max"),
    ("tune_study", "200 trials of one structure, slowest <= 300 s", 300.0, "max"),
    ("gym_steps_1024", "Gymnasium vector env, N = 1024, >= 1 M environment steps/s", 1e6,
     "min"),
    ("gym_vs_plain", "vector env N = 1024 / plain Gymnasium env over fmpy >= 100", 100.0, "min"),
)
#: the ensembles' figures: runs of ``quadcosim ensemble`` (``--ensemble-runs``)
ENSEMBLE_RUNS = 1000
MAX_ENSEMBLE_RUNS = 100_000
#: the tuning's figures: trials of each structure (``--tune-trials``)
TUNE_TRIALS = 200
MAX_TUNE_TRIALS = 10_000
#: the Gymnasium environments' figures: environment steps of each contender a round
#: (``benchmarks/gym/steps.py``, ``--gym-steps``)
GYM_STEPS = 1_000_000
MAX_GYM_STEPS = 100_000_000
#: simulate_many's work in the report: summary runs of the disturbed scenario
MANY_RUNS = 100
#: the longer horizon of the summary-run memory figure (s)
LONG_STOP_TIME = 300.0


def rmse(run: dict[str, np.ndarray]) -> dict[str, float]:
    """Root mean square of ``ref - position`` over all rows, per axis (m)."""
    return {a: float(math.sqrt(np.mean((run[f"{a}_ref"] - run[a]) ** 2))) for a in "xyz"}


def _stats(walls: list[float], n_steps: int) -> dict[str, Any]:
    med = statistics.median(walls)
    return {"wall_s": med, "wall_s_min": min(walls), "wall_s_max": max(walls),
            "wall_s_all": walls, "us_per_step": med / n_steps * 1e6}


def _check_rmse(peer: dict[str, np.ndarray], project: dict[str, np.ndarray]) -> dict[str, Any]:
    a, b = rmse(peer), rmse(project)
    diff = {k: abs(a[k] - b[k]) for k in a}
    same_rows = len(peer["time"]) == len(project["time"]) and np.allclose(
        peer["time"], project["time"], rtol=0, atol=1e-9)
    out: dict[str, Any] = {
        "rmse": a, "rmse_diff": diff,
        "rmse_matches": bool(same_rows and max(diff.values()) <= RMSE_TOLERANCE),
    }
    if same_rows:
        out["max_position_diff_m"] = float(max(np.max(np.abs(peer[k] - project[k])) for k in "xyz"))
    else:
        out["problem"] = (f"{len(peer['time'])} rows at other times than the project's "
                          f"{len(project['time'])}")
    return out


def _targets(report: dict[str, Any]) -> list[dict[str, Any]]:
    proj, comp = report.get("project"), report.get("compiled")
    values = {}
    if proj:
        values["project_wall"] = proj["wall_s"]
        values["project_memory"] = proj.get("peak_rss_mb")
        for peer in report["peers"]:
            values[f"ratio_{peer}"] = report["ratios"][peer]
    if comp:
        rc = report["ratios_compiled"]
        if "c_loop" in rc:
            values["compiled_vs_c_loop"] = 1.0 / rc["c_loop"]
        if "project" in rc:
            values["compiled_speedup"] = rc["project"]
        if "c_loop" in report["peers"] and "many" in comp:
            values["many_vs_c_loop"] = (comp["many"]["us_per_run_step"]
                                        / report["peers"]["c_loop"]["us_per_step"])
        mem = comp.get("summary_memory")
        if mem:
            values["summary_memory_growth"] = mem["long"]["peak_rss_mb"] - mem["short"]["peak_rss_mb"]
    one = report.get("single_run")
    if one:
        values.update(run_command_wall=one["wall_s"], run_command_vs_import=one["ratio_to_import"],
                      help_wall=one["help_s"])
    ens = report.get("ensemble")
    if ens and ens["runs"] == ENSEMBLE_RUNS:
        values["ensemble_wall"] = ens["end_to_end"]["warm"]["wall_s"]
        values["ensemble_efficiency"] = ens["scaling"]["efficiency"]
        values["ensemble_worker_memory"] = max(ens["scaling"][w]["worker_peak_mb"]
                                               for w in ("1", "2"))
    tun = report.get("tune")
    if tun:
        from benchmarks.tuning import STRUCTURES
        values["tune_trial"] = max(tun[n]["s_per_trial"] for n in STRUCTURES)
        if tun["trials"] == TUNE_TRIALS:
            values["tune_study"] = max(tun[n]["trials_s"] for n in STRUCTURES)
    gym = report.get("gym")
    if gym and gym["steps"] == GYM_STEPS:
        values["gym_steps_1024"] = gym["1024"]["steps_per_s"]
        values["gym_vs_plain"] = gym["1024"]["ratio_to_plain"]
    applies = report["work"]["stop_time"] == TARGET_STOP_TIME
    out = []
    for key, text, limit, sense in TARGETS:
        v = values.get(key)
        if v is None:
            continue
        met = v <= limit if sense == "max" else v >= limit
        out.append({"target": key, "description": text, "value": v, "limit": limit,
                    "met": bool(met), "applies": applies})
    return out


def _machine() -> dict[str, Any]:
    from importlib.metadata import PackageNotFoundError, version
    packages = {}
    for p in ("numpy", "scipy", "control", "fmpy", "scikit-fuzzy"):
        try:
            packages[p] = version(p)
        except PackageNotFoundError:
            packages[p] = None
    return {"python": platform.python_version(), "platform": platform.platform(),
            "cpus": os.cpu_count(), "packages": packages}


def measure(stop_time: float = 30.0, repeat: int = 5, peers: tuple[str, ...] = PEERS,
            progress=None, engine: str = "auto", many_runs: int = MANY_RUNS,
            ensemble_runs: int = ENSEMBLE_RUNS, tune_trials: int = TUNE_TRIALS,
            gym_steps: int = GYM_STEPS) -> dict[str, Any]:
    """Run the suite and return the report (the JSON structure of benchmarks/README.md).

    Parameters
    ----------
    stop_time : float
        Horizon of the work (s); 30 for the paper's run, less for a smoke test.
    repeat : int
        Timed rounds after the warm-up, >= 1.
    peers : tuple of str
        Peers to run, a subset of :data:`PEERS`.
    progress : callable(str) or None
        Receives one line per finished stage.
    engine : str
        The project's engines to time: ``"python"`` (``project``),
        ``"compiled"`` (``compiled``) or ``"auto"`` (both).
    many_runs : int
        Summary runs of the ``simulate_many`` figure (compiled engine).
    ensemble_runs : int
        Runs of the ensembles' figures (``benchmarks/ensemble.py``); 0: none.
    tune_trials : int
        Trials of each structure of the tuning's figures (``benchmarks/tuning.py``); 0: none.
    gym_steps : int
        Environment steps of each contender of the Gymnasium figures
        (``benchmarks/gym/steps.py``); 0: none.
    """
    from benchmarks import fuzzy_costs, project

    say = progress or (lambda line: None)
    mine = ENGINES[engine]
    names = mine + tuple(peers)
    n_steps = project.config(stop_time, STEP).n_steps
    setup, first, walls = _rounds(names, stop_time, repeat, say)
    report: dict[str, Any] = {
        "schema": SCHEMA,
        "created": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": _machine(),
        "work": {"trajectory": "spiral", "preset": project.PRESET, "scenario": project.SCENARIO,
                 "stop_time": stop_time, "step": STEP, "n_steps": n_steps,
                 "fuzzy_evaluations_per_step": fuzzy_costs.EVALUATIONS_PER_STEP},
        "repeat": repeat,
        "engine": engine,
        "rmse_tolerance_m": RMSE_TOLERANCE,
    }
    _entries(report, mine, peers, setup, first,
             {name: _stats(w, n_steps) for name, w in walls.items()})
    _ratios(report, mine, peers, walls)
    _engine_figures(report, mine, stop_time, repeat, many_runs, say)
    report["fuzzy"] = fuzzy_costs.measure(n_steps)
    report["fuzzy"]["table_build"] = fuzzy_costs.table_build(repeat=min(repeat, 3))
    say("fuzzy evaluators and table build measured")
    _memory_figures(report, mine, names, stop_time, say)
    from benchmarks import single_run
    report["single_run"] = single_run.measure(stop_time, repeat, engine)
    say(f"quadcosim run in a fresh process: {report['single_run']['wall_s']:.2f} s")
    _ensemble_and_tuning(report, ensemble_runs, tune_trials, stop_time, say)
    if gym_steps:
        from benchmarks.gym import steps
        report["gym"] = steps.measure(gym_steps)
        say(f"gym: {report['gym']['1024']['steps_per_s']:,.0f} steps/s at N = 1024")
    report["targets"] = _targets(report)
    # every contender but the reference (mine[0]) is checked against its RMSE
    checked = list(report["peers"].values()) + [report[n] for n in mine[1:]]
    report["complete"] = all(p["rmse_matches"] for p in checked)
    return report


def _rounds(names: tuple[str, ...], stop_time: float, repeat: int, say
            ) -> tuple[dict[str, float], dict[str, Any], dict[str, list[float]]]:
    """Set up and warm up every contender, then ``repeat`` rounds of each, the order rotated.

    Returns the set-up times (s), the warm-up runs and every round's wall times (s).
    """
    runs, setup, first = {}, {}, {}
    for name in names:
        t0 = time.perf_counter()
        runs[name] = contender_module(name).prepare(stop_time, STEP)
        setup[name] = time.perf_counter() - t0
        t0 = time.perf_counter()
        first[name] = runs[name]()
        say(f"{name}: set up in {setup[name]:.2f} s, warm-up run {time.perf_counter() - t0:.3f} s")
    walls: dict[str, list[float]] = {name: [] for name in names}
    for k in range(repeat):
        order = names[k % len(names):] + names[:k % len(names)]
        for name in order:
            t0 = time.perf_counter()
            runs[name]()
            walls[name].append(time.perf_counter() - t0)
        say(f"round {k + 1}/{repeat}: " + ", ".join(f"{n} {walls[n][-1]:.3f} s" for n in names))
    return setup, first, walls


def _entries(report: dict[str, Any], mine: tuple[str, ...], peers: tuple[str, ...],
             setup: dict[str, float], first: dict[str, Any], stats: dict[str, dict[str, Any]]
             ) -> None:
    """The report's entry of each contender: times, RMSE, the check against the reference."""
    reference = mine[0]  # the RMSE every other contender must reproduce
    for name in mine:
        entry = {"description": contender_module(name).DESCRIPTION, "setup_s": setup[name],
                 **stats[name], "rmse": rmse(first[name])}
        if name != reference:
            entry.update(_check_rmse(first[name], first[reference]))
        report[name] = entry
    report["peers"] = {}
    for name in peers:
        report["peers"][name] = {"description": contender_module(name).DESCRIPTION,
                                 "setup_s": setup[name], **stats[name],
                                 **_check_rmse(first[name], first[reference])}


def _ratios(report: dict[str, Any], mine: tuple[str, ...], peers: tuple[str, ...],
            walls: dict[str, list[float]]) -> None:
    """``ratios`` (against ``project``) and ``ratios_compiled``: medians of the rounds' pairs."""
    for own, key in (("project", "ratios"), ("compiled", "ratios_compiled")):
        if own not in mine:
            continue
        others = list(peers) + (["project"] if own == "compiled" and "project" in mine else [])
        pairs = {n: [p / q for p, q in zip(walls[n], walls[own])] for n in others}
        report[key] = {n: statistics.median(v) for n, v in pairs.items()}
        report[key + "_all"] = pairs


def _engine_figures(report: dict[str, Any], mine: tuple[str, ...], stop_time: float,
                    repeat: int, many_runs: int, say) -> None:
    """The project's time split; the compiled engine's start-up and ``simulate_many``."""
    from benchmarks import compiled, project
    if "project" in mine:
        report["project"]["split"] = project.split(stop_time, report["project"]["wall_s"],
                                                   repeat, STEP)
        say("project split measured")
    if "compiled" in mine:
        report["compiled"]["startup"] = compiled.startup()
        say("compiled engine start-up measured (cold and warm cache)")
        report["compiled"]["many"] = compiled.many(stop_time, many_runs, STEP)
        say(f"simulate_many: {many_runs} summary runs in "
            f"{report['compiled']['many']['wall_s']:.2f} s")


def _memory_figures(report: dict[str, Any], mine: tuple[str, ...], names: tuple[str, ...],
                    stop_time: float, say) -> None:
    """Peak memory, each in a fresh interpreter: every contender's, the compiled summary runs'."""
    from benchmarks import memory
    for name in names:
        entry = report[name] if name in mine else report["peers"][name]
        entry.update(memory.measure(name, stop_time, STEP))
        say(f"{name}: peak memory {entry['peak_rss_mb']:.1f} MB")
    if "compiled" in mine:
        long_stop = max(LONG_STOP_TIME, 10 * stop_time)
        report["compiled"]["summary_memory"] = {
            "short": {"stop_time": stop_time,
                      **memory.measure("compiled", stop_time, STEP, "summary")},
            "long": {"stop_time": long_stop,
                     **memory.measure("compiled", long_stop, STEP, "summary")}}
        say("summary-run memory measured")


def _ensemble_and_tuning(report: dict[str, Any], ensemble_runs: int, tune_trials: int,
                         stop_time: float, say) -> None:
    """The ensembles' and the tuning's figures, each unless its count is 0."""
    if ensemble_runs:
        from benchmarks import ensemble
        report["ensemble"] = ensemble.measure(ensemble_runs, stop_time)
        say(f"ensemble: {ensemble_runs} runs end to end in "
            f"{report['ensemble']['end_to_end']['warm']['wall_s']:.1f} s")
    if tune_trials:
        from benchmarks import tuning
        report["tune"] = tuning.measure(tune_trials, stop_time)
        say(f"tune: {tune_trials} trials of each of {', '.join(tuning.STRUCTURES)}")


def _f(v: float, digits: int = 3) -> str:
    return f"{v:.{digits}g}"


def render(report: dict[str, Any]) -> str:
    """The terminal table of a report."""
    w = report["work"]
    mine = [n for n in ("project", "compiled") if n in report]
    lines = [f"{w['stop_time']:g} s {w['trajectory']}, preset {w['preset']}, {w['scenario']}: "
             f"{w['n_steps']} steps of {w['step'] * 1e3:g} ms; median [min, max] of "
             f"{report['repeat']} runs after a warm-up",
             "",
             f"{'contender':<18}{'wall s':>28}{'us/step':>10}{'peak MB':>10}"
             f"{'RMSE x / y / z (m)':>30}{'RMSE check':>14}"
             + "".join(f"{'vs ' + n:>14}" for n in mine)]
    rows = [(n, report[n]) for n in mine] + list(report["peers"].items())
    for name, e in rows:
        wall = f"{e['wall_s']:.3f} [{e['wall_s_min']:.3f}, {e['wall_s_max']:.3f}]"
        r = e["rmse"]
        err = " / ".join(f"{r[a]:.4f}" for a in "xyz")
        if "rmse_diff" not in e:
            check = "reference"
        else:
            worst = max(e["rmse_diff"].values())
            check = f"ok {worst:.0e}" if e["rmse_matches"] else "VOID"
        ratios = ""
        for own, key in (("project", "ratios"), ("compiled", "ratios_compiled")):
            if own in mine:
                v = 1.0 if name == own else report[key].get(name)
                ratios += f"{'-' if v is None else f'{v:.2f}x':>14}"
        mem = f"{e['peak_rss_mb']:.0f}" if "peak_rss_mb" in e else "-"
        lines.append(f"{name:<18}{wall:>28}{e['us_per_step']:>10.2f}{mem:>10}{err:>30}"
                     f"{check:>14}{ratios}")
    if "project" in report:
        lines += _split_lines(report)
    if "compiled" in report:
        m = report["compiled"]["many"]
        lines += ["", f"simulate_many, {m['runs']} summary runs (disturbed, seeds 0..{m['runs'] - 1}): "
                  f"{m['wall_s']:.2f} s, {m['per_run_s'] * 1e3:.1f} ms a run, "
                  f"{m['us_per_run_step']:.2f} us a run-step"]
        st = report["compiled"].get("startup")
        if st:
            lines.append(f"compiled engine start-up in a fresh process: first run "
                         f"{st['cold']['first_run_s']:.2f} s compiling, "
                         f"{st['warm']['first_run_s']:.2f} s from the disk cache (numba's "
                         f"import included)")
        sm = report["compiled"].get("summary_memory")
        if sm:
            lines.append("summary-run peak memory: "
                         + ", ".join(f"{v['stop_time']:g} s {v['peak_rss_mb']:.1f} MB "
                                     f"(run {v['run_rss_mb']:.1f} MB)" for v in sm.values()))
    if "single_run" in report:
        from benchmarks.single_run import lines as single_run_lines
        lines += single_run_lines(report["single_run"])
    return "\n".join(lines + _ensemble_lines(report) + _tune_lines(report)
                     + _gym_lines(report) + _tail_lines(report, w))


def _gym_lines(report: dict[str, Any]) -> list[str]:
    if not report.get("gym"):
        return []
    from benchmarks.gym.steps import lines
    return lines(report["gym"])


def _tune_lines(report: dict[str, Any]) -> list[str]:
    if not report.get("tune"):
        return []
    from benchmarks.tuning import lines
    return lines(report["tune"])


def _ensemble_lines(report: dict[str, Any]) -> list[str]:
    e = report.get("ensemble")
    if not e:
        return []
    ends = e["end_to_end"]
    sc = e["scaling"]
    lines = ["", f"quadcosim ensemble, {e['runs']} runs ({e['preset']}, {e['scenario']}, "
             f"{e['stop_time']:g} s) end to end on 2 workers, cluster start included: "
             + ", ".join(f"{k} cache {v['wall_s']:.1f} s ({v['runs_per_s']:.0f} runs/s)"
                         for k, v in ends.items())]
    lines.append(f"  the runs alone: 1 worker {sc['1']['runs_per_s']:.1f} runs/s, 2 workers "
                 f"{sc['2']['runs_per_s']:.1f} runs/s: parallel efficiency "
                 f"{sc['efficiency']:.2f}; worker peak memory "
                 f"{max(sc[w]['worker_peak_mb'] for w in ('1', '2')):.0f} MB")
    return lines


def _split_lines(report: dict[str, Any]) -> list[str]:
    s = report["project"]["split"]
    wall = report["project"]["wall_s"]
    parts = ", ".join(f"{label} {s[key]:.3f} s ({100 * s[key] / wall:.0f} %, "
                      f"{s[key.replace('_s', '_us_per_step')]:.2f} us/step)"
                      for label, key in (("FMU", "fmu_s"), ("controllers", "controllers_s"),
                                         ("sources", "sources_s"),
                                         ("master and per-run set-up", "master_s")))
    return ["", f"project split: {parts}",
            f"  master with stub blocks: {s['stub_master_s']:.3f} s"]


def _tail_lines(report: dict[str, Any], w: dict[str, Any]) -> list[str]:
    lines = []
    fz = report["fuzzy"]
    lines += ["", "fuzzy evaluators, us per call of one system: "
              f"fast {fz['fast_us']:.2f}, exact {_f(fz['exact_us'])}, NumPy Mamdani (peer) "
              f"{_f(fz['numpy_mamdani_us'])}; scheduler step (Kp and Kd) {fz['scheduler_us']:.2f}"]
    if fz["skfuzzy_us"] is None:
        lines.append(f"  {fz['skfuzzy_missing']}")
    else:
        lines += [f"  scikit-fuzzy {_f(fz['skfuzzy_us'], 4)} ({fz['skfuzzy_speedup']:.0f}x the "
                  f"fast one); a whole run with it in the loop: about {fz['skfuzzy_run_s']:.0f} s "
                  f"in the fuzzy calls alone (extrapolated from the per-call figure, "
                  f"{w['fuzzy_evaluations_per_step']} x {w['n_steps']} calls; not run)"]
    if "table_build" in fz:
        from benchmarks.fuzzy_costs import table_build_line
        lines.append(f"  {table_build_line(fz['table_build'])}")
    lines.append("")
    if report["targets"] and not report["targets"][0]["applies"]:
        lines.append(f"(the targets are set for the {TARGET_STOP_TIME:g} s run; this run's "
                     f"horizon is {w['stop_time']:g} s, so they are shown for information only)")
    for t in report["targets"]:
        lines.append(f"target {t['description']}: {_f(t['value'], 4)} "
                     f"{'met' if t['met'] else 'NOT met'}")
    for name, e in report["peers"].items():
        if not e["rmse_matches"]:
            lines.append(f"{name}: the comparison is VOID: RMSE differs from the project's by "
                         f"{max(e['rmse_diff'].values()):.3g} m (> {RMSE_TOLERANCE:g} m)"
                         + (f"; {e['problem']}" if "problem" in e else ""))
    return lines
