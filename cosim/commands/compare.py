"""``quadcosim compare``: the paper's experiment, the main job.

    quadcosim compare [--config FILE] [--out DIR] [--force] [--jobs N] [--seeds N]

Builds the FMU if needed, runs every preset of ``[compare] presets``
(default: ``fuzzy``, ``pd``, the ablations ``pd_error_rate``,
``fixed_mid``, ``fuzzy_velocity``, and ``fuzzy_adaptive``, ``pd_adaptive``,
which are not from the paper) in every scenario of ``[compare] scenarios``
(default the paper's ``ideal`` and ``disturbed``, and ``wind`` and
``realistic`` beyond it) on the configured trajectory (default: the 30 s
spiral), prints the RMSE per axis next to the paper's Tables 4 and 5 (the
paper's claim is checked on the paper's scenarios), and, for the robustness
table, runs every preset in the scenarios of ``[compare] robustness``
(default ``payload``, ``mismatch``) and prints their altitude-error figures;
then runs the ensemble of ``--seeds`` disturbance seeds (default 200:
:mod:`cosim.commands.seeds`, the claim's share of seeds with confidence
intervals); writes ``summary.json``, one CSV per run, the figures and
``report.md`` into the output folder.
"""
from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import sys
import time
from pathlib import Path
from typing import Any

from . import inputs, interrupt
from .common import add_common_arguments, report_partial
from ..config import Config
from ..schema import SCENARIO_PARTS
# the claim checked: fuzzy lowers x and y RMSE by at least 40 % against pd and
# the z RMSE is not worse by more than 10 % (the ensembles' statistics check it too)
from ..ensemble.statistics import CLAIM_XY, CLAIM_Z
from ..results import csv_name, run_summary, versions, write_csv, write_json

__all__ = ["configure", "main", "PAPER", "run_comparison", "comparison_summary", "format_table",
           "claim", "claim_verdict"]

# The paper's Tables 4 (ideal) and 5 (disturbed), RMSE in metres.
PAPER = {
    "ideal": {"pd": {"x": 0.7147, "y": 0.6936, "z": 0.0453},
              "fuzzy": {"x": 0.3527, "y": 0.3724, "z": 0.0410}},
    "disturbed": {"pd": {"x": 0.6722, "y": 0.8239, "z": 0.0460},
                  "fuzzy": {"x": 0.3557, "y": 0.3656, "z": 0.0410}},
}

#: Disturbance seeds of compare's robustness ensemble (``--seeds``).
DEFAULT_SEEDS = 200

#: What the scenarios beyond the paper's add (``[scenarios]``).
SCENARIO_DESCRIPTIONS = {
    "wind": "the paper's plant with drag, in a mean wind plus Dryden turbulence",
    "realistic": "rotor lag, Newton-Euler rigid body with rotor inertia, drag, the wind, "
                 "measurement noise",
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


def configure(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="runs in parallel (default: the number of CPUs, at most 4)")
    parser.add_argument("--no-linearize", action="store_true",
                        help="skip the linearisation report (quadcosim linearize) in linearization/")
    parser.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, metavar="N",
                        help=f"the claim over N disturbance seeds, an ensemble in seeds/ "
                             f"(default {DEFAULT_SEEDS}; 0 leaves it out)")


def _one(cfg: Config, preset: str, scenario: str, fmu_path: str, csv_dir: str | None,
         engine: str = "auto"):
    from ..simulation import simulate
    r = simulate(cfg, preset, scenario, fmu_path=fmu_path, engine=engine)
    if csv_dir is not None:  # written by the worker: CSV formatting is the slow part
        r.meta["csv"] = write_csv(Path(csv_dir) / csv_name(r, f"{preset}-{scenario}"), r).name
    return preset, scenario, r


