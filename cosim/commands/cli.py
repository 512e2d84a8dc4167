"""The ``quadcosim`` command line.

Each sub-command lives in the module that owns its work; that module provides
``configure(parser)`` (adds its arguments) and ``main(args) -> int`` (runs it
and returns the exit status). This file only dispatches, importing a module
when its command is used so that ``quadcosim build-fmu`` does not pay for
matplotlib.

``bench`` (:mod:`cosim.commands.bench`) runs the benchmark suite, which
lives with the benchmarks in the source checkout (``benchmarks/``, beside
this package), not in the installed packages.

The exit statuses are the same for every command: a bad input a command
raises (``ConfigError``, ``OutputError``: one line naming the value) is 2,
an FMU that cannot be built 1, an interruption by SIGINT or SIGTERM 130 or
143 with one line (:mod:`cosim.commands.interrupt`).
"""
from __future__ import annotations

import os
import signal
import sys


class _Early:
    """A signal that arrived before :func:`main` handles them (while this
    module and argparse are imported): raised as soon as it does."""

    signum: int | None = None


def _early(signum: int, frame) -> None:  # noqa: ANN001
    _Early.signum = signum


def _the_program() -> bool:
    """Is this the program itself (the ``quadcosim`` script, ``python -m
    cosim.commands.cli``), not a process that imports this module (a test
    run, a worker process started by multiprocessing, which imports it
    again)? multiprocessing may be imported already without being a worker's
    (coverage's measurement of subprocesses imports it to patch it)."""
    if os.path.basename(sys.argv[0]) not in ("quadcosim", "cli.py"):
        return False
    mp = sys.modules.get("multiprocessing")
    return mp is None or mp.parent_process() is None


if _the_program():
    for _signum in (signal.SIGINT, signal.SIGTERM):  # pragma: no cover - a real process only
        signal.signal(_signum, _early)

import argparse  # noqa: E402 - after the handlers: argparse takes a tenth of a second
import importlib  # noqa: E402

# The project's linear algebra is on small matrices (4 x 4 to 28 x 28), where
# OpenBLAS's threads cost far more than they give: a 4 x 4 matrix exponential
# took 8 ms instead of 16 us on a busy 2-core machine. One thread, unless the
# user chose otherwise; set before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

COMMANDS = {
    "build-fmu": ("cosim.commands.export.build_fmu",
                  "the plant (Quadcopter.fmu), a preset's controllers or a scenario as an FMU"),
    "fuzzy-surfaces": ("cosim.commands.fuzzy_surfaces", "plot and tabulate the fuzzy gain surfaces"),
    "run": ("cosim.commands.run", "co-simulate one preset in one scenario"),
    "compare": ("cosim.commands.compare", "reproduce the paper's comparison (the main job)"),
    "linearize": ("cosim.commands.linearize", "linearisation and stability report"),
    "export": ("cosim.commands.export.run_csv", "a run's Parquet signals file as CSV"),
    "export-ssp": ("cosim.commands.export.ssp", "the whole loop as an SSP 1.0 archive"),
    "ensemble": ("cosim.commands.ensemble", "many runs over sampled configurations, on Dask"),
    "tune": ("cosim.commands.tune", "tune the structures on equal terms (optuna, Dask)"),
    "pil": ("cosim.commands.pil", "the controller on a Cortex-M4F in QEMU with the plant FMU"),
    "bench": ("cosim.commands.bench", "time the project against the peers (source checkout)"),
}


class _Parser(argparse.ArgumentParser):
    """argparse with its errors in one line (argparse prints the usage first)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def _print_message(self, message: str, file=None) -> None:
        """argparse's, with a failed write of the help said (argparse drops it)."""
        if not message:
            return
        file = file or sys.stderr
        try:
            file.write(message)
            file.flush()
        except OSError as exc:
            if file is not sys.stdout:
                raise
            raise _StdoutFailed(exc) from None


def main(argv: list[str] | None = None) -> int:
    """Run ``quadcosim`` with these arguments (default: ``sys.argv``); the exit status.

    SIGINT and SIGTERM are handled from here on: a signal while the
    command's module is imported is its one line too."""
    from . import interrupt
    given = sys.argv[1:] if argv is None else argv
    known = [a for a in given if not a.startswith("-")]
    command = known[0] if known and known[0] in COMMANDS else None
    with interrupt.handled():
        try:  # from here to the end a signal is the one line (_run's own except comes first)
            interrupt.stage("starting")
            if _Early.signum is not None:
                raise interrupt.Interrupted(_Early.signum)
            try:
                args = _parse(argv, command)
            except _StdoutFailed as exc:  # --help on a full disk or a closed pipe
                return _stdout_failed(command, sys.stdout, exc)
            return _run(args)
        except KeyboardInterrupt as exc:
            return _interrupted(command, exc)
        except ImportError as exc:  # a module's import cut short by the signal
            signalled = _interruption_in(exc)
            if signalled is None:
                raise
            return _interrupted(command, signalled)


