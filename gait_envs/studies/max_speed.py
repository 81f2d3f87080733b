"""max-speed: the musculoskeletal biped's fastest periodic sprint (thesis Ch. 5, eqs. 5.12-5.17).

One step under bilateral symmetry (``musculo_step``: n nodes, piecewise-constant excitations,
free t_f, Appendix B's bounds, heel and ball contact), solved along the thesis' chain of
guesses (§5.2.3):

1. one step of the Geyer-Herr reflex walk, right heel strike to left heel strike, resampled
   at the nodes and re-simulated at ``MAX_TIMESTEP`` (no continuity defects);
2. a periodic run at 3.15 m/s with Cavanagh & Kram's stride frequency 1.38 Hz (so t_f and the
   step length are prescribed) that minimises the integral of the summed squared activations:
   Levenberg-Marquardt restorations along a continuation from the walk's speed, step time and
   (widened) bounds to the run's, then IPOPT;
3. from that run, the step that maximises the mean forward hip speed at the nodes (eq. 5.14).

IPOPT runs in restarted bursts while infeasible, then once from the first iterate that
projects onto the constraints; each stage ends with a Newton projection of its last (or best
near-feasible) iterate; the optimum is verified by projecting it, t_f held, onto RK4 at a finer
step.  The transcriptions integrate RK4 at ``MAX_TIMESTEP`` = 0.1 ms, not the MJCF's 0.25 ms,
at which RK4 amplifies perturbations in stance by up to 6e7 (docs/model-notes.md, "Maximum-speed
sprint").  Writes ``walk/``, ``run/`` and ``sprint/`` (each stage's solution.npz, stage.json and
IPOPT checkpoints; ``--resume`` reads them back), summary.json, solution.npz (the sprint step)
and figures.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from gait_envs.commandline import positive_float
from gait_envs.controllers.reflex import walk
from gait_envs.io import read_json, read_solution, write_json, write_solution
from gait_envs.models import body_weight, load_model
from gait_envs.models.musculo import MUSCLES, MUSCULO_BIPED, set_contact_points
from gait_envs.optimizers import (AverageSpeed, Guess, MeanVelocity, MultipleShooting, ShootingProblem,
                                  SolverOptions, SquaredStateIntegral, StageDriver, project_result, resample,
                                  solution_arrays, solution_guess, solve, substeps_for)
from gait_envs.optimizers.diagnostics import active_bounds, active_trajectory_constraints
from gait_envs.optimizers.feasibility import project, restore
from gait_envs.optimizers.ipopt import default_threads
from gait_envs.studies.musculo_step import (loophole_audit, periodicity_violation, replay, step_measures,
                                           step_problem)
from gait_envs.studies.reflex_walk import stance_starts

N_NODES = 50  # thesis: 50 nodes per step (3301 variables with one excitation per node)
RUN_SPEED = 3.15  # m/s, the intermediate periodic run (§5.2.3, Cavanagh & Kram 1989)
RUN_STRIDE_FREQUENCY = 1.38  # Hz, same source (stride length 2.27 m)
WALK_SETTLE = 4.0  # s of reflex walking before the step that seeds the chain
SPRINT_FINAL_TIME = (0.1, 0.6)  # s, bounds of one sprint step's t_f (never active: thesis 0.228 s)
MAX_TIMESTEP = 1e-4  # s: the optimiser's RK4 step (at the MJCF's 0.25 ms RK4 is unstable in stance, model-notes)
RESTORATION_ITERATIONS = 20  # Levenberg-Marquardt iterations per continuation step (default)
PROJECTION_TOLERANCE = 1e-7  # max violation after a projection [m, rad, m/s, rad/s, m]
GUESS_MARGIN = 1e-3  # the resampled walk is clipped this fraction of each range inside the bounds
REPLAY_SUBSTEPS = 4  # fine replay for the measures and checks: a quarter of the solve's step
VERIFY_TIMESTEP = 6.25e-5  # s: the optimum is projected, t_f held, onto RK4 at this step
# IPOPT from a feasible start whose activations and excitations sit on their bounds (as the sprint's).
SOLVER = SolverOptions(tolerance=1e-5, constraint_tolerance=1e-6, bound_push=1e-6, bound_frac=1e-6, mu_init=1e-3,
                       second_order_corrections=0)


@dataclass(frozen=True)
class ChainSettings:
    """How far each stage of the chain runs."""

    nodes: int = N_NODES
    continuation_steps: int = 3  # restorations from the walk's (speed, step time, bounds) to the run's
    restoration_iterations: int = RESTORATION_ITERATIONS  # per continuation step
    run_iterations: int = 300  # IPOPT, the 3.15 m/s run
    sprint_iterations: int = 300  # IPOPT, the sprint
    max_wall_time: float = 1800.0  # s of IPOPT per optimisation stage
    burst: int = 10  # IPOPT iterations per restart while infeasible
    verify_timestep: float = VERIFY_TIMESTEP  # s (0: no verification)

    def __post_init__(self):
        counts = (self.nodes - 2, self.continuation_steps - 1, self.restoration_iterations, self.run_iterations,
                  self.sprint_iterations, self.burst - 1)
        if min(counts) < 0 or not all(float(c).is_integer() for c in counts):
            raise ValueError(f"ChainSettings needs nodes >= 2, continuation_steps >= 1 and iteration counts >= 0, "
                             f"got {self!r}")
        if not (self.max_wall_time > 0 and np.isfinite(self.verify_timestep) and self.verify_timestep >= 0):
            raise ValueError(f"ChainSettings needs max_wall_time > 0 and verify_timestep >= 0, got {self!r}")


# From an infeasible start (a restoration that did not converge): IPOPT's own barrier start and bound push,
# so that variables on their bounds (activations and excitations at 0.01, the knee at 0) move freely.
INFEASIBLE_SOLVER = SolverOptions(tolerance=1e-5, constraint_tolerance=1e-6)
QUICK = ChainSettings(nodes=12, continuation_steps=1, restoration_iterations=1, run_iterations=1, sprint_iterations=1,
                      verify_timestep=0.0)
WALK_MODEL_NOTE = "walk stage on the 11-point walking model (the reflex walk's own), later stages on heel and ball"
THESIS = {  # Ch. 5, nominal maximum-speed sprint (§5.3)
    "speed": 6.10, "stride_length": 2.78, "stride_frequency": 2.19, "peak_grf_bw": 3.96, "contact_fraction": 0.279,
    "propulsive_work": 59.49, "peak_ankle_power": 17.93, "iterations": 69, "wall_time": 34 * 60.0,
    "n_variables": 3301,
}
UNITS = {
    "speed": "m/s, (x_n - x_1) / t_f of the hip", "mean_node_hip_speed": "m/s, eq. 5.14's mean over the nodes",
    "stride_length": "m (two steps)", "step_length": "m", "stride_frequency": "Hz (1 / two steps)",
    "step_time": "s", "peak_grf_bw": "body weights, largest vertical GRF of a foot",
    "contact_time": "s of one foot's stance per stride", "contact_fraction": "share of the gait cycle one foot is loaded",
    "propulsive_work": "J, positive joint work while a loaded foot pushes forward (GRF_x > 0), per stance",
    "peak_ankle_power": "W/kg, largest ankle moment x angular velocity / body mass",
    "max_continuity_violation": "max |defect| [m, rad, m/s, rad/s, m, -]",
    "periodicity_violation": "max |s_n - mirror(s_1)| over every state but x", "wall_time": "s",
    "audit.*_n": "N", "audit.max_joint_*_nm": "N m", "audit.impulse_beyond_friction_cone_bw_s": "body weights x s",
}


def activation_states() -> tuple[str, ...]:
    """State names of the 16 activations (``act.MUSCLE_SIDE[1]``)."""
    return tuple(f"act.{m}_{side}[1]" for side in ("R", "L") for m in MUSCLES)


def walk_step(model, *, settle: float = WALK_SETTLE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t from 0, states (qpos, qvel, act), excitations) of the reflex walk's first step after
    ``settle`` s, from a right heel strike to the next left one, x shifted to start at 0."""
    traj = walk(model, duration=settle + 2.5)
    if bool(traj["fell"]):
        raise RuntimeError(f"the reflex walk fell at {float(traj['duration']):.2f} s, before a step after {settle} s")
    t, weight = traj["t"][:-1], body_weight(model)
    right = stance_starts(t, traj["grf"][:, 0, 1], weight)
    left = stance_starts(t, traj["grf"][:, 1, 1], weight)
    right = right[t[right] >= settle]
    if not len(right) or not np.any(left > right[0]):
        raise RuntimeError(f"the reflex walk took no complete step after {settle} s")
    a = int(right[0])
    b = int(left[left > a][0])
    states = np.hstack([traj["qpos"], traj["qvel"], traj["act"]])[a:b + 1].copy()
    states[:, 0] -= states[0, 0]
    return traj["t"][a:b + 1] - traj["t"][a], states, traj["ctrl"][a:b].copy()