def run_comparison(cfg: Config, fmu_path: str | Path, jobs: int | None = None,
                   log=None, csv_dir: str | Path | None = None,
                   engine: str = "auto") -> dict[str, dict[str, Any]]:
    """Run every (scenario, preset) of the configuration; ``results[scenario][preset]``.

    With ``csv_dir``, each run's CSV is written there by the worker that ran
    it (its name is then in ``result.meta["csv"]``).
    """
    csv_dir = None if csv_dir is None else str(csv_dir)
    scenarios = all_scenarios(cfg)
    pairs = [(s, p) for s in scenarios for p in cfg["compare"]["presets"]]
    jobs = jobs or min(4, os.cpu_count() or 1)
    jobs = max(1, min(jobs, len(pairs)))
    results: dict[str, dict[str, Any]] = {s: {} for s in scenarios}
    t0 = time.perf_counter()

    def done(i: int, preset: str, scenario: str, r) -> None:
        results[scenario][preset] = r
        if log is not None:
            log(f"[{i}/{len(pairs)}] {preset}/{scenario} {r.status} "
                f"({time.perf_counter() - t0:.1f} s)")

    # Build each preset's blocks once here: the fuzzy lookup tables are cached
    # per process, and forked workers inherit them instead of rebuilding.
    from ..scenario import controller_blocks
    for p in cfg["compare"]["presets"]:
        controller_blocks(cfg, p)
    if jobs == 1:
        for i, (s, p) in enumerate(pairs, start=1):
            done(i, *_one(cfg, p, s, str(fmu_path), csv_dir, engine))
    else:
        # A multiprocessing pool, which (unlike concurrent.futures) can end its
        # workers at once when the parent is interrupted; the workers ignore
        # SIGINT themselves (interrupt.worker_signals).
        pool = multiprocessing.get_context().Pool(jobs, initializer=interrupt.worker_signals)
        try:
            pending = [pool.apply_async(_one, (cfg, p, s, str(fmu_path), csv_dir, engine))
                       for s, p in pairs]
            for i, f in enumerate(pending, start=1):
                done(i, *f.get())
            pool.close()
        except BaseException:
            pool.terminate()
            raise
        finally:
            pool.join()
    # keep the configured order
    return {s: {p: results[s][p] for p in cfg["compare"]["presets"]} for s in results}


def all_scenarios(cfg: Config) -> list[str]:
    """The scenarios a comparison runs: ``[compare] scenarios``, then those of
    ``[compare] robustness`` not among them."""
    main = list(cfg["compare"]["scenarios"])
    return main + [s for s in cfg["compare"]["robustness"] if s not in main]


def improvement(base: float, new: float) -> float:
    """Reduction of ``new`` against ``base`` in percent (positive: better)."""
    return 100.0 * (base - new) / base if base else float("nan")


def claim(results, status: dict[str, dict[str, str]] | None = None) -> dict[str, Any]:
    """Does fuzzy lower x, y RMSE by >= 40 % vs pd, with z not worse by > 10 %?

    ``results[scenario][preset]`` is an RMSE dict ``{"x", "y", "z"}``;
    ``status[scenario][preset]`` the run's status (default: all complete).
    A scenario whose ``fuzzy`` or ``pd`` run is not complete (stopped early,
    or diverged) is *undetermined*: its ``holds`` is None, and the claim as a
    whole holds only if every scenario holds. ``holds`` is True, False (a
    scenario that was decided does not hold) or None (undetermined:
    ``reason`` names the runs that did not complete, or the preset missing
    when ``[compare] presets`` leaves out ``fuzzy`` or ``pd``).
    """
    out: dict[str, Any] = {"criterion": f"x and y RMSE lowered by >= {CLAIM_XY:g} % vs pd; "
                                        f"z RMSE not worse by more than {CLAIM_Z:g} %",
                           "scenarios": {}}
    status = status or {}
    decided_false = False
    incomplete: list[str] = []
    any_checked = False
    for scenario, runs in results.items():
        if "fuzzy" not in runs or "pd" not in runs:
            continue
        any_checked = True
        f, b = runs["fuzzy"], runs["pd"]
        imp = {a: improvement(b[a], f[a]) for a in ("x", "y", "z")}
        st = {p: status.get(scenario, {}).get(p, "complete") for p in ("fuzzy", "pd")}
        bad = [p for p in ("fuzzy", "pd") if st[p] != "complete"]
        entry: dict[str, Any] = {"improvement_percent": imp}
        if bad:
            entry["holds"] = None
            entry["reason"] = ("run " + ", ".join(f"{p}/{scenario} ({st[p]})" for p in bad)
                               + " did not complete")
            incomplete += [f"{p}/{scenario}" for p in bad]
        else:
            ok = imp["x"] >= CLAIM_XY and imp["y"] >= CLAIM_XY and imp["z"] >= -CLAIM_Z
            entry["holds"] = bool(ok)
            decided_false = decided_false or not ok
        out["scenarios"][scenario] = entry
    if not any_checked:
        out["holds"] = None
        missing = [p for p in ("fuzzy", "pd") if not any(p in runs for runs in results.values())]
        out["reason"] = (f"the presets do not include {' and '.join(missing)}: the claim compares "
                         "fuzzy with pd" if missing else "no scenario has both a fuzzy and a pd run")
    elif decided_false:
        out["holds"] = False
    elif incomplete:
        out["holds"] = None
        out["reason"] = f"run {', '.join(incomplete)} did not complete"
    else:
        out["holds"] = True
    return out


