"""Env throughput vs bare ``mj_step`` of the same model, in the same process.

For each gait_envs env: env steps/s, simulated seconds per wall second, and the
env's overhead over stepping its MjModel bare (``mj_step`` with ``nstep`` = the
env's frame_skip, the same number of integrator steps).  Gymnasium's
``Walker2d-v5`` (and MyoSuite's ``myoLegWalk-v0`` if installed) are measured in
the same run as references.  Random actions, resets included.

    python benchmarks/env_throughput.py [--seconds 3] [--rounds 3] [--json out.json]
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np

import gait_envs  # noqa: F401  (registers the envs)

GAIT_ENVS = ("Sprint20m-v0", "MaxSpeed-v0", "Walk-v0")
REFERENCES = ("Walker2d-v5", "myoLegWalk-v0")


def env_rate(env_id: str, seconds: float, seed: int = 0) -> dict:
    """Env steps/s and simulated s per wall s under random actions (with resets)."""
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(256)]
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions[:64]:
            _, _, terminated, truncated, _ = env.step(a)
            steps += 1
            if terminated or truncated:
                env.reset()
    wall = time.perf_counter() - start
    dt = env.unwrapped.dt
    out = {"env_steps_per_s": steps / wall, "sim_s_per_wall_s": steps * dt / wall, "dt": dt}
    out["model"], out["frame_skip"] = env.unwrapped.model, env.unwrapped.frame_skip
    env.close()
    return out


def bare_rate(model: mujoco.MjModel, frame_skip: int, seconds: float) -> float:
    """Control periods per second of bare ``mj_step`` (no Python per substep)."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    periods, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        mujoco.mj_step(model, data, nstep=frame_skip * 16)
        periods += 16
        if not np.isfinite(data.qpos).all():
            mujoco.mj_resetData(model, data)
    return periods / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="measuring time per case and round")
    parser.add_argument("--rounds", type=int, default=3, help="alternating env/bare rounds; the best of each is kept")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    registered = gym.registry.keys()
    results = {}
    print(f"{'env':<16} {'env steps/s':>12} {'sim s/wall s':>13} {'bare periods/s':>15} {'overhead':>9}")
    for env_id in GAIT_ENVS + REFERENCES:
        if env_id not in registered:
            continue
        try:
            r = env_rate(env_id, args.seconds)
        except Exception as exc:  # a reference env whose dependencies are missing
            print(f"{env_id:<16} skipped: {exc}")
            continue
        model = r.pop("model")
        bare = bare_rate(model, r["frame_skip"], args.seconds)
        for _ in range(args.rounds - 1):  # alternate, so that load changes hit both alike
            again = env_rate(env_id, args.seconds)
            again.pop("model")
            if again["env_steps_per_s"] > r["env_steps_per_s"]:
                r = again
            bare = max(bare, bare_rate(model, r["frame_skip"], args.seconds))
        r["bare_periods_per_s"] = bare
        r["overhead"] = bare / r["env_steps_per_s"] - 1.0
        results[env_id] = r
        print(f"{env_id:<16} {r['env_steps_per_s']:12.0f} {r['sim_s_per_wall_s']:13.1f} {bare:15.0f} {r['overhead']:9.1%}")
    if "Sprint20m-v0" in results and "Walker2d-v5" in results:
        ratio = results["Sprint20m-v0"]["sim_s_per_wall_s"] / results["Walker2d-v5"]["sim_s_per_wall_s"]
        print(f"Sprint20m-v0 / Walker2d-v5 simulated seconds per wall second: {ratio:.2f}")
    for env_id in ("MaxSpeed-v0", "Walk-v0"):
        if env_id in results and "myoLegWalk-v0" in results:
            ratio = results[env_id]["sim_s_per_wall_s"] / results["myoLegWalk-v0"]["sim_s_per_wall_s"]
            print(f"{env_id} / myoLegWalk-v0 simulated seconds per wall second: {ratio:.2f}")
    if args.json:
        from gait_envs.io import write_json

        write_json(args.json, results)


if __name__ == "__main__":
    main()
