"""A C translation unit of blocks: each law and helper translated once per
signature, the runtime helpers they need, every block's constants as a
``static const`` struct and its initial state.

:class:`Unit` collects; :meth:`Unit.source` writes the C text (without the
``qc_real`` typedef when a header provides it). A block ``name`` gives
``static const struct TAG PREFIX_c_name`` (its constants) and ``static const
qc_real PREFIX_s0_name[n]`` (its initial state), and :class:`BlockC` says
how to call its law.
"""
from __future__ import annotations

import re
import types
from dataclasses import dataclass
from typing import Any

from cosim.compiled.laws import has_compiled_form

from .translate import FunctionTranslator, TranslationError
from .values import DataPool, Precision, State, Struct, shape_of

__all__ = ["BlockC", "Unit", "TranslationError"]

#: the runtime helpers a translation may need: Python's // and % on floats
#: (CPython's float_floor_div and float_rem) and ints, min/max (the first of
#: equal values, NaN as Python compares), abs of an int
_RUNTIME = {
    "floordiv": """static R P_floordiv(R a, R b) {  /* Python's float // */
    R mod = fmodF(a, b);
    R div = (a - mod) / b;
    R q;
    if (mod != ZERO && ((b < ZERO) != (mod < ZERO))) div -= ONE;
    if (div != ZERO) {
        q = floorF(div);
        if (div - q > HALF) q += ONE;
    } else {
        q = copysignF(ZERO, a / b);
    }
    return q;
}""",
    "mod": """static R P_mod(R a, R b) {  /* Python's float % */
    R mod = fmodF(a, b);
    if (mod != ZERO) {
        if ((b < ZERO) != (mod < ZERO)) mod += b;
    } else {
        mod = copysignF(ZERO, b);
    }
    return mod;
}""",
    "ifloordiv": """static long P_ifloordiv(long a, long b) {  /* Python's int // */
    long q = a / b;
    if (a % b != 0L && ((a % b < 0L) != (b < 0L))) q -= 1L;
    return q;
}""",
    "imod": """static long P_imod(long a, long b) {  /* Python's int % */
    long r = a % b;
    if (r != 0L && ((r < 0L) != (b < 0L))) r += b;
    return r;
}""",
    "fmin": "static R P_fmin(R a, R b) { return b < a ? b : a; }  /* Python's min */",
    "fmax": "static R P_fmax(R a, R b) { return b > a ? b : a; }  /* Python's max */",
    "imin": "static long P_imin(long a, long b) { return b < a ? b : a; }",
    "imax": "static long P_imax(long a, long b) { return b > a ? b : a; }",
    "iabs": "static long P_iabs(long a) { return a < 0L ? -a : a; }",
}


@dataclass(frozen=True)
class BlockC:
    """A block in a unit: its C name, law function, constants and initial
    state names, and its numbers of inputs, outputs and states."""

    name: str
    law: str
    constants: str
    initial_state: str | None
    n_inputs: int
    n_outputs: int
    n_state: int

    def call(self, state: str, t: str, inputs: str, outputs: str) -> str:
        """The C call of the law (its status)."""
        return f"{self.law}(&{self.constants}, {state}, {t}, {inputs}, {outputs})"


def c_identifier(name: str) -> str:
    """``name`` with every character outside ``[A-Za-z0-9_]`` replaced by ``_``."""
    return re.sub(r"\W", "_", name, flags=re.ASCII)