def run_guess(step: tuple[np.ndarray, np.ndarray, np.ndarray], *, n_nodes: int, nq: int, speed: float,
              step_time: float) -> Guess:
    """The walking step resampled at ``n_nodes`` and stretched to a step of ``step_time`` s at
    ``speed``: time scaled by step_time / (its duration), x by the step length wanted over its
    own (velocities likewise), so the guess meets the prescribed speed and t_f but not the
    dynamics (the thesis' first run iterate was "neither feasible nor optimal, but integrable")."""
    t, states, ctrl = step
    guess = resample(t, states, ctrl, n_nodes=n_nodes)
    factor = step_time / guess.final_time
    stretch = speed * step_time / guess.states[-1, 0]
    s = guess.states.copy()
    s[:, nq:2 * nq] /= factor  # nq == nv for the planar biped
    s[:, 0] *= stretch
    s[:, nq] *= stretch
    return Guess(step_time, s, guess.controls)


def run_problem(model, *, n_nodes: int, substeps: int, speed: float = RUN_SPEED,
                stride_frequency: float = RUN_STRIDE_FREQUENCY) -> ShootingProblem:
    """Stage 2: the periodic step at a prescribed speed and stride frequency (t_f = 1/(2 SF))
    minimising the integral of the summed squared activations."""
    step_time = 0.5 / stride_frequency
    p = step_problem(model, n_nodes=n_nodes, substeps=substeps, step_length=speed * step_time,
                     final_time_bounds=(step_time, step_time))
    p.add_constraint("average speed [m/s]", MeanVelocity(), lower=speed)
    p.add_objective(SquaredStateIntegral(activation_states()))
    return p


