"""The compiled loop of a block diagram, generated as Python source for numba.

:func:`loop_source` writes one function from the schedule that
:class:`cosim.master.Schedule` derives (with :class:`NumbaLoop`, the
compiled target of :class:`cosim.master.LoopGenerator`, which the Python
master's loop shares): the same execution order and
the same value slots as the Python master, every slot a local variable, one
line per block (its law, compiled by numba, on its constants and state), the
recorded row, the per-run accumulators of ``cosim.metrics``, and the plant's
three FMI calls through their C function pointers with every status checked.
:func:`load_loop` writes the source into the cache folder under a name that
is the digest of the source and of every law's code, and imports it; numba
caches the compiled loop beside it, so a second process does not compile
again.

The generated function ``loop(k0, k1, t0, h, last, every, do_acc, values,
buf, acc, info, plant, c0, s0, c1, s1, ...)`` runs the steps ``k0 .. k1-1``:

* ``values``: the slots (read on entry, written back on exit, so that held
  outputs of multirate blocks carry over between calls); ``buf``: the rows
  (row ``k // every`` at every ``every``-th step; ``every = 0``: none);
  ``acc``: the accumulators (:data:`cosim.metrics.ACCUMULATORS`); ``info``: ``[step, failed FMI
  call (0: none, 1 SetReal, 2 DoStep, 3 GetReal), its status, rows written, whose call
  (0: the plant's, i + 1: the i-th block's)]``;
* ``plant``: ``(set, doStep, get, instance, value references in, inputs
  buffer, value references out, outputs buffer, doStep's outputs buffer)``
  of the FMU's FMI version (2.0: ``fmi2SetReal`` ...; 3.0:
  ``fmi3SetFloat64`` ...), the functions and the instance as integer
  addresses (:mod:`cosim.compiled.fmi` calls them);
* ``c<i>, s<i>``: the constants and the state of the i-th block in execution
  order; for a block that is an FMU (``cosim.fmi.block.FMUBlock``) its calls
  (as ``plant``'s) and its step size (s): at its place in the order it is
  the plant's pattern, set, doStep from ``t`` by its step size, get.

It returns the step at which it stopped (``k1`` when it ran through). A law's
``NonFiniteInput`` propagates to the caller, ``info[0]`` naming the step.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import platform
import sys
from pathlib import Path
from typing import Any

from ..master import LoopGenerator, Schedule
from ..metrics import accumulator_statements
from .laws import law_digest, numba_constants

__all__ = ["NumbaLoop", "NumbaLibrary", "loop_source", "load_loop", "cache_dir"]

def cache_dir() -> Path:
    """Folder of the generated loops and numba's cache of them:
    ``$QUADCOSIM_CACHE_DIR``, else ``build/compiled`` of the source checkout,
    else ``~/.cache/quadcosim/compiled``."""
    env = os.environ.get("QUADCOSIM_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").is_file() and os.access(root, os.W_OK):
        return root / "build" / "compiled"
    return Path.home() / ".cache" / "quadcosim" / "compiled"


class NumbaLoop(LoopGenerator):
    """The compiled loop (the module docstring's signature): block ``i``'s
    law ``law<i>`` on its constants ``c<i>`` and state ``s<i>``, the row into
    ``buf``, the accumulators of :mod:`cosim.metrics`, the plant's three FMI
    calls with their statuses checked."""

    def __init__(self, schedule: Schedule, fmi_version: int = 2,
                 fmus: dict[str, int] | None = None):
        super().__init__(schedule)
        self.fmi_version = fmi_version
        self.fmus = dict(fmus or {})  # the blocks that are FMUs -> their FMI version
        self.lead = set(schedule.lead_columns)
        self.variable = {name: f"v{j}" for j, name in enumerate(schedule.names) if j > 0}

    def begin(self) -> int:
        args = "".join(f", c{i}, s{i}" for i in range(len(self.order)))
        self.emit(0, "def loop(k0, k1, t0, h, last, every, do_acc, values, buf, acc, info, "
                     f"plant{args}):")
        self._copy(1, "values[{}]", "v{}", reverse=True)
        if self.plant is not None:
            self.emit(1, "set_real, do_step, get_real, comp, vr_in, u, vr_out, y, step_out = plant")
            for name in ("step_out", "vr_in", "u", "vr_out", "y"):
                self.emit(1, f"{name}_p = {name}.ctypes.data")
        for i, name in enumerate(self.order):
            if name in self.fmus:
                self.emit(1, f"set_real{i}, do_step{i}, get_real{i}, comp{i}, vr_in{i}, u{i}, "
                             f"vr_out{i}, y{i}, step_out{i} = c{i}")
                for part in ("step_out", "vr_in", "u", "vr_out", "y"):
                    self.emit(1, f"{part}{i}_p = {part}{i}.ctypes.data")
        self.emit(1, "nrow = info[3]")  # rows written so far; the next at step nrow * every
        self.emit(1, "next_k = nrow * every if every > 0 else -1")
        return 1

    def begin_step(self, depth: int) -> None:
        self.emit(depth, "info[0] = k")

    def block(self, depth: int, i: int, name: str, condition: str | None) -> None:
        """A law's line (:meth:`LoopGenerator.block`), or an FMU block's calls."""
        if name not in self.fmus:
            super().block(depth, i, name, condition)
            return
        if condition is not None:
            self.emit(depth, f"if {condition}:")
            depth += 1
        a, z = self.schedule.slices[name]
        self.fmi_calls(depth, str(i), self.fmus[name], self.schedule.input_slots[name],
                       range(a, z), f"s{i}", i + 1)
        self.blocks[len(self.lines)] = name

    def call(self, i: int, name: str, inputs: list[int], outputs: range) -> str:
        outs = self.variables(outputs)
        outs = f"({outs},)" if len(outputs) == 1 else (outs or "_")
        return f"{outs} = law{i}(c{i}, s{i}, t{self.arguments(inputs)})"

    def record(self, depth: int) -> None:
        """The row (every slot but the lead columns, written after the plant's
        step), and what it adds to the figures."""
        self.buffered_row(depth, "buf[row, 0]", lambda j: f"buf[row, {j}]")

    def plant_step(self, depth: int) -> None:
        """The plant's inputs, its three FMI calls (a failed one stores the slots
        and returns the step), its outputs, the lead columns, the interval's figures."""
        a, z = self.schedule.slices[self.plant]
        ins, outs = self.schedule.input_slots[self.plant], range(a, z)
        self.emit(depth, "if k < last:")
        depth += 1
        self.fmi_calls(depth, "", self.fmi_version, ins, outs, "h", 0)
        if self.lead:
            self.emit(depth, "if row >= 0:")
            for j in sorted(self.lead):
                self.emit(depth + 1, f"buf[row, {j}] = v{j}")
        self._accumulate(depth, "interval")

    def fmi_calls(self, depth: int, tag: str, version: int, ins, outs, h: str,
                  owner: int) -> None:
        """An FMU's inputs from the slots ``ins``, its set, doStep (from ``t``
        by ``h``) and get through the calls named ``set_real{tag}`` ...
        (a failed one stores the slots, the call, its status and the
        ``owner`` in ``info`` and returns the step), its outputs into ``outs``."""
        for m, j in enumerate(ins):
            self.emit(depth, f"u{tag}[{m}] = v{j}")
        v = f"fmi{version}"
        step_call = (f"fmi2_do_step(do_step{tag}, comp{tag}, t, {h})" if version == 2 else
                     f"fmi3_do_step(do_step{tag}, comp{tag}, t, {h}, step_out{tag}_p)")
        self.checked_calls(depth, ((1, f"{v}_array_call(set_real{tag}, comp{tag}, vr_in{tag}_p, "
                                       f"{len(ins)}, u{tag}_p)"),
                                   (2, step_call),
                                   (3, f"{v}_array_call(get_real{tag}, comp{tag}, "
                                       f"vr_out{tag}_p, {len(outs)}, y{tag}_p)")), owner)
        for m, j in enumerate(outs):
            self.emit(depth, f"v{j} = y{tag}[{m}]")

    def end(self) -> None:
        self.store_slots(1)
        self.emit(1, "return k1")

    def store_slots(self, depth: int) -> None:
        self._copy(depth, "values[{}]", "v{}")

    def _copy(self, depth: int, to: str, of: str, reverse: bool = False) -> None:
        """``values[1], values[2] = v1, v2`` (``reverse``: the other way) for every slot."""
        if self.slots:
            left, right = (of, to) if reverse else (to, of)
            comma = "," if len(self.slots) == 1 else ""
            self.emit(depth, ", ".join(left.format(j) for j in self.slots) + f"{comma} = "
                      + ", ".join(right.format(j) for j in self.slots) + comma)

    def _accumulate(self, depth: int, per: str) -> None:
        """What one row or interval adds to the figures (when ``do_acc``)."""
        self.emit(depth, "if do_acc:")
        for line in accumulator_statements(per, self.variable):
            self.emit(depth + 1, line)


