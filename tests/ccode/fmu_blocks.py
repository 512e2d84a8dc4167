"""A co-simulation FMU as a block of quadcosim's master (tests only): the
controller FMU's outputs of the sample at t applied in the same step, or a
source FMU read at t (its values there) before it steps on."""
from __future__ import annotations

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


class FMUBlock:
    """The FMI 2.0 FMU at ``path`` with ports named as its variables.
    ``ahead``: a source FMU, whose outputs at t are those before its step
    from t (it samples ahead); else a controller FMU, whose outputs at t
    are those after its step from t (the sample at t)."""

    def __init__(self, path, step: float, start: float = 0.0, ahead: bool = False):
        md = read_model_description(str(path))
        self.unzip = extract(str(path))
        variables = {v.name: v for v in md.modelVariables}
        self.inputs = tuple(v.name for v in md.modelVariables if v.causality == "input")
        self.outputs = tuple(v.name for v in md.modelVariables if v.causality == "output")
        self._vi = [variables[n].valueReference for n in self.inputs]
        self._vo = [variables[n].valueReference for n in self.outputs]
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="b")
        self.h, self.start, self.ahead = step, start, ahead
        self.fmu.instantiate()
        self.reset()

    def reset(self) -> None:
        self.fmu.reset()
        self.fmu.setupExperiment(startTime=self.start)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def step(self, t, *inputs):
        before = tuple(self.fmu.getReal(self._vo)) if self.ahead else None
        if self._vi:
            self.fmu.setReal(self._vi, list(inputs))
        self.fmu.doStep(t, self.h)
        return before if self.ahead else tuple(self.fmu.getReal(self._vo))


def fmu_loop(d, components, replaced: dict):
    """Diagram ``d`` with the blocks of the components named in ``replaced``
    (``cosim.ccode.ssp.loop_components``) replaced by the blocks given."""
    from cosim.diagram import Diagram
    owner = {b: name for name, c in components.items() for b in c.blocks if name in replaced}
    out = Diagram(plant=d.plant)
    for name, block in d.blocks.items():
        if name not in owner:
            out.add(name, block, d.rates.get(name, 1))
    for name, block in replaced.items():
        out.add(name, block)
    out.aliases = {k: v for k, v in d.aliases.items() if k.split(".")[0] not in owner}
    for src, dst in d.connections:
        (sb, sp), (db, _) = src.split("."), dst.split(".")
        a, b = owner.get(sb), owner.get(db)
        if a is not None and a == b:
            continue
        s = f"{a}.{components[a].outputs[(sb, sp)]}" if a else src
        e = f"{b}.{components[b].inputs[(sb, sp)]}" if b else dst
        if (s, e) not in out.connections:
            out.connect(s, e)
    return out