def claim_verdict(c: dict[str, Any]) -> str:
    """``HOLDS``, ``DOES NOT HOLD`` or ``UNDETERMINED (<reason>)``."""
    if c["holds"] is None:
        return f"UNDETERMINED ({c.get('reason', 'a run did not complete')})"
    return "HOLDS" if c["holds"] else "DOES NOT HOLD"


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


def comparison_summary(cfg: Config, results, fmu_path, files: dict[str, str] | None = None,
                       figures: dict[str, str] | None = None, wall: float | None = None) -> dict:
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
        "presets": {p: DESCRIPTIONS.get(p, p) for p in cfg["compare"]["presets"]},
        "engine": sorted({r.meta.get("engine") for runs in results.values()
                          for r in runs.values()}),
        "fmu": str(fmu_path),
        "wall_time": wall,
        "versions": versions(),
        "figures": figures or {},
        "config": cfg.to_dict(),
    }
    for s, runs in results.items():
        summary["results"][s] = {}
        for p, r in runs.items():
            entry = run_summary(r)
            if files:
                entry["csv"] = files.get(f"{s}/{p}")
            summary["results"][s][p] = entry
        if "fuzzy" in rm[s] and "pd" in rm[s]:
            summary["improvement_percent"][s] = {
                a: improvement(rm[s]["pd"][a], rm[s]["fuzzy"][a]) for a in "xyz"}
        if s in PAPER:
            summary["ratio_to_paper"][s] = {
                p: {a: rm[s][p][a] / PAPER[s][p][a] for a in "xyz"}
                for p in ("pd", "fuzzy") if p in rm[s]}
    return summary


def _table_rows(summary: dict):
    """The rows of the RMSE table, for both renderings: per scenario one row
    per preset ``(scenario, preset, ours, paper or None, status)`` and, when
    fuzzy and pd both ran, ``(scenario, None, improvement, paper's, None)``."""
    for s, runs in summary["results"].items():
        for p, entry in runs.items():
            yield s, p, entry["rmse"], PAPER.get(s, {}).get(p), entry["status"]
        imp = summary["improvement_percent"].get(s)
        if imp:
            yield s, None, imp, summary["paper"]["improvement_percent"].get(s), None


def format_table(summary: dict) -> str:
    """The RMSE table, ours next to the paper's, as plain text."""
    hdr = f"{'scenario':<10} {'preset':<15} {'x (m)':>8} {'y (m)':>8} {'z (m)':>8}   " \
          f"{'paper x':>8} {'paper y':>8} {'paper z':>8}"
    lines = [hdr, "-" * len(hdr)]
    for s, p, ours, paper, status in _table_rows(summary):
        if p is None:
            ptxt = "".join(f" {paper[a]:7.1f}%" for a in "xyz") if paper else ""
            lines.append(f"{s:<10} {'improvement':<15} " + " ".join(f"{ours[a]:7.1f}%" for a in "xyz")
                         + f"  {ptxt}")
            lines.append("")
            continue
        ptxt = "".join(f" {paper[a]:8.4f}" for a in "xyz") if paper else ""
        mark = "" if status == "complete" else f"  ({status})"
        lines.append(f"{s:<10} {p:<15} {ours['x']:8.4f} {ours['y']:8.4f} {ours['z']:8.4f}  {ptxt}{mark}")
    c = summary["claim"]
    lines.append(f"claim ({c['criterion']}): {claim_verdict(c)}")
    return "\n".join(lines)


