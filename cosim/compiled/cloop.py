"""The compiled loop's C target: the loop :class:`~cosim.compiled.codegen.NumbaLoop`
writes for numba, written in C99 from the same schedule, with the blocks'
laws translated by :mod:`cosim.ccode`, built with the machine's ``cc`` and
called through ctypes (which releases the GIL: threads run in parallel).

:class:`CLoop` is the third target of :class:`cosim.master.LoopGenerator`
(after the Python master's and numba's): the same execution order, slots,
rows, accumulators (:func:`cosim.metrics.accumulator_statements`, the very
statements numba compiles, read as C) and FMI calls through the FMU's
function pointers, each status checked. It writes Python-shaped lines (a
header ending in ``:`` opens a block) that :func:`c_lines` turns into C. Block
``i`` is called through ``qc_block<i>(constants, state, t, in, out)``, a
trampoline to its translated law, so that the loop's text depends only on the
diagram's structure. The constants are a struct built at run time
(:func:`constants_struct`, the layout of :class:`cosim.ccode.values.DataPool`),
so new gains or tables never rebuild the library.

The generated function::

    int64_t qc_loop(int64_t k0, int64_t k1, double t0, double h, int64_t last,
                    int64_t every, int64_t do_acc, double *values, double *buf,
                    int64_t nbuf, double *acc, int64_t *info, const qc_fmu *fmus,
                    const void *const *consts, double *const *states, double *prev);

has the numba loop's arguments and results (``cosim.compiled.codegen``; ``buf``
column-major, ``nbuf`` rows: ``buf[j * nbuf + row]``), the
plant's and the FMU blocks' calls in ``fmus`` (``fmus[0]`` the plant's,
``fmus[i + 1]`` block ``i``'s), and ``info[5] = i + 1`` when block ``i``'s
law met a non-finite input (``prev``: its state before the step; the slots
are written back): :class:`BoundLoop` then raises the
:class:`~controllers.block.NonFiniteInput` that the Python law raises on
those inputs and state, so that the error record is the master's.

:func:`load_c_loop` finds the library by a digest of everything its C text
is made of (the loop's text, each law's code and constants' types, the
translator's and this module's code, the compiler and the flags) without
translating anything; on a miss it translates, compiles (``cosim.ccode.build``,
cached by the digest of the C text) and records the library under that digest.
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import threading
from pathlib import Path
from typing import Any

import numpy as np

from controllers.block import NonFiniteInput

from ..ccode.values import INT, REAL, Seq, Struct, shape_of
from ..master import LoopGenerator, Schedule
from ..metrics import accumulator_statements
from .laws import code_digest

__all__ = ["CLoop", "CTargetError", "c_lines", "constants_struct", "load_c_loop", "BoundLoop",
           "c_compiler", "FMU_FIELDS"]

#: One build at a time in a process (compare runs its runs in threads).
_BUILDING = threading.Lock()

#: the fields of ``qc_fmu`` that ``FMUPlant.compiled_calls`` gives, in its order
FMU_FIELDS = ("set", "step", "get", "comp", "vr_in", "u", "vr_out", "y", "step_out")

_PRELUDE = """#include <stdint.h>
#include <stddef.h>
#include <stdbool.h>
#include <string.h>

