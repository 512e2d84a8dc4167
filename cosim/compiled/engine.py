"""The compiled engine: the declared diagram run by a loop that numba compiled.

:func:`run_compiled` has the contract of :func:`cosim.master.run_diagram`
(the same execution order, rows, columns, partial results and error
records) for a diagram whose blocks all have a compiled form
(:func:`missing_compiled_forms`) and whose plant is an :class:`FMUPlant`.
The FMU stays an FMU: it is instantiated, initialised and freed through fmpy
as by the Python master, and the loop calls the instance's set, doStep and
get functions (FMI 2.0 ``fmi2SetReal`` ..., FMI 3.0 ``fmi3SetFloat64`` ...)
through their C function pointers.

Recording: ``record="full"`` keeps every row (``record_every=k``: every k-th
communication point, from the first); ``record="summary"`` keeps no row,
only the figures of :mod:`cosim.metrics` accumulated step by step (memory
independent of the run's length).
"""
from __future__ import annotations

import math
import time as _time
from typing import Any, Callable, NamedTuple

import numpy as np

from controllers.block import NonFiniteInput

from ..diagram import Diagram
from ..fmi.instance import FMUError
from ..master import CompiledDiagram, DiagramError, error_record
from ..metrics import AXES, DIVERGENCE_SIGNALS, INPUTS, divergence_message
from ..plant import FMUPlant
from ..recorder import SimulationResult
from .codegen import ACC, load_loop, loop_source
from .laws import has_compiled_form, numba_constants, numba_state

__all__ = ["missing_compiled_forms", "run_compiled", "RECORD_MODES"]

RECORD_MODES = ("full", "summary")


class _Plan(NamedTuple):
    """What a diagram's structure fixes: the slots, the order, the loop."""

    names: list[str]  # slot -> recorded column name (slot 0: time)
    slices: dict[str, tuple[int, int]]  # block -> its outputs' slots
    lead_columns: list[int]
    order: list[str]  # execution order, the plant left out
    columns: dict[str, int]  # column name -> slot
    loop: Any


_PLANS: dict[tuple, _Plan] = {}


def _structure(d: Diagram) -> tuple:
    """A key of everything the schedule and the loop depend on (not the values)."""
    return (tuple((name, type(b), getattr(b, "law", None), tuple(b.inputs), tuple(b.outputs),
                   d.rates.get(name, 1), _fmi_version(b)) for name, b in d.blocks.items()),
            tuple(d.connections), d.plant, tuple(sorted(d.aliases.items())), tuple(sorted(d.lead)))


def _fmi_version(block) -> int | None:
    fmi = getattr(block, "fmi", None)
    return getattr(fmi, "version", None)


def _plan(d: Diagram) -> _Plan:
    """The schedule and the compiled loop of ``d`` (memoized by its structure)."""
    key = _structure(d)
    plan = _PLANS.get(key)
    if plan is None:
        cd = CompiledDiagram(d)
        order = [b for b in cd.order if b != d.plant]
        laws = [(name, d.blocks[name].law) for name in order]
        plant_slots = None
        if d.plant is not None:
            pa, pz = cd.slices[d.plant]
            plant_slots = (cd.input_slots[d.plant], list(range(pa, pz)))
        columns = {name: i for i, name in enumerate(cd.names) if i > 0}
        version = _fmi_version(d.blocks[d.plant]) if d.plant is not None else None
        loop = load_loop(loop_source(cd, laws, plant_slots, d.rates, columns, version or 2), laws)
        plan = _PLANS[key] = _Plan(list(cd.names), dict(cd.slices), list(cd.lead_columns),
                                   order, columns, loop)
    return plan


def missing_compiled_forms(d: Diagram) -> list[str]:
    """Names of the blocks the compiled engine cannot run (no compiled form;
    for the plant: not an :class:`FMUPlant`, FMI 2.0 or 3.0)."""
    out = []
    for name, block in d.blocks.items():
        ok = (isinstance(block, FMUPlant) if name == d.plant else has_compiled_form(block))
        if not ok:
            out.append(name)
    return out


