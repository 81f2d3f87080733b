"""Time-optimal sprint of the SLIP biped from rest over 20 m (thesis Ch. 3, eqs. 3.14-3.28).

Minimise t_f subject to the model's dynamics (multiple shooting, 40 Hz nodes on the PD
jog's clock), the actuator bounds (x ``--bounds-scale``), Appendix A's coordinate bounds,
a standing start at rest (zero velocities, leg lengths 1.0 m, the feet carrying 0.9-1.1 body
weights, neither deeper than one foot standing alone), and the trunk COM at x = 0 at the
start and at x >= ``--distance`` at t_f.  The initial guess is the PD jog at its own control
nodes (so it starts dynamically consistent), or ``--warm-start`` a saved solution.  The solve
runs in stages: each stage bounds t_f by its feasible start's t_f and takes just enough RK4
substeps per interval for dt <= the MJCF's step there; ``--max-wall-time`` caps the solving.
Writes summary.json, solution.npz (the sprint), solution_verified.npz (the same t_f at
``--verify-timestep``), jog.npz and figures mirroring Figs. 3-2..3-8 to ``--out``;
``--variants`` runs the thesis' three variants from the base optimum.
"""
from __future__ import annotations

import argparse
import json
import re
import time
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import mujoco
import numpy as np

from gait_envs.contact import MARHEFKA_ORIN, ContactParameters, tension_free
from gait_envs.controllers.jog import JogResult, run_jog
from gait_envs.gait import REPLAY_SUBSTEPS, contact_audit, gait_metrics, resimulate, step_table
from gait_envs.gait import trunk_com_x as trunk_com_x_np
from gait_envs.io import read_json, read_solution, write_json, write_solution
from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.optimizers import FinalTime, Guess, MultipleShooting, ShootingProblem, SolverOptions, resample, solve
from gait_envs.optimizers.feasibility import project
from gait_envs.optimizers.ipopt import default_threads
from gait_envs.optimizers.shooting import solution_arrays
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
STALL = 1e-3  # a stage that shortens t_f by less than this fraction ends the solve
MIN_STAGE_ITERATIONS = 2  # a stage this short whose end does not project ends the solve
SHRINK = 0.97  # t_f factor of the time-scaled start tried when IPOPT's iterate does not project
QUICK = {"distance": 1.0, "max_iterations": 30, "stage_iterations": 15}
MAX_WALL_TIME = 660.0  # s of solving: IPOPT stops and no new stage starts after this (issue 9: <= 15 min in all)
MIN_STAGE_WALL_TIME = 30.0  # s: a stage started near the budget still gets this much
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
    weight = float(model.body_subtreemass[0] * -model.opt.gravity[2])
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


def substeps_for(final_time: float, n_nodes: int, max_timestep: float) -> int:
    """Fewest RK4 steps per interval that keep dt <= ``max_timestep`` up to ``final_time``."""
    return max(1, int(np.ceil(final_time / ((n_nodes - 1) * max_timestep) - 1e-9)))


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


# --- solve in stages --------------------------------------------------------------------
def _stage_dir(out: Path, k: int) -> Path:
    return out / f"stage{k}"


def finished_stages(out: Path) -> list[int]:
    """Numbers of the stages in ``out`` that wrote their feasible result (``stageK/end.npz``)."""
    return sorted(int(p.name[5:]) for p in out.glob("stage*") if (p / "end.npz").is_file())


