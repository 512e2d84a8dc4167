"""Peer "c_loop": the whole closed loop written in plain C (``c_loop.c``).

The speed-of-light peer: the same work as the project (``fuzzy`` preset,
spiral, ideal scenario) in one C function compiled here with the machine's C
compiler and ``-O2``, the plant integrated with the FMU's numerics (RK4, the
FMU's substep) and the fuzzy gains from the project's lookup table (the same
table the project interpolates). It shares only data with the project: the
physical parameters and Table 3's gains (through :mod:`.equations`), the
filter's coefficients (:func:`.equations.svf_coefficients`) and the table.
"""
from __future__ import annotations

import ctypes
import functools
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from controllers.fuzzy import FastEvaluator, default_rule_bases

from . import equations as eq

NAME = "c_loop"
DESCRIPTION = "the whole closed loop in plain C (gcc -O2), the FMU's numerics, the same table"
SOURCE = Path(__file__).with_name("c_loop.c")
COLUMNS = ("time", "x", "y", "z", "x_ref", "y_ref", "z_ref")


@functools.cache
def library() -> ctypes.CDLL:
    """``c_loop.c`` compiled (-O2) into a temporary folder, loaded; the folder
    is removed once the library is loaded (the process keeps its mapping)."""
    cc = os.environ.get("CC", "cc")
    folder = Path(tempfile.mkdtemp(prefix="quadcosim-c-loop-"))
    lib = folder / "c_loop.so"
    cmd = [cc, "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Werror", "-D_DEFAULT_SOURCE",
           str(SOURCE), "-o", str(lib), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {SOURCE.name} failed: {' '.join(cmd)}\n{proc.stderr}")
        dll = ctypes.CDLL(str(lib))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    dll.closed_loop.restype = ctypes.c_int
    dll.closed_loop.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                                ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                ctypes.c_void_p, ctypes.c_long, ctypes.c_double, ctypes.c_void_p]
    return dll


def parameters(step: float) -> np.ndarray:
    """The ``p[]`` of ``c_loop.c`` (its header comment gives the layout)."""
    s = eq.SPIRAL
    return np.array([
        eq.M, eq.G, eq.IX, eq.IY, eq.IZ, eq.CT, eq.CD, eq.ARM, eq.OMEGA_MAX,
        eq.DRAG_X, eq.DRAG_Y, eq.DRAG_Z, eq.H_INTERNAL,
        eq.C_PHI, eq.C_THETA, eq.C_PSI, eq.K_PHI, eq.K_THETA, eq.K_PSI,
        eq.C_X, eq.C_Y, eq.C_Z, eq.LAMBDA1, eq.LAMBDA2, eq.K_REACH, eq.ETA, eq.U1_MAX,
        eq.DENOMINATOR_MIN,
        *eq.svf_coefficients(eq.OMEGA_F, step),
        s["radius"], s["period"], s["center"][0], s["center"][1], s["phase"], s["climb_rate"],
        s["z_start"], s["yaw"],
        *eq.INITIAL_STATE,
    ], dtype=np.float64)


def prepare(stop_time: float, step: float = 1e-3) -> Callable[[], dict[str, np.ndarray]]:
    """Compile the C loop (once per process) and return ``run()``.

    Returns
    -------
    run : callable
        ``run()`` performs the whole run and returns ``{"time", "x", "y",
        "z", "x_ref", "y_ref", "z_ref"}``: arrays of n + 1 rows.
    """
    dll = library()
    n = len(eq.time_grid(stop_time, step)) - 1
    rbs = default_rule_bases()
    ev = FastEvaluator((rbs["kp"], rbs["kd"]))
    (vkp, akp), (vkd, akd) = ev.tables
    keep = [parameters(step), np.array([ev.e_lo, ev.e_hi, ev.d_lo, ev.d_hi]),
            np.frombuffer(vkp, dtype=np.float64).copy(), np.frombuffer(akp, dtype=np.uint8).copy(),
            np.frombuffer(vkd, dtype=np.float64).copy(), np.frombuffer(akd, dtype=np.uint8).copy()]
    p, rng, kp, ak, kd, ad = keep

    def run() -> dict[str, np.ndarray]:
        out = np.empty((n + 1, len(COLUMNS)))
        dll.closed_loop(p.ctypes.data, ev.n_e, ev.n_de, rng.ctypes.data, kp.ctypes.data,
                        ak.ctypes.data, kd.ctypes.data, ad.ctypes.data, n, step, out.ctypes.data)
        return {name: out[:, i] for i, name in enumerate(COLUMNS)}

    return run
