"""The whole loop of Fig. 3 as an SSP 1.0 archive, and quadcosim's master
with the one-step delay such an archive's masters give (docs/ssp.md).

:func:`export_ssp` writes ``loop.ssp``: ``SystemStructure.ssd`` (the
components ``scenario``, ``controller`` and ``plant``, their connectors, and
the connections between them derived from the diagram's declared
connections, ``cosim/diagram.py``), the three FMUs under ``resources/``, the
plant's parameter values as ``resources/plant.ssv`` and a
``DefaultExperiment`` with the run's start and stop time (the communication
step in an annotation libcosim reads, ``com.opensimulationplatform``).

A master that passes values between FMUs after every step (libcosim's
fixed-step algorithm, fmpy's ``simulate_ssp``) hands the plant, for its step
from t_k, the controller's outputs after the controller's step from
t_(k-1): the command of the sample at t_(k-1). quadcosim's master applies
the command of the sample at t_k. :func:`delayed_diagram` inserts that one
step (a :class:`UnitDelay` between the allocation and the plant) into a
diagram, so that quadcosim's master gives the other tools' trajectories.
The archive's step is the run's / ``ticks`` (default 10), its controller and
scenario FMUs sampling at their own periods in ticks of that step
(``QC_TICKS``, fmu/controller/model.c), so that the delay is one tick.
"""
from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from controllers.block import LawBlock

from ..diagram import CONTROLLERS, Diagram
from .fmus import SOURCES, controller_fmu_name, scenario_fmu_name

__all__ = ["NAMESPACES", "Component", "loop_components", "loop_connections", "system_structure",
           "parameter_values", "export_ssp", "UnitDelay", "delayed_diagram"]

NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _prefix, _uri in NAMESPACES.items():
    ET.register_namespace(_prefix, _uri)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NAMESPACES[prefix]}}}{tag}"


@dataclass
class Component:
    """One FMU of the loop: its name in the SSD, its file under
    ``resources/``, the diagram's blocks it holds, and its variables: inputs
    by the diagram output (block, port) they take, outputs by the diagram
    output they are."""

    name: str
    source: str
    blocks: tuple[str, ...]
    inputs: dict[tuple[str, str], str] = field(default_factory=dict)
    outputs: dict[tuple[str, str], str] = field(default_factory=dict)


def _law_component(name: str, source: str, module, columns: dict) -> Component:
    """A component over a generated law (the module's inputs and outputs are
    named; its ``input_columns``/``output_columns`` name the diagram outputs)."""
    by_column = {c: ref for ref, c in columns.items()}
    return Component(name, source, module.blocks,
                     {by_column[c]: v for c, v in zip(module.input_columns, module.inputs)},
                     {by_column[c]: v for c, v in zip(module.output_columns, module.outputs)})


def loop_components(d: Diagram, controller, scenario, preset: str, scenario_name: str,
                    plant_source: str = "Quadcopter.fmu") -> dict[str, Component]:
    """The three components of diagram ``d`` (of ``preset`` in
    ``scenario_name``): ``scenario`` and ``controller`` over their modules
    (``cosim.ccode.fmus.scenario_law``, ``controller_law``), ``plant`` with
    the plant block's ports as its variables."""
    columns = {(b, p): c for b, p, c in d.column_names()}
    sources = {dst: src for src, dst in d.connections}
    plant = d.plant
    inputs = {}
    for p in d.blocks[plant].inputs:
        src = sources.get(f"{plant}.{p}")
        if src is not None:
            inputs[tuple(src.split("."))] = p
    return {
        "scenario": _law_component("scenario", f"{scenario_fmu_name(scenario_name)}.fmu",
                                   scenario, columns),
        "controller": _law_component("controller", f"{controller_fmu_name(preset)}.fmu",
                                     controller, columns),
        "plant": Component("plant", plant_source, (plant,), inputs,
                           {(plant, p): p for p in d.blocks[plant].outputs}),
    }


def loop_connections(d: Diagram, components: dict[str, Component]
                     ) -> list[tuple[str, str, str, str]]:
    """``(start component, start connector, end component, end connector)``
    for each of ``d``'s connections between two components, once each."""
    owner = {b: c.name for c in components.values() for b in c.blocks}
    out: list[tuple[str, str, str, str]] = []
    for src, dst in d.connections:
        sb, sp = src.split(".")
        db, _ = dst.split(".")
        a, b = owner.get(sb), owner.get(db)
        if a is None or b is None or a == b:
            continue
        row = (a, components[a].outputs[(sb, sp)], b, components[b].inputs[(sb, sp)])
        if row not in out:
            out.append(row)
    return out


