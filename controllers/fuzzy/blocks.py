"""The two gain blocks of the position loop and their laws:
:class:`FuzzyGainScheduler` (one per horizontal axis, Kp and Kd from the
tables of Tables 1 and 2) and :class:`FixedGains` (the baseline's constant
gains), ports ``ref ref_dot pos vel`` -> ``kp kd e e_dot``, where ``e`` and
``e_dot`` are the (clipped) fuzzy inputs.
"""
from __future__ import annotations

import math
from typing import Mapping

from .._validate import ReadOnly, finite, init_readonly, nonnegative
from ..block import LawBlock, NonFiniteInput
from .inference import RuleBase, default_rule_bases, load_rule_bases
from .tables import FAST_GRID, FastEvaluator, interpolate, locate

_isfinite = math.isfinite


def fuzzy_gains(c, s, t, ref, ref_dot, pos, vel):
    """The law of :class:`FuzzyGainScheduler`: (Kp, Kd) from the tables, e, e'."""
    grid, vkp, akp, vkd, akd = c
    e = ref - pos
    de = ref_dot - vel
    if not _isfinite(e + de):
        raise NonFiniteInput("FuzzyGainScheduler", ref, ref_dot, pos, vel)
    e, de, k, fx, fy = locate(grid, e, de)
    n = grid[0]
    return (interpolate(vkp, akp, k, n, fx, fy), interpolate(vkd, akd, k, n, fx, fy), e, de)


def fixed_gains(c, s, t, ref, ref_dot, pos, vel):
    """The law of :class:`FixedGains`."""
    kp, kd = c
    e = ref - pos
    de = ref_dot - vel
    if not _isfinite(e + de):
        raise NonFiniteInput("FixedGains", ref, ref_dot, pos, vel)
    return (kp, kd, e, de)


def _as_rule_bases(rule_bases) -> dict[str, RuleBase]:
    if rule_bases is None:
        return default_rule_bases()
    if isinstance(rule_bases, Mapping) and set(rule_bases) == {"kp", "kd"} and all(
            isinstance(v, RuleBase) for v in rule_bases.values()):
        return dict(rule_bases)
    return load_rule_bases(rule_bases)


class FuzzyGainScheduler(LawBlock):
    """Fuzzy gains for one horizontal axis (Tables 1 and 2).

    Parameters
    ----------
    rule_bases : dict {"kp": RuleBase, "kd": RuleBase}, a ``[fuzzy]`` table,
        a TOML path, or None (Tables 1 and 2 with the default shapes).
    dt : float or None
        Sample period (s); the block is static, the value is only validated.
    grid : (int, int)
        Fast-table size (points along e, e').

    Ports: ``ref ref_dot pos vel`` -> ``kp kd e e_dot`` with e = ref - pos and
    e_dot = ref_dot - vel clipped to the input ranges (the values the fuzzy
    systems actually saw).
    """

    inputs = ("ref", "ref_dot", "pos", "vel")
    outputs = ("kp", "kd", "e", "e_dot")
    law = staticmethod(fuzzy_gains)

    # Read-only: step() uses the tables built at construction.
    rule_bases = ReadOnly()
    evaluator = ReadOnly()
    dt = ReadOnly()

    def __init__(self, rule_bases=None, dt: float | None = None,
                 grid: tuple[int, int] = FAST_GRID) -> None:
        rbs = _as_rule_bases(rule_bases)
        if dt is not None:
            dt = finite("dt", dt)
            if dt <= 0:
                raise ValueError(f"dt must be > 0, got {dt!r}")
        init_readonly(self, "dt", dt)
        init_readonly(self, "rule_bases", rbs)
        if not isinstance(grid, (tuple, list)) or len(grid) != 2:
            raise ValueError(f"grid must be a pair (n_e, n_de), got {grid!r}")
        ev = init_readonly(self, "evaluator", FastEvaluator((rbs["kp"], rbs["kd"]), *grid))
        (vkp, akp), (vkd, akd) = ev.tables
        self.bind((ev.grid, vkp, akp, vkd, akd))


class FixedGains(LawBlock):
    """Constant PD gains with the scheduler's ports (the PD-SMC-HSMC baseline).

    ``e`` and ``e_dot`` are passed through unclipped (no fuzzy system sees them).
    """

    inputs = ("ref", "ref_dot", "pos", "vel")
    outputs = ("kp", "kd", "e", "e_dot")
    law = staticmethod(fixed_gains)

    # Read-only: they are the law's constants.
    kp = ReadOnly()
    kd = ReadOnly()

    def __init__(self, kp: float, kd: float) -> None:
        init_readonly(self, "kp", nonnegative("kp", kp))
        init_readonly(self, "kd", nonnegative("kd", kd))
        self.bind((self.kp, self.kd))