def run_compiled(d: Diagram, start_time: float, stop_time: float, step: float, *,
                 record: str = "full", record_every: int = 1,
                 max_position_error: float = math.inf,
                 progress: Callable[[int, int], None] | None = None, chunk: int = 1000,
                 meta: dict[str, Any] | None = None) -> SimulationResult:
    """Co-simulate ``d`` from ``start_time`` to ``stop_time`` at ``step`` (s).

    Parameters
    ----------
    record : ``"full"`` (rows) or ``"summary"`` (the figures only)
    record_every : with ``"full"``, keep every k-th row (k >= 1)
    max_position_error : divergence bound (m) of the accumulated figures
    progress, chunk : callback ``(k, n_steps)`` every ``chunk`` steps (the loop
        then runs in chunks; without a callback it runs in one call)

    Returns
    -------
    SimulationResult
        Rows as :func:`cosim.master.run_diagram` records them (none for
        ``"summary"``), and ``summary``: the figures of :mod:`cosim.metrics`
        when ``record="summary"`` or ``record_every > 1`` (None otherwise:
        :meth:`SimulationResult.metrics` computes them from the rows).
    """
    missing = missing_compiled_forms(d)
    if missing:
        raise DiagramError("the compiled engine cannot run block" + "s" * (len(missing) > 1)
                           + " " + ", ".join(f"{m!r} ({type(d.blocks[m]).__name__})"
                                             for m in missing)
                           + ": no compiled form (use engine='python' or 'auto')")
    if record not in RECORD_MODES:
        raise ValueError(f"record must be one of {RECORD_MODES}, got {record!r}")
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
        raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
    n_steps = int(round((stop_time - start_time) / step))
    plan = _plan(d)
    loop, order, columns, n_values = plan.loop, plan.order, plan.columns, len(plan.names)
    plant_name = d.plant
    plant = d.blocks[plant_name] if plant_name is not None else None
    if plant is not None:
        pa, pz = plan.slices[plant_name]

    every = record_every if record == "full" else 0
    do_acc = every != 1
    n_rows = n_steps // every + 1 if every else 0
    buf = np.empty((n_rows, n_values))  # every row is written whole, but
    buf[:, plan.lead_columns] = np.nan  # the applied inputs after a step that did not run
    acc = np.zeros(len(ACC))
    acc[ACC["div_step"]] = -1.0
    acc[ACC["max_position_error"]] = max_position_error
    info = np.zeros(4, dtype=np.int64)
    values = np.zeros(n_values)
    for b in d.blocks.values():
        b.reset()
    blocks = [d.blocks[name] for name in order]
    args = []
    states = []
    for b in blocks:
        states.append(numba_state(b))
        args += [numba_constants(b), states[-1]]

    error = None
    started = False
    calls = (0,)
    wall0 = _time.perf_counter()
    if plant is not None:
        try:
            plant.start(start_time, stop_time, step)
            started = True
            values[pa:pz] = plant.initial_outputs()
            calls = plant.compiled_calls()
        except FMUError as exc:  # refused at start: a partial result with no row
            error = error_record(exc, start_time, 0)
    try:
        bounds = ([(0, n_steps + 1)] if progress is None else
                  [(k0, min(k0 + chunk, n_steps + 1)) for k0 in range(0, n_steps + 1, chunk)])
        for k0, k1 in bounds if error is None else ():
            stopped = loop(k0, k1, start_time, step, n_steps, every, do_acc, values, buf, acc,
                           info, calls, *args)
            if stopped < k1:  # an FMI call failed
                k = int(info[0])
                t = start_time + k * step
                fmi = plant.fmi
                function = (fmi.SET, fmi.STEP, fmi.GET)[int(info[1]) - 1]
                error = error_record(FMUError(function, int(info[2]), t, list(plant.messages)),
                                     t, k)
                break
            if progress is not None:
                progress(k1 - 1, n_steps)
    except NonFiniteInput as exc:
        k = int(info[0])
        error = error_record(exc, start_time + k * step, k)
        _drop_last_interval(k, every, buf, acc, plan.lead_columns, do_acc, columns)
    finally:
        for b, s in zip(blocks, states):
            b.state[:] = s.tolist()
        if started:
            try:
                plant.finish()
            except Exception as exc:  # noqa: BLE001
                if error is None:
                    k = int(info[0])
                    error = error_record(exc, start_time + k * step, k)
                    error["message"] = f"while terminating the plant: {exc}"
    wall = _time.perf_counter() - wall0
    rows = int(info[3])
    info_meta = dict(meta or {})
    info_meta.update({"start_time": start_time, "stop_time": stop_time, "step": step,
                      "n_steps": n_steps, "rows": rows, "wall_time": wall,
                      "order": order + ([plant_name] if plant_name else []),
                      "record": record, "record_every": record_every,
                      "max_position_error": max_position_error})
    result = SimulationResult(names=list(plan.names), data=buf[:rows],
                              status="complete" if error is None else "partial", error=error,
                              meta=info_meta)
    if do_acc:
        result.summary = _summary(acc, columns, start_time, step)
    return result


