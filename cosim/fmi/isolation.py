"""Calls run in a forked child process, so that an FMU's binary that crashes
or hangs ends the child, not the caller.

:class:`Isolated` forks one child and hands it calls, one at a time, over a
pipe: ``call(function, args, timeout)`` returns the function's result, or
raises :class:`Crashed` naming the signal the child died of (``SIGSEGV``,
``SIGABRT``), its exit status (an FMU that calls ``exit``) or the time limit
it exceeded (the child is then killed). The child stays for the next call,
so that what it loaded (the compiled loops, the FMU's library) is loaded
once; after a crash the next call forks a new one (as it does when the
child ended while it waited for a call). A child never outlives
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

__all__ = ["Isolated", "Crashed", "die_with_parent", "exit_text", "note", "run_isolated"]


class Crashed(RuntimeError):
    """The isolated call's child process died or exceeded its time limit."""


def exit_text(status: int) -> str:
    """What a wait status (``os.waitpid``) says of how the child ended."""
    if os.WIFSIGNALED(status):
        return f"crashed with {signal.Signals(os.WTERMSIG(status)).name}"
    return f"ended its process (exit status {os.waitstatus_to_exitcode(status)})"


# The child's side runs only in forked children, which end with os._exit:
# coverage does not follow them (the tests check what they do from the caller).
def die_with_parent(parent: int | None = None) -> None:  # pragma: no cover - in the child
    """Linux: the kernel kills this process when the thread that forked it
    ends; with ``parent`` (its pid), ended at once if that one is gone
    already (it ended before this took effect). Elsewhere nothing: the pipe's
    end is the bound."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if parent is not None and os.getppid() != parent:
        os._exit(1)


def note(value: Any) -> None:  # pragma: no cover - called in the child
    """In an isolated call: hand ``value`` to the caller's ``on_note`` now
    (a call's progress, which outlives a crash); elsewhere nothing."""
    if _Child.conn is not None:  # pragma: no cover - in the child
        _Child.conn.send(("note", value))


class _Child:
    """The pipe of this process, when it is an isolated child."""

    conn: Connection | None = None


def _serve(conn: Connection) -> None:  # pragma: no cover - in the child
    """The child's loop: a call received, its result (or exception) sent back,
    until the pipe closes."""
    faulthandler.disable()  # a crash is the parent's to report, in one line
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller handles an interruption
    die_with_parent()
    _Child.conn = conn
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

    def call(self, function: Callable[..., Any], args: tuple, timeout: float | None,
             on_note: Callable[[Any], None] | None = None) -> Any:
        """``function(*args)`` in the child; its result, or what it raised
        raised here, or :class:`Crashed` if the child died or was silent
        for longer than ``timeout`` seconds (None: no limit): each
        :func:`note` of the call starts the time again, and goes to
        ``on_note`` as it comes."""
        if self.pid is None:
            self._start()
        t0 = time.monotonic()
        try:
            self.conn.send((function, args))
        except OSError:  # the child ended while it waited (killed): the call goes to a new one
            self._reap(t0)
            self._start()
            self.conn.send((function, args))
        while True:
            left = None if timeout is None else max(t0 + timeout - time.monotonic(), 0.0)
            if not self.conn.poll(left):
                self.close()
                raise Crashed(f"did not finish within {timeout:g} s (its process was stopped)")
            try:
                kind, value = self.conn.recv()
            except (EOFError, OSError):
                raise Crashed(self._reap(t0)) from None
            if kind == "raised":
                raise value
            if kind == "ok":
                return value
            t0 = time.monotonic()  # a note: the call is alive
            if on_note is not None:
                on_note(value)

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


class _Inherited:
    """The run a new child makes: set before it is forked, so that it is
    inherited, not pickled (a terminal's progress callback is a closure)."""

    run: tuple = ()


def _simulate_noting() -> Any:  # pragma: no cover - in the child
    """In the child: the inherited ``simulate(cfg, **kwargs)``, noting each
    progress point ``(k, n_steps)`` (and showing it with ``kwargs["progress"]``
    if given)."""
    simulate, cfg, kwargs = _Inherited.run
    shown = kwargs.pop("progress", None)

    def progress(k: int, n: int) -> None:
        note(k)
        if shown is not None:
            shown(k, n)
    return simulate(cfg, progress=progress, **kwargs)


def _in_child(simulate: Callable[..., Any], cfg: Any, kwargs: dict[str, Any],
              timeout: float | None, on_note: Callable[[Any], None] | None = None) -> Any:
    """The run in a new child, which is then ended."""
    _Inherited.run = (simulate, cfg, kwargs)
    child = Isolated()
    try:
        return child.call(_simulate_noting, (), timeout, on_note)
    finally:
        _Inherited.run = ()
        child.close()


def run_isolated(simulate: Callable[..., Any], cfg: Any, timeout: float | None = None,
                 **kwargs: Any) -> Any:
    """``simulate(cfg, **kwargs)`` (``cosim.simulation.simulate``'s form) in a
    forked child: its result; if the child crashes, or reaches no new
    progress point (every 1000 steps) within ``timeout`` s (None: no
    limit), the rows up to the last one it reached, made again in a new
    child by the same run stopped there, as a ``partial`` result whose
    ``error`` names how the child ended; :class:`Crashed` if that child
    crashes too (the command's one line, exit 1)."""
    reached = [0]
    try:
        return _in_child(simulate, cfg, kwargs, timeout, reached.append)
    except Crashed as exc:
        crash = str(exc)
    # the shortest run the configuration takes: a controller period at least
    k = max(reached[-1], cfg["simulation"]["controller_period"], 1)
    t = cfg.start_time + k * cfg.step
    shorter = cfg.with_values({"simulation.stop_time": t})
    try:
        result = _in_child(simulate, shorter, {**kwargs, "progress": None}, timeout)
    except Crashed as exc:  # not the same crash point (a crash that depends on more than the steps)
        raise Crashed(f"isolated run {crash}, and {exc} when its rows up to t = {t:g} s were "
                      "made again in a new process: no rows are kept") from None
    t = float(result.time[-1])
    result.status = "partial"
    result.error = {"time": t, "message": f"isolated run {crash}; its rows are kept up to "
                                          f"t = {t:g} s, its last progress point"}
    return result
