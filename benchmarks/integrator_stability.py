"""Divergence of the SLIP biped under random full-range actions, per integrator and timestep.

Both feet start on the floor; every 25 ms a new uniform random control over the
full actuator range is held.  A run counts as diverged when the state turns
non-finite within ``--seconds``.  This is what set the model's RK4 0.5 ms step
(docs/model-notes.md): the contact law's friction slope and vertical damping are
stiff on the 0.16 kg feet.

    python benchmarks/integrator_stability.py [--runs 10] [--seconds 2]
"""
from __future__ import annotations

import argparse

import mujoco
import numpy as np

from gait_envs.models import SLIP_BIPED, load_model

CONTROL_DT = 0.025  # s, the env's control period


def diverges(integrator: int, timestep: float, seed: int, seconds: float) -> tuple[bool, float]:
    """(diverged, peak vertical GRF [N]) of one random-action run."""
    model = load_model(SLIP_BIPED)
    model.opt.timestep, model.opt.integrator = timestep, integrator
    data = mujoco.MjData(model)
    data.qpos[model.joint("y").qposadr[0]] = 0.99
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(seed)
    low, high = model.actuator_ctrlrange.T
    hold = int(round(CONTROL_DT / timestep))
    peak = 0.0
    for _ in range(int(seconds / CONTROL_DT)):
        data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data, nstep=hold)
        if not np.isfinite(data.qpos).all():
            return True, peak
        peak = max(peak, float(np.abs(data.userdata[1::3]).max()))
        if not 0.3 < data.qpos[1] < 2.0:  # fallen over: the run ends without diverging
            break
    return False, peak


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=2.0)
    args = parser.parse_args()
    print(f"{'integrator':<10} {'timestep [s]':>12} {'diverged':>9} {'peak GRF_y [N]':>15}")
    for name in ("RK4", "EULER"):
        integrator = int(getattr(mujoco.mjtIntegrator, f"mjINT_{name}"))
        for timestep in (1e-3, 5e-4, 2.5e-4):
            runs = [diverges(integrator, timestep, seed, args.seconds) for seed in range(args.runs)]
            n_div = sum(r[0] for r in runs)
            print(f"{name:<10} {timestep:12.5f} {n_div:>4}/{args.runs:<4} {max(r[1] for r in runs):15.0f}")


if __name__ == "__main__":
    main()