def _markdown_table(summary: dict) -> str:
    rows = ["| scenario | preset | x (m) | y (m) | z (m) | paper x | paper y | paper z |",
            "|---|---|---:|---:|---:|---:|---:|---:|"]
    for s, p, ours, paper, status in _table_rows(summary):
        if p is None:
            pt = " | ".join(f"{paper[a]:.1f} %" for a in "xyz") if paper else " |  | "
            rows.append(f"| {s} | improvement fuzzy vs pd | "
                        + " | ".join(f"{ours[a]:.1f} %" for a in "xyz") + f" | {pt} |")
            continue
        pt = " | ".join(f"{paper[a]:.4f}" for a in "xyz") if paper else " |  | "
        st = "" if status == "complete" else f" ({status})"
        rows.append(f"| {s} | `{p}`{st} | {ours['x']:.4f} | {ours['y']:.4f} | {ours['z']:.4f} | {pt} |")
    return "\n".join(rows)


ABLATION_STEPS = [
    ("pd", "pd_error_rate", "the derivative on the error rate instead of the velocity (baseline gains)"),
    ("pd", "fixed_mid", "fixed mid-range gains Kp 1.05, Kd 0.55 with the fuzzy preset's derivative "
                        "form and yaw rotation"),
    ("fixed_mid", "fuzzy", "the fuzzy scheduler instead of the fixed mid-range gains"),
    ("fuzzy_velocity", "fuzzy", "the derivative on the error rate instead of the velocity "
                                "(fuzzy gains)"),
]


def ablation_lines(summary: dict) -> list[str]:
    """One line per ablation step: the x/y RMSE change from one preset to another."""
    out = []
    for s, runs in summary["results"].items():
        for a, b, what in ABLATION_STEPS:
            if a in runs and b in runs:
                ra, rb = runs[a]["rmse"], runs[b]["rmse"]
                out.append(f"- {s}: `{a}` -> `{b}` ({what}): x {improvement(ra['x'], rb['x']):+.1f} %, "
                           f"y {improvement(ra['y'], rb['y']):+.1f} %, z {improvement(ra['z'], rb['z']):+.1f} % "
                           "(positive: lower RMSE)")
    if not out:
        out.append("- (the ablation presets were not run)")
    return out


def _beyond_the_paper(summary: dict) -> list[str]:
    """The report's section on the scenarios beyond the paper's plant."""
    cfg = summary["config"]
    runs = {s: r for s, r in summary["results"].items() if s not in PAPER}
    if not runs:
        return []
    w = cfg["wind"]
    lines = ["", "## Beyond the paper's plant", "",
             f"Wind: mean {w['mean']} m/s (world frame), {w['turbulence']} Dryden turbulence "
             f"(MIL-HDBK-1797 low altitude, h = {w['altitude']:g} m), seed {w['seed']} "
             "(-1: derived from simulation.seed); see `wind.png`.", ""]
    for s, entries in runs.items():
        sc = cfg.get("scenarios", {}).get(s)
        setup = ""
        if sc is not None:
            plant = ", ".join(f"{k} = {v:g}" for k, v in sc["plant"].items()) or "[plant]"
            parts = ", ".join(n for n in SCENARIO_PARTS if sc[n]) or "none"
            setup = f" (plant: {plant}; parts: {parts})"
        lines.append(f"- `{s}`: {SCENARIO_DESCRIPTIONS.get(s, s)}{setup}")
        for p, e in entries.items():
            r = e["rmse"]
            mark = "" if e["status"] == "complete" else f", **{e['status']}**"
            lines.append(f"  - `{p}`: RMSE x {r['x']:.4f}, y {r['y']:.4f}, z {r['z']:.4f} m{mark}")
        imp = summary["improvement_percent"].get(s)
        if imp:
            lines.append(f"  - fuzzy against pd: x {imp['x']:+.1f} %, y {imp['y']:+.1f} %, "
                         f"z {imp['z']:+.1f} % (positive: lower RMSE)")
    return lines


