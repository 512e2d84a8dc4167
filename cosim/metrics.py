"""The figures of one run: tracking errors, effort, chattering, counts, divergence.

:data:`FIGURES` defines them once: each figure's signal and its reduction,
which says how the rows make the figure both at once and step by step.
:func:`summarize` computes them from a run's recorded rows (NumPy); the
compiled engine accumulates them step by step for ``record="summary"`` or
decimated rows, without keeping any row (memory independent of the run's
length), in the loop lines :func:`accumulator_statements` writes, and
:func:`summary_of_accumulators` makes the figures of the accumulators; the
two agree to rounding (tested to 1e-12). The figures:

``rmse``, ``max_abs_error``
    per axis x, y, z (m), over every recorded communication point:
    root mean square and largest absolute value of ``ref - actual``;
``rms_applied``
    per input U1..U4 (N, N·m): RMS of the applied input (after the mixer,
    the rotor limit and the disturbance) over every interval;
``chattering``
    per input U1..U4 (N/s, N·m/s): the commanded input's total variation per
    second, sum |U_cmd(t_k+1) - U_cmd(t_k)| / (t_end - t_start);
``saturated_steps``, ``guarded_steps``
    communication points at which the allocation limited a rotor command, or
    the thrust HSMC's denominator guard acted;
``divergence``
    ``None``, or the first divergence (:func:`divergence`): ``time`` (s) and
    ``message``.
A figure whose signals the diagram does not record is NaN (or 0 for counts).

:func:`altitude_figures` gives the altitude-error figures of ``quadcosim
compare``'s robustness table (largest error after a settle time, peak and
recovery time after each payload change).
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

__all__ = ["TILT_LIMIT", "AXES", "INPUTS", "FIGURES", "ACCUMULATORS", "divergence", "summarize",
           "divergence_message", "new_accumulators", "accumulator_statements",
           "drop_last_interval", "summary_of_accumulators", "altitude_figures"]

#: |phi| or |theta| at or beyond this (90 degrees) counts as diverged.
TILT_LIMIT = math.pi / 2
AXES = ("x", "y", "z")
INPUTS = ("U1", "U2", "U3", "U4")
#: the signals checked for divergence, in the order ties are broken
DIVERGENCE_SIGNALS = ("phi", "theta", "x", "y", "z")
#: rows per block of the divergence check: the rows' cache lines are read
#: once for all the signals (a pass per signal over a long run costs twice)
_CHUNK = 4096


def divergence_message(signal: str, value: float, max_position_error: float) -> str:
    """What exceeded its bound: the tilt (signal phi/theta, value in rad) or a
    position error (signal x/y/z, value |ref - actual| in m)."""
    if signal in ("phi", "theta"):
        return f"|{signal}| = {value:.4g} rad >= pi/2 (the vehicle tilted past 90 degrees)"
    return (f"|{signal}_ref - {signal}| = {value:.4g} m > "
            f"simulation.max_position_error = {max_position_error:g} m")


def divergence(result, max_position_error: float) -> dict[str, Any] | None:
    """The divergence criterion, checked on the recorded rows after a run.

    A run has diverged when the vehicle tilted past 90 degrees (``|phi|`` or
    ``|theta|`` >= pi/2) or a position error ``|x_ref - x|``, ``|y_ref - y|``
    or ``|z_ref - z|`` exceeded ``max_position_error`` (m,
    ``[simulation] max_position_error``). Returns ``{"time", "message"}`` of
    the first row where that happened (the earliest of the signals; a tie
    goes to the first of phi, theta, x, y, z), or None. Signals the result
    does not have are not checked.
    """
    signals = [name for name in DIVERGENCE_SIGNALS
               if name in result and (name in ("phi", "theta") or f"{name}_ref" in result)]
    for a in range(0, len(result.data), _CHUNK):  # the first block of rows with a hit
        rows = slice(a, a + _CHUNK)
        hits = []
        for name in signals:
            if name in ("phi", "theta"):
                v = np.abs(result[name][rows])
                k = np.flatnonzero(v >= TILT_LIMIT)
            else:
                v = np.abs(result[f"{name}_ref"][rows] - result[name][rows])
                k = np.flatnonzero(v > max_position_error)
            if k.size:
                hits.append((a + int(k[0]),
                             divergence_message(name, float(v[k[0]]), max_position_error)))
        if hits:
            k, what = min(hits, key=lambda h: h[0])
            t = float(result.time[k])
            return {"time": t, "message": f"diverged at t = {t:.6g} s: {what}"}
    return None


class Reduction:
    """How the rows of one signal make one figure: at once from the rows
    (``of_rows``, NumPy) and step by step (``statements`` add each ``per``
    row or interval to the accumulators ``slots``; ``of_accumulators``)."""

    per = "row"
    missing: float | int = math.nan  # the figure of a signal the run does not record
    slots: tuple[str, ...] = ()


class RootMeanSquare(Reduction):
    """sqrt(mean(x²)) over every row (``per="row"``) or every interval
    (``per="interval"``: the rows whose value is known, i.e. finite)."""

    def __init__(self, per: str):
        self.per = per
        self.slots = ("sum2", "last") if per == "interval" else ("sum2",)

    def of_rows(self, x: np.ndarray, duration: float) -> float:
        if self.per == "interval":
            x = x[np.isfinite(x)]
        return float(math.sqrt(np.mean(x * x))) if x.size else math.nan

    def statements(self, x: str, acc: dict[str, str]) -> list[str]:
        lines = [f"{acc['sum2']} += {x} * {x}"]
        if self.per == "interval":  # the last value, for drop_last
            lines.append(f"{acc['last']} = {x}")
        return lines

    def of_accumulators(self, acc: dict[str, float], count: float, duration: float) -> float:
        return math.sqrt(acc["sum2"] / count) if count > 0 else math.nan

    def drop_last(self, acc: np.ndarray, slot: dict[str, int]) -> None:
        """Take the last interval's value back out of the sum."""
        last = acc[slot["last"]]
        acc[slot["sum2"]] -= last * last


