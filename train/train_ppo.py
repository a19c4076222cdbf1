"""Train a Stable-Baselines3 PPO policy on a platoon environment and compare it with the
paper's adaptive law on the same evaluation episodes.

One policy drives every follower (``platoon_env/CarPlatoon-v0``: flat Box of all followers'
observations, one action per follower) or the single learning follower of the
``...SingleFollower-v0`` ids. Environments run in subprocesses (``SubprocVecEnv``), so the
vehicle dynamics of ``--n-envs`` platoons spread over the cores.

    .venv/bin/python train/train_ppo.py --env-id platoon_env/CarPlatoon-v0 --timesteps 200000

Writes ``OUT/model.zip`` and ``OUT/evaluation.json``: mean return and max |spacing error| of
the trained policy and of the adaptive-law baseline over ``--eval-episodes`` seeded episodes.
Needs the ``train`` (or ``dev``) extra.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def evaluate(env_id: str, act, episodes: int, seed: int, env_kwargs: dict) -> dict:
    """Mean return and the worst |spacing error| [m] of ``act(obs, env) -> action`` over seeded episodes."""
    import gymnasium as gym

    import platoon_env  # noqa: F401  (registers the ids)

    returns, worst = [], []
    env = gym.make(env_id, **env_kwargs)
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k)
        total, w, done = 0.0, 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(act(obs, env))
            total += float(reward)
            w = max(w, float(np.max(np.abs(info["spacing_error_m"]))))
            done = terminated or truncated
        returns.append(total)
        worst.append(w)
    env.close()
    return {"mean_return": float(np.mean(returns)), "max_abs_spacing_error_m": worst}


def adaptive_law_action(obs, env):
    """The env's built-in adaptive-law demand for the learning followers, as a normalised action."""
    return env.unwrapped.baseline_action()


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env-id", default="platoon_env/CarPlatoon-v0")
    ap.add_argument("--timesteps", type=int, default=200_000, help="environment steps to train on")
    ap.add_argument("--n-envs", type=int, default=2, help="platoons in parallel (subprocesses)")
    ap.add_argument("--episode-length", type=float, default=60.0, help="episode length [s] of simulated time")
    ap.add_argument("--eval-episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/ppo")
    ap.add_argument("--dummy-vec", action="store_true", help="run the envs in this process (DummyVecEnv)")
    args = ap.parse_args(argv)

    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    import platoon_env  # noqa: F401

    env_kwargs = {"episode_length_s": args.episode_length}
    # "module:id" makes gymnasium import platoon_env (which registers the ids) in each subprocess
    make_id = args.env_id if ":" in args.env_id else f"platoon_env:{args.env_id}"
    vec_cls = DummyVecEnv if args.dummy_vec or args.n_envs == 1 else SubprocVecEnv
    venv = make_vec_env(make_id, n_envs=args.n_envs, seed=args.seed, vec_env_cls=vec_cls, env_kwargs=env_kwargs)
    # short rollouts for small smoke runs; 2048 steps per env otherwise
    n_steps = max(16, min(2048, args.timesteps // args.n_envs))
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=min(64, n_steps * args.n_envs), seed=args.seed,
                verbose=0, device="cpu")
    model.learn(total_timesteps=args.timesteps)
    venv.close()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")

    def ppo_action(obs, env):
        return model.predict(obs, deterministic=True)[0]

    result = {
        "env_id": args.env_id,
        "timesteps": args.timesteps,
        "ppo": evaluate(args.env_id, ppo_action, args.eval_episodes, 10_000 + args.seed, env_kwargs),
        "adaptive_law": evaluate(args.env_id, adaptive_law_action, args.eval_episodes, 10_000 + args.seed,
                                 env_kwargs),
    }
    (out / "evaluation.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
