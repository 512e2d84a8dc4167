"""The checks every command makes on its inputs, before any work, in one place.

A command calls these first and starts computing only when all passed; no
folder exists before then. Each check raises ``ConfigError`` (the
dispatcher prints its one line, which names the flag or key and the value,
and exits with status 2):

* :func:`input_file`: a file argument is a regular file (not a folder, a
  FIFO or a device: ``/dev/zero`` would be read forever) within its size
  bound and can be read;
* :func:`config`: ``--config``: the file, its encoding, TOML, every key;
* :func:`fmu`: ``--fmu`` (or the FMU built when none is given): opened,
  instantiated, initialised and stepped once with the configuration's
  ``[plant]`` values, in a child process with a time limit
  (:data:`PROBE_TIMEOUT`), so that an FMU that cannot be used is reported with
  its own reason (the XML error, the missing platform folder, its log line,
  the signal it crashed with and the FMI call) before anything is written.
  A crash later in the run is not caught: the run itself is in the
  command's process (its output stays in ``DIR.tmp-<pid>``, never a
  half-written ``DIR``);
* :func:`recorded_run`: ``--run``, a run's signals file (Parquet or CSV)
  written by ``quadcosim run`` or ``compare``;
* :func:`bounded`: an integer argument within its bounds, the bound named;
* :func:`requires`: a flag that means nothing without another is an error;
* :func:`output_folder`: ``--out`` and ``--force``: the folder can be
  created (no file on its path, a writable parent), ``--force`` is refused
  without ``--out`` (the default folder is always new) and when one of the
  command's inputs lies inside the folder it would replace.

The rules are the README's ("Exit status"); later commands reuse these.
"""
from __future__ import annotations

import faulthandler
import multiprocessing
import os
import signal
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping

from ..config import Config, load_config
from ..checks import MAX_FILE_BYTES, ConfigError, regular_file
from ..schema import MAX_STEPS, SIGNALS
from ..results import OutputDir, default_out, read_run
from . import interrupt

__all__ = ["FMUBuildFailed", "MAX_FMU_BYTES", "MAX_RUN_BYTES", "input_file", "config", "fmu",
           "recorded_run", "bounded", "requires", "out_path", "creatable", "cache_folder", "output_folder", "inputs_outside"]


class FMUBuildFailed(RuntimeError):
    """``fmu.build_fmu()`` failed (no compiler, a compile error); one line, exit status 1."""


#: Largest FMU read (bytes): the plant FMU is about 100 KiB.
MAX_FMU_BYTES = 2**30
#: Largest run file read (bytes): what the longest run quadcosim writes
#: (``cosim.schema.MAX_STEPS`` + 1 rows of every signal) takes as CSV, at most
#: 25 bytes a value (``%.17g`` and a comma); its Parquet file is smaller.
MAX_RUN_BYTES = (MAX_STEPS + 1) * (len(SIGNALS) + 1) * 25


def input_file(flag: str, path: str | Path, limit: int | None = MAX_FILE_BYTES,
               what: str = "a configuration file") -> Path:
    """``path`` is a regular file (not a folder, a FIFO or a device) of at
    most ``limit`` bytes (``what``: the file it should be, for the message;
    ``cosim.checks.regular_file``) and can be read."""
    p = Path(path).expanduser()
    try:
        regular_file(p, flag, limit, what)
        with open(p, "rb"):
            pass
    except ConfigError as exc:
        raise ConfigError(flag, str(path), exc.problem) from None
    except OSError as exc:
        raise ConfigError(flag, str(path), f"cannot be read: {exc.strerror}") from None
    return p


def config(path: str | Path | None, flag: str = "--config") -> Config:
    """``--config FILE`` as a validated configuration (None: the defaults)."""
    if path is None:
        return load_config(None)
    return load_config(input_file(flag, path), flag)


