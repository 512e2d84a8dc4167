"""The block diagram: blocks, their connections and rates.

:class:`Diagram` is a plain container (named blocks, ``"block.port" ->
"block.port"`` connections, a rate per block as a multiple of the
communication step, the name of the plant). :func:`paper_diagram` is THE one
place that declares the paper's Fig. 3 for a configuration, a preset and a
scenario. The master (``cosim.master``) derives the execution order from a
diagram; nothing here runs anything.

The blocks of a scenario (its sources, its plant, the controllers with its
model copy) are built by ``cosim.scenario``; this module wires them.

Replace a block without touching the master::

    d = paper_diagram(cfg, "fuzzy", "ideal")
    d.replace("attitude_smc", MyAttitudeController())   # same ports
"""
from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controllers.presets import PRESETS

from .checks import ConfigError, check_distinct
from .scenario import (Scenario, block_fmu_path, controller_blocks, disturbance_block,
                       estimator_block, fmu_blocks, noise_block, payload_block, plant_block,
                       scenario_of, sensor_blocks, trajectory_block, wind_block)
from .schema import BLOCK_KEYS, POLICY_KEY, check_preset, policy_presets
from .signals import APPLIED, ESTIMATED, STATES

__all__ = ["Diagram", "paper_diagram", "fmu_block", "check_block_tables", "check_block_fmus",
           "resolve_policy_files", "CONTROLLERS", "CONTROLLER_SIDE", "OUTER_LOOP", "SETPOINTS",
           "POLICY_INNER", "loaded_policy"]


def _split(ref: str) -> tuple[str, str]:
    if not isinstance(ref, str) or ref.count(".") != 1 or ref.startswith(".") or ref.endswith("."):
        raise ValueError(f"a port is written 'block.port', got {ref!r}")
    block, port = ref.split(".")
    return block, port


@dataclass
class Diagram:
    """Blocks and connections of a co-simulation.

    Attributes
    ----------
    blocks : name -> block (the protocol of docs/architecture.md)
    connections : list of (source "block.output", destination "block.input")
    rates : name -> period as a multiple of the communication step (default 1)
    plant : the block whose outputs are those of the last communication point
        (the FMU); it runs last in each step
    aliases : "block.port" -> column name in the recorded results
        (default: the port name when unique, else "block.port")
    lead : outputs of the plant that describe the interval that ends at the
        communication point (the applied inputs); the recorder moves them one
        row earlier so that row k holds what was applied over [t_k, t_k+1]
    """

    blocks: dict[str, Any] = field(default_factory=dict)
    connections: list[tuple[str, str]] = field(default_factory=list)
    rates: dict[str, int] = field(default_factory=dict)
    plant: str | None = "plant"
    aliases: dict[str, str] = field(default_factory=dict)
    lead: set[str] = field(default_factory=set)

    def add(self, name: str, block: Any, rate: int = 1) -> "Diagram":
        if name in self.blocks:
            raise ValueError(f"block {name!r} is already in the diagram")
        if "." in name or not name:
            raise ValueError(f"block names must be non-empty and contain no '.', got {name!r}")
        for attr in ("inputs", "outputs", "step"):
            if not hasattr(block, attr):
                raise TypeError(f"block {name!r} ({type(block).__name__}) has no {attr!r}")
        if not isinstance(rate, int) or isinstance(rate, bool) or rate < 1:
            raise ValueError(f"rate of block {name!r} must be an integer >= 1, got {rate!r}")
        self.blocks[name] = block
        self.rates[name] = rate
        return self

    def connect(self, src: str, dst: str) -> "Diagram":
        _split(src)
        _split(dst)
        self.connections.append((src, dst))
        return self

    def connect_all(self, src_block: str, dst_block: str, ports: tuple[str, ...] | None = None,
                    rename: dict[str, str] | None = None) -> "Diagram":
        """Connect ``src_block.p -> dst_block.p`` for each port ``p`` (same names).

        ``rename`` maps a destination port to a different source port name.
        ``ports`` defaults to the destination's inputs that the source has.
        """
        rename = rename or {}
        src_outputs = tuple(self.blocks[src_block].outputs)
        if ports is None:
            ports = tuple(p for p in self.blocks[dst_block].inputs
                          if rename.get(p, p) in src_outputs)
        for p in ports:
            self.connect(f"{src_block}.{rename.get(p, p)}", f"{dst_block}.{p}")
        return self

    def replace(self, name: str, block: Any) -> "Diagram":
        """Swap a block for another with the same port names (a user's controller)."""
        old = self.blocks.get(name)
        if old is None:
            raise KeyError(f"no block {name!r} in the diagram (blocks: {', '.join(self.blocks)})")
        # Connections are by port name, so the order of the ports may differ.
        if set(block.inputs) != set(old.inputs) or set(block.outputs) != set(old.outputs):
            raise ValueError(
                f"block {name!r}: the replacement must have the same ports; "
                f"inputs {tuple(old.inputs)} -> {tuple(block.inputs)}, "
                f"outputs {tuple(old.outputs)} -> {tuple(block.outputs)}")
        self.blocks[name] = block
        return self

    def column_names(self) -> list[tuple[str, str, str]]:
        """(block, port, column name) for every output, in declaration order."""
        count: dict[str, int] = {}
        for b in self.blocks.values():
            for p in b.outputs:
                count[p] = count.get(p, 0) + 1
        out = []
        for bname, b in self.blocks.items():
            for p in b.outputs:
                ref = f"{bname}.{p}"
                out.append((bname, p, self.aliases.get(ref, p if count[p] == 1 else ref)))
        names = [c for _, _, c in out]
        dup = {c for c in names if names.count(c) > 1}
        if dup:
            raise ValueError(f"recorded column names are not unique: {sorted(dup)}")
        return out


