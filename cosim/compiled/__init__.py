"""The compiled engine (``simulate(engine="compiled")``): the declared diagram
run by one generated loop, the FMU still called through its FMI C API.

``codegen`` (the loop generated from the master's schedule for numba, cached
on disk), ``cloop`` (the same loop in C, the laws translated by
``cosim.ccode``, built with ``cc`` and called through ctypes), ``laws`` (the
blocks' law functions, compiled by numba; their digests), ``fmi`` (the FMI
2.0 and 3.0 calls by address, for numba), ``engine``
(:func:`~cosim.compiled.engine.run_compiled`, which picks the loop's target),
``vector`` (N instances in one numba call). Importing this package imports
nothing else: numba is loaded only when the numba target compiles or loads a
loop.
"""
