"""Time-optimal sprint of the SLIP biped from rest over 20 m (thesis Ch. 3, eqs. 3.14-3.28).

Minimise t_f subject to the model's dynamics (multiple shooting, 40 Hz nodes), the
actuator bounds (x ``--bounds-scale``), Appendix A's coordinate bounds, zero initial
velocities and leg lengths 1.0 m, and the trunk COM at x = 0 at the start and at
x = ``--distance`` at t_f.  The initial guess is the PD jog resampled at the nodes.
Writes summary.json, solution.npz (the sprint), jog.npz and figures mirroring
Figs. 3-2..3-8 to ``--out``.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import casadi as ca
import mujoco
import numpy as np

from gait_envs.io import read_solution, write_json, write_solution
from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.models.slip import SIDES, SlipBiped
from optimizers import FinalTime, Guess, MultipleShooting, ShootingProblem, SolverOptions, resample, solve
from optimizers.ipopt import default_threads
from optimizers.shooting import solution_arrays

THESIS = {  # Ch. 3 results (§3.3, §3.4)
    "finish_time": 2.79, "jog_finish_time": 6.64, "top_speed": 8.5, "steps": 21, "mean_contact_time": 0.065,
    "initial_trunk_lean_deg": 90.0, "min_trunk_lean_deg": 35.0, "min_trunk_lean_time": 1.97,
    "net_horizontal_impulse_bw_s": 1.011, "fourth_step_propulsive_impulse_bw_s": 0.167,
    "finish_time_bounds_plus_10pct": 2.65, "finish_time_bounds_minus_10pct": 2.93,
}
X_MARGIN = (0.5, 1.0)  # m, x in [-0.5, distance + 1] (Appendix A: [-0.5, 21] for 20 m)
HIP_HEIGHT = (0.7, 1.3)  # m, Appendix A bounds on y
# Generalised-speed bounds: for scaling only (the thesis set them wide enough never to be active).
SPEED_BOUNDS = {"x": (-3.0, 15.0), "y": (-5.0, 5.0), "l_R": (-10.0, 10.0), "l_L": (-10.0, 10.0),
                "theta_t": (-20.0, 20.0), "theta_R": (-40.0, 40.0), "theta_L": (-40.0, 40.0)}  # m/s, rad/s
CONTACT_THRESHOLD = 0.01  # body weights: vertical GRF above this marks a foot contact
QUICK = {"distance": 3.0, "nodes_per_second": 20.0, "substeps": 50, "max_iterations": 100}  # 1 ms RK4 at the jog


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--distance", type=float, default=20.0, help="sprint distance [m] (20)")
    parser.add_argument("--bounds-scale", type=float, default=1.0, help="actuator bounds factor (thesis: 0.9, 1.1)")
    parser.add_argument("--nodes-per-second", type=float, default=40.0, help="node rate of the jog resampling [Hz]")
    parser.add_argument("--substeps", type=int, default=25, help="RK4 steps per shooting interval")
    parser.add_argument("--max-iterations", type=int, default=3000)
    parser.add_argument("--max-wall-time", type=float, default=1e20, help="IPOPT wall-time limit [s]")
    parser.add_argument("--threads", type=int, default=default_threads(), help="rollout threads")
    parser.add_argument("--resume", action="store_true", help="continue from --out's checkpoint")
    parser.add_argument("--multistart", type=int, default=0, help="re-optimisations from the perturbed optimum")
    parser.add_argument("--noise", type=float, default=0.01, help="multi-start noise amplitude (scaled units)")


# --- problem ---------------------------------------------------------------------------
def trunk_com_x(model: mujoco.MjModel):
    """Trunk COM x = x - z_t sin(theta_t) (Appendix A geometry, z_t from the MJCF) as a
    function of the state vector."""
    z_t = float(model.body_ipos[model.body("trunk").id][2])
    ix, it = (int(model.joint(n).qposadr[0]) for n in ("x", "theta_t"))
    return lambda s: s[ix] - z_t * ca.sin(s[it])


def sprint_problem(model: mujoco.MjModel, *, n_nodes: int, distance: float, substeps: int,
                   final_time_max: float) -> ShootingProblem:
    """Eqs. 3.23-3.28 on the SLIP biped (controls already scaled in ``model``)."""
    if not (np.isfinite(distance) and distance > 0):
        raise ValueError(f"distance must be a positive number of metres, got {distance!r}")
    p = ShootingProblem(model, n_nodes=n_nodes, substeps=substeps, final_time_bounds=(0.05 * final_time_max,
                                                                                         final_time_max))
    p.bound_state("qpos.x", -X_MARGIN[0], distance + X_MARGIN[1])
    p.bound_state("qpos.y", *HIP_HEIGHT)
    for joint, bounds in SPEED_BOUNDS.items():
        p.bound_state(f"qvel.{joint}", *bounds)
        p.fix_state(f"qvel.{joint}", 0.0, nodes=0)
    for side in SIDES:
        p.fix_state(f"qpos.l_{side}", 1.0, nodes=0)
    com = trunk_com_x(model)
    p.add_node_constraint("trunk COM x at start", com, node=0, lower=0.0)
    p.add_node_constraint("trunk COM x at finish", com, node=-1, lower=distance)
    p.add_objective(FinalTime())
    return p


def jog_trajectory(distance: float) -> dict:
    """The PD jog (initial guess, §3.2.5) as solution arrays plus its finish time."""
    from gait_envs.controllers.jog import JogConfig, run_jog

    result = run_jog(distance=distance, config=JogConfig())
    sol = dict(result.solution())
    sol["finish_time"] = float(result.finish_time)
    return sol


def guess_from(trajectory: dict, n_nodes: int, layout) -> Guess:
    """The trajectory resampled at ``n_nodes`` nodes up to its finish time."""
    states = np.hstack([trajectory["qpos"], trajectory["qvel"], trajectory["act"]])
    g = resample(trajectory["t"], states, trajectory["ctrl"], n_nodes=n_nodes,
                 final_time=trajectory["finish_time"])
    return g


# --- analysis --------------------------------------------------------------------------
def resimulate(model: mujoco.MjModel, sol: dict) -> dict:
    """Steps every interval of a solution with plain mj_step from its start node, recording
    time, qpos, qvel and the GRFs at every integrator step; also the defect per node."""
    data = mujoco.MjData(model)
    biped = SlipBiped(model, data)
    ts, qs, vs, grf = [], [], [], []
    defects = []
    for j in range(len(sol["t"]) - 1):
        data.qpos[:], data.qvel[:] = sol["qpos"][j], sol["qvel"][j]
        if model.na:
            data.act[:] = sol["act"][j]
        data.time = sol["t"][j]
        data.ctrl[:] = sol["ctrl"][j]
        model.opt.timestep = float(sol["timestep"][j])
        steps = int(round((sol["t"][j + 1] - sol["t"][j]) / sol["timestep"][j]))
        for _ in range(steps):
            mujoco.mj_forward(model, data)
            ts.append(data.time)
            qs.append(data.qpos.copy())
            vs.append(data.qvel.copy())
            grf.append(np.concatenate([biped.contact_force(s) for s in SIDES]))
            mujoco.mj_step(model, data)
        end = np.concatenate([data.qpos, data.qvel, data.act])
        node = np.concatenate([sol["qpos"][j + 1], sol["qvel"][j + 1], sol["act"][j + 1]])
        defects.append(np.max(np.abs(end - node)))
    return {"t": np.array(ts), "qpos": np.array(qs), "qvel": np.array(vs), "grf": np.array(grf),
            "defects": np.array(defects), "weight": biped.body_weight}


def contact_phases(t: np.ndarray, fz: np.ndarray, weight: float) -> list[tuple[int, int]]:
    """(first, last) sample indices of each contact phase of one foot."""
    on = fz > CONTACT_THRESHOLD * weight
    edges = np.diff(on.astype(int))
    starts = list(np.flatnonzero(edges == 1) + 1)
    ends = list(np.flatnonzero(edges == -1))
    if on[0]:
        starts.insert(0, 0)
    if on[-1]:
        ends.append(len(on) - 1)
    return list(zip(starts, ends))


def gait_metrics(model: mujoco.MjModel, sol: dict, sim: dict, distance: float) -> dict:
    """The §3.3 measures of a trajectory (sim = ``resimulate``'s output)."""
    t, q, v, grf, bw = sim["t"], sim["qpos"], sim["qvel"], sim["grf"], sim["weight"]
    dt = np.diff(np.append(t, t[-1] + (t[-1] - t[-2])))
    idx = {n: int(model.joint(n).qposadr[0]) for n in ("x", "theta_t", "theta_R")}
    contacts = []
    for k, side in enumerate(SIDES):
        for a, b in contact_phases(t, grf[:, 2 * k + 1], bw):
            fx = grf[a:b + 1, 2 * k]
            contacts.append({"side": side, "start": float(t[a]), "end": float(t[b] + dt[b]),
                             "duration": float(t[b] + dt[b] - t[a]),
                             "net_impulse_bw_s": float(np.sum(fx * dt[a:b + 1]) / bw),
                             "propulsive_impulse_bw_s": float(np.sum(np.maximum(fx, 0) * dt[a:b + 1]) / bw)})
    contacts.sort(key=lambda c: c["start"])
    lean = -np.degrees(q[:, idx["theta_t"]])
    # Minimum lean away from the start and the finishing dive: over the middle of the race.
    inner = (t > 0.2 * t[-1]) & (t < 0.95 * t[-1])
    i_min = int(np.flatnonzero(inner)[np.argmin(lean[inner])]) if inner.any() else int(np.argmin(lean))
    net = float(np.sum((grf[:, 0] + grf[:, 2]) * dt) / bw)
    return {
        "finish_time": float(sol["t"][-1]),
        "top_speed": float(np.max(v[:, idx["x"]])),
        "steps": len(contacts),
        "mean_contact_time": float(np.mean([c["duration"] for c in contacts])) if contacts else float("nan"),
        "initial_trunk_lean_deg": float(lean[0]),
        "min_trunk_lean_deg": float(lean[i_min]),
        "min_trunk_lean_time": float(t[i_min]),
        "net_horizontal_impulse_bw_s": net,
        "fourth_step_propulsive_impulse_bw_s": contacts[3]["propulsive_impulse_bw_s"] if len(contacts) > 3
        else float("nan"),
        "contacts": contacts,
    }


# --- study -----------------------------------------------------------------------------
def _settings(args) -> dict:
    s = {"distance": args.distance, "nodes_per_second": args.nodes_per_second, "substeps": args.substeps,
         "max_iterations": args.max_iterations}
    if args.quick:
        s.update(QUICK)
    return s


def run(args) -> dict:
    start = time.perf_counter()
    s = _settings(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not (np.isfinite(args.bounds_scale) and args.bounds_scale > 0):
        raise ValueError(f"--bounds-scale must be a positive number, got {args.bounds_scale!r}")
    if not (np.isfinite(s["distance"]) and s["distance"] > 0):
        raise ValueError(f"--distance must be a positive number of metres, got {s['distance']!r}")
    if not (np.isfinite(s["nodes_per_second"]) and s["nodes_per_second"] > 0):
        raise ValueError(f"--nodes-per-second must be positive, got {s['nodes_per_second']!r}")

    jog = jog_trajectory(s["distance"])
    write_solution(out / "jog.npz", **{k: jog[k] for k in ("t", "qpos", "qvel", "act", "ctrl", "timestep")},
                   model=SLIP_BIPED)
    jog_time = jog["finish_time"]
    n_nodes = max(2, int(round(s["nodes_per_second"] * jog_time)))
    print(f"jog: {s['distance']:g} m in {jog_time:.3f} s; {n_nodes} nodes", flush=True)

    model = load_model(SLIP_BIPED)
    model.actuator_ctrlrange[:] *= args.bounds_scale
    problem = sprint_problem(model, n_nodes=n_nodes, distance=s["distance"], substeps=s["substeps"],
                             final_time_max=1.25 * jog_time)
    guess = guess_from(jog, n_nodes, problem.layout)
    guess.controls = np.clip(guess.controls, problem.control_lower, problem.control_upper)
    shooting = MultipleShooting(problem, threads=args.threads)
    options = SolverOptions(max_iterations=s["max_iterations"], max_wall_time=args.max_wall_time)
    result = solve(shooting, guess, options, out_dir=out, resume=args.resume)
    sol = solution_arrays(shooting, result.w)
    write_solution(out / "solution.npz", **sol, model=SLIP_BIPED, substeps=np.array(problem.substeps))

    multistart = []
    for k in range(args.multistart):
        rng = np.random.default_rng(k)
        w = np.clip(result.w + rng.uniform(-args.noise, args.noise, size=result.w.shape),
                    shooting.scaled_lower, shooting.scaled_upper)
        tf, st, u = shooting.unpack(shooting.unscale(w))
        r = solve(shooting, Guess(tf, st, u), replace(options, checkpoint_every=0), out_dir=None)
        multistart.append({"seed": k, "finish_time": r.objective, "max_defect": r.max_defect, "status": r.status})
        print(f"multi-start {k}: {r.status}, t_f = {r.objective:.4f} s, max defect {r.max_defect:.2e}", flush=True)

    sim_model = load_model(SLIP_BIPED)
    sim_model.actuator_ctrlrange[:] *= args.bounds_scale
    sim = resimulate(sim_model, sol)
    jog_sim = resimulate(load_model(SLIP_BIPED), read_solution(out / "jog.npz"))
    metrics = gait_metrics(sim_model, sol, sim, s["distance"])
    jog_metrics = gait_metrics(sim_model, {"t": np.array([0.0, jog_time])}, jog_sim, s["distance"])
    speed_active = _active_speed_bounds(shooting, result.w)
    summary = {
        **{k: v for k, v in metrics.items() if k != "contacts"},
        "max_continuity_violation": result.max_defect,
        "max_continuity_violation_mj_step": float(np.max(sim["defects"])),
        "iterations": result.iterations,
        "status": result.status,
        "success": result.success,
        "wall_time": time.perf_counter() - start,
        "solver_wall_time": result.wall_time,
        "jog_finish_time": jog_time,
        "jog": {k: v for k, v in jog_metrics.items() if k not in ("contacts", "finish_time")},
        "n_nodes": n_nodes,
        "substeps": problem.substeps,
        "distance": s["distance"],
        "bounds_scale": args.bounds_scale,
        "threads": args.threads,
        "active_speed_bounds": speed_active,
        "multistart": multistart,
        "contacts": metrics["contacts"],
        "thesis": THESIS,
        "quick": bool(args.quick),
    }
    write_json(out / "summary.json", summary)
    from gait_envs.studies import sprint_figures

    sprint_figures.write_all(out, model=sim_model, jog=jog_sim, sprint=sim,
                             jog_metrics=jog_metrics, sprint_metrics=metrics)
    if args.video is not None:
        sprint_figures.video(args.video, sim_model, sol)
    shooting.close()
    return summary


def _active_speed_bounds(shooting: MultipleShooting, w: np.ndarray) -> int:
    """Generalised-speed bounds active at the optimum (after the fixed first node)."""
    _, s, _ = shooting.unpack(w)
    _, lo, _ = shooting.unpack(shooting.scaled_lower)
    _, hi, _ = shooting.unpack(shooting.scaled_upper)
    layout = shooting.problem.layout
    cols = [k for k, n in enumerate(layout.state_names) if n.startswith("qvel.")]
    sub = s[1:, cols]
    return int(np.sum((sub <= lo[1:, cols] + 1e-4) | (sub >= hi[1:, cols] - 1e-4)))
