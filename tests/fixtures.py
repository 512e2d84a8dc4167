"""Helpers the suite's modules share: independent references run outside
coverage's tracer.

``scripts/test.sh`` measures cosim, controllers and fmu; the tracer is
called on every Python call of every process, measured code or not, and a
reference written in pure Python pays for it without being measured
(measured here: scikit-fuzzy's evaluations 1.3 s -> 2.6 s, the NumPy
oracle's 30 s run +40 %, DOP853 on a right-hand side written in a test
+30 %). :func:`unmeasured` runs such a reference with the tracer stopped,
:func:`unmeasured_process` is the initializer of a process pool that runs
only references. Use them only around code that runs nothing of cosim,
controllers or fmu, or around the bulk of a repetition of the project's code
(10^5 calls of a law, a 30 s Python-master run: the tracer doubles or triples
their time) whose start or sample the test runs measured and whose other
lines other tests cover: lines run there are not counted (the coverage gate
then says so).
"""
from __future__ import annotations

import contextlib
from typing import Iterator

__all__ = ["unmeasured", "unmeasured_process"]


def _coverage():
    """The coverage measurement running in this process, or None."""
    try:
        import coverage
    except ImportError:  # pragma: no cover - coverage is a test dependency
        return None
    return coverage.Coverage.current()


@contextlib.contextmanager
def unmeasured() -> Iterator[None]:
    """The block with coverage's tracer stopped (resumed after it)."""
    cov = _coverage()
    if cov is None:
        yield
        return
    cov.stop()
    try:
        yield
    finally:
        cov.start()


def unmeasured_process() -> None:
    """A pool worker's initializer: coverage stops in the worker (it runs only
    references; its empty data is saved when it ends)."""
    cov = _coverage()
    if cov is not None:
        cov.stop()
