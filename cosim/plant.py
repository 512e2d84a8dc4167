"""The plant FMU as a block, through fmpy's low-level FMI 2.0 or FMI 3.0 calls.

:class:`FMUPlant` loads ``Quadcopter.fmu`` for co-simulation, FMI 2.0 with
``fmpy.fmi2.FMU2Slave`` or FMI 3.0 with ``fmpy.fmi3.FMU3Slave`` (the version
is read from the FMU's model description), and drives it with the raw
set / doStep / get entry points (``fmi2SetReal`` / ``fmi2DoStep`` /
``fmi2GetReal`` or ``fmi3SetFloat64`` / ``fmi3DoStep`` / ``fmi3GetFloat64``)
on prebuilt ctypes arrays of value references and values, checking the
status of every call itself. What differs between the versions is in one
small call table each (:class:`FMI2Calls`, :class:`FMI3Calls`). The FMU's
log messages are captured by a logger callback so that an error report can
quote them.

Lifecycle, driven by the master: ``reset()`` (nothing to do until started),
``start(t0, t_stop, h)`` (instantiate, set parameters, initialisation mode
at ``t0``), ``initial_outputs()``, ``step(t, *inputs)`` per communication
step, ``finish()`` (terminate, free the instance).

Within a process an FMU file is read and extracted once (:func:`unpacked`;
the folder is removed at exit), and its loaded library with fmpy's function
table is handed on from plant to plant (:func:`_take_library`): a run's
set-up is then the instantiation alone, which matters for many short runs.
"""
from __future__ import annotations

import atexit
import collections
import ctypes
import re
import shutil
import struct
import tempfile
import threading
import zipfile
import zlib
from pathlib import Path
from typing import Any, Callable, Mapping

from fmpy import (calloc, extract, free, platform, platform_tuple, read_model_description,
                  sharedLibraryExtension)
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave

from .signals import APPLIED, STATES

__all__ = ["FMUError", "FMULoadError", "FMUPlant", "PLANT_INPUTS", "PLANT_OUTPUTS",
           "PAYLOAD_INPUTS", "WIND_INPUTS", "OPTION_OUTPUTS", "FMI2Calls", "FMI3Calls", "unpacked"]

PLANT_INPUTS = ("Omega1", "Omega2", "Omega3", "Omega4", "dU1", "dU2", "dU3", "dU4")
PLANT_OUTPUTS = STATES + APPLIED
#: the FMU's payload input (kg): a port of the plant in a diagram with a payload
PAYLOAD_INPUTS = ("m_payload",)
#: the FMU's wind inputs (m/s, world frame): ports of the plant in a diagram with wind
WIND_INPUTS = ("wind_x", "wind_y", "wind_z")
#: the actual rotor speeds and the body rates: ports of the plant run with its options
OPTION_OUTPUTS = ("Omega1_actual", "Omega2_actual", "Omega3_actual", "Omega4_actual",
                  "p", "q", "r")
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: ctypes of value references and float64 values: the same in FMI 2.0 and 3.0
_VR, _REAL = ctypes.c_uint, ctypes.c_double


#: reentrant: the garbage collector may close a plant (``__del__``: its library back to
#: the pool) at any allocation, also inside ``unpacked`` while it holds the lock
_LOCK = threading.RLock()
_UNPACKED: dict[tuple, tuple[Any, str]] = {}
_IDLE_LIBRARIES: dict[str, list[Any]] = {}


def unpacked(fmu_path: str | Path) -> tuple[Any, str]:
    """``(model description, extracted folder)`` of an FMU file, read and
    extracted once per process and file version (path, size, modification
    time); the folder is removed when the process exits."""
    path = Path(fmu_path).resolve()
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    with _LOCK:
        done = _UNPACKED.get(key)
        if done is None:
            md = _model_description(path)
            folder = tempfile.mkdtemp(prefix="quadcosim-fmu-")
            atexit.register(shutil.rmtree, folder, True)
            try:
                extract(str(path), folder)
            except Exception as exc:  # noqa: BLE001 - zipfile, zlib, OSError
                raise FMULoadError(f"{path.name}: cannot be extracted: {exc}") from None
            done = _UNPACKED[key] = (md, folder)
    return done


