"""Visual-only muscle lines for the musculoskeletal biped's renders.

The model's tendon paths cannot be drawn: they are a computational device at 1/1000
scale (sites 1 m up the proximal segment and r0/1000 from the joint, gear 1000, see
``musculo_biped.xml``), so they would show as needles.  Instead each muscle is drawn as
a line from a schematic origin to a schematic insertion (through a via point where it
wraps a joint), coloured by its activation as MyoSuite does: blue at a = 0, red at a = 1.
The attachment points below are for the picture only; no force or length depends on them.
"""
from __future__ import annotations

import mujoco
import numpy as np

# (body, x, z) in the body's frame [m]: x forward, z along the segment (up for the trunk,
# down the leg is negative).  Origin, optional via points, insertion.
ATTACHMENTS: dict[str, tuple[tuple[str, float, float], ...]] = {
    "SOL": (("shank", -0.035, -0.15), ("foot", -0.06, -0.045)),
    "TA": (("shank", 0.035, -0.12), ("shank", 0.03, -0.42), ("foot", 0.08, -0.04)),
    "GAS": (("thigh", -0.03, -0.40), ("shank", -0.045, -0.08), ("foot", -0.06, -0.045)),
    "VAS": (("thigh", 0.04, -0.15), ("thigh", 0.045, -0.42), ("shank", 0.035, -0.06)),
    "HAM": (("trunk", -0.06, -0.04), ("thigh", -0.045, -0.38), ("shank", -0.035, -0.06)),
    "RF": (("trunk", 0.06, 0.02), ("thigh", 0.05, -0.40), ("shank", 0.035, -0.06)),
    "GLU": (("trunk", -0.09, 0.10), ("thigh", -0.04, -0.10)),
    "HFL": (("trunk", 0.05, 0.16), ("trunk", 0.07, -0.02), ("thigh", 0.03, -0.08)),
}
LINE_RADIUS = 0.007  # m
SIDE_OFFSET = {"R": -0.12, "L": 0.12}  # m along world y: the right leg's lines towards the default camera
SIDE_ALPHA = {"R": 1.0, "L": 0.55}  # the far (left) leg's lines fainter


def activation_rgba(activation: float, alpha: float = 1.0) -> np.ndarray:
    """Blue (a = 0) to red (a = 1)."""
    a = float(np.clip(activation, 0.0, 1.0))
    return np.array([0.15 + 0.85 * a, 0.15, 0.15 + 0.85 * (1.0 - a), alpha])


def _capsule(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pos, mat, size) of a capsule from ``a`` to ``b``; size in MJCF's (radius, half-length)
    convention, which ``mjv_initGeom`` expands."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    quat, mat = np.zeros(4), np.zeros(9)
    mujoco.mju_quatZ2Vec(quat, axis / length if length > 0 else np.array([0.0, 0.0, 1.0]))
    mujoco.mju_quat2Mat(mat, quat)
    return 0.5 * (a + b), mat, np.array([LINE_RADIUS, 0.5 * length, 0.0])


def muscle_points(model: mujoco.MjModel, data: mujoco.MjData, muscle: str) -> np.ndarray:
    """World positions (k, 3) of ``muscle``'s (e.g. ``"GAS_R"``) origin, via points and insertion."""
    name, side = muscle.rsplit("_", 1)
    points = []
    for body, x, z in ATTACHMENTS[name]:
        b = model.body(body if body == "trunk" else f"{body}_{side}").id
        points.append(data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.array([x, 0.0, z]))
    points = np.array(points)
    points[:, 1] += SIDE_OFFSET[side]
    return points


def muscle_markers(model: mujoco.MjModel, data: mujoco.MjData, muscles, activations) -> list[dict]:
    """Gymnasium viewer markers (``add_marker`` keywords): one capsule per line segment."""
    markers = []
    for muscle, a in zip(muscles, activations):
        points = muscle_points(model, data, muscle)
        rgba = activation_rgba(a, SIDE_ALPHA[muscle.rsplit("_", 1)[1]])
        for p, q in zip(points[:-1], points[1:]):
            pos, mat, size = _capsule(p, q)
            markers.append({"type": mujoco.mjtGeom.mjGEOM_CAPSULE, "pos": pos, "mat": mat, "size": size,
                            "rgba": rgba})
    return markers