typedef int (*qc_fmi2_array)(void *, const uint32_t *, size_t, double *);
typedef int (*qc_fmi2_step)(void *, double, double, int);
typedef int (*qc_fmi3_array)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*qc_fmi3_step)(void *, double, double, bool, bool *, bool *, bool *, double *);
/* an FMU's three calls, its instance, buffers and step size (s) */
typedef struct {
    uintptr_t set, step, get;
    void *comp;
    const uint32_t *vr_in;
    double *u;
    const uint32_t *vr_out;
    double *y;
    unsigned char *step_out;
    double h;
} qc_fmu;
"""


class CTargetError(RuntimeError):
    """The C target cannot run a diagram: a law outside the C subset, or ``cc`` refused the C."""


class QcFmu(ctypes.Structure):
    """``qc_fmu`` of the generated C."""

    _fields_ = [("set", ctypes.c_size_t), ("step", ctypes.c_size_t), ("get", ctypes.c_size_t),
                *((name, ctypes.c_void_p) for name in FMU_FIELDS[3:]), ("h", ctypes.c_double)]


def c_compiler() -> str | None:
    """The path of ``$CC`` (default ``cc``), or None when there is none."""
    return shutil.which(os.environ.get("CC", "cc"))


def c_lines(lines: list[str]) -> list[str]:
    """Python-shaped lines (4-space indents; ``for k in range(a, b):``,
    ``if cond:``, ``else:`` open blocks) as C statements and braces."""
    out: list[str] = []
    stack: list[int] = []  # the indentation of each open block's header
    for line in lines:
        body = line.lstrip()
        ind = len(line) - len(body)
        while stack and stack[-1] > ind:
            out.append(" " * stack.pop() + "}")
        if stack and stack[-1] == ind:
            stack.pop()
            if body == "else:":
                out.append(" " * ind + "} else {")
                stack.append(ind)
                continue
            out.append(" " * ind + "}")
        pad = " " * ind
        if body.startswith("for ") and body.endswith(":"):
            var, rest = body[4:-1].split(" in range(")
            a, b = rest[:-1].split(", ")
            out.append(f"{pad}for ({var} = {a}; {var} < {b}; {var}++) {{")
            stack.append(ind)
        elif body.startswith("if ") and body.endswith(":"):
            out.append(f"{pad}if ({body[3:-1]}) {{")
            stack.append(ind)
        else:
            out.append(f"{pad}{body};")
    while stack:
        out.append(" " * stack.pop() + "}")
    return out


class CLoop(LoopGenerator):
    """The loop of the module docstring for ``schedule``: ``n_states`` the
    number of states of each block in execution order (None for an FMU block),
    ``fmi_version`` the plant's, ``fmus`` the FMU blocks' (name -> version)."""

    def __init__(self, schedule: Schedule, fmi_version: int, fmus: dict[str, int],
                 n_states: list[int | None]):
        super().__init__(schedule)
        self.fmi_version = fmi_version
        self.fmus = dict(fmus)
        self.n_states = n_states
        self.lead = set(schedule.lead_columns)
        self.variable = {name: f"v{j}" for j, name in enumerate(schedule.names) if j > 0}

    def begin(self) -> int:
        for j in self.slots:
            self.emit(1, f"v{j} = values[{j}]")
        for i, n in enumerate(self.n_states):
            if n is not None:
                self.emit(1, f"s{i} = states[{i}]")
        self.emit(1, "nrow = info[3]")
        self.emit(1, "next_k = every > 0 ? nrow * every : -1")
        return 1

    def begin_step(self, depth: int) -> None:
        self.emit(depth, "info[0] = k")

    def block(self, depth: int, i: int, name: str, condition: str | None) -> None:
        """A block's inputs, its call (the law's, or the FMU's three), its outputs."""
        if condition is not None:
            self.emit(depth, f"if {condition}:")
            depth += 1
        a, z = self.schedule.slices[name]
        ins = self.schedule.input_slots[name]
        if name in self.fmus:
            self.fmi_calls(depth, f"F{i + 1}", self.fmus[name], ins, range(a, z),
                           f"F{i + 1}->h", i + 1)
        else:
            for m, j in enumerate(ins):
                self.emit(depth, f"x[{m}] = v{j}")
            n = self.n_states[i]
            if n:
                self.emit(depth, f"memcpy(prev, s{i}, {n} * sizeof(double))")
            self.emit(depth, f"if (qc_block{i}(consts[{i}], {f's{i}' if n else '0'}, t, x, y)):")
            self.emit(depth + 1, f"info[5] = {i + 1}")
            self.store_slots(depth + 1)
            self.emit(depth + 1, "return k")
            for m, j in enumerate(range(a, z)):
                self.emit(depth, f"v{j} = y[{m}]")
        self.blocks[len(self.lines)] = name

    def record(self, depth: int) -> None:
        self.buffered_row(depth, "buf[row]", lambda j: f"buf[{j} * nbuf + row]")

    def plant_step(self, depth: int) -> None:
        a, z = self.schedule.slices[self.plant]
        self.emit(depth, "if k < last:")
        depth += 1
        self.fmi_calls(depth, "F0", self.fmi_version, self.schedule.input_slots[self.plant],
                       range(a, z), "h", 0)
        if self.lead:
            self.emit(depth, "if row >= 0:")
            for j in sorted(self.lead):
                self.emit(depth + 1, f"buf[{j} * nbuf + row] = v{j}")
        self._accumulate(depth, "interval")

    def fmi_calls(self, depth: int, f: str, version: int, ins, outs, h: str, owner: int) -> None:
        """The FMU ``f``'s inputs, set, doStep (from ``t`` by ``h``), get (a
        failed one: the call, its status, its ``owner`` in ``info``, the slots
        written back, the step returned), its outputs."""
        for m, j in enumerate(ins):
            self.emit(depth, f"{f}->u[{m}] = v{j}")
        arrays = f"qc_fmi{version}_array"
        tail = f", {len(ins)}" if version == 3 else ""
        out_tail = f", {len(outs)}" if version == 3 else ""
        step = (f"((qc_fmi2_step){f}->step)({f}->comp, t, {h}, 1)" if version == 2 else
                f"((qc_fmi3_step){f}->step)({f}->comp, t, {h}, true, (bool *){f}->step_out, "
                f"(bool *)({f}->step_out + 1), (bool *)({f}->step_out + 2), "
                f"(double *)({f}->step_out + 8))")
        self.checked_calls(depth, ((1, f"(({arrays}){f}->set)({f}->comp, {f}->vr_in, "
                                       f"{len(ins)}, {f}->u{tail})"),
                                   (2, step),
                                   (3, f"(({arrays}){f}->get)({f}->comp, {f}->vr_out, "
                                       f"{len(outs)}, {f}->y{out_tail})")), owner)
        for m, j in enumerate(outs):
            self.emit(depth, f"v{j} = {f}->y[{m}]")

    def end(self) -> None:
        self.store_slots(1)
        self.emit(1, "return k1")

    def store_slots(self, depth: int) -> None:
        for j in self.slots:
            self.emit(depth, f"values[{j}] = v{j}")

    def _accumulate(self, depth: int, per: str) -> None:
        self.emit(depth, "if do_acc:")
        for line in accumulator_statements(per, self.variable):
            self.emit(depth + 1, line.replace("abs(", "fabs("))

    def function(self) -> str:
        """The C text of ``qc_loop`` (its locals declared first)."""
        body = c_lines(self.source().splitlines())
        words = set(" ".join(body).replace("(", " ").replace(")", " ").split())
        temps = sorted((w for w in words if w[:1] == "e" and w[1:].isdigit()), key=lambda w: int(w[1:])) + ["d"]
        n_in = max([len(v) for v in self.schedule.input_slots.values()] + [1])
        n_out = max([z - a for a, z in self.schedule.slices.values()] + [1])
        decls = ["int64_t k = 0, row = -1, nrow, next_k;", "int st = 0;",
                 f"double t = 0.0, x[{n_in}], y[{n_out}];",
                 "double " + ", ".join(f"{w} = 0.0" for w in temps) + ";"]
        decls += [f"double v{j};" for j in self.slots]
        decls += [f"double *s{i};" for i, n in enumerate(self.n_states) if n is not None]
        fmus = ["const qc_fmu *F0 = &fmus[0];"] + [
            f"const qc_fmu *F{i + 1} = &fmus[{i + 1}];" for i, name in enumerate(self.order)
            if name in self.fmus]
        head = ("int64_t qc_loop(int64_t k0, int64_t k1, double t0, double h, int64_t last, "
                "int64_t every, int64_t do_acc, double *values, double *buf, int64_t nbuf, double *acc, "
                "int64_t *info, const qc_fmu *fmus, const void *const *consts, "
                "double *const *states, double *prev)")
        unused = "(void)x; (void)y; (void)st; (void)d; (void)prev; (void)consts; (void)F0;"
        return "\n".join([head + ";", head + " {", *("    " + d for d in decls + fmus),
                          "    " + unused, *body, "}", ""])


