"""The statistics of an ensemble's table: per group, paired against the
baseline, the paper's claim, Sobol indices.

The table maps a column name to a 1-D array, one row per run (sample,
preset, scenario): ``sample`` (int), ``preset``, ``scenario``, ``status``
(``complete``, ``diverged``, ``failed``), ``wall_s`` (s), one column per
varied configuration key (named by the key) and the metrics of
:data:`METRICS` (float, NaN where not measured). Other columns
(``message``, ``divergence_time``) may be present and are not used.

Every sample point runs every preset and scenario with the same draws
(common random numbers), so two presets pair by (sample, scenario).

:func:`ensemble_statistics` returns a JSON-ready dict (plain floats, ints
and strings; NaN where a figure is undefined):

``settings``
    ``baseline``, ``sampling``, ``confidence``, ``n_resamples``,
    ``bootstrap_method`` (up to ``bca_max_values`` values; percentile
    above), ``seed``, ``claim_xy_pct``, ``claim_z_pct``,
    ``varied`` (the keys).
``overall``
    ``runs``, ``samples``, ``complete``, ``diverged``, ``failed``,
    ``wall_s_total``, ``wall_s_mean`` (s), ``scenarios``, ``presets``.
``groups[scenario][preset]``
    ``runs``, ``complete``, ``diverged``, ``failed``, ``divergence_rate``
    (diverged / runs), ``failure_rate`` (failed / runs), and
    ``metrics[metric]``: ``n``, ``mean``, ``median``, ``std`` (ddof 1),
    ``p5``, ``p95``, ``ci_low``, ``ci_high`` over the finite values of the
    complete runs only (a diverged or failed run's figures describe a
    shorter or broken run); ``ci_low``/``ci_high`` is the bootstrap
    confidence interval of the mean (NaN under 2 values; the value itself
    when all values are equal).
``paired[scenario][preset]`` (each preset but the baseline, when the baseline is in the table)
    per metric of :data:`PAIRED_METRICS`: ``pairs``, ``improvement_pct``
    (the mean over pairs of 100 (base - preset) / base: positive is better
    than the baseline), its bootstrap ``ci_low``/``ci_high``,
    ``median_pct``, ``wilcoxon_p`` (two-sided Wilcoxon signed-rank test of
    base - preset over the same pairs; NaN under 2 pairs or when every
    difference is 0). A pair is used when both runs are complete, both
    values finite and the baseline's value is not 0.
    And the claim: ``claim_share``, ``claim_ci`` ([lo, hi], Wilson score
    interval at the same confidence), ``claim_held``, ``claim_samples``
    (:func:`cosim.experiment.claim.claim_holds`, the paper's claim per sample,
    and its rule on incomplete runs).
``sobol[scenario][preset][metric][key]`` (``sampling == "sobol"`` only)
    ``S1``, ``S1_conf``, ``ST``, ``ST_conf`` (SALib, the half-widths of the
    confidence intervals); NaN with a ``note`` saying why when the metric
    is not finite on every run (the Saltelli estimators need every point)
    or does not vary.
"""
from __future__ import annotations

import math
import warnings
from typing import Any, Iterable, Mapping

import numpy as np
from scipy import stats as _st

from ..experiment.claim import CLAIM_XY, CLAIM_Z, claim_holds

__all__ = ["METRICS", "PAIRED_METRICS", "MAIN_METRICS", "STATUSES", "N_RESAMPLES",
           "BOOTSTRAP_METHOD", "BCA_MAX_VALUES", "unit_problem", "ensemble_statistics",
           "format_statistics", "check_table", "wilson_interval", "restore_nan", "fmt_num",
           "fmt_pct", "text_table"]

METRICS = ("rmse_x", "rmse_y", "rmse_z", "max_err_x", "max_err_y", "max_err_z",
           "rms_U1", "rms_U2", "rms_U3", "rms_U4",
           "chattering_U1", "chattering_U2", "chattering_U3", "chattering_U4",
           "saturated_steps", "guarded_steps")