def write_report(path: Path, summary: dict) -> None:
    from ..results import _atomic_write_text
    figs = summary.get("figures", {})
    c = summary["claim"]
    cfg = summary["config"]
    sim = cfg["simulation"]
    lines = [
        "# quadcosim compare: the paper's experiment",
        "",
        f"Trajectory `{cfg['trajectory']['kind']}`, {sim['stop_time'] - sim['start_time']:g} s, "
        f"communication step {sim['step']:g} s, seed {sim['seed']}; plant `{Path(summary['fmu']).name}` "
        "(co-simulation through fmpy, FMI 2.0 or 3.0 as the FMU declares).",
        "",
        "## RMSE against the paper's Tables 4 and 5",
        "",
        _markdown_table(summary),
        "",
        f"**Claim** ({c['criterion']}): **{claim_verdict(c).lower()}**"
        + "".join(f"; {s}: x {v['improvement_percent']['x']:.1f} %, y {v['improvement_percent']['y']:.1f} %,"
                  f" z {v['improvement_percent']['z']:.1f} %" for s, v in c["scenarios"].items())
        + ".",
        "",
        "## How close to the paper",
        "",
    ]
    for s, ratios in summary.get("ratio_to_paper", {}).items():
        for p, r in ratios.items():
            lines.append(f"- {s}, `{p}`: ours / paper = x {r['x']:.2f}, y {r['y']:.2f}, z {r['z']:.2f}")
    lines += [
        "",
        "The absolute numbers cannot be expected to match: the paper leaves open the "
        "membership-function shapes (Figs. 4 and 6 are missing; we use five evenly spaced "
        "triangles), how the reference-angle derivatives are obtained (we filter, Simulink "
        "differentiates numerically), the controller sample time and solver (we co-simulate at a "
        "fixed communication step with the FMU integrating internally, the reference model used "
        "explicit Euler at 0.01 s), the rotor constants and the rotor-speed limit, and the "
        "disturbance profile of Fig. 12 (ours: see `disturbances.png` and docs/cosim.md). "
        "The initial error (all states start at 0.01 while the spiral starts at (0, 0, 0) with "
        "x velocity pi/5 m/s) weighs on every RMSE; the paper does not say over which window it "
        "computed the RMSE (we use the whole run).",
        "",
        "## Ablation: where the improvement comes from",
        "",
    ]
    lines += ablation_lines(summary)
    rob = summary.get("robustness")
    if rob:
        lines += ["", "## Robustness: unknown load", "",
                  "Every preset with a payload the controllers do not know of (`payload`: the "
                  "`[payload]` schedule) and with a model copy lighter than the plant "
                  "(`mismatch`: `[mismatch]` ratios). Altitude error e_z = z_ref - z; *back within* "
                  f"{rob['altitude_tolerance']:g} m: the time after a load change from which "
                  "|e_z| stays within the band until the next change (never: it is outside at the "
                  "end of the window). `fuzzy_adaptive` and `pd_adaptive` are not from the paper.",
                  ""]
        lines += _robustness_markdown(rob)
    if summary.get("seeds"):
        from .seeds import seeds_markdown
        lines += seeds_markdown(summary["seeds"])
    lines += _beyond_the_paper(summary)
    lines += [
        "",
        "## Presets",
        "",
    ]
    for p, d in summary["presets"].items():
        lines.append(f"- `{p}`: {d}")
    if summary.get("linearization"):
        lines += ["", "## Stability", "",
                  f"The linearisation report of the same FMU and controller blocks (inner-loop poles "
                  f"and margins, sampling limits, describing functions, the gain map over the fuzzy "
                  f"range): [{summary['linearization']}]({summary['linearization']})."]
        for s, link in summary.get("linearization_scenarios", {}).items():
            lines.append(f"The same for the plant of `{s}`: [{link}]({link}).")
    lines += ["", "## Figures", ""]
    titles = {
        "trajectory_ideal": "3D trajectory, ideal conditions (paper Fig. 8)",
        "error_x_ideal": "x error, ideal (Fig. 9)", "error_y_ideal": "y error, ideal (Fig. 10)",
        "error_z_ideal": "z error, ideal (Fig. 11)",
        "disturbances": "Disturbances on U1..U4 (Fig. 12)",
        "wind": "Wind of the scenarios with wind (mean plus Dryden turbulence)",
        "trajectory_disturbed": "3D trajectory, disturbed (Fig. 13)",
        "error_x_disturbed": "x error, disturbed (Fig. 14)",
        "error_y_disturbed": "y error, disturbed (Fig. 15)",
        "error_z_disturbed": "z error, disturbed (Fig. 16)",
        "gains": "Fuzzy gains over time",
    }
    for key, name in figs.items():
        lines.append(f"### {titles.get(key, key.replace('_', ' '))}\n\n![{key}]({name})\n")
    if summary["status"] != "complete":
        bad = [f"`{p}/{sc}` {e['status']}" + (f" ({e['error']['message']})" if e.get("error") else "")
               for sc, runs in summary["results"].items() for p, e in runs.items()
               if e["status"] != "complete"]
        lines.insert(2, "**Not every run completed (stopped early or diverged; see summary.json): "
                     + "; ".join(bad) + ".**\n")
    _atomic_write_text(path, "\n".join(lines) + "\n")


