"""The ``quadcosim`` command line: ``cli`` dispatches, one module per command.

``run`` (one preset in one scenario), ``compare`` (the paper's comparison,
the main job), ``linearize`` (the linearisation report), ``export`` (a run's
Parquet signals file as CSV), ``fuzzy_surfaces``
(Figs. 4-7), ``common`` (arguments and messages shared by the commands),
``inputs`` (the checks of every input before any work), ``interrupt``
(SIGINT and SIGTERM). The experiment that ``compare`` runs is
:mod:`cosim.experiment`. ``build-fmu`` is :mod:`fmu.build`; ``bench``
runs the benchmark suite of the source checkout (``benchmarks/suite.py``).
Nothing outside this package imports it (tests/test_layout.py).
"""
