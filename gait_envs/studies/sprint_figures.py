"""Figures 3-2..3-8 of the thesis for the PD jog (grey) and the optimised sprint (black).

Inputs are ``gait_envs.gait.resimulate`` replays (``t``, ``qpos``, ``qvel``,
``grf`` at every integrator sub-step) and their ``gait_envs.gait.foot_contacts``;
the drawing itself is ``gait_envs.plotting``'s, so the jog study's figures and these agree.
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from gait_envs import plotting

JOG, SPRINT = "0.55", "black"  # thesis colours: jog grey, sprint black


def write_all(out: Path, *, model: mujoco.MjModel, body_weight: float, jog: dict, sprint: dict,
              jog_contacts: list, sprint_contacts: list) -> list[Path]:
    """Writes fig3-2 .. fig3-8 PNGs to ``out``; returns their paths."""
    out = Path(out)
    ix = model.joint("x").dofadr[0]
    it, ir = (model.joint(n).qposadr[0] for n in ("theta_t", "theta_R"))
    paths = []

    for name, sim, every, color in (("jog", jog, 0.125, JOG), ("sprint", sprint, 0.053, SPRINT)):
        x_end = float(sim["qpos"][-1, model.joint("x").qposadr[0]])
        fig = plotting.Figure(figsize=(8.0, 1.9 * plotting.panel_rows(x_end)), layout="constrained")
        label = "PD jog" if name == "jog" else "optimised sprint"
        plotting.stick_figure_panels(fig, model, sim["t"], sim["qpos"], every=every, color=color,
                                     title=f"{label}, {sim['t'][-1]:.2f} s, frames every {every * 1e3:.0f} ms:")
        if name == "jog":
            paths.append(plotting.save_figure(fig, out / "fig3-2_stick_figures_jog.png", dpi=100))
    paths.append(plotting.save_figure(fig, out / "fig3-2_stick_figures.png", dpi=100))

    fig, ax = plotting.new_figure(6.0, 3.5)
    plotting.hip_velocity(ax, jog["t"], jog["qvel"][:, ix], color=JOG, label="PD jog")
    plotting.hip_velocity(ax, sprint["t"], sprint["qvel"][:, ix], color=SPRINT, label="sprint")
    ax.legend(frameon=False)
    ax.set_title("Hip forward velocity (cf. Fig. 3-3)")
    paths.append(plotting.save_figure(fig, out / "fig3-3_hip_velocity.png"))

    fig = plotting.Figure(figsize=(8.0, 5.5), layout="constrained")
    axes = fig.subplots(2, 1, sharey=True)
    for ax, sim, title in ((axes[0], jog, "PD jog"), (axes[1], sprint, "sprint")):
        plotting.ground_reaction_forces(ax, sim["t"], sim["grf"], body_weight)
        ax.set_title(f"{title}: horizontal solid, vertical dashed; L grey, R black (cf. Fig. 3-4)")
    paths.append(plotting.save_figure(fig, out / "fig3-4_grf.png"))

    fig, ax = plotting.new_figure(6.0, 3.5)
    plotting.step_impulses(ax, jog_contacts, filled=False)
    plotting.step_impulses(ax, sprint_contacts, filled=True)
    ax.set_title("Net horizontal GRF impulse per step: jog unfilled, sprint filled (cf. Fig. 3-5)")
    paths.append(plotting.save_figure(fig, out / "fig3-5_step_impulses.png"))

    fig, ax = plotting.new_figure(6.0, 3.5)
    ax.plot(sprint["t"], -np.degrees(sprint["qpos"][:, it]), color=SPRINT)
    ax.set(xlabel="time [s]", ylabel="trunk lean $-\\theta_t$ [deg]", title="Trunk angle of the sprint (cf. Fig. 3-6)")
    paths.append(plotting.save_figure(fig, out / "fig3-6_trunk_angle.png"))

    fig, ax = plotting.new_figure(8.0, 2.4)
    plotting.contact_pattern(ax, jog_contacts, row=0.0, color=JOG)
    plotting.contact_pattern(ax, sprint_contacts, row=2.0, color=SPRINT)
    ax.set_yticks([0, 1, 2, 3], ["jog R", "jog L", "sprint R", "sprint L"])
    ax.set_title("Foot contact pattern (cf. Fig. 3-7)")
    paths.append(plotting.save_figure(fig, out / "fig3-7_contact_pattern.png"))

    fig, ax = plotting.new_figure(6.0, 3.5)
    ax.plot(sprint["t"], np.degrees(sprint["qpos"][:, ir]), color=SPRINT)
    for c in sprint_contacts:
        if c.side == "R":
            k = min(int(np.searchsorted(sprint["t"], c.start)), len(sprint["t"]) - 1)
            ax.plot(sprint["t"][k], np.degrees(sprint["qpos"][k, ir]), "o", color="black", markerfacecolor="none")
    ax.set(xlabel="time [s]", ylabel="right hip flexion $\\theta_R$ [deg]",
           title="Right hip, circles at right foot contact (cf. Fig. 3-8)")
    paths.append(plotting.save_figure(fig, out / "fig3-8_right_hip.png"))
    return paths