# --------------------------------------------------------------------------
# The robustness table: every preset under an unknown load (issue 13)
# --------------------------------------------------------------------------

def load_changes(cfg: Config, scenario: str) -> list[float]:
    """When the load changes in ``scenario`` (s): the payload schedule's
    times in a scenario with a payload (``payload``); none otherwise
    (``mismatch`` is off from the start)."""
    return list(cfg["payload"]["times"]) if cfg["scenarios"][scenario]["payload"] else []


def robustness_summary(cfg: Config, results, files: dict[str, str] | None = None) -> dict:
    """``summary.json``'s ``robustness``: per scenario and preset the run's
    summary and its altitude figures (:func:`cosim.metrics.altitude_figures`)."""
    from ..metrics import altitude_figures
    cmp_ = cfg["compare"]
    out: dict[str, Any] = {"altitude_tolerance": cmp_["altitude_tolerance"],
                           "settle_time": cmp_["settle_time"], "scenarios": {}}
    for s, runs in results.items():
        out["scenarios"][s] = {}
        for p, r in runs.items():
            entry = run_summary(r)
            if files:
                entry["csv"] = files.get(f"{s}/{p}")
            entry["altitude"] = altitude_figures(r, cmp_["settle_time"], cmp_["altitude_tolerance"],
                                                 load_changes(cfg, s))
            out["scenarios"][s][p] = entry
    return out


def _seconds(v: float) -> str:
    return "never" if not math.isfinite(v) else f"{v:.2f} s"


def _robustness_rows(rob: dict):
    """Per scenario: (header cells, rows of cells) of the robustness table."""
    settle, tol = rob["settle_time"], rob["altitude_tolerance"]
    for s, runs in rob["scenarios"].items():
        changes = next(iter(runs.values()))["altitude"]["changes"] if runs else []
        head = ["scenario", "preset", "z RMSE (m)", f"max abs(e_z) from {settle:g} s (m)"]
        for c in changes:
            head += [f"peak after {c['time']:g} s (m)", f"back within {tol:g} m after"]
        rows = []
        for p, e in runs.items():
            a = e["altitude"]
            cells = [s, p, f"{a['rmse_z']:.4f}", f"{a['max_abs_z_after']:.4f}"]
            for c in a["changes"]:
                cells += [f"{c['peak']:.4f}", _seconds(c["recovery_s"])]
            if e["status"] != "complete":
                cells[1] += f" ({e['status']})"
            rows.append(cells)
        yield head, rows


def format_robustness(rob: dict) -> str:
    """The robustness table as plain text, one block per scenario."""
    blocks = ["robustness: altitude error e_z = z_ref - z, every preset"]
    for head, rows in _robustness_rows(rob):
        widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
        line = lambda cells: "  ".join(c.ljust(w) if i < 2 else c.rjust(w)  # noqa: E731
                                       for i, (c, w) in enumerate(zip(cells, widths)))
        blocks += ["", line(head), "-" * len(line(head))] + [line(r) for r in rows]
    return "\n".join(blocks)


def _robustness_markdown(rob: dict) -> list[str]:
    lines = []
    for head, rows in _robustness_rows(rob):
        lines += ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * (len(head) - 2)]
        lines += [f"| {r[0]} | `{r[1]}` | " + " | ".join(r[2:]) + " |" for r in rows] + [""]
    return lines


def _option_scenarios(cfg: Config) -> list[str]:
    """The compared scenarios whose plant has a rotor lag or Newton-Euler dynamics."""
    from ..scenario import plant_parameters
    out = []
    for s in all_scenarios(cfg):
        p = plant_parameters(cfg, s)
        if p.get("tau_motor", 0.0) > 0.0 or p.get("newton_euler", 0.0):
            out.append(s)
    return out


