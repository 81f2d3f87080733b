"""Figures of Celik's Chapter 3 (Figs. 3-2 to 3-7) from trajectory arrays, and the
gait read-outs behind them (foot contacts, step impulses).

Everything takes plain arrays or ``solution``-style dicts (``t``, ``qpos`` ... as in
``gait_envs.io``) plus, for the stick figure, the ``MjModel``; drawing functions take a
matplotlib ``Axes`` so a jog (grey) and a sprint (black) can share one figure.  Figures
are built with ``matplotlib.figure.Figure`` (no pyplot state, no display needed).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from gait_envs.io import atomic_write

SIDES = ("R", "L")
SIDE_COLOR = {"R": "black", "L": "0.55"}  # thesis figures: right black, left grey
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

    @property
    def duration(self) -> float:
        return self.end - self.start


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
                complete=bool(complete)))
    return sorted(contacts, key=lambda c: c.start)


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
