"""How well does a solution's integrator step resolve its own intervals?

Re-simulates every interval of a ``solution.npz`` from its start node with its held
control, at the solution's own timestep and at finer ones, and prints the largest
state deviation from a fine RK4 reference (``--reference``, default 1e-5 s) per step
size.  Re-anchoring at every node keeps an unstable gait from amplifying the error,
so the numbers are pure integration error of one interval.

    python benchmarks/interval_convergence.py results/jog/solution.npz
"""
from __future__ import annotations

import argparse

import mujoco
import numpy as np

from gait_envs.io import read_solution
from gait_envs.models import load_model


def interval_end(model, data, sol, i: int, timestep: float) -> np.ndarray:
    """State (qpos, qvel, act) at the end of interval i integrated at ``timestep``."""
    model.opt.timestep = timestep
    data.qpos[:], data.qvel[:] = sol["qpos"][i], sol["qvel"][i]
    if model.na:
        data.act[:] = sol["act"][i]
    data.ctrl[:] = sol["ctrl"][i]
    duration = sol["t"][i + 1] - sol["t"][i]
    mujoco.mj_step(model, data, nstep=int(round(duration / timestep)))
    return np.concatenate([data.qpos, data.qvel, data.act])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="a solution.npz")
    parser.add_argument("--reference", type=float, default=1e-5, help="reference RK4 step [s]")
    parser.add_argument("--factors", type=int, nargs="+", default=[1, 2, 5, 10],
                        help="divide the solution's own timestep by these")
    args = parser.parse_args()
    sol = read_solution(args.solution)
    model = load_model(str(sol["model"]))
    data = mujoco.MjData(model)
    own = float(np.median(sol["timestep"]))
    fine = own / max(1, round(own / args.reference))  # a whole fraction of the solution's step
    intervals = range(len(sol["t"]) - 1)
    with np.errstate(all="ignore"):
        reference = [interval_end(model, data, sol, i, fine) for i in intervals]
    print(f"{len(reference)} intervals of {sol['model']}; solution step {own * 1e3:.3g} ms; "
          f"reference RK4 {fine * 1e3:.3g} ms")
    print(f"{'step [ms]':>9} {'max |dx|':>10} {'median':>10} {'> 1e-3':>7}")
    for factor in args.factors:
        h = own / factor
        with np.errstate(all="ignore"):
            err = np.array([np.abs(interval_end(model, data, sol, i, h) - ref).max() for i, ref in zip(intervals, reference)])
        print(f"{h * 1e3:9.3g} {err.max():10.2e} {np.median(err):10.2e} {np.mean(err > 1e-3):7.1%}")


if __name__ == "__main__":
    main()
