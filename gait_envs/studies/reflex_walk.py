"""reflex-walk: Geyer & Herr (2010) reflex walking of the musculoskeletal biped (thesis section 4.2.3).

The walk is the thesis' initial guess for its optimal walking cycles.  Writes
``summary.json`` (speed, stride length and frequency, peak vertical GRF,
metabolic rate, beside the thesis/experimental values), ``solution.npz`` (every
model step) and figures over one gait cycle from left heel strike to left heel
strike in the layout of thesis Figs. 4-2 (joint angles, moments, GRFs) and 4-3
(muscle activations).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gait_envs.commandline import json_object, positive_float
from gait_envs.controllers.reflex import MUSCLES, ReflexController, impulse_grf, load_params, walk
from gait_envs.io import write_json, write_solution
from gait_envs.models import body_weight as weight_of
from gait_envs.models.musculo import MUSCULO_BIPED

DURATION = 20.0  # s, the walk the study asks for
QUICK_DURATION = 3.0  # s, CI variant
VIDEO_FPS = 30  # frames per second of --video
HEEL_STRIKE_LOAD = 0.05  # body weights: a foot starts a stance when its vertical GRF exceeds this
MIN_STANCE = 0.1  # s: loads shorter than this (bounces) are not stances

# Thesis / experimental values (Ch. 4): speed prescribed from Kadaba et al. 1989, SL and SF from
# Chao et al. 1983 (Fig. 4-1), peak vertical GRF from Chao et al. 1983, metabolic rate Burdett et al. 1983.
REFERENCE = {
    "speed": 1.306,  # m/s
    "stride_length": 1.361,  # m
    "stride_frequency": 0.96,  # Hz
    "peak_grf_bw": [1.10, 0.08],  # mean, SD [body weights]
    "metabolic_rate": 4.7,  # W/kg
    "toe_clearance": 0.0129,  # m, mean minimum toe clearance in swing (Winter 1992, cited in thesis section 4.4)
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=positive_float, default=None,
                        help=f"seconds to walk (default {DURATION}, --quick {QUICK_DURATION})")
    parser.add_argument("--params", type=json_object, default=None,
                        help='reflex parameter overrides, a JSON object \'{"G_SOL": 1.2}\' or the path of a '
                             "JSON file holding one (names: gait_envs/data/reflex_params.json)")


def stance_starts(t: np.ndarray, fz: np.ndarray, body_weight: float) -> np.ndarray:
    """Indices of heel strikes: the vertical GRF rises above ``HEEL_STRIKE_LOAD`` BW
    and the foot then stays loaded at least ``MIN_STANCE``."""
    loaded = fz > HEEL_STRIKE_LOAD * body_weight
    rises = np.flatnonzero(loaded[1:] & ~loaded[:-1]) + 1
    dt = t[1] - t[0] if len(t) > 1 else 1.0
    need = max(int(round(MIN_STANCE / dt)), 1)
    return np.array([i for i in rises if loaded[i:i + need].all() and i + need <= len(loaded)], dtype=int)


def analyse(traj: dict[str, np.ndarray], *, body_weight: float, x_index: int, settle: float) -> dict:
    """Gait measures over the complete left strides that start after ``settle`` seconds."""
    t = traj["t"][:-1]
    strikes = stance_starts(t, traj["grf"][:, 1, 1], body_weight)
    strikes = strikes[t[strikes] >= settle] if len(strikes) > 2 else strikes
    result = {"strides": int(max(len(strikes) - 1, 0)), "left_heel_strikes": t[strikes]}
    if len(strikes) < 2:
        return result | {k: float("nan") for k in ("speed", "stride_length", "stride_frequency", "peak_grf_bw",
                                                    "metabolic_rate")}
    x = traj["qpos"][:-1, x_index]
    a, b = strikes[0], strikes[-1]
    durations = np.diff(t[strikes])
    lengths = np.diff(x[strikes])
    peaks = [traj["grf"][i:j, side, 1].max() / body_weight
             for i, j in zip(strikes[:-1], strikes[1:]) for side in range(2)]
    return result | {
        "speed": float((x[b] - x[a]) / (t[b] - t[a])),
        "stride_length": float(lengths.mean()),
        "stride_frequency": float(1.0 / durations.mean()),
        "peak_grf_bw": float(np.mean(peaks)),
        "peak_grf_bw_sd": float(np.std(peaks)),
        # W/kg; nan for a walk made without the rate (``walk(metabolic=False)``)
        "metabolic_rate": float(traj["metabolic"][a:b].mean()) if len(traj["metabolic"]) else float("nan"),
    }


def swing_clearance(model, traj: dict[str, np.ndarray], *, body_weight: float, settle: float,
                    every: int = 2) -> np.ndarray:
    """Lowest height [m] of each swinging foot's contact points, per swing after ``settle`` s.

    A swing runs between two heel strikes of a foot (``stance_starts``); its window opens 40 ms
    after the foot is furthest behind the hip (push-off) and closes when the foot is 0.1 m ahead
    of it (before it reaches for the floor), so it holds mid-swing, where a person's toe passes
    1.29 cm above the floor (Winter 1992, thesis section 4.4).  Negative: the toe scuffs into the
    floor.  Read every ``every``-th node."""
    import mujoco

    from gait_envs.models import SIDES
    from gait_envs.models.musculo import MusculoBiped

    data = mujoco.MjData(model)
    biped = MusculoBiped(model, data)
    t = traj["t"][:-1]
    nodes = np.arange(0, len(t), every)
    height, ahead = np.empty((len(nodes), 2)), np.empty((len(nodes), 2))
    for row, k in enumerate(nodes):
        data.qpos[:] = traj["qpos"][k]
        mujoco.mj_kinematics(model, data)
        for leg, side in enumerate(SIDES):
            points = biped.foot_points(side)
            height[row, leg], ahead[row, leg] = points[:, 1].min(), points[:, 0].mean() - biped.hip_position[0]
    lag = max(int(round(0.04 / (every * (t[1] - t[0])))), 1) if len(t) > 1 else 1
    out = []
    for leg in range(2):
        strikes = np.searchsorted(nodes, stance_starts(t, traj["grf"][:, leg, 1], body_weight))
        for i, j in zip(strikes[:-1], strikes[1:]):
            if t[nodes[i]] < settle:
                continue
            start = i + int(np.argmin(ahead[i:j, leg])) + lag
            reach = np.flatnonzero(ahead[start:j, leg] > 0.1)
            if len(reach) and reach[0] > 0:  # a foot already ahead 40 ms after push-off has no window
                out.append(height[start:start + reach[0], leg].min())
    return np.asarray(out, dtype=float)


def left_foot_grf(traj: dict, *, body_mass: float, gravity: float) -> np.ndarray:
    """Left-foot GRF (x, z) [N] per interval: the momentum-based total split by the sampled
    vertical load shares (exact in single stance)."""
    total = impulse_grf(traj, body_mass=body_mass, gravity=gravity)
    fz = np.maximum(traj["grf"][:, :, 1], 0.0)
    share = np.divide(fz[:, 1], fz.sum(axis=1), out=np.zeros(len(fz)), where=fz.sum(axis=1) > 1e-6)
    return total * share[:, None]


def plot_cycle(traj: dict, cycle: tuple[int, int], *, model, body_weight: float, out: Path) -> list[Path]:
    """Figs. 4-2 (angles, moments, GRFs) and 4-3 (activations) of the left leg over one cycle."""
    from matplotlib.figure import Figure

    from gait_envs.plotting import save_figure

    gravity = -float(model.opt.gravity[2])
    i, j = cycle
    gait = np.linspace(0.0, 100.0, j - i)
    deg = np.degrees
    joints = ("ankle_L", "knee_L", "hip_L")
    fig = Figure(figsize=(11, 8), layout="constrained")
    axes = fig.subplots(3, 3, sharex=True)
    for row, name in enumerate(joints):
        q, d = model.joint(name).qposadr[0], model.joint(name).dofadr[0]
        axes[row, 0].plot(gait, deg(traj["qpos"][i:j, q]))
        axes[row, 0].set_ylabel(f"{name.split('_')[0]} angle (deg)")
        axes[row, 1].plot(gait, traj["moment"][i:j, d] / (body_weight / gravity))
        axes[row, 1].set_ylabel(f"{name.split('_')[0]} moment (N m/kg)")
    axes[0, 2].plot(gait, deg(traj["qpos"][i:j, model.joint("theta_t").qposadr[0]]))
    axes[0, 2].set_ylabel("trunk angle (deg)")
    left = left_foot_grf(traj, body_mass=body_weight / gravity, gravity=gravity)
    axes[1, 2].plot(gait, left[i:j, 0] / body_weight)
    axes[1, 2].set_ylabel("GRF x (BW), from momentum")
    axes[2, 2].plot(gait, traj["grf"][i:j, 1, 1] / body_weight)
    axes[2, 2].axhline(REFERENCE["peak_grf_bw"][0], color="gray", ls="--", lw=0.8)
    axes[2, 2].set_ylabel("GRF y (BW)")
    for ax in axes[-1]:
        ax.set_xlabel("% gait cycle (left heel strike)")
    fig.suptitle("Reflex walking: left leg over one gait cycle (cf. thesis Fig. 4-2)")
    kin = save_figure(fig, out / "gait_cycle.png", dpi=110)

    names = ReflexController.actuator_names
    fig = Figure(figsize=(9, 8), layout="constrained")
    axes = fig.subplots(4, 2, sharex=True, sharey=True)
    for k, muscle in enumerate(MUSCLES):
        ax = axes.flat[k]
        ax.plot(gait, traj["activation"][i:j, names.index(f"{muscle}_L")])
        ax.set_title(muscle, fontsize=9)
        ax.set_ylim(0, 1)
    for ax in axes[-1]:
        ax.set_xlabel("% gait cycle")
    fig.suptitle("Muscle activations, left leg (cf. thesis Fig. 4-3)")
    act = save_figure(fig, out / "activations.png", dpi=110)
    return [kin, act]


def run(args: argparse.Namespace) -> dict:
    from gait_envs.models import load_model

    duration = args.duration if args.duration is not None else (QUICK_DURATION if args.quick else DURATION)
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"--duration must be a positive number of seconds, got {duration!r}")
    params = load_params(args.params or {})  # unknown names raise here, before anything is written
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = load_model(MUSCULO_BIPED)
    body_weight = weight_of(model)
    traj = walk(model, duration=duration, params=params,
                progress=lambda t: print(f"reflex-walk: {t:.0f}/{duration:.0f} s", file=sys.stderr, flush=True))
    walked = float(traj["duration"])
    metrics = analyse(traj, body_weight=body_weight, x_index=model.joint("x").qposadr[0],
                      settle=min(5.0, 0.3 * walked))
    write_solution(out / "solution.npz", t=traj["t"], qpos=traj["qpos"], qvel=traj["qvel"], act=traj["act"],
                   ctrl=traj["ctrl"], timestep=model.opt.timestep, model=MUSCULO_BIPED, grf=traj["grf"],
                   activation=traj["activation"])
    figures = []
    strikes = stance_starts(traj["t"][:-1], traj["grf"][:, 1, 1], body_weight)
    if len(strikes) >= 2:
        figures = [p.name for p in plot_cycle(traj, (strikes[-2], strikes[-1]), model=model,
                                              body_weight=body_weight, out=out)]
    clearance = swing_clearance(model, traj, body_weight=body_weight, settle=min(5.0, 0.3 * walked))
    gravity = -float(model.opt.gravity[2])
    applied = impulse_grf(traj, body_mass=body_weight / gravity, gravity=gravity)
    sampled = traj["grf"].sum(axis=1)
    summary = {
        "study": "reflex-walk",
        "speed": metrics["speed"],
        "stride_length": metrics["stride_length"],
        "stride_frequency": metrics["stride_frequency"],
        "peak_grf_bw": metrics["peak_grf_bw"],
        "peak_grf_bw_sd": metrics.get("peak_grf_bw_sd", float("nan")),
        "metabolic_rate": metrics["metabolic_rate"],
        "duration": walked,
        "fell": bool(traj["fell"]),
        "strides_analysed": metrics["strides"],
        # lowest mid-swing toe height per swing (swing_clearance); < 0: the toe scuffs into the floor
        "toe_clearance": {"min": float(clearance.min()) if len(clearance) else None,
                          "mean": float(clearance.mean()) if len(clearance) else None, "swings": len(clearance)},
        # Mean |contact law at the nodes - force the integrator applied| over the walk [BW]: the
        # stance-foot friction is not resolved at the 0.5 ms step (docs/model-notes.md).
        "grf_sampling_error_bw": {"x": float(np.mean(np.abs(sampled[:, 0] - applied[:, 0])) / body_weight),
                                  "z": float(np.mean(np.abs(sampled[:, 1] - applied[:, 1])) / body_weight)},
        "reference": REFERENCE,
        "units": {"speed": "m/s", "stride_length": "m", "stride_frequency": "Hz", "peak_grf_bw": "body weights",
                  "metabolic_rate": "W/kg", "duration": "s", "toe_clearance": "m"},
        "params": params,
        "figures": figures,
    }
    if args.video is not None:
        from gait_envs.video import write_video

        summary["video"] = str(write_video(Path(args.video), model, traj["t"], traj["qpos"], fps=VIDEO_FPS,
                                           width=640, height=480))
    write_json(out / "summary.json", summary)
    return summary
