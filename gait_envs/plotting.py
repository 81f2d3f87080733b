"""Figures of Celik's Chapter 3 (Figs. 3-2 to 3-7) from trajectory arrays and the foot
contacts of ``gait_envs.gait``.

Everything takes plain arrays or ``solution``-style dicts (``t``, ``qpos`` ... as in
``gait_envs.io``) plus, for the stick figure, the ``MjModel``; drawing functions take a
matplotlib ``Axes`` so a jog (grey) and a sprint (black) can share one figure.  Figures
are built with ``matplotlib.figure.Figure`` (no pyplot state, no display needed).
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from gait_envs.gait import Contact
from gait_envs.io import atomic_write
from gait_envs.models import SIDES

SIDE_COLOR = {"R": "black", "L": "0.55"}  # thesis figures: right black, left grey


# --- drawing ---------------------------------------------------------------------------
def stick_figure(ax: Axes, model: mujoco.MjModel, t: np.ndarray, qpos: np.ndarray, *, every: float = 0.125,
                 color: str = "black", linewidth: float = 0.8) -> None:
    """Fig. 3-2: the model's capsule segments drawn every ``every`` seconds along the track.
    Left-side segments (names ending in ``_L``) are drawn lighter."""
    if not (np.isfinite(every) and every > 0):
        raise ValueError(f"every must be a positive number of seconds, got {every!r}")
    data = mujoco.MjData(model)
    capsules = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]
    left = {g for g in capsules if (model.geom(g).name or "").endswith("_L")}
    frames = np.unique(np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, every)).clip(0, len(t) - 1))
    for i in frames:
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        for g in capsules:
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
            ends = np.array([data.geom_xpos[g] - axis, data.geom_xpos[g] + axis])
            ax.plot(ends[:, 0], ends[:, 2], color=color, alpha=0.45 if g in left else 1.0, linewidth=linewidth)
    ax.axhline(0.0, color="0.3", linewidth=0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("height [m]")


def panel_rows(x_end: float, panel_length: float = 5.0) -> int:
    """Rows of ``stick_figure_panels`` for a track ending at ``x_end`` metres."""
    return max(int(round(x_end / panel_length)), 1)


def stick_figure_panels(fig, model: mujoco.MjModel, t: np.ndarray, qpos: np.ndarray, *, every: float,
                        color: str = "black", panel_length: float = 5.0, title: str = "") -> None:
    """Fig. 3-2 readable at equal scale: the track cut into rows of ``panel_length`` metres of hip
    travel, one stick figure sheet per row, with a legend for the two legs."""
    x = qpos[:, model.joint("x").qposadr[0]]
    rows = panel_rows(float(x[-1]), panel_length)
    edges = panel_length * np.arange(rows + 1.0)
    edges[-1] = max(edges[-1], float(x[-1]))  # a short remainder joins the last row
    axes = np.atleast_1d(fig.subplots(rows, 1))
    for k, ax in enumerate(axes):
        keep = (x >= edges[k] - 1e-9) & (x <= edges[k + 1] + 1e-9) if rows > 1 else np.ones_like(x, bool)
        if keep.any():
            stick_figure(ax, model, t[keep], qpos[keep], every=every, color=color)
        ax.set_xlim(edges[k] - 0.6, edges[k + 1] + 0.6)
        ax.set_ylim(-0.1, 1.9)
        ax.set_title(f"{title} x = {edges[k]:.0f}-{edges[k + 1]:.0f} m" if rows > 1 else title, fontsize=9)
        if k < len(axes) - 1:
            ax.set_xlabel("")
    axes[0].plot([], [], color=color, label="trunk and right leg")
    axes[0].plot([], [], color=color, alpha=0.45, label="left leg (lighter)")
    axes[0].legend(frameon=False, fontsize=8, loc="upper right")


def hip_velocity(ax: Axes, t: np.ndarray, speed: np.ndarray, *, color: str = "0.55", label: str | None = None) -> None:
    """Fig. 3-3: forward velocity of the hip against time."""
    ax.plot(t, speed, color=color, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("hip forward velocity [m/s]")


def ground_reaction_forces(ax: Axes, t: np.ndarray, grf: np.ndarray, body_weight: float) -> None:
    """Fig. 3-4: horizontal (solid) and vertical (dashed) GRF in body weights; left grey, right black."""
    for k, side in enumerate(SIDES):
        ax.plot(t, grf[:, 2 * k] / body_weight, color=SIDE_COLOR[side], linestyle="-", linewidth=0.8,
                label=f"{side} horizontal")
        ax.plot(t, grf[:, 2 * k + 1] / body_weight, color=SIDE_COLOR[side], linestyle="--", linewidth=0.8,
                label=f"{side} vertical")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("GRF [body weights]")


def step_impulses(ax: Axes, contacts: list[Contact], *, filled: bool = False) -> None:
    """Fig. 3-5: net horizontal GRF impulse of each step; right diamonds, left squares
    (unfilled for the jog, filled for the sprint)."""
    for side, marker in (("R", "D"), ("L", "s")):
        steps = [(n + 1, c.net_impulse) for n, c in enumerate(contacts) if c.side == side]
        if steps:
            n, imp = np.array(steps).T
            ax.plot(n, imp, linestyle="none", marker=marker, color="black",
                    markerfacecolor="black" if filled else "none", label=side)
    ax.axhline(0.0, color="0.3", linewidth=0.6)
    ax.set_xlabel("step")
    ax.set_ylabel("net horizontal impulse [BW s]")


def contact_pattern(ax: Axes, contacts: list[Contact], *, row: float = 0.0, color: str = "0.55") -> None:
    """Fig. 3-7: contact spells as bars, right foot on ``row``, left foot one row up."""
    for side, offset in (("R", 0.0), ("L", 1.0)):
        spans = [(c.start, c.duration) for c in contacts if c.side == side]
        ax.broken_barh(spans, (row + offset - 0.35, 0.7), facecolors=color)
    ax.set_yticks([row, row + 1.0], ["R", "L"])
    ax.set_xlabel("time [s]")


def save_figure(fig: Figure, path: Path, dpi: int = 120) -> Path:
    """Writes a figure as PNG atomically."""
    return atomic_write(Path(path), lambda fh: fig.savefig(fh, format="png", dpi=dpi))


def new_figure(width: float = 7.0, height: float = 3.0) -> tuple[Figure, Axes]:
    """A one-axes figure (inches), independent of pyplot."""
    fig = Figure(figsize=(width, height), layout="constrained")
    return fig, fig.add_subplot()