class MaxAbs(Reduction):
    """max |x| over every row."""

    slots = ("max",)

    def of_rows(self, x: np.ndarray, duration: float) -> float:
        return float(np.max(np.abs(x))) if x.size else math.nan

    def statements(self, x: str, acc: dict[str, str]) -> list[str]:
        return [f"if abs({x}) > {acc['max']}:", f"    {acc['max']} = abs({x})"]

    def of_accumulators(self, acc: dict[str, float], count: float, duration: float) -> float:
        return float(acc["max"]) if count else math.nan


class VariationRate(Reduction):
    """Total variation per second, sum |x(t_k+1) - x(t_k)| / (t_end - t_start)."""

    slots = ("sum", "last")

    def of_rows(self, x: np.ndarray, duration: float) -> float:
        return float(np.sum(np.abs(np.diff(x))) / duration) if duration > 0 else math.nan

    def statements(self, x: str, acc: dict[str, str]) -> list[str]:
        return ["if k > 0:", f"    {acc['sum']} += abs({x} - {acc['last']})",
                f"{acc['last']} = {x}"]

    def of_accumulators(self, acc: dict[str, float], count: float, duration: float) -> float:
        return float(acc["sum"]) / duration if duration > 0 else math.nan


class Count(Reduction):
    """The number of rows at which a flag (1.0 or 0.0) is set."""

    missing = 0
    slots = ("count",)

    def of_rows(self, x: np.ndarray, duration: float) -> int:
        return int(np.count_nonzero(x > 0.5))

    def statements(self, x: str, acc: dict[str, str]) -> list[str]:
        return [f"if {x} > 0.5:", f"    {acc['count']} += 1.0"]

    def of_accumulators(self, acc: dict[str, float], count: float, duration: float) -> int:
        return int(acc["count"])


class Figure(NamedTuple):
    """One figure of the module docstring: ``key`` in the summary, per
    channel (``channels``, or None: one number), the signal it reduces (one
    column, or the difference of two: ``signals``, ``{}`` the channel) and how
    (``reduction``: from the rows at once, or step by step)."""

    key: str
    channels: tuple[str, ...] | None
    signals: tuple[str, ...]
    reduction: Reduction

    def columns(self) -> list[tuple[str | None, tuple[str, ...]]]:
        """(channel, the columns its signal needs) of every channel."""
        return [(c, tuple(s.format(c) for s in self.signals))
                for c in (self.channels or (None,))]


#: The summary's figures, in the summary's order (then ``divergence``).
FIGURES = (
    Figure("rmse", AXES, ("{}_ref", "{}"), RootMeanSquare("row")),
    Figure("max_abs_error", AXES, ("{}_ref", "{}"), MaxAbs()),
    Figure("rms_applied", INPUTS, ("{}_applied",), RootMeanSquare("interval")),
    Figure("chattering", INPUTS, ("{}_cmd",), VariationRate()),
    Figure("saturated_steps", None, ("saturated",), Count()),
    Figure("guarded_steps", None, ("guarded",), Count()),
)


