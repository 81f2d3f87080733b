"""Whether a step's fibres can do what its nodes ask: the activation the Hill model needs per interval.

Between two nodes a fibre shortens or lengthens by the difference of its node lengths, and its
tendon carries about the mean of its node forces.  Eq. 5.1 (F_SEE = a F_max f_l f_v + F_HPE - F_LPE)
then gives the activation that carries that force at that velocity:

    a_needed = (F_SEE - F_HPE + F_LPE) / (F_max f_l f_v(vbar)),  vbar = (l_end - l_start) / (h l_opt v_max)

(interval means of the node values).  Near v_max (vbar below ``FAST``) f_v tends to 0 and the
interval means no longer estimate the integral, so those intervals are skipped.  Where a_needed is above the bound of 1, no excitation meets
the interval's fibre-length defect with the node forces the joints need: a restoration has to move
the kinematics.  Where it is far above the interval's own activation, the defect is large and one-signed.
For each solution this prints the step's speed, its gait (contact fraction, landings per stride and
peak vertical GRF of the fine replay, ``musculo_step.step_measures``: is it still a walk?) and, for the
muscles whose a_needed peaks highest, that peak with its interval, the activation there, and the
fibre velocity the nodes ask against the one the dynamics give at the interval's start.

    python benchmarks/muscle_capacity.py results/max-speed-contact/contact/solution.npz \\
        results/max-speed-finish12/run/continuation.npz [--show 4] [--ranges]

``--ranges`` adds where each muscle works: its fibre length and f_l over the nodes, its activation range and
the nodes where it is near full activation (is the step a saturated coordination?).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import mujoco
import numpy as np

from gait_envs import muscle
from gait_envs.io import read_solution
from gait_envs.studies import max_speed
from gait_envs.studies.musculo_step import replay, step_measures

SATURATED = 0.95  # --ranges: an activation above this counts as (near) full
FAST = -0.9  # vbar: shortening faster than this is skipped (f_v -> 0 at -1; the estimate is ill-conditioned)


def node_states(model: mujoco.MjModel, sol: dict) -> np.ndarray:
    """(node, muscle, [F_SEE, F_CE, v_CE, f_l, f_v, F_HPE, F_LPE]) along a solution's nodes."""
    data = mujoco.MjData(model)
    p = muscle.parameters(model)
    adr = model.actuator_actadr
    out = []
    for qpos, qvel, act in zip(sol["qpos"], sol["qvel"], sol["act"]):
        data.qpos[:], data.qvel[:], data.act[:] = qpos, qvel, act
        mujoco.mj_forward(model, data)
        l_mt = muscle.musculotendon_length(model, data, p)
        out.append(muscle.muscle_state(model.actuator_gainprm, model.actuator_biasprm, l_mt, act[adr], act[adr + 1]))
    return np.array(out)


def needed_activation(model: mujoco.MjModel, sol: dict, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a_needed, vbar asked) per (interval, muscle) from the node fibre lengths and forces."""
    g = model.actuator_gainprm
    f_max, l_opt, v_max, K, N = g[:, 0], g[:, 1], g[:, 2], g[:, 5], g[:, 6]
    l_ce = sol["act"][:, model.actuator_actadr]
    h = np.diff(sol["t"])[:, None]
    vbar = np.diff(l_ce, axis=0) / (h * l_opt * v_max)
    mean = 0.5 * (states[1:] + states[:-1])
    force = mean[..., 0] - mean[..., 5] + mean[..., 6]
    capacity = f_max * np.maximum(mean[..., 3], 1e-9) * muscle.force_velocity(np.clip(vbar, FAST, None), K, N)
    return np.where(vbar > FAST, force / capacity, np.nan), vbar


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("solutions", type=Path, nargs="+", help="solution.npz / continuation.npz files of steps")
    parser.add_argument("--show", type=int, default=4, help="muscles to list per solution")
    parser.add_argument("--ranges", action="store_true",
                        help="also each muscle's fibre length (l_CE / l_opt), f_l and activation over the nodes, and "
                             f"the nodes where its activation is above {SATURATED}")
    args = parser.parse_args()
    model = max_speed.sprint_model()
    names = [model.actuator(i).name for i in range(model.nu)]
    g = model.actuator_gainprm
    for path in args.solutions:
        sol = read_solution(path)
        states = node_states(model, sol)
        needed, vbar = needed_activation(model, sol, states)
        speed = (sol["qpos"][-1, 0] - sol["qpos"][0, 0]) / (sol["t"][-1] - sol["t"][0])
        print(f"{path}: {speed:.3f} m/s, step {sol['t'][-1] - sol['t'][0]:.4f} s")
        gait = step_measures(model, sol, replay(model, sol, max_speed.REPLAY_SUBSTEPS))
        print(f"  contact fraction {100 * gait['contact_fraction']:.1f} %, landings per stride "
              f"{gait['touchdowns_per_stride']}, peak vertical GRF {gait['peak_grf_bw']:.2f} BW")
        activation = sol["act"][:, model.actuator_actadr + 1]
        print(f"  (intervals shortening faster than vbar {FAST}, skipped: {int(np.sum(np.isnan(needed)))})")
        peak = np.nanmax(needed, axis=0)
        for i in np.argsort(-peak)[:args.show]:
            j = int(np.nanargmax(needed[:, i]))
            dynamic = states[j, i, 2] / (g[i, 1] * g[i, 2])
            print(f"  {names[i]:6s} a_needed {needed[j, i]:6.3f} in interval {j:2d} (activation {activation[j, i]:.3f} "
                  f"-> {activation[j + 1, i]:.3f}; vbar asked {vbar[j, i]:+.3f}, given {dynamic:+.3f}); "
                  f"intervals above 1: {int(np.sum(needed[:, i] > 1.0))}")
        if args.ranges:
            fibre = sol["act"][:, model.actuator_actadr] / g[:, 1]
            for i, name in enumerate(names):
                print(f"  {name:6s} l_CE/l_opt {fibre[:, i].min():.2f}-{fibre[:, i].max():.2f}, f_l from "
                      f"{states[:, i, 3].min():.2f}, activation {activation[:, i].min():.2f}-{activation[:, i].max():.2f}"
                      f", above {SATURATED} at {int(np.sum(activation[:, i] > SATURATED))} of {len(activation)} nodes, "
                      f"F_SEE up to {states[:, i, 0].max():.0f} N of F_max {g[i, 0]:.0f} N")


if __name__ == "__main__":
    main()
