"""Figures 3-2..3-8 of the thesis for the jog (gray) and the optimised sprint (black),
and an MP4 of the sprint.  Inputs are ``sprint20m.resimulate`` / ``gait_metrics`` outputs."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from gait_envs.models.slip import SIDES  # noqa: E402

JOG, SPRINT = "0.6", "k"  # colours: jog gray, sprint black (as the thesis)
SIDE_COLOUR = {"R": "k", "L": "0.55"}


def _index(model, name: str) -> int:
    return int(model.joint(name).qposadr[0])


def stick_figures(ax, model, sim: dict, spacing: float, t_max: float | None = None) -> None:
    """Fig. 3-2: trunk and legs every ``spacing`` seconds."""
    q, t = sim["qpos"], sim["t"]
    z_top = 2 * float(model.body_ipos[model.body("trunk").id][2])  # m, trunk drawn to twice its COM height
    ix, iy, it = (_index(model, n) for n in ("x", "y", "theta_t"))
    for tk in np.arange(0.0, (t[-1] if t_max is None else t_max) + 1e-9, spacing):
        k = min(int(np.searchsorted(t, tk)), len(t) - 1)
        hip = np.array([q[k, ix], q[k, iy]])
        ax.plot(*np.c_[hip, hip + z_top * np.array([-np.sin(q[k, it]), np.cos(q[k, it])])], color="k", lw=0.8)
        for side in SIDES:
            th, length = q[k, _index(model, f"theta_{side}")], q[k, _index(model, f"l_{side}")]
            foot = hip + length * np.array([np.sin(th), -np.cos(th)])
            ax.plot(*np.c_[hip, foot], color=SIDE_COLOUR[side], lw=0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")


def write_all(out: Path, *, model, jog: dict, sprint: dict, jog_metrics: dict, sprint_metrics: dict) -> list[Path]:
    out = Path(out)
    paths = []
    ix, it, ir = (_index(model, n) for n in ("x", "theta_t", "theta_R"))

    fig, axes = plt.subplots(3, 1, figsize=(12, 7))
    stick_figures(axes[0], model, jog, 0.125)
    axes[0].set_title(f"PD jog, {jog['t'][-1]:.2f} s")
    stick_figures(axes[1], model, sprint, 0.053)
    axes[1].set_title(f"optimised sprint, {sprint_metrics['finish_time']:.2f} s")
    first = np.flatnonzero(sprint["qpos"][:, ix] > 5.0)
    stick_figures(axes[2], model, sprint, 0.053, t_max=sprint["t"][first[0]] if first.size else None)
    axes[2].set_title("sprint, first 5 m")
    paths.append(_save(fig, out / "fig3_2_stick_figures.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(jog["t"], jog["qvel"][:, ix], color=JOG, label="jog")
    ax.plot(sprint["t"], sprint["qvel"][:, ix], color=SPRINT, label="sprint")
    ax.set(xlabel="time [s]", ylabel="hip forward velocity [m/s]")
    ax.legend()
    paths.append(_save(fig, out / "fig3_3_hip_velocity.png"))

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharey=True)
    for ax, sim, title in ((axes[0], jog, "jog"), (axes[1], sprint, "sprint")):
        for k, side in enumerate(SIDES):
            ax.plot(sim["t"], sim["grf"][:, 2 * k] / sim["weight"], color=SIDE_COLOUR[side], lw=0.8)
            ax.plot(sim["t"], sim["grf"][:, 2 * k + 1] / sim["weight"], "--", color=SIDE_COLOUR[side], lw=0.8)
        ax.set(title=title, ylabel="GRF [BW]")
    axes[1].set_xlabel("time [s]")
    paths.append(_save(fig, out / "fig3_4_grf.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    for metrics, fill in ((jog_metrics, "none"), (sprint_metrics, None)):
        for n, c in enumerate(metrics["contacts"], start=1):
            ax.plot(n, c["net_impulse_bw_s"], "D" if c["side"] == "R" else "s", color="k",
                    markerfacecolor=fill if fill else "k")
    ax.axhline(0, color="0.8", lw=0.5)
    ax.set(xlabel="step", ylabel="net horizontal impulse [BW s]")
    paths.append(_save(fig, out / "fig3_5_step_impulse.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(sprint["t"], -np.degrees(sprint["qpos"][:, it]), color=SPRINT)
    ax.set(xlabel="time [s]", ylabel="trunk lean $-\\theta_t$ [deg]")
    paths.append(_save(fig, out / "fig3_6_trunk_angle.png"))

    fig, ax = plt.subplots(figsize=(8, 3))
    for row, (metrics, colour) in enumerate(((jog_metrics, JOG), (sprint_metrics, SPRINT))):
        for c in metrics["contacts"]:
            y = 2 * row + (0 if c["side"] == "R" else 1)
            ax.plot([c["start"], c["end"]], [y, y], color=colour, lw=6, solid_capstyle="butt")
    ax.set_yticks(range(4), ["jog R", "jog L", "sprint R", "sprint L"])
    ax.set_xlabel("time [s]")
    paths.append(_save(fig, out / "fig3_7_contact_pattern.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(sprint["t"], np.degrees(sprint["qpos"][:, ir]), color=SPRINT)
    for c in sprint_metrics["contacts"]:
        if c["side"] == "R":
            k = int(np.searchsorted(sprint["t"], c["start"]))
            ax.plot(sprint["t"][k], np.degrees(sprint["qpos"][k, ir]), "o", color="k", markerfacecolor="none")
    ax.set(xlabel="time [s]", ylabel="right hip flexion $\\theta_R$ [deg]")
    paths.append(_save(fig, out / "fig3_8_right_hip.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def video(path: Path, model: mujoco.MjModel, sol: dict, fps: int = 60) -> Path:
    """Replays a solution with mj_step and writes an MP4 from the tracking camera."""
    import imageio

    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = sol["qpos"][0], sol["qvel"][0]
    renderer = mujoco.Renderer(model, height=480, width=640)
    frames, next_frame = [], 0.0
    for j in range(len(sol["t"]) - 1):
        data.ctrl[:] = sol["ctrl"][j]
        model.opt.timestep = float(sol["timestep"][j])
        while data.time < sol["t"][j + 1] - 1e-12:
            if data.time >= next_frame:
                renderer.update_scene(data, camera="track")
                frames.append(renderer.render())
                next_frame += 1.0 / fps
            mujoco.mj_step(model, data)
    renderer.close()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    imageio.mimwrite(str(path), frames, fps=fps)
    return Path(path)
