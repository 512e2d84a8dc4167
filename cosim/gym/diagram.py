"""The diagram a policy acts in: Fig. 3 with the outer loop cut out.

:func:`policy_diagram` takes the paper's diagram of a preset and scenario
(``cosim.diagram.paper_diagram``) and removes the blocks that a policy
replaces (``cosim.diagram.OUTER_LOOP``: the two gain schedulers, the reference attitude
of eq. 5-6 and the thrust HSMC of eq. 17-27). In their place a
:class:`Setpoints` block holds the policy's action, the set points of the
inner loops (``cosim.diagram.SETPOINTS``: ``phi_ref``, ``theta_ref`` in rad, ``U1``
in N), and feeds the ports those blocks fed: the reference derivatives, the
attitude SMC (eq. 8-16) and the allocation (eq. 2 inverted). Everything else
(the sources, the inner loops, the plant FMU, the recorded names) is the
preset's own, so that the action the removed blocks would give reproduces
the preset's run (:mod:`cosim.gym.preset_policy`).
"""
from __future__ import annotations

from controllers.block import LawBlock

from ..diagram import OUTER_LOOP, SETPOINTS, Diagram, _split, paper_diagram

__all__ = ["Setpoints", "PolicyDiagram", "policy_diagram"]

#: the block that holds the action
POLICY = "policy"


class Setpoints(LawBlock):
    """The policy's action held as the inner loops' set points.

    No inputs; outputs ``phi_ref theta_ref`` (rad) and ``U1`` (N), the
    values last written into ``state`` (:meth:`hold`).
    """

    inputs = ()
    outputs = ("phi_ref", "theta_ref", "U1")

    def __init__(self) -> None:
        self.bind((), (0.0, 0.0, 0.0))

    @staticmethod
    def law(c, s, t):
        return s[0], s[1], s[2]

    def hold(self, phi_ref: float, theta_ref: float, U1: float) -> None:
        """Hold a new action (rad, rad, N) from the next step on."""
        self.state[0], self.state[1], self.state[2] = phi_ref, theta_ref, U1


class PolicyDiagram:
    """A policy's diagram and what was cut out of the preset's.

    Attributes
    ----------
    diagram : Diagram
        Fig. 3 with ``OUTER_LOOP`` removed and the block ``policy``
        (:class:`Setpoints`) in their place.
    setpoints : Setpoints
        The block ``policy``.
    removed : dict
        The removed blocks by name (the preset's, with their state).
    removed_inputs : list of (source "block.port", destination "block.port")
        The connections into the removed blocks, in the paper diagram's terms
        (sources: the trajectory, the plant or the noise, or a removed block).
    paper : Diagram
        The preset's own diagram (its plant is the same object).
    """

    def __init__(self, diagram: Diagram, setpoints: Setpoints, removed: dict,
                 removed_inputs: list[tuple[str, str]], paper: Diagram):
        self.diagram = diagram
        self.setpoints = setpoints
        self.removed = removed
        self.removed_inputs = removed_inputs
        self.paper = paper


def policy_diagram(cfg, preset: str, scenario, fmu_path=None) -> PolicyDiagram:
    """The diagram of ``preset`` in ``scenario`` with the outer loop replaced
    by a :class:`Setpoints` block (the module docstring).

    Raises
    ------
    ValueError
        When the preset's diagram has not the blocks of the outer loop (a
        ``[blocks.controller]`` FMU stands for the whole controller side) or
        has an FMU block (``[blocks.<name>]``).
    """
    paper = paper_diagram(cfg, preset, scenario, fmu_path=fmu_path)
    missing = [name for name in OUTER_LOOP if name not in paper.blocks]
    if missing:
        raise ValueError(f"preset {preset!r}: a policy replaces the blocks "
                         f"{', '.join(OUTER_LOOP)}, "
                         f"but its diagram has none named {', '.join(missing)} "
                         "(a [blocks.controller] FMU stands for them)")
    fmus = [name for name, b in paper.blocks.items()
            if name != paper.plant and callable(getattr(b, "start", None))]
    if fmus:  # the environment's stepper starts the plant only
        raise ValueError(f"preset {preset!r}: block {fmus[0]!r} is an FMU ([blocks.{fmus[0]}]); "
                         "the environment runs the built-in blocks only")
    d = Diagram(plant=paper.plant)
    setpoints = Setpoints()
    for name, block in paper.blocks.items():
        if name == OUTER_LOOP[0]:
            d.add(POLICY, setpoints, rate=paper.rates[name])
        if name not in OUTER_LOOP:
            d.add(name, block, rate=paper.rates[name])
    removed_inputs = []
    for src, dst in paper.connections:
        if _split(dst)[0] in OUTER_LOOP:
            removed_inputs.append((src, dst))
        else:
            d.connect(f"{POLICY}.{SETPOINTS[src]}" if src in SETPOINTS else src, dst)
    d.aliases = {ref: col for ref, col in paper.aliases.items()
                 if _split(ref)[0] not in OUTER_LOOP}
    d.aliases[f"{POLICY}.U1"] = paper.aliases["thrust_hsmc.U1"]  # U1_cmd, as in the preset's run
    d.lead = set(paper.lead)
    removed = {name: paper.blocks[name] for name in OUTER_LOOP}
    return PolicyDiagram(d, setpoints, removed, removed_inputs, paper)
