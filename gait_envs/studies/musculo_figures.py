"""Figures of a symmetric step of the musculoskeletal biped over a full gait cycle, like the
thesis' Figs. 4-2/4-3 and 5-1 (joint angles, joint moments, GRFs), 5-2 (activations) and 5-3 (mechanical
energy, joint powers), a stick figure and an MP4 of a few strides.

A stride is the step and its mirror (``musculo_step.symmetry``: right and left swapped, x
advanced by the step length); the figures show the right leg from the step's first node (the
reflex walk's right heel strike before optimisation; the optimum may move it).
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from matplotlib.figure import Figure

from gait_envs import plotting
from gait_envs.models import body_mass, body_weight
from gait_envs.models.musculo import LEG_JOINTS, MUSCLES
from gait_envs.optimizers import StateLayout
from gait_envs.studies.musculo_step import symmetry

STRIDES_IN_VIDEO = 3


def _swap_sides(names: list[str]) -> np.ndarray:
    """Column permutation that swaps every ``*_R`` name with its ``*_L`` twin."""
    index = {n: i for i, n in enumerate(names)}
    return np.array([index[n[:-1] + ("L" if n.endswith("R") else "R")] if n[-2:] in ("_R", "_L") else index[n]
                     for n in names])


def strides(model: mujoco.MjModel, fine: dict, count: int = 1) -> dict[str, np.ndarray]:
    """``count`` strides of a replayed step: the step, then its mirror, and so on (time, x and
    sides advanced).  Fields: t, qpos, qvel, act, grf (side, 2), moment, leg_velocity, energy."""
    layout = StateLayout(model)
    mirror = symmetry(layout)
    nq, nv = model.nq, model.nv
    states = np.hstack([fine["qpos"], fine["qvel"], fine["act"]])
    legs = _swap_sides(list(fine["leg_joints"]))
    tf = float(fine["t"][-1] - fine["t"][0])
    step = float(fine["qpos"][-1, 0] - fine["qpos"][0, 0])
    pieces = []
    for k in range(2 * count):
        s = states if k % 2 == 0 else mirror(states)
        piece = {"t": fine["t"] + k * tf, "qpos": s[:, :nq].copy(), "qvel": s[:, nq:nq + nv], "act": s[:, nq + nv:],
                 "grf": fine["grf"][:, ::(1 if k % 2 == 0 else -1)],
                 "moment": fine["moment"] if k % 2 == 0 else fine["moment"][:, legs],
                 "leg_velocity": fine["leg_velocity"] if k % 2 == 0 else fine["leg_velocity"][:, legs]}
        piece["qpos"][:, 0] += k * step
        pieces.append({key: v[:-1] if k < 2 * count - 1 else v for key, v in piece.items()})
    out = {key: np.concatenate([p[key] for p in pieces]) for key in pieces[0]}
    out["leg_joints"] = fine["leg_joints"]
    data = mujoco.MjData(model)
    energy = np.empty((len(out["t"]), 2))
    for i, (q, v) in enumerate(zip(out["qpos"], out["qvel"])):
        data.qpos[:], data.qvel[:] = q, v
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_energyPos(model, data)
        mujoco.mj_energyVel(model, data)
        energy[i] = data.energy
    out["energy"] = energy
    return out


def _cycle(cycle: dict) -> np.ndarray:
    return 100.0 * (cycle["t"] - cycle["t"][0]) / (cycle["t"][-1] - cycle["t"][0])


def kinematics_figure(model: mujoco.MjModel, cycles: dict[str, dict], title: str) -> Figure:
    """Right-leg joint angles and moments, right-foot GRFs and the trunk angle over a cycle (cf.
    thesis Figs. 4-2 and 5-1), one curve per ``strides`` cycle (black when there is one)."""
    mass, weight = body_mass(model), body_weight(model)
    fig = Figure(figsize=(11, 8), layout="constrained")
    axes = fig.subplots(3, 3, sharex=True)
    for (label, cycle), color in zip(cycles.items(), _colors(len(cycles))):
        gait, joints = _cycle(cycle), list(cycle["leg_joints"])
        for row, joint in enumerate(("hip", "knee", "ankle")):
            q = model.joint(f"{joint}_R").qposadr[0]
            axes[row, 0].plot(gait, np.degrees(cycle["qpos"][:, q]), color=color, label=label)
            axes[row, 1].plot(gait, cycle["moment"][:, joints.index(f"{joint}_R")] / mass, color=color)
        for row in (0, 1):
            axes[row, 2].plot(gait, cycle["grf"][:, 0, row] / weight, color=color)
        axes[2, 2].plot(gait, np.degrees(cycle["qpos"][:, model.joint("theta_t").qposadr[0]]), color=color)
    for row, joint in enumerate(("hip", "knee", "ankle")):
        axes[row, 0].set_ylabel(f"{joint} angle [deg]")
        axes[row, 1].set_ylabel(f"{joint} moment [N m/kg]")
    axes[0, 2].set_ylabel("GRF x [BW], right foot")
    axes[1, 2].set_ylabel("GRF y [BW], right foot")
    axes[2, 2].set_ylabel("trunk angle [deg]")
    if len(cycles) > 1:
        axes[0, 0].legend(frameon=False, fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("% gait cycle (from the step's first node)")
    fig.suptitle(title)
    return fig


def activations_figure(model: mujoco.MjModel, cycles: dict[str, dict], title: str) -> Figure:
    """Right-leg muscle activations over a cycle (cf. thesis Figs. 4-3 and 5-2), one curve per cycle."""
    fig = Figure(figsize=(9, 8), layout="constrained")
    axes = fig.subplots(4, 2, sharex=True, sharey=True)
    for (label, cycle), color in zip(cycles.items(), _colors(len(cycles))):
        gait = _cycle(cycle)
        for k, muscle in enumerate(MUSCLES):
            a = model.actuator_actadr[model.actuator(f"{muscle}_R").id] + 1
            axes.flat[k].plot(gait, cycle["act"][:, a], color=color, label=label)
    for k, muscle in enumerate(MUSCLES):
        axes.flat[k].set_title(muscle, fontsize=9)
        axes.flat[k].set_ylim(0, 1)
    if len(cycles) > 1:
        axes.flat[0].legend(frameon=False, fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("% gait cycle")
    fig.suptitle(title)
    return fig


def _colors(count: int) -> list:
    """Black for one curve; the thesis' cyan, red, blue, green (its weight sets) for up to four."""
    return ["black"] if count == 1 else (["c", "r", "b", "g"] + [f"C{k}" for k in range(count)])[:count]


