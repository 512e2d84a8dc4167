"""The controller side of a diagram as one C module: ``<prefix>.h`` and ``<prefix>.c``.

The controller side is the blocks of ``cosim.diagram.CONTROLLERS`` (gains,
reference attitude, reference derivatives, attitude SMC, thrust HSMC or the
adaptive thrust, allocation), in the schedule's execution order. The
trajectory, the disturbance, the wind, the payload and the measurement noise
are the scenario's side: the controller module's inputs are what those and
the plant feed the controller blocks, the measured states first (the plant's
states, or the noise block's outputs, named by the state: ``x``, not
``x_meas``), then the references (the trajectory's outputs), each group in
its source's port order. Its outputs are the controller outputs the plant
takes (the rotor-speed commands), in the plant's input order, then every
other controller output (gains, errors, sliding variables, commands) in the
recorded columns' order, named as the recorded columns.

The contract (``qc`` is the prefix; ``qc_real`` is ``double``, or ``float``
in the float build)::

    #define QC_N_INPUTS  n    /* measured states then references: qc_input_names */
    #define QC_N_OUTPUTS m    /* rotor-speed commands first: qc_output_names */
    #define QC_N_BLOCKS  b
    #define QC_PERIOD    p    /* s: the period qc_step is called at */
    typedef struct { ... } qc_state;   /* every block's state and outputs */
    void qc_init(qc_state *s);
    int  qc_step(qc_state *s, qc_real t, const qc_real in[QC_N_INPUTS],
                 qc_real out[QC_N_OUTPUTS]);  /* 0; k > 0: block k-1 met a non-finite input */
    extern const char *const qc_input_names[QC_N_INPUTS], *const qc_output_names[QC_N_OUTPUTS];
    extern const char *const qc_block_names[QC_N_BLOCKS];

Blocks whose rate is a multiple of the fastest controller block's run every
``rate / fastest``-th call, their outputs held in ``qc_state`` between (as
the master holds its slots).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..diagram import CONTROLLERS, Diagram
from ..master import Schedule
from .unit import Unit

__all__ = ["ControllerModule", "controller_module"]


@dataclass(frozen=True)
class ControllerModule:
    """The generated module: ``header`` (``<prefix>.h``) and ``source``
    (``<prefix>.c``), the names of its inputs, outputs and blocks, the
    recorded columns each input and output corresponds to, and its period (s)."""

    prefix: str
    precision: str
    header: str
    source: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    blocks: tuple[str, ...]
    input_columns: tuple[str, ...]
    output_columns: tuple[str, ...]
    period: float
    rate: int

    def files(self) -> dict[str, str]:
        """File name -> text."""
        return {f"{self.prefix}.h": self.header, f"{self.prefix}.c": self.source}


def _side(d: Diagram, side: tuple[str, ...]
          ) -> tuple[list[str], list[tuple[str, str]], list[tuple[str, str]]]:
    """(the blocks of ``side`` in execution order, the external (block, port)
    they read, the (block, port) outputs of the module) of diagram ``d``."""
    order = [b for b in Schedule(d).order if b in side]
    inside = set(order)
    sources = {dst: src for src, dst in d.connections}
    names = list(d.blocks)
    external = []
    for b in order:
        for p in d.blocks[b].inputs:
            sb, sp = sources[f"{b}.{p}"].split(".")
            if sb not in inside and (sb, sp) not in external:
                external.append((sb, sp))
    measured = (d.plant, "noise")
    external.sort(key=lambda r: (r[0] not in measured, names.index(r[0]),
                                 list(d.blocks[r[0]].outputs).index(r[1])))
    to_plant = [tuple(sources[f"{d.plant}.{p}"].split(".")) for p in d.blocks[d.plant].inputs
                if f"{d.plant}.{p}" in sources]
    first = [r for r in to_plant if r[0] in inside]
    rest = [(b, p) for b in names if b in inside for p in d.blocks[b].outputs
            if (b, p) not in first]
    return order, external, first + rest


def _rates(d: Diagram, order: list[str]) -> tuple[int, dict[str, int]]:
    """(the fastest controller rate, block -> calls of qc_step per run of it)."""
    rates = {b: d.rates.get(b, 1) for b in order}
    fastest = min(rates.values())
    for b, r in rates.items():
        if r % fastest:
            raise ValueError(f"block {b!r} runs every {r} steps, not a multiple of the fastest "
                             f"controller block's {fastest}: qc_step cannot hold it")
    return fastest, {b: r // fastest for b, r in rates.items()}


def controller_module(d: Diagram, step: float, prefix: str = "qc", precision: str = "double",
                      side: tuple[str, ...] = CONTROLLERS) -> ControllerModule:
    """The controller side of ``d`` (module docstring) as a C module; ``step``
    is the communication step (s) the diagram's rates count. ``side`` names
    the blocks the module holds (default: the controllers; the scenario
    FMU's module, ``cosim.ccode.fmus``, holds the sources)."""
    order, external, outs = _side(d, side)
    fastest, every = _rates(d, order)
    unit = Unit(precision, prefix)
    blocks = {b: unit.add_block(b, d.blocks[b]) for b in order}
    columns = {(b, p): c for b, p, c in d.column_names()}
    input_names = tuple(p[:-5] if p.endswith("_meas") else p for _, p in external)
    if len(set(input_names)) != len(input_names):
        raise ValueError(f"the controller inputs' names are not unique: {input_names}")
    P, R = prefix.upper(), unit.precision.real
    multirate = any(n > 1 for n in every.values())
    fields = ["    long k;  /* qc_step calls since qc_init */"] if multirate else []
    for b, c in blocks.items():
        if c.n_state:
            fields.append(f"    {R} x_{c.name}[{c.n_state}];  /* state of {b} */")
        fields.append(f"    {R} y_{c.name}[{c.n_outputs}];  /* outputs of {b} */")
    header = "\n".join([
        "/* Generated by cosim.ccode from the blocks' laws: do not edit. */",
        f"#ifndef {P}_CONTROLLER_H", f"#define {P}_CONTROLLER_H", "",
        f"typedef {precision} {R};",
        f"#define {P}_N_INPUTS {len(external)}",
        f"#define {P}_N_OUTPUTS {len(outs)}",
        f"#define {P}_N_BLOCKS {len(order)}",
        f"#define {P}_PERIOD {unit.precision.literal(step * fastest)}  /* s */", "",
        "typedef struct {", *fields, f"}} {prefix}_state;", "",
        f"void {prefix}_init({prefix}_state *s);",
        f"int {prefix}_step({prefix}_state *s, {R} t, const {R} in[{P}_N_INPUTS], "
        f"{R} out[{P}_N_OUTPUTS]);",
        f"extern const char *const {prefix}_input_names[{P}_N_INPUTS];",
        f"extern const char *const {prefix}_output_names[{P}_N_OUTPUTS];",
        f"extern const char *const {prefix}_block_names[{P}_N_BLOCKS];", "",
        "#endif", ""])
    out_names = tuple(columns[r] for r in outs)
    body = [f'#include "{prefix}.h"', unit.source(typedef=False),
            _names(f"{prefix}_input_names", input_names, f"{P}_N_INPUTS"),
            _names(f"{prefix}_output_names", out_names, f"{P}_N_OUTPUTS"),
            _names(f"{prefix}_block_names", order, f"{P}_N_BLOCKS"),
            _init(prefix, blocks, multirate),
            _step(prefix, R, d, blocks, every, external, outs, multirate)]
    return ControllerModule(prefix, precision, header, "\n".join(body), input_names, out_names,
                            tuple(order), tuple(columns[r] for r in external), out_names,
                            step * fastest, fastest)


def _names(name: str, items, size: str) -> str:
    """A ``const char *const`` array of names."""
    quoted = ", ".join(f'"{i}"' for i in items)
    return f"const char *const {name}[{size}] = {{{quoted}}};\n"


def _init(prefix: str, blocks: dict, multirate: bool) -> str:
    """qc_init: the initial states, the outputs 0 (the master's slots start at 0)."""
    lines = [f"void {prefix}_init({prefix}_state *s) {{", "    int i;"]
    if multirate:
        lines.append("    s->k = 0L;")
    for c in blocks.values():
        if c.n_state:
            lines.append(f"    for (i = 0; i < {c.n_state}; i++) s->x_{c.name}[i] = "
                         f"{c.initial_state}[i];")
        lines.append(f"    for (i = 0; i < {c.n_outputs}; i++) s->y_{c.name}[i] = 0;")
    return "\n".join(lines + ["}\n"])


def _step(prefix: str, R: str, d: Diagram, blocks: dict, every: dict, external: list,
          outs: list, multirate: bool) -> str:
    """qc_step: each block's inputs gathered, its law called, the outputs copied."""
    sources = {dst: src for src, dst in d.connections}
    lines = [f"int {prefix}_step({prefix}_state *s, {R} t, const {R} in[{prefix.upper()}"
             f"_N_INPUTS], {R} out[{prefix.upper()}_N_OUTPUTS]) {{"]
    width = max([c.n_inputs for c in blocks.values()] + [1])
    lines += [f"    {R} x[{width}];", "    int status;", "    (void)x; (void)status; (void)in;"]
    for i, (b, c) in enumerate(blocks.items()):
        indent = "    "
        if every[b] > 1:
            lines.append(f"    if (s->k % {every[b]}L == 0L) {{")
            indent = "        "
        for j, p in enumerate(d.blocks[b].inputs):
            sb, sp = sources[f"{b}.{p}"].split(".")
            value = (f"in[{external.index((sb, sp))}]" if (sb, sp) in external else
                     f"s->y_{blocks[sb].name}[{list(d.blocks[sb].outputs).index(sp)}]")
            lines.append(f"{indent}x[{j}] = {value};")
        state = f"s->x_{c.name}" if c.n_state else "0"
        lines.append(f"{indent}status = {c.call(state, 't', 'x', f's->y_{c.name}')};")
        lines.append(f"{indent}if (status) return {i + 1};")
        if every[b] > 1:
            lines.append("    }")
    if multirate:
        lines.append("    s->k += 1L;")
    for j, (b, p) in enumerate(outs):
        lines.append(f"    out[{j}] = s->y_{blocks[b].name}[{list(d.blocks[b].outputs).index(p)}];")
    return "\n".join(lines + ["    return 0;", "}\n"])