# --------------------------------------------------------------------------
# The paper's Fig. 3
# --------------------------------------------------------------------------

#: The controller blocks of Fig. 3, in the order of their columns.
CONTROLLERS = ("scheduler_x", "scheduler_y", "reference_attitude", "reference_derivatives",
               "attitude_smc", "thrust_hsmc", "allocation")
#: The block that stands for the whole controller side (``[blocks.controller]``).
CONTROLLER_SIDE = "controller"
#: The rotor-speed commands, the controller side's outputs that the plant takes.
ROTOR_COMMANDS = ("Omega1", "Omega2", "Omega3", "Omega4")
#: The blocks of Fig. 3 that a policy replaces (the outer loop).
OUTER_LOOP = ("scheduler_x", "scheduler_y", "reference_attitude", "thrust_hsmc")
#: The outer loop's outputs that the inner loops take -> the policy's output port.
SETPOINTS = {"reference_attitude.phi_ref": "phi_ref", "reference_attitude.theta_ref": "theta_ref",
             "thrust_hsmc.U1": "U1"}
#: The preset whose inner loops (and sources, plant) a policy preset drives.
POLICY_INNER = "fuzzy"


def paper_diagram(cfg, preset: str, scenario: str | Scenario, fmu_path: str | Path | None = None,
                  plant: Any = None, controllers: dict[str, Any] | None = None) -> Diagram:
    """Fig. 3 of the paper as a :class:`Diagram`.

    Blocks: ``trajectory``, ``disturbance`` (``NoDisturbance`` unless the
    scenario has one), ``wind`` (only in a scenario with wind), ``noise``
    (only with measurement noise: ``[noise] enabled`` or the scenario's
    own), ``scheduler_x``, ``scheduler_y``, ``reference_attitude``,
    ``reference_derivatives``, ``attitude_smc``, ``thrust_hsmc``,
    ``allocation``, ``plant``, ``payload`` (only in a scenario with a
    payload, unknown to the controllers). The controllers see the measured
    states (``noise`` outputs) or the plant's states directly, and their
    model copy is the scenario's (lighter than the plant with ``mismatch``).
    What each scenario has: ``[scenarios.<name>]``; the blocks are built by
    ``cosim.scenario`` (``scenario``: its name, or the ``Scenario`` that
    ``cosim.scenario.scenario_of`` resolved from ``cfg``).

    ``plant`` and ``controllers`` substitute blocks (tests, user code);
    otherwise the FMU at ``fmu_path`` (default: ``fmu.build_fmu()``) and the
    preset's blocks from ``controllers.presets`` are used. The
    ``[blocks.<name>]`` tables that apply to the preset put FMUs in place of
    controller blocks (``cosim.fmi.block.FMUBlock``): ``controller`` (one
    FMU for the seven, fed the measured states and the references by name,
    its outputs recorded by their port names) or a block of its own name.
    """
    check_preset(preset, tables=cfg["presets"])
    sc = scenario_of(cfg, scenario)
    if preset in policy_presets(cfg["presets"]):
        return _policy_diagram(cfg, preset, sc, paper_diagram(cfg, POLICY_INNER, sc, fmu_path,
                                                              plant))
    d = Diagram()
    period = cfg["simulation"]["controller_period"]
    d.add("trajectory", trajectory_block(cfg), rate=period)
    d.add("disturbance", disturbance_block(cfg, sc))
    if sc.wind:
        d.add("wind", wind_block(cfg))
    if sc.noise:
        d.add("noise", noise_block(cfg), rate=period)
    src, meas = ("noise", {s: f"{s}_meas" for s in STATES}) if sc.noise else ("plant", {})
    if sc.sensors:  # the controllers fly on the estimate
        for name, block in sensor_blocks(cfg).items():
            d.add(name, block, rate=period)
        d.add("ekf", estimator_block(cfg, sc), rate=period)
        src, meas = "ekf", dict(zip(STATES, ESTIMATED))
    fmus = fmu_blocks(cfg, preset)
    side = fmus.get(CONTROLLER_SIDE)
    if side is not None:
        d.add(CONTROLLER_SIDE, fmu_block(cfg, CONTROLLER_SIDE, side), rate=period)
    else:
        blocks = controllers if controllers is not None else controller_blocks(cfg, preset, sc)
        for name in CONTROLLERS:
            block = blocks[name]
            if name in fmus:
                block = fmu_block(cfg, name, fmus[name], block)
            d.add(name, block, rate=period)
    d.add("plant", plant if plant is not None else plant_block(cfg, fmu_path, sc))
    if sc.payload:  # after the plant: the other columns keep their order
        d.add("payload", payload_block(cfg))
    if sc.noise:  # the states the controllers see
        d.connect_all("plant", "noise")
    if sc.sensors:
        _connect_sensors(d)
    if side is not None:
        _connect_side(d, src, meas)
    else:
        _connect_controllers(d, src, meas)
    _connect_plant(d, sc, CONTROLLER_SIDE if side is not None else "allocation")
    _name_columns(d)
    if side is not None:
        try:
            d.column_names()
        except ValueError as exc:
            raise ConfigError(f"blocks.{CONTROLLER_SIDE}.map", side["map"],
                              f"{side['fmu'].name}: {exc}; map the FMU's outputs to other "
                              "port names") from None
    return d


