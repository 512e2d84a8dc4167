"""The master algorithm: execution order, schedule, fixed-step loop.

Execution order. Every connection ``a.out -> b.in`` means ``a`` runs before
``b`` in a communication step, except connections out of the plant: the
plant's outputs are those of the last communication point (the FMU has
already advanced to ``t_k``), so the plant is a source for ordering purposes,
and it runs last (``doStep`` from ``t_k`` to ``t_k + h`` with the inputs just
computed). What is left must be acyclic; an algebraic loop is refused with
the ports that form it, and so is an unconnected or doubly connected input.

Schedule. Every port value has a slot; slot 0 is the time, and each block's
outputs occupy a contiguous range of slots. The schedule is compiled once per
run into a small generated Python function in which every slot is a local
variable and each block is one line, ``[v17, v18] = step_i(t, v1, v4, ...)``,
followed by one ``struct.pack_into`` of all slots into the recorder's
preallocated array and the plant's step. The loop creates no lists or arrays
of its own (the tuples returned by the blocks are the block protocol's);
there is no per-step dispatch over a schedule list. Between chunks of steps
the slots live in one flat Python list, ``values``. :class:`PythonLoop`
writes that function; its base :class:`LoopGenerator` (slot names, the step
loop, one line per block at its rate, then the row and the plant's step) is
shared with the compiled engine's loop (``cosim.compiled.codegen``).
"""
from __future__ import annotations

import math
import struct
import sys
import time as _time
from typing import Any, Callable

from .diagram import Diagram, _split
from .recorder import Recorder, SimulationResult

__all__ = ["DiagramError", "execution_order", "Schedule", "LoopGenerator", "run_diagram",
           "error_record", "tty_progress"]


class DiagramError(ValueError):
    """The diagram cannot be scheduled (unknown port, unconnected input, loop)."""


def _check_ports(d: Diagram) -> dict[tuple[str, str], tuple[str, str]]:
    """Map every destination (block, input) to its source (block, output)."""
    sources: dict[tuple[str, str], tuple[str, str]] = {}
    for src, dst in d.connections:
        sb, sp = _split(src)
        db, dp = _split(dst)
        for b, ref in ((sb, src), (db, dst)):
            if b not in d.blocks:
                raise DiagramError(f"connection {src} -> {dst}: no block {b!r} "
                                   f"(blocks: {', '.join(d.blocks)})")
        if sp not in d.blocks[sb].outputs:
            raise DiagramError(f"connection {src} -> {dst}: block {sb!r} has no output {sp!r} "
                               f"(outputs: {', '.join(d.blocks[sb].outputs)})")
        if dp not in d.blocks[db].inputs:
            raise DiagramError(f"connection {src} -> {dst}: block {db!r} has no input {dp!r} "
                               f"(inputs: {', '.join(d.blocks[db].inputs)})")
        if (db, dp) in sources:
            other = "%s.%s" % sources[(db, dp)]
            raise DiagramError(f"input {dst} is connected twice: from {other} and from {src}")
        sources[(db, dp)] = (sb, sp)
    missing = [f"{b}.{p}" for b, blk in d.blocks.items() for p in blk.inputs
               if (b, p) not in sources]
    if missing:
        raise DiagramError("unconnected input" + ("s" if len(missing) > 1 else "") + ": "
                           + ", ".join(missing))
    if d.plant is not None and d.plant not in d.blocks:
        raise DiagramError(f"the plant {d.plant!r} is not a block of the diagram")
    return sources


def execution_order(d: Diagram) -> list[str]:
    """Block names in execution order (the plant last); raises DiagramError."""
    sources = _check_ports(d)
    names = [b for b in d.blocks if b != d.plant]
    # edges: src block -> dst block, with the port pairs that make them
    deps: dict[str, dict[str, list[str]]] = {b: {} for b in names}
    for (db, dp), (sb, sp) in sources.items():
        if db == d.plant or sb == d.plant:
            continue
        deps[db].setdefault(sb, []).append(f"{sb}.{sp} -> {db}.{dp}")
    order: list[str] = []
    done: set[str] = set()
    remaining = list(names)
    while remaining:
        progressed = False
        for b in list(remaining):
            if all(s in done for s in deps[b]):
                order.append(b)
                done.add(b)
                remaining.remove(b)
                progressed = True
        if not progressed:
            raise DiagramError("algebraic loop (a cycle without the plant's delay): "
                               + "; ".join(_find_cycle(remaining, deps)))
    if d.plant is not None:
        order.append(d.plant)
    return order


