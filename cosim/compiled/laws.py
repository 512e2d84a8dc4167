"""The blocks' laws for numba: which blocks have a compiled form, the jitted
law, its constants and state as numba values, and a digest of its code.

A block has a compiled form when it is a :class:`controllers.block.LawBlock`
whose law is a module-level plain function (``controllers/block.py`` says
what a law may do). :func:`jit_law` compiles that very function, with the
:func:`~controllers.block.compilable` helpers it calls compiled too: no
second implementation of any law exists.
"""
from __future__ import annotations

import functools
import hashlib
import inspect
import types
from array import array
from typing import Any

import numpy as np

from controllers.block import LawBlock

__all__ = ["has_compiled_form", "jit_law", "law_digest", "code_digest", "numba_constants",
           "numba_state"]

_JITTED: dict[Any, Any] = {}


def has_compiled_form(block: Any) -> bool:
    """Is ``block`` a LawBlock whose law is a module-level plain function and
    whose ``step`` is still that law bound to its constants and state (a
    ``step`` replaced on the instance is run by the Python master only)?"""
    law = getattr(block, "law", None)
    step = getattr(block, "step", None)
    return (isinstance(block, LawBlock) and isinstance(law, types.FunctionType)
            and law.__closure__ is None and "<locals>" not in law.__qualname__
            and isinstance(step, functools.partial) and step.func is law
            and step.args == (block.constants, block.state) and step.args[1] is block.state)


def _helpers(fn: types.FunctionType) -> dict[str, types.FunctionType]:
    """The compilable plain functions that ``fn`` refers to by global name."""
    out = {}
    for name in fn.__code__.co_names:
        v = fn.__globals__.get(name)
        if isinstance(v, types.FunctionType) and getattr(v, "compilable", False):
            out[name] = v
    return out


def jit_law(fn: types.FunctionType):
    """The numba dispatcher of a law (or helper), its helpers compiled too.

    The function is compiled as it is, from its own code object, with the
    helper names in its globals bound to their compiled versions. No
    ``fastmath``: the compiled law gives the numbers CPython gives.
    """
    done = _JITTED.get(fn)
    if done is not None:
        return done
    from numba import njit

    helpers = _helpers(fn)
    g = fn.__globals__
    if helpers:
        g = dict(g)
        g.update({name: jit_law(h) for name, h in helpers.items()})
    f = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__)
    f.__qualname__, f.__module__ = fn.__qualname__, fn.__module__
    jitted = _JITTED[fn] = njit(nogil=True)(f)
    return jitted


@functools.cache
def law_digest(fn: types.FunctionType) -> str:
    """SHA-256 of a law's source and of the helpers it calls, recursively
    (part of the compiled loop's cache key)."""
    h = hashlib.sha256()
    h.update(fn.__module__.encode() + b"." + fn.__qualname__.encode() + b"\0")
    h.update(inspect.getsource(fn).encode())
    for name, helper in sorted(_helpers(fn).items()):
        h.update(name.encode() + law_digest(helper).encode())
    return h.hexdigest()


@functools.cache
def code_digest(fn: types.FunctionType) -> str:
    """SHA-256 of a law's code object (its bytecode, constants, names and
    file) and of the helpers it calls, recursively: what :func:`law_digest`
    says without reading and tokenising the source (the C target's key,
    computed at every process's first run)."""
    h = hashlib.sha256(_code_text(fn.__code__).encode())
    for name, helper in sorted(_helpers(fn).items()):
        h.update(name.encode() + code_digest(helper).encode())
    return h.hexdigest()


def _code_text(co: types.CodeType) -> str:
    """A code object as text, the same in every process (sets sorted)."""
    consts = [_code_text(c) if isinstance(c, types.CodeType) else
              repr(sorted(c, key=repr)) if isinstance(c, frozenset) else repr(c)
              for c in co.co_consts]
    return "\0".join([co.co_code.hex(), repr(co.co_names), repr(co.co_varnames), co.co_filename,
                      co.co_qualname, *consts])


def numba_value(value: Any) -> Any:
    """A nested block constant as numba takes it: a number stays a number; a
    sequence of floats (``array('d')``, a tuple or list of floats) becomes a
    float64 array and ``bytes`` a uint8 array; a tuple with ints in it (mixed
    geometry such as the fuzzy table's) stays a tuple, element by element."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return value
    if isinstance(value, array) and value.typecode == "d":
        return np.frombuffer(value, dtype=np.float64)
    if isinstance(value, (bytes, bytearray)):
        return np.frombuffer(bytes(value), dtype=np.uint8)
    if isinstance(value, (tuple, list)) and all(type(v) is float for v in value):
        return np.array(value, dtype=np.float64)
    if isinstance(value, tuple):
        return tuple(numba_value(v) for v in value)
    raise TypeError(f"a law constant must be a number, a sequence of floats, bytes or a "
                    f"tuple of those, got {value!r:.60}")


def numba_constants(block: LawBlock) -> tuple:
    """The block's constants for its compiled law: the top-level tuple stays a
    tuple (a law may return it, as ``hover`` does), each element by
    :func:`numba_value`."""
    return tuple(numba_value(v) for v in block.constants)


def numba_state(block: LawBlock) -> np.ndarray:
    """The block's state as a float64 array (copied back after a run)."""
    return np.array(block.state, dtype=np.float64)
