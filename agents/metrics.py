"""Gait metrics of a SLIP-biped trajectory in the common ``solution.npz`` format.

Every interval is re-simulated from its start node (``mujoco.mj_step``, controls
held) at the integrator step divided by ``SUBSTEPS``, sampling the foot forces at
each sub-step, so the jog, the optimum and RL rollouts are measured by one
definition, far finer than the 25 ms nodes (a sprint stance lasts ~65 ms).  The
sub-steps matter: at touchdown a sliding foot's friction collapses within ~2 ms,
and forces sampled once per 0.5 ms step misstate the impulse RK4 applied (the
PD-jog notes in docs/model-notes.md measured 24 % over 1 s; 0.1 ms samples agree
with the momentum change to 5e-5).

Definitions (the PD jog's, docs/model-notes.md): a *stance* is a maximal run of
samples with vertical GRF > ``CONTACT_THRESHOLD`` body weights on one foot,
lasting at least ``MIN_CONTACT``; ``steps`` counts stances (one under way at the
start included); ``mean_contact_time`` averages the stances that end before the finish; impulses are integrals of the GRF
(left Riemann sums over the integrator-step samples) up to the finish, in body weight·seconds.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.models.slip import SIDES, SlipBiped

SUBSTEPS = 5  # re-simulation steps per stored integrator step (0.1 ms at the model's 0.5 ms)
CONTACT_THRESHOLD = 0.01  # body weights of vertical GRF: above the ~1e-4 N residue of the smoothed law
MIN_CONTACT = 0.010  # s; shorter spells (a foot unloading at the start, chatter) are not steps


@dataclass(frozen=True)
class Stance:
    side: str
    start: float  # s
    end: float  # s
    touchdown: bool  # False for a stance already under way at the first sample
    horizontal_impulse: float  # BW s, net (propulsive positive)
    vertical_impulse: float  # BW s

    @property
    def duration(self) -> float:
        return self.end - self.start


def resample(solution: dict[str, np.ndarray], model: mujoco.MjModel | None = None,
             substeps: int = SUBSTEPS) -> dict[str, np.ndarray]:
    """Samples of time, hip forward velocity, trunk COM x and GRFs [N] every
    ``timestep / substeps``.

    Each interval starts from its saved node (so an optimiser's small defects do
    not accumulate); ctrl is applied as stored, without ctrlrange clamping.
    """
    name = str(solution.get("model", SLIP_BIPED)) or SLIP_BIPED
    model = load_model(name) if model is None else model
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    data = mujoco.MjData(model)
    biped = SlipBiped(model, data)
    t, qpos, qvel, ctrl = (np.asarray(solution[k], dtype=float) for k in ("t", "qpos", "qvel", "ctrl"))
    act = np.asarray(solution.get("act", np.zeros((len(t), 0))), dtype=float)
    steps = np.asarray(solution["timestep"], dtype=float)
    hip_x = model.joint("x").dofadr[0]
    rows: list[tuple] = []

    def sample(time: float) -> None:
        mujoco.mj_forward(model, data)
        grf = np.concatenate([biped.contact_force(s) for s in SIDES])
        rows.append((time, data.qvel[hip_x], biped.trunk_com[0], *grf))

    for k in range(len(t) - 1):
        if not (np.all(np.isfinite(qpos[k])) and np.all(np.isfinite(qvel[k]))):
            break
        data.qpos[:], data.qvel[:] = qpos[k], qvel[k]
        if model.na:
            data.act[:] = act[k]
        data.ctrl[:] = ctrl[k]
        h = steps[k] / substeps
        model.opt.timestep = h
        for j in range(max(int(round((t[k + 1] - t[k]) / h)), 1)):
            sample(t[k] + j * h)
            mujoco.mj_step(model, data)
    else:
        if len(t) and np.all(np.isfinite(qpos[-1])) and np.all(np.isfinite(qvel[-1])):
            data.qpos[:], data.qvel[:] = qpos[-1], qvel[-1]
            sample(t[-1])
    arr = np.array(rows, dtype=float).reshape(-1, 7)
    return {"t": arr[:, 0], "hip_vx": arr[:, 1], "trunk_com_x": arr[:, 2], "grf": arr[:, 3:].reshape(-1, 2, 2),
            "body_weight": np.array(biped.body_weight)}


def crossing_time(t: np.ndarray, x: np.ndarray, distance: float) -> float | None:
    """First instant ``x`` reaches ``distance`` (linear interpolation), or None."""
    idx = np.flatnonzero(x >= distance)
    if not len(idx):
        return None
    i = idx[0]
    if i == 0:
        return float(t[0])
    frac = (distance - x[i - 1]) / (x[i] - x[i - 1])
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def stances(samples: dict[str, np.ndarray], until: float | None = None) -> list[Stance]:
    """Stance phases of both feet, in order of their start, up to ``until`` [s]."""
    t, grf, weight = samples["t"], samples["grf"], float(samples["body_weight"])
    keep = t <= until if until is not None else np.ones(len(t), bool)
    t, grf = t[keep], grf[keep]
    dt = np.diff(t, append=t[-1]) if len(t) else t
    out = []
    for i, side in enumerate(SIDES):
        on = grf[:, i, 1] > CONTACT_THRESHOLD * weight
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            if t[b - 1] + dt[b - 1] - t[a] < MIN_CONTACT - 1e-12:
                continue
            out.append(Stance(
                side=side, start=float(t[a]), end=float(t[b - 1] + dt[b - 1]), touchdown=bool(a > 0),
                horizontal_impulse=float(np.sum(grf[a:b, i, 0] * dt[a:b]) / weight),
                vertical_impulse=float(np.sum(grf[a:b, i, 1] * dt[a:b]) / weight),
            ))
    return sorted(out, key=lambda s: s.start)


def gait_metrics(solution: dict[str, np.ndarray], distance: float = 20.0, substeps: int = SUBSTEPS) -> dict:
    """Finish time, top speed, steps, contact times and GRF impulses of a trajectory."""
    if not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    s = resample(solution, substeps=substeps)
    finish = crossing_time(s["t"], s["trunk_com_x"], distance)
    until = finish if finish is not None else (float(s["t"][-1]) if len(s["t"]) else 0.0)
    phases = stances(s, until)
    inside = s["t"] <= until
    dt = np.diff(s["t"], append=s["t"][-1])[inside]
    fx = s["grf"][inside, :, 0].sum(axis=1)
    fz = s["grf"][inside, :, 1].sum(axis=1)
    weight = float(s["body_weight"])
    complete = [p.duration for p in phases if p.end < until]
    return {
        "finish_time": finish,
        "duration": until,
        "distance": float(np.nanmax(s["trunk_com_x"])) if len(s["t"]) else 0.0,
        "top_speed": float(np.nanmax(s["hip_vx"][inside])) if inside.any() else 0.0,
        "steps": len(phases),
        "mean_contact_time": float(np.mean(complete)) if complete else None,
        "net_horizontal_impulse": float(np.sum(fx * dt) / weight),
        "propulsive_impulse": float(np.sum(np.clip(fx, 0, None) * dt) / weight),
        "braking_impulse": float(np.sum(np.clip(fx, None, 0) * dt) / weight),
        "vertical_impulse": float(np.sum(fz * dt) / weight),
        "stances": [dict(vars(p), duration=p.duration) for p in phases],
    }