def fmu(path: str | Path | None, cfg: Config, flag: str = "--fmu",
        scenarios: tuple[str, ...] = ("ideal",)) -> Path:
    """The plant FMU: ``--fmu FILE``, or the one built if needed
    (:class:`FMUBuildFailed` if it cannot be), checked by one probe run per
    scenario of ``scenarios`` whose plant differs (its parameters and ports).

    A failure names ``--fmu`` and the file (and the scenario when its plant
    is not the paper's), or, for the FMU built here, the ``[plant]`` table
    (``[scenarios.<name>.plant]`` on top of it for the scenarios that have
    one) whose values it was run with.
    """
    from ..scenario import plant_parameters, plant_ports
    from ..plant import PLANT_INPUTS, PLANT_OUTPUTS
    if path is None:
        from fmu import BuildError, build_fmu
        try:
            p = build_fmu()
        except BuildError as exc:
            raise FMUBuildFailed(f"cannot build the FMU: {' '.join(str(exc).split())}") from None
    else:
        p = input_file(flag, path, MAX_FMU_BYTES, "an FMU")
    probed: list = []
    for scenario in scenarios:
        plant = (plant_parameters(cfg, scenario), plant_ports(cfg, scenario))
        if plant in probed:
            continue
        probed.append(plant)
        try:
            _probe(p, cfg, scenario)
        except (ValueError, RuntimeError, OSError) as exc:  # FMULoadError, FMUError
            reason = " ".join(str(exc).split())
            own = bool(cfg["scenarios"][scenario]["plant"])
            paper = plant[1] == (PLANT_INPUTS, PLANT_OUTPUTS)
            where = f" in scenario {scenario}" if own or not paper else ""
            if path is None:
                key = f"scenarios.{scenario}.plant" if own else "plant"
                raise ConfigError(key, plant[0], f"the FMU {p} cannot be run with these "
                                                 f"values{where}: {reason}") from None
            raise ConfigError(flag, str(path), f"cannot be used{where}: {reason}") from None
    _block_fmus(cfg)
    return p


def _block_fmus(cfg: Config) -> None:
    """Each ``[blocks.<name>]`` FMU of ``cfg`` instantiated, initialised and
    read once, as the plant's probe does (:func:`_probe`), not stepped (its
    inputs are the run's); one that cannot be is a ConfigError naming
    ``blocks.<name>.fmu``, the file and the reason."""
    from ..scenario import fmu_blocks
    for name, table in fmu_blocks(cfg).items():
        try:
            _probe(table["fmu"], cfg, block=name)
        except (ValueError, RuntimeError, OSError) as exc:  # FMULoadError, FMUError
            raise ConfigError(f"blocks.{name}.fmu", str(table["fmu"]),
                              f"cannot be used: {' '.join(str(exc).split())}") from None


#: Longest wait for the probe of an FMU (s); the plant's takes a few milliseconds.
PROBE_TIMEOUT = 30.0
#: how long a probe child that has reported is given to exit by itself (s)
EXIT_WAIT = 5.0


def _probe(path: Path, cfg: Config, scenario: str = "ideal", block: str | None = None) -> None:
    """Instantiate, initialise and step the FMU once as a run of ``scenario``
    would (``block``: the FMU of ``[blocks.<block>]``, not stepped), then free it: in a forked child process, so that an FMU whose
    binary crashes (a signal, ``exit``) or never returns is a ``RuntimeError``
    naming the signal and the FMI call, not the end of this process.

    The archive is checked and unpacked here first (``cosim.fmi.archive``:
    pure Python), so that the child reuses the unpacked copy and leaves no
    folder behind; the FMU's binary runs only in the child.
    """
    from ..fmi.archive import unpacked
    unpacked(path)
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_probe_child, args=(send, path, cfg, scenario, block),
                            daemon=True)
    child.start()
    send.close()
    try:
        _probe_outcome(receive, child, time.monotonic() + PROBE_TIMEOUT)
        child.join(EXIT_WAIT)  # a child that reported ends by itself (its atexit work done)
    finally:
        receive.close()
        if child.is_alive():
            child.kill()
        child.join()