#: the metrics compared pairwise against the baseline
PAIRED_METRICS = ("rmse_x", "rmse_y", "rmse_z", "max_err_x", "max_err_y", "max_err_z",
                  "chattering_U1")
#: the metrics of the figures and the terminal table
MAIN_METRICS = ("rmse_x", "rmse_y", "rmse_z", "chattering_U1")
STATUSES = ("complete", "diverged", "failed")
SAMPLINGS = ("random", "lhs", "sobol", "grid")
#: bootstrap resamples of a mean's CI: with BCa, 1000 complete runs take
#: about 25 ms per metric
N_RESAMPLES = 2000
#: the bootstrap's method up to :data:`BCA_MAX_VALUES` values, percentile
#: above: BCa's jackknife costs n^2 (0.2 s a metric at 5000 values) and its
#: corrections of the percentile interval shrink like 1 / sqrt(n)
BOOTSTRAP_METHOD = "BCa"
BCA_MAX_VALUES = 2000

_BASE = ("sample", "preset", "scenario", "status", "wall_s")


def unit_problem(varied: Iterable[str]) -> dict[str, Any]:
    """The SALib problem of a Sobol study over the unit hypercube, one
    dimension per varied key in order (the sampler maps each column through
    the key's inverse CDF; the analysis uses the same problem)."""
    names = list(varied)
    return {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0] for _ in names]}


# ---------------------------------------------------------------- the input

def check_table(table: Mapping[str, Any], varied: Iterable[str]) -> dict[str, np.ndarray]:
    """The columns the statistics use, as arrays, checked: present, 1-D, one
    length, at least one row, integer samples, numeric metrics and
    ``wall_s``, known statuses, one row per (sample, preset, scenario).
    ``preset``, ``scenario`` and ``status`` become object arrays of str, the
    metrics and ``wall_s`` float64. A ``ValueError`` names the offending
    column or value."""
    if not isinstance(table, Mapping):
        raise ValueError(f"the ensemble table must map column names to arrays, "
                         f"not {type(table).__name__}")
    cols: dict[str, np.ndarray] = {}
    for name in (*_BASE, *METRICS, *map(str, varied)):
        if name not in table:
            raise ValueError(f"the ensemble table has no column {name!r}")
        col = np.asarray(table[name])
        if col.ndim != 1:
            raise ValueError(f"column {name!r} of the ensemble table is {col.ndim}-D, not 1-D")
        cols[name] = col
    n = len(cols["sample"])
    for name, col in cols.items():
        if len(col) != n:
            raise ValueError(f"column {name!r} of the ensemble table has {len(col)} rows, "
                             f"column 'sample' {n}")
    if n == 0:
        raise ValueError("the ensemble table has no rows")
    if cols["sample"].dtype.kind not in "iu":
        raise ValueError(f"column 'sample' of the ensemble table is not of integers "
                         f"(dtype {cols['sample'].dtype})")
    for name in ("wall_s", *METRICS):
        if cols[name].dtype.kind not in "iufb":
            raise ValueError(f"column {name!r} of the ensemble table is not numeric "
                             f"(dtype {cols[name].dtype})")
        cols[name] = cols[name].astype(np.float64)
    cols["sample"] = cols["sample"].astype(np.int64)
    for name in ("preset", "scenario", "status"):
        cols[name] = cols[name].astype(str).astype(object)
    bad = sorted(set(cols["status"]) - set(STATUSES))
    if bad:
        raise ValueError(f"unknown status {bad[0]!r} in the ensemble table "
                         f"(expected one of {', '.join(STATUSES)})")
    keys = list(zip(cols["sample"].tolist(), cols["preset"], cols["scenario"]))
    if len(set(keys)) != n:
        seen: set = set()
        dup = next(k for k in keys if k in seen or seen.add(k))
        raise ValueError(f"the ensemble table has more than one row of sample {dup[0]}, "
                         f"preset {dup[1]!r}, scenario {dup[2]!r}")
    return cols