def _take_library(folder: str, load: Callable[[], Any]) -> Any:
    """An idle loaded library of the extracted FMU, or ``load()``'s new one."""
    with _LOCK:
        idle = _IDLE_LIBRARIES.get(folder)
        library = idle.pop() if idle else None
    return library if library is not None else load()


def _give_back(folder: str, library: Any) -> None:
    with _LOCK:
        _IDLE_LIBRARIES.setdefault(folder, []).append(library)


class FMUError(RuntimeError):
    """An FMI call returned a status worse than Warning.

    Attributes: ``function``, ``status`` (int), ``time`` (s, communication
    point), ``messages`` (the FMU's last logged messages).
    """

    def __init__(self, function: str, status: int, time: float | None, messages: list[str]):
        self.function = function
        self.status = status
        self.time = time
        self.messages = list(messages)
        label = _STATUS[status] if 0 <= status < len(_STATUS) else f"illegal status {status}"
        where = f" at t = {time:.6g} s" if time is not None else ""
        log = ("; FMU log: " + " | ".join(self.messages[-3:])) if self.messages else ""
        super().__init__(f"{function} returned {label}{where}{log}")


class FMULoadError(ValueError):
    """The file cannot be used as the plant FMU; the message starts with its
    name and gives the reason (not a zip archive, the XML error, no binary
    for this platform, a missing variable, the FMU's own log line)."""


def _model_description(path: Path):
    """The FMU's model description, after checking the archive holds what an
    FMI 2.0 or 3.0 co-simulation of this platform needs (``FMULoadError`` if
    not)."""
    name = path.name
    try:
        with zipfile.ZipFile(path) as zf:
            members = set(zf.namelist())
            if "modelDescription.xml" not in members:
                raise FMULoadError(f"{name}: no modelDescription.xml at the top of the archive")
            head = zf.read("modelDescription.xml")[:4096]
    except (zipfile.BadZipFile, OSError, zlib.error) as exc:
        raise FMULoadError(f"{name}: not an FMU (not a zip archive: {exc})") from None
    version = re.search(rb'fmiVersion\s*=\s*"([^"]*)"', head)
    if version is None or not (version.group(1) == b"2.0" or version.group(1).startswith(b"3.")):
        found = f"fmiVersion {version.group(1).decode(errors='replace')}" if version else \
            "no fmiVersion"
        raise FMULoadError(f"{name}: not an FMI 2.0 or 3.0 FMU ({found}); the plant block runs "
                           "FMI 2.0 or 3.0 co-simulation")
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises lxml, zipfile and bare Exceptions
        reason = "; ".join(getattr(exc, "problems", None) or [str(exc) or type(exc).__name__])
        raise FMULoadError(f"{name}: modelDescription.xml is not a valid FMI model "
                           f"description: {reason}") from None
    if md.coSimulation is None:
        raise FMULoadError(f"{name}: has no co-simulation interface (the plant block runs "
                           f"FMI {md.fmiVersion} co-simulation)")
    folder = platform if md.fmiVersion == "2.0" else platform_tuple
    binary = f"binaries/{folder}/{md.coSimulation.modelIdentifier}{sharedLibraryExtension}"
    if binary not in members:
        have = sorted({m.split("/")[1] for m in members
                       if m.startswith("binaries/") and m.count("/") >= 2 and m.split("/")[1]})
        raise FMULoadError(f"{name}: no binary for this platform ({binary} is missing; "
                           f"binaries for: {', '.join(have) or 'none'})")
    return md


