"""The compiled engine: the declared diagram run by one generated loop (C or numba).

:func:`run_compiled` has the contract of :func:`cosim.master.run_diagram`
(the same execution order, rows, columns, partial results and error
records) for a diagram whose blocks all have a compiled form or are FMUs
(``cosim.fmi.block.FMUBlock``: their calls at their place in the order,
as the plant's) (:func:`missing_compiled_forms`) and whose plant is an
:class:`FMUPlant`.
The FMU stays an FMU: it is instantiated, initialised and freed through fmpy
as by the Python master, and the loop calls the instance's set, doStep and
get functions (FMI 2.0 ``fmi2SetReal`` ..., FMI 3.0 ``fmi3SetFloat64`` ...)
through their C function pointers.

The loop has two targets generated from the same schedule, giving the
same numbers bit for bit: C (:mod:`cosim.compiled.cloop`: the laws
translated by :mod:`cosim.ccode`, built once with the machine's ``cc``,
called through ctypes; a run imports no numba) and numba
(:mod:`cosim.compiled.codegen`). :func:`loop_target` says which:
``$QUADCOSIM_LOOP_TARGET`` ``"c"``, ``"numba"`` or ``"auto"`` (the default:
C when a C compiler is there and every law translates, else numba, the
reason in the result's ``meta["engine_target_fallback"]``);
``meta["engine_target"]`` names the target that ran.

Recording: ``record="full"`` keeps every row (``record_every=k``: every k-th
communication point, from the first); ``record="summary"`` keeps no row,
only the figures of :mod:`cosim.metrics` accumulated step by step (memory
independent of the run's length).
"""
from __future__ import annotations

import math
import os
import time as _time
from typing import Any, Callable, NamedTuple

import numpy as np

from controllers.block import NonFiniteInput

from ..checks import ConfigError
from ..diagram import Diagram
from ..fmi.block import FMUBlock
from ..fmi.instance import FMUError
from ..master import DiagramError, Schedule, error_record
from ..metrics import drop_last_interval, new_accumulators, summary_of_accumulators
from ..plant import FMUPlant
from ..recorder import SimulationResult
from .cloop import CTargetError, block_shape, c_compiler, load_c_loop
from .codegen import NumbaLibrary, cache_dir, load_loop, loop_source
from .laws import has_compiled_form, numba_state

__all__ = ["missing_compiled_forms", "run_compiled", "loop_target", "RECORD_MODES", "TARGETS"]

RECORD_MODES = ("full", "summary")
#: the loop's targets (``$QUADCOSIM_LOOP_TARGET``)
TARGETS = ("auto", "c", "numba")


class _Plan(NamedTuple):
    """What a diagram's structure fixes: the slots, the order, the loop."""

    names: list[str]  # slot -> recorded column name (slot 0: time)
    slices: dict[str, tuple[int, int]]  # block -> its outputs' slots
    lead_columns: list[int]
    order: list[str]  # execution order, the plant left out
    columns: dict[str, int]  # column name -> slot
    loop: Any  # cloop.LoopLibrary or codegen.NumbaLibrary: .bind(), .target
    fallback: str | None  # why "auto" took numba


_PLANS: dict[tuple, _Plan] = {}


def _structure(d: Diagram) -> tuple:
    """A key of everything the schedule and the loop depend on (not the values)."""
    return (tuple((name, type(b), getattr(b, "law", None), tuple(b.inputs), tuple(b.outputs),
                   d.rates.get(name, 1), _fmi_version(b)) for name, b in d.blocks.items()),
            tuple(d.connections), d.plant, tuple(sorted(d.aliases.items())), tuple(sorted(d.lead)),
            tuple(block_shape(b) for b in d.blocks.values() if has_compiled_form(b)),
            loop_target(), c_compiler())


def loop_target() -> str:
    """``$QUADCOSIM_LOOP_TARGET`` (``"auto"`` when unset), checked (a
    :class:`~cosim.checks.ConfigError`, the command line's one-line error)."""
    target = os.environ.get("QUADCOSIM_LOOP_TARGET", "auto")
    if target not in TARGETS:
        raise ConfigError("$QUADCOSIM_LOOP_TARGET", target, f"must be one of {TARGETS}")
    return target


def _fmi_version(block) -> int | None:
    fmi = getattr(block, "fmi", None)
    return getattr(fmi, "version", None)


