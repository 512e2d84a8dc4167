"""cosim.fmi.isolation: a call in a forked child, its result or exception
back, the child kept between calls; a crash, an exit or a hang named."""
import os
import signal
import time

import pytest

from cosim.fmi.isolation import Crashed, Isolated


def _pid_then(action: str) -> int:
    if action == "segfault":
        os.kill(os.getpid(), signal.SIGSEGV)
    if action == "exit":
        os._exit(3)
    if action == "hang":
        signal.pause()
    return os.getpid()


def test_a_call_runs_in_one_kept_child_and_its_exception_comes_back():
    child = Isolated()
    try:
        pid = child.call(_pid_then, ("return",), 30)
        assert pid != os.getpid() and child.call(_pid_then, ("return",), 30) == pid
        with pytest.raises(ValueError, match="invalid literal"):
            child.call(int, ("x",), 30)
        assert child.call(_pid_then, ("return",), 30) == pid  # an exception is no crash
    finally:
        child.close()
    assert child.pid is None
    child.close()  # twice: nothing to end


@pytest.mark.parametrize("action,words", [
    ("segfault", r"crashed with SIGSEGV after [0-9.]+ s"),
    ("exit", r"ended its process \(exit status 3\) after"),
    ("hang", r"did not finish within 0.5 s \(its process was stopped\)"),
])
def test_a_crash_an_exit_or_a_hang_is_named_and_the_next_call_gets_a_new_child(action, words):
    child = Isolated()
    try:
        first = child.call(_pid_then, ("return",), 30)
        with pytest.raises(Crashed, match=words):
            child.call(_pid_then, (action,), 0.5 if action == "hang" else 30)
        with pytest.raises(ProcessLookupError):
            os.kill(first, 0)  # gone, reaped
        assert child.call(_pid_then, ("return",), 30) != first
    finally:
        child.close()


def test_a_child_killed_while_it_waits_for_a_call_is_replaced_for_the_call():
    child = Isolated()
    try:
        first = child.call(_pid_then, ("return",), 30)
        os.kill(first, signal.SIGKILL)  # between two calls (the kernel's OOM killer, a user)
        for _ in range(500):  # until it is a zombie: its end of the pipe closed
            with open(f"/proc/{first}/stat") as stat:
                if stat.read().split(") ")[1].startswith("Z"):
                    break
            time.sleep(0.01)
        second = child.call(_pid_then, ("return",), 30)  # the call has not run: run it
        assert second not in (first, os.getpid())
    finally:
        child.close()


def test_an_isolated_run_that_completes_is_the_run_bit_for_bit():
    import numpy as np

    from cosim.config import load_config
    from cosim.fmi.isolation import run_isolated
    from cosim.simulation import simulate
    from fmu import build_fmu
    cfg = load_config(None).with_values({"simulation.stop_time": 1.5})
    shown = []
    kwargs = dict(preset="pd", scenario="ideal", fmu_path=build_fmu(), engine="python")
    isolated = run_isolated(simulate, cfg, progress=lambda k, n: shown.append(k), **kwargs)
    plain = simulate(cfg, **kwargs)
    assert isolated.status == "complete" and isolated.names == plain.names
    assert np.array_equal(isolated.data, plain.data, equal_nan=True)
    assert shown == []  # shown in the child, on its own terminal line; none here