def solve_in_stages(model: mujoco.MjModel, guess: Guess, *, distance: float, options: SolverOptions,
                    stage_iterations: int, threads: int, out: Path, resume: bool, max_wall_time: float = np.inf):
    """IPOPT bursts, each followed by a Newton projection onto the constraints.

    A stage bounds t_f by its feasible start's t_f, takes the fewest substeps for
    dt <= the MJCF's timestep there, projects its start (the substeps changed), runs IPOPT
    for ``stage_iterations`` (0: the whole budget) and projects, with t_f held
    (``optimizers.feasibility``), IPOPT's last iterate or else its lowest-t_f iterates within
    ``SolverOptions.candidate_violations`` of the constraints (IPOPT's iterates on the stiff
    contact cycle near them without converging).  If all fail or gain < 0.1 %, the start run 3 %
    faster (speeds scaled, t_f x 0.97) is projected instead; if that fails too, the stage is repeated with
    half the iterations.  Stops when IPOPT converges, t_f improves by < 0.1 %, or the iteration or
    wall-time budget is spent.  Each stage writes ``stageK/end.npz`` (its feasible result)
    and ``stageK/stage.json``; ``resume`` continues from the last one.
    Returns (shooting, w, stages, last IPOPT result) of the best stage; the result is None
    when ``resume`` finds the iteration budget already spent."""
    n_nodes = len(guess.states)
    stages: list[dict] = []
    k, done, start = 0, 0, time.perf_counter()
    if resume:
        finished = finished_stages(out)
        if finished:
            k = finished[-1] + 1
            stages = [json.loads((_stage_dir(out, j) / "stage.json").read_text()) for j in finished]
            with np.load(_stage_dir(out, finished[-1]) / "end.npz") as z:
                guess = Guess(float(z["final_time"]), z["states"], z["controls"])
            done = sum(st["iterations"] for st in stages)
            print(f"resuming after stage {finished[-1]}: t_f {guess.final_time:.4f} s, {done} iterations done",
                  flush=True)
    if stages and done >= options.max_iterations:
        # Nothing left to solve (e.g. --resume to add a multi-start): the last stage's result.
        last = stages[-1]
        problem = sprint_problem(model, n_nodes=n_nodes, distance=distance, substeps=last["substeps"],
                                 final_time_max=last["start_final_time"])
        shooting = MultipleShooting(problem, threads=threads)
        print(f"iteration budget spent ({done}): keeping stage {len(stages) - 1}'s t_f {guess.final_time:.4f} s",
              flush=True)
        return shooting, shooting.check_guess(guess), stages, None
    iterations = stage_iterations or options.max_iterations
    previous = stages[-1]["substeps"] if stages else None
    while True:
        # Fewer substeps as t_f falls; if the start then diverges or does not project (a hard
        # contact needs dt below 0.5 ms), keep the previous stage's substeps.
        first = _feasible_start(model, guess, distance=distance, previous_substeps=previous, threads=threads,
                                slow_down=SLOW_DOWN if k == 0 else (1.0,), label=f"stage {k}")
        shooting, substeps = first.shooting, first.substeps
        first = first.projection
        previous = substeps
        limit = min(iterations, options.max_iterations - done)
        stage_out = _stage_dir(out, k)
        stage_out.mkdir(parents=True, exist_ok=True)
        print(f"stage {k}: t_f {guess.final_time:.4f} s, {substeps} substeps "
              f"(dt {guess.final_time / ((n_nodes - 1) * substeps) * 1e3:.3f} ms), {limit} IPOPT iterations",
              flush=True)
        stage_start = time.perf_counter()
        tf_start, st0, u0 = shooting.unpack(shooting.unscale(first.w))
        # IPOPT stops at the wall-time budget too, so that a stage cannot overrun it
        remaining = max(max_wall_time - (time.perf_counter() - start), MIN_STAGE_WALL_TIME)
        result = solve(shooting, Guess(tf_start, st0, u0),
                       replace(options, max_iterations=max(limit, 1),
                               max_wall_time=float(min(options.max_wall_time, remaining))),
                       out_dir=stage_out)
        # IPOPT's last iterate, else its lowest-t_f iterates near the constraints
        # (SolverOptions.candidate_violations), projected with t_f held.
        end = project_result(shooting, result, final_time_limit=(1 - STALL) * tf_start, label=f"stage {k}")
        method = "ipopt"
        if end is None:
            # IPOPT ran beyond the linearisation or made no progress: shrink t_f instead
            # (the start, time-scaled).
            faster = shooting.pack(SHRINK * tf_start, _time_scaled(st0, SHRINK, shooting.problem), u0)
            shrunk = project(shooting, shooting.scale(faster), tolerance=PROJECTION_TOLERANCE, verbose=False)
            if shrunk.converged:
                end, method = shrunk, "shrink"
        projected = end is not None
        if not projected:
            end = first
        tf, states, controls = shooting.unpack(shooting.unscale(end.w))
        done += result.iterations
        info = {"stage": k, "start_final_time": tf_start, "substeps": substeps, "iterations": result.iterations,
                "ipopt_final_time": float(shooting.unscale(result.last_w)[0]),
                "ipopt_max_defect": float(np.max(np.abs(shooting.defects(result.last_w)))),
                "status": result.status, "ipopt_converged": result.success, "projected": projected, "method": method,
                "final_time": tf, "max_defect": end.max_defect, "wall_time": result.wall_time,
                "stage_wall_time": time.perf_counter() - stage_start}
        np.savez(stage_out / "end.npz", final_time=tf, states=states, controls=controls)
        write_json(stage_out / "stage.json", info)
        stages.append(info)
        print(f"stage {k} done: {result.status}, projected {projected} ({method}), t_f {tf_start:.4f} -> {tf:.4f} s, "
              f"{done} iterations, {time.perf_counter() - start:.0f} s", flush=True)
        converged = result.success and projected
        stalled = projected and tf > (1 - STALL) * tf_start or not projected and iterations <= MIN_STAGE_ITERATIONS
        out_of_budget = done >= options.max_iterations or time.perf_counter() - start >= max_wall_time
        if converged or stalled or out_of_budget:
            return shooting, end.w, stages, result
        iterations = iterations if projected else max(MIN_STAGE_ITERATIONS, iterations // 2)
        shooting.close()
        guess = Guess(tf, states, controls)
        k += 1


@dataclass
class _Start:
    """A projected start: its transcription, substeps and projection."""

    shooting: MultipleShooting
    substeps: int
    projection: object


def _feasible_start(model: mujoco.MjModel, guess: Guess, *, distance: float, previous_substeps: int | None,
                    threads: int, slow_down: tuple[float, ...], label: str) -> _Start:
    """Projects ``guess`` (controls clipped to the bounds) onto the constraints with t_f held, at
    the substeps for dt <= the MJCF's step (else the previous stage's); a warm start from a
    stronger model or another distance that does not project is retried run ``slow_down``
    times slower (speeds scaled, t_f x factor), which weaker actuators can follow."""
    n_nodes = len(guess.states)
    max_dt = float(model.opt.timestep)
    worst = np.inf
    for factor in slow_down:
        tf = guess.final_time * factor
        for substeps in dict.fromkeys(s for s in (substeps_for(tf, n_nodes, max_dt), previous_substeps) if s):
            problem = sprint_problem(model, n_nodes=n_nodes, distance=distance, substeps=substeps,
                                     final_time_max=tf)
            shooting = MultipleShooting(problem, threads=threads)
            states = _time_scaled(guess.states, factor, problem) if factor != 1.0 else guess.states
            controls = np.clip(guess.controls, problem.control_lower, problem.control_upper)
            w = shooting.scale(shooting.pack(tf, np.clip(states, problem.state_lower, problem.state_upper), controls))
            first = project(shooting, w, tolerance=PROJECTION_TOLERANCE, verbose=False)
            if first.converged:
                if factor != 1.0:
                    print(f"{label}: start projected run {factor:g} x slower (t_f {tf:.4f} s)", flush=True)
                return _Start(shooting, substeps, first)
            worst = min(worst, first.max_defect)
            shooting.close()
    raise RuntimeError(f"{label}: its start does not project onto the constraints (max defect {worst:.2e}), "
                       f"also run up to {max(slow_down):g} x slower")


def project_result(shooting: MultipleShooting, result, *, final_time_limit: float, label: str):
    """The first of IPOPT's last iterate and its near-feasible candidates (``solve`` sorts them,
    lowest t_f first) that projects onto the constraints with t_f held and t_f <=
    ``final_time_limit``; None if none does."""
    for w_try in [result.last_w] + [c.w for c in result.candidates]:
        tf = shooting.unscale(w_try)[0]
        if tf > final_time_limit:
            continue
        trial = project(shooting, w_try, tolerance=PROJECTION_TOLERANCE, verbose=False)
        print(f"{label}: projecting an iterate at t_f {tf:.4f} s: "
              f"{'converged' if trial.converged else f'failed (max defect {trial.max_defect:.1e})'}", flush=True)
        if trial.converged:
            return trial
    return None


def verify_fine(model: mujoco.MjModel, sol: dict, *, distance: float, max_timestep: float, threads: int,
                out: Path) -> dict:
    """Is the optimum's t_f feasible for well-resolved dynamics?  Newton-projects the
    solution, t_f held, onto RK4 at <= ``max_timestep`` (the model's own step does not
    resolve stance at sprint loads, ``benchmarks/interval_convergence.py``) and writes
    ``solution_verified.npz`` if that converges."""
    tf, n = float(sol["t"][-1]), len(sol["t"])
    substeps = substeps_for(tf, n, max_timestep)
    problem = sprint_problem(model, n_nodes=n, distance=distance, substeps=substeps, final_time_max=tf)
    shooting = MultipleShooting(problem, threads=threads)
    start = time.perf_counter()
    try:
        w = shooting.check_guess(Guess(tf, np.hstack([sol["qpos"], sol["qvel"]]), sol["ctrl"]))
        initial = float(np.max(np.abs(shooting.defects(w))))
        result = project(shooting, w, tolerance=PROJECTION_TOLERANCE, max_iterations=20, verbose=False)
        if result.converged:
            write_solution(out / "solution_verified.npz", **solution_arrays(shooting, result.w), model=SLIP_BIPED,
                           substeps=np.array(substeps))
    finally:
        shooting.close()
    print(f"verification at {shooting.timestep(tf) * 1e3:.3f} ms: defect {initial:.2e} -> {result.max_defect:.2e} "
          f"({'feasible' if result.converged else 'not feasible'}, t_f {tf:.4f} s held)", flush=True)
    return {"timestep": shooting.timestep(tf), "substeps": substeps, "initial_max_defect": initial,
            "converged": bool(result.converged), "max_defect": float(result.max_defect),
            "iterations": int(result.iterations), "wall_time": time.perf_counter() - start}


def _time_scaled(states: np.ndarray, factor: float, problem: ShootingProblem) -> np.ndarray:
    """Node states of the same path run in ``factor`` times the time: speeds / factor
    (the first node's speeds stay fixed at rest)."""
    scaled = states.copy()
    nq = problem.layout.nq
    scaled[1:, nq:nq + problem.layout.nv] /= factor
    return np.clip(scaled, problem.state_lower, problem.state_upper)


# --- analysis --------------------------------------------------------------------------
def replay_defects(model: mujoco.MjModel, sol: dict) -> np.ndarray:
    """Max |state - node| at each interval's end when stepped with plain mj_step from its
    start node: an independent check of the rollout-based defects."""
    data = mujoco.MjData(model)
    out = np.empty(len(sol["t"]) - 1)
    saved = model.opt.timestep
    try:
        for j in range(len(out)):
            data.qpos[:], data.qvel[:], data.time = sol["qpos"][j], sol["qvel"][j], sol["t"][j]
            data.ctrl[:] = sol["ctrl"][j]
            model.opt.timestep = float(sol["timestep"][j])
            for _ in range(int(round((sol["t"][j + 1] - sol["t"][j]) / sol["timestep"][j]))):
                mujoco.mj_step(model, data)
            out[j] = np.max(np.abs(np.concatenate([data.qpos - sol["qpos"][j + 1], data.qvel - sol["qvel"][j + 1]])))
    finally:
        model.opt.timestep = saved
    return out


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


def _projects(model: mujoco.MjModel, guess: Guess, distance: float, threads: int) -> bool:
    """Whether ``guess`` (controls clipped) projects onto the constraints, up to ``SLOW_DOWN``."""
    try:
        start = _feasible_start(model, guess, distance=distance, previous_substeps=None, threads=threads,
                                slow_down=SLOW_DOWN, label="warm start")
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
    if args.warm_start is not None:
        guess = warm_start_guess(model, Path(args.warm_start), s["distance"])
        source = str(args.warm_start)
        if args.bounds_scale < 1.0 and not _projects(model, guess, s["distance"], args.threads):
            # A weaker model cannot follow the stronger one's optimum: start from the PD jog run
            # with the weaker actuators instead (its commands stay inside their ranges).
            weak_jog = run_jog(distance=s["distance"], config=load_config(args.jog_config),
                               bounds_scale=args.bounds_scale)
            if weak_jog.finish_time is None:
                raise RuntimeError(f"neither {args.warm_start} nor the PD jog with bounds x{args.bounds_scale:g} "
                                   f"gives a feasible start")
            guess = jog_guess(weak_jog, args.nodes_per_second)
            source = f"PD jog with bounds x{args.bounds_scale:g} ({args.warm_start} does not project)"
    else:
        guess = jog_guess(jog, args.nodes_per_second)
        source = "PD jog"
    n_nodes = len(guess.states)
    jog_wall = time.perf_counter() - start
    print(f"jog: {s['distance']:g} m in {jog.finish_time:.3f} s ({jog_wall:.1f} s wall); guess from {source}: "
          f"{n_nodes} nodes, t_f {guess.final_time:.3f} s", flush=True)

    options = replace(SOLVER, max_iterations=s["max_iterations"], hessian=args.hessian)
    resumed = finished_stages(out) if args.resume else []
    shooting, w, stages, _ = solve_in_stages(model, guess, distance=s["distance"], options=options,
                                             stage_iterations=s["stage_iterations"], threads=args.threads,
                                             out=out, resume=args.resume, max_wall_time=args.max_wall_time)
    sol = solution_arrays(shooting, w)
    write_solution(out / "solution.npz", **sol, model=SLIP_BIPED, substeps=np.array(shooting.problem.substeps))

    multistart = []
    for k in range(args.multistart):
        rng = np.random.default_rng(k)
        noisy = np.clip(w + rng.uniform(-args.noise, args.noise, size=w.shape),
                        shooting.scaled_lower, shooting.scaled_upper)
        tf, st, u = shooting.unpack(shooting.unscale(noisy))
        r = solve(shooting, Guess(tf, st, u), replace(options, checkpoint_every=0,
                                                      max_iterations=args.multistart_iterations))
        end = project_result(shooting, r, final_time_limit=np.inf, label=f"multi-start {k}")
        tf_end = None if end is None else shooting.unpack(shooting.unscale(end.w))[0]
        multistart.append({"seed": k, "noise": args.noise, "start_final_time": tf, "finish_time": tf_end,
                           "max_defect": None if end is None else end.max_defect, "status": r.status,
                           "iterations": r.iterations, "wall_time": r.wall_time})
        print(f"multi-start {k}: {r.status}, " + (f"t_f = {tf_end:.4f} s" if end else "did not project"),
              flush=True)

    verified = None
    if args.verify_timestep > 0:
        verified = verify_fine(model, sol, distance=s["distance"], max_timestep=args.verify_timestep,
                               threads=args.threads, out=out)
    optima = [m["finish_time"] for m in multistart if m["finish_time"] is not None]
    spread = {"starts": len(multistart), "projected": len(optima),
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
        "converged": bool(stages[-1]["ipopt_converged"]) and bool(stages[-1]["projected"]),
        "max_continuity_violation": max_defect,
        "max_continuity_violation_mj_step": float(np.max(replay_defects(model, sol))),
        "audit": contact_audit(model, fine),
        "steps_table": step_table(model, fine, contacts),
        "iterations": sum(st["iterations"] for st in stages),
        "status": stages[-1]["status"],
        "stages": stages,
        # this process plus the stages an earlier run (--resume) had solved
        "wall_time": time.perf_counter() - start + sum(st.get("stage_wall_time", st["wall_time"])
                                                       for st in stages[:len(resumed)]),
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
        "active_constraints": active_node_constraints(shooting.problem, np.hstack([sol["qpos"], sol["qvel"]])),
        "multistart": multistart,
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


def active_node_constraints(problem: ShootingProblem, states: np.ndarray, tolerance: float = 1e-6) -> list[str]:
    """Inequality node constraints at one of their bounds at the optimum (relative ``tolerance``),
    e.g. the standing start's load at 0.9 body weights."""
    active = []
    for c in problem.node_constraints:
        value = np.asarray(c.fun(ca.DM(states[c.node]))).ravel()
        for k, v in enumerate(value):
            lo, hi = c.lower[k], c.upper[k]
            if lo == hi:
                continue
            for bound, side in ((lo, "lower"), (hi, "upper")):
                if np.isfinite(bound) and abs(v - bound) <= tolerance * max(1.0, abs(bound)):
                    active.append(f"{c.name}[{k}] {side}")
    return active


def active_bounds(shooting: MultipleShooting, w: np.ndarray, tolerance: float = 1e-4) -> dict:
    """Variables at a bound at the optimum (scaled distance < ``tolerance``), counted by name,
    fixed ones (equal bounds: the start at rest) left out: which limits shape the sprint."""
    lo, hi = shooting.scaled_lower, shooting.scaled_upper
    free = hi > lo
    at = free & ((w <= lo + tolerance) | (w >= hi - tolerance))
    counts: dict[str, int] = {}
    for i in np.flatnonzero(at):
        name = re.sub(r" (at node|in interval) \d+$", "", shooting.variable_name(int(i)))
        side = "upper" if w[i] >= hi[i] - tolerance else "lower"
        counts[f"{name} {side}"] = counts.get(f"{name} {side}", 0) + 1
    return dict(sorted(counts.items()))