def _find_cycle(nodes: list[str], deps: dict[str, dict[str, list[str]]]) -> list[str]:
    node_set = set(nodes)
    # Follow dependencies inside the unresolved set until a node repeats.
    path = [nodes[0]]
    seen = {nodes[0]: 0}
    while True:
        cur = path[-1]
        nxt = next(s for s in deps[cur] if s in node_set)
        if nxt in seen:
            cyc = path[seen[nxt]:] + [nxt]
            break
        seen[nxt] = len(path)
        path.append(nxt)
    # cyc lists consumers then their sources; report in flow direction.
    cyc = cyc[::-1]
    return [deps[b][a][0] for a, b in zip(cyc, cyc[1:])]


class Schedule:
    """A diagram's schedule: its execution order, value slots and the slots of each block's inputs."""

    def __init__(self, d: Diagram):
        self.diagram = d
        self.order = execution_order(d)
        sources = _check_ports(d)
        slot: dict[tuple[str, str], int] = {}
        self.slices: dict[str, tuple[int, int]] = {}
        n = 1  # slot 0 holds the time
        columns = {(b, p): c for b, p, c in d.column_names()}
        # Slots in declaration order so that the recorded columns follow it.
        for bname, blk in d.blocks.items():
            a = n
            for p in blk.outputs:
                slot[(bname, p)] = n
                n += 1
            self.slices[bname] = (a, n)
        self.n_values = n
        self.names = ["time"] + [None] * (n - 1)
        for (b, p), i in slot.items():
            self.names[i] = columns[(b, p)]
        self.input_slots = {
            b: [slot[sources[(b, p)]] for p in d.blocks[b].inputs] for b in d.blocks
        }
        self.lead_columns = [slot[_split(ref)] for ref in sorted(d.lead)]