def _figures(value) -> dict[str, Any]:
    """Every figure of FIGURES: ``value(figure, channel, columns)`` for each
    channel, or the reduction's ``missing`` if a column is not recorded."""
    out: dict[str, Any] = {}
    for f in FIGURES:
        values = {c: value(f, c, cols) for c, cols in f.columns()}
        out[f.key] = values if f.channels else values[None]
    return out


def summarize(result, max_position_error: float = math.inf) -> dict[str, Any]:
    """The figures of the module docstring from a run's recorded rows."""
    n = len(result.data)
    duration = float(result.time[-1] - result.time[0]) if n > 1 else 0.0

    def value(f: Figure, channel: str | None, cols: tuple[str, ...]):
        if not all(c in result for c in cols):
            return f.reduction.missing
        x = result[cols[0]] - result[cols[1]] if len(cols) == 2 else result[cols[0]]
        return f.reduction.of_rows(x, duration)

    out: dict[str, Any] = {"rows": n, **_figures(value)}
    out["divergence"] = divergence(result, max_position_error)
    return out


def _layout() -> dict[str, int]:
    names = ["rows", "intervals"]
    for f in FIGURES:
        for c, _ in f.columns():
            names += [_slot(f, c, s) for s in f.reduction.slots]
    names += ["div_step", "div_signal", "div_value", "max_position_error"]
    return {name: i for i, name in enumerate(names)}


def _slot(f: Figure, channel: str | None, slot: str) -> str:
    return f"{f.key}_{channel}_{slot}" if channel else f"{f.key}_{slot}"


#: The accumulators of the step-by-step figures: name -> place in the array
#: (``rows`` and ``intervals`` counted, every figure's slots, the first
#: divergence and its bound).
ACCUMULATORS = _layout()


def new_accumulators(max_position_error: float) -> np.ndarray:
    """The accumulator array before the first step."""
    acc = np.zeros(len(ACCUMULATORS))
    acc[ACCUMULATORS["div_step"]] = -1.0
    acc[ACCUMULATORS["max_position_error"]] = max_position_error
    return acc


def accumulator_statements(per: str, variable: dict[str, str]) -> list[str]:
    """The statements (Python source) with which one row (``per="row"``) or
    one interval (``"interval"``) adds to the accumulators.

    ``variable`` maps a recorded column to the expression of its value; the
    statements read the step as ``k`` and the accumulator array (laid out as
    :data:`ACCUMULATORS`) as ``acc``. A figure whose columns are not all
    there is left out (it stays at its start). A difference of two columns
    is computed once, into ``e0``, ``e1``, ..., for every figure that reduces it.
    """
    counter = "rows" if per == "row" else "intervals"
    lines = [f"acc[{ACCUMULATORS[counter]}] += 1.0"]
    differences: dict[tuple[str, ...], str] = {}
    for f in FIGURES:
        if f.reduction.per != per:
            continue
        for c, cols in f.columns():
            if not all(col in variable for col in cols):
                continue
            x = variable[cols[0]]
            if len(cols) == 2:
                if cols not in differences:
                    differences[cols] = f"e{len(differences)}"
                    lines.append(f"{differences[cols]} = {x} - {variable[cols[1]]}")
                x = differences[cols]
            slot = {s: f"acc[{ACCUMULATORS[_slot(f, c, s)]}]" for s in f.reduction.slots}
            lines += f.reduction.statements(x, slot)
    if per == "row":
        lines += _divergence_statements(variable)
    return lines


def _divergence_statements(variable: dict[str, str]) -> list[str]:
    """The first signal over its bound, in DIVERGENCE_SIGNALS' order (as :func:`divergence`)."""
    at = {name: f"acc[{ACCUMULATORS[name]}]"
          for name in ("div_step", "div_signal", "div_value", "max_position_error")}
    checks = []
    for code, sig in enumerate(DIVERGENCE_SIGNALS):
        if sig in ("phi", "theta"):
            if sig in variable:
                checks.append((code, f"abs({variable[sig]})", f">= {TILT_LIMIT!r}"))
        elif sig in variable and f"{sig}_ref" in variable:
            checks.append((code, f"abs({variable[sig + '_ref']} - {variable[sig]})",
                           f"> {at['max_position_error']}"))
    if not checks:
        return []
    lines = [f"if {at['div_step']} < 0.0:"]
    pad = "    "
    for code, expr, test in checks:
        lines += [f"{pad}d = {expr}",
                  f"{pad}if d {test}:",
                  f"{pad}    {at['div_step']} = k",
                  f"{pad}    {at['div_signal']} = {code}",
                  f"{pad}    {at['div_value']} = d",
                  f"{pad}else:"]
        pad += "    "
    lines.pop()  # no else after the last check
    return lines


