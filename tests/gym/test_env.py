"""TrackEnv: Gymnasium's own checker, the spaces, reproducible resets, the
termination on the project's divergence criterion, the horizon, and a
preset's own actions reproducing its recorded run bit for bit."""
from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from cosim import simulate
from cosim.gym import ENV_IDS, TrackEnv
from cosim.gym.preset_policy import PresetPolicy
from cosim.metrics import divergence


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


@pytest.fixture(scope="module")
def env(short_cfg, fmu_path):
    e = TrackEnv(short_cfg, preset="pd", fmu_path=fmu_path)
    yield e
    e.close()


def test_check_env_passes_on_every_registered_environment(short_cfg, fmu_path):
    for env_id in ENV_IDS:
        e = gymnasium.make(env_id, config=short_cfg, preset="pd", fmu_path=fmu_path)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # any warning but these two fails the test
            warnings.filterwarnings("ignore", message=".*symmetric and normalized")
            warnings.filterwarnings("ignore", message=".*Box observation space m")
            check_env(e.unwrapped)
        e.close()


@pytest.mark.parametrize("preset, scenario", [("pd", "ideal"), ("fuzzy", "disturbed")])
def test_a_presets_own_actions_reproduce_its_recorded_run_bit_for_bit(short_cfg, fmu_path,
                                                                     preset, scenario):
    cfg = short_cfg.with_values({"simulation.seed": 5})
    run = simulate(cfg, preset, scenario, fmu_path=fmu_path, engine="python")
    e = TrackEnv(cfg, scenario=scenario, preset=preset, fmu_path=fmu_path, record=True)
    policy = PresetPolicy(e)
    obs, _ = e.reset(seed=5)
    policy.reset()
    truncated = False
    while not truncated:
        obs, _, terminated, truncated, _ = e.step(policy(obs))
        assert not terminated
    rows = e.rows
    e.close()
    assert len(rows) == len(run.time) - 1 == 300  # every row but the last
    common = [c for c in rows[0] if c in run]
    assert {"x", "phi", "Omega1", "U1_cmd", "phi_ref", "theta_ref", "x_ref"} <= set(common)
    for c in common:
        np.testing.assert_array_equal(bits([r[c] for r in rows]), bits(run[c][:-1]), err_msg=c)
    # the last observation from the run's last row
    k = len(run.time) - 1
    expected = [run[f"{a}_ref"][k] - run[a][k] for a in "xyz"] + [
        run[s][k] for s in ("vx", "vy", "vz", "phi", "theta", "psi", "phi_dot", "theta_dot",
                            "psi_dot")]
    np.testing.assert_array_equal(bits(obs[:12]), bits(expected))


def test_the_spaces_and_the_observation(env, short_cfg):
    assert env.action_space.shape == (3,) and env.observation_space.shape == (21,)
    assert list(env.action_space.high) == [math.pi / 2, math.pi / 2, 50.0]
    obs, info = env.reset(seed=0)
    assert info == {"time": 0.0, "seed": 0}
    # errors of the start point 0.01 m from the reference; the lookahead: the reference's
    # second-order extrapolation (a spiral: within r w^3 tau^3 / 6 of the trajectory ahead)
    now = env.policy_diagram.diagram.blocks["trajectory"].step(0.0)
    ref, vel, acc = now[0:3], now[3:6], now[6:9]
    assert obs[15] == ref[0] + 0.2 * vel[0] + 0.5 * 0.2 * 0.2 * acc[0] - 0.01
    assert obs[17] == ref[2] + 0.2 * vel[2] + 0.5 * 0.2 * 0.2 * acc[2] - 0.01
    exact = env.policy_diagram.diagram.blocks["trajectory"].step(0.2)
    assert abs(obs[15] - (exact[0] - 0.01)) < 1e-3 and obs[15] != exact[0] - 0.01
    np.testing.assert_array_equal(obs[3:12], 0.01)


def test_resets_are_reproducible_and_a_seed_sets_the_disturbance(short_cfg, fmu_path):
    e = TrackEnv(short_cfg, scenario="disturbed", preset="pd", fmu_path=fmu_path)
    hover = np.array([0.0, 0.0, 14.0])

    def episode(seed):
        e.reset(seed=seed)
        return np.array([e.step(hover)[0] for _ in range(50)])

    a, b, c = episode(3), episode(3), episode(4)
    assert e.policy_diagram.diagram.blocks["disturbance"].seed == 4
    e.reset()  # a seed drawn from the generator seeded by 4
    drawn = e.run_seed
    e.reset(seed=4)
    e.reset()
    assert e.run_seed == drawn
    e.close()
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_divergence_terminates_with_the_projects_criterion(short_cfg, fmu_path):
    cfg = short_cfg.with_values({"simulation.max_position_error": 0.5})
    e = TrackEnv(cfg, preset="pd", fmu_path=fmu_path, record=True)
    e.reset(seed=0)
    n = 0
    while True:  # full thrust: the vehicle climbs away from the reference
        obs, reward, terminated, truncated, info = e.step([0.0, 0.0, 50.0])
        n += 1
        if terminated:
            break
    assert not truncated and "|z_ref - z|" in info["divergence"]
    assert reward < 0 and n < 300
    # the rows' own criterion finds the same first exceedance
    rows = {c: np.array([r[c] for r in e.rows] + [np.nan]) for c in ("z", "z_ref")}
    st = e.stepper
    rows["z"][-1], rows["z_ref"][-1] = st.value("plant", "z"), st.value("trajectory", "z_ref")

    class Rows(dict):
        data = rows["z"]
        time = np.arange(len(rows["z"])) * cfg.step
    div = divergence(Rows(rows), 0.5)
    assert div["message"] == info["divergence"]
    e.close()


def test_the_horizon_truncates_and_bad_actions_are_refused(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action \[0.0, 0.0, 60.0\] is not in the action space"):
        env.step([0.0, 0.0, 60.0])
    with pytest.raises(ValueError, match="not in the action space"):
        env.step([math.nan, 0.0, 10.0])
    steps = 0
    truncated = False
    while not truncated:
        _, _, terminated, truncated, info = env.step([0.0, 0.0, 14.715])
        steps += 1
    assert steps == 300 and not terminated and info["time"] == pytest.approx(0.3)
