"""The stiffest mode of a model's continuous dynamics along a trajectory, and the RK4 step it allows.

The foot-floor contact laws make the dynamics stiff in stance: the contact damping of a point
carrying k body weights on the light foot has a real eigenvalue of order -2e4 k 1/s, so the
explicit RK4 step that is stable there shrinks as the gait grows faster.  A shooting
transcription integrated past that limit amplifies round-off by orders of magnitude per
interval, and its finite-difference Jacobians read that amplification instead of the model's
sensitivity (docs/model-notes.md, "Maximum-speed sprint").  ``stable_timestep`` picks a step
inside the limit at every node of a guess.
"""
from __future__ import annotations

import mujoco
import numpy as np

RK4_LIMIT = 2.785  # |h lambda| of classical RK4's stability interval on the negative real axis
EULER_LIMIT = 2.0  # explicit Euler's
FD_STEP = 1e-7  # central-difference step, relative to max(1, |x|)


def linearisation(model: mujoco.MjModel, data: mujoco.MjData, qpos, qvel, act, ctrl) -> np.ndarray:
    """d(qvel, qacc, act_dot)/d(qpos, qvel, act) by central differences of ``mj_forward``
    (hinge and slide joints only, so that qpos and qvel have one entry per dof)."""
    if model.nq != model.nv:
        raise ValueError(f"linearisation needs hinge and slide joints only (nq == nv), got nq={model.nq}, nv={model.nv}")
    nv = model.nv
    x0 = np.concatenate([qpos, qvel, act])

    def field(x):
        data.qpos[:], data.qvel[:], data.act[:], data.ctrl[:] = x[:nv], x[nv:2 * nv], x[2 * nv:], ctrl
        mujoco.mj_forward(model, data)
        return np.concatenate([data.qvel, data.qacc, data.act_dot])

    jac = np.empty((len(x0), len(x0)))
    for k in range(len(x0)):
        dx = np.zeros_like(x0)
        dx[k] = FD_STEP * max(1.0, abs(x0[k]))
        jac[:, k] = (field(x0 + dx) - field(x0 - dx)) / (2 * dx[k])
    return jac


def stiffest_rates(model: mujoco.MjModel, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """Largest |eigenvalue| [1/s] of the linearised dynamics at each node: ``states`` rows are
    (qpos, qvel, act), ``controls`` the excitations held from each node (the last node reuses
    the last row)."""
    states = np.atleast_2d(np.asarray(states, dtype=float))
    controls = np.atleast_2d(np.asarray(controls, dtype=float))
    if states.shape[1] != model.nq + model.nv + model.na or controls.shape[1] != model.nu:
        raise ValueError(f"states need {model.nq + model.nv + model.na} columns and controls {model.nu}, got "
                         f"{states.shape[1]} and {controls.shape[1]}")
    data = mujoco.MjData(model)
    nq, nv = model.nq, model.nv
    rates = np.empty(len(states))
    for i, x in enumerate(states):
        u = controls[min(i, len(controls) - 1)]
        jac = linearisation(model, data, x[:nq], x[nq:nq + nv], x[nq + nv:], u)
        rates[i] = float(np.max(np.abs(np.linalg.eigvals(jac))))
    return rates


def stable_timestep(model: mujoco.MjModel, states: np.ndarray, controls: np.ndarray, *, max_timestep: float,
                    safety: float = 0.5) -> float:
    """The largest step <= ``max_timestep`` that keeps RK4 within ``safety`` of its stability
    limit at every node of the trajectory (the margin covers the iterate moving during a solve
    and the stiffer states between nodes)."""
    if not (np.isfinite(max_timestep) and max_timestep > 0 and 0 < safety <= 1):
        raise ValueError(f"stable_timestep needs max_timestep > 0 and 0 < safety <= 1, got {max_timestep!r}, "
                         f"{safety!r}")
    stiffest = float(np.max(stiffest_rates(model, states, controls)))
    return min(max_timestep, safety * RK4_LIMIT / stiffest) if stiffest > 0 else max_timestep
