"""Compile generated C with the machine's ``cc`` and load it with ctypes.

:func:`compile_library` builds a shared library from C sources in a
temporary folder renamed into a folder of the cache named by the digest of
the sources, the flags and the compiler (``cache_dir()/ccode``, beside the
compiled loops), so that the same C is compiled once. :class:`BlockLibrary`
is one block's law (or several blocks') callable from Python: it adds to a
:class:`~cosim.ccode.unit.Unit` a step entry point per block and a run entry
point that steps it over recorded inputs from its initial state, writing
every step's outputs and state (the bit-for-bit checks use it).
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.compiled.codegen import cache_dir

if TYPE_CHECKING:  # the translator is imported by what translates (a cached library: not)
    from .unit import BlockC

__all__ = ["FLAGS", "WARNINGS", "CompileError", "compile_library", "BlockLibrary",
           "ControllerLibrary"]

#: how the generated C is compiled: no contraction into fused multiply-adds,
#: so that every operation rounds as CPython's does
FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared")
#: the warnings the generated C must not give
WARNINGS = ("-Wall", "-Wextra", "-Wconversion", "-pedantic", "-Werror")


class CompileError(RuntimeError):
    """``cc`` refused the generated C (its message attached)."""


@functools.cache
def _compiler() -> str:
    """The compiler's name and version (part of a library's digest)."""
    cc = os.environ.get("CC", "cc")
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        raise CompileError(f"no C compiler: {cc} --version failed ({exc})") from None
    return cc + "\0" + out.stdout


def compile_library(sources: dict[str, str], flags: tuple[str, ...] = FLAGS + WARNINGS,
                    folder: Path | None = None) -> Path:
    """The shared library built from ``sources`` (file name -> text; the
    ``.c`` files are compiled, the others, headers, only written), cached by
    digest under ``folder`` (default ``cache_dir()/ccode``)."""
    cc = _compiler()
    h = hashlib.sha256(cc.encode() + "\0".join(flags).encode())
    for name in sorted(sources):
        h.update(b"\0" + name.encode() + b"\0" + sources[name].encode())
    root = Path(folder) if folder is not None else cache_dir() / "ccode"
    target = root / f"lib-{h.hexdigest()[:24]}"
    lib = target / "generated.so"
    if lib.is_file():
        return lib
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=root))
    try:
        for name, text in sources.items():
            (tmp / name).write_text(text)
        c_files = sorted(n for n in sources if n.endswith(".c"))
        cmd = [cc.split("\0")[0], *flags, "-o", "generated.so", *c_files, "-lm"]
        run = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if run.returncode != 0:
            raise CompileError(f"{' '.join(cmd)} failed in {tmp}:\n{run.stderr[-4000:]}")
        try:
            os.rename(tmp, target)
        except OSError:  # another process renamed the same library first
            if not lib.is_file():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return lib


def _harness(b: BlockC, real: str, prefix: str) -> str:
    """The step and run entry points of block ``b``."""
    copy_in = ("" if not b.n_state else
               f"    for (i = 0; i < {b.n_state}; i++) s[i] = {b.initial_state}[i];\n")
    copy_out = ("" if not b.n_state else
                f"        for (i = 0; i < {b.n_state}; i++) states[k * {b.n_state} + i] = s[i];\n")
    return f"""int {prefix}_step_{b.name}({real} *s, {real} t, const {real} *in, {real} *out);
int {prefix}_step_{b.name}({real} *s, {real} t, const {real} *in, {real} *out) {{
    return {b.call("s", "t", "in", "out")};
}}