def _drop_last_interval(k: int, every: int, buf, acc, lead: list[int], do_acc: bool,
                        columns: dict[str, int]) -> None:
    """After a block failed at step k: the Python master's recorder leaves the
    applied inputs of the last recorded row (step k - 1) unknown (NaN); do the
    same here, in the rows and in the accumulated figures."""
    if k < 1:
        return
    if every and (k - 1) % every == 0:
        buf[(k - 1) // every, lead] = np.nan
    if do_acc:
        acc[ACC["intervals"]] -= 1.0
        for u in INPUTS:
            if f"{u}_applied" in columns:
                last = acc[ACC[f"last_applied_{u}"]]
                acc[ACC[f"sum_applied2_{u}"]] -= last * last


def _summary(acc: np.ndarray, columns: dict[str, int], t0: float, h: float) -> dict[str, Any]:
    """The figures of cosim.metrics from the accumulators."""
    nan = math.nan
    rows = int(acc[ACC["rows"]])
    out: dict[str, Any] = {"rows": rows}
    has = columns.__contains__
    out["rmse"] = {a: math.sqrt(acc[ACC[f"sum_e2_{a}"]] / rows)
                   if rows and has(a) and has(f"{a}_ref") else nan for a in AXES}
    out["max_abs_error"] = {a: float(acc[ACC[f"max_e_{a}"]])
                            if rows and has(a) and has(f"{a}_ref") else nan for a in AXES}
    n = acc[ACC["intervals"]]
    out["rms_applied"] = {u: math.sqrt(acc[ACC[f"sum_applied2_{u}"]] / n)
                          if n > 0 and has(f"{u}_applied") else nan for u in INPUTS}
    duration = (t0 + (rows - 1) * h) - (t0 + 0 * h) if rows > 1 else 0.0
    out["chattering"] = {u: float(acc[ACC[f"sum_dcmd_{u}"]]) / duration
                         if duration > 0 and has(f"{u}_cmd") else nan for u in INPUTS}
    out["saturated_steps"] = int(acc[ACC["saturated"]])
    out["guarded_steps"] = int(acc[ACC["guarded"]])
    k = int(acc[ACC["div_step"]])
    if k >= 0:
        t = t0 + k * h
        what = divergence_message(DIVERGENCE_SIGNALS[int(acc[ACC["div_signal"]])],
                                  float(acc[ACC["div_value"]]), float(acc[ACC["max_position_error"]]))
        out["divergence"] = {"time": t, "message": f"diverged at t = {t:.6g} s: {what}"}
    else:
        out["divergence"] = None
    return out