def _probe_outcome(receive, child, deadline: float) -> None:
    """Follow the child's reports (the FMI call it is in, then its outcome)
    until it is done; raise what went wrong."""
    call = "the loading of its binary"  # until the child says otherwise
    while True:
        if not receive.poll(max(deadline - time.monotonic(), 0.0)):
            raise RuntimeError(f"the FMU did not return from {call} within "
                               f"{PROBE_TIMEOUT:g} s (stopped)")
        try:
            kind, text = receive.recv()
        except EOFError:  # the child is gone without a word: the FMU ended it
            child.join()
            code = child.exitcode
            how = (f"crashed with {signal.Signals(-code).name}" if code < 0 else
                   f"ended the process (exit status {code})")
            raise RuntimeError(f"the FMU {how} in {call}") from None
        if kind == "call":
            call = text
        elif kind == "failed":
            child.join(EXIT_WAIT)  # it reported: let it end by itself, as after "done"
            raise RuntimeError(text)
        else:
            return


def _probe_child(send, path: Path, cfg: Config, scenario: str, block: str | None) -> None:
    """The probe itself (in the child of :func:`_probe`): each FMI call
    announced on ``send`` before it is made, then ``done`` or ``failed``."""
    from ..scenario import plant_block
    interrupt.worker_signals()
    faulthandler.disable()  # a crash is the parent's to report, in one line
    try:
        # the block a run would use (a block FMU: on its own variables)
        plant = plant_block(cfg, path, scenario) if block is None else _probed_block(path, cfg,
                                                                                       block)
        fmi = plant.fmi
        try:
            send.send(("call", f"{fmi.INSTANTIATE}, the initialisation or the loading of its binary"))
            plant.start(cfg.start_time, cfg.stop_time, cfg.step)
            send.send(("call", fmi.GET))
            plant.initial_outputs()
            if block is None:
                send.send(("call", f"{fmi.STEP} (the first step)"))
                plant.step(cfg.start_time, *[0.0] * len(plant.inputs))
            send.send(("call", "freeing the instance"))
        finally:
            plant.close()
    except Exception as exc:  # noqa: BLE001 - FMULoadError, FMUError, ...: sent to the parent
        send.send(("failed", str(exc) or type(exc).__name__))
    else:
        send.send(("done", ""))


def _probed_block(path: Path, cfg: Config, name: str):
    """The FMU of ``[blocks.<name>]`` as a block with a port per input and
    float64 output variable, stepped every controller period."""
    from ..fmi.block import REAL_TYPES, FMUBlock, fmu_signals
    ins, outs = fmu_signals(path)
    return FMUBlock(path, cfg.step * cfg["simulation"]["controller_period"], tuple(ins),
                    tuple(v for v, var in outs.items() if var.type in REAL_TYPES), name=name)


def recorded_run(path: str | Path, flag: str = "--run") -> dict:
    """The columns of a run's signals file, Parquet or CSV, written by
    ``quadcosim run`` or ``compare`` (``--run FILE``)."""
    p = input_file(flag, path, MAX_RUN_BYTES, "a run file")
    try:
        return read_run(p)
    except ValueError as exc:
        raise ConfigError(flag, str(path), str(exc).removeprefix(f"{p}: ")) from None


