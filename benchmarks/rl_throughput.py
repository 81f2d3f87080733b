"""PPO/SAC training throughput on Sprint20m-v0 for a few settings, as ratios of
wall time against the rl-zoo PPO setting (1 env, 2048-step rollouts, minibatch
64) run in the same process.

    python benchmarks/rl_throughput.py [--steps 8192]

Settings compared: the minibatch size, the number of env copies in one process
(DummyVecEnv batches the policy's forward passes) and SAC's cost per env step.
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import torch
from stable_baselines3 import PPO, SAC

from gait_envs.agents.config import config_for
from gait_envs.agents.rollout import make_vec_env

PPO_SETTINGS = [  # (env copies, minibatch)
    (1, 64),  # baseline: rl-zoo MuJoCo PPO
    (1, 256),
    (4, 64),
    (4, 256),  # what results/rl used
    (8, 256),
]


def timed_ppo(n_envs: int, batch_size: int, steps: int) -> float:
    cfg = config_for("Sprint20m-v0")
    ppo = dataclasses.replace(cfg.ppo, batch_size=batch_size)
    venv = make_vec_env(cfg, n_envs=n_envs, seed=0, gamma=ppo.gamma)
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", **ppo.kwargs(n_envs))
    start = time.perf_counter()
    model.learn(steps)
    return time.perf_counter() - start


def timed_sac(steps: int) -> float:
    cfg = config_for("Sprint20m-v0")
    sac = dataclasses.replace(cfg.sac, learning_starts=steps // 4)
    venv = make_vec_env(cfg, n_envs=1, seed=0, gamma=sac.gamma)
    model = SAC("MlpPolicy", venv, seed=0, device="cpu", **sac.kwargs(1))
    start = time.perf_counter()
    model.learn(steps)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8192, help="env steps per setting")
    args = parser.parse_args()
    torch.set_num_threads(1)
    base = timed_ppo(*PPO_SETTINGS[0], args.steps)
    print(f"baseline PPO 1 env, minibatch 64: {args.steps / base:.0f} env steps/s")
    for n_envs, batch in PPO_SETTINGS[1:]:
        t = timed_ppo(n_envs, batch, args.steps)
        print(f"PPO {n_envs} env(s), minibatch {batch}: wall-time ratio {t / base:.2f}")
    t = timed_sac(args.steps // 4)
    print(f"SAC (1 update of 256 per step, 3/4 of steps updating): wall-time ratio per env step "
          f"{(t / (args.steps // 4)) / (base / args.steps):.2f}")


if __name__ == "__main__":
    main()