def sprint_problem(model, *, n_nodes: int, substeps: int, step_length: float,
                   final_time_bounds: tuple[float, float] = SPRINT_FINAL_TIME) -> ShootingProblem:
    """Stage 3 (eqs. 5.14-5.17): maximise the mean forward hip speed at the nodes, x up to twice
    the guess' ``step_length``."""
    p = step_problem(model, n_nodes=n_nodes, substeps=substeps, step_length=step_length,
                     final_time_bounds=final_time_bounds)
    p.add_objective(AverageSpeed("qvel.x"))
    return p


def simulated_nodes(shooting: MultipleShooting, guess: Guess) -> Guess:
    """The guess' nodes re-made by integrating each interval from the previous simulated node
    under the guess' controls: no continuity defects, the mismatch moves to the periodicity."""
    states = guess.states.copy()
    for j in range(len(states) - 1):
        states[j + 1] = shooting.integrate(guess.final_time, states[j], guess.controls[j])[0]
    return Guess(guess.final_time, states, guess.controls)


def walk_nodes(model, step: tuple[np.ndarray, np.ndarray, np.ndarray], *, n_nodes: int) -> tuple[dict, dict]:
    """Stage 1: the reflex walk's step at ``n_nodes`` on its own model, its nodes re-simulated
    under the resampled excitations at ``MAX_TIMESTEP`` (``simulated_nodes``): no continuity
    defects; its mismatch is in the periodicity and in the bounds it leaves (its stance knee is
    hyperextended past Appendix B's 0 deg), which the run's continuation takes up."""
    t, states, ctrl = step
    guess = resample(t, states, ctrl, n_nodes=n_nodes)
    tf = guess.final_time
    problem = step_problem(model, n_nodes=n_nodes, substeps=substeps_for(tf, n_nodes, MAX_TIMESTEP),
                           step_length=float(guess.states[-1, 0]), final_time_bounds=(tf, tf))
    shooting = MultipleShooting(problem)
    u_margin = GUESS_MARGIN * (problem.control_upper - problem.control_lower)
    guess = Guess(tf, guess.states, np.clip(guess.controls, problem.control_lower + u_margin,
                                            problem.control_upper - u_margin))
    simulated = simulated_nodes(shooting, guess)
    info = {"step_time": tf, "step_length": float(simulated.states[-1, 0] - simulated.states[0, 0]),
            "periodicity_violation": periodicity_violation(problem, simulated.states),
            "bound_excess": _bound_excess(problem, simulated.states), "model": WALK_MODEL_NOTE}
    sol = solution_arrays(shooting, shooting.scale(shooting.pack(tf, simulated.states, simulated.controls)))
    shooting.close()
    return sol, info


