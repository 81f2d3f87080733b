"""Per-environment RL settings: env kwargs, observation/reward normalisation and
PPO/SAC hyperparameters, as typed dataclasses.

``config_for(env_id)`` returns the entry for a known id, or ``DEFAULT`` for any
other registered gait_envs environment; anything else raises ``ValueError``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

import gait_envs  # noqa: F401  (registers the environments)

ALGORITHMS = ("ppo", "sac")


@dataclass(frozen=True)
class PPOConfig:
    """stable-baselines3 PPO settings (rl-zoo3 MuJoCo defaults unless noted)."""

    learning_rate: float = 3e-4
    rollout_steps: int = 2048  # env steps per rollout, all env copies together
    batch_size: int = 256  # rl-zoo: 64; 256 cuts PPO wall time by 25-40 % (benchmarks/rl_throughput.py)
    n_epochs: int = 10
    gamma: float = 0.99  # 0.99 per 25 ms step: a ~2.5 s horizon, about one 20 m sprint
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    net_arch: tuple[int, ...] = (64, 64)
    log_std_init: float = -0.5  # initial action std 0.6 of the [-1, 1] range: fewer blow-ups than std 1

    def kwargs(self, n_envs: int) -> dict[str, Any]:
        kw = dataclasses.asdict(self)
        kw["n_steps"] = max(kw.pop("rollout_steps") // n_envs, 1)
        net_arch, log_std = list(kw.pop("net_arch")), kw.pop("log_std_init")
        kw["policy_kwargs"] = {"net_arch": {"pi": net_arch, "vf": net_arch}, "log_std_init": log_std}
        return kw


@dataclass(frozen=True)
class SACConfig:
    """stable-baselines3 SAC settings (rl-zoo3 MuJoCo defaults unless noted)."""

    learning_rate: float = 3e-4
    buffer_size: int = 300_000  # transitions; holds the whole of a CPU-affordable run
    learning_starts: int = 5_000  # random-action steps before the first update
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = 1
    # rl-zoo: (256, 256), ~16x the multiply-adds per update; on this shared CPU that ran
    # < 50 k steps in 35 min.  (64, 64) is PPO's size, and the 20-D sprint state is small.
    net_arch: tuple[int, ...] = (64, 64)

    def kwargs(self, n_envs: int) -> dict[str, Any]:
        kw = dataclasses.asdict(self)
        kw["policy_kwargs"] = {"net_arch": list(kw.pop("net_arch"))}
        return kw


@dataclass(frozen=True)
class EnvConfig:
    """How to train and evaluate on one environment.

    ``env_kwargs`` go to ``gymnasium.make`` for training and evaluation alike.
    ``metric`` picks what evaluation reports: ``"finish_time"`` for fixed-distance
    tasks (info carries ``finish_time``), ``"speed"`` for the rest.
    """

    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    normalize_obs: bool = True  # VecNormalize running mean/std of observations
    normalize_reward: bool = True  # VecNormalize scaling of rewards by the return's std
    metric: str = "speed"
    eval_freq: int = 50_000  # env steps between evaluations during training
    eval_episodes: int = 5
    checkpoint_freq: int = 50_000  # env steps between checkpoints
    ppo: PPOConfig = field(default_factory=PPOConfig)
    sac: SACConfig = field(default_factory=SACConfig)

    def algo(self, name: str) -> PPOConfig | SACConfig:
        check_algorithm(name)
        return getattr(self, name)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# Sprint20m-v0 reward (env kwargs; the env's defaults are left alone).  With the
# default time cost of 1/s, standing still for the 15 s limit (-15) is worse than
# falling at once (-10); with a fall penalty of 10 m-equivalents, any attempt that
# falls before 10 m scores below standing.  PPO probes of 50 k steps learned to
# stand in both cases (docs/model-notes.md, "RL agents").  Here the return is the
# trunk-COM distance run minus a fall penalty worth 1 m, so moving forward pays
# from the first metre; the discount (gamma 0.99 per 25 ms) still rewards covering
# it sooner, and finishing ends the episode with nothing lost.  A small reset
# noise makes evaluation a finish-time distribution instead of one repeated episode.
SPRINT_ENV_KWARGS: dict[str, Any] = {
    "time_cost": 0.0,  # 1/s
    "fall_penalty": 1.0,  # per fall, in units of forward reward (1 = 1 m)
    "forward_reward_weight": 1.0,  # 1/m
    "ctrl_cost_weight": 0.01,
    "reset_noise_scale": 0.01,  # rad
}

# MaxSpeed-v0 (16 muscles, 10 ms control): the same reasoning as the sprint, over
# its 5 s limit; a fall costs 1 m of progress instead of 10.
MAX_SPEED_ENV_KWARGS: dict[str, Any] = {
    "fall_penalty": 1.0,  # per fall, in metres of forward reward
    "reset_noise_scale": 0.01,  # rad
}

# Walk-v0 keeps its reward (speed tracking, effort, alive bonus 1/s, fall 10):
# the alive bonus already makes standing better than falling.
WALK_ENV_KWARGS: dict[str, Any] = {
    "reset_noise_scale": 0.01,  # rad
}

MUSCULO_EVAL = {"eval_freq": 20_000, "eval_episodes": 3}  # episodes of 500-1000 steps at ~200-500 steps/s

CONFIGS: dict[str, EnvConfig] = {
    "Sprint20m-v0": EnvConfig(env_id="Sprint20m-v0", env_kwargs=SPRINT_ENV_KWARGS, metric="finish_time"),
    "MaxSpeed-v0": EnvConfig(env_id="MaxSpeed-v0", env_kwargs=MAX_SPEED_ENV_KWARGS, **MUSCULO_EVAL),
    "Walk-v0": EnvConfig(env_id="Walk-v0", env_kwargs=WALK_ENV_KWARGS, **MUSCULO_EVAL),
}

DEFAULT = EnvConfig(env_id="")


def check_algorithm(name: str) -> str:
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; choose one of {', '.join(ALGORITHMS)}")
    return name


def config_for(env_id: str) -> EnvConfig:
    """The config of ``env_id``: its own entry, else ``DEFAULT`` for a gait_envs id."""
    if env_id in CONFIGS:
        return CONFIGS[env_id]
    spec = gym.registry.get(env_id)
    entry = spec.entry_point if spec is not None else None
    if not isinstance(entry, str) or not entry.startswith("gait_envs."):
        known = sorted(k for k, s in gym.registry.items() if isinstance(s.entry_point, str)
                       and s.entry_point.startswith("gait_envs."))
        raise ValueError(f"unknown environment id {env_id!r}; gait_envs registers {', '.join(known)}")
    return dataclasses.replace(DEFAULT, env_id=env_id)