def _plan(d: Diagram) -> _Plan:
    """The schedule and the compiled loop of ``d`` (memoized by its structure)."""
    key = _structure(d)
    plan = _PLANS.get(key)
    if plan is None:
        schedule = Schedule(d)
        order = [b for b in schedule.order if b != d.plant]
        fmus = {name: _fmi_version(d.blocks[name]) for name in order
                if isinstance(d.blocks[name], FMUBlock)}
        laws = [(name, None if name in fmus else d.blocks[name].law) for name in order]
        columns = {name: i for i, name in enumerate(schedule.names) if i > 0}
        version = _fmi_version(d.blocks[d.plant]) if d.plant is not None else None
        loop, fallback = _c_loop(schedule, version or 2, fmus, [d.blocks[b] for b in order])
        if loop is None:
            if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
                raise ConfigError("$NUMBA_DISABLE_JIT", os.environ["NUMBA_DISABLE_JIT"],
                                  "the compiled engine's numba target does not run with it"
                                  + (f" ({fallback})" if fallback else "")
                                  + ": unset it, or use engine='python'")
            loop = NumbaLibrary(load_loop(loop_source(schedule, version or 2, fmus), laws))
        plan = _PLANS[key] = _Plan(list(schedule.names), dict(schedule.slices),
                                   list(schedule.lead_columns), order, columns, loop, fallback)
    return plan


def _c_loop(schedule: Schedule, version: int, fmus: dict[str, int], blocks: list):
    """``(the C target's loop or None, why not)`` as :func:`loop_target` says."""
    target = loop_target()
    if target == "numba":
        return None, None
    why = None if c_compiler() else f"no C compiler ({os.environ.get('CC', 'cc')} not found)"
    if why is None:
        try:
            return load_c_loop(schedule, version, fmus, blocks, cache_dir()), None
        except CTargetError as exc:
            why = f"C target: {exc}"
    if target == "c":
        raise ConfigError("$QUADCOSIM_LOOP_TARGET", target, why)
    return None, why


def missing_compiled_forms(d: Diagram) -> list[str]:
    """Names of the blocks the compiled engine cannot run (no compiled form
    and not an :class:`~cosim.fmi.block.FMUBlock`; for the plant: not an
    :class:`FMUPlant`, FMI 2.0 or 3.0)."""
    out = []
    for name, block in d.blocks.items():
        ok = (isinstance(block, FMUPlant) if name == d.plant else
              has_compiled_form(block) or isinstance(block, FMUBlock))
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
    _check_run(d, record, record_every)
    n_steps = int(round((stop_time - start_time) / step))
    plan = _plan(d)
    every = record_every if record == "full" else 0
    run = _Run(plan, n_steps, every, max_position_error)
    for b in d.blocks.values():
        b.reset()
    blocks = [d.blocks[name] for name in plan.order]
    states = [None if isinstance(b, FMUBlock) else numba_state(b) for b in blocks]
    plant = d.blocks[d.plant] if d.plant is not None else None
    started = False
    wall0 = _time.perf_counter()
    run.start_blocks(blocks, start_time, stop_time, step)
    if plant is not None and run.error is None:
        started = run.start_plant(plant, plan.slices[d.plant], start_time, stop_time, step)
    try:
        if run.error is None:
            loop = plan.loop.bind(run.calls, blocks, states)
            run.steps(plant, blocks, loop, start_time, step, progress, chunk)
    except NonFiniteInput as exc:
        k = int(run.info[0])
        run.error = error_record(exc, start_time + k * step, k)
        run.drop_last_interval(k)
    finally:
        for b, s in zip(blocks, states):
            if s is not None:
                b.state[:] = s.tolist()
        if started:
            run.finish_plant(plant, start_time, step)
        run.finish_blocks(start_time, step)
    wall = _time.perf_counter() - wall0
    rows = int(run.info[3])
    info_meta = dict(meta or {})
    info_meta.update({"start_time": start_time, "stop_time": stop_time, "step": step,
                      "n_steps": n_steps, "rows": rows, "wall_time": wall,
                      "order": plan.order + ([d.plant] if d.plant else []),
                      "record": record, "record_every": record_every,
                      "max_position_error": max_position_error,
                      "engine_target": plan.loop.target})
    if plan.fallback:
        info_meta["engine_target_fallback"] = plan.fallback
    result = SimulationResult(names=list(plan.names), data=run.buf[:rows],
                              status="complete" if run.error is None else "partial",
                              error=run.error, meta=info_meta)
    if run.do_acc:
        result.summary = summary_of_accumulators(run.acc, plan.columns, start_time, step)
    return result


def _check_run(d: Diagram, record: str, record_every: int) -> None:
    """Refuse a diagram the compiled engine cannot run, or a bad recording."""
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