def loop_source(schedule: Schedule, fmi_version: int = 2,
                fmus: dict[str, int] | None = None) -> str:
    """The compiled loop's source (:class:`NumbaLoop`) for ``schedule``, whose
    plant has the FMI version ``fmi_version`` (2 or 3: its calls) and whose
    blocks ``fmus`` are FMUs (name -> FMI version)."""
    return NumbaLoop(schedule, fmi_version, fmus).source()


_HEADER = '''"""Generated by cosim.compiled.codegen for one block diagram; do not edit.

Key {key}. The laws are set as globals law0, law1, ... by the engine
before the first call (cosim.compiled.engine).
"""
from numba import njit

from cosim.compiled.fmi import (borrowed, fmi2_array_call, fmi2_do_step, fmi3_array_call,
                                fmi3_do_step)

'''


_LOADED: dict[tuple, Any] = {}


def load_loop(source: str, laws: list[tuple[str, Any]]):
    """The numba dispatcher of ``source`` (compiled, or loaded from the cache).

    The module's name and file are the digest of the source, of every law's
    code (helpers included) and of the numba and Python versions, so that a
    changed law never meets a stale cache. Within a process each loop is
    loaded once.
    """
    memo = (source, tuple(fn for _, fn in laws))  # fn None: the block is an FMU
    loop = _LOADED.get(memo)
    if loop is None:
        loop = _LOADED[memo] = _load(source, laws)
    return loop


