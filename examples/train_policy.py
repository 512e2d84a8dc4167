"""Train a tracking policy on ``quadcosim/Track-v0`` with PPO and compare it with ``fuzzy``.

Needs the optional extra ``rl`` (``pip install .[rl]``: stable-baselines3,
which brings torch). PPO trains a 64-64 tanh network through
:class:`cosim.gym.wrappers.TanhAction` on ``--envs`` environments, on the
reward ``exp(r)`` of the environment's reward ``r`` (in (0, 1]: a step
survived is worth more than a divergence) and observations normalised by
``VecNormalize``, whose mean and spread are folded into the first layer on
export. The actor is first fitted to the fuzzy preset's actions
(``--demonstrations`` episodes; that clone is saved beside ``--out`` as
``<out>.clone.npz``), then PPO trains on. The actor's mean is saved as a policy file
(``controllers.policy.MLPPolicy``'s ``.npz``, a ``[presets.<name>] policy``
of a configuration) and run by the policy block beside the fuzzy preset's
own outer loop on the same scenario and seed, each episode's position RMSE
printed::

    python examples/train_policy.py --steps 2000000 --out configs/policies/ppo_spiral.npz

docs/gym.md gives the measured result of that command.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=200_000, help="PPO's environment steps")
    p.add_argument("--scenario", default="ideal")
    p.add_argument("--stop-time", type=float, default=10.0, help="an episode's horizon (s)")
    p.add_argument("--controller-period", type=int, default=10,
                   help="communication steps per environment step (10: 100 Hz)")
    p.add_argument("--envs", type=int, default=8, help="environments stepped together")
    p.add_argument("--n-steps", type=int, default=512, help="PPO's rollout length per env")
    p.add_argument("--threads", type=int, default=1, help="torch's threads")
    p.add_argument("--lr", type=float, default=1e-4, help="PPO's learning rate")
    p.add_argument("--demonstrations", type=int, default=20,
                   help="episodes of fuzzy's actions the actor is first fitted to (0: none)")
    p.add_argument("--clone-iterations", type=int, default=3000,
                   help="minibatches of 512 of that fit")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("build/policy.npz"))
    return p.parse_args(argv)


def export(model, normalize, box, path: Path) -> None:
    """The actor's mean (policy_net, action_net) with the observation's
    normalisation ``(x - mean) / sqrt(var + eps)`` folded into the first
    layer, and the set points' box, as a policy file."""
    net = model.policy.mlp_extractor.policy_net
    linear = [m for m in net if hasattr(m, "weight")] + [model.policy.action_net]
    arrays = {}
    for i, layer in enumerate(linear):
        arrays[f"W{i}"] = layer.weight.detach().cpu().numpy().astype(np.float64)
        arrays[f"b{i}"] = layer.bias.detach().cpu().numpy().astype(np.float64)
    scale = 1.0 / np.sqrt(normalize.obs_rms.var + normalize.epsilon)
    arrays["b0"] = arrays["b0"] - arrays["W0"] @ (normalize.obs_rms.mean * scale)
    arrays["W0"] = arrays["W0"] * scale[None, :]
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, low=box.low, high=box.high, **arrays)


def demonstrations(env, episodes: int, noise: float, seed: int):
    """Observations and the fuzzy preset's actions on them (``PresetPolicy``),
    the environment driven by those actions with Gaussian noise (``noise``
    times the half-width of the box) so that the states stray from fuzzy's."""
    from cosim.gym.preset_policy import PresetPolicy
    fuzzy = PresetPolicy(env)
    box = env.action_space
    rng = np.random.default_rng(seed)
    xs, ys = [], []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        fuzzy.reset()
        done = False
        while not done:
            a = fuzzy(obs)
            xs.append(obs)
            ys.append(a)
            a = np.clip(a + rng.normal(0, noise, 3) * (box.high - box.low) / 2, box.low, box.high)
            obs, _, terminated, truncated, _ = env.step(a)
            done = terminated or truncated
    return np.array(xs), np.array(ys)