long {prefix}_run_{b.name}(long n, const {real} *t, const {real} *in, {real} *out, {real} *states);
long {prefix}_run_{b.name}(long n, const {real} *t, const {real} *in, {real} *out, {real} *states) {{
    {real} s[{max(b.n_state, 1)}] = {{0}};
    long k;
    int i = 0;
    (void)states; (void)i;
{copy_in}    for (k = 0; k < n; k++) {{
        int status = {b.call("s", "t[k]", f"in + k * {b.n_inputs}", f"out + k * {b.n_outputs}")};
{copy_out}        if (status) return k;
    }}
    return n;
}}
"""


class BlockLibrary:
    """Blocks (name -> LawBlock) translated, compiled and loaded: call each
    block's generated law with :meth:`step` (one step from a given state) or
    :meth:`run` (recorded inputs from its initial state)."""

    def __init__(self, blocks: dict[str, Any], precision: str = "double",
                 prefix: str = "qc") -> None:
        from .unit import Unit

        unit = Unit(precision, prefix)
        self.blocks = {name: unit.add_block(name, b) for name, b in blocks.items()}
        real = unit.precision.real
        text = unit.source() + "\n" + "\n".join(
            _harness(b, real, prefix) for b in self.blocks.values())
        self.source = text
        self.path = compile_library({"blocks.c": text})
        self._lib = ctypes.CDLL(str(self.path))
        self.dtype = np.float64 if precision == "double" else np.float32
        creal = ctypes.c_double if precision == "double" else ctypes.c_float
        ptr = ctypes.POINTER(creal)
        self._step, self._run = {}, {}
        for name, b in self.blocks.items():
            f = getattr(self._lib, f"{prefix}_step_{b.name}")
            f.argtypes, f.restype = (ptr, creal, ptr, ptr), ctypes.c_int
            g = getattr(self._lib, f"{prefix}_run_{b.name}")
            g.argtypes, g.restype = (ctypes.c_long, ptr, ptr, ptr, ptr), ctypes.c_long
            self._step[name], self._run[name] = f, g
        self._ptr = ptr

    def _p(self, a: np.ndarray):
        return a.ctypes.data_as(self._ptr)

    def step(self, name: str, state, t: float, inputs) -> tuple[int, np.ndarray, np.ndarray]:
        """``(status, outputs, state after)`` of one step of block ``name``
        from ``state`` (0: the law returned; 1: it met a non-finite input)."""
        b = self.blocks[name]
        s = np.array(list(state) + [0.0], dtype=self.dtype)
        x = np.array(list(inputs) + [0.0], dtype=self.dtype)
        out = np.full(b.n_outputs + 1, np.nan, dtype=self.dtype)
        status = self._step[name](self._p(s), t, self._p(x), self._p(out))
        return status, out[:b.n_outputs], s[:b.n_state]

    def run(self, name: str, times, inputs) -> tuple[int, np.ndarray, np.ndarray]:
        """``(steps done, outputs, states)`` of block ``name`` stepped at
        ``times`` (n) on ``inputs`` (n x inputs) from its initial state:
        row k holds step k's outputs and the state after it; the steps done
        are n, or the step whose law met a non-finite input."""
        b = self.blocks[name]
        t = np.ascontiguousarray(times, dtype=self.dtype)
        n = len(t)
        x = np.zeros((n + 1) * max(b.n_inputs, 1), dtype=self.dtype)
        x[:n * b.n_inputs] = np.asarray(inputs, dtype=self.dtype).ravel()
        out = np.full((n + 1) * b.n_outputs, np.nan, dtype=self.dtype)
        states = np.full((n + 1) * max(b.n_state, 1), np.nan, dtype=self.dtype)
        done = self._run[name](n, self._p(t), self._p(x), self._p(out), self._p(states))
        return (int(done), out[:n * b.n_outputs].reshape(n, b.n_outputs),
                states[:n * b.n_state].reshape(n, b.n_state))


class ControllerLibrary:
    """A :class:`~cosim.ccode.controller.ControllerModule` compiled and loaded
    with a small harness beside it (the size of ``qc_state``, a run over
    recorded inputs): :meth:`reset`, :meth:`step` and :meth:`run` call its
    ``qc_init`` and ``qc_step``."""

    def __init__(self, module: Any) -> None:
        p, P = module.prefix, module.prefix.upper()
        real = f"{p}_real"
        harness = f"""#include "{p}.h"
unsigned long {p}_state_size(void);
unsigned long {p}_state_size(void) {{ return (unsigned long)sizeof({p}_state); }}
long {p}_run({p}_state *s, long n, const {real} *t, const {real} *in, {real} *out, int *status);
long {p}_run({p}_state *s, long n, const {real} *t, const {real} *in, {real} *out, int *status) {{
    long k;
    for (k = 0; k < n; k++) {{
        *status = {p}_step(s, t[k], in + k * {P}_N_INPUTS, out + k * {P}_N_OUTPUTS);
        if (*status) return k;
    }}
    return n;
}}
"""
        self.module = module
        self.path = compile_library({**module.files(), "harness.c": harness})
        self._lib = ctypes.CDLL(str(self.path))
        double = module.precision == "double"
        self.dtype = np.float64 if double else np.float32
        creal = ctypes.c_double if double else ctypes.c_float
        self._ptr = ptr = ctypes.POINTER(creal)
        size = self._lib[f"{p}_state_size"]
        size.restype = ctypes.c_ulong
        self._state = ctypes.create_string_buffer(size())
        self._init = self._lib[f"{p}_init"]
        self._init.argtypes, self._init.restype = (ctypes.c_void_p,), None
        self._step = self._lib[f"{p}_step"]
        self._step.argtypes, self._step.restype = (ctypes.c_void_p, creal, ptr, ptr), ctypes.c_int
        self._run = self._lib[f"{p}_run"]
        self._run.argtypes = (ctypes.c_void_p, ctypes.c_long, ptr, ptr, ptr,
                              ctypes.POINTER(ctypes.c_int))
        self._run.restype = ctypes.c_long
        self._in = np.zeros(len(module.inputs), dtype=self.dtype)
        self._out = np.zeros(len(module.outputs), dtype=self.dtype)
        self.reset()

    def reset(self) -> None:
        """``qc_init``: the initial state."""
        self._init(self._state)

    def step(self, t: float, inputs) -> tuple[int, np.ndarray]:
        """``(status, outputs)`` of one ``qc_step`` at time ``t`` (s)."""
        self._in[:] = inputs
        status = self._step(self._state, t, self._in.ctypes.data_as(self._ptr),
                            self._out.ctypes.data_as(self._ptr))
        return status, self._out.copy()

    def run(self, times, inputs) -> tuple[int, int, np.ndarray]:
        """``(steps done, status, outputs)`` of ``qc_step`` at each of ``times``
        on the rows of ``inputs``, from the current state."""
        t = np.ascontiguousarray(times, dtype=self.dtype)
        x = np.ascontiguousarray(inputs, dtype=self.dtype).reshape(len(t), len(self._in))
        out = np.full((len(t), len(self._out)), np.nan, dtype=self.dtype)
        status = ctypes.c_int(0)
        done = self._run(self._state, len(t), t.ctypes.data_as(self._ptr),
                         x.ctypes.data_as(self._ptr), out.ctypes.data_as(self._ptr),
                         ctypes.byref(status))
        return int(done), status.value, out