class LoopGenerator:
    """What the generated loops of both engines share (after brian2's
    ``codegen/generators/base.py``): the value slot ``j`` is the local
    variable ``v{j}``, the steps ``k0 .. k1-1`` run in ``for k in range(k0,
    k1)`` at the time ``t = t0 + k * h``, each block is one line in execution
    order (under ``if k % rate == 0:`` if it runs every ``rate``-th step), then
    the row, then the plant's step (``if k < last:``).

    A target says only what differs: ``begin`` (the signature and the slots'
    reading; returns the indentation depth of the step loop), ``begin_step``,
    ``call`` (a block's line), ``record`` (the row), ``plant_step`` and
    ``end`` (the slots' writing back). ``blocks`` maps the line number of a
    block's call to the block's name.
    """

    def __init__(self, schedule: Schedule):
        self.schedule = schedule
        self.plant = schedule.diagram.plant
        self.order = [b for b in schedule.order if b != self.plant]
        self.slots = list(range(1, schedule.n_values))
        self.lines: list[str] = []
        self.blocks: dict[int, str] = {}

    @staticmethod
    def variables(slots) -> str:
        """``v1, v4, v5``: the variables of ``slots``."""
        return ", ".join(f"v{j}" for j in slots)

    @staticmethod
    def arguments(slots) -> str:
        """``, v1, v4``: the variables of ``slots`` as arguments after the time."""
        return "".join(f", v{j}" for j in slots)

    def emit(self, depth: int, line: str) -> None:
        self.lines.append("    " * depth + line)

    def source(self) -> str:
        """The loop's source."""
        depth = self.begin()
        self.emit(depth, "for k in range(k0, k1):")
        self.begin_step(depth + 1)
        self.emit(depth + 1, "t = t0 + k * h")
        rates = self.schedule.diagram.rates
        for i, name in enumerate(self.order):
            rate = rates.get(name, 1)
            self.block(depth + 1, i, name, None if rate == 1 else f"k % {rate} == 0")
        self.record(depth + 1)
        if self.plant is not None:
            self.plant_step(depth + 1)
        self.end()
        return "\n".join(self.lines) + "\n"

    def block(self, depth: int, i: int, name: str, condition: str | None) -> None:
        """The line of the i-th block ``name`` (under ``if condition:``)."""
        if condition is not None:
            self.emit(depth, f"if {condition}:")
            depth += 1
        a, z = self.schedule.slices[name]
        self.emit(depth, self.call(i, name, self.schedule.input_slots[name], range(a, z)))
        self.blocks[len(self.lines)] = name

    def begin_step(self, depth: int) -> None:
        """What a step does first (nothing here)."""

    def checked_calls(self, depth: int, calls, owner: int) -> None:
        """The compiled targets' FMI calls: each ``(code, call)`` of ``calls`` as
        ``st = call``; a status above 1 (error, fatal) stores the call's code, the
        status and the ``owner`` (0: the plant) in ``info``, the slots (the
        target's ``store_slots``) and returns the step."""
        for code, call in calls:
            self.emit(depth, f"st = {call}")
            self.emit(depth, "if st > 1:")
            self.emit(depth + 1, f"info[1] = {code}")
            self.emit(depth + 1, "info[2] = st")
            if owner:
                self.emit(depth + 1, f"info[4] = {owner}")
            self.store_slots(depth + 1)
            self.emit(depth + 1, "return k")

    def buffered_row(self, depth: int, time_cell: str, cell) -> None:
        """The compiled targets' row: every ``every``-th step from ``next_k``, the
        time into ``time_cell`` and slot ``j`` into ``cell(j)`` (every slot but
        the lead columns, written after the plant's step), then what the row
        adds to the figures (the target's ``_accumulate``)."""
        self.emit(depth, "row = -1")
        self.emit(depth, "if k == next_k:")
        self.emit(depth + 1, "row = nrow")
        self.emit(depth + 1, f"{time_cell} = t")
        for j in self.slots:
            if j not in self.lead:
                self.emit(depth + 1, f"{cell(j)} = v{j}")
        for line in ("nrow += 1", "next_k += every", "info[3] = nrow"):
            self.emit(depth + 1, line)
        self._accumulate(depth, "row")


class PythonLoop(LoopGenerator):
    """The Python master's loop: the blocks' ``step`` as globals ``f<i>``, the
    row packed into the recorder's array, the step index and the rows written
    attached to an exception; ``checked``: every block's number of outputs
    verified."""

    def __init__(self, schedule: Schedule, checked: bool = False):
        super().__init__(schedule)
        self.checked = checked
        self.env: dict[str, Any] = {"_check": _check_outputs}

    def begin(self) -> int:
        self.emit(0, "def loop(values, k0, k1, t0, h, last, pack, mem, row_bytes):")
        self.emit(1, f"[_{self.arguments(self.slots)}] = values")
        self.emit(1, "done = k0")
        self.emit(1, "k = k0")
        self.emit(1, "try:")
        return 2

    def call(self, i: int, name: str, inputs: list[int], outputs: range) -> str:
        self.env[f"f{i}"] = self.schedule.diagram.blocks[name].step
        args, outs = self.arguments(inputs), self.variables(outputs)
        if self.checked:
            self.env[f"n{i}"] = name
            return f"o = f{i}(t{args}); _check(n{i}, o, {len(outputs)}); [{outs}] = o"
        return f"[{outs}] = f{i}(t{args})"

    def record(self, depth: int) -> None:
        self.emit(depth, f"pack(mem, k * row_bytes, t{self.arguments(self.slots)})")
        self.emit(depth, "done = k + 1")

    def plant_step(self, depth: int) -> None:
        self.block(depth, len(self.order), self.plant, "k < last")

    def end(self) -> None:
        self.emit(1, "except Exception as exc:")
        self.emit(2, "exc._cosim_k = k")
        self.emit(2, "exc._cosim_rows = done")
        self.emit(2, "raise")
        self.emit(1, f"values[1:] = [{self.variables(self.slots)}]")


