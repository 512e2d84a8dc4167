"""The vector environment's steps per second against a plain Gymnasium env over fmpy.

:func:`measure` times ``cosim.gym.vector.TrackVectorEnv`` (the compiled
engine; ``fuzzy``'s inner loops, the ``ideal`` scenario, the spiral, 1 ms
steps, ``controller_period = 1``: one environment step is one FMU step)
at ``N`` = 1, 64 and 1024 instances, and the peer a user would write,
:class:`benchmarks.gym.plain_env.PlainTrackEnv` (one FMU through fmpy,
the inner loops in Python), in the same run: ``rounds`` rounds, each
timing every contender once, so that the ratio of a round pairs two
figures measured under the same load; each figure is the median over the
rounds. The actions are the hover set points (``U1 = m g``), held; the
vector environment resets through its autoreset where an episode ends.
Environment steps per second count every sub-environment's step.
"""
from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

#: the vector environment's sizes
SIZES = (1, 64, 1024)


def _vector(n: int, fmu_path):
    from cosim import load_config
    from cosim.gym.vector import TrackVectorEnv
    cfg = load_config(None).with_values({"simulation.stop_time": 30.0})
    env = TrackVectorEnv(n, engine="compiled", config=cfg, preset="fuzzy", fmu_path=fmu_path)
    env.reset(seed=0)
    actions = np.tile([0.0, 0.0, env.envs[0].U1_hover], (n, 1))
    return env, actions


def _time_vector(env, actions, steps: int) -> float:
    start = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    return time.perf_counter() - start


def _time_plain(env, steps: int) -> float:
    from benchmarks.peers import equations as eq
    action = np.array([0.0, 0.0, eq.M * eq.G])
    env.reset()
    start = time.perf_counter()
    for _ in range(steps):
        if any(env.step(action)[2:4]):
            env.reset()
    return time.perf_counter() - start


def measure(steps: int, rounds: int = 3, fmu_path=None) -> dict[str, Any]:
    """Each contender a round: the vector environment ``steps // max(N, 100)``
    calls (at least 20: ``steps`` environment steps from N = 100 on), the
    plain environment ``steps // 100`` steps; the figures of the module
    docstring."""
    from benchmarks.gym.plain_env import PlainTrackEnv
    from fmu import build_fmu
    fmu_path = fmu_path or build_fmu()
    envs = {n: _vector(n, fmu_path) for n in SIZES}
    plain = PlainTrackEnv(fmu_path)
    calls = {n: max(20, steps // max(n, 100)) for n in SIZES}
    plain_steps = max(20, steps // 100)
    for n, (env, actions) in envs.items():  # warm-up
        _time_vector(env, actions, 5)
    _time_plain(plain, 5)
    walls: dict[str, list[float]] = {"plain": []}
    for n in SIZES:
        walls[str(n)] = []
    for _ in range(rounds):
        walls["plain"].append(plain_steps / _time_plain(plain, plain_steps))
        for n, (env, actions) in envs.items():
            walls[str(n)].append(n * calls[n] / _time_vector(env, actions, calls[n]))
    for env, _ in envs.values():
        env.close()
    plain.close()
    out: dict[str, Any] = {"steps": steps, "rounds": rounds, "sizes": list(SIZES),
                           "plain": {"steps": plain_steps,
                                     "steps_per_s": statistics.median(walls["plain"])}}
    for n in SIZES:
        key = str(n)
        out[key] = {"calls": calls[n], "steps_per_s": statistics.median(walls[key]),
                    "ratio_to_plain": statistics.median(
                        [a / b for a, b in zip(walls[key], walls["plain"])])}
    return out


def lines(g: dict[str, Any]) -> list[str]:
    """The figures (:func:`measure`'s report) as the table's lines."""
    out = ["", f"Gymnasium vector env (compiled, 1 ms steps, fuzzy's inner loops; median of "
               f"{g['rounds']} rounds), environment steps per second:",
           f"  plain Gymnasium env over fmpy (one FMU, Python inner loops): "
           f"{g['plain']['steps_per_s']:,.0f}"]
    for n in g["sizes"]:
        e = g[str(n)]
        out.append(f"  TrackVectorEnv N = {n:4d}: {e['steps_per_s']:,.0f} "
                   f"({e['ratio_to_plain']:,.1f} x the plain env)")
    return out


if __name__ == "__main__":  # python -m benchmarks.gym.steps
    print("\n".join(lines(measure(1_000_000))))
