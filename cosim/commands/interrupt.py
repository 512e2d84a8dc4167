"""SIGINT and SIGTERM: one line, exit status 128 + the signal, nothing half-done.

The dispatcher runs every command inside :func:`handled`. A SIGINT (Ctrl-C)
or SIGTERM raises :class:`Interrupted`, a ``KeyboardInterrupt``, in the main
thread. On its way out the output folder being written marks itself
(``cosim.results.OutputDir.abandon``: half-written files removed, the
complete ones listed in ``incomplete.json``); an output already complete
stays as it is (a signal during the renames of a commit waits for their
end, ``cosim.results.critical``). The dispatcher then prints
:func:`message`, one line saying what was interrupted and where the output
is, and exits with :attr:`Interrupted.status` (130, 143). Further signals
during that clean-up are ignored.

Commands say what they are doing with :func:`stage` and hand their output
folders to :func:`watch` (``cosim.commands.inputs.output_folder`` does);
worker processes call :func:`worker_signals` first (the parent ends them).
"""
from __future__ import annotations

import _thread
import contextlib
import logging
import signal
import sys
import threading
import time

__all__ = ["Interrupted", "handled", "stage", "watch", "message", "worker_signals",
           "release_outputs"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """A SIGINT or SIGTERM arrived; ``status`` is the exit status, 128 + the signal."""

    def __init__(self, signum: int):
        self.signum = signum
        self.name = signal.Signals(signum).name
        self.status = 128 + signum
        super().__init__(f"interrupted by {self.name}")


class _State:
    stage: str | None = None
    outputs: list = []


def stage(text: str | None) -> None:
    """What the command is doing now, for the interruption message ("simulating fuzzy/ideal")."""
    _State.stage = text


def watch(output) -> None:
    """Report this ``OutputDir``'s state if the command is interrupted."""
    _State.outputs.append(output)


def _handler(signum: int, frame) -> None:  # noqa: ANN001
    for s in SIGNALS:  # once: the clean-up that follows is not interrupted again
        signal.signal(s, signal.SIG_IGN)
    # the clean-up is not logged either: closing a Dask cluster mid-task makes
    # its event loop log the callbacks it cut short (handled() re-enables)
    logging.disable(logging.CRITICAL)
    exc = Interrupted(signum)
    results = sys.modules.get("cosim.results.folders")  # not loaded: no commit under way
    if results is not None and results._Critical.depth:  # a commit's renames: raised at their end
        results._Critical.pending = exc
        return
    raise exc


def _again(signum: int) -> None:
    time.sleep(0.05)  # the main thread is out of the hook (and of the finalizer) by then
    _thread.interrupt_main(signum)


def _unraisable(hook):
    """``sys.unraisablehook`` that raises again an :class:`Interrupted` the
    interpreter swallowed (the handler ran inside a finalizer, whose
    exceptions are only printed): the signal is handled once more, from
    another thread, so that the handler runs once this hook has returned."""
    def unraisable(info) -> None:
        if isinstance(info.exc_value, Interrupted):
            signal.signal(info.exc_value.signum, _handler)
            threading.Thread(target=_again, args=(info.exc_value.signum,), daemon=True).start()
            return
        hook(info)

    return unraisable


@contextlib.contextmanager
def handled():
    """Turn SIGINT and SIGTERM into :class:`Interrupted` while the block runs
    (in the main thread; elsewhere the handlers stay as they are)."""
    _State.stage, _State.outputs = None, []
    try:
        old = {s: signal.signal(s, _handler) for s in SIGNALS}
    except ValueError:  # not the main thread
        old = {}
    hook, sys.unraisablehook = sys.unraisablehook, _unraisable(sys.unraisablehook)
    try:
        yield
    finally:
        sys.unraisablehook = hook
        logging.disable(logging.NOTSET)
        for s, h in old.items():
            signal.signal(s, h)


def release_outputs() -> None:
    """Give up the claims (lock files) of the watched output folders: the
    command is over, whether it wrote them or failed before."""
    for out in _State.outputs:
        release = getattr(out, "release", None)
        if release is not None:
            release()


def _where(out) -> str:
    if hasattr(out, "interrupted_text"):  # a store that says it itself (an ensemble's)
        return out.interrupted_text()
    if out.committed:
        return f"the output in {out.path} is complete"
    if out.left is not None:
        return (f"the incomplete output is in {out.left} (its incomplete.json lists the "
                "complete files)")
    return "nothing was written"


def message(command: str | None, exc: Interrupted) -> str:
    """The one line of an interrupted command (None: before its name is known)."""
    doing = f" while {_State.stage}" if _State.stage else ""
    where = "; ".join(_where(o) for o in _State.outputs) or "nothing was written"
    return f"quadcosim{' ' + command if command else ''}: interrupted by {exc.name}{doing}; {where}"


def worker_signals() -> None:
    """In a worker process: ignore SIGINT (a terminal sends it to the whole
    process group; the parent ends its workers), and leave quietly on SIGTERM
    (``SystemExit``, so that ``finally`` blocks free the FMU and its files)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