def _load(source: str, laws: list[tuple[str, Any]]):
    import numba

    from .laws import jit_law
    h = hashlib.sha256(source.encode())
    h.update((Path(__file__).parent / "fmi.py").read_bytes())
    for _, fn in laws:
        if fn is not None:
            h.update(law_digest(fn).encode())
    h.update(f"{numba.__version__} {sys.version} {platform.machine()}".encode())
    key = h.hexdigest()[:24]
    name = f"quadcosim_loop_{key}"
    module = sys.modules.get(name)
    if module is None:
        folder = cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{name}.py"
        text = _HEADER.format(key=key) + "\n@njit(cache=True, nogil=True)\n" + source
        if not path.is_file() or path.read_text() != text:
            tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
            tmp.write_text(text)
            os.replace(tmp, path)
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        for i, (_, fn) in enumerate(laws):
            if fn is not None:
                setattr(module, f"law{i}", jit_law(fn))
        sys.modules[name] = module
    return module.loop


class NumbaLibrary:
    """The numba target's loop (``dispatcher``, :func:`load_loop`'s) with the
    C target's interface (``cosim.compiled.cloop.LoopLibrary``): :meth:`bind`
    one run's FMU calls, blocks and states."""

    target = "numba"

    def __init__(self, dispatcher: Any):
        self.dispatcher = dispatcher

    def bind(self, calls: tuple, blocks: list, states: list):
        """The loop of one run, ``(k0, k1, t0, h, last, every, do_acc, values,
        buf, acc, info)`` -> the step it stopped at (the module docstring):
        the plant's ``calls``, each block's constants and state (an FMU
        block's calls and step size where its state is None)."""
        laws = [a for b, s in zip(blocks, states)
                for a in ((b.compiled_calls(), b.dt) if s is None else (numba_constants(b), s))]
        return functools.partial(_call, self.dispatcher, calls, laws)


def _call(loop, calls, laws, k0, k1, t0, h, last, every, do_acc, values, buf, acc, info):
    return loop(k0, k1, t0, h, last, every, do_acc, values, buf, acc, info, calls, *laws)