def bounded(flag: str, value: Any, low: int, high: int, why: str = "") -> int:
    """An integer argument in ``[low, high]``; ``why`` says what the upper bound protects."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(flag, value, "must be an integer")
    if value < low:
        raise ConfigError(flag, value, f"must be >= {low}")
    if value > high:
        raise ConfigError(flag, value, f"must be at most {high}" + (f" ({why})" if why else ""))
    return value


def requires(flag: str, value: Any, other: str, other_value: Any) -> None:
    """``flag`` has no effect unless ``other`` is given: refuse it alone."""
    if value is not None and value is not False and other_value is None:
        raise ConfigError(flag, value, f"has no effect without {other}")


def out_path(flag: str, value: str | Path) -> Path:
    """The path an output argument names (``~`` expanded), refused when it
    names nothing (an empty string: ``--out ''``, which would mean the
    working folder or the default) or a file system root (``--out /``)."""
    if not str(value).strip():
        raise ConfigError(flag, str(value), "is empty; give the name of a folder or file")
    path = Path(value).expanduser()
    if Path(os.path.abspath(path)).parent == Path(os.path.abspath(path)):
        raise ConfigError(flag, str(value), "is a file system root; choose a folder below it")
    return path


def creatable(flag: str, value: Any, path: Path) -> None:
    """``path`` (a folder or file to write, and its ``.tmp-<pid>`` sibling) can
    be created: no file on the way to it, no name too long, and the first
    existing folder above it writable (a folder is made there and removed)."""
    path = Path(os.path.abspath(path))
    first = path.parent
    while not os.path.lexists(first):
        first = first.parent
    if not first.is_dir():
        raise ConfigError(flag, str(value), f"{first} is a file, not a folder")
    name_max = os.pathconf(first, "PC_NAME_MAX")
    for part in path.relative_to(first).parts:
        if len(os.fsencode(part)) > name_max - 16:  # room for ".tmp-<pid>"
            raise ConfigError(flag, str(value), f"the name {part[:20]}... is longer than "
                                                f"{name_max - 16} bytes")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".quadcosim-check-", dir=first))
    except OSError as exc:
        raise ConfigError(flag, str(value), f"cannot be created in {first}: "
                                            f"{exc.strerror}") from None


def cache_folder() -> None:
    """``$QUADCOSIM_CACHE_DIR``, when set: a folder that exists or can be made
    and can be written (the compiled loops and the fuzzy tables are kept
    there); a regular file, a file on its path, a read-only folder are
    refused naming the variable, before any run (an ensemble's runs would
    each fail in their workers otherwise)."""
    given = os.environ.get("QUADCOSIM_CACHE_DIR")
    if given:
        creatable("$QUADCOSIM_CACHE_DIR", given, Path(given).expanduser() / "fuzzy")


def _inside(path: str | Path, folder: Path) -> bool:
    """Does ``path`` (as given, or with its links resolved) lie inside ``folder``?"""
    folders = {Path(os.path.abspath(folder)), folder.resolve()}
    for p in {Path(os.path.abspath(Path(path).expanduser())), Path(path).expanduser().resolve()}:
        if any(p == f or f in p.parents for f in folders):
            return True
    return False


def output_folder(command: str, out: str | Path | None, force: bool,
                  inputs: Mapping[str, str | Path | None] = ()) -> OutputDir:
    """The checked output folder of a command (nothing is created yet).

    ``inputs``: flag -> every file the command reads (None: not given).
    """
    if force and out is None:
        raise ConfigError("--force", True, f"has no effect without --out (the default "
                                           f"results/{command}-<timestamp> is always new)")
    if out is not None:
        out = out_path("--out", out)
        creatable("--out", out, out)  # first: a name too long cannot even be looked at
    od = OutputDir(out if out is not None else default_out(command), force=force, command=command)
    if out is None:
        creatable("--out", od.path, od.path)
    if force:
        inputs_outside(od.path, inputs)
    if od.path.parent.is_dir():  # else claimed when it is made (no folder before the work)
        od.claim()  # a second command on this folder is refused from now on
    interrupt.watch(od)
    return od


def inputs_outside(folder: Path, inputs: Mapping[str, str | Path | None]) -> None:
    """Refuse ``--force`` on a folder that holds one of the command's inputs."""
    if not folder.is_dir():
        return
    for flag, path in dict(inputs).items():
        if path is not None and _inside(path, folder):
            raise ConfigError("--out", str(folder),
                              f"--force would replace this folder and delete {flag} {path} "
                              "inside it; move that file out first or choose another --out")
