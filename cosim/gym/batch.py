"""The compiled engine's side of the vector environment: N instances' arrays.

:class:`CompiledBatch` holds what :class:`cosim.compiled.vector.VectorKernel`
steps (every instance's slots, step, block states, constants and FMU
calls, the observations and rewards it writes), in disjoint ranges of
instances on threads of their own (the compiled loop releases the GIL).
The kernel computes the observations and rewards by the same operations
as :class:`~cosim.gym.env.TrackEnv`, so that the numbers are the single
environments'; NumPy does, from the slots, for an instance whose law
raised (the step's start). A reset goes through the
instance's own :class:`~cosim.gym.env.TrackEnv` (a fresh FMU instance, its
sources rebuilt from the seed), whose state is then copied in.
"""
from __future__ import annotations

import os
import threading
from typing import Any

import numpy as np

from ..compiled.laws import numba_constants
from ..compiled.vector import DIVERGENCE_SIGNALS, Observe, VectorKernel
from ..fmi.instance import FMUError
from ..metrics import AXES, divergence_message
from ..signals import STATES
from .diagram import POLICY
from .env import _SEEDED, OBSERVATION, TrackEnv

__all__ = ["CompiledBatch", "RangeThread", "MIN_PER_THREAD"]

#: the fewest instances a thread steps (fewer: one thread)
MIN_PER_THREAD = 32