def _parse(argv: list[str] | None, command: str | None) -> argparse.Namespace:
    """The arguments, with the command's module imported (only that one)."""
    parser = _Parser(prog="quadcosim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    modules = {}
    for name, (module_name, help_text) in COMMANDS.items():
        sub_parser = sub.add_parser(name, help=help_text)
        # Arguments are added lazily below, once we know which command runs.
        modules[name] = (module_name, sub_parser)
    if command is not None:
        module_name, sub_parser = modules[command]
        module = importlib.import_module(module_name)
        module.configure(sub_parser)
        sub_parser.set_defaults(_main=module.main)
    return parser.parse_args(argv)


class _StdoutFailed(Exception):
    """Writing to standard output failed (``> /dev/full``, a closed pipe)."""

    def __init__(self, error: OSError):
        super().__init__(error.strerror or str(error))


class _Stdout:
    """``sys.stdout`` whose failed writes raise :class:`_StdoutFailed`, told
    apart from the command's own ``OSError``s."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as exc:
            raise _StdoutFailed(exc) from None

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as exc:
            raise _StdoutFailed(exc) from None

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def _run(args: argparse.Namespace) -> int:
    """Run the command with its standard output guarded (:class:`_Stdout`)."""
    stdout = sys.stdout
    sys.stdout = _Stdout(stdout)
    try:
        status = _run_command(args)
        sys.stdout.flush()  # a full disk or a closed pipe shows here, not at exit
        return status
    except _StdoutFailed as exc:
        return _stdout_failed(args.command, stdout, exc)
    finally:
        sys.stdout = stdout
        from . import interrupt
        interrupt.release_outputs()


def _stdout_failed(command: str | None, stream, exc: _StdoutFailed) -> int:
    """The one line of a failed standard output, and 2."""
    try:  # the interpreter's own flush at exit must not fail again
        os.dup2(os.open(os.devnull, os.O_WRONLY), stream.fileno())
    except (OSError, ValueError, AttributeError):  # no file descriptor (a test stream)
        pass
    print(f"quadcosim{' ' + command if command else ''}: error: cannot write to standard "
          f"output: {exc}", file=sys.stderr)
    return 2


def _run_command(args: argparse.Namespace) -> int:
    """Run the command; bad input, a failed FMU build and interruptions as one line."""
    from . import interrupt
    with interrupt.handled():
        try:
            try:
                os.getcwd()
            except OSError as exc:  # every relative path would fail, each in its own way
                from .common import fail
                return fail(args.command, f"the working folder is gone ({exc.strerror}): "
                                          "change to an existing folder first", 2)
            if os.environ.get("QUADCOSIM_CACHE_DIR"):  # not imported for build-fmu without it
                from .inputs import cache_folder
                cache_folder()
            return int(args._main(args) or 0)
        except KeyboardInterrupt as exc:  # interrupt.Interrupted, or raised by other code
            return _interrupted(args.command, exc)
        except Exception as exc:  # noqa: BLE001 - only the known kinds, others re-raised
            status = _status_of(exc)
            if status is None:
                signalled = _interruption_in(exc)
                if signalled is None:
                    raise
                return _interrupted(args.command, signalled)
            from .common import fail
            return fail(args.command, str(exc), status)


def _interrupted(command: str | None, exc: KeyboardInterrupt) -> int:
    """The one line of an interruption; its exit status."""
    from . import interrupt
    if not isinstance(exc, interrupt.Interrupted):
        exc = interrupt.Interrupted(signal.SIGINT)
    if sys.stderr.isatty():  # end a progress line (and the terminal's ^C)
        print(file=sys.stderr)
    print(interrupt.message(command, exc), file=sys.stderr)
    return exc.status


def _interruption_in(exc: BaseException) -> KeyboardInterrupt | None:
    """The interruption that ``exc`` was raised from (an extension module's
    import, cut short by the signal's handler, fails with an ``ImportError``
    from it), else None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def _status_of(exc: Exception) -> int | None:
    """2 for bad input, 1 for an FMU that cannot be built or an isolated run
    whose rows could not be kept, None for anything else."""
    from ..checks import ConfigError
    from ..fmi.isolation import Crashed
    from ..results import OutputError
    from .inputs import FMUBuildFailed
    if isinstance(exc, (ConfigError, OutputError)):
        return 2
    return 1 if isinstance(exc, (FMUBuildFailed, Crashed)) else None


if __name__ == "__main__":
    sys.exit(main())
