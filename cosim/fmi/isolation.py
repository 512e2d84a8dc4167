"""Calls run in a forked child process, so that an FMU's binary that crashes
or hangs ends the child, not the caller.

:class:`Isolated` forks one child and hands it calls, one at a time, over a
pipe: ``call(function, args, timeout)`` returns the function's result, or
raises :class:`Crashed` naming the signal the child died of (``SIGSEGV``,
``SIGABRT``), its exit status (an FMU that calls ``exit``) or the time limit
it exceeded (the child is then killed). The child stays for the next call,
so that what it loaded (the compiled loops, the FMU's library) is loaded
once; after a crash the next call forks a new one. A child never outlives
its caller: it ends when the pipe closes, and on Linux it is killed when the
thread that forked it ends.

Fork, not spawn: the child starts with everything the caller imported. Fork
from a thread of a process whose other threads hold no lock the child needs
(a Dask worker's, whose event loop only waits); not from a process whose
threads run simulations at once (``run_ensemble(threads=True)``).
"""
from __future__ import annotations

import ctypes
import faulthandler
import os
import signal
import time
from multiprocessing.connection import Connection, Pipe
from typing import Any, Callable

__all__ = ["Isolated", "Crashed", "exit_text"]


class Crashed(RuntimeError):
    """The isolated call's child process died or exceeded its time limit."""


def exit_text(status: int) -> str:
    """What a wait status (``os.waitpid``) says of how the child ended."""
    if os.WIFSIGNALED(status):
        return f"crashed with {signal.Signals(os.WTERMSIG(status)).name}"
    return f"ended its process (exit status {os.waitstatus_to_exitcode(status)})"


# The child's side runs only in forked children, which end with os._exit:
# coverage does not follow them (the tests check what they do from the caller).
def _die_with_parent() -> None:  # pragma: no cover - in the child
    """Linux: the kernel kills this process when the thread that forked it ends."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the pipe's end is the bound
        pass


def _serve(conn: Connection) -> None:  # pragma: no cover - in the child
    """The child's loop: a call received, its result (or exception) sent back,
    until the pipe closes."""
    faulthandler.disable()  # a crash is the parent's to report, in one line
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller handles an interruption
    _die_with_parent()
    while True:
        try:
            function, args = conn.recv()
        except (EOFError, OSError):
            return
        try:
            reply = ("ok", function(*args))
        except Exception as exc:  # noqa: BLE001 - raised again in the caller
            reply = ("raised", exc)
        conn.send(reply)


class Isolated:
    """A forked child process that runs calls for this one (module docstring)."""

    def __init__(self) -> None:
        self.pid: int | None = None
        self.conn: Connection | None = None

    def _start(self) -> None:
        parent, child = Pipe()
        pid = os.fork()
        if pid == 0:  # pragma: no cover - the child: serve, then end (no exit code of the parent's)
            status = 0
            try:
                parent.close()
                _serve(child)
            except BaseException:  # noqa: BLE001 - a pipe broken mid-reply
                status = 1
            finally:
                os._exit(status)
        child.close()
        self.pid, self.conn = pid, parent

    def call(self, function: Callable[..., Any], args: tuple, timeout: float) -> Any:
        """``function(*args)`` in the child; its result, or what it raised
        raised here, or :class:`Crashed` if the child died or took longer
        than ``timeout`` seconds."""
        if self.pid is None:
            self._start()
        t0 = time.monotonic()
        self.conn.send((function, args))
        if not self.conn.poll(timeout):
            self.close()
            raise Crashed(f"did not finish within {timeout:g} s (its process was stopped)")
        try:
            kind, value = self.conn.recv()
        except (EOFError, OSError):
            raise Crashed(self._reap(t0)) from None
        if kind == "raised":
            raise value
        return value

    def _reap(self, t0: float) -> str:
        """The child is gone: how it ended."""
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        self.conn.close()
        return f"{exit_text(status)} after {time.monotonic() - t0:.3g} s"

    def close(self) -> None:
        """End the child (killed if it is still running a call)."""
        if self.pid is None:
            return
        self.conn.close()
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:  # pragma: no cover - it ended by itself just now
            pass
        os.waitpid(self.pid, 0)
        self.pid = None
