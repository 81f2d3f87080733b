"""Time-optimal sprint of the SLIP biped from rest over 20 m (thesis Ch. 3, eqs. 3.14-3.28).

Minimise t_f subject to the model's dynamics (multiple shooting, 40 Hz nodes on the PD
jog's clock), the actuator bounds (x ``--bounds-scale``), Appendix A's coordinate bounds,
a standing start at rest (zero velocities, leg lengths 1.0 m, the feet carrying 0.9-1.1 body
weights, neither deeper than one foot standing alone), and the trunk COM at x = 0 at the
start and at x >= ``--distance`` at t_f.  The initial guess is the PD jog at its own control
nodes (so it starts dynamically consistent), or ``--warm-start`` a saved solution.
``optimizers.driver.StageDriver`` solves it in stages: each stage bounds t_f by its feasible
start's t_f and takes just enough RK4 substeps per interval for dt <= the MJCF's step there;
``--max-wall-time`` caps the solving.  This module is the declaration and its report.
Writes summary.json, solution.npz (the sprint), solution_verified.npz (the same t_f at
``--verify-timestep``), jog.npz and figures mirroring Figs. 3-2..3-8 to ``--out``;
``--variants`` runs the thesis' three variants from the base optimum.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace
from functools import partial
from pathlib import Path

import casadi as ca
import mujoco
import numpy as np

from gait_envs.contact import MARHEFKA_ORIN, ContactParameters, tension_free
from gait_envs.controllers.jog import JogResult, run_jog
from gait_envs.gait import REPLAY_SUBSTEPS, contact_audit, gait_metrics, resimulate, step_table
from gait_envs.gait import trunk_com_x as trunk_com_x_np
from gait_envs.io import read_json, read_solution, write_json, write_solution
from gait_envs.models import SLIP_BIPED, body_weight, load_model
from gait_envs.optimizers import (FinalTime, Guess, MultipleShooting, ShootingProblem, SolverOptions, StageDriver,
                                  StageSettings, project_result, resample, solution_arrays, solution_guess, solve)
from gait_envs.optimizers.diagnostics import active_bounds, active_node_constraints, replay_defects
from gait_envs.optimizers.ipopt import default_threads
from gait_envs.studies.jog import load_config

THESIS = {  # Ch. 3 results (§3.3, §3.4)
    "finish_time": 2.79, "jog_finish_time": 6.64, "top_speed": 8.5, "foot_contacts": 21, "mean_contact_time": 0.065,
    "initial_trunk_lean_deg": 90.0, "min_trunk_lean_deg": 35.0, "min_trunk_lean_time": 1.97,
    "net_horizontal_impulse_bw_s": 1.011, "fourth_step_propulsive_impulse_bw_s": 0.167,
    "finish_time_bounds_plus_10pct": 2.65, "finish_time_bounds_minus_10pct": 2.93, "finish_time_15m": 2.23,
}
X_MARGIN = (0.5, 1.0)  # m, x in [-0.5, distance + 1] (Appendix A: [-0.5, 21] for 20 m)
HIP_HEIGHT = (0.7, 1.3)  # m, Appendix A bounds on y
# Generalised-speed bounds: for scaling only (the thesis set them wide enough never to be active).
SPEED_BOUNDS = {"x": (-3.0, 15.0), "y": (-5.0, 5.0), "l_R": (-10.0, 10.0), "l_L": (-10.0, 10.0),
                "theta_t": (-20.0, 20.0), "theta_R": (-40.0, 40.0), "theta_L": (-40.0, 40.0)}  # m/s, rad/s
PROJECTION_TOLERANCE = 1e-7  # max violation after a Newton projection [m, rad, m/s, rad/s]: FD Jacobians stall near 5e-9 on a 20 m jog
QUICK = {"distance": 1.0, "max_iterations": 30, "stage_iterations": 15}
MAX_WALL_TIME = 660.0  # s of solving: IPOPT stops and no new stage starts after this (issue 9: <= 15 min in all)
VARIANTS = {  # name: (bounds scale, distance [m], thesis finish time [s]) (§3.4)
    "sprint20m_bounds110": (1.1, 20.0, 2.65),
    "sprint20m_bounds090": (0.9, 20.0, 2.93),
    "sprint15m": (1.0, 15.0, 2.23),
}
SLOW_DOWN = (1.0, 1.03, 1.06, 1.1, 1.15, 1.2, 1.3)  # time factors tried on a warm start that does not project
UNITS = {
    "finish_time": "s", "duration": "s", "top_speed": "m/s (hip, forward)", "time_to_top_speed": "s",
    "foot_contacts": "count (vertical GRF > 0.01 BW for > 10 ms)", "mean_contact_time": "s",
    "initial_trunk_lean_deg": "deg, -theta_t: positive = trunk leaning forward",
    "min_trunk_lean_deg": "deg, -theta_t: positive = trunk leaning forward", "min_trunk_lean_time": "s",
    "*_impulse_bw_s": "body weight x s; horizontal: + forward", "min_vertical_grf_n": "N (negative = floor pulls)",
    "max_continuity_violation*": "max |defect| over states [m, rad, m/s, rad/s]", "wall_time": "s",
    "timestep": "s", "distance": "m", "n_variables": "NLP variables (t_f, node states, interval controls)",
    "audit.max_friction_cone_excess_n": "N, max over samples of |GRF_x| - mu GRF_y",
    "audit.start_vertical_grf_bw": "body weights", "audit.start_max_penetration_m": "m",
    "steps_table.mean_hip_speed": "m/s, touchdown to next touchdown", "steps_table.contact_time": "s",
}
# IPOPT settings for a guess that is feasible and sits on control bounds (model-notes, Time-optimal sprint).
SOLVER = SolverOptions(bound_push=1e-6, bound_frac=1e-6, mu_init=1e-3, second_order_corrections=0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--distance", type=float, default=20.0, help="sprint distance [m] (20; --quick: 1)")
    parser.add_argument("--bounds-scale", type=float, default=1.0, help="actuator bounds factor (thesis: 0.9, 1.1)")
    parser.add_argument("--nodes-per-second", type=float, default=40.0,
                        help="node rate on the jog's clock [Hz]; at 40 (the jog's control rate) the guess is "
                             "the jog's own nodes, without defects")
    parser.add_argument("--max-iterations", type=int, default=600, help="IPOPT iterations over all stages")
    parser.add_argument("--stage-iterations", type=int, default=250,
                        help="IPOPT iterations per stage, between Newton projections (0: one stage)")
    parser.add_argument("--max-wall-time", type=float, default=MAX_WALL_TIME,
                        help="seconds of solving after which IPOPT stops and no new stage starts (inf: no limit)")
    parser.add_argument("--threads", type=int, default=default_threads(), help="rollout threads")
    parser.add_argument("--hessian", choices=("limited-memory", "block-bfgs"), default=SOLVER.hessian,
                        help="IPOPT's Hessian approximation (optimizers.SolverOptions.hessian)")
    parser.add_argument("--resume", action="store_true", help="continue after --out's last finished stage")
    parser.add_argument("--multistart", type=int, default=0, help="re-optimisations from the perturbed optimum")
    parser.add_argument("--noise", type=float, default=0.01, help="multi-start noise amplitude (scaled units)")
    parser.add_argument("--multistart-iterations", type=int, default=100, help="IPOPT iterations per multi-start")
    parser.add_argument("--verify-timestep", type=float, default=5e-5,
                        help="project the optimum, t_f held, onto RK4 at this finer step [s] (0: skip)")
    parser.add_argument("--jog-config", type=Path, default=None,
                        help="JSON file of JogConfig fields for the PD jog that makes the initial guess")
    parser.add_argument("--warm-start", type=Path, default=None,
                        help="start from this solution.npz (e.g. the 20 m optimum) instead of the PD jog; "
                             "cut at the finish for a shorter --distance, controls clipped to the bounds")
    parser.add_argument("--variants", action="store_true",
                        help="the thesis' three variants (bounds x1.1, x0.9, 15 m), each warm-started from "
                             "OUT/sprint20m/solution.npz (solved first unless --resume finds it), into "
                             "OUT/sprint20m_bounds110, OUT/sprint20m_bounds090, OUT/sprint15m")


# --- problem ---------------------------------------------------------------------------
def trunk_com_x(model: mujoco.MjModel):
    """Trunk COM x = x - z_t sin(theta_t) (Appendix A geometry, z_t from the MJCF) as a
    function of the state vector."""
    z_t = float(model.body_ipos[model.body("trunk").id][2])
    ix, it = (int(model.joint(n).qposadr[0]) for n in ("x", "theta_t"))
    return lambda s: s[ix] - z_t * ca.sin(s[it])


STANDING_LOAD = (0.9, 1.1)  # body weights: total vertical GRF of the standing start (issue 9)


def foot_height(model: mujoco.MjModel, side: str):
    """Foot height above the floor y - l cos(theta_leg) (Appendix A geometry: the foot is ``l``
    from the hip along the leg) as a function of the state vector."""
    iy, il, ith = (int(model.joint(n).qposadr[0]) for n in ("y", f"l_{side}", f"theta_{side}"))
    return lambda s: s[iy] - s[il] * ca.cos(s[ith])


def resting_grf(model: mujoco.MjModel, side: str):
    """(penetration delta [m], vertical GRF [N]) of a foot at rest, eqs. 3.9-3.12 with
    delta' = 0 and the foot's own contact parameters, as functions of the state vector."""
    params = ContactParameters(model, f"foot_{side}")
    if params.law != MARHEFKA_ORIN:
        raise ValueError(f"foot_{side} does not use the Marhefka-Orin law (law {params.law})")
    rest_factor = float(tension_free(1.0, params.s_tension))  # eq. 3.9's (1 + b delta') at delta' = 0
    height = foot_height(model, side)

    def delta(s):
        h = height(s)
        return -h * (0.5 + 0.5 * ca.tanh(-h / params.s_height))

    return delta, lambda s: params.a * delta(s) ** 3 * rest_factor


def static_depth(model: mujoco.MjModel, load: float) -> float:
    """Penetration [m] at which one foot at rest carries ``load`` [N] (eq. 3.9 with delta' = 0)."""
    params = ContactParameters(model, "foot_R")
    return params.static_penetration(load / tension_free(1.0, params.s_tension))  # a delta^3 smax(1) = load


def add_standing_start(problem: ShootingProblem, model: mujoco.MjModel) -> None:
    """The start is a standing body at rest (thesis §3.2.6 plus a floor that is not a loaded
    spring): the feet carry 0.9-1.1 body weights between them, and neither is deeper than one
    foot standing alone under the whole body weight.  (Velocities zero and leg lengths 1.0 m
    are bounds of node 0.)"""
    weight = body_weight(model)
    deepest = static_depth(model, weight)
    feet = [resting_grf(model, side) for side in ("R", "L")]
    problem.add_node_constraint("standing start: total vertical GRF [N]",
                                lambda s: feet[0][1](s) + feet[1][1](s), node=0,
                                lower=STANDING_LOAD[0] * weight, upper=STANDING_LOAD[1] * weight)
    problem.add_node_constraint("standing start: foot penetrations [m]",
                                lambda s: ca.vertcat(feet[0][0](s), feet[1][0](s)), node=0,
                                lower=[-np.inf, -np.inf], upper=[deepest, deepest])


def sprint_problem(model: mujoco.MjModel, *, n_nodes: int, distance: float, substeps: int,
                   final_time_max: float) -> ShootingProblem:
    """Eqs. 3.23-3.28 on the SLIP biped (controls already scaled in ``model``).  The finish
    is x_COM(t_f) >= distance: minimising t_f makes it active, and the jog guess (whose
    last node is just past the line) satisfies it."""
    if not (np.isfinite(distance) and distance > 0):
        raise ValueError(f"distance must be a positive number of metres, got {distance!r}")
    p = ShootingProblem(model, n_nodes=n_nodes, substeps=substeps, final_time_bounds=(0.05 * final_time_max,
                                                                                         final_time_max))
    p.bound_state("qpos.x", -X_MARGIN[0], distance + X_MARGIN[1])
    p.bound_state("qpos.y", *HIP_HEIGHT)
    for joint, bounds in SPEED_BOUNDS.items():
        p.bound_state(f"qvel.{joint}", *bounds)
        p.fix_state(f"qvel.{joint}", 0.0, nodes=0)
    for side in ("R", "L"):
        p.fix_state(f"qpos.l_{side}", 1.0, nodes=0)
    add_standing_start(p, model)
    com = trunk_com_x(model)
    p.add_node_constraint("trunk COM x at start", com, node=0, lower=0.0)
    p.add_node_constraint("trunk COM x at finish", com, node=-1, lower=distance, upper=np.inf)
    p.add_objective(FinalTime())
    return p


def jog_guess(jog: JogResult, nodes_per_second: float) -> Guess:
    """The jog at nodes every 1/``nodes_per_second`` s of its clock, up to its last node
    (the first control step past the finish).  At 40 Hz these are the jog's own 25 ms
    nodes and controls, so the guess has no continuity defect at 0.5 ms RK4."""
    if not (np.isfinite(nodes_per_second) and nodes_per_second > 0):
        raise ValueError(f"nodes_per_second must be positive, got {nodes_per_second!r}")
    intervals = int(np.floor(jog.t[-1] * nodes_per_second + 1e-6))
    if intervals < 1:
        raise ValueError(f"{nodes_per_second!r} nodes per second leave no interval in a {jog.t[-1]:.3f} s jog")
    states = np.hstack([jog.qpos, jog.qvel])
    return resample(jog.t, states, jog.ctrl, n_nodes=intervals + 1,
                    final_time=min(intervals / nodes_per_second, jog.t[-1]))


# --- solve ----------------------------------------------------------------------------
def sprint_driver(model: mujoco.MjModel, distance: float, threads: int) -> StageDriver:
    """The staged solve of ``sprint_problem`` over ``distance``, RK4 never above the MJCF's step."""
    return StageDriver(partial(sprint_problem, model, distance=distance), max_timestep=float(model.opt.timestep),
                       threads=threads, projection_tolerance=PROJECTION_TOLERANCE)


def multistart(shooting: MultipleShooting, w: np.ndarray, options: SolverOptions, *, starts: int, noise: float,
               iterations: int) -> list[dict]:
    """Re-optimisations from the optimum perturbed by uniform ``noise`` (scaled units, seeds
    0..starts-1), each projected onto the constraints (thesis §3.4: is the optimum local?)."""
    runs = []
    for k in range(starts):
        rng = np.random.default_rng(k)
        noisy = np.clip(w + rng.uniform(-noise, noise, size=w.shape), shooting.scaled_lower, shooting.scaled_upper)
        tf, st, u = shooting.unpack(shooting.unscale(noisy))
        r = solve(shooting, Guess(tf, st, u), replace(options, checkpoint_every=0, max_iterations=iterations))
        end = project_result(shooting, r, tolerance=PROJECTION_TOLERANCE, label=f"multi-start {k}")
        tf_end = None if end is None else shooting.unpack(shooting.unscale(end.w))[0]
        runs.append({"seed": k, "noise": noise, "start_final_time": tf, "finish_time": tf_end,
                     "max_defect": None if end is None else end.max_defect, "status": r.status,
                     "iterations": r.iterations, "wall_time": r.wall_time})
        print(f"multi-start {k}: {r.status}, " + (f"t_f = {tf_end:.4f} s" if end else "did not project"),
              flush=True)
    return runs


def verify_fine(driver: StageDriver, sol: dict, *, max_timestep: float, out: Path) -> dict:
    """Is the optimum's t_f feasible for well-resolved dynamics?  ``StageDriver.verify`` at
    <= ``max_timestep`` (the model's own step does not resolve stance at sprint loads,
    ``benchmarks/interval_convergence.py``); writes ``solution_verified.npz`` if it projects."""
    check = driver.verify(sol, max_timestep=max_timestep)
    if check.solution is not None:
        write_solution(out / "solution_verified.npz", **check.solution, model=SLIP_BIPED,
                       substeps=np.array(check.report["substeps"]))
    return check.report


# --- study -----------------------------------------------------------------------------
def _settings(args) -> dict:
    s = {"distance": args.distance, "max_iterations": args.max_iterations, "stage_iterations": args.stage_iterations}
    if args.quick:
        s.update(QUICK)
    return s


def warm_start_guess(model: mujoco.MjModel, path: Path, distance: float) -> Guess:
    """A saved solution as a guess: up to the first node whose trunk COM is past ``distance``
    (the whole of it if it ends first), at its own nodes and controls."""
    sol = read_solution(path)
    states = np.hstack([sol["qpos"], sol["qvel"]])
    past = np.flatnonzero(trunk_com_x_np(model, sol["qpos"]) >= distance)
    last = int(past[0]) if past.size else len(sol["t"]) - 1
    if last < 1:
        raise ValueError(f"{path}: its first node is already past {distance:g} m")
    return Guess(float(sol["t"][last]), states[:last + 1].copy(), sol["ctrl"][:last].copy())


def initial_guess(args, distance: float, model: mujoco.MjModel, jog: JogResult,
                  driver: StageDriver) -> tuple[Guess, str]:
    """The PD jog at its nodes, or ``--warm-start``'s solution; a weaker model whose warm
    start does not project starts from the PD jog run with its own, weaker actuators."""
    if args.warm_start is None:
        return jog_guess(jog, args.nodes_per_second), "PD jog"
    guess = warm_start_guess(model, Path(args.warm_start), distance)
    if args.bounds_scale >= 1.0 or _projects(driver, guess):
        return guess, str(args.warm_start)
    # A weaker model cannot follow the stronger one's optimum; the jog's commands stay inside its ranges.
    weak_jog = run_jog(distance=distance, config=load_config(args.jog_config), bounds_scale=args.bounds_scale)
    if weak_jog.finish_time is None:
        raise RuntimeError(f"neither {args.warm_start} nor the PD jog with bounds x{args.bounds_scale:g} "
                           f"gives a feasible start")
    return (jog_guess(weak_jog, args.nodes_per_second),
            f"PD jog with bounds x{args.bounds_scale:g} ({args.warm_start} does not project)")


def _projects(driver: StageDriver, guess: Guess) -> bool:
    """Whether ``guess`` (controls clipped) projects onto the constraints, up to ``SLOW_DOWN``."""
    try:
        start = driver.start(guess, slow_down=SLOW_DOWN, label="warm start")
    except RuntimeError as err:
        print(f"{err}", flush=True)
        return False
    start.shooting.close()
    return True


def check_args(args) -> dict:
    """ValueError naming the first bad option; the effective settings otherwise."""
    s = _settings(args)
    if not (np.isfinite(args.bounds_scale) and args.bounds_scale > 0):
        raise ValueError(f"--bounds-scale must be a positive number, got {args.bounds_scale!r}")
    if not (np.isfinite(s["distance"]) and s["distance"] > 0):
        raise ValueError(f"--distance must be a positive number of metres, got {s['distance']!r}")
    if not (np.isfinite(args.verify_timestep) and args.verify_timestep >= 0):
        raise ValueError(f"--verify-timestep must be a non-negative number of seconds, got {args.verify_timestep!r}")
    if args.multistart < 0 or args.multistart_iterations < 1 or not (np.isfinite(args.noise) and args.noise >= 0):
        raise ValueError(f"--multistart must be >= 0, --multistart-iterations >= 1 and --noise a non-negative number, "
                         f"got {args.multistart!r}, {args.multistart_iterations!r} and {args.noise!r}")
    if s["stage_iterations"] < 0 or s["max_iterations"] < 1:
        raise ValueError(f"--stage-iterations must be >= 0 and --max-iterations >= 1, got {s['stage_iterations']!r}"
                         f" and {s['max_iterations']!r}")
    if not args.max_wall_time > 0:
        raise ValueError(f"--max-wall-time must be a positive number of seconds, got {args.max_wall_time!r}")
    if args.warm_start is not None and not Path(args.warm_start).is_file():
        raise ValueError(f"--warm-start {str(args.warm_start)!r} is not a file")
    if args.variants and (args.warm_start is not None or args.quick):
        raise ValueError("--variants takes its warm starts from OUT/sprint20m; it goes with neither --warm-start "
                         "nor --quick")
    return s


def run(args) -> dict:
    """One sprint (or, with ``--variants``, the base and the thesis' three variants)."""
    check_args(args)
    if args.variants:
        return run_variants(args)
    return run_one(args)


def run_variants(args) -> dict:
    """The base sprint into OUT/sprint20m (reused with --resume), then each of ``VARIANTS``
    warm-started from it (continuation in the bound scale or the distance) into its own folder."""
    root = Path(args.out)
    base_dir = root / "sprint20m"
    base = read_json(base_dir / "summary.json") if (base_dir / "summary.json").is_file() else {}
    if args.resume and _is_result_of(base, 1.0, 20.0):
        print(f"base: reusing {base_dir} (t_f {base['finish_time']:.4f} s)", flush=True)
    else:
        base = run_one(argparse.Namespace(**{**vars(args), "variants": False, "out": base_dir, "bounds_scale": 1.0,
                                              "distance": 20.0}))
    rows = {"sprint20m": _variant_row(base, 1.0, 20.0, THESIS["finish_time"], base["finish_time"])}
    for name, (scale, distance, thesis) in VARIANTS.items():
        previous = read_json(root / name / "summary.json") if (root / name / "summary.json").is_file() else {}
        if args.resume and _is_result_of(previous, scale, distance):
            summary = previous
        else:
            print(f"variant {name}: bounds x{scale:g}, {distance:g} m, warm start {base_dir / 'solution.npz'}",
                  flush=True)
            try:
                summary = run_one(argparse.Namespace(**{**vars(args), "variants": False, "out": root / name,
                                                        "bounds_scale": scale, "distance": distance,
                                                        "warm_start": base_dir / "solution.npz", "resume": False}))
            except (RuntimeError, ValueError) as err:  # one variant's failure does not stop the others
                print(f"variant {name} failed: {err}", flush=True)
                rows[name] = {"bounds_scale": scale, "distance": distance, "finish_time": None,
                              "thesis_finish_time": thesis, "error": str(err)}
                continue
        rows[name] = _variant_row(summary, scale, distance, thesis, base["finish_time"])
    table = {"variants": rows, "units": {"finish_time": "s", "thesis_finish_time": "s", "error_percent": "%"}}
    write_json(root / "sprint_variants.json", table)
    return {k: v["finish_time"] for k, v in rows.items()}


def _is_result_of(summary: dict, scale: float, distance: float) -> bool:
    """Whether a summary is this version's result for the bound scale and distance (a folder
    written by an older version, without ``feasible``, is solved again)."""
    return "feasible" in summary and summary.get("bounds_scale") == scale and summary.get("distance") == distance


def _variant_row(summary: dict, scale: float, distance: float, thesis: float, base_time: float) -> dict:
    tf = summary["finish_time"]
    return {"bounds_scale": scale, "distance": distance, "finish_time": tf, "thesis_finish_time": thesis,
            "error_percent": 100.0 * (tf - thesis) / thesis, "feasible": summary["feasible"],
            "verified": bool(summary["verified"] and summary["verified"]["converged"]),
            "converged": summary["converged"],
            # a stronger model (or a shorter race) must not come out slower than the base
            "not_slower_than_base": bool(tf <= base_time + 1e-9) if scale >= 1.0 else None}


def run_one(args) -> dict:
    start = time.perf_counter()
    s = check_args(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    jog = run_jog(distance=s["distance"], config=load_config(args.jog_config))
    if jog.finish_time is None:
        raise RuntimeError(f"the PD jog did not finish {s['distance']:g} m; no initial guess")
    jog_solution = jog.solution()
    write_solution(out / "jog.npz", **jog_solution)
    model = load_model(SLIP_BIPED)
    model.actuator_ctrlrange[:] *= args.bounds_scale
    driver = sprint_driver(model, s["distance"], args.threads)
    guess, source = initial_guess(args, s["distance"], model, jog, driver)
    n_nodes = len(guess.states)
    jog_wall = time.perf_counter() - start
    print(f"jog: {s['distance']:g} m in {jog.finish_time:.3f} s ({jog_wall:.1f} s wall); guess from {source}: "
          f"{n_nodes} nodes, t_f {guess.final_time:.3f} s", flush=True)

    options = replace(SOLVER, max_iterations=s["max_iterations"], hessian=args.hessian)
    settings = StageSettings(options=options, stage_iterations=s["stage_iterations"],
                             max_wall_time=args.max_wall_time, slow_down=SLOW_DOWN)
    solved = driver.solve(guess, settings, out=out, resume=args.resume)
    shooting, w, stages = solved.shooting, solved.w, solved.stages
    sol = solution_arrays(shooting, w)
    write_solution(out / "solution.npz", **sol, model=SLIP_BIPED, substeps=np.array(shooting.problem.substeps))
    runs = multistart(shooting, w, options, starts=args.multistart, noise=args.noise,
                      iterations=args.multistart_iterations)
    verified = None
    if args.verify_timestep > 0:
        verified = verify_fine(driver, sol, max_timestep=args.verify_timestep, out=out)
    optima = [m["finish_time"] for m in runs if m["finish_time"] is not None]
    spread = {"starts": len(runs), "projected": len(optima),
              **({"min": min(optima), "max": max(optima), "std": float(np.std(optima))} if optima else {})}
    fine = resimulate(model, sol, substeps=REPLAY_SUBSTEPS)
    jog_fine = resimulate(model, jog_solution, substeps=REPLAY_SUBSTEPS)
    metrics, contacts = gait_metrics(model, fine, jog.body_weight)
    jog_metrics, jog_contacts = gait_metrics(model, jog_fine, jog.body_weight)
    jog_metrics["finish_time"] = float(jog.finish_time)
    max_defect = float(np.max(np.abs(shooting.defects(w))))
    thesis_case = s["distance"] == 20.0 and args.bounds_scale == 1.0
    summary = {
        **{k: v for k, v in metrics.items() if k != "contacts"},
        "feasible": bool(max_defect <= 1e-6),
        "converged": solved.converged,
        "max_continuity_violation": max_defect,
        "max_continuity_violation_mj_step": float(np.max(replay_defects(model, sol))),
        "audit": contact_audit(model, fine),
        "steps_table": step_table(model, fine, contacts),
        "iterations": sum(st["iterations"] for st in stages),
        "status": stages[-1]["status"],
        "stages": stages,
        # this process plus the stages an earlier run (--resume) had solved
        "wall_time": time.perf_counter() - start + sum(st.get("stage_wall_time", st["wall_time"])
                                                       for st in stages[:solved.resumed_stages]),
        "jog_wall_time": jog_wall,
        "solver_wall_time": float(sum(st.get("stage_wall_time", st["wall_time"]) for st in stages)),
        "jog_finish_time": float(jog.finish_time),
        "guess": source,
        "guess_final_time": float(guess.final_time),
        "jog": {k: v for k, v in jog_metrics.items() if k != "contacts"},
        "n_nodes": n_nodes,
        "n_variables": int(shooting.n_var),
        "nodes_per_second": args.nodes_per_second,
        "substeps": shooting.problem.substeps,
        "timestep": float(sol["timestep"][0]),
        "distance": s["distance"],
        "bounds_scale": args.bounds_scale,
        "threads": args.threads,
        "active_bounds": active_bounds(shooting, w),
        "active_constraints": active_node_constraints(shooting.problem, solution_guess(sol).states),
        "multistart": runs,
        "multistart_spread": spread,
        "verified": verified,
        "contacts": metrics["contacts"],
        # the thesis' values belong to its 20 m, full-strength sprint only
        "thesis": THESIS if thesis_case else None,
        "quick": bool(args.quick),
        "units": UNITS,
    }
    write_json(out / "summary.json", summary)
    from gait_envs.studies import sprint_figures

    summary["figures"] = [p.name for p in sprint_figures.write_all(
        out, model=model, body_weight=jog.body_weight, jog=jog_fine, sprint=fine,
        jog_contacts=jog_contacts, sprint_contacts=contacts)]
    if args.video is not None:
        from gait_envs.video import write_video

        write_video(args.video, model, sol["t"], sol["qpos"])
        summary["video"] = str(args.video)
    write_json(out / "summary.json", summary)
    shooting.close()
    return summary
