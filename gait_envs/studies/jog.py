"""PD "jog" of the SLIP biped from rest over 20 m: the thesis' initial guess (§3.2.5, Figs. 3-2..3-7).

Runs ``run_jog`` (a ``Sprint20m-v0`` episode under the Raibert-style PD controller),
replays its solution with plain ``mj_step`` at a fifth of the timestep for GRFs, and writes
``summary.json`` (finish time, steps, contact times, top speed, per-step impulses, the
thesis' values beside them, the config), ``solution.npz`` and Fig. 3-2/3-3/3-4/3-5/3-7
look-alikes to ``--out``; ``--video`` writes an MP4.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np

from gait_envs import gait, plotting
from gait_envs.controllers.jog import JogConfig, run_jog
from gait_envs.gait import REPLAY_SUBSTEPS, resimulate
from gait_envs.io import write_json, write_solution
from gait_envs.models import load_model

THESIS = {  # §3.2.5, §3.3, §3.4, Fig. 3-3
    "finish_time": 6.64, "foot_contacts": 22, "mean_contact_time": 0.210, "top_speed": 4.3,
    "time_to_top_speed": 4.3, "net_horizontal_impulse_bw_s": 0.447, "fourth_step_propulsive_impulse_bw_s": 0.043,
}
QUICK_DISTANCE = 5.0  # m, the CI variant
UNITS = {
    "distance": "m", "finish_time": "s (trunk COM crossing the line, interpolated)", "duration": "s",
    "top_speed": "m/s (hip, forward)", "time_to_top_speed": "s",
    "foot_contacts": "count (vertical GRF > 0.01 BW for > 10 ms)", "mean_contact_time": "s",
    "*_trunk_lean_deg": "deg, -theta_t: positive = trunk leaning forward", "min_trunk_lean_time": "s",
    "*_impulse_bw_s": "body weight x s; horizontal: + forward", "min_vertical_grf_n": "N (negative = floor pulls)",
    "mean_speed_last_second": "m/s", "control_period": "s", "nodes": "control nodes of the jog",
    "guess_nodes": "nodes of the sprint's initial guess (40 Hz on the jog's clock)",
    "guess_variables": "NLP variables of that guess: t_f + 14 states per node + 4 controls per interval",
    "wall_time": "s",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--distance", type=float, default=20.0, help="distance to jog [m] (20; --quick: 5)")
    parser.add_argument("--config", type=Path, default=None,
                        help="JSON file of JogConfig fields overriding the defaults")


def load_config(path: Path | None) -> JogConfig:
    """JogConfig from a JSON object of field overrides (None: the defaults)."""
    if path is None:
        return JogConfig()
    overrides = json.loads(Path(path).read_text())
    known = {f.name for f in fields(JogConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown JogConfig fields in {path}: {unknown}; known: {sorted(known)}")
    return JogConfig(**overrides)


def jog_summary(result, fine: dict, distance: float) -> tuple[dict, list]:
    """The §3.3 measures of a jog from its sub-stepped replay ``fine``; (summary, contacts)."""
    model = load_model(result.model_file)
    metrics, contacts = gait.gait_metrics(model, fine, result.body_weight)
    speed = fine["qvel"][:, model.joint("x").dofadr[0]]
    summary = {
        "distance": distance,
        "finished": result.finish_time is not None,
        "fell": result.fell,
        **metrics,
        "finish_time": result.finish_time,
        "mean_speed_last_second": float(np.mean(speed[fine["t"] >= fine["t"][-1] - 1.0])),
    }
    return summary, contacts


def write_figures(out: Path, model, result, fine: dict, contacts: list) -> list[Path]:
    """Figs. 3-2 (stick figure), 3-3 (hip velocity), 3-4 (GRFs), 3-5 (step impulses), 3-7 (contacts)."""
    ix = model.joint("x").dofadr[0]
    paths = []
    x_end = float(result.qpos[-1, model.joint("x").qposadr[0]])
    fig = plotting.Figure(figsize=(8.0, 1.9 * plotting.panel_rows(x_end)), layout="constrained")
    plotting.stick_figure_panels(fig, model, result.t, result.qpos, every=0.125, color="0.35",
                                 title="PD jog, frames every 125 ms (cf. Fig. 3-2, top):")
    paths.append(plotting.save_figure(fig, out / "fig3-2_stick_figure.png"))
    fig, ax = plotting.new_figure()
    plotting.hip_velocity(ax, fine["t"], fine["qvel"][:, ix], label="PD jog")
    ax.set_title("Hip forward velocity (cf. Fig. 3-3, grey)")
    paths.append(plotting.save_figure(fig, out / "fig3-3_hip_velocity.png"))
    fig, ax = plotting.new_figure()
    plotting.ground_reaction_forces(ax, fine["t"], fine["grf"], result.body_weight)
    ax.set_title("GRF: horizontal solid, vertical dashed; L grey, R black (cf. Fig. 3-4, top)")
    paths.append(plotting.save_figure(fig, out / "fig3-4_grf.png"))
    fig, ax = plotting.new_figure()
    plotting.step_impulses(ax, contacts, filled=False)
    ax.legend(frameon=False)
    ax.set_title("Net horizontal GRF impulse per step (cf. Fig. 3-5, unfilled)")
    paths.append(plotting.save_figure(fig, out / "fig3-5_step_impulses.png"))
    fig, ax = plotting.new_figure(7.0, 1.8)
    plotting.contact_pattern(ax, contacts, color="0.55")
    ax.set_title("Foot contact pattern (cf. Fig. 3-7, grey)")
    paths.append(plotting.save_figure(fig, out / "fig3-7_contact_pattern.png"))
    return paths


def run(args) -> dict:
    start = time.perf_counter()
    distance = QUICK_DISTANCE if args.quick else args.distance
    if not (np.isfinite(distance) and distance > 0):
        raise ValueError(f"--distance must be a positive number of metres, got {distance!r}")
    config = load_config(args.config)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    result = run_jog(distance=distance, config=config)
    if result.finish_time is None:
        raise RuntimeError(f"the PD jog did not finish {distance:g} m (fell: {result.fell}, "
                           f"stopped at t = {result.t[-1]:.2f} s); check the JogConfig")
    solution = result.solution()
    write_solution(out / "solution.npz", **solution)
    model = load_model(result.model_file)
    fine = resimulate(model, solution, substeps=REPLAY_SUBSTEPS)
    summary, contacts = jog_summary(result, fine, distance)
    summary["thesis"] = THESIS if distance == 20.0 else None  # the thesis' jog is the 20 m one
    summary["quick"] = bool(args.quick)
    guess_nodes = int(np.floor(result.t[-1] * 40.0 + 1e-6)) + 1  # studies.sprint20m.jog_guess at 40 Hz
    summary["guess_nodes"] = guess_nodes
    summary["guess_variables"] = 1 + guess_nodes * (model.nq + model.nv) + (guess_nodes - 1) * model.nu
    summary["audit"] = gait.contact_audit(model, fine)
    summary["steps_table"] = gait.step_table(model, fine, contacts)
    summary["units"] = UNITS
    summary["config"] = asdict(config)
    summary["control_period"] = float(result.t[1] - result.t[0])
    summary["nodes"] = len(result.t)
    summary["figures"] = [p.name for p in write_figures(out, model, result, fine, contacts)]
    if args.video is not None:
        from gait_envs.video import write_video

        write_video(args.video, model, result.t, result.qpos)
        summary["video"] = str(args.video)
    summary["wall_time"] = time.perf_counter() - start
    write_json(out / "summary.json", summary)
    return summary
