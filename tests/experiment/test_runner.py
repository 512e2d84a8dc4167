"""The child of run_experiment that draws the figures and the linearisation
beside the seeds' ensemble: what it sends, what it raises, how it ends."""
import gc
import multiprocessing.context
import os
import pickle
import time
from types import SimpleNamespace

import numpy as np
import pytest

from cosim.experiment import runner


def _beside(out, figures=True, linearize=True, initializer=None):
    return runner._Beside(None, {}, {}, out, "plant.fmu", figures, linearize, initializer)


def test_the_child_sends_the_figures_and_the_linearisations_entries(monkeypatch, tmp_path):
    def figures(cfg, main_runs, robust_runs, out):
        (out / "drawn").write_text(str(os.getpid()))  # in the child: another process
        return {"trajectory_ideal": "trajectory_3d_ideal.png"}

    def linearization(cfg, out, fmu_path, summary, plots):
        summary["linearization"] = f"linearization/linearization.md {fmu_path} {plots}"

    monkeypatch.setattr(runner, "_figures", figures)
    monkeypatch.setattr(runner, "_linearization", linearization)
    called = tmp_path / "initialised"
    side = _beside(tmp_path, initializer=lambda: called.write_text("yes"))
    try:
        assert side.result() == ({"trajectory_ideal": "trajectory_3d_ideal.png"},
                                 {"linearization": "linearization/linearization.md plant.fmu True"})
    finally:
        side.close()
    assert int((tmp_path / "drawn").read_text()) != os.getpid()
    assert called.read_text() == "yes"
    side = _beside(tmp_path, figures=False, linearize=False)  # neither: nothing drawn
    try:
        assert side.result() == ({}, {})
    finally:
        side.close()


def test_the_child_lets_the_runs_rows_go_after_the_figures(monkeypatch, tmp_path):
    main = {"ideal": {"fuzzy": SimpleNamespace(data=np.ones((3001, 4)))}}
    robust = {"payload": {"pd": SimpleNamespace(data=np.ones((3001, 4)))}}
    seen = tmp_path / "seen"

    def figures(cfg, main_runs, robust_runs, out):
        (out / "drawn").write_text(f"{len(main_runs['ideal']['fuzzy'].data)}")
        return {}

    def linearization(cfg, out, fmu_path, summary, plots):  # after the figures, in the child
        seen.write_text(f"{main['ideal']['fuzzy'].data.shape} {robust['payload']['pd'].data.shape}")

    monkeypatch.setattr(runner, "_figures", figures)
    monkeypatch.setattr(runner, "_linearization", linearization)
    side = runner._Beside(None, main, robust, tmp_path, "plant.fmu", True, True, None)
    try:
        side.result()
    finally:
        side.close()
    assert (tmp_path / "drawn").read_text() == "3001"  # drawn from every row
    assert seen.read_text() == "(0, 4) (0, 4)"  # then none kept: the files have them
    assert main["ideal"]["fuzzy"].data.shape == (3001, 4)  # the child's copies, not these


def test_this_processs_objects_stay_frozen_while_the_child_draws(monkeypatch, tmp_path):
    monkeypatch.setattr(runner, "_figures", lambda *a: {})
    side = _beside(tmp_path, linearize=False)
    try:
        assert gc.get_freeze_count() > 0  # the collector leaves the pages the child shares
        side.result()
    finally:
        side.close()
    assert gc.get_freeze_count() == 0

    def no_fork(self):
        raise OSError("Resource temporarily unavailable")

    monkeypatch.setattr(multiprocessing.context.ForkProcess, "start", no_fork)
    with pytest.raises(OSError, match="temporarily"):
        _beside(tmp_path)
    assert gc.get_freeze_count() == 0  # a child that did not start: nothing left frozen


class Unpicklable(Exception):
    def __reduce__(self):
        raise pickle.PicklingError("not this one")


@pytest.mark.parametrize("raised, expected", [
    (ValueError("compare.settle_time = 9 is wrong"), ValueError),
    (Unpicklable("a lock in it"), RuntimeError)])
def test_what_the_child_raises_is_raised_here(monkeypatch, tmp_path, raised, expected):
    def figures(*args):
        raise raised

    monkeypatch.setattr(runner, "_figures", figures)
    side = _beside(tmp_path)
    try:
        with pytest.raises(expected, match="settle_time = 9 is wrong|Unpicklable: a lock in it"):
            side.result()
    finally:
        side.close()


def test_a_child_that_ends_without_a_word_is_an_error_naming_its_exit_status(monkeypatch,
                                                                              tmp_path):
    monkeypatch.setattr(runner, "_figures", lambda *args: os._exit(3))
    side = _beside(tmp_path)
    try:
        with pytest.raises(RuntimeError, match=r"ended without a result \(exit status 3\)"):
            side.result()
    finally:
        side.close()


@pytest.mark.parametrize("term", ["default", "deferred"])
def test_closing_a_child_still_drawing_ends_it_at_once(monkeypatch, tmp_path, term):
    """Even when the child inherited a SIGTERM handler that defers the signal (as the
    command line's does inside a critical section): then SIGKILL after TERM_WAIT."""
    import signal
    monkeypatch.setattr(runner, "_figures", lambda *args: time.sleep(60))
    monkeypatch.setattr(runner._Beside, "TERM_WAIT", 0.5)
    if term == "deferred":  # the child forked with it
        previous = signal.signal(signal.SIGTERM, lambda *a: None)
    try:
        side = _beside(tmp_path)
    finally:
        if term == "deferred":
            signal.signal(signal.SIGTERM, previous)
    t0 = time.monotonic()
    side.close()
    assert time.monotonic() - t0 < 30
    assert not side._child.is_alive() and side._child.exitcode != 0


def _written(path) -> bool:
    return path.exists() and bool(path.read_text())


def _gone(pid: int) -> bool:
    """No such process, or one that ended (a zombie not reaped yet)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def test_the_figures_are_drawn_in_a_process_of_their_own_that_ends_with_the_child(
        monkeypatch, tmp_path):
    """The figures' process is not the linearisation's, and a child killed while its
    figures' process draws takes that process with it (nothing left drawing)."""
    def figures(cfg, main_runs, robust_runs, out):
        (out / "figures").write_text(f"{os.getpid()} {os.getppid()}")
        return {}

    def linearization(cfg, out, fmu_path, summary, plots):
        (out / "linearization").write_text(str(os.getpid()))

    monkeypatch.setattr(runner, "_figures", figures)
    monkeypatch.setattr(runner, "_linearization", linearization)
    side = _beside(tmp_path)
    try:
        side.result()
    finally:
        side.close()
    drawer, its_parent = map(int, (tmp_path / "figures").read_text().split())
    linearizer = int((tmp_path / "linearization").read_text())
    assert its_parent == linearizer != drawer and os.getpid() not in (drawer, linearizer)

    def drawing(cfg, main_runs, robust_runs, out):
        (out / "drawing").write_text(str(os.getpid()))
        time.sleep(60)

    monkeypatch.setattr(runner, "_figures", drawing)
    side = _beside(tmp_path)
    try:
        deadline = time.monotonic() + 20
        while not _written(tmp_path / "drawing") and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        side.close()
    pid = int((tmp_path / "drawing").read_text())
    deadline = time.monotonic() + 10
    while not _gone(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _gone(pid)
