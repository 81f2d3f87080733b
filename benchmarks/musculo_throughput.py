"""Throughput of the musculoskeletal biped: raw mj_step and env steps per second.

Baseline in the same process: mj_step of the same model with its muscles switched
to MuJoCo's parameterless defaults is not comparable, so the baseline is the SLIP
biped's raw mj_step; ratios are printed against it.

    python benchmarks/musculo_throughput.py
"""
from __future__ import annotations

import time

import gymnasium as gym
import mujoco
import numpy as np

import gait_envs  # noqa: F401  (registers the environments)
from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.models.musculo import MUSCULO_BIPED, set_contact_points, standing_state

SECONDS = 2.0  # wall time per measurement


def raw_steps_per_second(model: mujoco.MjModel, act: np.ndarray | None = None) -> float:
    data = mujoco.MjData(model)
    if act is not None:
        qpos, qvel, act = act
        data.qpos[:], data.qvel[:], data.act[:], data.ctrl[:] = qpos, qvel, act, 0.05
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < SECONDS:
        mujoco.mj_step(model, data, nstep=100)
        n += 100
    return n / (time.perf_counter() - start)


def env_steps_per_second(env_id: str) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < SECONDS:
        _, _, terminated, truncated, _ = env.step(action)
        n += 1
        if terminated or truncated:
            env.reset()
    return n / (time.perf_counter() - start)


def main() -> None:
    baseline = raw_steps_per_second(load_model(SLIP_BIPED))
    print(f"SLIP biped raw mj_step (baseline): {baseline:,.0f} steps/s")
    for variant in ("walk", "sprint"):
        model = load_model(MUSCULO_BIPED)
        set_contact_points(model, variant)
        rate = raw_steps_per_second(model, standing_state(model, 0.05))
        print(f"musculo biped ({variant} contact) raw mj_step: {rate:,.0f} steps/s "
              f"({rate / baseline:.2f} x baseline; {rate * model.opt.timestep:.1f} x real time)")
    for env_id in ("MaxSpeed-v0", "Walk-v0"):
        rate = env_steps_per_second(env_id)
        print(f"{env_id} env.step (10 ms control period): {rate:,.0f} steps/s ({rate * 0.01:.1f} x real time)")


if __name__ == "__main__":
    main()
