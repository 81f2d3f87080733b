"""Environments for training and deterministic episodes of a trained policy.

Training runs on a ``DummyVecEnv`` (one process: on 2 cores a second env process
is slower) wrapped in ``VecNormalize`` where the config asks for it.  Evaluation
runs plain Gymnasium envs and normalises observations with the training
statistics, so its returns are in the env's own units.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

from gait_envs.agents.config import EnvConfig

EVAL_SEED_OFFSET = 1_000_000  # evaluation episodes use seeds apart from training's


def make_vec_env(cfg: EnvConfig, *, n_envs: int, seed: int, gamma: float, subproc: bool = False,
                 vecnormalize_path: Path | None = None) -> VecEnv:
    """Monitored copies of ``cfg.env_id``, seeded ``seed + i``, normalised per ``cfg``."""
    def factory(i: int):
        def make():
            env = Monitor(gym.make(cfg.env_id, **cfg.env_kwargs))
            env.reset(seed=seed + i)
            return env
        return make

    cls = SubprocVecEnv if subproc and n_envs > 1 else DummyVecEnv
    venv = cls([factory(i) for i in range(n_envs)])
    venv.seed(seed)
    if vecnormalize_path is not None:
        return VecNormalize.load(str(vecnormalize_path), venv)
    if cfg.normalize_obs or cfg.normalize_reward:
        return VecNormalize(venv, norm_obs=cfg.normalize_obs, norm_reward=cfg.normalize_reward, gamma=gamma)
    return venv


@dataclass
class Episode:
    """One deterministic episode: totals, and the node trajectory when recorded."""

    seed: int
    env_return: float
    reward_terms: dict[str, float]
    env_steps: int
    duration: float  # s of simulated time
    distance_covered: float  # m, root (qpos[0]) displacement
    fell: bool
    finished: bool
    finish_time: float | None
    average_speed: float | None = None  # m/s, the env's own info["average_speed"] where it reports one
    trajectory: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    frames: list[np.ndarray] = field(default_factory=list, repr=False)

    @property
    def mean_speed(self) -> float:
        if self.average_speed is not None:
            return self.average_speed
        return self.distance_covered / self.duration if self.duration > 0 else 0.0

    def summary(self) -> dict:
        return {"seed": self.seed, "return": self.env_return, "reward_terms": self.reward_terms,
                "env_steps": self.env_steps, "duration": self.duration, "distance_covered": self.distance_covered,
                "mean_speed": self.mean_speed, "fell": self.fell, "finished": self.finished,
                "finish_time": self.finish_time}


def run_episode(model, env: gym.Env, *, seed: int, obs_normalizer: VecNormalize | None = None,
                record: bool = False, render: bool = False) -> Episode:
    """Runs the deterministic policy for one episode of ``env`` (reset with ``seed``)."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    data = base.data
    rows_q, rows_v, rows_a, rows_t, rows_u = [data.qpos.copy()], [data.qvel.copy()], [data.act.copy()], [data.time], []
    x0 = float(data.qpos[0])
    frames = [env.render()] if render else []
    terms: dict[str, float] = {}
    total, n = 0.0, 0
    while True:
        policy_obs = obs_normalizer.normalize_obs(obs) if obs_normalizer is not None else obs
        action, _ = model.predict(policy_obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        n += 1
        for k, v in info.get("reward_terms", {}).items():
            terms[k] = terms.get(k, 0.0) + float(v)
        if record:
            rows_u.append(data.ctrl.copy())
            rows_q.append(data.qpos.copy())
            rows_v.append(data.qvel.copy())
            rows_a.append(data.act.copy())
            rows_t.append(data.time)
        if render:
            frames.append(env.render())
        if terminated or truncated:
            break
    qpos_end = data.qpos[0]
    distance = float(qpos_end - x0) if np.isfinite(qpos_end) else float(info.get("trunk_com_x", 0.0))
    trajectory = {}
    if record:
        trajectory = {"t": np.array(rows_t), "qpos": np.array(rows_q), "qvel": np.array(rows_v),
                      "act": np.array(rows_a), "ctrl": np.array(rows_u),
                      "timestep": np.full(len(rows_u), base.model.opt.timestep)}
    finish = info.get("finish_time")
    return Episode(seed=seed, env_return=total, reward_terms=terms, env_steps=n, duration=float(data.time),
                   distance_covered=distance, fell=bool(info.get("fell", False)),
                   finished=bool(info.get("finished", False)),
                   finish_time=None if finish is None else float(finish), trajectory=trajectory, frames=frames,
                   average_speed=float(info["average_speed"]) if "average_speed" in info else None)


def summarize(episodes: list[Episode], metric: str) -> dict:
    """Distribution over episodes: finish times and fraction finishing, or speeds and costs."""
    out: dict = {"episodes": len(episodes),
                 "mean_return": float(np.mean([e.env_return for e in episodes])),
                 "fell_fraction": float(np.mean([e.fell for e in episodes])),
                 "mean_distance_covered": float(np.mean([e.distance_covered for e in episodes])),
                 "mean_speed": float(np.mean([e.mean_speed for e in episodes])),
                 "eval_env_steps": int(sum(e.env_steps for e in episodes))}
    if metric == "finish_time":
        times = np.array([e.finish_time for e in episodes if e.finish_time is not None], dtype=float)
        out["finish_fraction"] = len(times) / len(episodes)
        out["finish_time"] = ({"mean": times.mean(), "std": times.std(), "min": times.min(),
                               "median": float(np.median(times)), "max": times.max()} if len(times) else None)
    else:
        keys = sorted({k for e in episodes for k in e.reward_terms})
        out["mean_reward_terms"] = {k: float(np.mean([e.reward_terms.get(k, 0.0) for e in episodes])) for k in keys}
        out["mean_duration"] = float(np.mean([e.duration for e in episodes]))
    return out
