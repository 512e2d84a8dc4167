"""The plant FMU as a block, through fmpy's low-level FMI 2.0 or FMI 3.0 calls.

:class:`FMUPlant` loads ``Quadcopter.fmu`` for co-simulation, FMI 2.0 with
``fmpy.fmi2.FMU2Slave`` or FMI 3.0 with ``fmpy.fmi3.FMU3Slave`` (the version
is read from the FMU's model description), and drives it with the raw
set / doStep / get entry points (``fmi2SetReal`` / ``fmi2DoStep`` /
``fmi2GetReal`` or ``fmi3SetFloat64`` / ``fmi3DoStep`` / ``fmi3GetFloat64``)
on prebuilt ctypes arrays of value references and values, checking the
status of every call itself. What differs between the versions is in one
small call table each (``cosim.fmi.instance.FMI2Calls``, ``FMI3Calls``),
which also captures the FMU's log messages so that an error report can
quote them.

Lifecycle, driven by the master: ``reset()`` (nothing to do until started),
``start(t0, t_stop, h)`` (instantiate, set parameters, initialisation mode
at ``t0``), ``initial_outputs()``, ``step(t, *inputs)`` per communication
step, ``finish()`` (terminate, free the instance).

The FMU file is unpacked once per process and its loaded library handed on
from plant to plant (``cosim.fmi.archive``: the pool): a run's set-up is
then the instantiation alone, which matters for many short runs.
"""
from __future__ import annotations

import ctypes
import struct
from pathlib import Path
from typing import Mapping

from .fmi.archive import (REAL, FMULoadError, give_back, require_variables, take_library,
                          unpacked, value_references, variables)
from .fmi.instance import FMUError, address, calls_for, raw
from .signals import APPLIED, STATES

__all__ = ["FMUPlant", "PLANT_INPUTS", "PLANT_OUTPUTS", "PAYLOAD_INPUTS", "WIND_INPUTS",
           "OPTION_OUTPUTS"]

PLANT_INPUTS = ("Omega1", "Omega2", "Omega3", "Omega4", "dU1", "dU2", "dU3", "dU4")
PLANT_OUTPUTS = STATES + APPLIED
#: the FMU's payload input (kg): a port of the plant in a diagram with a payload
PAYLOAD_INPUTS = ("m_payload",)
#: the FMU's wind inputs (m/s, world frame): ports of the plant in a diagram with wind
WIND_INPUTS = ("wind_x", "wind_y", "wind_z")
#: the actual rotor speeds and the body rates: ports of the plant run with its options
OPTION_OUTPUTS = ("Omega1_actual", "Omega2_actual", "Omega3_actual", "Omega4_actual",
                  "p", "q", "r")