def _ordered(values: np.ndarray) -> list[str]:
    """The distinct values in the order they first appear."""
    return list(dict.fromkeys(values.tolist()))


# ------------------------------------------------------------- the figures

def _mean_ci(x: np.ndarray, confidence: float, n_resamples: int, seed: int) -> tuple[float, float]:
    """Bootstrap CI of the mean of ``x`` (NaN under 2 values; the value itself
    when they are all equal). A fresh generator from ``seed`` per call: the
    result does not depend on which other groups the table has. Where BCa
    cannot be computed (values equal but for rounding: its acceleration is
    0 / 0), the percentile interval."""
    if x.size < 2:
        return math.nan, math.nan
    if np.all(x == x[0]):
        return float(x[0]), float(x[0])
    method = BOOTSTRAP_METHOD if x.size <= BCA_MAX_VALUES else "percentile"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # and scipy's DegenerateDataWarning
        for m in (method, "percentile"):
            ci = _st.bootstrap((x,), np.mean, n_resamples=n_resamples,
                               confidence_level=confidence, method=m, vectorized=True,
                               random_state=np.random.default_rng(seed)).confidence_interval
            if math.isfinite(ci.low) and math.isfinite(ci.high):
                break
    return float(ci.low), float(ci.high)


def _describe(x: np.ndarray, confidence: float, n_resamples: int, seed: int) -> dict[str, Any]:
    """n, mean, median, std, p5, p95, CI of the mean of the finite values ``x``."""
    if x.size == 0:
        return {"n": 0, **dict.fromkeys(("mean", "median", "std", "p5", "p95",
                                         "ci_low", "ci_high"), math.nan)}
    lo, hi = _mean_ci(x, confidence, n_resamples, seed)
    p5, p95 = np.percentile(x, [5.0, 95.0])
    return {"n": int(x.size), "mean": float(np.mean(x)), "median": float(np.median(x)),
            "std": float(np.std(x, ddof=1)) if x.size > 1 else math.nan,
            "p5": float(p5), "p95": float(p95), "ci_low": lo, "ci_high": hi}


def _group(cols, rows: np.ndarray, confidence, n_resamples, seed) -> dict[str, Any]:
    status = cols["status"][rows]
    runs = int(rows.size)
    counts = {s: int(np.sum(status == s)) for s in STATUSES}
    done = rows[status == "complete"]
    metrics = {}
    for m in METRICS:
        x = cols[m][done]
        metrics[m] = _describe(x[np.isfinite(x)], confidence, n_resamples, seed)
    return {"runs": runs, **counts, "divergence_rate": counts["diverged"] / runs,
            "failure_rate": counts["failed"] / runs, "metrics": metrics}