class CompiledBatch:
    """The arrays of ``envs`` (the same configuration each) for the compiled step."""

    def __init__(self, envs: list[TrackEnv]):
        from numba.typed import List

        self.envs = envs
        n = len(envs)
        first = envs[0]
        first.reset(seed=0)
        st = first.stepper
        self.period, self.n_steps = first.period, st.n_steps
        self.t0, self.h = st.start_time, st.h
        d = st.diagram
        per_instance = {b for b in _SEEDED if b in d.blocks and d.blocks[b].constants}
        plant = d.plant
        div = tuple(st.slot[(plant, s)] for s in DIVERGENCE_SIGNALS) + tuple(
            st.slot[("trajectory", f"{a}_ref")] for a in AXES)
        m = first._measured
        sensed = [st.slot[(m, f"{s}_meas" if m == "noise" else s)] for s in STATES]
        self._sensed_xyz = sensed[:3]
        self._sensed_rest = [sensed[STATES.index(s)] for s in OBSERVATION[3:]]
        self._ref = [st.slot[("trajectory", f"{a}_ref")] for a in AXES]
        self._vel = [st.slot[("trajectory", f"v{a}_ref")] for a in AXES]
        self._acc = [st.slot[("trajectory", f"a{a}_ref")] for a in AXES]
        self._true_xyz = [st.slot[(plant, a)] for a in AXES]
        observe = Observe(tuple(self._ref), tuple(self._vel), tuple(self._acc),
                          tuple(self._sensed_xyz), tuple(self._sensed_rest),
                          tuple(self._true_xyz), POLICY)
        self.kernel = VectorKernel(st.schedule, st.front_names, st.back_names, per_instance,
                                   div, st.plant.fmi.version, observe)
        blocks = self.kernel.blocks
        self.values = np.zeros((n, st.schedule.n_values))
        self.k = np.zeros(n, dtype=np.int64)
        self.status = np.zeros(n, dtype=np.int64)
        self.info = np.zeros((n, 2), dtype=np.int64)
        self.fvals = np.zeros(n)
        self.calls = np.zeros((n, 4), dtype=np.uint64)
        plant_calls = st.plant.compiled_calls()
        self.vr_in, self.vr_out = plant_calls[4], plant_calls[6]
        self.u = np.zeros((n, len(self.vr_in)))
        self.y = np.zeros((n, len(self.vr_out)))
        self.step_out = np.zeros((n, 16), dtype=np.uint8)
        self.taus = np.array(first.lookahead)[None, :, None]
        self.halves = 0.5 * self.taus * self.taus
        self.states = [np.zeros((n, len(d.blocks[b].state))) for b in blocks]
        self.constants = []
        for b in blocks:
            c = numba_constants(d.blocks[b])
            self.constants.append(List([c] * n) if b in per_instance else c)
        self.action_slot = blocks.index(POLICY)
        self.max_err = first.max_position_error
        self.obs = np.zeros((n, first.observation_space.shape[0]))
        self.reward = np.zeros(n)
        self.weights = np.array([first.U1_hover, first.effort_weight])
        #: the instances' ranges stepped at once, one thread each (the loop releases the GIL):
        #: the first by the caller's thread, each other by a RangeThread
        threads = max(1, min(os.cpu_count() or 1, n // MIN_PER_THREAD))
        edges = np.linspace(0, n, threads + 1).round().astype(int)
        self.ranges = list(zip(edges[:-1].tolist(), edges[1:].tolist()))
        self.active = np.zeros(n, dtype=bool)
        arrays = (self.values, self.k, self.info, self.fvals, self.calls, self.vr_in, self.u,
                  self.vr_out, self.y, self.step_out, self.obs, self.reward, self.taus.ravel(),
                  self.weights)
        blocks = tuple(x for pair in zip(self.constants, self.states) for x in pair)
        #: the loop's arguments after the range (the same arrays at every step)
        self._args = (self.period, self.t0, self.h, self.max_err, arrays, self.active,
                      self.status, blocks)
        self.workers = [RangeThread(self.kernel.loop, lo, hi, self._args)
                        for lo, hi in self.ranges[1:]]

    def load(self, i: int) -> None:
        """Copy instance ``i``'s state from its environment (after its reset)."""
        env = self.envs[i]
        st = env.stepper
        d = st.diagram
        self.values[i] = st.values
        self.k[i] = st.k
        for j, b in enumerate(self.kernel.blocks):
            self.states[j][i] = d.blocks[b].state
            if b in self.kernel.per_instance:
                self.constants[j][i] = numba_constants(d.blocks[b])
        calls = st.plant.compiled_calls()
        self.calls[i] = calls[:4]

    def step(self, actions: np.ndarray, active: np.ndarray):
        """One environment step of the ``active`` instances: the observations,
        rewards, terminated and truncated flags of all (meaningful for the
        active ones) and the messages of those that terminated."""
        self.states[self.action_slot][:] = actions
        self.status[:] = 0
        self.active[:] = active
        for w in self.workers:
            w.start()
        try:
            self.kernel.loop(*self.ranges[0], *self._args)
        finally:  # the other ranges done (or failed) before anything else touches the arrays
            for w in self.workers:
                w.wait()
        ended = self.status != 0
        terminated = active & ended
        truncated = active & ~terminated & (self.k + self.period > self.n_steps)
        obs, reward = self.obs.copy(), self.reward.copy()
        if not ended.any():
            return obs, reward, terminated, truncated, {}
        messages = {int(i): self.message(int(i)) for i in np.flatnonzero(terminated)}
        raised = np.flatnonzero(self.status == 3)  # the law raised: the step's start
        if raised.size:
            obs[raised] = self.observations(raised)
            reward[raised] = self.rewards(actions[raised], raised)
        return obs, reward, terminated, truncated, messages

    def close(self) -> None:
        """Stop the threads (safe twice)."""
        for w in self.workers:
            w.close()

    def observations(self, rows: np.ndarray) -> np.ndarray:
        """The observations of the instances ``rows`` from their slots
        (TrackEnv's, entry by entry)."""
        v = self.values[rows]
        xyz = v[:, self._sensed_xyz]
        ref = v[:, self._ref]
        out = np.empty((len(v), 12 + 3 * self.taus.shape[1]))
        out[:, :3] = ref - xyz
        out[:, 3:12] = v[:, self._sensed_rest]
        ahead = out[:, 12:].reshape(len(v), -1, 3)  # a view: written in place
        ahead[:] = (ref[:, None, :] + self.taus * v[:, self._vel][:, None, :]
                    + self.halves * v[:, self._acc][:, None, :] - xyz[:, None, :])
        return out

    def rewards(self, a: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The rewards of the instances ``rows`` for their actions ``a``
        (TrackEnv's, by the same operations)."""
        v = self.values[rows]
        e = [v[:, r] - v[:, p] for r, p in zip(self._ref, self._true_xyz)]
        hover = self.envs[0].U1_hover
        thrust = (a[:, 2] - hover) / hover
        effort = a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1] + thrust * thrust
        return -(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) - self.envs[0].effort_weight * effort

    def message(self, i: int) -> dict[str, Any]:
        """The info entry of instance ``i``, which terminated."""
        t = self.t0 + int(self.k[i]) * self.h
        code, what = int(self.status[i]), int(self.info[i, 0])
        if code == 1:
            text = divergence_message(DIVERGENCE_SIGNALS[what], float(self.fvals[i]),
                                      self.max_err)
            return {"divergence": f"diverged at t = {t:.6g} s: {text}"}
        if code == 2:  # the error the plant's step raises in the Python engine
            plant = self.envs[i].stepper.plant
            fmi = plant.fmi
            err = FMUError((fmi.SET, fmi.STEP, fmi.GET)[what - 1], int(self.info[i, 1]), t,
                           list(plant.messages), fmi.owner)
            return {"error": f"FMUError at t = {t:.6g} s: {err}"}
        return {"error": f"NonFiniteInput at t = {t:.6g} s: a block's law met a non-finite "
                         "input"}


class RangeThread:
    """A thread that runs ``loop(lo, hi, *args)`` each time it is started.

    :meth:`start` lets it run once, :meth:`wait` waits for that run and
    raises what it raised. Two locks hand the run over (a thread pool's
    futures and queue took twice the CPU time per step).
    """

    def __init__(self, loop, lo: int, hi: int, args: tuple):
        self._go, self._done = threading.Lock(), threading.Lock()
        self._go.acquire()
        self._done.acquire()
        self._error: BaseException | None = None
        self._open = True
        self._thread = threading.Thread(target=self._run, args=(loop, lo, hi, args),
                                        name=f"quadcosim-range-{lo}-{hi}", daemon=True)
        self._thread.start()

    def _run(self, loop, lo: int, hi: int, args: tuple) -> None:
        while True:
            self._go.acquire()
            if not self._open:
                return
            try:
                loop(lo, hi, *args)
            except BaseException as exc:  # noqa: BLE001 - the caller's wait raises it
                self._error = exc
            self._done.release()

    def start(self) -> None:
        """Run the loop once (the caller then calls :meth:`wait`)."""
        self._go.release()

    def wait(self) -> None:
        """Wait for the run :meth:`start` began; raise what it raised."""
        self._done.acquire()
        error, self._error = self._error, None
        if error is not None:
            raise error

    def close(self) -> None:
        """End the thread (safe twice)."""
        if self._open:
            self._open = False
            self._go.release()
            self._thread.join()