class Unit:
    """The C translation unit of some blocks (``precision`` ``"double"`` or
    ``"float"``; every C name starts with ``prefix``)."""

    def __init__(self, precision: str = "double", prefix: str = "qc") -> None:
        if not re.fullmatch(r"[A-Za-z][A-Za-z0-9]*", prefix):
            raise ValueError(f"prefix must be letters and digits, got {prefix!r}")
        self.prefix = prefix
        self.precision = Precision(precision, f"{prefix}_real")
        self.pool = DataPool(self.precision, prefix)
        self._functions: dict[Any, tuple[str, Any]] = {}
        self._busy: set = set()
        self._definitions: list[str] = []
        self._runtime: dict[str, str] = {}
        self._blocks: list[str] = []
        self.blocks: dict[str, BlockC] = {}

    def runtime_helper(self, name: str) -> str:
        """The C name of a runtime helper, emitted once when first needed."""
        if name not in self._runtime:
            p = self.precision
            text = _RUNTIME[name].replace("P_", f"{self.prefix}_").replace("R ", p.real + " ")
            for word, value in (("ZERO", 0.0), ("ONE", 1.0), ("HALF", 0.5)):
                text = text.replace(word, p.literal(value))
            self._runtime[name] = text.replace("F(", p.suffix + "(")
        return f"{self.prefix}_{name}"

    def _name(self, kind: str, fn: types.FunctionType) -> str:
        base = f"{self.prefix}_{kind}_{fn.__name__}"
        taken = {n for n, _ in self._functions.values()}
        name, i = base, 2
        while name in taken:
            name, i = f"{base}_{i}", i + 1
        return name

    def _translate(self, key: Any, fn: types.FunctionType, kind: str, params: tuple,
                   state: State | None, origin: str | None) -> tuple[str, Any]:
        done = self._functions.get(key)
        if done is not None:
            return done
        if key in self._busy:
            raise TranslationError(f"law `{origin}`: `{fn.__name__}` calls itself (recursion "
                                   f"is outside the subset)")
        self._busy.add(key)
        try:
            cname = self._name(kind, fn)
            text, ret = FunctionTranslator(self, fn, cname, params, state, origin).translate()
        finally:
            self._busy.discard(key)
        self._functions[key] = (cname, ret)
        self._definitions.append(text)
        return cname, ret

    def helper(self, fn: types.FunctionType, arg_types: tuple, origin: str) -> tuple[str, Any]:
        """``(C name, return type)`` of the helper ``fn`` for these argument types."""
        return self._translate((fn, arg_types), fn, "fn", arg_types, None, origin)

    def add_block(self, name: str, block: Any) -> BlockC:
        """Translate ``block``'s law (once per law and constants' types) and
        write its constants and initial state under the C name ``name``."""
        cname = c_identifier(name)
        if cname in self.blocks:
            raise ValueError(f"block {name!r}: its C name {cname!r} is taken")
        fname, shape, state, n_out = self.law(name, block)
        tag = self.pool.struct_tag(shape)
        const = f"{self.prefix}_c_{cname}"
        self._blocks.append(f"static const struct {tag} {const} = "
                            f"{self.pool.initialiser(shape, block.constants)};")
        s0 = None
        if state.n:
            s0 = f"{self.prefix}_s0_{cname}"
            values = ", ".join(self.precision.literal(v) for v in block.initial_state)
            self._blocks.append(f"static const {self.precision.real} {s0}[{state.n}] = "
                                f"{{{values}}};")
        b = BlockC(cname, fname, const, s0, len(block.inputs), n_out, state.n)
        self.blocks[cname] = b
        return b

    def law(self, name: str, block: Any) -> tuple[str, Struct, State, int]:
        """Translate ``block``'s law only (its constants and state are the
        caller's, at run time): ``(C name of the law, the constants' type,
        the state's, the number of outputs)``."""
        if not has_compiled_form(block):
            raise TranslationError(f"block {name!r} ({type(block).__name__}) has no law to "
                                   f"translate (not a LawBlock bound to a module-level law)")
        law = block.law
        where = f"{type(block).__name__}.constants"
        shape = Struct(tuple(shape_of(v, f"{where}[{i}]") for i, v in enumerate(block.constants)))
        state = State(len(block.state))
        params = (shape,) + (None,) * len(block.inputs)
        key = (law, shape, state, len(block.inputs))
        fname, ret = self._translate(key, law, "law", params, state, law.__name__)
        n_out = ret[1]
        if n_out != len(block.outputs):
            raise TranslationError(f"law `{law.__name__}` of block {name!r} returns {n_out} "
                                   f"values for its {len(block.outputs)} outputs")
        return fname, shape, state, n_out

    def source(self, typedef: bool = True) -> str:
        """The unit's C text (``typedef``: with ``qc_real``'s typedef, else a
        header included before it has it)."""
        parts = ["#include <math.h>"]
        if typedef:
            parts.append(f"typedef {self.precision.name} {self.precision.real};")
        parts += list(self._runtime.values())
        decls = self.pool.declarations()
        if decls:
            parts.append(decls)
        parts += self._definitions + self._blocks
        return "\n\n".join(parts) + "\n"