def wilson_interval(held: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a share ``held / n`` (NaN, NaN when n = 0)."""
    if n == 0:
        return math.nan, math.nan
    z = float(_st.norm.ppf(0.5 + confidence / 2))
    p = held / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # at 0 or n the interval ends at 0 or 1 exactly (rounding leaves 1e-17)
    lo = 0.0 if held == 0 else max(0.0, centre - half)
    hi = 1.0 if held == n else min(1.0, centre + half)
    return lo, hi


def _wilcoxon_p(d: np.ndarray) -> float:
    if d.size < 2 or np.all(d == 0):
        return math.nan
    with warnings.catch_warnings():  # few pairs: scipy warns that the normal approximation is rough
        warnings.simplefilter("ignore", UserWarning)
        return float(_st.wilcoxon(d, alternative="two-sided").pvalue)


def _paired(cols, base_rows: np.ndarray, rows: np.ndarray, confidence, n_resamples,
            seed) -> dict[str, Any]:
    """The paired figures of one preset's ``rows`` against the baseline's
    ``base_rows`` (both of one scenario), matched by sample."""
    base_at = {s: r for s, r in zip(cols["sample"][base_rows].tolist(), base_rows)}
    common = [(base_at[s], r) for s, r in zip(cols["sample"][rows].tolist(), rows)
              if s in base_at]
    b_rows = np.array([b for b, _ in common], dtype=np.int64)
    p_rows = np.array([p for _, p in common], dtype=np.int64)
    b_done = cols["status"][b_rows] == "complete"
    p_done = cols["status"][p_rows] == "complete"
    out: dict[str, Any] = {}
    improvement = {}
    for m in PAIRED_METRICS:
        b, p = cols[m][b_rows], cols[m][p_rows]
        with np.errstate(divide="ignore", invalid="ignore"):
            improvement[m] = 100.0 * (b - p) / b
        use = b_done & p_done & np.isfinite(b) & np.isfinite(p) & (b != 0)
        imp = improvement[m][use]
        lo, hi = _mean_ci(imp, confidence, n_resamples, seed)
        out[m] = {"pairs": int(imp.size),
                  "improvement_pct": float(np.mean(imp)) if imp.size else math.nan,
                  "ci_low": lo, "ci_high": hi,
                  "median_pct": float(np.median(imp)) if imp.size else math.nan,
                  "wilcoxon_p": _wilcoxon_p(b[use] - p[use])}
    held = sum(claim_holds(bool(bd), bool(pd_), {m: improvement[m][k] for m in improvement})
               for k, (bd, pd_) in enumerate(zip(b_done, p_done)))
    n = len(common)
    out["claim_held"] = int(held)
    out["claim_samples"] = n
    out["claim_share"] = held / n if n else math.nan
    out["claim_ci"] = list(wilson_interval(held, n, confidence))
    return out


def _sobol(cols, rows: np.ndarray, varied: list[str], seed: int) -> dict[str, Any]:
    """SALib's first-order and total indices of every metric of one group,
    whose samples must be the rows 0 .. N (D + 2) - 1 of the Saltelli matrix."""
    from SALib.analyze import sobol as salib_sobol

    problem = unit_problem(varied)
    d = len(varied)
    order = rows[np.argsort(cols["sample"][rows], kind="stable")]
    samples = cols["sample"][order]
    m = samples.size
    if d == 0 or m % (d + 2) or not np.array_equal(samples, np.arange(m)):
        raise ValueError(f"a Sobol study over {d} keys needs the samples 0 .. N ({d} + 2) - 1 "
                         f"of each preset and scenario, one each; preset "
                         f"{cols['preset'][rows[0]]!r}, scenario "
                         f"{cols['scenario'][rows[0]]!r} has {m} samples "
                         f"{int(samples.min())} .. {int(samples.max())}")
    done = cols["status"][order] == "complete"
    out = {}
    for metric in METRICS:
        y = cols[metric][order]
        bad = int(np.sum(~(done & np.isfinite(y))))
        note = None
        if bad:
            note = (f"{bad} of {m} runs not complete or {metric} not finite: the "
                    "Saltelli estimators need every point")
        elif np.ptp(y) == 0:
            note = f"{metric} does not vary over the {m} runs"
        if note is not None:
            out[metric] = {k: {"S1": math.nan, "S1_conf": math.nan, "ST": math.nan,
                               "ST_conf": math.nan, "note": note} for k in varied}
            continue
        # SALib seeds only a truthy seed: a Generator also makes seed 0 reproducible
        si = salib_sobol.analyze(problem, y, calc_second_order=False,
                                 seed=np.random.default_rng(seed), print_to_console=False)
        out[metric] = {k: {name: float(si[name][j]) for name in ("S1", "S1_conf", "ST", "ST_conf")}
                       for j, k in enumerate(varied)}
    return out


def ensemble_statistics(table: Mapping[str, Any], varied: Iterable[str], *,
                        baseline: str = "pd", sampling: str = "random",
                        confidence: float = 0.95, n_resamples: int = N_RESAMPLES,
                        seed: int = 0) -> dict[str, Any]:
    """The statistics of an ensemble's table (the module docstring).

    Parameters
    ----------
    table : mapping of column name to 1-D array
        One row per (sample, preset, scenario); the columns of the module
        docstring.
    varied : iterable of str
        The varied configuration keys (columns of the table), in the spec's
        order: for ``sampling="sobol"`` the dimensions of
        :func:`unit_problem`.
    baseline : str
        The preset the others are compared with (pairs, the claim).
    sampling : {"random", "lhs", "sobol", "grid"}
        How the samples were drawn; ``"sobol"`` adds the Sobol indices.
    confidence : float
        Confidence level of every interval, in (0, 1).
    n_resamples : int
        Bootstrap resamples of each confidence interval (>= 100).
    seed : int
        Seed of the bootstraps (and of SALib's): the same table gives the
        same figures.

    Raises
    ------
    ValueError
        Naming the offending column, value or argument.
    """
    varied = [str(k) for k in varied]
    if sampling not in SAMPLINGS:
        raise ValueError(f"sampling {sampling!r} is not one of {', '.join(SAMPLINGS)}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence {confidence!r} is not in (0, 1)")
    if int(n_resamples) != n_resamples or n_resamples < 100:
        raise ValueError(f"n_resamples {n_resamples!r} is not an integer >= 100")
    cols = check_table(table, varied)
    scenarios, presets = _ordered(cols["scenario"]), _ordered(cols["preset"])
    n_resamples = int(n_resamples)
    status, wall = cols["status"], cols["wall_s"]
    out: dict[str, Any] = {
        "settings": {"baseline": baseline, "sampling": sampling, "confidence": confidence,
                     "n_resamples": n_resamples, "bootstrap_method": BOOTSTRAP_METHOD,
                     "bca_max_values": BCA_MAX_VALUES, "seed": seed, "claim_xy_pct": CLAIM_XY,
                     "claim_z_pct": CLAIM_Z, "varied": varied},
        "overall": {"runs": int(status.size), "samples": len(set(cols["sample"].tolist())),
                    **{s: int(np.sum(status == s)) for s in STATUSES},
                    "wall_s_total": float(np.sum(wall)), "wall_s_mean": float(np.mean(wall)),
                    "scenarios": scenarios, "presets": presets},
        "groups": {}, "paired": {}}
    if sampling == "sobol":
        out["sobol"] = {}
    for sc in scenarios:
        in_sc = cols["scenario"] == sc
        rows = {p: np.flatnonzero(in_sc & (cols["preset"] == p)) for p in presets}
        rows = {p: r for p, r in rows.items() if r.size}
        out["groups"][sc] = {p: _group(cols, r, confidence, n_resamples, seed)
                             for p, r in rows.items()}
        if baseline in rows:
            out["paired"][sc] = {p: _paired(cols, rows[baseline], r, confidence, n_resamples,
                                            seed)
                                 for p, r in rows.items() if p != baseline}
        if sampling == "sobol":
            out["sobol"][sc] = {p: _sobol(cols, r, varied, seed) for p, r in rows.items()}
    return out


# ------------------------------------------------------------- the terminal

def restore_nan(obj: Any) -> Any:
    """The statistics as :func:`ensemble_statistics` returned them from their
    JSON form, where ``cosim.results.write_json`` writes a NaN as null."""
    if isinstance(obj, dict):
        return {k: restore_nan(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [restore_nan(v) for v in obj]
    return math.nan if obj is None else obj


def fmt_num(v: float, digits: int = 4) -> str:
    """``v`` to ``digits`` significant digits; n/a for NaN (shared with the report)."""
    return "n/a" if not math.isfinite(v) else f"{v:.{digits}g}"


def fmt_pct(v: float | None) -> str:
    """An improvement (%) signed, to one decimal; n/a for NaN or None (JSON's
    NaN: no pair complete) (shared with the report and with compare's seeds,
    :mod:`cosim.experiment.seeds`)."""
    return "n/a" if v is None or not math.isfinite(v) else f"{v:+.1f}"


def text_table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A terminal table: the first column left-aligned, the others right."""
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    line = lambda r: "  ".join(c.ljust(w) if i == 0 else c.rjust(w)  # noqa: E731
                               for i, (c, w) in enumerate(zip(r, widths)))
    return [line(header), "  ".join("-" * w for w in widths), *map(line, rows)]


def format_statistics(stats: Mapping[str, Any]) -> str:
    """The main figures of :func:`ensemble_statistics` as a terminal table:
    per scenario, each preset's runs, divergence and failure rates and the
    mean [CI] of :data:`MAIN_METRICS`; then each preset's paired improvement
    over the baseline (%) [CI] and the share of samples where the paper's
    claim holds [CI]; with Sobol indices, S1 / ST of each key on the main
    metrics."""
    stats = restore_nan(stats)
    s = stats["settings"]
    o = stats["overall"]
    conf = f"{100 * s['confidence']:g} %"
    lines = [f"{o['runs']} runs ({o['complete']} complete, {o['diverged']} diverged, "
             f"{o['failed']} failed), {o['samples']} samples, {o['wall_s_total']:.1f} s of runs; "
             f"means [{conf} CI] over the complete runs"]
    for sc, groups in stats["groups"].items():
        lines += ["", f"scenario {sc}"]
        rows = []
        for p, g in groups.items():
            cells = [p, str(g["runs"]), f"{100 * g['divergence_rate']:.1f}",
                     f"{100 * g['failure_rate']:.1f}"]
            for m in MAIN_METRICS:
                f = g["metrics"][m]
                cells.append(f"{fmt_num(f['mean'])} [{fmt_num(f['ci_low'])}, "
                             f"{fmt_num(f['ci_high'])}]")
            rows.append(cells)
        lines += text_table(["preset", "runs", "div %", "fail %", *MAIN_METRICS], rows)
        paired = stats["paired"].get(sc, {})
        if paired:
            rows = []
            for p, q in paired.items():
                cells = [p]
                for m in ("rmse_x", "rmse_y", "rmse_z"):
                    cells.append(f"{fmt_pct(q[m]['improvement_pct'])} [{fmt_pct(q[m]['ci_low'])}, "
                                 f"{fmt_pct(q[m]['ci_high'])}]")
                lo, hi = q["claim_ci"]
                cells.append(f"{q['claim_held']}/{q['claim_samples']} = "
                             f"{fmt_num(100 * q['claim_share'], 3)} % "
                             f"[{fmt_num(100 * lo, 3)}, {fmt_num(100 * hi, 3)}]")
                rows.append(cells)
            lines += ["", f"improvement over {s['baseline']} (%, paired by sample) and the claim "
                      f"(x, y >= {CLAIM_XY:g} %, z >= -{CLAIM_Z:g} %)"]
            lines += text_table(["preset", "rmse_x", "rmse_y", "rmse_z", "claim held"], rows)
        sobol = stats.get("sobol", {}).get(sc, {})
        if sobol and s["varied"]:
            rows = [[f"{p} {m}", *(f"{fmt_num(ind[k]['S1'], 2)} / {fmt_num(ind[k]['ST'], 2)}"
                                   for k in s["varied"])]
                    for p, by_metric in sobol.items() for m, ind in by_metric.items()
                    if m in MAIN_METRICS]
            lines += ["", "Sobol indices S1 / ST"]
            lines += text_table(["preset metric", *s["varied"]], rows)
    return "\n".join(lines)