@functools.cache
def _struct_type(t: Struct) -> type:
    """The ctypes structure of a constants' type (``DataPool.struct_tag``'s layout)."""
    fields = [(f"f{i}", _field_type(f)) for i, f in enumerate(t.fields)]
    return type("Constants", (ctypes.Structure,), {"_fields_": fields or [("empty_", ctypes.c_char)]})


def _field_type(t: Any) -> Any:
    if t == REAL:
        return ctypes.c_double
    if t == INT:
        return ctypes.c_long
    if isinstance(t, Seq):
        return ctypes.c_void_p
    return _struct_type(t)


_SEQ_DTYPES = {REAL: np.float64, INT: np.dtype(f"i{ctypes.sizeof(ctypes.c_long)}"),
               "uchar": np.uint8}


def constants_struct(shape: Struct, value: tuple, keep: list) -> ctypes.Structure:
    """The C struct of a block's ``constants`` of type ``shape`` (the arrays
    it points to appended to ``keep``, which must outlive it)."""
    items = []
    for t, v in zip(shape.fields, value):
        if isinstance(t, Seq):
            a = (np.frombuffer(bytes(v), dtype=np.uint8) if t.elem == "uchar" else
                 np.ascontiguousarray(v, dtype=_SEQ_DTYPES[t.elem]))
            keep.append(a)
            items.append(a.ctypes.data if t.n else None)
        elif isinstance(t, Struct):
            items.append(constants_struct(t, v, keep))
        else:
            items.append(v)
    return _struct_type(shape)(*items)


