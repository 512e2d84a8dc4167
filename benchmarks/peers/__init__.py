"""Peers of the co-simulation: the same closed loop written the way a user would instead.

* :mod:`benchmarks.peers.equations`: the closed loop's equations written anew as plain
  functions (spiral, plant eq. 2 and 4 with RK4, Mamdani fuzzy inference, eq. 5-6, the
  state-variable-filter differentiator, attitude SMC, thrust HSMC, allocation); it uses
  no code of ``controllers/``, ``cosim/`` or ``fmu/``, only their data.
* :mod:`benchmarks.peers.numpy_loop`: one Python function with one for-loop over the
  steps, a NumPy RK4 plant and the equations called straight in the loop.
* :mod:`benchmarks.peers.numpy_loop_table`: the NumPy loop with the project's fuzzy
  lookup table in place of the Mamdani inference: a hybrid, not a peer a user would
  write, that isolates the fuzzy evaluator's share of the loop's time.
* :mod:`benchmarks.peers.python_control`: the plant and each controller as a
  discrete-time ``control.nlsys``, joined by ``control.interconnect`` and simulated by
  ``control.input_output_response``.

Each peer module has ``NAME``, ``DESCRIPTION`` and ``prepare(stop_time, step=1e-3)``,
which returns ``run()``: one closed-loop run giving ``{"time", "x", "y", "z", "x_ref",
"y_ref", "z_ref"}`` arrays of n + 1 rows.
"""