class FMI2Calls:
    """How the plant block calls an FMI 2.0 co-simulation FMU.

    Parameters
    ----------
    record : callable(status, message)
        Receives every message the FMU logs.
    """

    version = 2
    SET, STEP, GET = "fmi2SetReal", "fmi2DoStep", "fmi2GetReal"
    INSTANTIATE = "fmi2Instantiate"

    def __init__(self, record: Callable[[int, str], None]):
        def logger(env, instance, status, category, message):  # noqa: ANN001
            record(status, message.decode("utf-8", "replace") if message else "")

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:  # fmpy's native proxy formats the logger's printf-style message
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(ctypes.byref(cb))
        except Exception:  # pragma: no cover - messages then are unformatted
            pass
        self._callbacks = cb

    def load(self, md, unzip: str, name: str) -> FMU2Slave:
        """The FMU's library, loaded (the plant keeps it across runs)."""
        return FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

    def instantiate(self, library: FMU2Slave) -> None:
        library.instantiate(callbacks=self._callbacks, loggingOn=False)

    def values_args(self, c, vrs, n, values) -> tuple:
        """The arguments of a set/get call on the arrays ``vrs`` and ``values``."""
        return (c, vrs, n, values)

    def step_args(self, c, t: ctypes.c_double, h: ctypes.c_double) -> tuple:
        """The arguments of doStep from ``t`` (updated in place) by ``h``."""
        return (c, t, h, 1)

    def initialization(self, slave, start: float, stop: float):
        """(name, call) of each call from instantiated to initialized, in order."""
        fn, c = slave._functions, slave.component
        return (("fmi2SetupExperiment", lambda: fn["fmi2SetupExperiment"](c, 0, 0.0, start, 1, stop)),
                ("fmi2EnterInitializationMode", lambda: fn["fmi2EnterInitializationMode"](c)),
                ("fmi2ExitInitializationMode", lambda: fn["fmi2ExitInitializationMode"](c)))

    def terminate(self, slave) -> None:
        slave._functions["fmi2Terminate"](slave.component)

    def free(self, slave) -> None:
        slave.fmi2FreeInstance(slave.component)


