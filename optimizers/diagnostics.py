"""Read-outs of a solution: which limits are active, and an independent replay of its intervals.

Active bounds and node constraints say which limits shape an optimum; the replay steps
each interval with plain ``mujoco.mj_step`` from its start node, a check of the rollout-based
continuity defects that shares no code with ``optimizers.shooting``.
"""
from __future__ import annotations

import re

import casadi as ca
import mujoco
import numpy as np

from gait_envs.optimizers.objectives import Variables
from gait_envs.optimizers.problem import ShootingProblem
from gait_envs.optimizers.shooting import MultipleShooting


def _at_bounds(name: str, values: np.ndarray, lower: np.ndarray, upper: np.ndarray, tolerance: float) -> list[str]:
    """``"NAME[row] lower|upper"`` for the inequality rows at a bound (relative ``tolerance``)."""
    active = []
    for k, v in enumerate(values):
        lo, hi = lower[k], upper[k]
        if lo == hi:
            continue
        for bound, side in ((lo, "lower"), (hi, "upper")):
            if np.isfinite(bound) and abs(v - bound) <= tolerance * max(1.0, abs(bound)):
                active.append(f"{name}[{k}] {side}")
    return active


def active_node_constraints(problem: ShootingProblem, states: np.ndarray, tolerance: float = 1e-6) -> list[str]:
    """Inequality node constraints at one of their bounds at ``states`` (relative ``tolerance``),
    as ``"NAME[row] lower|upper"``; equalities are left out."""
    active = []
    for c in problem.node_constraints:
        active += _at_bounds(c.name, np.asarray(c.fun(ca.DM(states[c.node]))).ravel(), c.lower, c.upper, tolerance)
    return active


def active_trajectory_constraints(problem: ShootingProblem, final_time: float, states: np.ndarray,
                                  controls: np.ndarray, tolerance: float = 1e-6) -> list[str]:
    """The same for the constraints over the whole trajectory (``ShootingProblem.add_constraint``)."""
    v = Variables(final_time=ca.DM(final_time), states=ca.DM(states), controls=ca.DM(controls), problem=problem)
    active = []
    for c in problem.trajectory_constraints:
        active += _at_bounds(c.name, np.asarray(c.term.expression(v)).ravel(), c.lower, c.upper, tolerance)
    return active


def active_bounds(shooting: MultipleShooting, w: np.ndarray, tolerance: float = 1e-4) -> dict:
    """Variables of a scaled iterate at a bound (scaled distance < ``tolerance``), counted by
    name and side over nodes and intervals; fixed ones (equal bounds) are left out."""
    lo, hi = shooting.scaled_lower, shooting.scaled_upper
    free = hi > lo
    at = free & ((w <= lo + tolerance) | (w >= hi - tolerance))
    counts: dict[str, int] = {}
    for i in np.flatnonzero(at):
        name = re.sub(r" (at node|in interval) \d+$", "", shooting.variable_name(int(i)))
        side = "upper" if w[i] >= hi[i] - tolerance else "lower"
        counts[f"{name} {side}"] = counts.get(f"{name} {side}", 0) + 1
    return dict(sorted(counts.items()))


def replay_defects(model: mujoco.MjModel, sol: dict) -> np.ndarray:
    """Max |state - node| at each interval's end when stepped with plain mj_step at its
    timestep from its start node (``solution_arrays`` fields, activations included;
    ``model``'s timestep is restored)."""
    data = mujoco.MjData(model)
    out = np.empty(len(sol["t"]) - 1)
    act = sol.get("act", np.zeros((len(sol["t"]), 0)))
    saved = model.opt.timestep
    try:
        for j in range(len(out)):
            data.qpos[:], data.qvel[:], data.act[:], data.time = sol["qpos"][j], sol["qvel"][j], act[j], sol["t"][j]
            data.ctrl[:] = sol["ctrl"][j]
            model.opt.timestep = float(sol["timestep"][j])
            for _ in range(int(round((sol["t"][j + 1] - sol["t"][j]) / sol["timestep"][j]))):
                mujoco.mj_step(model, data)
            out[j] = np.max(np.abs(np.concatenate([data.qpos - sol["qpos"][j + 1], data.qvel - sol["qvel"][j + 1],
                                                   data.act - act[j + 1]])))
    finally:
        model.opt.timestep = saved
    return out
