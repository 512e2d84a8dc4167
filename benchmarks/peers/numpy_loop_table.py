"""Peer "numpy_loop_table": the NumPy loop with the project's fuzzy lookup table.

Not a peer a user would write: a hybrid that isolates the fuzzy evaluator's share
of the NumPy loop's time. It is :mod:`benchmarks.peers.numpy_loop` with the
Mamdani inference replaced by the project's
:class:`controllers.fuzzy.FastEvaluator` (the 401 x 401 table of exact outputs
with triangle interpolation, Kp and Kd from one lookup), so what remains between
it and the project is the plant (NumPy RK4 against the FMU) and the loop itself.
Its positions equal the project's to rounding (tests/test_bench_peers.py).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from controllers.fuzzy import FastEvaluator, default_rule_bases

from . import numpy_loop

NAME = "numpy_loop_table"
DESCRIPTION = "the NumPy loop with the project's fuzzy table (the fuzzy evaluator's share)"


def prepare(stop_time: float, step: float = 1e-3) -> Callable[[], dict[str, np.ndarray]]:
    """As :func:`benchmarks.peers.numpy_loop.prepare`, fuzzy gains from the project's table."""
    rbs = default_rule_bases()
    return numpy_loop.prepare(stop_time, step, gains=FastEvaluator((rbs["kp"], rbs["kd"])))
