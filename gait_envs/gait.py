"""Gait measures of a SLIP-biped trajectory (thesis §3.3), one definition for all producers.

The PD jog, the optimiser's sprint and RL rollouts are all measured here: ``resimulate``
replays a ``solution.npz``-style trajectory interval by interval at a fraction of its
integrator step (sampling the foot forces at every sub-step), ``foot_contacts`` finds
the stances in that replay and ``gait_metrics`` reduces it to the thesis' numbers.

Sub-steps matter: at touchdown a sliding foot's friction collapses within ~2 ms, so
forces sampled once per 0.5 ms step misstate the impulse RK4 applied (20 % over a jog
at 0.5 ms; 5e-5 at 0.1 ms, ``docs/model-notes.md``).
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from gait_envs.models.slip import SIDES, SlipBiped

REPLAY_SUBSTEPS = 5  # replay steps per stored integrator step (0.1 ms at the SLIP's 0.5 ms)
CONTACT_THRESHOLD = 0.01  # body weights: vertical GRF above this marks a foot contact
MIN_CONTACT_TIME = 0.01  # s: shorter loaded spells (the unloading of a foot at t = 0) are not contacts


@dataclass(frozen=True)
class Contact:
    """One foot contact: the spell with vertical GRF above ``CONTACT_THRESHOLD``."""

    side: str
    start: float  # s
    end: float  # s
    net_impulse: float  # body weight x s, horizontal GRF integrated over the contact (+ forward)
    propulsive_impulse: float  # body weight x s, its forward part only
    complete: bool  # False if the contact was still on at the end of the record
    touchdown: bool = True  # False for a contact already under way at the first sample

    @property
    def duration(self) -> float:
        return self.end - self.start

    def as_dict(self) -> dict:
        return {"side": self.side, "start": self.start, "end": self.end, "duration": self.duration,
                "net_impulse_bw_s": self.net_impulse, "propulsive_impulse_bw_s": self.propulsive_impulse,
                "complete": self.complete, "touchdown": self.touchdown}


def resimulate(model: mujoco.MjModel, solution: dict, substeps: int = 1) -> dict[str, np.ndarray]:
    """Replays each interval of a solution with plain ``mj_step`` from its saved start node,
    holding the interval's control, and records time, qpos, qvel and the foot GRFs
    (x_R, z_R, x_L, z_L [N]) at every integrator step (the last sample is the final node), and
    the model's ``body_weight`` [N].

    Re-anchoring at every node keeps a sub-stepped replay on the saved trajectory (the jog
    is chaotic: 1e-8 grows to a fall within seconds).  ``substeps`` > 1 integrates (and
    samples) at timestep / substeps.  Intervals after a non-finite node are not replayed."""
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    data = mujoco.MjData(model)
    biped = SlipBiped(model, data)
    t_nodes, ctrl, timestep = solution["t"], solution["ctrl"], solution["timestep"]
    ts, qs, vs, grf = [], [], [], []

    def record():
        mujoco.mj_forward(model, data)
        ts.append(data.time)
        qs.append(data.qpos.copy())
        vs.append(data.qvel.copy())
        grf.append(np.concatenate([biped.contact_force(s) for s in SIDES]))

    def finite(j):
        return np.all(np.isfinite(solution["qpos"][j])) and np.all(np.isfinite(solution["qvel"][j]))

    model_timestep = model.opt.timestep
    try:
        last = len(t_nodes) - 1
        for j in range(len(t_nodes) - 1):
            if not finite(j + 1):
                last = j
                break
            data.qpos[:], data.qvel[:] = solution["qpos"][j], solution["qvel"][j]
            data.time = float(t_nodes[j])
            model.opt.timestep = float(timestep[j]) / substeps
            data.ctrl[:] = ctrl[j]
            for _ in range(int(round((t_nodes[j + 1] - t_nodes[j]) / model.opt.timestep))):
                record()
                mujoco.mj_step(model, data)
        data.qpos[:], data.qvel[:], data.time = solution["qpos"][last], solution["qvel"][last], float(t_nodes[last])
        record()
    finally:
        model.opt.timestep = model_timestep
    return {"t": np.array(ts), "qpos": np.array(qs), "qvel": np.array(vs), "grf": np.array(grf).reshape(-1, 4),
            "body_weight": np.array(biped.body_weight)}


def _crossing(t0: float, t1: float, f0: float, f1: float, level: float) -> float:
    """Time at which a linearly interpolated signal crosses ``level`` between two samples."""
    return t0 + (level - f0) / (f1 - f0) * (t1 - t0) if f1 != f0 else t0


def foot_contacts(t: np.ndarray, grf: np.ndarray, body_weight: float,
                  threshold: float = CONTACT_THRESHOLD, min_duration: float = MIN_CONTACT_TIME) -> list[Contact]:
    """Foot contacts of both feet in time order.

    ``grf`` has columns x_R, z_R, x_L, z_L [N] sampled at times ``t``; contact edges are
    interpolated to the threshold crossing.  Impulses are trapezoidal integrals over the
    samples inside the contact.
    """
    t = np.asarray(t, dtype=float)
    grf = np.asarray(grf, dtype=float)
    if grf.ndim != 2 or grf.shape != (len(t), 4):
        raise ValueError(f"grf must have shape ({len(t)}, 4), got {grf.shape}")
    if not (np.isfinite(body_weight) and body_weight > 0):
        raise ValueError(f"body_weight must be a positive number of newtons, got {body_weight!r}")
    level = threshold * body_weight
    contacts = []
    for k, side in enumerate(SIDES):
        fx, fz = grf[:, 2 * k], grf[:, 2 * k + 1]
        on = fz > level
        edges = np.diff(np.concatenate([[0], on.astype(int), [0]]))
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1):
            start = t[a] if a == 0 else _crossing(t[a - 1], t[a], fz[a - 1], fz[a], level)
            complete = b < len(t) - 1
            end = _crossing(t[b], t[b + 1], fz[b], fz[b + 1], level) if complete else t[b]
            if end - start < min_duration:
                continue
            inside = slice(a, b + 1)
            contacts.append(Contact(
                side=side, start=float(start), end=float(end),
                net_impulse=float(np.trapezoid(fx[inside], t[inside]) / body_weight),
                propulsive_impulse=float(np.trapezoid(np.maximum(fx[inside], 0.0), t[inside]) / body_weight),
                complete=bool(complete), touchdown=bool(a > 0)))
    return sorted(contacts, key=lambda c: c.start)


def crossing_time(t: np.ndarray, x: np.ndarray, distance: float) -> float | None:
    """First instant ``x`` reaches ``distance`` (linear interpolation), or None."""
    idx = np.flatnonzero(np.asarray(x) >= distance)
    if not len(idx):
        return None
    i = idx[0]
    if i == 0:
        return float(t[0])
    return _crossing(float(t[i - 1]), float(t[i]), float(x[i - 1]), float(x[i]), distance)


def trunk_com_x(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """Trunk COM x = x - z_t sin(theta_t) of qpos rows (Appendix A; z_t from the MJCF)."""
    z_t = float(model.body_ipos[model.body("trunk").id][2])
    qpos = np.atleast_2d(qpos)
    return qpos[:, model.joint("x").qposadr[0]] - z_t * np.sin(qpos[:, model.joint("theta_t").qposadr[0]])


def gait_metrics(model: mujoco.MjModel, fine: dict, body_weight: float, *,
                 distance: float | None = None) -> tuple[dict, list[Contact]]:
    """The §3.3 measures of a replay ``fine`` (``resimulate``); returns (metrics, contacts).

    With ``distance`` the record is cut where the trunk COM crosses it (``finish_time`` is
    that instant, None if never); without, ``finish_time`` is the record's end."""
    t, q, v, grf = fine["t"], fine["qpos"], fine["qvel"], fine["grf"]
    finish = float(t[-1]) if distance is None else crossing_time(t, trunk_com_x(model, q), distance)
    keep = t <= (finish if finish is not None else t[-1]) + 1e-12
    t, q, v, grf = t[keep], q[keep], v[keep], grf[keep]
    contacts = foot_contacts(t, grf, body_weight)
    complete = [c for c in contacts if c.complete]
    ix, it = model.joint("x").dofadr[0], model.joint("theta_t").qposadr[0]
    lean = -np.degrees(q[:, it])
    # Minimum lean away from the start and the finishing dive: over the middle of the race.
    inner = (t > 0.2 * t[-1]) & (t < 0.95 * t[-1])
    i_min = int(np.flatnonzero(inner)[np.argmin(lean[inner])]) if inner.any() else int(np.argmin(lean))
    i_top = int(np.argmax(v[:, ix]))
    fx, fz = grf[:, 0] + grf[:, 2], grf[:, 1] + grf[:, 3]
    metrics = {
        "finish_time": finish,
        "duration": float(t[-1] - t[0]),
        "top_speed": float(v[i_top, ix]),
        "time_to_top_speed": float(t[i_top]),
        "foot_contacts": len(contacts),
        "mean_contact_time": float(np.mean([c.duration for c in complete])) if complete else None,
        "initial_trunk_lean_deg": float(lean[0]),
        "min_trunk_lean_deg": float(lean[i_min]),
        "min_trunk_lean_time": float(t[i_min]),
        # All horizontal GRF over the run (= momentum gained / BW); the part outside detected
        # contacts is the viscous friction on a foot skimming the floor (docs/model-notes.md).
        "net_horizontal_impulse_bw_s": float(np.trapezoid(fx, t) / body_weight),
        "propulsive_impulse_bw_s": float(np.trapezoid(np.maximum(fx, 0.0), t) / body_weight),
        "braking_impulse_bw_s": float(np.trapezoid(np.minimum(fx, 0.0), t) / body_weight),
        "vertical_impulse_bw_s": float(np.trapezoid(fz, t) / body_weight),
        "contact_horizontal_impulse_bw_s": float(sum(c.net_impulse for c in contacts)),
        "fourth_step_propulsive_impulse_bw_s": contacts[3].propulsive_impulse if len(contacts) > 3 else None,
        "alternating": all(a.side != b.side for a, b in zip(contacts, contacts[1:])),
        "min_vertical_grf_n": float(np.min(grf[:, [1, 3]])),
        "contacts": [c.as_dict() for c in contacts],
    }
    return metrics, contacts