def drop_last_interval(acc: np.ndarray, columns) -> None:
    """Take the last interval back out of the accumulators (a block failed
    before the plant's step that ended it: its applied inputs are unknown)."""
    acc[ACCUMULATORS["intervals"]] -= 1.0
    for f in FIGURES:
        if f.reduction.per == "interval":
            for c, cols in f.columns():
                if all(col in columns for col in cols):
                    f.reduction.drop_last(acc, {s: ACCUMULATORS[_slot(f, c, s)]
                                                for s in f.reduction.slots})


def summary_of_accumulators(acc: np.ndarray, columns, t0: float, h: float) -> dict[str, Any]:
    """The figures of :func:`summarize` from the accumulators of a run
    started at ``t0`` (s) with step ``h`` (s) that recorded ``columns``."""
    rows = int(acc[ACCUMULATORS["rows"]])
    count = {"row": rows, "interval": acc[ACCUMULATORS["intervals"]]}
    duration = (t0 + (rows - 1) * h) - (t0 + 0 * h) if rows > 1 else 0.0

    def value(f: Figure, channel: str | None, cols: tuple[str, ...]):
        if not all(c in columns for c in cols):
            return f.reduction.missing
        return f.reduction.of_accumulators(
            {s: acc[ACCUMULATORS[_slot(f, channel, s)]] for s in f.reduction.slots},
            count[f.reduction.per], duration)

    out: dict[str, Any] = {"rows": rows, **_figures(value)}
    k = int(acc[ACCUMULATORS["div_step"]])
    out["divergence"] = None
    if k >= 0:
        t = t0 + k * h
        what = divergence_message(DIVERGENCE_SIGNALS[int(acc[ACCUMULATORS["div_signal"]])],
                                  float(acc[ACCUMULATORS["div_value"]]),
                                  float(acc[ACCUMULATORS["max_position_error"]]))
        out["divergence"] = {"time": t, "message": f"diverged at t = {t:.6g} s: {what}"}
    return out


def altitude_figures(result, settle_time: float, tolerance: float,
                     changes=()) -> dict[str, Any]:
    """The altitude-error figures of the robustness table (``quadcosim
    compare``), from the recorded rows; ``e_z = z_ref - z`` (m).

    ``rmse_z``; ``max_abs_z_after`` (largest |e_z| at or after
    ``settle_time``, NaN if the run ends before); and for each time T of
    ``changes`` within the run (a payload picked up or dropped), over the
    window from T to the next change or the end: ``peak`` (largest |e_z|)
    and ``recovery_s``, the time from T after which |e_z| stays within
    ``tolerance`` to the end of the window (0: never left it; inf: still
    outside at the window's end).
    """
    t = result.time
    e = np.abs(result["z_ref"] - result["z"]) if len(t) else np.zeros(0)
    after = e[t >= settle_time - 1e-9]
    out: dict[str, Any] = {
        "rmse_z": float(math.sqrt(np.mean(e * e))) if e.size else math.nan,
        "max_abs_z_after": float(after.max()) if after.size else math.nan,
        "settle_time": float(settle_time), "tolerance": float(tolerance), "changes": [],
    }
    inside = [c for c in changes if t.size and t[0] <= c <= t[-1]]
    for i, c in enumerate(inside):
        end = inside[i + 1] if i + 1 < len(inside) else math.inf
        w = (t >= c - 1e-9) & (t < end - 1e-9)
        tw, ew = t[w], e[w]
        outside = np.flatnonzero(ew > tolerance)
        if not outside.size:
            recovery = 0.0
        elif outside[-1] == ew.size - 1:
            recovery = math.inf
        else:
            recovery = float(tw[outside[-1] + 1] - c)
        out["changes"].append({"time": float(c), "peak": float(ew.max()) if ew.size else math.nan,
                               "recovery_s": recovery})
    return out
