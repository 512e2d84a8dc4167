"""N tracking environments as one Gymnasium ``VectorEnv``, each its own FMU instance.

:class:`TrackVectorEnv` steps ``num_envs`` :class:`~cosim.gym.env.TrackEnv`
(one plant FMU instance each, the library loaded once) with Gymnasium's
next-step autoreset (``AutoresetMode.NEXT_STEP``, https://farama.org/Vector-Autoreset-Mode):
a sub-environment that ended at one step is reset at the next, which
ignores its action and returns its first observation with reward 0 and
neither flag set. ``reset(seed=s)`` seeds sub-environment ``i`` with
``s + i``, as Gymnasium's ``SyncVectorEnv`` does.

Two engines give the same numbers: ``"python"`` steps each
sub-environment in turn, ``"compiled"`` steps all of them in one compiled
call through their FMU instances' C function pointers
(:class:`cosim.gym.batch.CompiledBatch`), Python running only for the
sub-environments that reset or end at that step.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .env import TrackEnv

__all__ = ["TrackVectorEnv", "ENGINES"]

#: the vector environment's engines
ENGINES = ("python", "compiled")


class TrackVectorEnv(VectorEnv):
    """``num_envs`` tracking environments stepped together (module docstring).

    Parameters
    ----------
    num_envs : int
        The number of sub-environments (FMU instances), >= 1.
    engine : str
        ``"python"`` or ``"compiled"`` (module docstring).
    **kwargs
        :class:`~cosim.gym.env.TrackEnv`'s arguments, the same for every
        sub-environment.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int, engine: str = "python", **kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        self.num_envs = num_envs
        self.envs = [TrackEnv(**kwargs) for _ in range(num_envs)]
        self.batch = None
        if engine == "compiled":
            from .batch import CompiledBatch
            self.batch = CompiledBatch(self.envs)
        first = self.envs[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, num_envs)
        self.action_space = batch_space(first.action_space, num_envs)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        # the action space's bounds row by row (a broadcasting comparison is several times slower)
        self._low = np.tile(first.action_space.low, (num_envs, 1))
        self._high = np.tile(first.action_space.high, (num_envs, 1))

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict | None = None):
        """Reset every sub-environment: ``seed`` an int (``seed + i`` for the
        i-th), a list of one seed (or None) each, or None."""
        if seed is None or isinstance(seed, int):
            seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset: {len(seeds)} seeds for {self.num_envs} environments")
        obs = np.empty(self.observation_space.shape)
        infos: dict[str, Any] = {}
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            obs[i], info = env.reset(seed=s, options=options)
            infos = self._add_info(infos, info, i)
            if self.batch is not None:
                self.batch.load(i)
        self._autoreset[:] = False
        return obs, infos

    def step(self, actions):
        """Step every sub-environment with its row of ``actions`` (shape
        ``(num_envs, 3)``); those that ended at the last step are reset instead."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions of shape {actions.shape}, expected "
                             f"{self.action_space.shape}")
        if self.batch is not None:
            return self._step_compiled(actions)
        n = self.num_envs
        obs = np.empty(self.observation_space.shape)
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        infos: dict[str, Any] = {}
        for i, env in enumerate(self.envs):
            if self._autoreset[i]:
                obs[i], info = env.reset()
            else:
                obs[i], rewards[i], terminated[i], truncated[i], info = env.step(actions[i])
            infos = self._add_info(infos, info, i)
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    def _step_compiled(self, actions: np.ndarray):
        """:meth:`step` in one compiled call; Python only for the resets and the ends."""
        batch = self.batch
        resetting = self._autoreset
        stepping = ~resetting
        box = self.single_action_space
        inside = (actions >= self._low) & (actions <= self._high)  # NaN is not
        if not inside.all() and not (inside := inside.all(axis=1))[stepping].all():
            i = int(np.flatnonzero(stepping & ~inside)[0])
            raise ValueError(f"action {actions[i].tolist()!r} of environment {i} is not in the "
                             f"action space: phi_ref and theta_ref in [{box.low[0]:g}, "
                             f"{box.high[0]:g}] rad, U1 in [0, {box.high[2]:g}] N")
        reset_obs, reset_info = {}, {}
        for i in np.flatnonzero(resetting) if resetting.any() else ():
            reset_obs[i], reset_info[i] = self.envs[i].reset()
            batch.load(int(i))
        obs, rewards, terminated, truncated, ended = batch.step(actions, stepping)
        infos: dict[str, Any] = {"time": batch.t0 + batch.k * batch.h,
                                 "_time": np.ones(self.num_envs, dtype=bool)}
        for i, o in reset_obs.items():
            obs[i] = o
            rewards[i] = 0.0
            infos = self._add_info(infos, {"seed": reset_info[i]["seed"]}, int(i))
        for i, info in ended.items():
            infos = self._add_info(infos, info, i)
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        """Free every FMU instance (and the compiled engine's threads)."""
        if self.batch is not None:
            self.batch.close()
        for env in self.envs:
            env.close()