def fmu_block(cfg, name: str, table: dict, builtin: Any = None) -> Any:
    """The FMU of ``[blocks.<name>]`` (``table``: its file and map) as the
    block ``name``: with the ports of the built-in block ``builtin``, or
    those of the whole controller side (:func:`cosim.fmi.block.side_ports`).
    An FMU that does not fit is a ConfigError naming the key and the file."""
    from .fmi.block import FMUBlock, side_ports
    from .sources.trajectories import TRAJECTORY_OUTPUTS
    path = table["fmu"]
    try:
        if builtin is None:
            inputs, outputs = side_ports(path, table["map"], STATES + TRAJECTORY_OUTPUTS,
                                         ROTOR_COMMANDS, "the controller")
        else:
            inputs, outputs = tuple(builtin.inputs), tuple(builtin.outputs)
            for port, var in table["map"].items():
                if port not in inputs + outputs:
                    raise ConfigError(f"blocks.{name}.map.{port}", var,
                                      f"block {name!r} has no port {port!r} (its ports: "
                                      f"{', '.join(inputs + outputs)})")
        period = cfg.step * cfg["simulation"]["controller_period"]
        return FMUBlock(path, period, inputs, outputs, table["map"], name=name)
    except ConfigError:
        raise
    except FileNotFoundError:
        raise ConfigError(f"blocks.{name}.fmu", str(path), "file not found") from None
    except ValueError as exc:  # FMULoadError
        raise ConfigError(f"blocks.{name}.fmu", str(path), f"not usable as block {name!r}: "
                                                           f"{exc}") from None