def clone(model, normalize, box, xs, ys, iterations: int, seed: int) -> float:
    """Fit the actor's mean to the demonstrations (the raw action ``u`` whose
    ``mid + half * tanh(u)`` is the demonstrated one); the observations'
    normalisation fixed at the demonstrations' mean and variance. Returns
    the last mean squared error (of ``u``)."""
    import torch
    normalize.obs_rms.mean = xs.mean(axis=0)
    normalize.obs_rms.var = xs.var(axis=0)
    normalize.training = False  # the statistics stay those the clone was fitted with
    mid, half = (box.high + box.low) / 2, (box.high - box.low) / 2
    u = np.arctanh(np.clip((ys - mid) / half, -0.995, 0.995))
    x = torch.as_tensor(normalize.normalize_obs(xs), dtype=torch.float32)
    y = torch.as_tensor(u, dtype=torch.float32)
    pol = model.policy
    params = list(pol.mlp_extractor.policy_net.parameters()) + list(pol.action_net.parameters())
    opt = torch.optim.Adam(params, lr=1e-3)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(iterations):
        idx = torch.randint(0, len(x), (512,), generator=gen)
        loss = torch.mean((pol.action_net(pol.mlp_extractor.policy_net(x[idx])) - y[idx]) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return loss.item()


def episode_rmse(env, act, seed: int) -> list[float]:
    """The RMSE (m) of x, y, z over one episode with the policy ``act(obs)``."""
    obs, _ = env.reset(seed=seed)
    errors = [obs[:3]]
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(act(obs))
        errors.append(obs[:3])
        done = terminated or truncated
    return [math.sqrt(v) for v in np.mean(np.square(errors), axis=0)]


def main(argv=None) -> dict[str, list[float]]:
    args = parse(argv)
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from controllers.policy import load_policy
    from cosim import load_config
    from cosim.gym import TrackEnv
    from cosim.gym.preset_policy import PresetPolicy
    from cosim.gym.wrappers import TanhAction

    torch.set_num_threads(args.threads)
    cfg = load_config(None).with_values({
        "simulation.stop_time": args.stop_time,
        "simulation.controller_period": args.controller_period})

    def make():
        env = TanhAction(TrackEnv(cfg, scenario=args.scenario, preset="fuzzy"))
        return gym.wrappers.TransformReward(env, math.exp)

    venv = VecNormalize(DummyVecEnv([make] * args.envs), norm_reward=False, clip_obs=1e9)
    model = PPO("MlpPolicy", venv, n_steps=args.n_steps,
                batch_size=min(512, args.n_steps * args.envs), n_epochs=5,
                learning_rate=args.lr, clip_range=0.1, seed=args.seed, verbose=0,
                policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]},
                               "activation_fn": torch.nn.Tanh, "log_std_init": -2.0})
    base = TrackEnv(cfg, scenario=args.scenario, preset="fuzzy")
    if args.demonstrations:
        xs, ys = demonstrations(base, args.demonstrations, 0.1, args.seed + 1000)
        mse = clone(model, venv, base.action_space, xs, ys, args.clone_iterations, args.seed)
        print(f"cloned fuzzy on {len(xs)} steps: mean squared error {mse:.3g}")
        export(model, venv, base.action_space, args.out.with_suffix(".clone.npz"))
    model.learn(total_timesteps=args.steps)
    export(model, venv, base.action_space, args.out)
    venv.close()
    policy = load_policy(args.out)
    learned = episode_rmse(base, policy.act, args.seed)
    fuzzy = PresetPolicy(base)  # the fuzzy preset's own outer loop
    fuzzy.reset()
    reference = episode_rmse(base, fuzzy, args.seed)
    base.close()
    for name, rmse in (("learned (not from the paper)", learned), ("fuzzy", reference)):
        print(f"{name:30s} RMSE x {rmse[0]:.4f} m  y {rmse[1]:.4f} m  z {rmse[2]:.4f} m")
    return {"learned": learned, "fuzzy": reference}


if __name__ == "__main__":
    main()
