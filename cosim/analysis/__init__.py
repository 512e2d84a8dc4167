"""Analyses of the same plant FMU and controller blocks the co-simulation runs.

``linear_plant`` (A, B, C, D of the FMU through Model Exchange and its
directional derivatives), ``linear_controllers`` (the controller blocks
linearised through their own ``step()``), ``linear_loops`` (the inner and
position loops as python-control systems: poles, margins, sampling),
``describing_functions`` (the saturations' limit-cycle check),
``adaptive_loop`` (the altitude loop under the adaptive thrust law),
``linearize`` (:func:`~cosim.analysis.linearize.analyse`: the whole report as
a dict), ``report`` (its figures, Markdown and JSON, and the schema check).
The command ``quadcosim linearize`` is :mod:`cosim.commands.linearize`.
"""