def check_block_tables(blocks: dict) -> None:
    """``[blocks]`` (merged: ``cosim.config``): each table's name and keys,
    ConfigError naming the key (its FMU: :func:`check_block_fmus`)."""
    names = (CONTROLLER_SIDE, *CONTROLLERS)
    for name, table in blocks.items():
        key = f"blocks.{name}"
        if name not in names:
            raise ConfigError(key, table, f"unknown block (an FMU can stand for: "
                                          f"{', '.join(names)})")
        if not isinstance(table, dict):
            raise ConfigError(key, table, "must be a table (fmu = \"file.fmu\", map = {...})")
        for k, v in table.items():
            if k not in BLOCK_KEYS:
                raise ConfigError(f"{key}.{k}", v, f"unknown key (allowed here: "
                                                   f"{', '.join(BLOCK_KEYS)})")
        if "fmu" not in table:
            raise ConfigError(f"{key}.fmu", None, "missing: the FMU file of the block")
        if not isinstance(table["fmu"], str) or not table["fmu"]:
            raise ConfigError(f"{key}.fmu", table["fmu"], "must be the path of an FMU file")
        mapping = table.setdefault("map", {})
        if not isinstance(mapping, dict):
            raise ConfigError(f"{key}.map", mapping, "must be a table: port = \"FMU variable\"")
        for port, var in mapping.items():
            if not isinstance(var, str) or not var:
                raise ConfigError(f"{key}.map.{port}", var, "must be an FMU variable's name")
        presets = table.setdefault("presets", [])
        if not isinstance(presets, list) or not all(isinstance(p, str) for p in presets):
            raise ConfigError(f"{key}.presets", presets, "must be a list of preset names")
        for i, preset in enumerate(presets):
            check_preset(preset, f"{key}.presets[{i}]")
        check_distinct(f"{key}.presets", presets)
    side = blocks.get(CONTROLLER_SIDE)
    for name, table in blocks.items():
        if side is not None and name != CONTROLLER_SIDE:
            both = [p for p in PRESETS if (not side["presets"] or p in side["presets"])
                    and (not table["presets"] or p in table["presets"])]
            if both:
                raise ConfigError(f"blocks.{name}", table, f"preset {both[0]} has the whole "
                                  f"controller side as an FMU (blocks.{CONTROLLER_SIDE}): "
                                  "no block of it is left to replace (give each table presets)")


def check_block_fmus(cfg) -> None:
    """Every ``[blocks.<name>]`` FMU fits its block in every preset it
    applies to (``cosim.diagram.fmu_block``: the file, the archive, the
    variables against the ports)."""
    for name, table in fmu_blocks(cfg).items():
        if name == CONTROLLER_SIDE:
            fmu_block(cfg, name, table)
            continue
        ports = set()
        for preset in cfg["blocks"][name]["presets"] or PRESETS:
            builtin = controller_blocks(cfg, preset, gains="fixed")[name]
            if (tuple(builtin.inputs), tuple(builtin.outputs)) not in ports:
                ports.add((tuple(builtin.inputs), tuple(builtin.outputs)))
                fmu_block(cfg, name, table, builtin)


def resolve_policy_files(cfg) -> None:
    """Make every policy preset's file absolute (resolved against the
    configuration file's folder: a configuration rebuilt from its tables, in
    an ensemble's worker, finds it) and check it is a policy
    (:func:`controllers.policy.load_policy`): a ConfigError naming the key
    and the file otherwise."""
    for name in policy_presets(cfg["presets"]):
        table = cfg["presets"][name]
        value = table[POLICY_KEY]
        table[POLICY_KEY] = str(block_fmu_path(cfg.source, value).absolute())
        _policy_block(cfg, name, value)


