"""benchmarks/gym: the vector environment against the plain Gymnasium env over
fmpy on two tiny sizes (structure only: no timing is asserted), the plain
env's own behaviour against the project's environment, and the suite's
targets and lines from such a report."""
from __future__ import annotations

import numpy as np

from benchmarks import suite
from benchmarks.gym import steps
from benchmarks.gym.plain_env import PlainTrackEnv
from cosim import load_config
from cosim.gym import TrackEnv


def test_the_figures_pair_each_size_with_the_plain_env(fmu_path, monkeypatch):
    monkeypatch.setattr(steps, "SIZES", (1, 2))
    report = steps.measure(4000, rounds=2, fmu_path=fmu_path)
    assert report["sizes"] == [1, 2] and report["plain"]["steps"] == 40
    for n in ("1", "2"):
        assert report[n]["calls"] == 40 and report[n]["steps_per_s"] > 0
        assert report[n]["ratio_to_plain"] > 0
    text = "\n".join(steps.lines(report))
    assert "plain Gymnasium env over fmpy" in text and "TrackVectorEnv N =    2" in text
    full = {**report, "steps": suite.GYM_STEPS, "1024": report["2"]}
    values = {t["target"]: t["value"] for t in suite._targets(
        {"work": {"stop_time": 30.0}, "peers": {}, "gym": full})}
    assert values == {"gym_steps_1024": report["2"]["steps_per_s"],
                      "gym_vs_plain": report["2"]["ratio_to_plain"]}
    assert suite._gym_lines({"gym": report}) == steps.lines(report)
    assert suite._gym_lines({}) == []


def test_the_plain_env_flies_like_the_projects_inner_loops(fmu_path):
    """The same hover set points over 0.3 s: the plain env's positions follow
    the project's environment's (its own inner loops, the same FMU) closely,
    and it ends at its horizon."""
    plain = PlainTrackEnv(fmu_path, stop_time=0.3)
    cfg = load_config(None).with_values({"simulation.stop_time": 0.3})
    env = TrackEnv(cfg, preset="fuzzy", fmu_path=fmu_path)
    a = np.array([0.05, -0.05, env.U1_hover + 1.0])
    p_obs, q_obs = plain.reset()[0], env.reset(seed=0)[0]
    for _ in range(2):  # a second episode resets the FMU instance
        truncated = False
        while not truncated:
            p_obs, _, term, truncated, _ = plain.step(a)
            q_obs, _, _, truncated_env, _ = env.step(a)
            assert not term and truncated == truncated_env
        np.testing.assert_allclose(p_obs[:12], q_obs[:12], atol=1e-3)
        p_obs, q_obs = plain.reset()[0], env.reset(seed=0)[0]
    plain.close()
    env.close()