def relaxed_bounds(problem: ShootingProblem, states: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """The problem's state bounds widened by ``fraction`` of the amount that ``states`` leave
    them by (plus a margin where they do): 1 holds ``states``, 0 is the problem's own."""
    lower, upper = problem.state_lower, problem.state_upper
    margin = 3 * GUESS_MARGIN * (upper - lower)  # beyond the clip margin of ``_interior``
    below = np.maximum(lower - states.min(axis=0), 0.0)
    above = np.maximum(states.max(axis=0) - upper, 0.0)
    return (lower - fraction * np.where(below > 0, below + margin, 0.0),
            upper + fraction * np.where(above > 0, above + margin, 0.0))


def restore_within(shooting: MultipleShooting, guess: Guess, bounds: tuple[np.ndarray, np.ndarray], *,
                   max_iterations: int = RESTORATION_ITERATIONS):
    """``restore`` of ``guess`` (clipped inside ``bounds``) under the state bounds ``bounds``
    instead of the transcription's; the ``Projection``."""
    lo, hi = bounds
    margin = GUESS_MARGIN * (hi - lo)
    _, _, u_lo = shooting.unpack(shooting.lower)
    _, _, u_hi = shooting.unpack(shooting.upper)
    scaled = (shooting.scale(shooting.pack(shooting.lower[0], lo, u_lo)),
              shooting.scale(shooting.pack(shooting.upper[0], hi, u_hi)))
    w = shooting.scale(shooting.pack(guess.final_time, np.clip(guess.states, lo + margin, hi - margin),
                                     np.clip(guess.controls, u_lo, u_hi)))
    return restore(shooting, w, tolerance=PROJECTION_TOLERANCE, max_iterations=max_iterations, verbose=True,
                   bounds=scaled)


def _bound_excess(problem: ShootingProblem, states: np.ndarray) -> dict[str, float]:
    """How far each state of ``states`` lies outside the problem's bounds (only those that do)."""
    below = (problem.state_lower - states).max(axis=0)
    above = (states - problem.state_upper).max(axis=0)
    return {name: float(max(b, a)) for name, b, a in zip(problem.layout.state_names, below, above) if max(b, a) > 0}


def periodic_run(model, walk: dict, settings: ChainSettings, *, threads: int, folder: Path, resume: bool = False,
                 speed: float = RUN_SPEED, stride_frequency: float = RUN_STRIDE_FREQUENCY) -> tuple[dict, dict]:
    """Stage 2: from the walking step, restorations at ``settings.continuation_steps`` speeds, step times
    and bounds evenly between the walk's (bounds widened to hold it) and the run's (Appendix B's),
    each guess the previous step stretched (``run_guess``); then IPOPT minimising the squared
    activations at the run's speed and stride frequency, from the last restoration."""
    walk_guess = solution_guess(walk)
    walk_speed = float((walk["qpos"][-1, 0] - walk["qpos"][0, 0]) / walk_guess.final_time)
    run_time = 0.5 / stride_frequency
    start, log = time.perf_counter(), []
    previous = walk_guess
    n_nodes, steps = settings.nodes, settings.continuation_steps
    cache = folder / "continuation.npz"
    if resume and cache.is_file():  # the restorations of an interrupted run
        saved = read_solution(cache)
        log = read_json(folder / "continuation.json")["continuation"]
        print(f"run continuation read from {cache}", flush=True)
        previous = solution_guess(saved)
        problem = run_problem(model, n_nodes=n_nodes, substeps=substeps_for(run_time, n_nodes, MAX_TIMESTEP),
                              speed=speed, stride_frequency=stride_frequency)
        shooting = MultipleShooting(problem, threads=threads)
        steps = 0
    for k in range(1, steps + 1):
        share = k / steps
        v = walk_speed + (speed - walk_speed) * share
        tf = walk_guess.final_time + (run_time - walk_guess.final_time) * share
        problem = run_problem(model, n_nodes=n_nodes, substeps=substeps_for(tf, n_nodes, MAX_TIMESTEP), speed=v,
                              stride_frequency=0.5 / tf)
        shooting = MultipleShooting(problem, threads=threads)
        nodes = np.linspace(0.0, previous.final_time, n_nodes)
        guess = run_guess((nodes, previous.states, previous.controls), n_nodes=n_nodes, nq=model.nq, speed=v,
                          step_time=tf)
        if k == 1:
            stretched = guess.states
        end = restore_within(shooting, guess, relaxed_bounds(problem, stretched, 1.0 - share),
                             max_iterations=settings.restoration_iterations)
        log.append({"speed": v, "step_time": tf, "bounds_widened": 1.0 - share, "feasible": bool(end.converged),
                    "max_violation": max(end.max_defect, end.max_violation), "iterations": end.iterations})
        print(f"run continuation {k}/{steps}: {v:.3f} m/s, step {tf:.4f} s, bounds widened "
              f"x{1 - share:.2f}: {'feasible' if end.converged else 'not feasible'} "
              f"(max violation {log[-1]['max_violation']:.1e})", flush=True)
        previous = Guess(*shooting.unpack(shooting.unscale(end.w)))
        if k < steps:
            shooting.close()
    if steps:
        write_solution(cache, model=MUSCULO_BIPED, **solution_arrays(shooting, shooting.scale(
            shooting.pack(previous.final_time, previous.states, previous.controls))))
        write_json(folder / "continuation.json", {"continuation": log})
    previous = _interior(problem, previous)
    sol, info = _optimise(shooting, previous, settings=settings, iterations=settings.run_iterations, folder=folder,
                          label="run", feasible_start=log[-1]["feasible"])
    shooting.close()
    info.update(continuation=log, wall_time=time.perf_counter() - start)
    return sol, info


# --- the study ---------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = ChainSettings()
    parser.add_argument("--nodes", type=int, default=None, help=f"nodes per step ({d.nodes}; --quick: {QUICK.nodes})")
    parser.add_argument("--continuation-steps", type=int, default=None,
                        help=f"restorations from the walk to the run ({d.continuation_steps}; --quick: "
                             f"{QUICK.continuation_steps})")
    parser.add_argument("--restoration-iterations", type=int, default=None,
                        help=f"iterations per restoration ({d.restoration_iterations}; --quick: "
                             f"{QUICK.restoration_iterations})")
    parser.add_argument("--run-iterations", type=int, default=None,
                        help=f"IPOPT iterations of the 3.15 m/s run ({d.run_iterations}; --quick: {QUICK.run_iterations})")
    parser.add_argument("--sprint-iterations", type=int, default=None,
                        help=f"IPOPT iterations of the sprint ({d.sprint_iterations}; --quick: {QUICK.sprint_iterations})")
    parser.add_argument("--max-wall-time", type=positive_float, default=None,
                        help=f"seconds of IPOPT per optimisation stage ({d.max_wall_time:g})")
    parser.add_argument("--verify-timestep", type=float, default=None,
                        help=f"project the optimum, t_f held, onto RK4 at this finer step [s] ({d.verify_timestep:g}; "
                             f"0 and --quick: skip)")
    parser.add_argument("--burst", type=int, default=None,
                        help=f"IPOPT iterations per restart while infeasible ({d.burst})")
    parser.add_argument("--threads", type=int, default=default_threads(), help="rollout threads")
    parser.add_argument("--resume", action="store_true", help="reuse OUT's finished stages (walk, run, sprint)")


def settings_from(args: argparse.Namespace) -> ChainSettings:
    """The defaults (or ``QUICK`` with ``--quick``) with the options given."""
    base = QUICK if args.quick else ChainSettings()
    given = {name: getattr(args, name) for name in ("nodes", "continuation_steps", "restoration_iterations",
                                                    "run_iterations", "sprint_iterations", "max_wall_time",
                                                    "verify_timestep", "burst") if getattr(args, name) is not None}
    return replace(base, **given)


def sprint_model():
    """The Ch. 5 model: musculo_biped.xml with heel and ball contact only."""
    model = load_model(MUSCULO_BIPED)
    set_contact_points(model, "sprint")
    return model


def _interior(problem: ShootingProblem, guess: Guess) -> Guess:
    """The guess clipped ``GUESS_MARGIN`` of each range inside its bounds (a variable on a bound
    does not move in a Newton projection)."""
    s_margin = GUESS_MARGIN * (problem.state_upper - problem.state_lower)
    u_margin = GUESS_MARGIN * (problem.control_upper - problem.control_lower)
    return Guess(guess.final_time, np.clip(guess.states, problem.state_lower + s_margin, problem.state_upper - s_margin),
                 np.clip(guess.controls, problem.control_lower + u_margin, problem.control_upper - u_margin))


def _feasible(shooting: MultipleShooting, w: np.ndarray, iterations: int):
    """Levenberg-Marquardt restoration, then the max-norm Newton projection."""
    restored = restore(shooting, w, tolerance=PROJECTION_TOLERANCE, max_iterations=iterations, verbose=True)
    if restored.converged:
        return restored
    return project(shooting, restored.w, tolerance=PROJECTION_TOLERANCE, max_iterations=iterations, verbose=True)


def _stage(name: str, out: Path, resume: bool, compute) -> tuple[dict, dict]:
    """A chain stage: ``compute()`` -> (solution arrays, info), written to OUT/name/, or read
    back with ``resume``."""
    folder = out / name
    if resume and (folder / "solution.npz").is_file() and (folder / "stage.json").is_file():
        print(f"max-speed: {name} stage read from {folder}", flush=True)
        return read_solution(folder / "solution.npz"), read_json(folder / "stage.json")
    folder.mkdir(parents=True, exist_ok=True)
    sol, info = compute(folder)
    write_solution(folder / "solution.npz", model=MUSCULO_BIPED, **sol)
    write_json(folder / "stage.json", info)
    return sol, info


def _optimise(shooting: MultipleShooting, guess: Guess, *, settings: ChainSettings, iterations: int, folder: Path,
              label: str, feasible_start: bool) -> tuple[dict, dict]:
    """IPOPT towards the optimum within ``iterations`` and ``settings.max_wall_time``.  From an
    infeasible start, bursts of ``settings.burst`` iterations (``INFEASIBLE_SOLVER``), each
    restarted from the previous one's most feasible iterate (a fresh barrier and multipliers gain
    feasibility several times faster here than one long run), until one's end projects onto the
    constraints; from there (or a feasible start) one run of ``SOLVER`` and its projection.  If
    nothing projects, the most feasible iterate's restoration is the end (then not feasible)."""
    start = time.perf_counter()
    done, bursts, feasible, end, method = 0, [], None, None, "ipopt"
    w_guess, result = guess, None

    def remaining() -> float:
        return settings.max_wall_time - (time.perf_counter() - start)

    if not feasible_start:
        while done < iterations and remaining() > 0:
            options = replace(INFEASIBLE_SOLVER, max_iterations=min(settings.burst, iterations - done),
                              max_wall_time=remaining())
            result = solve(shooting, w_guess, options, out_dir=folder)
            done += result.iterations
            violation = float(np.max(np.abs(shooting.defects(result.w))))  # its most feasible iterate
            bursts.append({"iterations": result.iterations, "max_defect": violation, "objective": result.objective})
            print(f"{label}: burst {len(bursts)}, {done} iterations, max defect {violation:.2e}", flush=True)
            if violation <= max(INFEASIBLE_SOLVER.candidate_violations):  # else Newton steps stall far out
                feasible = project_result(shooting, result, tolerance=PROJECTION_TOLERANCE, label=label)
            if feasible is not None or result.iterations == 0:
                break
            w_guess = Guess(*shooting.unpack(shooting.unscale(result.w)))
        if feasible is not None:
            w_guess, method = Guess(*shooting.unpack(shooting.unscale(feasible.w))), "bursts"
    if feasible_start or feasible is not None:
        options = replace(SOLVER, max_iterations=max(iterations - done, 1), max_wall_time=max(remaining(), 1.0))
        result = solve(shooting, w_guess, options, out_dir=folder)
        done += result.iterations
        end = project_result(shooting, result, tolerance=PROJECTION_TOLERANCE, label=label) or feasible
        method = "ipopt" if end is not feasible else method
    if end is None:
        last = result.w if result is not None else shooting.check_guess(guess)
        end, method = _feasible(shooting, last, settings.restoration_iterations), "restoration"
    converged = result is not None and result.success and method == "ipopt"
    info = {"iterations": done, "status": result.status if result else "no iterations", "ipopt_converged": converged,
            "ipopt_objective": result.objective if result else None, "feasible": bool(end.converged), "end": method,
            "max_defect": end.max_defect, "max_violation": end.max_violation, "bursts": bursts,
            "wall_time": time.perf_counter() - start}
    print(f"{label}: {info['status']} after {done} iterations; end {method}, "
          f"{'feasible' if end.converged else 'not feasible'} (max defect {end.max_defect:.1e})", flush=True)
    return solution_arrays(shooting, end.w), info


def run(args: argparse.Namespace) -> dict:
    settings = settings_from(args)
    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    n_nodes = settings.nodes
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    clock = time.perf_counter()
    model = sprint_model()
    threads = int(args.threads)

    def walk_stage(folder):
        walk_model = load_model(MUSCULO_BIPED)
        return walk_nodes(walk_model, walk_step(walk_model), n_nodes=n_nodes)

    walk_sol, walk_info = _stage("walk", out, args.resume, walk_stage)

    def run_stage(folder):
        return periodic_run(model, walk_sol, settings, threads=threads, folder=folder, resume=args.resume)

    run_sol, run_info = _stage("run", out, args.resume, run_stage)
    run_step_length = float(run_sol["qpos"][-1, 0] - run_sol["qpos"][0, 0])
    build = partial(_sprint_factory, model, step_length=run_step_length)

    def sprint_stage(folder):
        guess = solution_guess(run_sol)  # t_f bounded by the run's
        shooting = MultipleShooting(build(n_nodes=n_nodes, substeps=substeps_for(guess.final_time, n_nodes, MAX_TIMESTEP),
                                          final_time_max=guess.final_time), threads=threads)
        return _optimise(shooting, _interior(shooting.problem, guess), settings=settings,
                         iterations=settings.sprint_iterations, folder=folder, label="sprint",
                         feasible_start=bool(run_info["feasible"]))

    sol, sprint_info = _stage("sprint", out, args.resume, sprint_stage)
    verification = None
    if settings.verify_timestep > 0 and sprint_info["feasible"]:
        driver = StageDriver(build, max_timestep=MAX_TIMESTEP, threads=threads, projection_tolerance=PROJECTION_TOLERANCE)
        verification = driver.verify(sol, max_timestep=settings.verify_timestep)
    summary = report(model, sol, build=build, threads=threads, out=out, quick=bool(args.quick),
                     stages={"walk": walk_info, "run": run_info, "sprint": sprint_info}, verification=verification,
                     wall_time=time.perf_counter() - clock, video=args.video)
    write_json(out / "summary.json", summary)
    return summary


def _sprint_factory(model, *, n_nodes: int, substeps: int, final_time_max: float, step_length: float):
    return sprint_problem(model, n_nodes=n_nodes, substeps=substeps, step_length=step_length,
                          final_time_bounds=(SPRINT_FINAL_TIME[0], final_time_max))


def report(model, sol: dict, *, build, threads: int, out: Path, quick: bool, stages: dict, verification,
           wall_time: float, video: Path | None = None) -> dict:
    """summary.json's content: the measures of the step, its checks and the active bounds; writes
    solution.npz, the figures and (``video``) an MP4 of a few strides."""
    from gait_envs.studies.musculo_figures import stride_video, write_all

    n = len(sol["t"])
    substeps = int(round((sol["t"][1] - sol["t"][0]) / sol["timestep"][0]))
    shooting = MultipleShooting(build(n_nodes=n, substeps=substeps, final_time_max=float(sol["t"][-1])),
                                threads=threads)
    w = shooting.check_guess(solution_guess(sol), tolerance=1e-6)
    defects = shooting.defects(w)
    problem = shooting.problem
    tf, states, controls = shooting.unpack(shooting.unscale(w))
    fine = replay(model, sol, REPLAY_SUBSTEPS)
    measures = step_measures(model, sol, fine)
    audit = loophole_audit(model, fine)
    write_solution(out / "solution.npz", model=MUSCULO_BIPED, **{k: sol[k] for k in ("t", "qpos", "qvel", "act", "ctrl", "timestep")})
    figures = [str(p) for p in write_all(out, model=model, sol=sol, fine=fine)]
    iterations = sum(int(stages[k].get("iterations", 0)) for k in ("run", "sprint"))
    summary = {
        "study": "max-speed",
        "quick": quick,
        **{k: measures[k] for k in ("speed", "mean_node_hip_speed", "stride_length", "step_length",
                                    "stride_frequency", "step_time", "peak_grf_bw", "contact_time",
                                    "contact_fraction", "propulsive_work", "peak_ankle_power")},
        "peak_joint_power": measures["peak_joint_power"],
        "max_continuity_violation": float(np.max(np.abs(defects))),
        "periodicity_violation": periodicity_violation(problem, states),
        "feasible": bool(stages["sprint"]["feasible"]),
        "converged": bool(stages["sprint"]["ipopt_converged"]),
        "verified": None if verification is None else bool(verification.report["converged"]),
        "verification": None if verification is None else verification.report,
        "n_nodes": n, "n_variables": shooting.n_var, "substeps": substeps, "timestep": float(sol["timestep"][0]),
        "iterations": iterations,
        "wall_time": wall_time,
        "stages": stages,
        "audit": audit,
        "active_bounds": active_bounds(shooting, w),
        "active_constraints": active_trajectory_constraints(problem, tf, states, controls),
        "thesis": None if quick else THESIS,
        "units": UNITS,
        "figures": figures,
    }
    if video is not None:
        summary["video"] = str(stride_video(Path(video), model, fine))
    shooting.close()
    return summary