def _policy_block(cfg, name: str, value: str | None = None) -> Any:
    path = cfg["presets"][name][POLICY_KEY]
    try:
        return loaded_policy(path)
    except ValueError as exc:
        raise ConfigError(f"presets.{name}.{POLICY_KEY}", value or path, str(exc)) from None


#: the policies read: path -> ((modification time (ns), size (bytes)), the MLPPolicy)
_POLICIES: dict[str, tuple[tuple[int, int], Any]] = {}


def loaded_policy(path: str) -> Any:
    """``controllers.policy.load_policy(path)``, the file read once while its
    modification time and size stay the same (a configuration is made for
    every run of an ensemble): a copy of the policy first read, its state
    its own."""
    from controllers.policy import load_policy
    try:
        st = os.stat(path)
    except OSError:
        return load_policy(path)  # its error, naming the file
    stamp = (st.st_mtime_ns, st.st_size)
    held = _POLICIES.get(path)
    if held is None or held[0] != stamp:
        held = _POLICIES[path] = (stamp, load_policy(path))
    return copy.deepcopy(held[1])


def _policy_diagram(cfg, preset: str, sc: Scenario, inner: Diagram) -> Diagram:
    """The policy preset ``preset``: :data:`POLICY_INNER`'s diagram ``inner``
    with its outer loop (:data:`OUTER_LOOP`) replaced by the blocks
    ``observation`` (``controllers.policy.PolicyObservation``) and ``policy``
    (the preset's ``MLPPolicy``), which feed the inner loops' set points
    (:data:`SETPOINTS`) and see what the outer loop saw (the measured states)."""
    from controllers.policy import PolicyObservation
    if CONTROLLER_SIDE in inner.blocks:
        raise ConfigError(f"presets.{preset}", cfg["presets"][preset], f"a policy replaces the "
                          f"outer loop of {POLICY_INNER}'s diagram, which [blocks."
                          f"{CONTROLLER_SIDE}] stands for")
    feeds = {dst: src for src, dst in inner.connections}
    d = Diagram(plant=inner.plant)
    policy = _policy_block(cfg, preset)
    for name, block in inner.blocks.items():
        if name == OUTER_LOOP[0]:
            d.add("observation", PolicyObservation(), rate=inner.rates[name])
            d.add("policy", policy, rate=inner.rates[name])
        if name not in OUTER_LOOP:
            d.add(name, block, rate=inner.rates[name])
    for src, dst in inner.connections:
        if _split(dst)[0] not in OUTER_LOOP:
            d.connect(f"policy.{SETPOINTS[src]}" if src in SETPOINTS else src, dst)
    for p in d.blocks["observation"].inputs:  # the references, and the states the HSMC saw
        d.connect(f"trajectory.{p}" if p.endswith("_ref") else feeds[f"thrust_hsmc.{p}"],
                  f"observation.{p}")
    for p in policy.inputs:
        d.connect(f"observation.{p}" if p.startswith("e_") else
                  feeds.get(f"thrust_hsmc.{p}", feeds.get(f"attitude_smc.{p}")), f"policy.{p}")
    d.aliases = {ref: col for ref, col in inner.aliases.items() if _split(ref)[0] not in OUTER_LOOP}
    d.aliases["policy.U1"] = inner.aliases["thrust_hsmc.U1"]
    d.lead = set(inner.lead)
    return d


def _connect_side(d: Diagram, src: str, meas: dict[str, str]) -> None:
    """The whole controller side's inputs by name: the states from ``src``
    (the plant, or the noise block, whose outputs are named ``meas``), the
    references from the trajectory."""
    for p in d.blocks[CONTROLLER_SIDE].inputs:
        source = f"{src}.{meas.get(p, p)}" if p in STATES else f"trajectory.{p}"
        d.connect(source, f"{CONTROLLER_SIDE}.{p}")


