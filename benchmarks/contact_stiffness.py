"""Stiffest mode of a model along a trajectory, against the explicit integrator's limit.

Linearises the continuous-time dynamics x' = (qvel, qacc, act_dot) of ``solution.npz``'s
model at every node (central finite differences of ``mj_forward``), and prints the
largest |eigenvalue|, the coordinate that dominates its mode, and the step at which
classical RK4 (stability limit |h lambda| <= 2.785 on the negative real axis) and
explicit Euler (2.0) become unstable for it.  This is why the models run RK4 at 0.5 ms
(SLIP) and 0.25 ms (muscle model) and why their throughput goals are out of reach with
MuJoCo's explicit integrators (README, Throughput).

    python benchmarks/contact_stiffness.py results/jog/solution.npz
    python benchmarks/contact_stiffness.py results/reflex-walk/solution.npz --every 20
    python benchmarks/contact_stiffness.py results/max-speed/run/solution.npz --contact sprint
"""
from __future__ import annotations

import argparse

import mujoco
import numpy as np

from gait_envs.io import read_solution
from gait_envs.models import load_model
from gait_envs.models.musculo import set_contact_points
from gait_envs.optimizers.stability import EULER_LIMIT, RK4_LIMIT, linearisation


def state_names(model: mujoco.MjModel) -> list[str]:
    names = [""] * model.nv
    for j in range(model.njnt):
        names[model.jnt_dofadr[j]] = model.joint(j).name
    acts = []
    for a in range(model.nu):
        for k in range(model.actuator_actnum[a]):
            acts.append(f"{model.actuator(a).name}[{k}]")
    return names + names + acts


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("solution", help="a solution.npz (its 'model' field names the MJCF)")
    parser.add_argument("--every", type=int, default=1, help="use every k-th node")
    parser.add_argument("--top", type=int, default=5, help="stiffest nodes to list")
    parser.add_argument("--contact", choices=("walk", "sprint"), default=None,
                        help="muscle model's contact points: walk (11 per foot, the file's) or sprint (heel and ball, "
                             "the max-speed stages')")
    args = parser.parse_args(argv)
    sol = read_solution(args.solution)
    model = load_model(str(sol["model"]))
    if args.contact is not None:
        set_contact_points(model, args.contact)
    if np.any((model.jnt_type == mujoco.mjtJoint.mjJNT_FREE) | (model.jnt_type == mujoco.mjtJoint.mjJNT_BALL)):
        raise ValueError("only hinge and slide joints are supported")
    data = mujoco.MjData(model)
    names = state_names(model)
    rows = []
    for i in range(0, len(sol["ctrl"]), max(1, args.every)):
        act = sol["act"][i] if sol["act"].size else np.zeros(0)
        eig, vec = np.linalg.eig(linearisation(model, data, sol["qpos"][i], sol["qvel"][i], act, sol["ctrl"][i]))
        k = int(np.argmax(np.abs(eig)))
        rows.append((float(np.abs(eig[k])), eig[k], names[int(np.argmax(np.abs(vec[:, k])))], i))
    rows.sort(key=lambda r: -r[0])
    h = model.opt.timestep
    stiff = np.array([r[0] for r in rows])
    print(f"{args.solution}: {len(rows)} nodes, model timestep {h * 1e3:.3g} ms")
    print(f"max |lambda| per node: median {np.median(stiff):.0f} 1/s, max {stiff[0]:.0f} 1/s")
    for mag, lam, name, i in rows[:args.top]:
        print(f"  node {i:5d} (t = {sol['t'][i]:.3f} s): lambda = {lam.real:.0f}{lam.imag:+.0f}j 1/s, mode {name}")
    for label, limit in (("RK4", RK4_LIMIT), ("Euler", EULER_LIMIT)):
        unstable = np.mean(stiff * h > limit)
        print(f"{label}: stable up to h = {limit / stiff[0] * 1e3:.3f} ms at the stiffest node "
              f"({limit / np.median(stiff) * 1e3:.3f} ms at the median); at the model's step "
              f"{unstable:.1%} of nodes exceed the limit")


if __name__ == "__main__":
    main()