def block_shape(block) -> Struct:
    """The constants' type of a law block."""
    where = f"{type(block).__name__}.constants"
    return Struct(tuple(shape_of(v, f"{where}[{i}]") for i, v in enumerate(block.constants)))


class LoopLibrary:
    """The loaded library of one diagram's loop: :meth:`bind` one run's
    FMUs, constants and states to get the loop to call."""

    target = "c"

    def __init__(self, path: Path, schedule: Schedule, order: list[str], shapes: list):
        self.path = path
        self.schedule = schedule
        self.order = order
        self.shapes = shapes
        lib = ctypes.CDLL(str(path))
        self.fn = lib.qc_loop
        i64, p = ctypes.c_int64, ctypes.c_void_p
        self.fn.argtypes = (i64, i64, ctypes.c_double, ctypes.c_double, i64, i64, i64,
                            p, p, i64, p, p, p, p, p, p)
        self.fn.restype = i64

    def bind(self, calls: tuple, blocks: list, states: list) -> "BoundLoop":
        """The loop of one run: the plant's ``calls`` (``FMUPlant.compiled_calls``,
        or ``(0,)`` without a plant), the ``blocks`` in execution order and their
        ``states`` (float64 arrays the loop updates; None for an FMU block)."""
        n = len(blocks)
        keep: list = []
        fmus = (QcFmu * (n + 1))()
        consts = (ctypes.c_void_p * max(n, 1))()
        ptrs = (ctypes.c_void_p * max(n, 1))()
        _fill_fmu(fmus[0], calls, 0.0, keep)
        width = 1
        for i, (b, s, shape) in enumerate(zip(blocks, states, self.shapes)):
            if s is None:
                _fill_fmu(fmus[i + 1], b.compiled_calls(), float(b.dt), keep)
                continue
            c = constants_struct(shape, b.constants, keep)
            keep += [c, s]
            consts[i] = ctypes.addressof(c)
            ptrs[i] = s.ctypes.data
            width = max(width, len(s))
        return BoundLoop(self, blocks, states, (fmus, consts, ptrs, keep), np.zeros(width))


def _fill_fmu(f: QcFmu, calls: tuple, h: float, keep: list) -> None:
    """``qc_fmu`` from ``compiled_calls()`` (nothing for ``(0,)``: no plant)."""
    if len(calls) == 1:
        return
    keep.append(calls)
    f.set, f.step, f.get, f.comp = calls[:4]
    for name, a in zip(FMU_FIELDS[4:], calls[4:]):
        setattr(f, name, a.ctypes.data)
    f.h = h


class BoundLoop:
    """One run's loop: called as the numba loop is, ``(k0, k1, t0, h, last,
    every, do_acc, values, buf, acc, info)`` -> the step it stopped at; a law
    that met a non-finite input raises the Python law's NonFiniteInput."""

    def __init__(self, library: LoopLibrary, blocks: list, states: list, held: tuple,
                 prev: np.ndarray):
        self.library = library
        self.blocks = blocks
        self.states = states
        self.held = held
        self.prev = prev

    def __call__(self, k0: int, k1: int, t0: float, h: float, last: int, every: int,
                 do_acc: bool, values: np.ndarray, buf: np.ndarray, acc: np.ndarray,
                 info: np.ndarray) -> int:
        fmus, consts, ptrs, _ = self.held
        stopped = self.library.fn(k0, k1, t0, h, last, every, int(do_acc), values.ctypes.data,
                                  buf.ctypes.data, buf.shape[0], acc.ctypes.data,
                                  info.ctypes.data, fmus,
                                  consts, ptrs, self.prev.ctypes.data)
        if info[5]:
            i = int(info[5]) - 1
            raise self._non_finite(i, t0 + int(info[0]) * h, values)
        return stopped

    def _non_finite(self, i: int, t: float, values: np.ndarray) -> NonFiniteInput:
        """The Python law's exception on the inputs and the state the C law met."""
        b = self.blocks[i]
        inputs = [float(values[j]) for j in self.library.schedule.input_slots[self.library.order[i]]]
        state = [float(v) for v in self.prev[:len(self.states[i])]]
        try:
            b.law(b.constants, state, t, *inputs)
        except NonFiniteInput as exc:
            return exc
        raise RuntimeError(  # pragma: no cover (only a translation that is not bit for bit)
            f"block {self.library.order[i]!r}: its C law met a non-finite input at t = {t!r} "
            f"and its Python law did not")