class FMI3Calls:
    """How the plant block calls an FMI 3.0 co-simulation FMU (no event mode,
    no early return): see :class:`FMI2Calls`. A literal ``#`` comes escaped
    as ``##`` in FMI 3.0 messages; the record gets it unescaped."""

    version = 3
    SET, STEP, GET = "fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64"
    INSTANTIATE = "fmi3InstantiateCoSimulation"

    def __init__(self, record: Callable[[int, str], None]):
        def log_message(env, status, category, message):  # noqa: ANN001
            text = message.decode("utf-8", "replace") if message else ""
            record(status, text.replace("##", "#"))

        self._log_message = log_message
        # doStep's outputs: eventHandlingNeeded, terminateSimulation, earlyReturn,
        # lastSuccessfulTime (no events and no early return here)
        self._outputs = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double())

    def load(self, md, unzip: str, name: str) -> FMU3Slave:
        return FMU3Slave(guid=md.guid, unzipDirectory=unzip,
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

    def instantiate(self, library: FMU3Slave) -> None:
        library.instantiate(loggingOn=False, logMessage=self._log_message)

    def values_args(self, c, vrs, n, values) -> tuple:
        return (c, vrs, n, values, n)  # nValues = nValueReferences: all scalars

    def step_args(self, c, t: ctypes.c_double, h: ctypes.c_double) -> tuple:
        return (c, t, h, ctypes.c_bool(True), *(ctypes.byref(o) for o in self._outputs))

    def initialization(self, slave, start: float, stop: float):
        fn, c = slave._functions, slave.component
        return (("fmi3EnterInitializationMode",
                 lambda: fn["fmi3EnterInitializationMode"](c, False, 0.0, start, True, stop)),
                ("fmi3ExitInitializationMode", lambda: fn["fmi3ExitInitializationMode"](c)))

    def terminate(self, slave) -> None:
        slave._functions["fmi3Terminate"](slave.component)

    def free(self, slave) -> None:
        slave.fmi3FreeInstance(slave.component)


#: the major FMI version of a model description -> its call table
CALLS = {"2": FMI2Calls, "3": FMI3Calls}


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
        calls = CALLS[self.md.fmiVersion.split(".")[0]]
        self.variables = {v.name: v for v in self.md.modelVariables}
        for name in self.inputs + self.outputs:
            if name not in self.variables:
                raise FMULoadError(f"{self.fmu_path.name}: the FMU has no variable {name!r}")
        self.set_parameters(parameters or {})
        self.instance_name = instance_name
        self.messages: collections.deque[str] = collections.deque(maxlen=50)
        self.fmi = calls(self._record)
        vr = lambda names: (_VR * len(names))(  # noqa: E731
            *[self.variables[n].valueReference for n in names])
        self._vr_in = vr(self.inputs)
        self._vr_out = vr(self.outputs)
        self._u = (_REAL * len(self.inputs))()
        self._y = (_REAL * len(self.outputs))()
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

    # ----------------------------------------------------------------- log
    def _record(self, status: int, text: str) -> None:
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        self.messages.append(f"[{label}] {text}")

    def _check(self, function: str, status: int, t: float | None) -> None:
        if status > 1:
            raise FMUError(function, status, t, list(self.messages))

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
                self._library = _take_library(
                    self._unzip, lambda: fmi.load(self.md, self._unzip, self.instance_name))
            except Exception as exc:  # noqa: BLE001 - fmpy: cannot load the library or a function
                raise FMULoadError(f"{name}: {exc}") from None
            self._library.instanceName = self.instance_name
        slave = self._library
        try:
            fmi.instantiate(slave)
        except Exception:  # noqa: BLE001 - fmpy: "Failed to instantiate model" (NULL)
            log = ("; FMU log: " + " | ".join(list(self.messages)[-3:])) if self.messages else ""
            raise FMULoadError(f"{name}: {fmi.INSTANTIATE} failed{log}") from None
        self._slave = slave
        # Own function pointers for the per-step calls, without argtypes:
        # every argument is passed as a prebuilt ctypes object (the instance
        # as c_void_p, counts as c_size_t, arrays by pointer, the times as
        # c_double), which skips ctypes' per-argument conversion (about
        # 0.3-0.5 us a call here).
        self._set = _raw(slave.dll, fmi.SET)
        self._get = _raw(slave.dll, fmi.GET)
        self._c = ctypes.c_void_p(slave.component)
        self.h = float(step)
        self._get_args = fmi.values_args(self._c, self._vr_out, self._n_out, self._y)
        # Everything step() needs, read with one attribute lookup.
        self._per_step = (self._pack_u, self._unpack_y, self._set, _raw(slave.dll, fmi.STEP),
                          self._get, fmi.values_args(self._c, self._vr_in, self._n_in, self._u),
                          fmi.step_args(self._c, self._t, ctypes.c_double(self.h)),
                          self._get_args, self._u, self._y, self._t)
        try:
            if self.parameters:
                names = list(self.parameters)
                vrs = (_VR * len(names))(*[self.variables[n].valueReference for n in names])
                vals = (_REAL * len(names))(*[float(self.parameters[n]) for n in names])
                args = fmi.values_args(self._c, vrs, ctypes.c_size_t(len(names)), vals)
                self._check(f"{fmi.SET} (parameters)", self._set(*args), start_time)
            for name, call in fmi.initialization(slave, start_time, stop_time):
                self._check(name, call(), start_time)
        except FMUError:
            self.finish()
            raise

    def initial_outputs(self) -> tuple[float, ...]:
        self._check(self.fmi.GET, self._get(*self._get_args), None)
        return tuple(self._y)

    def step(self, t: float, *u: float) -> tuple[float, ...]:
        """Set the inputs, advance from ``t`` by one communication step, read the outputs."""
        (pack_u, unpack_y, set_real, do_step, get_real, set_args, step_args, get_args,
         u_buf, y_buf, t_c) = self._per_step
        pack_u(u_buf, 0, *u)
        st = set_real(*set_args)
        if st > 1:
            self._check(self.fmi.SET, st, t)
        t_c.value = t
        st = do_step(*step_args)
        if st > 1:
            self._check(self.fmi.STEP, st, t)
        st = get_real(*get_args)
        if st > 1:
            self._check(self.fmi.GET, st, t)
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
            _give_back(self._unzip, library)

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
        address = lambda name: ctypes.cast(dll[name], ctypes.c_void_p).value  # noqa: E731
        fmi = self.fmi
        return (address(fmi.SET), address(fmi.STEP), address(fmi.GET),
                self._c.value, np.array(self._vr_in, dtype=np.uint32), np.zeros(len(self.inputs)),
                np.array(self._vr_out, dtype=np.uint32), np.zeros(len(self.outputs)),
                np.zeros(16, dtype=np.uint8))

    # ---------------------------------------------------------- inspection
    def get(self, names: list[str]) -> list[float]:
        """Read variables by name from the running instance (tests, debugging)."""
        if self._slave is None:
            raise RuntimeError("the FMU is not running")
        vrs = (_VR * len(names))(*[self.variables[n].valueReference for n in names])
        vals = (_REAL * len(names))()
        args = self.fmi.values_args(self._c, vrs, ctypes.c_size_t(len(names)), vals)
        self._check(self.fmi.GET, self._get(*args), None)
        return list(vals)


def _raw(dll, name: str):
    """A fresh foreign function (not fmpy's) returning the FMI status, no argtypes."""
    f = dll[name]
    f.restype = ctypes.c_int
    f.argtypes = None
    return f
