"""Gait metrics of a SLIP-biped trajectory in the common ``solution.npz`` format.

RL rollouts, the jog and the optimum are measured by ``gait_envs.gait``'s one definition
(a replay of every interval from its saved node at a fifth of the integrator step, foot
contacts above 1 % body weight, GRF impulses in body weight x seconds, cut where the
trunk COM crosses the finish line); ``replay`` adds the hip speed and trunk COM x that
``gait-compare`` plots.
"""
from __future__ import annotations

import numpy as np

from gait_envs import gait
from gait_envs.models import SLIP_BIPED, load_model


def replay(solution: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``gait_envs.gait.resimulate`` of a solution at ``REPLAY_SUBSTEPS``, plus ``hip_vx`` and
    ``trunk_com_x``."""
    model = load_model(str(solution.get("model", SLIP_BIPED)) or SLIP_BIPED)
    fine = gait.resimulate(model, solution, substeps=gait.REPLAY_SUBSTEPS)
    fine["hip_vx"] = fine["qvel"][:, model.joint("x").dofadr[0]]
    fine["trunk_com_x"] = gait.trunk_com_x(model, fine["qpos"])
    fine["model"] = model
    return fine


def gait_metrics(solution: dict[str, np.ndarray], distance: float = 20.0) -> dict:
    """``gait_envs.gait.gait_metrics`` of a solution up to ``distance`` [m], plus the
    farthest trunk COM x reached (``distance``)."""
    if not (np.isfinite(distance) and distance > 0):
        raise ValueError(f"distance must be a positive number of metres, got {distance!r}")
    fine = replay(solution)
    metrics, _ = gait.gait_metrics(fine["model"], fine, float(fine["body_weight"]), distance=distance)
    metrics["distance"] = float(np.max(fine["trunk_com_x"]))
    return metrics
