"""``gait-eval --model DIR [--episodes K] [--seed S] [--out DIR] [--video FILE]``.

Deterministic evaluation of a ``gait-train`` folder: K episodes reset with seeds
S, S+1, ... (the config's reset noise makes them differ).  Writes ``eval.json``
(per-episode totals and their distribution: finish times and the fraction
finishing on fixed-distance tasks, mean speed and cost terms otherwise; the
training budget; on the SLIP biped the gait metrics of ``gait_envs.agents.metrics``) and
the first episode as ``solution.npz`` (``gait_envs.io.write_solution``).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import gymnasium as gym
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from gait_envs.agents.config import check_algorithm, config_for
from gait_envs.agents.metrics import gait_metrics
from gait_envs.agents.rollout import run_episode, summarize
from gait_envs.agents.train import ALGO_CLASSES
from gait_envs.commandline import Parser, fail
from gait_envs.io import read_json, write_json, write_solution
from gait_envs.models import SLIP_BIPED

VIDEO_SIZE = (480, 360)  # px


def load_agent(folder: Path):
    """(model, observation normaliser or None, run.json, EnvConfig) of a training folder."""
    folder = Path(folder)
    try:
        run = read_json(folder / "run.json")
    except (OSError, ValueError) as exc:
        raise ValueError(f"{folder} is not a gait-train folder: cannot read run.json ({exc})") from exc
    algo = check_algorithm(run.get("algo"))
    cfg = config_for(run["env_id"])
    cfg = dataclasses.replace(cfg, env_kwargs=run["config"]["env_kwargs"], metric=run["config"]["metric"])
    weights = folder / "model.zip"
    if not weights.is_file():
        raise ValueError(f"{folder} has no model.zip (training not finished?)")
    model = ALGO_CLASSES[algo].load(str(weights), device="cpu")
    normalizer = None
    stats = folder / "model_vecnormalize.pkl"
    if stats.is_file():
        dummy = DummyVecEnv([lambda: gym.make(cfg.env_id, **cfg.env_kwargs)])
        normalizer = VecNormalize.load(str(stats), dummy)
        normalizer.training = False
    return model, normalizer, run, cfg


def evaluate(folder: Path, *, episodes: int = 10, seed: int = 0, out: Path | None = None,
             video: Path | None = None) -> dict:
    """Runs the evaluation and writes ``eval.json`` and ``solution.npz`` into ``out`` (default: the folder)."""
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    model, normalizer, run, cfg = load_agent(folder)
    out = Path(folder) if out is None else Path(out)
    kwargs = dict(cfg.env_kwargs)
    if video is not None:
        kwargs.update(render_mode="rgb_array", width=VIDEO_SIZE[0], height=VIDEO_SIZE[1])
    env = gym.make(cfg.env_id, **kwargs)
    try:
        runs = [run_episode(model, env, seed=seed + i, obs_normalizer=normalizer, record=i == 0,
                            render=video is not None and i == 0) for i in range(episodes)]
        base = env.unwrapped
        model_file = getattr(base, "model_file", "")
        fps = base.metadata.get("render_fps", 40)
    finally:
        env.close()
    result = {"env_id": cfg.env_id, "algo": run["algo"], "seed": seed, "deterministic": True,
              "env_kwargs": cfg.env_kwargs,
              "training": {"env_steps": run["env_steps"], "wall_time_s": run["wall_time_s"], "seed": run["seed"]},
              "summary": summarize(runs, cfg.metric), "per_episode": [r.summary() for r in runs]}
    first = runs[0].trajectory
    if model_file == SLIP_BIPED:
        result["gait"] = gait_metrics({**first, "model": model_file}, distance=getattr(base, "distance", 20.0))
    write_solution(out / "solution.npz", model=model_file, **first)
    write_json(out / "eval.json", result)
    if video is not None:
        from gait_envs.video import write_frames

        write_frames(Path(video), runs[0].frames, fps)
    return result


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="gait-eval", description="Deterministic evaluation of a gait-train folder.")
    p.add_argument("--model", type=Path, required=True, help="gait-train output folder")
    p.add_argument("--episodes", type=int, default=10, help="deterministic episodes, reset with seeds S, S+1, ...")
    p.add_argument("--seed", type=int, default=0, help="reset seed of the first episode")
    p.add_argument("--out", type=Path, default=None, help="where eval.json/solution.npz go (default: --model)")
    p.add_argument("--video", type=Path, default=None, help="MP4 of the first episode")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        result = evaluate(args.model, episodes=args.episodes, seed=args.seed, out=args.out, video=args.video)
    except (ValueError, OSError) as exc:
        return fail("gait-eval", exc)
    summary = dict(result["summary"])
    if "gait" in result:
        summary.update({k: v for k, v in result["gait"].items() if k != "contacts"})
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