#: Most worker processes (each holds an interpreter, the fuzzy tables and an FMU).
MAX_JOBS = 64
#: Most disturbance seeds of the robustness ensemble.
MAX_SEEDS = 100_000


def main(args: argparse.Namespace) -> int:
    cfg = inputs.config(args.config)
    if args.jobs is not None:
        inputs.bounded("--jobs", args.jobs, 1, MAX_JOBS, "one process each, about 100 MB")
    inputs.bounded("--seeds", args.seeds, 0, MAX_SEEDS)
    out = inputs.output_folder("compare", args.out, args.force,
                               {"--config": args.config, "--fmu": args.fmu})
    fmu_path = inputs.fmu(args.fmu, cfg, scenarios=tuple(all_scenarios(cfg)))

    tty = sys.stderr.isatty()
    log = (lambda msg: print(msg, file=sys.stderr, flush=True)) if tty else None
    t0 = time.perf_counter()
    n_runs = len(cfg["compare"]["presets"]) * len(all_scenarios(cfg))
    with out:
        interrupt.stage(f"running {n_runs} runs")
        results = run_comparison(cfg, fmu_path, jobs=args.jobs, log=log, csv_dir=out.tmp,
                                 engine=args.engine)
        interrupt.stage("writing the figures and the report")
        wall = time.perf_counter() - t0
        files = {f"{s}/{p}": r.meta.pop("csv") for s, runs in results.items()
                 for p, r in runs.items()}
        main_runs = {s: results[s] for s in cfg["compare"]["scenarios"]}
        robust_runs = {s: results[s] for s in cfg["compare"]["robustness"]}
        figures = {}
        if not args.no_plots:
            from .plots import compare_figures, robustness_figures
            figures = compare_figures(main_runs, out.tmp)
            figures.update(robustness_figures(
                robust_runs, out.tmp, cfg["compare"]["altitude_tolerance"],
                {sc: load_changes(cfg, sc) for sc in robust_runs}))
        summary = comparison_summary(cfg, main_runs, fmu_path, files, figures, wall)
        if robust_runs:
            summary["robustness"] = robustness_summary(cfg, robust_runs, files)
            summary["status"] = overall_status(results)
        if args.seeds:
            from .seeds import FOLDER, seed_ensemble
            interrupt.stage(f"running the ensemble of {args.seeds} disturbance seeds")
            summary["seeds"] = seed_ensemble(cfg, args.seeds, fmu_path, out.tmp / FOLDER,
                                             workers=args.jobs or min(4, os.cpu_count() or 1),
                                             engine=args.engine, figures=not args.no_plots)
        if not args.no_linearize:
            interrupt.stage("writing the linearisation report")
            from ..analysis.report import linearization_report
            report = linearization_report(cfg, out.tmp / "linearization", fmu_path=fmu_path)
            summary["linearization"] = str(report.relative_to(out.tmp))
            for s in _option_scenarios(cfg):  # their plant too: rotor lag, Newton-Euler
                report = linearization_report(cfg, out.tmp / f"linearization_{s}",
                                              fmu_path=fmu_path, scenario=s)
                summary.setdefault("linearization_scenarios", {})[s] = str(
                    report.relative_to(out.tmp))
        write_json(out.tmp / "summary.json", summary)
        write_report(out.tmp / "report.md", summary)
    print(format_table(summary))
    if "robustness" in summary:
        print("\n" + format_robustness(summary["robustness"]))
    if "seeds" in summary:
        from .seeds import format_seeds
        print("\n" + format_seeds(summary["seeds"]))
    seeds = summary.get("seeds")
    ensemble = (f", the {seeds['seeds']} seeds' ensemble in {seeds['wall_s']:.1f} s"
                if seeds else "")
    print(f"\n{sum(len(r) for r in results.values())} runs in {wall:.1f} s{ensemble}; "
          f"{time.perf_counter() - t0:.1f} s in all; results in {out.path}")
    bad = [(s, p, r) for s, runs in results.items() for p, r in runs.items() if not r.complete]
    for s, p, r in bad:
        report_partial("compare", f"{p}/{s}", r)
    return 1 if bad else 0