def _generate_loop(schedule: Schedule, checked: bool = False):
    """Compile the schedule into one Python function (no per-step dispatch).

    The generated function runs steps ``k0 .. k1-1``. In it every value slot
    ``i`` is a local variable ``v{i}`` (the cheapest storage in CPython), so
    each block call is a line ``[v17, v18] = f2(t, v1, v4)``; the slots are
    read from ``values`` on entry and written back on a normal exit, so that
    held outputs (multirate blocks, the plant's) carry over to the next call.
    On an exception it attaches the step index and the number of recorded
    rows. ``checked`` makes a slower variant that verifies the number of
    values each block returns (used for the first step, where every block
    runs); later, a wrong number fails the unpacking, and ``loop.blocks``
    (line number -> block name) lets :func:`_unpack_error` name the block.
    """
    gen = PythonLoop(schedule, checked)
    code = gen.source()
    exec(compile(code, "<cosim master loop>", "exec"), gen.env)
    loop = gen.env["loop"]
    loop.source = code
    loop.blocks = gen.blocks
    return loop


def _unpack_error(exc: Exception, loop) -> DiagramError | None:
    """The error for a block that returned a wrong number of values, else None.

    That error is raised by the unpacking in the generated loop itself, i.e.
    the innermost frame of the traceback is the loop's, on a block's line.
    """
    if not isinstance(exc, (ValueError, TypeError)) or "unpack" not in str(exc):
        return None
    tb = exc.__traceback__
    while tb is not None and tb.tb_frame.f_code is not loop.__code__:
        tb = tb.tb_next
    if tb is None or tb.tb_next is not None or tb.tb_lineno not in loop.blocks:
        return None
    return DiagramError(f"block {loop.blocks[tb.tb_lineno]!r} changed its number of outputs "
                        f"during the run ({exc})")


def _check_outputs(name: str, out: Any, n: int) -> None:
    try:
        m = len(out)
    except TypeError:
        raise DiagramError(f"block {name!r} returned {type(out).__name__}, "
                           f"not a sequence of {n} outputs") from None
    if m != n:
        raise DiagramError(f"block {name!r} returned {m} values for its {n} outputs")


def run_diagram(d: Diagram, start_time: float, stop_time: float, step: float,
                progress: Callable[[int, int], None] | None = None,
                chunk: int = 1000, meta: dict[str, Any] | None = None) -> SimulationResult:
    """Co-simulate a diagram from ``start_time`` to ``stop_time`` at ``step``.

    Returns a :class:`SimulationResult` with one row per communication point
    (``n + 1`` rows for ``n`` steps). If a block (typically the FMU) raises,
    the run stops there and the result is marked ``partial`` with the error's
    time and message; rows up to the failure are kept.
    """
    if not (step > 0):
        raise ValueError(f"step must be > 0, got {step!r}")
    if not (stop_time > start_time):
        raise ValueError(f"stop_time {stop_time!r} must be after start_time {start_time!r}")
    n_steps = int(round((stop_time - start_time) / step))
    schedule = Schedule(d)
    rec = Recorder(schedule.names[1:], n_steps + 1)
    values = [0.0] * schedule.n_values
    for b in d.blocks.values():
        b.reset()
    plant = d.blocks[d.plant] if d.plant is not None else None
    loop = _generate_loop(schedule)
    first = _generate_loop(schedule, checked=True)
    at = _Position(start_time)
    started = False
    error = None
    running = []  # the FMU blocks started (cosim.fmi.block.FMUBlock)
    wall0 = _time.perf_counter()
    try:
        for name, b in d.blocks.items():
            # an FMU block has start(); a trajectory's ``start`` is its start point
            if name != d.plant and callable(getattr(b, "start", None)):
                b.start(start_time, stop_time, step)
                running.append((name, b))
        if plant is not None:
            start = getattr(plant, "start", None)
            if start is not None:
                start(start_time, stop_time, step)
                started = True
            init = getattr(plant, "initial_outputs", None)
            if init is not None:
                pa, pz = schedule.slices[d.plant]
                values[pa:pz] = init()
        _run_steps((first, loop), values, rec, start_time, step, n_steps, chunk, progress, at)
    except Exception as exc:  # noqa: BLE001 - any block failure ends the run as partial
        error = error_record(exc, at.t, at.k)
    finally:
        for name, b in running:
            error = _finish_plant(b, error, at.t, at.k, f"block {name!r}")
        if started:
            error = _finish_plant(plant, error, at.t, at.k)
    wall = _time.perf_counter() - wall0
    info = dict(meta or {})
    info.update({"start_time": start_time, "stop_time": stop_time, "step": step,
                 "n_steps": n_steps, "rows": at.rows, "wall_time": wall,
                 "order": list(schedule.order)})
    return rec.result(at.rows, schedule.lead_columns,
                      status="complete" if error is None else "partial", error=error, meta=info)


