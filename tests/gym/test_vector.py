"""TrackVectorEnv: its sub-environments equal as many single environments
stepped alone, across next-step autoresets; its spaces and its refusals."""
from __future__ import annotations

import os

import numpy as np
import pytest

from cosim.gym import TrackEnv
from cosim.gym.vector import TrackVectorEnv


def test_the_vector_env_equals_n_single_envs_across_autoresets(short_cfg, fmu_path):
    cfg = short_cfg.with_values({"simulation.stop_time": 0.05})  # 50 steps an episode
    kwargs = dict(config=cfg, scenario="disturbed", preset="pd", fmu_path=fmu_path)
    n = 3
    venv = TrackVectorEnv(n, **kwargs)
    singles = [TrackEnv(**kwargs) for _ in range(n)]
    rng = np.random.default_rng(0)
    actions = np.array([0.0, 0.0, 14.7]) + rng.uniform(-0.02, 0.02, (120, n, 3))
    obs, infos = venv.reset(seed=10)
    assert obs.shape == (n, 21) and list(infos["seed"]) == [10, 11, 12]
    expected = [env.reset(seed=10 + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs, expected)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for a in actions:
        obs, rewards, terminated, truncated, _ = venv.step(a)
        for i, env in enumerate(singles):
            if done[i]:  # next-step autoreset: the action is ignored
                o, r, te, tr = env.reset()[0], 0.0, False, False
                resets += 1
            else:
                o, r, te, tr, _ = env.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert (rewards[i], terminated[i], truncated[i]) == (r, te, tr)
            done[i] = te or tr
    assert resets == 2 * n
    venv.close()
    for env in singles:
        env.close()


def test_the_vector_envs_spaces_and_refusals(short_cfg, fmu_path):
    venv = TrackVectorEnv(2, config=short_cfg, preset="pd", fmu_path=fmu_path)
    assert venv.action_space.shape == (2, 3) and venv.observation_space.shape == (2, 21)
    assert venv.metadata["autoreset_mode"].value == "NextStep"
    venv.reset(seed=[1, None])
    with pytest.raises(ValueError, match=r"actions of shape \(3,\), expected \(2, 3\)"):
        venv.step(np.zeros(3))
    with pytest.raises(ValueError, match="reset: 1 seeds for 2 environments"):
        venv.reset(seed=[1])
    venv.close()
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1, got 0"):
        TrackVectorEnv(0)


def test_the_compiled_vector_env_equals_the_python_one(short_cfg, fmu_path, monkeypatch):
    """One compiled call for every instance (wind, noise: constants per
    instance; two instances a thread where the machine has two cores),
    across autoresets and divergences, against the loop over the single
    environments: observations, rewards, flags and infos bit for bit."""
    from cosim.gym import batch
    monkeypatch.setattr(batch, "MIN_PER_THREAD", 2)
    cfg = short_cfg.with_values({"simulation.stop_time": 0.05,
                                 "simulation.controller_period": 2,  # blocks at a rate
                                 "simulation.max_position_error": 0.01,
                                 "trajectory.kind": "hover",
                                 "trajectory.hover.position": [0.01, 0.01, 0.01]})
    kwargs = dict(config=cfg, scenario="realistic", preset="pd", fmu_path=fmu_path)
    n = 4
    envs = {e: TrackVectorEnv(n, engine=e, **kwargs) for e in ("python", "compiled")}
    assert len(envs["compiled"].batch.ranges) == min(2, os.cpu_count())
    rng = np.random.default_rng(1)
    actions = np.array([0.0, 0.0, 14.7]) + rng.uniform(-0.05, 0.05, (130, n, 3))
    actions[:, 3, 2] = 50.0  # the fourth climbs away: it diverges, again after each reset
    out = {e: [venv.reset(seed=7)] + [venv.step(a) for a in actions] for e, venv in envs.items()}
    ends = np.zeros((2, n), dtype=int)  # terminated, truncated per environment
    for p, c in zip(out["python"], out["compiled"]):
        for x, y in zip(p, c):
            if isinstance(x, dict):
                assert x.keys() == y.keys()
                for key in x:
                    np.testing.assert_array_equal(x[key], y[key], err_msg=key)
            else:
                np.testing.assert_array_equal(np.asarray(x).view(np.uint8),
                                              np.asarray(y).view(np.uint8))
        if len(p) == 5:
            ends += np.array([p[2], p[3]])
            if p[2][3]:
                assert "|z_ref - z|" in p[4]["divergence"][3]
    assert ends.tolist() == [[0, 0, 0, 5], [5, 5, 5, 0]]
    for venv in envs.values():
        venv.close()


def test_a_range_thread_runs_its_loop_each_time_and_hands_back_its_error():
    """The compiled batch's other threads: a run per start, on its own
    thread, what it raised raised by the wait, and it runs again after."""
    import threading

    from cosim.gym.batch import RangeThread
    seen, fail = [], [False]

    def loop(lo, hi, fail):
        if fail[0]:
            raise RuntimeError("the loop failed")
        seen.append((lo, hi, threading.current_thread().name))

    w = RangeThread(loop, 3, 7, (fail,))
    for _ in range(2):
        w.start()
        w.wait()
    fail[0] = True
    w.start()
    with pytest.raises(RuntimeError, match="the loop failed"):
        w.wait()
    fail[0] = False
    w.start()
    w.wait()
    assert seen == [(3, 7, "quadcosim-range-3-7")] * 3
    w.close()
    w.close()
    assert not w._thread.is_alive()
