"""``gait-train --env ID --algo {ppo,sac} --timesteps N --seed S --out DIR [--n-envs K] [--resume]``.

Trains a stable-baselines3 agent on a gait_envs environment with the settings of
``gait_envs.agents.config``.  The output folder holds:

- ``run.json``: env id, algorithm, seed, the full config, env steps and wall time;
- ``model.zip`` (+ ``vecnormalize.pkl``): the final policy and its observation statistics;
- ``learning_curve.json``: periodic deterministic evaluations (env steps, wall time, metrics);
- ``checkpoints/``: the latest checkpoint (policy, normaliser, SAC replay buffer), named by
  ``latest.json``, which ``--resume`` continues from;
- ``sb3/from_<steps>/``: SB3's training statistics per (re)start, ``progress.csv`` and,
  only when ``tensorboard`` is importable, TensorBoard event files.

Every file is written atomically; bad arguments raise before anything is created.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common import logger as sb3_logger
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

from gait_envs.agents.config import EnvConfig, check_algorithm, config_for
from gait_envs.agents.rollout import EVAL_SEED_OFFSET, make_vec_env, run_episode, summarize
from gait_envs.commandline import Parser, fail
from gait_envs.io import atomic_path, read_json, write_json

ALGO_CLASSES = {"ppo": PPO, "sac": SAC}
TORCH_THREADS = 1  # the machine's cores are shared; one BLAS thread is fastest for these small nets


def _save_atomic(path: Path, save) -> None:
    """``save(file_name)`` through ``gait_envs.io.atomic_path``."""
    with atomic_path(path) as tmp:
        save(str(tmp))


def save_agent(model, folder: Path, stem: str, *, replay_buffer: bool = False) -> None:
    """Writes ``stem.zip`` and (if normalised) ``stem_vecnormalize.pkl`` atomically."""
    _save_atomic(folder / f"{stem}.zip", model.save)
    venv = model.get_env()
    if isinstance(venv, VecNormalize):
        _save_atomic(folder / f"{stem}_vecnormalize.pkl", venv.save)
    if replay_buffer and hasattr(model, "save_replay_buffer"):
        _save_atomic(folder / f"{stem}_replay_buffer.pkl", model.save_replay_buffer)


def evaluate_policy(model, cfg: EnvConfig, episodes: int, seed: int, obs_normalizer=None) -> dict:
    """Deterministic evaluation on fresh envs (seeds ``seed + i``): summary of ``rollout.summarize``."""
    env = gym.make(cfg.env_id, **cfg.env_kwargs)
    try:
        runs = [run_episode(model, env, seed=seed + i, obs_normalizer=obs_normalizer) for i in range(episodes)]
    finally:
        env.close()
    return summarize(runs, cfg.metric)


class TrainingMonitor(BaseCallback):
    """Evaluates every ``eval_freq`` env steps (appending to ``learning_curve.json``,
    printing a progress line) and checkpoints every ``checkpoint_freq``."""

    def __init__(self, *, out: Path, cfg: EnvConfig, total: int, seed: int, wall_before: float,
                 curve: list[dict], save_replay: bool):
        super().__init__()
        self.out, self.cfg, self.total, self.seed = out, cfg, total, seed
        self.wall_before, self.curve, self.save_replay = wall_before, curve, save_replay
        self.start = time.monotonic()
        self.start_steps = 0
        self.next_eval = self.next_ckpt = 0

    def wall_time(self) -> float:
        return self.wall_before + time.monotonic() - self.start

    def _on_training_start(self) -> None:
        self.start_steps = self.num_timesteps
        self.next_eval = (self.num_timesteps // self.cfg.eval_freq + 1) * self.cfg.eval_freq
        self.next_ckpt = (self.num_timesteps // self.cfg.checkpoint_freq + 1) * self.cfg.checkpoint_freq

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_eval:
            self.evaluate()
            self.next_eval += self.cfg.eval_freq
        if self.num_timesteps >= self.next_ckpt:
            self.checkpoint()
            self.next_ckpt += self.cfg.checkpoint_freq
        return True

    def evaluate(self) -> dict:
        venv = self.model.get_env()
        normalizer = venv if isinstance(venv, VecNormalize) else None
        result = evaluate_policy(self.model, self.cfg, self.cfg.eval_episodes, EVAL_SEED_OFFSET + self.seed, normalizer)
        entry = {**result, "env_steps": int(self.num_timesteps), "wall_time_s": self.wall_time()}
        self.curve.append(entry)
        write_json(self.out / "learning_curve.json", {"env_id": self.cfg.env_id, "metric": self.cfg.metric,
                                                       "evaluations": self.curve})
        print(progress_line(entry, self.total, self.num_timesteps - self.start_steps,
                            time.monotonic() - self.start), flush=True)
        return entry

    def checkpoint(self) -> None:
        folder = self.out / "checkpoints"
        name = f"ckpt_{self.num_timesteps:010d}"
        save_agent(self.model, folder, name, replay_buffer=self.save_replay)
        write_json(folder / "latest.json", {"name": name, "env_steps": int(self.num_timesteps),
                                            "wall_time_s": self.wall_time(), "evaluations": len(self.curve)})
        for old in folder.glob("ckpt_*"):
            if not old.name.startswith(name):
                old.unlink()


def progress_line(entry: dict, total: int, steps_this_run: int, seconds: float) -> str:
    done = entry["env_steps"]
    fps = steps_this_run / seconds if seconds > 0 else float("nan")
    eta = (total - done) / fps if fps > 0 else float("nan")
    parts = [f"[{done:>9d}/{total} steps {100.0 * done / total:5.1f}%]", f"{fps:6.0f} steps/s", f"eta {eta / 60:5.1f} min",
             f"return {entry['mean_return']:8.2f}", f"distance {entry['mean_distance_covered']:6.2f} m"]
    if "finish_fraction" in entry:
        ft = entry["finish_time"]
        parts.append(f"finished {entry['finish_fraction']:.0%}" + (f" in {ft['mean']:.2f} s" if ft else ""))
    else:
        parts.append(f"speed {entry['mean_speed']:.2f} m/s")
    return "  ".join(parts)


def _check_args(env_id: str, algo: str, timesteps: int, seed: int, n_envs: int) -> EnvConfig:
    check_algorithm(algo)
    cfg = config_for(env_id)
    for name, value, low in (("timesteps", timesteps, 1), ("n_envs", n_envs, 1), ("seed", seed, 0)):
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return cfg


def train(*, env_id: str, algo: str, timesteps: int, seed: int, out: Path, n_envs: int = 1,
          resume: bool = False, subproc: bool = False, config: EnvConfig | None = None) -> dict:
    """Trains (or resumes) to ``timesteps`` total env steps; returns the final ``run.json``.

    ``config`` replaces ``gait_envs.agents.config.config_for(env_id)`` (e.g. tests' tiny rollouts).
    """
    cfg = _check_args(env_id, algo, timesteps, seed, n_envs)
    if config is not None:
        if config.env_id != env_id:
            raise ValueError(f"config is for {config.env_id!r}, not {env_id!r}")
        cfg = config
    out = Path(out)
    latest = None
    if resume:
        try:
            run = read_json(out / "run.json")
            latest = read_json(out / "checkpoints" / "latest.json")
        except (OSError, ValueError) as exc:
            raise ValueError(f"cannot resume from {out}: no readable run.json/checkpoints/latest.json ({exc})") from exc
        if (run["env_id"], run["algo"]) != (cfg.env_id, algo):
            raise ValueError(f"{out} holds a {run['algo']} run on {run['env_id']}, not {algo} on {cfg.env_id}")
    elif out.exists() and any(out.iterdir()):
        raise ValueError(f"output folder {out} is not empty; pass --resume to continue it or choose another")

    torch.set_num_threads(TORCH_THREADS)
    algo_cfg = cfg.algo(algo)
    ckpt = out / "checkpoints" / latest["name"] if latest else None
    norm_path = ckpt.with_name(ckpt.name + "_vecnormalize.pkl") if ckpt else None
    venv = make_vec_env(cfg, n_envs=n_envs, seed=seed, gamma=algo_cfg.gamma, subproc=subproc,
                        vecnormalize_path=norm_path if norm_path and norm_path.exists() else None)
    cls = ALGO_CLASSES[algo]
    if ckpt:
        model = cls.load(str(ckpt.with_name(ckpt.name + ".zip")), env=venv, device="cpu")
        buffer = ckpt.with_name(ckpt.name + "_replay_buffer.pkl")
        if algo == "sac" and buffer.exists():
            model.load_replay_buffer(str(buffer))
        curve = read_json(out / "learning_curve.json")["evaluations"][: latest["evaluations"]]
        wall_before = float(latest["wall_time_s"])
    else:
        model = cls("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **algo_cfg.kwargs(n_envs))
        curve, wall_before = [], 0.0
    # SB3's own statistics (losses, episode returns) go to the run folder, not to a fresh /tmp folder
    formats = ["csv"] + (["tensorboard"] if importlib.util.find_spec("tensorboard") else [])
    model.set_logger(sb3_logger.configure(str(out / "sb3" / f"from_{model.num_timesteps:010d}"), formats))

    probe = venv.get_attr("unwrapped", [0])[0]
    run_info = {"env_id": cfg.env_id, "algo": algo, "seed": seed, "n_envs": n_envs, "timesteps": timesteps,
                "model": {"file": getattr(probe, "model_file", ""), "timestep": float(probe.model.opt.timestep),
                          "control_dt": float(probe.dt)},
                "config": cfg.to_dict(), "algo_config": dataclasses.asdict(algo_cfg),
                "versions": {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__},
                "env_steps": int(model.num_timesteps), "wall_time_s": wall_before, "complete": False}
    write_json(out / "run.json", run_info)
    monitor = TrainingMonitor(out=out, cfg=cfg, total=timesteps, seed=seed, wall_before=wall_before, curve=curve,
                              save_replay=algo == "sac")
    remaining = timesteps - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=monitor, reset_num_timesteps=False, progress_bar=_progress_bar())
    if not curve or curve[-1]["env_steps"] != model.num_timesteps:
        monitor.evaluate()
    save_agent(model, out, "model")
    run_info.update(env_steps=int(model.num_timesteps), wall_time_s=monitor.wall_time(), complete=True)
    write_json(out / "run.json", run_info)
    venv.close()
    return run_info


def _progress_bar() -> bool:
    """SB3's bar (tqdm + rich) on a terminal; log files get the evaluation lines only."""
    have = all(importlib.util.find_spec(m) for m in ("tqdm", "rich"))
    return bool(have and sys.stderr.isatty())


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="gait-train", description="Train a PPO or SAC agent on a gait_envs environment.")
    p.add_argument("--env", required=True, help="environment id, e.g. Sprint20m-v0")
    p.add_argument("--algo", required=True, help="ppo or sac")
    p.add_argument("--timesteps", type=int, required=True, help="total env steps")
    p.add_argument("--seed", type=int, default=0, help="seed of the algorithm and of the training envs (seed + i)")
    p.add_argument("--out", type=Path, required=True, help="output folder (must be new or empty unless --resume)")
    p.add_argument("--n-envs", type=int, default=1, help="env copies (1 is fastest on 2 cores)")
    p.add_argument("--subproc", action="store_true", help="run the env copies in subprocesses")
    p.add_argument("--resume", action="store_true", help="continue from the folder's latest checkpoint")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        info = train(env_id=args.env, algo=args.algo, timesteps=args.timesteps, seed=args.seed, out=args.out,
                     n_envs=args.n_envs, resume=args.resume, subproc=args.subproc)
    except (ValueError, OSError) as exc:
        return fail("gait-train", exc)
    print(json.dumps({k: info[k] for k in ("env_id", "algo", "seed", "env_steps", "wall_time_s")}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