def _connector(parent: ET.Element, name: str, kind: str) -> None:
    c = ET.SubElement(parent, _q("ssd", "Connector"), name=name, kind=kind)
    ET.SubElement(c, _q("ssc", "Real"))


def system_structure(name: str, components: dict[str, Component],
                     connections: list[tuple[str, str, str, str]], parameters: dict[str, float],
                     start_time: float, stop_time: float, step: float) -> str:
    """The text of ``SystemStructure.ssd`` (SSP 1.0)."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=name,
                      generationTool="quadcosim (cosim/ccode/ssp.py)")
    system = ET.SubElement(root, _q("ssd", "System"), name=name)
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for comp in components.values():
        e = ET.SubElement(elements, _q("ssd", "Component"), name=comp.name,
                          type="application/x-fmu-sharedlibrary",
                          source=f"resources/{comp.source}")
        connectors = ET.SubElement(e, _q("ssd", "Connectors"))
        for var in dict.fromkeys(comp.inputs.values()):
            _connector(connectors, var, "input")
        for var in comp.outputs.values():
            _connector(connectors, var, "output")
        if comp.name == "plant" and parameters:
            for var in parameters:
                _connector(connectors, var, "parameter")
            bindings = ET.SubElement(e, _q("ssd", "ParameterBindings"))
            ET.SubElement(bindings, _q("ssd", "ParameterBinding"), source="resources/plant.ssv")
    wires = ET.SubElement(system, _q("ssd", "Connections"))
    for a, ac, b, bc in connections:
        ET.SubElement(wires, _q("ssd", "Connection"), startElement=a, startConnector=ac,
                      endElement=b, endConnector=bc)
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(start_time),
                               stopTime=repr(stop_time))
    note = ET.SubElement(ET.SubElement(experiment, _q("ssd", "Annotations")),
                         _q("ssc", "Annotation"), type="com.opensimulationplatform")
    ET.SubElement(ET.SubElement(note, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
                  baseStepSize=repr(step))
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def parameter_values(name: str, parameters: dict[str, float]) -> str:
    """The text of an SSP 1.0 parameter set (``.ssv``) of real values."""
    root = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=name)
    values = ET.SubElement(root, _q("ssv", "Parameters"))
    for var, value in parameters.items():
        p = ET.SubElement(values, _q("ssv", "Parameter"), name=var)
        ET.SubElement(p, _q("ssv", "Real"), value=repr(float(value)))
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def export_ssp(preset: str, scenario: str, out: Path, fmi_version: int = 2, config=None,
               precision: str = "double", ticks: int = 10) -> Path:
    """Write the loop of ``preset`` in ``scenario`` as the SSP 1.0 archive ``out``.

    Parameters
    ----------
    preset, scenario : str
        The preset and scenario of the loop.
    out : Path
        The archive (``.ssp``), written under a temporary name and renamed.
    fmi_version : int
        2 (default) or 3: the FMUs' version (libcosim and fmpy's SSP runner
        take FMI 2.0).
    config : Config, path or mapping, optional
        The configuration (default: the built-in one).
    precision : str
        The controller's C, ``double`` or ``float``.
    ticks : int
        N >= 1 (default 10): the communication step of the archive (its
        libcosim annotation) is the run's step / N, and the controller and scenario
        FMUs take it while sampling at their own periods, so that the
        masters' one-step delay is step / N (docs/ssp.md).

    Returns
    -------
    Path
        ``out``.
    """
    from fmu import build_fmu

    from ..scenario import scenario_of
    from ..simulation import as_config, build_diagram
    from .fmus import (build_controller_fmu, build_scenario_fmu, controller_law,
                       scenario_law)
    cfg = as_config(config)
    sim = cfg["simulation"]
    d = build_diagram(cfg, preset, scenario)
    # each FMU's tick is the archive's step: its period (a number of steps) times ticks
    ctrl_ticks, source_ticks = (ticks * min(d.rates[b] for b in side if b in d.blocks)
                                for side in (CONTROLLERS, SOURCES))
    controller, _ = controller_law(d, sim["step"], precision, ctrl_ticks)
    sources, _ = scenario_law(d, sim["step"], sim["start_time"], ticks=source_ticks)
    components = loop_components(d, controller, sources, preset, scenario)
    files = {
        components["controller"].source: build_controller_fmu(
            preset, scenario, fmi_version, precision, config=cfg, ticks=ctrl_ticks),
        components["scenario"].source: build_scenario_fmu(scenario, fmi_version, config=cfg,
                                                          ticks=source_ticks),
        components["plant"].source: build_fmu(fmi_version=fmi_version),
    }
    parameters = dict(scenario_of(cfg, scenario).plant)
    ssd = system_structure(f"{preset}_{scenario}", components, loop_connections(d, components),
                           parameters, sim["start_time"], sim["stop_time"], sim["step"] / ticks)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", ssd)
            for name, path in files.items():
                zf.write(path, f"resources/{name}")
            if parameters:
                zf.writestr("resources/plant.ssv", parameter_values("plant", parameters))
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


# --------------------------------------------------------------------------
# The one-step delay
# --------------------------------------------------------------------------

def _delay_law(c, s, t, u1, u2, u3, u4):
    y1, y2, y3, y4 = s[0], s[1], s[2], s[3]
    s[0] = u1
    s[1] = u2
    s[2] = u3
    s[3] = u4
    return (y1, y2, y3, y4)


class UnitDelay(LawBlock):
    """The rotor-speed commands one step late: ``Omega_i`` (rad/s) at step k
    is ``u_i`` of step k - 1, 0 at the first step (a controller FMU's
    outputs before its first sample)."""

    inputs = ("u1", "u2", "u3", "u4")
    outputs = ("Omega1", "Omega2", "Omega3", "Omega4")
    law = staticmethod(_delay_law)

    def __init__(self) -> None:
        self.bind((), (0.0, 0.0, 0.0, 0.0))


def _zero_start_law(c, s, t, u):
    y = u if s[0] > 0.5 else 0.0
    s[0] = 1.0
    return (y,)


class ZeroStart(LawBlock):
    """A connection of a master that starts it at 0: ``passed`` is 0 at the first
    step, then ``u`` (fmpy's ``simulate_ssp`` does not pass the outputs after
    initialization)."""

    inputs = ("u",)
    outputs = ("passed",)
    law = staticmethod(_zero_start_law)

    def __init__(self) -> None:
        self.bind((), (0.0,))


def delayed_diagram(d: Diagram, zero_start: bool = False, ticks: int = 1) -> Diagram:
    """``d`` with a :class:`UnitDelay` ``delay`` between the allocation and
    the plant (recorded as ``Omega<i>_delayed``): quadcosim's master then
    applies the commands as a master that passes values after every step
    does (libcosim). ``zero_start``: every connection between the scenario,
    the controllers and the plant also passes 0 in the first step (a
    :class:`ZeroStart` on each, as fmpy's ``simulate_ssp``). ``ticks`` = N
    > 1: the archive of ``export_ssp(..., ticks=N)``, whose master steps
    step / N; every block but the plant and the delay then runs every N
    steps (its rate times N), so the returned diagram is to be run at step /
    N, and the delay is one such step. ``d`` is changed and returned."""
    if not isinstance(ticks, int) or isinstance(ticks, bool) or ticks < 1:
        raise ValueError(f"ticks must be a whole number >= 1, got {ticks!r}")
    for name in d.blocks:
        if name != d.plant:
            d.rates[name] *= ticks
    d.add("delay", UnitDelay())
    d.connections = [(src, dst) for src, dst in d.connections
                     if not (src.startswith("allocation.Omega") and dst.startswith(f"{d.plant}."))]
    for i in range(1, 5):
        d.connect(f"allocation.Omega{i}", f"delay.u{i}")
        d.connect(f"delay.Omega{i}", f"{d.plant}.Omega{i}")
        d.aliases[f"delay.Omega{i}"] = f"Omega{i}_delayed"
        d.aliases[f"allocation.Omega{i}"] = f"Omega{i}"
    if zero_start:
        _zero_start(d)
    return d


def _zero_start(d: Diagram) -> None:
    """A :class:`ZeroStart` on every connection between two components."""
    def side(block: str) -> str:
        return "controller" if block in CONTROLLERS or block == "delay" else "scenario" if block in SOURCES else block

    kept, starts = [], {}
    for src, dst in d.connections:
        if side(src.split(".")[0]) == side(dst.split(".")[0]):
            kept.append((src, dst))
            continue
        if src not in starts:
            starts[src] = name = f"start{len(starts)}"
            d.add(name, ZeroStart(), rate=d.rates.get(dst.split(".")[0], 1))
            kept.append((src, f"{name}.u"))
        kept.append((f"{starts[src]}.passed", dst))
    d.connections = kept