def step_table(model: mujoco.MjModel, fine: dict, contacts: list[Contact]) -> list[dict]:
    """Per step (a contact with its touchdown, up to the next touchdown or the record's end):
    contact time [s], propulsive and net horizontal impulse [BW s], mean hip speed [m/s]."""
    t, speed = fine["t"], fine["qvel"][:, model.joint("x").dofadr[0]]
    starts = [c.start for c in contacts] + [float(t[-1])]
    rows = []
    for k, c in enumerate(contacts):
        inside = (t >= starts[k]) & (t <= starts[k + 1])
        mean_speed = float(np.trapezoid(speed[inside], t[inside]) / (t[inside][-1] - t[inside][0])) \
            if np.count_nonzero(inside) > 1 else float(speed[np.searchsorted(t, c.start)])
        rows.append({"step": k + 1, "side": c.side, "touchdown": c.start, "contact_time": c.duration,
                     "propulsive_impulse_bw_s": c.propulsive_impulse, "net_impulse_bw_s": c.net_impulse,
                     "mean_hip_speed": mean_speed})
    return rows


def contact_audit(model: mujoco.MjModel, fine: dict) -> dict:
    """Loophole checks of a replay's foot forces: the floor never pulls, friction stays in the
    Coulomb cone |GRF_x| <= mu GRF_y (mu from each foot's ``site_user``), and the start is at rest
    with the body carried statically.  Forces in N, impulses in BW s, depths in m."""
    biped = SlipBiped(model, mujoco.MjData(model))
    weight = biped.body_weight
    t, grf = fine["t"], fine["grf"]
    excess, beyond = [], 0.0
    for k, side in enumerate(SIDES):
        mu = biped.contact_params(side).mu
        over = np.abs(grf[:, 2 * k]) - mu * np.maximum(grf[:, 2 * k + 1], 0.0)
        excess.append(float(np.max(over)))
        beyond += float(np.trapezoid(np.maximum(over, 0.0), t) / weight)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = fine["qpos"][0], fine["qvel"][0]
    mujoco.mj_forward(model, data)
    start = SlipBiped(model, data)
    return {
        "min_vertical_grf_n": float(np.min(grf[:, [1, 3]])),
        "max_friction_cone_excess_n": max(excess),
        "impulse_beyond_friction_cone_bw_s": beyond,
        "start_max_speed": float(np.max(np.abs(fine["qvel"][0]))),
        "start_vertical_grf_bw": float(sum(start.contact_force(s)[1] for s in SIDES) / weight),
        "start_max_penetration_m": float(max(start.penetration(s) for s in SIDES)),
    }