def write_all(out: Path, *, model: mujoco.MjModel, sol: dict, fine: dict, title: str = "Maximum-speed sprint",
              names: tuple[str, str, str | None] = ("fig5-1", "fig5-2", "fig5-3")) -> list[Path]:
    """NAMES[0]_kinematics_kinetics.png, NAMES[1]_activations.png, NAMES[2]_energy_power.png (none
    if NAMES[2] is None) and stick_figure.png in ``out`` (by default the thesis' Ch. 5 figures)."""
    out = Path(out)
    cycle = strides(model, fine)
    one = {title: cycle}
    paths = [plotting.save_figure(kinematics_figure(model, one, f"{title}, right leg over one cycle "
                                                                f"(cf. thesis Fig. {names[0][3:]})"),
                                  out / f"{names[0]}_kinematics_kinetics.png", dpi=110),
             plotting.save_figure(activations_figure(model, one, f"Muscle activations, right leg "
                                                                 f"(cf. thesis Fig. {names[1][3:]})"),
                                  out / f"{names[1]}_activations.png", dpi=110)]

    if names[2] is not None:
        paths.append(_energy_figure(model, cycle, out / f"{names[2]}_energy_power.png",
                                    f"Mechanical energy and right-leg joint powers (cf. thesis Fig. {names[2][3:]})"))
    fig, ax = plotting.new_figure(9.0, 3.0)
    plotting.stick_figure(ax, model, cycle["t"], cycle["qpos"], every=float(cycle["t"][-1] - cycle["t"][0]) / 16)
    ax.set_title("One stride, frames every 1/16 cycle (left leg lighter)")
    paths.append(plotting.save_figure(fig, out / "stick_figure.png", dpi=110))
    return paths


def _energy_figure(model: mujoco.MjModel, cycle: dict, path: Path, title: str) -> Path:
    gait, mass, joints = _cycle(cycle), body_mass(model), list(cycle["leg_joints"])
    fig = Figure(figsize=(10, 6), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    potential, kinetic = cycle["energy"][:, 0], cycle["energy"][:, 1]
    axes[0, 0].plot(gait, (potential - potential[0]) / mass, color="0.55", label="potential (from start)")
    axes[0, 0].plot(gait, kinetic / mass, color="black", label="kinetic")
    axes[0, 0].plot(gait, (potential - potential[0] + kinetic) / mass, color="black", ls="--", label="total")
    axes[0, 0].set_ylabel("mechanical energy [J/kg]")
    axes[0, 0].legend(frameon=False, fontsize=8)
    for ax, joint in zip((axes[0, 1], axes[1, 0], axes[1, 1]), LEG_JOINTS):
        j = joints.index(f"{joint}_R")
        ax.plot(gait, cycle["moment"][:, j] * cycle["leg_velocity"][:, j] / mass, color="black")
        ax.axhline(0.0, color="0.7", lw=0.6)
        ax.set_ylabel(f"{joint} power [W/kg]")
    for ax in axes[-1]:
        ax.set_xlabel("% gait cycle")
    fig.suptitle(title)
    return plotting.save_figure(fig, path, dpi=110)


def stride_video(path: Path, model: mujoco.MjModel, fine: dict, *, fps: float = 60.0) -> Path:
    """MP4 of ``STRIDES_IN_VIDEO`` strides made by mirroring the replayed step."""
    from gait_envs.video import write_video

    many = strides(model, fine, STRIDES_IN_VIDEO)
    return write_video(Path(path), model, many["t"], many["qpos"], fps=fps, width=640, height=360)