class _Position:
    """Where a run is: the last step ``k`` run, the rows recorded, and the
    time ``t`` (s) of the step that failed (the start until one does)."""

    def __init__(self, t: float):
        self.k = 0
        self.rows = 0
        self.t = t


def _run_steps(loops, values: list[float], rec: Recorder, start_time: float, step: float,
               n_steps: int, chunk: int, progress: Callable[[int, int], None] | None,
               at: _Position) -> None:
    """Run the steps 0 .. n_steps: step 0 alone with the first of ``loops``
    (checked), the others in chunks of ``chunk`` with the second, recording
    every row; ``at`` follows the run (a failure raises)."""
    first, loop = loops
    # Rows are written with struct.pack_into on a byte view of the
    # preallocated array: no array or list is created per step.
    n_values = len(values)
    pack = struct.Struct(f"{n_values}d").pack_into
    mem = memoryview(rec.buf).cast("B")
    row_bytes = 8 * n_values
    bounds = [(0, 1)] + [(k0, min(k0 + chunk, n_steps + 1))
                         for k0 in range(1, n_steps + 1, chunk)]
    for k0, k1 in bounds:
        run = first if k0 == 0 else loop
        try:
            run(values, k0, k1, start_time, step, n_steps, pack, mem, row_bytes)
        except Exception as exc:
            at.k = getattr(exc, "_cosim_k", k0)
            at.rows = getattr(exc, "_cosim_rows", k0)
            at.t = start_time + at.k * step
            wrong = _unpack_error(exc, run)
            if wrong is not None:
                raise wrong from exc
            raise
        at.rows = k1
        at.k = k1 - 1
        if progress is not None and (k1 % chunk == 1 or k1 == n_steps + 1):
            progress(at.k, n_steps)


def _finish_plant(plant, error: dict[str, Any] | None, t: float, k: int,
                  what: str = "the plant") -> dict[str, Any] | None:
    """Terminate a started plant (or FMU block: ``what``); the run's error,
    or the termination's if it had none."""
    finish = getattr(plant, "finish", None)
    if finish is not None:
        try:
            finish()
        except Exception as exc:  # noqa: BLE001
            if error is None:
                error = {"time": float(t), "step": int(k), "type": type(exc).__name__,
                         "message": f"while terminating {what}: {exc}"}
    return error


def error_record(exc: BaseException, t: float, k: int) -> dict[str, Any]:
    """What a result's ``error`` holds for the failure ``exc`` at step ``k``
    (time ``t``): time, step, type, message and the FMU's logged messages."""
    error = {"time": float(t), "step": int(k), "type": type(exc).__name__, "message": str(exc)}
    logged = getattr(exc, "messages", None)
    if logged:
        error["fmu_log"] = list(logged)
    return error


def tty_progress(label: str = "", stream=None) -> Callable[[int, int], None] | None:
    """A progress callback printing one updating line on a terminal, else None."""
    stream = stream or sys.stderr
    if not getattr(stream, "isatty", lambda: False)():
        return None
    t0 = _time.perf_counter()

    def show(k: int, n: int) -> None:
        frac = k / n if n else 1.0
        el = _time.perf_counter() - t0
        end = "\n" if k >= n else ""
        pct = math.floor(1000 * frac) / 10
        stream.write(f"\r{label} {pct:5.1f}%  {el:5.1f} s" + end)
        stream.flush()

    return show
