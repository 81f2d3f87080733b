"""Is the muscle model's integration differentiable over a shooting interval?  Growth of a
1e-9 rad knee perturbation over 15 ms intervals of the reflex walk, per integration scheme.

Each interval starts at a recorded state of the reflex walk's step after 4 s and runs its
recorded excitations; the gain is max |state change| / 1e-9 at the interval's end.  A stable
integration gives gains of order 1e2 (the mechanics' own sensitivity); a step outside RK4's
stability region in stance gives 1e6 and more, and then finite-difference Jacobians and Newton
steps on the shooting defects are noise (docs/model-notes.md, "Maximum-speed sprint").

    python benchmarks/shooting_sensitivity.py
    python benchmarks/shooting_sensitivity.py --solution results/max-speed/run/solution.npz

With ``--solution`` the intervals are those of a heel-and-ball step (``gait-reproduce max-speed``'s
stages), each from its node under its held excitations, and the schemes include the solution's own
step and half of it.
"""
from __future__ import annotations

import argparse

import mujoco
import numpy as np

from gait_envs.io import read_solution
from gait_envs.models import MUSCULO_BIPED, load_model
from gait_envs.models.musculo import set_contact_points
from gait_envs.studies.max_speed import walk_step

SCHEMES = (("RK4", 2.5e-4), ("RK4", 1.25e-4), ("RK4", 1e-4), ("RK4", 6.25e-5), ("EULER", 6.25e-5))
INTERVAL = 15  # recorded 1 ms control periods per interval (a 50-node walking step has 15 ms)
PERTURBATION = 1e-9  # rad on the right knee
UNSTABLE = 1e4  # gain above which an interval counts as amplifying


def gains(model: mujoco.MjModel, t: np.ndarray, states: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
    nq, nv = model.nq, model.nv
    period = float(t[1] - t[0])
    steps = int(round(period / model.opt.timestep))
    knee = model.joint("knee_R").qposadr[0]
    data = mujoco.MjData(model)

    def end(start: np.ndarray, j: int) -> np.ndarray:
        data.qpos[:], data.qvel[:], data.act[:] = start[:nq], start[nq:nq + nv], start[nq + nv:]
        for u in ctrl[j:j + INTERVAL]:
            data.ctrl[:] = u
            mujoco.mj_step(model, data, nstep=steps)
        return np.concatenate([data.qpos, data.qvel, data.act])

    out = []
    for j in range(0, len(ctrl) - INTERVAL, INTERVAL):
        bumped = states[j].copy()
        bumped[knee] += PERTURBATION
        out.append(np.max(np.abs(end(bumped, j) - end(states[j], j))) / PERTURBATION)
    return np.array(out)


def node_gains(model: mujoco.MjModel, sol: dict) -> np.ndarray:
    """The gain over each interval of a solution, from its node under its held excitation."""
    nq, nv = model.nq, model.nv
    knee = model.joint("knee_R").qposadr[0]
    states = np.hstack([sol["qpos"], sol["qvel"], sol["act"]])
    data = mujoco.MjData(model)
    steps = int(round(float(sol["t"][1] - sol["t"][0]) / model.opt.timestep))

    def end(start: np.ndarray, u: np.ndarray) -> np.ndarray:
        data.qpos[:], data.qvel[:], data.act[:] = start[:nq], start[nq:nq + nv], start[nq + nv:]
        data.ctrl[:] = u
        mujoco.mj_step(model, data, nstep=steps)
        return np.concatenate([data.qpos, data.qvel, data.act])

    out = []
    for j, u in enumerate(sol["ctrl"]):
        bumped = states[j].copy()
        bumped[knee] += PERTURBATION
        out.append(np.max(np.abs(end(bumped, u) - end(states[j], u))) / PERTURBATION)
    return np.array(out)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--solution", default=None, help="a heel-and-ball step's solution.npz (max-speed stages)")
    args = parser.parse_args(argv)
    print(f"{'contact':<8} {'integrator':<10} {'step [ms]':>9} {'median gain':>11} {'max gain':>10} amplifying")
    if args.solution is not None:
        sol = read_solution(args.solution)
        own = float(np.min(sol["timestep"]))  # the finest interval's
        interval = float(sol["t"][1] - sol["t"][0])
        for timestep in sorted({interval / max(1, round(interval / h)) for h in (1e-4, own, own / 2)}, reverse=True):
            model = load_model(MUSCULO_BIPED)
            set_contact_points(model, "sprint")
            model.opt.timestep = timestep
            g = node_gains(model, sol)
            print(f"{'sprint':<8} {'RK4':<10} {timestep * 1e3:>9.4f} {np.median(g):>11.3g} {g.max():>10.3g} "
                  f"{int((g > UNSTABLE).sum())}/{len(g)}", flush=True)
        return
    step = walk_step(load_model(MUSCULO_BIPED))
    for contact in ("walk", "sprint"):
        for integrator, timestep in SCHEMES:
            model = load_model(MUSCULO_BIPED)
            set_contact_points(model, contact)
            model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
            model.opt.timestep = timestep
            g = gains(model, *step)
            print(f"{contact:<8} {integrator:<10} {timestep * 1e3:>9.4f} {np.median(g):>11.3g} {g.max():>10.3g} "
                  f"{int((g > UNSTABLE).sum())}/{len(g)}", flush=True)


if __name__ == "__main__":
    main()
