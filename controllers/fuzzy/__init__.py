"""Fuzzy gain scheduling of the PD position loop (Tables 1 and 2 of the paper).

``inference.py``: the rule bases as data and their exact Mamdani evaluator;
``kernel.py``: the same mathematics on a grid, compiled by numba;
``tables.py``: the scheduler's tables, their caches and their lookup;
``blocks.py``: :class:`FuzzyGainScheduler` and :class:`FixedGains`.
"""
from .blocks import FixedGains, FuzzyGainScheduler
from .inference import (ERROR_RANGE, ERROR_RATE_RANGE, INPUT_LABELS, KD_RANGE, KP_RANGE,
                        OUTPUT_LABELS, TABLE_KD, TABLE_KP, RuleBase, default_rule_bases,
                        evaluate_exact, load_rule_bases)
from .kernel import exact_grid
from .tables import FAST_GRID, FastEvaluator, build_table, keep_tables_in

__all__ = ["ERROR_RANGE", "ERROR_RATE_RANGE", "FAST_GRID", "INPUT_LABELS", "KD_RANGE",
           "KP_RANGE", "OUTPUT_LABELS", "TABLE_KD", "TABLE_KP", "FastEvaluator", "FixedGains",
           "FuzzyGainScheduler", "RuleBase", "build_table", "default_rule_bases",
           "evaluate_exact", "exact_grid", "keep_tables_in", "load_rule_bases"]