def _connect_controllers(d: Diagram, src: str, meas: dict[str, str]) -> None:
    """The controllers' connections: the states from ``src`` (the plant, or
    the noise block, whose outputs are named ``meas``), eq. (5) to (27)."""
    def feed(block: str, ports: tuple[str, ...]) -> None:
        for p in ports:
            d.connect(f"{src}.{meas.get(p, p)}", f"{block}.{p}")

    # Fuzzy gain schedulers, one per horizontal axis: ref ref_dot pos vel.
    for axis, vel in (("x", "vx"), ("y", "vy")):
        s = f"scheduler_{axis}"
        d.connect(f"trajectory.{axis}_ref", f"{s}.ref")
        d.connect(f"trajectory.v{axis}_ref", f"{s}.ref_dot")
        d.connect(f"{src}.{meas.get(axis, axis)}", f"{s}.pos")
        d.connect(f"{src}.{meas.get(vel, vel)}", f"{s}.vel")
    # Reference attitude, eq. (5)-(6).
    ra = "reference_attitude"
    for p in ("x_ref", "y_ref", "vx_ref", "vy_ref"):
        d.connect(f"trajectory.{p}", f"{ra}.{p}")
    feed(ra, ("x", "y", "vx", "vy", "psi"))
    for axis in ("x", "y"):
        d.connect(f"scheduler_{axis}.kp", f"{ra}.kp_{axis}")
        d.connect(f"scheduler_{axis}.kd", f"{ra}.kd_{axis}")
    # Reference derivatives.
    d.connect(f"{ra}.phi_ref", "reference_derivatives.phi_ref")
    d.connect(f"{ra}.theta_ref", "reference_derivatives.theta_ref")
    # Attitude SMC, eq. (8)-(13).
    sm = "attitude_smc"
    feed(sm, ("phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot"))
    d.connect(f"{ra}.phi_ref", f"{sm}.phi_ref")
    d.connect(f"{ra}.theta_ref", f"{sm}.theta_ref")
    for p in ("phi_ref_dot", "phi_ref_ddot", "theta_ref_dot", "theta_ref_ddot"):
        d.connect(f"reference_derivatives.{p}", f"{sm}.{p}")
    for p in ("psi_ref", "psi_ref_dot", "psi_ref_ddot"):
        d.connect(f"trajectory.{p}", f"{sm}.{p}")
    # Thrust HSMC, eq. (17)-(27).
    th = "thrust_hsmc"
    feed(th, ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi"))
    for p in ("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref", "az_ref"):
        d.connect(f"trajectory.{p}", f"{th}.{p}")
    # Allocation, eq. (2) inverted.
    d.connect(f"{th}.U1", "allocation.U1")
    for p in ("U2", "U3", "U4"):
        d.connect(f"{sm}.{p}", f"allocation.{p}")


def _connect_sensors(d: Diagram) -> None:
    """The sensors read the plant; the EKF reads every sensor's outputs."""
    for name in ("imu", "position", "barometer", "yaw"):
        d.connect_all("plant", name)
        d.connect_all(name, "ekf")


def _connect_plant(d: Diagram, sc: Scenario, rotors: str) -> None:
    """The plant's inputs: the rotor speeds (from the block ``rotors``), the
    disturbance, and the payload and the wind where the scenario has them."""
    for i in range(1, 5):
        d.connect(f"{rotors}.Omega{i}", f"plant.Omega{i}")
        d.connect(f"disturbance.dU{i}", f"plant.dU{i}")
    if sc.payload:
        d.connect("payload.m_payload", "plant.m_payload")
    if sc.wind:
        d.connect_all("wind", "plant")


def _name_columns(d: Diagram) -> None:
    """The recorded columns' names of Fig. 3 (commanded and applied inputs,
    each axis's gains and errors) and the applied inputs the recorder leads."""
    d.aliases.update({
        "thrust_hsmc.U1": "U1_cmd", "attitude_smc.U2": "U2_cmd",
        "attitude_smc.U3": "U3_cmd", "attitude_smc.U4": "U4_cmd",
        "plant.U1": "U1_applied", "plant.U2": "U2_applied",
        "plant.U3": "U3_applied", "plant.U4": "U4_applied",
    })
    for axis in ("x", "y"):
        for p in ("kp", "kd", "e", "e_dot"):
            d.aliases[f"scheduler_{axis}.{p}"] = f"{p}_{axis}"
    d.lead = {f"plant.{u}" for u in APPLIED}