class _Run:
    """The arrays one compiled run fills and its error: ``values`` (the
    slots), ``buf`` (the rows kept: every ``every``-th, none for 0), ``acc``
    (the accumulators of :mod:`cosim.metrics`, when ``do_acc``), ``info``
    (the loop's step, failed FMI call, its status, rows written, whose
    call, the block whose law met a non-finite input: ``cloop``'s))."""

    def __init__(self, plan: _Plan, n_steps: int, every: int, max_position_error: float):
        self.plan = plan
        self.n_steps = n_steps
        self.every = every
        self.do_acc = every != 1
        n_rows = n_steps // every + 1 if every else 0
        # column-major: each signal's rows contiguous, as the Parquet writer takes them
        self.buf = np.empty((n_rows, len(plan.names)), order="F")  # every row written whole, but
        self.buf[:, plan.lead_columns] = np.nan  # the applied inputs after a step that did not run
        self.acc = new_accumulators(max_position_error)
        self.info = np.zeros(6, dtype=np.int64)
        self.values = np.zeros(len(plan.names))
        self.calls: tuple = (0,)
        self.error: dict[str, Any] | None = None
        self.running: list = []  # the FMU blocks started

    def start_blocks(self, blocks: list, start_time: float, stop_time: float,
                     step: float) -> None:
        """Start the FMU blocks of ``blocks`` (one refused: the error, no row)."""
        for b in blocks:
            if isinstance(b, FMUBlock):
                try:
                    b.start(start_time, stop_time, step)
                except FMUError as exc:
                    self.error = error_record(exc, start_time, 0)
                    return
                self.running.append(b)

    def finish_blocks(self, start_time: float, step: float) -> None:
        """Terminate the FMU blocks started; the first error if the run had none."""
        for b in self.running:
            self.finish_plant(b, start_time, step, f"block {b.name!r}")

    def start_plant(self, plant, outputs: tuple[int, int], start_time: float,
                    stop_time: float, step: float) -> bool:
        """Start the FMU and take its initial outputs and C calls; whether it
        started (refused at start: an error and no row)."""
        started = False
        try:
            plant.start(start_time, stop_time, step)
            started = True
            self.values[outputs[0]:outputs[1]] = plant.initial_outputs()
            self.calls = plant.compiled_calls()
        except FMUError as exc:
            self.error = error_record(exc, start_time, 0)
        return started

    def steps(self, plant, blocks: list, loop: Callable, start_time: float, step: float,
              progress: Callable[[int, int], None] | None, chunk: int) -> None:
        """Run the loop over every step (in chunks of ``chunk`` with a
        ``progress`` callback) with ``loop`` (bound to the run); a failed FMI call (of the plant, or of the
        FMU among ``blocks`` that ``info[4]`` names) becomes the error."""
        n_steps = self.n_steps
        bounds = ([(0, n_steps + 1)] if progress is None else
                  [(k0, min(k0 + chunk, n_steps + 1)) for k0 in range(0, n_steps + 1, chunk)])
        for k0, k1 in bounds:
            stopped = loop(k0, k1, start_time, step, n_steps, self.every, self.do_acc,
                           self.values, self.buf, self.acc, self.info)
            if stopped < k1:  # an FMI call failed
                k = int(self.info[0])
                t = start_time + k * step
                fmu = blocks[int(self.info[4]) - 1] if self.info[4] else plant
                fmi = fmu.fmi
                function = (fmi.SET, fmi.STEP, fmi.GET)[int(self.info[1]) - 1]
                self.error = error_record(FMUError(function, int(self.info[2]), t,
                                                   list(fmu.messages), fmi.owner), t, k)
                return
            if progress is not None:
                progress(k1 - 1, n_steps)

    def drop_last_interval(self, k: int) -> None:
        """After a block failed at step k: the Python master's recorder leaves the
        applied inputs of the last recorded row (step k - 1) unknown (NaN); do the
        same here, in the rows and in the accumulated figures."""
        if k < 1:
            return
        if self.every and (k - 1) % self.every == 0:
            self.buf[(k - 1) // self.every, self.plan.lead_columns] = np.nan
        if self.do_acc:
            drop_last_interval(self.acc, self.plan.columns)

    def finish_plant(self, plant, start_time: float, step: float,
                     what: str = "the plant") -> None:
        """Terminate the FMU (the plant, or the block ``what``); its error if
        the run had none."""
        try:
            plant.finish()
        except Exception as exc:  # noqa: BLE001
            if self.error is None:
                k = int(self.info[0])
                self.error = error_record(exc, start_time + k * step, k)
                self.error["message"] = f"while terminating {what}: {exc}"