class FMUPlant:
    """The quadcopter FMU (FMI 2.0 or FMI 3.0) as a block of the diagram.

    Parameters
    ----------
    fmu_path : path of ``Quadcopter.fmu``
    parameters : FMU parameter values by variable name (``m``, ``x_0``, ...)
    instance_name : the FMU instance's name
    inputs, outputs : the FMU variables the block sets and reads each step, its
        ports (default :data:`PLANT_INPUTS`, :data:`PLANT_OUTPUTS`; the
        diagram adds :data:`PAYLOAD_INPUTS`, :data:`WIND_INPUTS` and
        :data:`OPTION_OUTPUTS` where it uses them)

    Attributes
    ----------
    fmi : FMI2Calls or FMI3Calls
        The calls of the FMU's FMI version (``fmi.version`` is 2 or 3).
    """

    def __init__(self, fmu_path: str | Path, parameters: Mapping[str, float] | None = None,
                 instance_name: str = "plant", inputs: tuple[str, ...] = PLANT_INPUTS,
                 outputs: tuple[str, ...] = PLANT_OUTPUTS):
        self.inputs, self.outputs = tuple(inputs), tuple(outputs)
        self.fmu_path = Path(fmu_path)
        if not self.fmu_path.is_file():
            raise FileNotFoundError(f"no FMU at {self.fmu_path}")
        self.md, self._unzip = unpacked(self.fmu_path)  # checked: FMULoadError
        self.variables = variables(self.md)
        require_variables(self.fmu_path, self.variables, self.inputs + self.outputs)
        self.set_parameters(parameters or {})
        self.instance_name = instance_name
        self.fmi = calls_for(self.md)
        self.messages = self.fmi.messages  # the FMU's last logged messages
        self._vr_in = value_references(self.variables, self.inputs)
        self._vr_out = value_references(self.variables, self.outputs)
        self._u = (REAL * len(self.inputs))()
        self._y = (REAL * len(self.outputs))()
        self._n_in = ctypes.c_size_t(len(self.inputs))
        self._n_out = ctypes.c_size_t(len(self.outputs))
        # struct moves the values in and out of the ctypes arrays faster than
        # slicing them (and is exact: both are C doubles).
        self._pack_u = struct.Struct(f"{len(self.inputs)}d").pack_into
        self._unpack_y = struct.Struct(f"{len(self.outputs)}d").unpack_from
        self._t = ctypes.c_double(0.0)  # the communication point for doStep
        self._per_step: tuple | None = None
        self._library = None  # the loaded library and its functions (FMU2Slave, FMU3Slave)
        self._slave = None  # the same while an instance runs
        self.h = 0.0

    def set_parameters(self, parameters: Mapping[str, float]) -> None:
        """The parameter values that the next ``start()`` sets (by FMU variable
        name); a name that is not a parameter of the FMU is refused."""
        for name, value in parameters.items():
            v = self.variables.get(name)
            if v is None or v.causality != "parameter":
                raise ValueError(f"plant parameter {name!r} is not a parameter of the FMU "
                                 f"(value {value!r})")
        self.parameters = dict(parameters)

    # ----------------------------------------------------------- lifecycle
    def reset(self) -> None:
        """Nothing to do: ``start`` always begins from a fresh instance."""

    def start(self, start_time: float, stop_time: float, step: float) -> None:
        """Instantiate, set the parameters, initialise at ``start_time``."""
        self.finish()
        self.messages.clear()
        fmi = self.fmi
        name = self.fmu_path.name
        if self._library is None:  # kept across runs until close()
            try:
                self._library = take_library(
                    self._unzip, lambda: fmi.load(self.md, self._unzip, self.instance_name))
            except Exception as exc:  # noqa: BLE001 - fmpy: cannot load the library or a function
                raise FMULoadError(f"{name}: {exc}") from None
            self._library.instanceName = self.instance_name
        slave = self._library
        fmi.start_instance(slave, name)
        self._slave = slave
        # Own function pointers for the per-step calls, without argtypes:
        # every argument is passed as a prebuilt ctypes object (the instance
        # as c_void_p, counts as c_size_t, arrays by pointer, the times as
        # c_double), which skips ctypes' per-argument conversion (about
        # 0.3-0.5 us a call here).
        self._set = raw(slave.dll, fmi.SET)
        self._get = raw(slave.dll, fmi.GET)
        self._c = ctypes.c_void_p(slave.component)
        self.h = float(step)
        self._get_args = fmi.values_args(self._c, self._vr_out, self._n_out, self._y)
        # Everything step() needs, read with one attribute lookup.
        self._per_step = (self._pack_u, self._unpack_y, self._set, raw(slave.dll, fmi.STEP),
                          self._get, fmi.values_args(self._c, self._vr_in, self._n_in, self._u),
                          fmi.step_args(self._c, self._t, ctypes.c_double(self.h)),
                          self._get_args, self._u, self._y, self._t)
        try:
            fmi.set_parameters(slave, self.variables, self.parameters, start_time)
            fmi.initialize(slave, start_time, stop_time)
        except FMUError:
            self.finish()
            raise

    def initial_outputs(self) -> tuple[float, ...]:
        self.fmi.check(self.fmi.GET, self._get(*self._get_args), None)
        return tuple(self._y)

    def step(self, t: float, *u: float) -> tuple[float, ...]:
        """Set the inputs, advance from ``t`` by one communication step, read the outputs."""
        (pack_u, unpack_y, set_real, do_step, get_real, set_args, step_args, get_args,
         u_buf, y_buf, t_c) = self._per_step
        pack_u(u_buf, 0, *u)
        st = set_real(*set_args)
        if st > 1:
            self.fmi.check(self.fmi.SET, st, t)
        t_c.value = t
        st = do_step(*step_args)
        if st > 1:
            self.fmi.check(self.fmi.STEP, st, t)
        st = get_real(*get_args)
        if st > 1:
            self.fmi.check(self.fmi.GET, st, t)
        return unpack_y(y_buf)

    def finish(self) -> None:
        """Terminate and free the instance (safe to call twice); the library
        stays loaded for the next ``start()``."""
        slave, self._slave = self._slave, None
        self._per_step = None
        if slave is None:
            return
        try:
            self.fmi.terminate(slave)
        finally:
            self.fmi.free(slave)

    def close(self) -> None:
        """Free the instance and hand the loaded library on to the next plant."""
        self.finish()
        library, self._library = self._library, None
        if library is not None:
            give_back(self._unzip, library)

    def __del__(self) -> None:  # best effort
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------- compiled engine
    def compiled_calls(self) -> tuple:
        """What the compiled loop calls each step, for the running instance:
        ``(set, doStep, get, instance, value references in, input buffer,
        value references out, output buffer, doStep's output buffer)``: the
        version's three functions (``fmi2SetReal`` ... or ``fmi3SetFloat64``
        ...) and the instance as integer addresses, the rest as NumPy arrays
        (``cosim.compiled.fmi`` makes the calls; ``self.fmi.version`` says
        which)."""
        import numpy as np

        if self._slave is None:
            raise RuntimeError("the FMU is not running")
        dll = self._slave.dll
        fmi = self.fmi
        return (address(dll, fmi.SET), address(dll, fmi.STEP), address(dll, fmi.GET),
                self._c.value, np.array(self._vr_in, dtype=np.uint32), np.zeros(len(self.inputs)),
                np.array(self._vr_out, dtype=np.uint32), np.zeros(len(self.outputs)),
                np.zeros(16, dtype=np.uint8))

    # ---------------------------------------------------------- inspection
    def get(self, names: list[str]) -> list[float]:
        """Read variables by name from the running instance (tests, debugging)."""
        if self._slave is None:
            raise RuntimeError("the FMU is not running")
        vrs = value_references(self.variables, names)
        vals = (REAL * len(names))()
        args = self.fmi.values_args(self._c, vrs, ctypes.c_size_t(len(names)), vals)
        self.fmi.check(self.fmi.GET, self._get(*args), None)
        return list(vals)

