"""A preset's own outer loop as a policy of :class:`~cosim.gym.env.TrackEnv`.

:class:`PresetPolicy` runs the blocks that the environment's diagram cut out
(``cosim.gym.diagram.OUTER_LOOP``: the gain schedulers, the reference
attitude, the thrust HSMC, the preset's very objects) on the environment's
current port values, as the paper's diagram wires them, and returns their
set points as the action. Stepping the environment with it reproduces the
preset's recorded run (``cosim.simulate``) bit for bit: the baseline a
learned policy is compared with, and the environment's test.
"""
from __future__ import annotations

import numpy as np

from ..diagram import _split
from ..master import Schedule
from ..diagram import OUTER_LOOP, SETPOINTS

__all__ = ["PresetPolicy"]


class PresetPolicy:
    """The outer loop of the environment's preset (module docstring).

    Parameters
    ----------
    env : TrackEnv (or a wrapper of one)
    """

    def __init__(self, env):
        self.env = env.unwrapped
        pd = self.env.policy_diagram
        feeds = dict((dst, src) for src, dst in pd.removed_inputs)
        order = [n for n in Schedule(pd.paper).order if n in OUTER_LOOP]
        self.blocks = pd.removed
        self.calls = [(name, pd.removed[name].step,
                       [_split(feeds[f"{name}.{p}"]) for p in pd.removed[name].inputs])
                      for name in order]
        self.setpoints = [_split(ref) for ref in SETPOINTS]

    def reset(self) -> None:
        """Reset the blocks (after the environment's reset)."""
        for b in self.blocks.values():
            b.reset()

    def __call__(self, observation=None) -> np.ndarray:
        """The action (phi_ref, theta_ref in rad, U1 in N) the preset's blocks
        give at the environment's current step (``observation`` unused: the
        blocks read the ports they read in the preset's diagram)."""
        st = self.env.stepper
        t = st.time
        out: dict[tuple[str, str], float] = {}
        for name, step, sources in self.calls:
            args = [out[s] if s[0] in self.blocks else st.value(*s) for s in sources]
            for port, v in zip(self.blocks[name].outputs, step(t, *args)):
                out[(name, port)] = v
        return np.array([out[s] for s in self.setpoints], dtype=np.float64)