#: the modules of ``cosim.ccode`` that make the loop's C text and build it
_TRANSLATOR = ("values", "expressions", "translate", "unit", "build")


@functools.cache
def _translator_digest() -> bytes:
    """The code the C text is made from: the translator's modules, the build
    (its flags) and this one."""
    h = hashlib.sha256()
    ccode = Path(__file__).resolve().parents[1] / "ccode"
    for p in [ccode / f"{m}.py" for m in _TRANSLATOR] + [Path(__file__).resolve()]:
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    return h.digest()


def load_c_loop(schedule: Schedule, fmi_version: int, fmus: dict[str, int],
                blocks: list, folder: Path) -> LoopLibrary:
    """The loop's library for ``schedule`` (the module docstring): ``blocks``
    in execution order (their laws, constants' types and states' sizes),
    found in ``folder`` by digest, else translated and compiled (the digest
    covers ``cosim.ccode.build``'s flags through its code: a warm run imports
    neither the translator nor the build)."""
    order = [b for b in schedule.order if b != schedule.diagram.plant]
    shapes = [None if name in fmus else block_shape(b) for name, b in zip(order, blocks)]
    n_states = [None if name in fmus else len(b.state) for name, b in zip(order, blocks)]
    loop = CLoop(schedule, fmi_version, fmus, n_states).function()
    h = hashlib.sha256(loop.encode() + _translator_digest())
    for name, b, shape in zip(order, blocks, shapes):
        if shape is not None:
            h.update(f"{name}\0{code_digest(b.law)}\0{shape!r}\0{len(b.state)}".encode())
    cc = c_compiler()
    h.update(f"{cc}\0{os.stat(cc).st_mtime_ns if cc else 0}".encode())
    index = folder / "cloop" / f"{h.hexdigest()[:24]}.path"
    with _BUILDING:  # compare's threads: one build per loop, and ast.parse is not
        # thread-safe in CPython 3.11 ("AST constructor recursion depth mismatch")
        path = Path(index.read_text()) if index.is_file() else None
        if path is None or not path.is_file():
            path = _build(loop, order, blocks, fmus, folder)
            index.parent.mkdir(parents=True, exist_ok=True)
            tmp = index.with_name(f"{index.name}.{os.getpid()}.{threading.get_ident()}.tmp")
            tmp.write_text(str(path))
            os.replace(tmp, index)
    return LoopLibrary(path, schedule, order, shapes)


def _build(loop: str, order: list[str], blocks: list, fmus: dict[str, int],
           folder: Path) -> Path:
    """Translate the laws, write the trampolines, compile (``cosim.ccode.build.FLAGS``:
    no contraction into fused multiply-adds, every operation rounds as numba's):
    the library's path (:class:`CTargetError` if a law does not translate or
    ``cc`` fails)."""
    from ..ccode.build import FLAGS, CompileError, compile_library
    from ..ccode.unit import TranslationError, Unit

    unit = Unit("double", "qc")
    tramps = []
    for i, (name, b) in enumerate(zip(order, blocks)):
        if name in fmus:
            continue
        try:
            fname, shape, _, _ = unit.law(name, b)
        except TranslationError as exc:
            raise CTargetError(str(exc).splitlines()[0]) from None
        tag = unit.pool.struct_tag(shape)
        tramps.append(f"static int qc_block{i}(const void *c, double *s, double t, "
                      f"const double *in, double *out) {{\n"
                      f"    return {fname}((const struct {tag} *)c, s, t, in, out);\n}}\n")
    text = "\n".join(["/* Generated by cosim.compiled.cloop for one block diagram: "
                      "do not edit. */", _PRELUDE, unit.source(), *tramps, loop])
    try:
        return compile_library({"loop.c": text}, FLAGS, folder / "ccode")
    except CompileError as exc:  # no working compiler (cc refusing the C: a generator bug)
        raise CTargetError(str(exc).splitlines()[0]) from None
