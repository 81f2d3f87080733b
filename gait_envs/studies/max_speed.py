"""max-speed: the musculoskeletal biped's fastest periodic sprint (thesis Ch. 5, eqs. 5.12-5.17).

One step under bilateral symmetry (``musculo_step``: n nodes, piecewise-constant excitations,
free t_f, Appendix B's bounds, heel and ball contact), solved along the thesis' chain of
guesses (§5.2.3):

1. one step of the Geyer-Herr reflex walk, right heel strike to left heel strike, resampled
   at the nodes and re-simulated (no continuity defects);
2. that step restored on the sprint's heel and ball contact at its own speed and step time
   (``contact_walk``: the change of contact model is most of the run continuation's first
   violation, ``benchmarks/run_start.py``);
3. a periodic run at 3.15 m/s with Cavanagh & Kram's stride frequency 1.38 Hz (so t_f and the
   step length are prescribed) that minimises the integral of the summed squared activations:
   Levenberg-Marquardt restorations along a continuation from the walk's speed, step time and
   (widened) bounds to the run's, then IPOPT;
4. from that run, the step that maximises the mean forward hip speed at the nodes (eq. 5.14).

With ``--run-source jog`` a step made from the Ch. 3 PD jog (``studies.jog_run``) replaces stages 1-2 and
the run continuation: the run stage re-seats the jog stage's end and runs IPOPT at that end's speed and
step time (the run's, or slower where the stance soleus could not carry the run and the jog stage backed
off, ``--backoff``).

From an infeasible start each optimisation stage restores feasibility first (Levenberg-Marquardt,
then restarted IPOPT bursts if that stops short), then runs IPOPT from the first feasible point and
ends with a Newton projection of its last (or best near-feasible) iterate.  The sprint stage runs
feasible SLP there instead (``--sprint-optimiser``, ``optimizers.fslp``: every iterate on the
constraints; IPOPT's iterates crept at violations of 1e-3 on this problem, "Session 28"); the optimum
is verified by projecting it, t_f held, onto RK4 at half its step.  Each stage integrates RK4 at
the step that keeps its guess' stiffest mode within ``STABILITY_SAFETY`` of RK4's stability limit
(at most ``MAX_TIMESTEP`` = 0.1 ms, never the MJCF's 0.25 ms): the contact damping stiffens with
the load, and past the limit RK4 amplifies perturbations in stance by up to 6e7, so the
finite-difference Jacobians are noise (docs/model-notes.md, "Maximum-speed sprint").  A long sprint
solve moves the load and shortens the step, so ``--sprint-rounds`` re-derives the sprint's steps from
each round's end (``sprint_rounds``, "Session 29").  Writes
``walk/``, ``contact/``, ``run/`` and ``sprint/`` (each stage's solution.npz, stage.json and IPOPT or
FSLP checkpoints; ``--resume`` reads finished stages back and continues one that ended infeasible from
its end), summary.json, solution.npz (the sprint step) and figures.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import casadi as ca
import mujoco
import numpy as np

from gait_envs.commandline import json_list, positive_float
from gait_envs.controllers.reflex import walk
from gait_envs.io import read_json, read_solution, write_json, write_solution
from gait_envs.models import SIDES, apply_edits, body_weight, load_model
from gait_envs.models.musculo import MUSCLES, MUSCULO_BIPED, set_contact_points
from gait_envs.optimizers import (AverageSpeed, Guess, MeanVelocity, MultipleShooting, ShootingProblem,
                                  SolverOptions, SquaredStateIntegral, StageDriver, project_result, resample,
                                  solution_arrays, solution_guess, solution_substeps, solve, substeps_for)
from gait_envs.optimizers.diagnostics import active_bounds, active_trajectory_constraints
from gait_envs.optimizers.feasibility import Projection, past, project, reseat, restore, restore_then_project
from gait_envs.optimizers.fslp import CHECKPOINT as FSLP_CHECKPOINT, FSLPOptions, fslp, read_hessian
from gait_envs.optimizers.ipopt import default_threads
from gait_envs.optimizers.stability import RK4_LIMIT, stiffest_rates
from gait_envs.studies.musculo_step import (ContactPointHeights, EccentricLimit, FlightClearance, loophole_audit,
                                           periodicity_violation, rephased, replay, step_measures, step_problem,
                                           swing_landing)
from gait_envs.studies.reflex_walk import stance_starts

N_NODES = 50  # thesis: 50 nodes per step (3301 variables with one excitation per node)
RUN_SPEED = 3.15  # m/s, the intermediate periodic run (§5.2.3, Cavanagh & Kram 1989)
RUN_STRIDE_FREQUENCY = 1.38  # Hz, same source (stride length 2.27 m)
WALK_SETTLE = 4.0  # s of reflex walking before the step that seeds the chain
SPRINT_FINAL_TIME = (0.1, 0.6)  # s, bounds of one sprint step's t_f (never active: thesis 0.228 s)
MAX_TIMESTEP = 1e-4  # s: the optimiser's largest RK4 step (at the MJCF's 0.25 ms RK4 is unstable in stance, model-notes)
STABILITY_SAFETY = 0.7  # each stage's RK4 step: this share of the stability limit at its guess' stiffest point
# A sprint round (one of several) ends once its iterate's RK4 steps come within this share of the stability limit: in
# results/max-speed-jog-s29-rounds round 2 went from 0.70 to 1.05, and there every projection failed down to a trust
# radius of 1e-6; the next round, on steps re-derived from that end, gained again (docs/model-notes.md, "Session 29")
RESTEP_RATIO = 0.9
STIFFNESS_SAMPLES = 8  # points per interval at which the stiffest mode is also evaluated
STIFFNESS_SPREAD = 1  # intervals on each side of a stiff one that take its RK4 step too
RESTORATION_ITERATIONS = 20  # Levenberg-Marquardt iterations per continuation step (default)
PROJECTION_TOLERANCE = 1e-7  # max violation after a projection [m, rad, m/s, rad/s, m]
GUESS_MARGIN = 1e-3  # the resampled walk is clipped this fraction of each range inside the bounds
REPLAY_SUBSTEPS = 4  # fine replay for the measures and checks: a quarter of the solve's step
VERIFY_REFINEMENT = 2  # the optimum is projected, t_f held, onto RK4 at its step / this
SPEED_INCREMENT = 0.3  # m/s, first step of the sprint's speed continuation
SPEED_INCREMENT_MIN = 0.02  # m/s: the continuation stops when its step falls below this
CONTINUATION_ITERATIONS = 8  # Levenberg-Marquardt iterations per speed step before the step is halved
NEWTON_START = 1e-2  # a continuation step's restoration ending below this max violation is finished by Newton steps
RESTORATION_STALL = (3, 0.1)  # a run-continuation step's restoration stops where 3 iterations cut its 2-norm < 10 %
FINISH_ROUNDS = 3  # re-seats of the muscle states in a run-continuation step's finish (``finish_step``)
FINISH_NEWTON = 2  # Newton steps after each re-seat, at least ...
FINISH_NEWTON_MAX = 6  # ... and at most, going on while each step cuts the max violation by FINISH_CONTRACTION
FINISH_CONTRACTION = 0.1  # a fall slower than this: Newton has stopped converging quadratically, re-seat instead
STEP_SCHEDULES = ("time", "length")  # what the run continuation moves evenly from the walk's to the run's
RUN_SOURCES = ("walk", "jog")  # where the run continuation starts: the reflex walk, or the PD jog (studies.jog_run)
JOG_MAPPINGS = ("slip", "run")  # the jog stage maps the jog's own step, or that step scaled to the run's (jog_run)
# the jog stage's motor-free end and the flight stage's end, where not feasible, restored this much slower (m/s, the
# step time held, ``slower_run``) at each of at most BACKOFF_STEPS back-offs: the jog's at the run's 3.15 m/s stops at
# 4.3e-4 (the stance soleus cannot carry the step), at 3.0 m/s at 6.5e-5, at 2.85 m/s it is feasible
# (results/max-speed-jog-s25, docs/model-notes.md "Session 25")
BACKOFF = 0.15
BACKOFF_STEPS = 3
# chain options a run continuation and its run stage record, with their CLI flag and the value a file
# written before the option existed was made with
RECORDED_OPTIONS = (("run_liftoff", "--run-liftoff", None), ("step_schedule", "--step-schedule", "time"),
                    ("run_source", "--run-source", "walk"), ("jog_mapping", "--jog-mapping", "slip"))
# IPOPT from a feasible start whose activations and excitations sit on their bounds (as the sprint's): a
# monotone barrier from 1e-7 and a filter that refuses steps beyond a 1-norm violation of 1e-2.  With the
# adaptive barrier (or mu 1e-3) and IPOPT's default filter limit the sprint's first iterates lost speed and
# feasibility together (0.57 m/s and a violation of 3 in 6 iterations, docs/model-notes.md).  It stops where
# the objective moved by at most 1e-4 (relative) in 15 iterations: the sprint stage's IPOPT of
# results/max-speed-jog-s26 gained 0.0005 m/s in its last 65 iterations (1000 s) at violations of about 1e-3
# (docs/model-notes.md, "Session 27"); the projection then ends the stage.
SOLVER = SolverOptions(tolerance=1e-5, constraint_tolerance=1e-6, bound_push=1e-6, bound_frac=1e-6, mu_init=1e-7,
                       mu_strategy="monotone", infeasibility_limit=1e-2, second_order_corrections=0,
                       stall_iterations=15, stall_change=1e-4)


@dataclass(frozen=True)
class ChainSettings:
    """How far each stage of the chain runs."""

    nodes: int = N_NODES
    # restorations from the walk's (speed, step time, bounds) to the run's: a twelfth of the way each, the
    # count that was run (its first three feasible after finish_step; docs/model-notes.md, "Session 17")
    continuation_steps: int = 12
    restoration_iterations: int = RESTORATION_ITERATIONS  # per continuation step
    run_iterations: int = 300  # IPOPT, the 3.15 m/s run
    sprint_iterations: int = 300  # IPOPT, the sprint (or LPs, with sprint_optimiser "fslp")
    sprint_optimiser: str = "fslp"  # what optimises the sprint from its feasible start (OPTIMISERS)
    # optimiser runs of the sprint, each (max_wall_time) from the last one's end on RK4 steps re-derived from that end:
    # a solve shortens the step and moves the heel strike, so steps derived at its start get finer than needed and
    # drift toward RK4's limit where the load moved (ratio 0.93 at results/max-speed-jog-s28-fslp-resumed2's end)
    sprint_rounds: int = 1
    max_wall_time: float = 1800.0  # s of IPOPT per optimisation stage
    # s of the optimiser (FSLP/FSQP or IPOPT) once a stage has a feasible start, on top of what its restoration took;
    # None: max_wall_time covers both, so a hard restoration leaves the optimiser less (sensitivity cases compared
    # on equal optimiser time need this)
    optimiser_wall_time: float | None = None
    # s after IPOPT for projecting (and restoring) its iterates; None: no deadline. Past it the stage ends at its
    # feasible start if nothing projected (optimise_stage)
    projection_time: float | None = None
    burst: int = 10  # IPOPT iterations per restart while infeasible
    speed_increment: float = SPEED_INCREMENT  # m/s, first step of the sprint's speed continuation (0: none)
    speed_steps: int = 40  # most target speeds the continuation tries
    timestep: float | None = None  # s: each stage's RK4 step (None: from its guess' stiffest mode, stable_substeps)
    verify_timestep: float | None = None  # s (None: the sprint's step / VERIFY_REFINEMENT; 0: no verification)
    flight_liftoffs: tuple[float, ...] = ()  # the flight stage's liftoffs (shares of the step; (): no flight stage)
    run_liftoff: float | None = None  # the run continuation's FlightClearance liftoff (share of the step; None: none)
    flight_clearance_steps: int = 0  # > 0: the flight stage's last liftoff met in this many steps of clearance_schedule
    flight_heel_strike: bool = False  # the flight stage starts from the run cut at its swing foot's landing
    step_schedule: str = "time"  # the run continuation moves the step time ("time") or length ("length") evenly
    run_source: str = "walk"  # the run continuation starts from the reflex walk ("walk") or the PD jog ("jog")
    jog_mapping: str = "slip"  # the jog stage's step: the jog's own ("slip") or scaled to the run's ("run")
    backoff: float = BACKOFF  # m/s: an infeasible jog or flight stage end restored this much slower (0: not)
    backoff_steps: int = BACKOFF_STEPS  # ... at most this many times

    def __post_init__(self):
        counts = (self.nodes - 2, self.continuation_steps - 1, self.restoration_iterations, self.run_iterations,
                  self.sprint_iterations, self.burst - 1, self.speed_steps, self.flight_clearance_steps,
                  self.backoff_steps, self.sprint_rounds - 1)
        if min(counts) < 0 or not all(float(c).is_integer() for c in counts):
            raise ValueError(f"ChainSettings needs nodes >= 2, continuation_steps >= 1, sprint_rounds >= 1 and "
                             f"iteration counts >= 0, got {self!r}")
        verify = 0.0 if self.verify_timestep is None else self.verify_timestep
        if not (self.max_wall_time > 0 and np.isfinite(verify) and verify >= 0 and np.isfinite(self.speed_increment)
                and self.speed_increment >= 0 and (self.timestep is None or 0 < self.timestep <= MAX_TIMESTEP)):
            raise ValueError(f"ChainSettings needs max_wall_time > 0, verify_timestep >= 0, speed_increment >= 0 and "
                             f"timestep None or in (0, MAX_TIMESTEP], got {self!r}")
        if self.optimiser_wall_time is not None and not (np.isfinite(self.optimiser_wall_time)
                                                         and self.optimiser_wall_time > 0):
            raise ValueError(f"ChainSettings.optimiser_wall_time must be a positive number of seconds or None, "
                             f"got {self.optimiser_wall_time!r}")
        if self.projection_time is not None and not (np.isfinite(self.projection_time) and self.projection_time > 0):
            raise ValueError(f"ChainSettings.projection_time must be a positive number of seconds or None, "
                             f"got {self.projection_time!r}")
        if not all(np.isfinite(x) and 0 < x <= 1 for x in self.flight_liftoffs):
            raise ValueError(f"ChainSettings.flight_liftoffs must be shares of the step in (0, 1], "
                             f"got {self.flight_liftoffs!r}")
        if self.run_source not in RUN_SOURCES:
            raise ValueError(f"ChainSettings.run_source must be one of {RUN_SOURCES}, got {self.run_source!r}")
        if self.jog_mapping not in JOG_MAPPINGS or (self.jog_mapping != "slip" and self.run_source != "jog"):
            raise ValueError(f"ChainSettings.jog_mapping must be one of {JOG_MAPPINGS} (other than 'slip' only with "
                             f"run_source 'jog'), got {self.jog_mapping!r} with run_source {self.run_source!r}")
        if not (np.isfinite(self.backoff) and 0 <= self.backoff < RUN_SPEED):
            raise ValueError(f"ChainSettings.backoff must be a speed step in [0, {RUN_SPEED:g}) m/s, "
                             f"got {self.backoff!r}")
        if self.sprint_optimiser not in OPTIMISERS:
            raise ValueError(f"ChainSettings.sprint_optimiser must be one of {OPTIMISERS}, "
                             f"got {self.sprint_optimiser!r}")
        if self.step_schedule not in STEP_SCHEDULES:
            raise ValueError(f"ChainSettings.step_schedule must be one of {STEP_SCHEDULES}, got {self.step_schedule!r}")
        if self.run_liftoff is not None and not (np.isfinite(self.run_liftoff) and 0 < self.run_liftoff <= 1):
            raise ValueError(f"ChainSettings.run_liftoff must be a share of the step in (0, 1] or None, "
                             f"got {self.run_liftoff!r}")


# From an infeasible start (a restoration that did not converge): IPOPT's own barrier start and bound push,
# so that variables on their bounds (activations and excitations at 0.01, the knee at 0) move freely.
INFEASIBLE_SOLVER = SolverOptions(tolerance=1e-5, constraint_tolerance=1e-6)
# What optimises a stage from its feasible point: IPOPT (SOLVER, then the projection of its iterates) or feasible
# SLP (optimizers.fslp: every iterate projected; on the sprint it gains where IPOPT's iterates creep at a
# violation of 1e-3, docs/model-notes.md "Session 28").  Its iterates meet the stage's projection tolerance.
OPTIMISERS = ("ipopt", "fslp", "fsqp")  # fsqp: FSLP with second-order (SLQP) steps (FSLPOptions.second_order)
FSLP = FSLPOptions(tolerance=PROJECTION_TOLERANCE)
# A pipeline check, not a solve: one IPOPT iteration per stage and no Levenberg-Marquardt steps (each
# costs a Jacobian, 1 + nx + nu rollouts of the whole step: 15 s at 12 nodes and 0.1 ms on 2 cores).
QUICK = ChainSettings(nodes=12, continuation_steps=1, restoration_iterations=0, run_iterations=1, sprint_iterations=1,
                      speed_steps=1, timestep=MAX_TIMESTEP, verify_timestep=0.0, backoff_steps=1)
WALK_MODEL_NOTE = "walk stage on the 11-point walking model (the reflex walk's own), the contact stage and later on heel and ball"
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
    "swing_time": "s of one foot's swing per stride",
    "touchdowns_per_stride": "landings of one foot per stride (a run: 1; a foot that lifts and lands again in stance: 2)",
    "brush_time": "s per stride one foot is loaded outside its stance (its longest loading): a swinging toe on the floor",
    "brush_peak_grf_bw": "body weights, largest vertical GRF of those loadings",
    "brush_horizontal_impulse": "N s, horizontal GRF impulse of those loadings per stride (negative: it brakes)",
    "effective_impulse": "N s, vertical GRF impulse above body weight per stance (Weyand et al. 2000)",
    "propulsive_work": "J, positive joint work while a loaded foot pushes forward (GRF_x > 0), per stance",
    "peak_ankle_power": "W/kg, largest ankle moment x angular velocity / body mass",
    "max_continuity_violation": "max |defect| [m, rad, m/s, rad/s, m, -]",
    "periodicity_violation": "max |s_n - mirror(s_1)| over every state but x",
    "wall_time": "s of this invocation (stages read back with --resume cost nothing)",
    "stages_wall_time": "s, the contact, run and sprint stages' own restorations and IPOPT (each stage's last computation; "
                        "the sprint's continuation is in its log)",
    "audit.*_n": "N", "audit.max_joint_*_nm": "N m", "audit.impulse_beyond_friction_cone_bw_s": "body weights x s",
    "audit.sliding_friction_impulse_bw_s": "body weights x s of friction at points sliding at >= 0.95 of the cone",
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


def continuation_target(walk: Guess, share: float, *, speed: float = RUN_SPEED,
                        stride_frequency: float = RUN_STRIDE_FREQUENCY, schedule: str = "time") -> tuple[float, float]:
    """(speed, step time) ``share`` of the way from ``walk``'s to the run's: the speed evenly, and the
    step time (``schedule`` "time") or the step length ("length": the step time is that length over
    the speed) evenly."""
    if schedule not in STEP_SCHEDULES:
        raise ValueError(f"schedule must be one of {STEP_SCHEDULES}, got {schedule!r}")
    walk_speed = float((walk.states[-1, 0] - walk.states[0, 0]) / walk.final_time)
    v = walk_speed + (speed - walk_speed) * share
    run_time = 0.5 / stride_frequency
    if schedule == "time":
        return v, walk.final_time + (run_time - walk.final_time) * share
    walk_length = walk_speed * walk.final_time
    return v, (walk_length + (speed * run_time - walk_length) * share) / v


def continuation_guess(walk: Guess, previous: Guess, share: float, *, n_nodes: int, nq: int, speed: float = RUN_SPEED,
                       stride_frequency: float = RUN_STRIDE_FREQUENCY,
                       schedule: str = "time") -> tuple[Guess, float, float]:
    """(guess, speed, step time) of the run continuation's step ``share`` of the way from the walk's
    speed and step time (``schedule`` "time") or step length ("length": the step time is that
    length over the speed) to the run's: ``previous`` (the last step's end, or the walk) stretched there."""
    v, tf = continuation_target(walk, share, speed=speed, stride_frequency=stride_frequency, schedule=schedule)
    nodes = np.linspace(0.0, previous.final_time, n_nodes)
    return run_guess((nodes, previous.states, previous.controls), n_nodes=n_nodes, nq=nq, speed=v, step_time=tf), v, tf


def run_problem(model, *, n_nodes: int, substeps: int, speed: float = RUN_SPEED,
                stride_frequency: float = RUN_STRIDE_FREQUENCY, liftoff: float | None = None,
                clearance_lower: np.ndarray | None = None) -> ShootingProblem:
    """Stage 2: the periodic step at a prescribed speed and stride frequency (t_f = 1/(2 SF))
    minimising the integral of the summed squared activations; with ``liftoff`` (a share of the
    step), the feet held off the floor as in a run (``FlightClearance``), each row at or above 0
    or, where given, its ``clearance_lower`` [m] (<= 0: a depth in the floor it may still reach,
    ``clearance_schedule``)."""
    step_time = 0.5 / stride_frequency
    p = step_problem(model, n_nodes=n_nodes, substeps=substeps, step_length=speed * step_time,
                     final_time_bounds=(step_time, step_time))
    p.add_constraint("average speed [m/s]", MeanVelocity(), lower=speed)
    if liftoff is not None:
        clearance = FlightClearance(p, liftoff)
        rows = clearance.size(n_nodes)
        lower = np.zeros(rows) if clearance_lower is None else np.asarray(clearance_lower, dtype=float)
        if lower.shape != (rows,):
            raise ValueError(f"clearance_lower must hold {rows} depths [m], one per flight clearance row, "
                             f"got shape {lower.shape}")
        bad = np.flatnonzero(~(np.isfinite(lower) & (lower <= 0.0)))
        if bad.size:
            raise ValueError(f"clearance_lower must be finite depths <= 0 [m], "
                             f"got {float(lower[bad[0]])!r} in row {bad[0]}")
        p.add_constraint("flight clearance [m]", clearance, lower=lower, upper=np.full(rows, np.inf))
    p.add_objective(SquaredStateIntegral(activation_states()))
    return p


CLEARANCE_EXPONENT = 1.0 / 3.0  # depth bound ~ (1 - share)^this: eq. 5.8's load ~ depth^3 falls linearly


def walk_depths(model, states: np.ndarray, liftoff: float) -> np.ndarray:
    """How deep [m] (<= 0) the nodes ``states`` hold each row of the ``FlightClearance`` of
    ``liftoff`` in the floor: 0 where the point is above it."""
    probe = run_problem(model, n_nodes=len(states), substeps=1, liftoff=liftoff)
    (clearance,) = [c.term for c in probe.trajectory_constraints if isinstance(c.term, FlightClearance)]
    return np.minimum(clearance.values(model, states[:, :model.nq]), 0.0)


def clearance_schedule(depths: np.ndarray, share: float) -> np.ndarray:
    """The flight clearance's lower bounds of the run continuation's step ``share`` of the way from
    the walk (whose ``depths`` they hold at 0) to the run (0: every row off the floor): the depths
    times (1 - share)^``CLEARANCE_EXPONENT``, so that the load a held point may still carry,
    about k2 depth^3 under eq. 5.8, falls linearly along the continuation.  The walk's trailing
    push-off and late single support are brought off the floor while the speed rises, instead of
    in one step at the run (docs/model-notes.md, "Session 19")."""
    return depths * clearance_factor(share)


def clearance_factor(share: float) -> float:
    """The share of the walk's depths that ``clearance_schedule`` allows ``share`` of the way."""
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"share must lie in [0, 1], got {share!r}")
    return (1.0 - share) ** CLEARANCE_EXPONENT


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
        states[j + 1] = shooting.integrate(guess.final_time, states[j], guess.controls[j], intervals=[j])[0]
    return Guess(guess.final_time, states, guess.controls)


def _interval_samples(model, guess: Guess, timestep) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``interval_samples`` and the interval of each sample."""
    data = mujoco.MjData(model)
    nq, nv = model.nq, model.nv
    m = len(guess.states) - 1
    interval = guess.final_time / m
    steps = np.maximum(1, np.ceil(interval / np.broadcast_to(np.asarray(timestep, float), (m,)) - 1e-9)).astype(int)
    saved = model.opt.timestep
    states, controls, index = [], [], []
    try:
        for j, (x, u) in enumerate(zip(guess.states[:-1], guess.controls)):
            model.opt.timestep = interval / steps[j]
            keep = set(np.linspace(0, steps[j], STIFFNESS_SAMPLES, endpoint=False).astype(int))
            data.qpos[:], data.qvel[:], data.act[:] = x[:nq], x[nq:nq + nv], x[nq + nv:]
            data.ctrl[:] = u
            for k in range(steps[j]):
                if k in keep:
                    states.append(np.concatenate([data.qpos, data.qvel, data.act]))
                    controls.append(u)
                    index.append(j)
                mujoco.mj_step(model, data)
    finally:
        model.opt.timestep = saved
    return np.array(states), np.array(controls), np.array(index)


def interval_samples(model, guess: Guess, timestep) -> tuple[np.ndarray, np.ndarray]:
    """``STIFFNESS_SAMPLES`` states (qpos, qvel, act) evenly inside each interval of ``guess``,
    integrated from its node under its held control at ``timestep`` (one step, or one per
    interval), and those controls: the heel strike's load peak falls between nodes."""
    states, controls, _ = _interval_samples(model, guess, timestep)
    return states, controls


def interval_rates(model, guess: Guess, timestep, nodes: np.ndarray | None = None) -> np.ndarray:
    """The stiffest rate [1/s] of each interval of ``guess``: at its two nodes (``nodes``, the
    ``stiffest_rates`` of its nodes if already computed) and at its ``interval_samples``
    integrated at ``timestep`` (one step, or one per interval)."""
    if nodes is None:
        nodes = stiffest_rates(model, guess.states, guess.controls)
    states, controls, index = _interval_samples(model, guess, timestep)
    rates = np.maximum(nodes[:-1], nodes[1:])
    np.maximum.at(rates, index, stiffest_rates(model, states, controls))
    return rates


def stable_substeps(model, guess: Guess, n_nodes: int, timestep: float | None = None) -> np.ndarray:
    """RK4 steps for each of the ``n_nodes - 1`` intervals of ``guess``' step time, each within
    ``STABILITY_SAFETY`` of RK4's stability limit at the stiffest of its nodes and of its
    ``interval_samples`` (at the nodes' step halved) and of its ``STIFFNESS_SPREAD`` neighbours on
    each side (a solve moves the heel strike), and at most ``MAX_TIMESTEP``.  The contact damping
    stiffens with the load (the first 3.15 m/s run reached -5.6e4 1/s at its nodes and -6.4e4 1/s
    at a heel strike between them, past the limit of its own step), and past the limit the
    Jacobians are noise (``optimizers.stability``); a swing interval is 5-25 times less stiff than
    the heel strike, and one step for all would cost it as much.  A given ``timestep`` is used
    for every interval."""
    if timestep is not None:
        return np.full(n_nodes - 1, substeps_for(guess.final_time, n_nodes, timestep))
    nodes = stiffest_rates(model, guess.states, guess.controls)
    node_step = np.minimum(MAX_TIMESTEP, STABILITY_SAFETY * RK4_LIMIT / np.maximum(nodes[:-1], nodes[1:]))
    rates = interval_rates(model, guess, 0.5 * node_step, nodes)
    spread = rates.copy()
    for k in range(1, STIFFNESS_SPREAD + 1):
        spread[k:] = np.maximum(spread[k:], rates[:-k])
        spread[:-k] = np.maximum(spread[:-k], rates[k:])
    on_grid = _on_grid(spread, n_nodes - 1)
    step = np.minimum(MAX_TIMESTEP, STABILITY_SAFETY * RK4_LIMIT / on_grid)
    return np.maximum(1, np.ceil(guess.final_time / ((n_nodes - 1) * step) - 1e-9)).astype(np.int64)


def _on_grid(rates: np.ndarray, intervals: int) -> np.ndarray:
    """Per-interval ``rates`` of one grid on ``intervals`` equal intervals of the same span: each
    new interval takes the largest rate of the old intervals it overlaps."""
    old = len(rates)
    if old == intervals:
        return rates
    j = np.arange(intervals)
    first = np.floor(j * old / intervals + 1e-9).astype(int)
    last = np.maximum(first, np.ceil((j + 1) * old / intervals - 1e-9).astype(int) - 1)
    return np.array([rates[a:b + 1].max() for a, b in zip(first, last)])


def stability_ratio(shooting: MultipleShooting, w: np.ndarray) -> float:
    """``step_record``'s ``rk4_stability_ratio`` at the scaled point ``w``: the largest product of
    an interval's RK4 step and its stiffest rate (nodes and samples between them) over RK4's limit."""
    guess = Guess(*shooting.unpack(shooting.unscale(w)))
    steps = shooting.interval_timesteps(guess.final_time)
    return float(np.max(steps * interval_rates(shooting.problem.model, guess, steps))) / RK4_LIMIT


def restep_stop(shooting: MultipleShooting, limit: float = RESTEP_RATIO):
    """An ``fslp`` stop: the iterate's ``stability_ratio`` above ``limit`` (its RK4 steps, derived at
    the round's start, near their stability limit where the load moved), so that the next round
    re-derives them."""
    def stop(w: np.ndarray) -> str | None:
        ratio = stability_ratio(shooting, w)
        return f"RK4 steps near their stability limit (ratio {ratio:.2f})" if ratio > limit else None
    return stop


def step_record(shooting: MultipleShooting, guess: Guess) -> dict:
    """The RK4 steps of ``shooting`` at ``guess``' t_f (the finest and the coarsest interval's),
    the stiffest rate at ``guess``' nodes and between them (``interval_rates`` at each interval's
    own step), the largest product of an interval's step and its rate over RK4's limit (< 1:
    stable along the whole step), and the node muscles whose fibre velocity is at its lengthening
    cap (``EccentricLimit``: where a restoration stalls)."""
    steps = shooting.interval_timesteps(guess.final_time)
    model = shooting.problem.model
    nodes = stiffest_rates(model, guess.states, guess.controls)
    rates = interval_rates(model, guess, steps, nodes)
    excess = EccentricLimit(shooting.problem).at_nodes(guess.states)
    return {"timestep": float(steps.min()), "timestep_max": float(steps.max()), "stiffest_rate_nodes": float(nodes.max()),
            "stiffest_rate": float(rates.max()), "rk4_stability_ratio": float(np.max(steps * rates)) / RK4_LIMIT,
            "eccentric_cap_nodes": int(np.sum(excess > 0)), "eccentric_excess_max": float(excess.max())}


def walk_nodes(model, step: tuple[np.ndarray, np.ndarray, np.ndarray], *, n_nodes: int,
               timestep: float | None = None) -> tuple[dict, dict]:
    """Stage 1: the reflex walk's step at ``n_nodes`` on its own model, its nodes re-simulated
    under the resampled excitations at a stable RK4 step (``simulated_nodes``): no continuity
    defects; its mismatch is in the periodicity and in the bounds it leaves (its stance knee is
    hyperextended past Appendix B's 0 deg), which the run's continuation takes up."""
    t, states, ctrl = step
    guess = resample(t, states, ctrl, n_nodes=n_nodes)
    tf = guess.final_time
    problem = step_problem(model, n_nodes=n_nodes, substeps=stable_substeps(model, guess, n_nodes, timestep),
                           step_length=float(guess.states[-1, 0]), final_time_bounds=(tf, tf))
    shooting = MultipleShooting(problem)
    u_margin = GUESS_MARGIN * (problem.control_upper - problem.control_lower)
    guess = Guess(tf, guess.states, np.clip(guess.controls, problem.control_lower + u_margin,
                                            problem.control_upper - u_margin))
    simulated = simulated_nodes(shooting, guess)
    info = {"step_time": tf, "step_length": float(simulated.states[-1, 0] - simulated.states[0, 0]),
            **step_record(shooting, simulated),
            "periodicity_violation": periodicity_violation(problem, simulated.states),
            "bound_excess": _bound_excess(problem, simulated.states), "model": WALK_MODEL_NOTE}
    sol = solution_arrays(shooting, shooting.scale(shooting.pack(tf, simulated.states, simulated.controls)))
    shooting.close()
    return sol, info


def relaxed_bounds(problem: ShootingProblem, states: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """The problem's state bounds widened by ``fraction`` of the amount that ``states`` leave
    them by (plus a margin where they do): 1 holds ``states``, 0 is the problem's own."""
    lower, upper = problem.state_lower, problem.state_upper
    margin = 3 * GUESS_MARGIN * (upper - lower)  # beyond the clip margin of ``interior``
    below = np.maximum(lower - states.min(axis=0), 0.0)
    above = np.maximum(states.max(axis=0) - upper, 0.0)
    return (lower - fraction * np.where(below > 0, below + margin, 0.0),
            upper + fraction * np.where(above > 0, above + margin, 0.0))


def scaled_bounds(shooting: MultipleShooting, bounds: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The scaled variable bounds of ``shooting`` with the state bounds ``bounds`` (lower, upper; (n, nx)
    each) in place of the transcription's, t_f's and the controls' kept."""
    lo, hi = bounds
    _, _, u_lo = shooting.unpack(shooting.lower)
    _, _, u_hi = shooting.unpack(shooting.upper)
    return (shooting.scale(shooting.pack(shooting.lower[0], lo, u_lo)),
            shooting.scale(shooting.pack(shooting.upper[0], hi, u_hi)))


def restore_within(shooting: MultipleShooting, guess: Guess, bounds: tuple[np.ndarray, np.ndarray], *,
                   max_iterations: int = RESTORATION_ITERATIONS, verbose: bool = True,
                   stall: tuple[int, float] | None = None):
    """``restore`` of ``guess`` (clipped inside ``bounds``) under the state bounds ``bounds``
    instead of the transcription's (and its ``stall``); the ``Projection``."""
    lo, hi = bounds
    margin = GUESS_MARGIN * (hi - lo)
    _, _, u_lo = shooting.unpack(shooting.lower)
    _, _, u_hi = shooting.unpack(shooting.upper)
    scaled = scaled_bounds(shooting, bounds)
    w = shooting.scale(shooting.pack(guess.final_time, np.clip(guess.states, lo + margin, hi - margin),
                                     np.clip(guess.controls, u_lo, u_hi)))
    return restore(shooting, w, tolerance=PROJECTION_TOLERANCE, max_iterations=max_iterations, verbose=verbose,
                   bounds=scaled, stall=stall)


def muscle_state_columns(problem: ShootingProblem) -> list[int]:
    """A node's muscle states (each muscle's fibre length and activation, MuJoCo's ``act``)."""
    return [i for i, name in enumerate(problem.layout.state_names) if name.startswith("act.")]


def finish_step(shooting: MultipleShooting, end: Projection, bounds: tuple[np.ndarray, np.ndarray], *,
                verbose: bool = True) -> tuple[Projection, bool]:
    """(end, whether it was re-made) of a continuation step whose restoration ``end`` stopped short
    of the tolerance but below ``NEWTON_START``: up to ``FINISH_ROUNDS`` rounds of its muscle states
    re-seated by integration (``reseat``) and ``FINISH_NEWTON`` Newton steps within the state bounds
    ``bounds``, more (to ``FINISH_NEWTON_MAX``) while each cuts the violation by ``FINISH_CONTRACTION``,
    until one meets the tolerance; the round's end that violates least if it violates
    less than ``end``, else ``end``.  Where Levenberg-Marquardt creeps on the fibre-length defects
    of a soleus near isometric in late stance, the re-seat moves them onto the joints and Newton's
    steps converge there; a round's Newton steps bring some of the drift back, the next re-seat
    removes it (docs/model-notes.md, "Session 17")."""
    if end.converged or end.worst > NEWTON_START:
        return end, False
    scaled = scaled_bounds(shooting, bounds)
    columns = muscle_state_columns(shooting.problem)
    best, w, iterations = end, end.w, end.iterations
    for round_ in range(1, FINISH_ROUNDS + 1):
        w = np.clip(reseat(shooting, w, columns), *scaled)
        if verbose:  # Newton's first line gives the defects the re-seat leaves
            print(f"finish {round_}/{FINISH_ROUNDS}: muscle states re-seated; Newton:", flush=True)
        newton = project(shooting, w, tolerance=PROJECTION_TOLERANCE, max_iterations=FINISH_NEWTON_MAX,
                         verbose=verbose, bounds=scaled, contraction=FINISH_CONTRACTION, min_iterations=FINISH_NEWTON)
        iterations += newton.iterations
        if newton.worst < best.worst:
            best = replace(newton, iterations=iterations)
        if newton.converged:
            break
        w = newton.w
    return best, best is not end


def restored_step(shooting: MultipleShooting, guess: Guess, bounds: tuple[np.ndarray, np.ndarray],
                  settings: ChainSettings) -> tuple[Projection, bool]:
    """A continuation step: ``guess`` restored within ``bounds`` (``settings.restoration_iterations``,
    stopped where it creeps, ``RESTORATION_STALL``), then ``finish_step``; (end, whether re-seated)."""
    return finish_step(shooting, restore_within(shooting, guess, bounds, stall=RESTORATION_STALL,
                                                max_iterations=settings.restoration_iterations), bounds)


def slower_run(model, end: Guess, speed: float, *, threads: int, iterations: int,
               liftoff: float | None = None) -> tuple[dict, Guess, dict]:
    """(solution arrays, guess, record) of a periodic run ``end`` restored at ``speed`` [m/s] with its step
    time held (so the step shortens): ``end`` stretched there (``run_guess``), restored on ``run_problem``
    (with the flight clearance of ``liftoff`` where given) within Appendix B's bounds at the RK4 steps its
    stiffness asks for (``iterations`` Levenberg-Marquardt iterations, stopped where they creep, then
    ``finish_step``).  Where the stance soleus cannot carry a step a slower one needs less of it."""
    if not (np.isfinite(speed) and speed > 0):
        raise ValueError(f"a slower run needs a speed > 0 m/s, got {speed!r}")
    started, n_nodes, step_time = time.perf_counter(), len(end.states), end.final_time
    stretched = run_guess((np.linspace(0.0, step_time, n_nodes), end.states, end.controls), n_nodes=n_nodes,
                          nq=model.nq, speed=speed, step_time=step_time)
    problem = run_problem(model, n_nodes=n_nodes, substeps=stable_substeps(model, stretched, n_nodes), speed=speed,
                          stride_frequency=0.5 / step_time, liftoff=liftoff)
    shooting = MultipleShooting(problem, threads=threads)
    try:
        bounds = (problem.state_lower, problem.state_upper)
        restored = restore_within(shooting, stretched, bounds, max_iterations=iterations, stall=RESTORATION_STALL)
        restored, _ = finish_step(shooting, restored, bounds)
        sol = solution_arrays(shooting, restored.w)
        guess = Guess(*shooting.unpack(shooting.unscale(restored.w)))
        record = step_record(shooting, guess)
    finally:
        shooting.close()
    entry = {"speed": speed, "step_time": step_time, "feasible": bool(restored.converged),
             "max_defect": restored.max_defect, "max_violation": restored.max_violation,
             "iterations": restored.iterations, "wall_time": time.perf_counter() - started, **record}
    print(f"slower run: {speed:.3f} m/s, step {step_time:.4f} s: {'feasible' if restored.converged else 'not feasible'}"
          f" (max defect {restored.max_defect:.1e}, {restored.iterations} iterations, {entry['wall_time']:.0f} s)",
          flush=True)
    return sol, guess, entry


def backoff_speeds(speed: float, backoff: float, steps: int, done: int = 0) -> list[float]:
    """The speeds [m/s] a back-off from ``speed`` tries after ``done`` of them: ``backoff`` slower each, at
    most ``steps`` in all, all above 0 (rounded to 1e-6 m/s; none with ``backoff`` 0)."""
    if backoff <= 0:
        return []
    speeds = [round(speed - k * backoff, 6) for k in range(done + 1, steps + 1)]
    return [v for v in speeds if v > 0]


def own_pace(sol: dict) -> dict[str, float]:
    """``run_problem``'s speed [m/s] and stride frequency [Hz] of a periodic step's solution arrays: its
    own, (x_n - x_1) / t_f and 1 / (2 t_f)."""
    step_time = float(sol["t"][-1])
    return {"speed": float(sol["qpos"][-1, 0] - sol["qpos"][0, 0]) / step_time, "stride_frequency": 0.5 / step_time}


def _bound_excess(problem: ShootingProblem, states: np.ndarray) -> dict[str, float]:
    """How far each state of ``states`` lies outside the problem's bounds (only those that do)."""
    below = (problem.state_lower - states).max(axis=0)
    above = (states - problem.state_upper).max(axis=0)
    return {name: float(max(b, a)) for name, b, a in zip(problem.layout.state_names, below, above) if max(b, a) > 0}


def contact_walk(model, walk: dict, settings: ChainSettings, *, threads: int,
                 start: dict | None = None) -> tuple[dict, dict]:
    """Stage 1b: the walk stage's step on ``model``'s contact points (heel and ball; the walk stage
    ran on the reflex walk's own 11) at its own speed and step time, restored (Levenberg-Marquardt,
    ``settings.restoration_iterations``, from ``start`` if given) within bounds widened to hold
    the walk.  The contact change alone is most of the run continuation's first violation (2.93
    of 2.96, ``benchmarks/run_start.py``); restored first, the continuation starts from a step that
    meets the constraints of the model it ends on."""
    begun = time.perf_counter()
    guess = solution_guess(walk)
    n_nodes, tf = len(guess.states), guess.final_time
    speed = float(guess.states[-1, 0] - guess.states[0, 0]) / tf
    problem = run_problem(model, n_nodes=n_nodes, substeps=stable_substeps(model, guess, n_nodes, settings.timestep),
                          speed=speed, stride_frequency=0.5 / tf)
    shooting = MultipleShooting(problem, threads=threads)
    first = guess if start is None else solution_guess(start)
    bounds = relaxed_bounds(problem, guess.states, 1.0)
    initial = restore_within(shooting, first, bounds, max_iterations=0, verbose=False)
    end = restore_within(shooting, first, bounds, max_iterations=settings.restoration_iterations)
    reached = Guess(*shooting.unpack(shooting.unscale(end.w)))
    info = {"speed": speed, "step_time": tf, "start_max_violation": initial.worst,
            "max_violation": end.worst, "max_defect": end.max_defect,
            "feasible": bool(end.converged), "iterations": end.iterations, **step_record(shooting, reached),
            "periodicity_violation": periodicity_violation(problem, reached.states),
            "bound_excess": _bound_excess(problem, reached.states), "model": "heel and ball (the sprint's)",
            "wall_time": time.perf_counter() - begun}
    print(f"contact stage: the walk on heel and ball {'meets' if end.converged else 'does not meet'} the constraints "
          f"(max violation {info['start_max_violation']:.1e} -> {info['max_violation']:.1e} in {end.iterations} "
          f"iterations)", flush=True)
    sol = solution_arrays(shooting, end.w)
    shooting.close()
    return sol, info


def _write_step(shooting: MultipleShooting, end: Projection, folder: Path, log: list[dict],
                settings: ChainSettings) -> Guess:
    """The continuation step ``end`` and the ``log`` so far written to ``folder`` (continuation.npz, the
    last end, from which ``--resume`` goes on; and ``continuation_step``'s file of that step, kept when the
    next one is written, so that every step's end can be studied); ``end`` as a guess."""
    arrays = solution_arrays(shooting, end.w)
    write_solution(continuation_step(folder, len(log)), model=MUSCULO_BIPED, **arrays)
    write_solution(folder / "continuation.npz", model=MUSCULO_BIPED, **arrays)
    write_json(folder / "continuation.json", {"continuation": log, "steps": settings.continuation_steps,
                                              **recorded_options(settings)})
    return Guess(*shooting.unpack(shooting.unscale(end.w)))


def continuation_step(folder: Path, k: int) -> Path:
    """Where the run continuation in ``folder`` keeps step ``k``'s end (1 is the first step)."""
    if k < 1:
        raise ValueError(f"continuation steps count from 1, got k={k!r}")
    return folder / "continuation_steps" / f"step_{k:02d}.npz"


def periodic_run(model, walk: dict, settings: ChainSettings, *, threads: int, folder: Path, resume: bool = False,
                 resume_from: dict | None = None, speed: float = RUN_SPEED,
                 stride_frequency: float = RUN_STRIDE_FREQUENCY, build=run_problem,
                 label: str = "run") -> tuple[dict, dict]:
    """Stage 2: from the walking step, restorations at ``settings.continuation_steps`` speeds, step times
    and bounds evenly between the walk's (bounds widened to hold it) and the run's (Appendix B's),
    each guess the previous step stretched (``run_guess``), each restoration stopped where it creeps
    (``RESTORATION_STALL``) and, if it stops just short, finished by ``finish_step``; then IPOPT
    minimising the squared activations at the run's speed and stride frequency, from the last
    restoration (or from ``resume_from``, the end of an infeasible run stage being continued).
    Each step's end and the log are written to ``folder`` (continuation.npz, continuation.json; every
    step's end also to ``continuation_step``'s file);
    with ``resume`` the continuation goes on after the last one written (finished again first if
    it stopped short).  ``build(model, n_nodes=, substeps=, speed=, stride_frequency=)`` declares each
    step's problem (``run_problem``; the walking study passes its own, at its speed and the
    experiment's stride frequency).  With ``settings.run_liftoff`` each step's problem (and the
    run's) also holds the feet off the floor as a run does (``build``'s ``liftoff=``), by
    ``clearance_schedule`` less far as the continuation goes on (``clearance_lower=``)."""
    walk_guess = solution_guess(walk)
    start, log = time.perf_counter(), []
    previous = walk_guess
    n_nodes, steps, liftoff = settings.nodes, settings.continuation_steps, settings.run_liftoff
    schedule = settings.step_schedule
    # the first step's guess: the bounds of step k are widened by 1 - k / steps of what it leaves them by
    stretched = continuation_guess(walk_guess, walk_guess, 1.0 / steps, n_nodes=n_nodes, nq=model.nq, speed=speed,
                                   stride_frequency=stride_frequency, schedule=schedule)[0].states
    depths = None if liftoff is None else walk_depths(model, stretched, liftoff)
    cache, first = folder / "continuation.npz", 1
    if resume and cache.is_file():  # the restorations of an interrupted run
        saved = read_json(folder / "continuation.json")
        log = saved["continuation"]
        saved_steps = saved.get("steps", len(log))  # a log written before per-step checkpoints: all its steps
        if saved_steps != steps:
            raise ValueError(f"{cache} is a continuation of {saved_steps} steps, this chain asks for "
                             f"continuation_steps={steps}: use the same --continuation-steps, or another --out")
        _refuse_other_options(saved, settings, f"{cache} is a continuation with")
        previous, first = solution_guess(read_solution(cache)), len(log) + 1
        print(f"{label} continuation: {len(log)} of {steps} steps read from {cache}", flush=True)
        if not log[-1]["feasible"] and log[-1]["max_violation"] <= NEWTON_START:
            # a step whose finish ran out (or was written before it): finished again, from its end
            shooting, bounds, previous, k, _ = written_step(walk, folder, threads=threads, model=model, build=build,
                                                            speed=speed, stride_frequency=stride_frequency)
            w = shooting.scale(shooting.pack(previous.final_time, previous.states, previous.controls))
            end, reseated = finish_step(shooting, project(shooting, w, tolerance=PROJECTION_TOLERANCE, max_iterations=0,
                                                          verbose=False, bounds=scaled_bounds(shooting, bounds)),
                                          bounds)
            if reseated:
                log[-1].update(feasible=bool(end.converged), max_violation=end.worst,
                               iterations=log[-1]["iterations"] + end.iterations, reseated=True)
                previous = _write_step(shooting, end, folder, log, settings)
            print(f"{label} continuation {k}/{steps} finished again: "
                  f"{'feasible' if end.converged else 'not feasible'} (max violation {log[-1]['max_violation']:.1e})",
                  flush=True)
            shooting.close()
    if resume_from is not None:
        print(f"{label}: continuing the infeasible stage from its end", flush=True)
        previous, first = solution_guess(resume_from), steps + 1
    for k in range(first, steps + 1):
        share = k / steps
        guess, v, tf = continuation_guess(walk_guess, previous, share, n_nodes=n_nodes, nq=model.nq, speed=speed,
                                          stride_frequency=stride_frequency, schedule=schedule)
        clearance = {} if liftoff is None else {"liftoff": liftoff,
                                                "clearance_lower": clearance_schedule(depths, share)}
        problem = build(model, n_nodes=n_nodes, substeps=stable_substeps(model, guess, n_nodes, settings.timestep),
                        speed=v, stride_frequency=0.5 / tf, **clearance)
        shooting = MultipleShooting(problem, threads=threads)
        bounds = relaxed_bounds(problem, stretched, 1.0 - share)
        end, reseated = restored_step(shooting, guess, bounds, settings)
        log.append({"speed": v, "step_time": tf, "bounds_widened": 1.0 - share, "feasible": bool(end.converged),
                    "max_violation": end.worst, "iterations": end.iterations,
                    "reseated": reseated, "timestep": shooting.timestep(tf)})
        if liftoff is not None:
            log[-1]["clearance_widened"] = clearance_factor(share)
        print(f"{label} continuation {k}/{steps}: {v:.3f} m/s, step {tf:.4f} s, bounds widened "
              f"x{1 - share:.2f}" + ("" if liftoff is None else f", clearance x{log[-1]['clearance_widened']:.2f}")
              + f": {'feasible' if end.converged else 'not feasible'} "
              f"(max violation {log[-1]['max_violation']:.1e})", flush=True)
        previous = _write_step(shooting, end, folder, log, settings)
        shooting.close()
    problem = build(model, n_nodes=n_nodes, substeps=stable_substeps(model, previous, n_nodes, settings.timestep),
                    speed=speed, stride_frequency=stride_frequency, **({} if liftoff is None else {"liftoff": liftoff}))
    shooting = MultipleShooting(problem, threads=threads)
    previous = interior(problem, previous)
    sol, info = optimise_stage(shooting, previous, settings=settings, iterations=settings.run_iterations,
                               folder=folder, label=label)
    shooting.close()
    info.update(continuation=log, wall_time=time.perf_counter() - start, **recorded_options(settings))
    return sol, info


def written_step(walk: dict, folder: Path, *, threads: int = 1, model=None, build=run_problem,
                 speed: float = RUN_SPEED, stride_frequency: float = RUN_STRIDE_FREQUENCY, step: int | None = None):
    """(shooting, state bounds, end, k, steps) of run-continuation step ``step`` (default: the last)
    written in ``folder`` (continuation.json, and continuation.npz or ``continuation_step``'s file) from
    ``walk`` (the solution it started from) towards ``speed`` and ``stride_frequency``: its problem
    (``build``, as ``periodic_run``'s, on ``model``, the sprint's by default; with the flight clearance
    of its ``run_liftoff`` as the step had it) rebuilt at the logged speed and step time, at the RK4
    steps of the end itself, with its bounds widened as ``periodic_run`` widened them.  For a resumed
    continuation and for studies of a step's end (``benchmarks/``)."""
    model = sprint_model() if model is None else model
    start = solution_guess(walk)
    saved = read_json(folder / "continuation.json")
    log = saved["continuation"]
    steps, liftoff = int(saved.get("steps", len(log))), saved.get("run_liftoff")
    k = len(log) if step is None else step
    if not (isinstance(k, (int, np.integer)) and 1 <= k <= len(log)):
        raise ValueError(f"{folder} holds continuation steps 1 to {len(log)}, got step={step!r}")
    entry = log[k - 1]
    path = folder / "continuation.npz" if k == len(log) else continuation_step(folder, k)
    if not path.is_file():
        raise ValueError(f"step {k}'s end is not in {folder} (no {path.name}: written before every step was kept)")
    end_sol = read_solution(path)
    n = len(end_sol["t"])
    stretched = continuation_guess(start, start, 1.0 / steps, n_nodes=n, nq=model.nq, speed=speed,
                                   stride_frequency=stride_frequency,
                                   schedule=_recorded(saved, "step_schedule"))[0].states
    clearance = {} if liftoff is None else {
        "liftoff": liftoff, "clearance_lower": clearance_schedule(walk_depths(model, stretched, liftoff), k / steps)}
    problem = build(model, n_nodes=n, substeps=solution_substeps(end_sol), speed=entry["speed"],
                    stride_frequency=0.5 / entry["step_time"], **clearance)
    return (MultipleShooting(problem, threads=threads), relaxed_bounds(problem, stretched, 1.0 - k / steps),
            solution_guess(end_sol), k, steps)


FLIGHT_LIFT = 2e-3  # m: a foot point the flight clearance holds off the floor is lifted this high in the guess
MAX_KNEE_FLEXION = 1.2  # rad: the most extra knee flexion ``lifted_feet`` gives a node


def lifted_feet(problem: ShootingProblem, guess: Guess, *, height: float = FLIGHT_LIFT) -> Guess:
    """``guess`` with each foot that the problem's ``FlightClearance`` holds off the floor at a
    node, where it is lower, lifted to ``height`` (its lowest active contact point) by extra knee
    flexion at that node (bisection on ``mj_kinematics``), each knee's velocity corrected by its
    flexion's time derivative, and the last node re-made as the first one's mirror (all but x).
    It meets the clearance and the periodicity, not the dynamics: the restoration is left the
    defects."""
    model = problem.model
    (clearance,) = [c.term for c in problem.trajectory_constraints if isinstance(c.term, FlightClearance)]
    data = mujoco.MjData(model)
    nq, n = model.nq, len(guess.states)
    states = guess.states.copy()
    sites = ContactPointHeights(model).sites
    knees = [model.joint(f"knee_{side}") for side in SIDES]

    def lowest(qpos, foot: int) -> float:
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        return float(data.site_xpos[sites[foot], 2].min())

    flexion = np.zeros((n, len(SIDES)))
    for foot, nodes in enumerate(clearance.nodes(n)):
        adr = knees[foot].qposadr[0]
        for k in nodes:
            if lowest(states[k, :nq], foot) >= height:
                continue
            low, high = 0.0, MAX_KNEE_FLEXION
            for _ in range(40):  # to 1e-12 rad
                mid = 0.5 * (low + high)
                trial = states[k, :nq].copy()
                trial[adr] -= mid  # the knee flexes to negative angles
                low, high = (low, mid) if lowest(trial, foot) >= height else (mid, high)
            flexion[k, foot] = high
    t = np.linspace(0.0, guess.final_time, n)
    for foot, knee in enumerate(knees):
        states[:, knee.qposadr[0]] -= flexion[:, foot]
        states[:, nq + knee.dofadr[0]] -= np.gradient(flexion[:, foot], t)
    periodic = problem.periodicity[0]  # as periodicity_violation reads it
    keep = [k for k in range(problem.layout.nx) if k not in periodic.exclude]
    states[-1, keep] = periodic.mapping(states[0])[keep]
    return Guess(guess.final_time, states, guess.controls)


def flight_run(model, run: dict, settings: ChainSettings, *, threads: int, folder: Path,
               resume_from: dict | None = None) -> tuple[dict, dict]:
    """Stage 2b (``settings.flight_liftoffs``): the run made to fly, at its own speed and step time.  The run stage's
    step keeps the landings of the stretched walking step it came from (``touchdowns_per_stride``
    3: the swing foot taps the floor mid-step and both feet are down at the heel strike), and
    that stalls the sprint's continuation (docs/model-notes.md).  Here the ``FlightClearance`` of
    each liftoff in turn (the swing foot off the floor at every node but the last, the stance
    foot from its liftoff on) is met from the previous end with the feet lifted
    (``lifted_feet``), by Levenberg-Marquardt (``settings.restoration_iterations``); then
    ``optimise_stage`` (a restoration, IPOPT minimising the squared activations) on the last.
    ``resume_from``, the end of an infeasible flight stage, goes straight to that last problem.
    With ``settings.flight_clearance_steps`` K the last liftoff alone is met, in K steps from the
    run itself: step k's rows may reach ``clearance_schedule`` (k / K) of the run's own depths in
    the floor (no lift; each step restored within Appendix B's bounds and, if it stops short,
    finished by ``finish_step``), and the K-th is the stage's own problem.
    Every problem integrates at the run's RK4 step (or ``settings.timestep``): ``stable_substeps``
    of the lifted, infeasible guesses asked for 0.0026 ms, 7 x finer than of the feasible run
    (0.018 ms), as their interval samples start from nodes off the trajectory."""
    start, log = time.perf_counter(), []
    n_nodes = settings.nodes
    landing = swing_landing(model, run["qpos"]) if settings.flight_heel_strike else len(run["t"]) - 1
    if 0 < landing < len(run["t"]) - 1:  # the same step, cut at its swing foot's landing (exact)
        run = rephased(model, run, landing)
        print(f"flight: the run cut at node {landing}, where its swing foot lands", flush=True)
    previous = solution_guess(run if resume_from is None else resume_from)
    liftoffs = settings.flight_liftoffs
    # every problem at the run's own speed and step time (the jog's may be slower), or a resumed end's (a back-off's)
    at_run = own_pace(run if resume_from is None else resume_from)
    substeps = (solution_substeps(run) if settings.timestep is None
                else substeps_for(previous.final_time, n_nodes, settings.timestep))
    steps = settings.flight_clearance_steps
    if steps and resume_from is None:
        depths = walk_depths(model, previous.states, liftoffs[-1])
        for k in range(1, steps):
            problem = run_problem(model, n_nodes=n_nodes, substeps=substeps, liftoff=liftoffs[-1],
                                  clearance_lower=clearance_schedule(depths, k / steps), **at_run)
            shooting = MultipleShooting(problem, threads=threads)
            bounds = (problem.state_lower, problem.state_upper)
            end, reseated = restored_step(shooting, previous, bounds, settings)
            log.append({"liftoff": liftoffs[-1], "clearance_widened": clearance_factor(k / steps),
                        "feasible": bool(end.converged), "iterations": end.iterations, "reseated": reseated,
                        "max_violation": end.worst,
                        "timestep": shooting.timestep(previous.final_time)})
            print(f"flight continuation {k}/{steps}, liftoff {liftoffs[-1]:g}, clearance "
                  f"x{log[-1]['clearance_widened']:.2f}: {'feasible' if end.converged else 'not feasible'} "
                  f"(max violation {log[-1]['max_violation']:.1e})", flush=True)
            previous = Guess(*shooting.unpack(shooting.unscale(end.w)))
            shooting.close()
    for liftoff in (liftoffs[:-1] if resume_from is None and not steps else ()):
        problem = run_problem(model, n_nodes=n_nodes, substeps=substeps, liftoff=liftoff, **at_run)
        shooting = MultipleShooting(problem, threads=threads)
        end = restore(shooting, shooting.check_guess(interior(problem, lifted_feet(problem, previous))),
                      tolerance=PROJECTION_TOLERANCE, max_iterations=settings.restoration_iterations, verbose=True)
        log.append({"liftoff": liftoff, "feasible": bool(end.converged), "iterations": end.iterations,
                    "max_violation": end.worst, "timestep": shooting.timestep(previous.final_time)})
        print(f"flight continuation, liftoff {liftoff:g}: {'feasible' if end.converged else 'not feasible'} "
              f"(max violation {log[-1]['max_violation']:.1e})", flush=True)
        previous = Guess(*shooting.unpack(shooting.unscale(end.w)))
        shooting.close()
    problem = run_problem(model, n_nodes=n_nodes, substeps=substeps, liftoff=liftoffs[-1], **at_run)
    shooting = MultipleShooting(problem, threads=threads)
    guess = interior(problem, previous if resume_from is not None or steps else lifted_feet(problem, previous))
    sol, info = optimise_stage(shooting, guess, settings=settings, iterations=settings.run_iterations, folder=folder,
                               label="flight")
    shooting.close()
    backoffs = []
    for v in [] if info["feasible"] else backoff_speeds(at_run["speed"], settings.backoff, settings.backoff_steps):
        sol, _, entry = slower_run(model, solution_guess(sol), v, threads=threads,
                                   iterations=settings.restoration_iterations, liftoff=liftoffs[-1])
        backoffs.append(entry)
        if entry["feasible"]:
            break
    if backoffs:  # the stage's end is the last back-off's
        info.update({k: backoffs[-1][k] for k in ("feasible", "max_defect", "max_violation")}, end="backoff")
    info.update(liftoffs=list(liftoffs), continuation=log, wall_time=time.perf_counter() - start,
                clearance_steps=steps, heel_strike_node=landing, speed=backoffs[-1]["speed"] if backoffs else at_run["speed"],
                backoff=backoffs)
    return sol, info


# --- the study ---------------------------------------------------------------------------
def flight_readout(model, flight_sol, stages: dict) -> dict | None:
    """``run_readout`` of the flight stage on the clearance of its own last liftoff, as recorded in
    its stage.json (a stage read back with ``--resume`` keeps the liftoffs it was solved with)."""
    if flight_sol is None:
        return None
    return run_readout(model, flight_sol, liftoff=stages["flight"]["liftoffs"][-1])


def share_of_step(text: str) -> float:
    """``--run-liftoff``: a share of the step in (0, 1]."""
    if "," in text:
        raise argparse.ArgumentTypeError(f"{text!r}: one share of the step in (0, 1], not a list")
    (value,) = liftoff_list(text)
    return value


def liftoff_list(text: str) -> tuple[float, ...]:
    """``--flight-liftoffs``: comma-separated shares of the step in (0, 1]."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of numbers, e.g. 1,0.9,0.8") from None
    if not all(np.isfinite(x) and 0 < x <= 1 for x in values):
        raise argparse.ArgumentTypeError(f"{text!r}: each liftoff must be a share of the step in (0, 1]")
    return values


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
    parser.add_argument("--sprint-optimiser", choices=OPTIMISERS, default=None,
                        help=f"what optimises the sprint from its feasible start: IPOPT and the projection of its "
                             f"iterates (ipopt), feasible SLP, every iterate projected (fslp), or feasible SLP with "
                             f"second-order (SLQP) steps (fsqp) ({d.sprint_optimiser})")
    parser.add_argument("--sprint-rounds", type=int, default=None,
                        help=f"optimiser runs of the sprint, each of --max-wall-time from the last one's end on RK4 "
                             f"steps re-derived from that end, in OUT/sprint/round<k> ({d.sprint_rounds}: one, in "
                             f"OUT/sprint); they stop at a first-order optimal end. With --resume, more rounds than "
                             f"a finished sprint stage holds go on from its last (fsqp: with its Hessian)")
    parser.add_argument("--sprint-start", type=Path, default=None,
                        help="start the sprint stage from this solution.npz (e.g. an earlier sprint's end, to go on "
                             "from it) instead of the run or flight stage, which still set its bounds (t_f, x)")
    parser.add_argument("--max-wall-time", type=positive_float, default=None,
                        help=f"seconds of IPOPT per optimisation stage ({d.max_wall_time:g})")
    parser.add_argument("--verify-timestep", type=float, default=None,
                        help=f"project the optimum, t_f held, onto RK4 at this finer step [s] (its own step / "
                             f"{VERIFY_REFINEMENT}; 0 and --quick: skip)")
    parser.add_argument("--timestep", type=positive_float, default=None,
                        help=f"RK4 step of every stage [s] (default: each stage's from its guess' stiffest mode, at most "
                             f"{MAX_TIMESTEP:g}; --quick: {MAX_TIMESTEP:g})")
    parser.add_argument("--speed-increment", type=float, default=None,
                        help=f"first step of the sprint's speed continuation [m/s] ({d.speed_increment:g}; 0: IPOPT "
                             f"from the run)")
    parser.add_argument("--burst", type=int, default=None,
                        help=f"IPOPT iterations per restart while infeasible ({d.burst})")
    parser.add_argument("--flight-liftoffs", type=liftoff_list, default=None,
                        help="a flight stage between the run and the sprint: its stance-foot liftoffs as shares of the "
                             "step, e.g. 1,0.9,0.8 (default: none, the sprint starts from the run)")
    parser.add_argument("--flight-clearance-steps", type=int, default=None,
                        help="meet the last --flight-liftoffs from the run in this many steps, the run's own depths "
                             "in the floor allowed less at each (default 0: each liftoff in turn, the feet lifted)")
    parser.add_argument("--run-source", choices=RUN_SOURCES, default=None,
                        help="where the run continuation starts: the reflex walk on the sprint's contact (walk, the "
                             "default), or a running step made from the Ch. 3 PD jog (jog: the jog stage, "
                             "studies.jog_run)")
    parser.add_argument("--jog-mapping", choices=JOG_MAPPINGS, default=None,
                        help="with --run-source jog, the step the jog stage maps: the jog's own, 3.9 m/s and 0.42 s "
                             "(slip, the default), or that step scaled to the run's speed and step time, every "
                             "homotopy step at the run (run: studies.jog_run.JogStep.scaled)")
    parser.add_argument("--flight-heel-strike", action="store_true", default=None,
                        help="start the flight stage from the run cut at the node where its swing foot lands, "
                             "if that is before t_f (musculo_step.swing_landing, rephased: the same periodic step, "
                             "heel strike to heel strike as the flight clearance holds it)")
    parser.add_argument("--backoff", type=float, default=None,
                        help=f"restore the jog stage's motor-free end (--run-source jog) and the flight stage's end "
                             f"this much slower [m/s] while it is not feasible, the step time held ({d.backoff:g}; "
                             f"0: not); the next stage is then at the speed reached")
    parser.add_argument("--backoff-steps", type=int, default=None,
                        help=f"the most such back-offs ({d.backoff_steps}; --quick: {QUICK.backoff_steps})")
    parser.add_argument("--step-schedule", choices=STEP_SCHEDULES, default=None,
                        help="what the run continuation moves evenly from the walk's to the run's with the speed: "
                             "the step time (time, the default) or the step length (length: shorter steps on the way)")
    parser.add_argument("--run-liftoff", type=share_of_step, default=None,
                        help="hold the feet off the floor as a run does in the run continuation and the run, the "
                             "stance foot from this share of the step on: the walk's depths in the floor allowed less "
                             "at each continuation step, none at the run (default: no clearance)")
    parser.add_argument("--stop-after", choices=("jog", "run", "flight"), default=None,
                        help="end the chain after this stage (jog: with --run-source jog); summary.json then holds the "
                             "stages and their read-outs")
    parser.add_argument("--model-edits", type=json_list, default=None,
                        help="edits of the sprint model, from the contact stage on (a JSON list, or a file holding one, "
                             "of gait_envs.models.apply_edits entries, e.g. '[{\"element\": \"actuator\", \"name\": "
                             "\"SOL_R\", \"field\": \"gainprm\", \"index\": 0, \"scale\": 1.2}]' for a stronger right "
                             "soleus); kept in OUT/model_edits.json, and --resume refuses other ones")
    parser.add_argument("--threads", type=int, default=default_threads(), help="rollout threads")
    parser.add_argument("--resume", action="store_true", help="reuse OUT's finished stages (walk, run, flight, sprint)")


def chain_model(out: Path, edits: list | None, resume: bool):
    """The sprint model with ``edits`` (``apply_edits`` entries) applied, which are written to
    OUT/model_edits.json (none: no file); with ``resume`` a folder whose stages were made with
    other edits is refused, naming both, so that no chain mixes two models."""
    edits = list(edits or [])
    model = apply_edits(sprint_model(), edits)  # ValueError names a bad entry before anything is written
    record = out / "model_edits.json"
    if resume and any((out / name).is_dir() for name in ("contact", "run", "flight", "sprint")):
        saved = read_json(record) if record.is_file() else []
        if saved != edits:
            raise ValueError(f"{out}'s stages were made with --model-edits {json.dumps(saved)}, this chain asks for "
                             f"{json.dumps(edits)}: use the same edits, or another --out")
    if edits:
        write_json(record, edits)
    elif record.is_file():
        record.unlink()
    return model


def settings_from(args: argparse.Namespace) -> ChainSettings:
    """The defaults (or ``QUICK`` with ``--quick``) with the options given."""
    base = QUICK if args.quick else ChainSettings()
    given = {name: getattr(args, name) for name in ("nodes", "continuation_steps", "restoration_iterations",
                                                    "run_iterations", "sprint_iterations", "max_wall_time",
                                                    "verify_timestep", "burst", "speed_increment", "timestep",
                                                    "flight_liftoffs", "run_liftoff", "flight_clearance_steps",
                                                    "step_schedule", "run_source", "jog_mapping", "backoff",
                                                    "backoff_steps", "flight_heel_strike", "sprint_optimiser",
                                                    "sprint_rounds")
             if getattr(args, name) is not None}
    return replace(base, **given)


def sprint_model():
    """The Ch. 5 model: musculo_biped.xml with heel and ball contact only."""
    model = load_model(MUSCULO_BIPED)
    set_contact_points(model, "sprint")
    return model


def interior(problem: ShootingProblem, guess: Guess) -> Guess:
    """The guess clipped ``GUESS_MARGIN`` of each range inside its bounds (a variable on a bound
    does not move in a Newton projection)."""
    s_margin = GUESS_MARGIN * (problem.state_upper - problem.state_lower)
    u_margin = GUESS_MARGIN * (problem.control_upper - problem.control_lower)
    return Guess(guess.final_time, np.clip(guess.states, problem.state_lower + s_margin, problem.state_upper - s_margin),
                 np.clip(guess.controls, problem.control_lower + u_margin, problem.control_upper - u_margin))


def speed_continuation(model, guess: Guess, *, settings: ChainSettings, step_length: float, final_time_max: float,
                       threads: int, folder: Path | None = None, resume: bool = False) -> tuple[Guess, list[dict]]:
    """The sprint's first part: feasible steps at rising speeds.  Each target speed adds a
    ``MeanVelocity`` lower bound to the sprint problem; the previous step (whose only violation is
    then that bound: the minimum-norm Gauss-Newton step from it is the tangent predictor; stretching
    it to the speed instead, as ``run_guess`` does, adds defects everywhere) is restored onto the
    constraints with t_f free (Levenberg-Marquardt, at most
    ``CONTINUATION_ITERATIONS`` and ``settings.restoration_iterations``, then Newton steps with t_f
    held if it ends below ``NEWTON_START``), at the stable RK4 step of the stretched guess.  A step that
    converges is kept and the increment grows by half; one that does not halves the increment,
    until it is below ``SPEED_INCREMENT_MIN`` or ``settings.max_wall_time`` is spent.  IPOPT's
    filter, from the 3.15 m/s run, gained under 0.01 m/s per iteration here (docs/model-notes.md).
    After each step the last reached one and the log are written to ``folder`` (continuation.npz,
    continuation.json); with ``resume`` the continuation goes on from there."""
    start, log = time.perf_counter(), []
    n_nodes = len(guess.states)
    speed = float(guess.states[-1, 0] - guess.states[0, 0]) / guess.final_time
    increment, earlier = settings.speed_increment, 0.0
    if resume and folder is not None and (folder / "continuation.json").is_file():
        saved = read_json(folder / "continuation.json")
        log, increment, speed = saved["continuation"], float(saved["increment"]), float(saved["speed"])
        guess, earlier = solution_guess(read_solution(folder / "continuation.npz")), log[-1]["wall_time"] if log else 0.0
        print(f"sprint continuation resumed at {speed:.3f} m/s (increment {increment:.3f} m/s)", flush=True)
    while (increment >= SPEED_INCREMENT_MIN and len(log) < settings.speed_steps
           and time.perf_counter() - start < settings.max_wall_time):
        target = speed + increment
        problem = sprint_problem(model, n_nodes=n_nodes,
                                 substeps=stable_substeps(model, guess, n_nodes, settings.timestep),
                                 step_length=step_length, final_time_bounds=(SPRINT_FINAL_TIME[0], final_time_max))
        problem.add_constraint("average speed [m/s]", MeanVelocity(), lower=target)
        shooting = MultipleShooting(problem, threads=threads)
        iterations = min(CONTINUATION_ITERATIONS, settings.restoration_iterations)
        end = restore(shooting, shooting.check_guess(interior(problem, guess)), tolerance=PROJECTION_TOLERANCE,
                      max_iterations=iterations, verbose=True, hold_final_time=False)
        if not end.converged and end.worst <= NEWTON_START:
            end = project(shooting, end.w, tolerance=PROJECTION_TOLERANCE, max_iterations=iterations, verbose=True)
        reached = Guess(*shooting.unpack(shooting.unscale(end.w)))
        log.append({"target_speed": target, "converged": bool(end.converged), "iterations": end.iterations,
                    "max_violation": end.worst, "step_time": reached.final_time,
                    "timestep": shooting.timestep(reached.final_time),
                    "wall_time": earlier + time.perf_counter() - start})
        print(f"sprint continuation: {target:.3f} m/s {'reached' if end.converged else 'not reached'} "
              f"(max violation {log[-1]['max_violation']:.1e}, step {reached.final_time:.4f} s)", flush=True)
        if end.converged:
            guess, speed, increment = reached, target, 1.5 * increment
        else:
            increment /= 2.0
        if folder is not None:  # the last reached step (the start until one converges), then the log
            write_solution(folder / "continuation.npz", model=MUSCULO_BIPED,
                           **solution_arrays(shooting, shooting.scale(shooting.pack(guess.final_time, guess.states,
                                                                                    guess.controls))))
            write_json(folder / "continuation.json", {"continuation": log, "speed": speed, "increment": increment})
        shooting.close()
    return guess, log


def starting_solution(path: Path, model, n_nodes: int) -> dict:
    """The ``--sprint-start`` solution at ``path``: a ValueError naming it where it is missing, is not
    a solution of the musculoskeletal ``model`` (its states and controls), or has another number of
    nodes than the chain's."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--sprint-start {path}: no such file")
    sol = read_solution(path)
    shapes = [sol[k].shape[1:] if k in sol else None for k in ("qpos", "qvel", "act", "ctrl")]
    if str(sol.get("model", "")) != MUSCULO_BIPED or shapes != [(model.nq,), (model.nv,), (model.na,), (model.nu,)]:
        raise ValueError(f"--sprint-start {path} is not a {MUSCULO_BIPED} solution (model {sol.get('model')!r})")
    if len(sol["t"]) != n_nodes:
        raise ValueError(f"--sprint-start {path} has {len(sol['t'])} nodes, this chain has {n_nodes} (--nodes)")
    return sol


def sprint_rounds(model, guess: Guess, build, *, settings: ChainSettings, folder: Path, threads: int,
                  final_time_max: float, first_wall_time: float, resume: bool = False,
                  label: str = "sprint", hessian_start: dict | None = None, solver: SolverOptions = SOLVER,
                  ascent: FSLPOptions = FSLP, objective_is_speed: bool = True) -> tuple[dict, dict]:
    """``settings.sprint_rounds`` runs of ``optimise_stage`` (with ``solver`` or ``ascent``) on the problem
    that ``build`` declares (the sprint's; walking's with its own solver options), each
    from the last one's end (the first from ``guess``) on ``stable_substeps`` re-derived from that end,
    the first with ``first_wall_time`` s and the others with ``settings.max_wall_time``.  One round works
    in ``folder``; several in folder/round<k>, each writing its solution.npz and round.json, which
    ``resume`` reads back where it ended feasible (an unfinished round goes on from its FSLP checkpoint:
    its steps are derived from the same end).  Each round's FSLP starts at ``ascent.radius``, not at the
    radius the last one ended with: a small first step wins back what re-seating the start on its new
    steps cost, and larger first LPs failed their projections ("Session 32").  Each round's record has its
    ``objective``, and with ``objective_is_speed`` (eq. 5.14's, minus the speed) its ``speed``.  With several
    rounds, FSLP ends a round early where its iterate's RK4 steps come within ``RESTEP_RATIO`` of their
    stability limit (``restep_stop``).  With fsqp each round's quasi-Newton Hessian starts from the
    last round's (its BFGS blocks, scale and multipliers, from that round's FSLP checkpoint;
    ``fslp.read_hessian``), not afresh; the first round's from ``hessian_start`` where
    given (another run's end: ``sprint_checkpoint``).  They stop after an end that is not feasible, or
    first-order optimal (FSLP), or converged (IPOPT).  The end is the best feasible round's (lowest
    objective; the last round's where none is better or none is feasible), though each round goes on from
    the last: a re-seat can cost more than a round gains (a scratch eighth round after
    results/walking-s36-rounds' seven: J 0.427 -> 0.513 before its IPOPT).  The info is the end's, with
    ``iterations`` and ``wall_time`` summed over the rounds, ``rounds``, a record of each, and
    ``end_round``, which one it is."""
    n_nodes, many = settings.nodes, settings.sprint_rounds > 1
    records, sol, info, hessian, best = [], None, None, hessian_start, None
    for k in range(settings.sprint_rounds):
        where = folder / f"round{k + 1}" if many else folder
        done = where / "round.json"
        if resume and many and (where / "solution.npz").is_file() and done.is_file() and read_json(done)["feasible"]:
            sol, info = read_solution(where / "solution.npz"), read_json(done)
            sol.pop("model", None)  # as solution_arrays gives it: the stage writes the model's name
            print(f"{label}: round {k + 1} read from {where}", flush=True)
        else:
            where.mkdir(parents=True, exist_ok=True)
            shooting = MultipleShooting(build(n_nodes=n_nodes,
                                              substeps=stable_substeps(model, guess, n_nodes, settings.timestep),
                                              final_time_max=final_time_max), threads=threads)
            try:
                sol, info = optimise_stage(shooting, interior(shooting.problem, guess), settings=settings,
                                           iterations=settings.sprint_iterations, folder=where,
                                           label=f"{label} round {k + 1}" if many else label,
                                           wall_time=first_wall_time if k == 0 else settings.max_wall_time,
                                           solver=solver, optimiser=settings.sprint_optimiser, resume=resume,
                                           ascent=ascent, stop=restep_stop(shooting) if many else None,
                                           hessian_start=hessian)
            finally:
                shooting.close()
            if many:
                write_solution(where / "solution.npz", model=MUSCULO_BIPED, **sol)
                write_json(where / "round.json", info)
        records.append({"round": k + 1, "objective": info["objective"],
                        **({"speed": -info["objective"]} if objective_is_speed else {}), "status": info["status"],
                        "iterations": info["iterations"], "feasible": info["feasible"],
                        "substeps": int(np.sum(solution_substeps(sol))), "timestep": info["timestep"],
                        "timestep_max": info["timestep_max"], "rk4_stability_ratio": info["rk4_stability_ratio"],
                        "wall_time": info["wall_time"]})
        if info["feasible"] and (best is None or info["objective"] <= best[1]["objective"]):
            best = (sol, info, k + 1)  # the latest of equals: the last round where none is better
        guess = solution_guess(sol)  # the next round goes on from the last end (from an earlier, better one it
        # would repeat the round after that one: the same end on the same re-derived steps)
        checkpoint = where / FSLP_CHECKPOINT
        if settings.sprint_optimiser == "fsqp" and checkpoint.is_file():  # the next round's steps are re-derived
            hessian = read_hessian(checkpoint, same_discretisation=False)
        if not info["feasible"] or info["ipopt_converged"] or (info["fslp"] or {}).get("first_order_optimal"):
            break
    end_round = len(records)
    if best is not None:
        sol, info, end_round = best
    return sol, info | {"iterations": sum(r["iterations"] for r in records),
                        "wall_time": sum(r["wall_time"] for r in records), "rounds": records, "end_round": end_round}


def round_folders(folder: Path) -> list[Path]:
    """``sprint_rounds``' folder/round<k>/ in round order (round10 after round9)."""
    return sorted((p for p in Path(folder).glob("round*") if p.name[5:].isdigit()), key=lambda p: int(p.name[5:]))


def sprint_checkpoint(out: Path) -> Path | None:
    """The FSLP checkpoint that a max-speed output's sprint stage ended with: its last round's
    (OUT/sprint/round<k>/, or OUT/sprint/ for a stage of one round); None where there is none (an
    IPOPT stage, or checkpoints not kept)."""
    sprint = Path(out) / "sprint"
    rounds = round_folders(sprint)
    checkpoint = (rounds[-1] if rounds else sprint) / FSLP_CHECKPOINT
    return checkpoint if checkpoint.is_file() else None


def rounds_finished(info: dict, rounds: int) -> bool:
    """Whether a sprint stage read back needs no more ``rounds``: it holds that many (one, for a stage
    written before rounds were recorded), or its last ended where another would not go on (not
    feasible, first-order optimal, IPOPT converged; as ``sprint_rounds`` stops).  Only rounds in
    OUT/sprint/round<k> are read back: a stage solved as one round (in OUT/sprint) starts its rounds afresh."""
    return (len(info.get("rounds") or [None]) >= rounds or not info["feasible"] or info["ipopt_converged"]
            or bool((info.get("fslp") or {}).get("first_order_optimal")))


def stage(name: str, out: Path, resume: bool, compute, *, study: str = "max-speed",
          finished=lambda info: True) -> tuple[dict, dict]:
    """A chain stage: ``compute(folder, start)`` -> (solution arrays, info), written to OUT/name/,
    or read back with ``resume``; a stage that ended infeasible (``info["feasible"]`` false) is
    computed again from its end (``start``; else None), and so is a feasible one that ``finished(info)``
    says has more to do (from its own start: e.g. more sprint rounds, the done ones read back)."""
    folder = out / name
    start = None
    if resume and (folder / "solution.npz").is_file() and (folder / "stage.json").is_file():
        sol, info = read_solution(folder / "solution.npz"), read_json(folder / "stage.json")
        if info.get("feasible", True) and finished(info):
            print(f"{study}: {name} stage read from {folder}", flush=True)
            return sol, info
        if info.get("feasible", True):
            print(f"{study}: {name} stage in {folder} has more to do; going on from it", flush=True)
        else:
            start = sol
    folder.mkdir(parents=True, exist_ok=True)
    sol, info = compute(folder, start)
    write_solution(folder / "solution.npz", model=MUSCULO_BIPED, **sol)
    write_json(folder / "stage.json", info)
    return sol, info


def optimise_stage(shooting: MultipleShooting, guess: Guess, *, settings: ChainSettings, iterations: int, folder: Path,
                   label: str, wall_time: float | None = None, solver: SolverOptions = SOLVER,
                   optimiser: str = "ipopt", ascent: FSLPOptions = FSLP, resume: bool = False,
                   stop=None, hessian_start: dict | None = None) -> tuple[dict, dict]:
    """IPOPT towards the optimum within ``iterations`` and ``wall_time`` s (default
    ``settings.max_wall_time``; a stage that spent part of its budget before passes the rest; with
    ``settings.optimiser_wall_time`` the optimiser has that many s from its feasible start instead).  First a
    Levenberg-Marquardt restoration (``settings.restoration_iterations``; none if the guess meets
    the constraints already): at a stable step it takes the first 3.15 m/s run from a max defect of
    0.50 to 1e-10 in 5 iterations, where IPOPT had gained 5 % per iteration, and it re-seats a
    feasible guess on a new RK4 step.  If that stops short, bursts of ``settings.burst`` IPOPT
    iterations (``INFEASIBLE_SOLVER``), each restarted from the previous one's most feasible
    iterate (a fresh barrier and multipliers gain feasibility faster than one long run), until
    one's end projects onto the constraints, or until one's most feasible iterate is no better than its
    start (the next would repeat it).  From there one run of ``solver`` (``SOLVER``) and its
    projection (a last iterate that Newton's steps do not project is restored first, at most
    ``settings.restoration_iterations``).  If nothing projects, the most feasible iterate's
    restoration is the end (then not feasible).  The projection after IPOPT, and that last restoration,
    start no iteration past ``settings.projection_time``; the restoration before IPOPT has no deadline (a
    stage whose continuation spent the budget still re-seats its start).  ``optimiser="fslp"``: from the feasible
    point, feasible SLP (``optimizers.fslp`` with ``ascent``'s radii and ``stop``, checkpointed in ``folder``,
    ``resume`` goes on from there) in place of IPOPT and its projection; every iterate is feasible, so
    its last one is the end.  ``optimiser="fsqp"``: the same with second-order steps, its quasi-Newton
    Hessian from ``hessian_start`` (``fslp.read_hessian``) where given."""
    if optimiser not in OPTIMISERS:
        raise ValueError(f"optimise_stage: optimiser must be one of {OPTIMISERS}, got {optimiser!r}")
    start = time.perf_counter()
    done, bursts, feasible, end, method, restoration, restored = 0, [], None, None, "ipopt", None, None
    cut = False  # the projection after IPOPT ran out of settings.projection_time
    w_guess, result = guess, None

    budget = settings.max_wall_time if wall_time is None else wall_time

    def remaining() -> float:
        return budget - (time.perf_counter() - start)

    def projection_deadline() -> float | None:
        return None if settings.projection_time is None else time.perf_counter() + settings.projection_time

    if settings.restoration_iterations:
        restored = restore_then_project(shooting, shooting.check_guess(guess), tolerance=PROJECTION_TOLERANCE,
                                        iterations=settings.restoration_iterations)
        restoration = {"iterations": restored.iterations, "max_defect": restored.max_defect,
                       "max_violation": restored.max_violation, "converged": bool(restored.converged)}
        w_guess = Guess(*shooting.unpack(shooting.unscale(restored.w)))
        if restored.converged:
            feasible, method = restored, "restoration"
    if feasible is None:
        # IPOPT is deterministic: a burst whose most feasible iterate is no better than its start would be repeated
        # from that start, identically, until the budget ran out (l_opt -2 SD, session 34), so the bursts stop there
        previous = float(np.max(np.abs(shooting.defects(shooting.check_guess(w_guess)))))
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
            if violation >= previous:
                bursts[-1]["stalled"] = True
                print(f"{label}: the burst's most feasible iterate is no better than its start "
                      f"({violation:.2e}); no more bursts", flush=True)
                break
            previous = violation
            w_guess = Guess(*shooting.unpack(shooting.unscale(result.w)))
        if feasible is not None:
            w_guess, method = Guess(*shooting.unpack(shooting.unscale(feasible.w))), "bursts"
    else:
        print(f"{label}: the restoration reached the constraints; {optimiser.upper()} from there", flush=True)
    if feasible is not None and settings.optimiser_wall_time is not None:  # the optimiser's own time from here
        budget = time.perf_counter() - start + settings.optimiser_wall_time
    result_fslp = None
    if feasible is not None and iterations > done and optimiser in ("fslp", "fsqp"):
        result_fslp = fslp(shooting, feasible.w, replace(ascent, max_iterations=iterations - done,
                                                         max_wall_time=max(remaining(), 1.0),
                                                         second_order=optimiser == "fsqp"),
                           out_dir=folder, resume=resume, label=label, stop=stop,
                           hessian_start=hessian_start if optimiser == "fsqp" else None)
        done += result_fslp.iterations
        end, method = Projection(result_fslp.w, result_fslp.max_defect, result_fslp.max_violation,
                                 result_fslp.iterations,
                                 max(result_fslp.max_defect, result_fslp.max_violation) <= ascent.tolerance), optimiser
    elif feasible is not None and iterations > done:
        options = replace(solver, max_iterations=iterations - done, max_wall_time=max(remaining(), 1.0))
        result = solve(shooting, w_guess, options, out_dir=folder)
        done += result.iterations
        deadline = projection_deadline()
        end = project_result(shooting, result, tolerance=PROJECTION_TOLERANCE, label=label,
                             restoration_iterations=settings.restoration_iterations, deadline=deadline) or feasible
        method = "ipopt" if end is not feasible else method
        cut = end is feasible and past(deadline)
    elif feasible is not None:
        end = feasible  # no IPOPT iterations asked for: the feasible point is the end
    if end is None and result is None and restored is not None:
        end, method = restored, "restoration"  # no IPOPT iterations: the restoration's end is the stage's
    elif end is None:
        last = result.w if result is not None else shooting.check_guess(guess)
        deadline = projection_deadline()
        end = restore_then_project(shooting, last, tolerance=PROJECTION_TOLERANCE,
                                   iterations=settings.restoration_iterations, deadline=deadline)
        method, cut = "restoration", not end.converged and past(deadline)
    converged = result is not None and result.success and method == "ipopt"
    status = result_fslp.status if result_fslp is not None else result.status if result else "no iterations"
    info = {"iterations": done, "status": status, "ipopt_converged": converged,
            "fslp": None if result_fslp is None else {
                "status": result_fslp.status, "iterations": result_fslp.iterations, "steps": result_fslp.steps,
                "first_order_optimal": result_fslp.converged, "predicted": result_fslp.predicted,
                "radius": result_fslp.radius, "wall_time": result_fslp.wall_time,
                "start_objective": _objective(shooting, feasible.w), **result_fslp.progress()},
            "ipopt_objective": result.objective if result else None, "objective": _objective(shooting, end.w),
            "feasible": bool(end.converged), "end": method,
            "max_defect": end.max_defect, "max_violation": end.max_violation, "restoration": restoration,
            "bursts": bursts, "projection_deadline_passed": bool(cut),
            **step_record(shooting, Guess(*shooting.unpack(shooting.unscale(end.w)))),
            "wall_time": time.perf_counter() - start}
    print(f"{label}: {status} after {done} iterations; end {method}, "
          f"{'feasible' if end.converged else 'not feasible'} (max defect {end.max_defect:.1e})", flush=True)
    return solution_arrays(shooting, end.w), info


def _objective(shooting: MultipleShooting, w: np.ndarray) -> float:
    """The problem's objective at the scaled point ``w`` (a stage's end, after its projection;
    IPOPT's ``ipopt_objective`` is that of its best iterate before it)."""
    sym = ca.MX.sym("w", shooting.n_var)
    return float(ca.Function("objective", [sym], [shooting.objective(sym)])(w))


def run(args: argparse.Namespace) -> dict:
    settings = settings_from(args)
    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    n_nodes = settings.nodes
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    clock = time.perf_counter()
    model = chain_model(out, args.model_edits, args.resume)
    threads = int(args.threads)
    if args.stop_after == "flight" and not settings.flight_liftoffs:
        raise ValueError("--stop-after flight needs --flight-liftoffs (there is no flight stage without them)")
    if args.stop_after == "jog" and settings.run_source != "jog":
        raise ValueError(f"--stop-after jog needs --run-source jog (this chain's run source is "
                         f"{settings.run_source!r}: it has no jog stage)")
    _check_sprint_source(out / "sprint", "flight" if settings.flight_liftoffs else "run", args.resume)
    sprint_start_path = getattr(args, "sprint_start", None)
    sprint_start = None if sprint_start_path is None else starting_solution(sprint_start_path, model, n_nodes)
    _check_run_stage(out / "run", settings, args.resume)

    if settings.run_source == "jog":
        from gait_envs.studies.jog_run import HOMOTOPY_ITERATIONS, jog_stage, recorded_mapping  # builds on this module

        def jog(folder, start):
            return jog_stage(model, n_nodes=n_nodes, threads=threads, folder=folder, edits=args.model_edits or (),
                             resume=args.resume, mapping=settings.jog_mapping,
                             iterations=HOMOTOPY_ITERATIONS if settings.restoration_iterations else 0,
                             backoff=settings.backoff, backoff_steps=settings.backoff_steps)

        jog_record = out / "jog" / "stage.json"
        made = recorded_mapping(read_json(jog_record)) if args.resume and jog_record.is_file() else None
        if made not in (None, settings.jog_mapping):
            raise ValueError(f"{out / 'jog'} was made with jog_mapping={made!r}, this chain asks for "
                             f"jog_mapping={settings.jog_mapping!r}: use the same --jog-mapping, or another --out")

        walk_sol, walk_info = stage("jog", out, args.resume, jog)
        stages = {"jog": walk_info}
        if args.stop_after == "jog":
            return _stopped(out, args, stages, clock, jog=run_readout(model, walk_sol))
    else:
        def walk_stage(folder, start):
            walk_model = load_model(MUSCULO_BIPED)
            return walk_nodes(walk_model, walk_step(walk_model), n_nodes=n_nodes, timestep=settings.timestep)

        walk_sol, walk_info = stage("walk", out, args.resume, walk_stage)
        stages = {"walk": walk_info}

    def contact_stage(folder, start):
        return contact_walk(model, walk_sol, settings, threads=threads, start=start)

    run_settings, run_target = settings, {}
    if settings.run_source == "jog":  # the run at the jog stage's end (slower where it backed off): re-seated, then IPOPT
        run_settings = replace(settings, continuation_steps=1)
        run_target = {"speed": walk_info["speed"], "stride_frequency": 0.5 / walk_info["step_time"]}

    def run_stage(folder, start):
        begin = walk_sol
        if start is None and settings.run_source == "walk":  # from the walk on the sprint's contact
            begin, stages["contact"] = stage("contact", out, args.resume, contact_stage)
        return periodic_run(model, begin, run_settings, threads=threads, folder=folder, resume=args.resume,
                            resume_from=start, **run_target)

    run_sol, stages["run"] = stage("run", out, args.resume, run_stage)
    if settings.run_source == "walk" and "contact" not in stages and (out / "contact" / "stage.json").is_file():
        stages = {"walk": walk_info, "contact": read_json(out / "contact" / "stage.json"), "run": stages["run"]}
    source, flight_sol = "run", None
    if settings.flight_liftoffs:
        _check_flight_cut(out / "flight", model, run_sol, settings, args.resume)

        def flight_stage(folder, start):
            return flight_run(model, run_sol, settings, threads=threads, folder=folder, resume_from=start)

        flight_sol, stages["flight"] = stage("flight", out, args.resume, flight_stage)
        source = "flight"
    if args.stop_after is not None:
        return _stopped(out, args, stages, clock, run=run_readout(model, run_sol, liftoff=settings.run_liftoff),
                        flight=flight_readout(model, flight_sol, stages))
    guess_sol = run_sol if flight_sol is None else flight_sol
    run_step_length = float(guess_sol["qpos"][-1, 0] - guess_sol["qpos"][0, 0])
    build = partial(_sprint_factory, model, step_length=run_step_length)

    def sprint_stage(folder, start):
        begin = start if start is not None else sprint_start if sprint_start is not None else guess_sol
        guess = solution_guess(begin)
        final_time_max = float(guess_sol["t"][-1])  # t_f <= the run's
        log, begun = [], time.perf_counter()
        if settings.speed_increment > 0:
            guess, log = speed_continuation(model, guess, settings=settings, step_length=run_step_length,
                                            final_time_max=final_time_max, threads=threads, folder=folder,
                                            resume=args.resume)
        # the first round's budget is what the continuation left
        sol, info = sprint_rounds(model, guess, build, settings=settings, folder=folder, threads=threads,
                                  final_time_max=final_time_max, resume=args.resume,
                                  first_wall_time=max(settings.max_wall_time - (time.perf_counter() - begun), 1.0))
        return sol, info | {"speed_continuation": log, "guess": source,
                            "start": None if sprint_start_path is None else str(sprint_start_path)}

    sol, sprint_info = stage("sprint", out, args.resume, sprint_stage,
                             finished=partial(rounds_finished, rounds=settings.sprint_rounds))
    stages["sprint"] = sprint_info
    verification = None
    if settings.verify_timestep != 0 and sprint_info["feasible"]:
        driver = StageDriver(build, max_timestep=MAX_TIMESTEP, threads=threads, projection_tolerance=PROJECTION_TOLERANCE)
        verification = driver.verify(sol, **verify_steps(sol, settings.verify_timestep))
    summary = report(model, sol, build=build, threads=threads, out=out, quick=bool(args.quick),
                     stages=stages, verification=verification, wall_time=time.perf_counter() - clock, video=args.video,
                     run_sol=run_sol, flight_sol=flight_sol,
                     final_time_max=float(guess_sol["t"][-1])) | {"model_edits": list(args.model_edits or [])}
    write_json(out / "summary.json", summary)
    return summary


def _stopped(out: Path, args: argparse.Namespace, stages: dict, clock: float, **readouts) -> dict:
    """The summary of a chain ended by ``--stop-after``: its stages and the ``readouts`` of the last ones,
    written to OUT/summary.json."""
    summary = {"study": "max-speed", "quick": bool(args.quick), "stopped_after": args.stop_after,
               "model_edits": list(args.model_edits or []), "stages": stages, **readouts,
               "wall_time": time.perf_counter() - clock, "units": UNITS}
    write_json(out / "summary.json", summary)
    return summary


def verify_steps(sol: dict, verify_timestep: float | None) -> dict:
    """``StageDriver.verify``'s step keyword: each interval at ``VERIFY_REFINEMENT`` times its
    solved substeps, or every interval at <= ``verify_timestep``."""
    if verify_timestep is None:
        return {"substeps": VERIFY_REFINEMENT * solution_substeps(sol)}
    return {"max_timestep": verify_timestep}


def _check_run_stage(folder: Path, settings: ChainSettings, resume: bool) -> None:
    """With ``resume``, a run stage in ``folder`` solved with another flight clearance (``run_liftoff``)
    or step schedule than this chain's is an error, not a read-back (its continuation checks its own
    steps; a stage written before either option had the defaults)."""
    if resume and (folder / "stage.json").is_file():
        _refuse_other_options(read_json(folder / "stage.json"), settings, f"{folder} was solved with")


def recorded_options(settings: ChainSettings) -> dict:
    """The ``RECORDED_OPTIONS`` values of ``settings``, as a continuation.json and a run stage record them."""
    return {key: getattr(settings, key) for key, _, _ in RECORDED_OPTIONS}


def _recorded(saved: dict, key: str):
    """The value of the ``RECORDED_OPTIONS`` entry ``key`` that the record ``saved`` was made with."""
    return saved.get(key, {k: before for k, _, before in RECORDED_OPTIONS}[key])


def _refuse_other_options(saved: dict, settings: ChainSettings, what: str) -> None:
    """A ValueError (``what`` it is, then the option) where the record ``saved`` (a continuation.json or
    a run stage's stage.json) was made with another ``RECORDED_OPTIONS`` value than ``settings``'."""
    for key, option, _ in RECORDED_OPTIONS:
        made_with, asked = _recorded(saved, key), getattr(settings, key)
        if made_with != asked:
            raise ValueError(f"{what} {key}={made_with!r}, this chain asks for {key}={asked!r}: use the same "
                             f"{option}, or another --out")


def _check_flight_cut(folder: Path, model, run_sol: dict, settings: ChainSettings, resume: bool) -> None:
    """With ``resume``, a flight stage in ``folder`` that started from the run cut at another node than
    this chain's (``--flight-heel-strike``) is an error, not a read-back (a stage written before the
    option started at the run's own first node)."""
    if resume and (folder / "stage.json").is_file():
        last = len(run_sol["t"]) - 1
        made = read_json(folder / "stage.json").get("heel_strike_node", last)
        asked = swing_landing(model, run_sol["qpos"]) if settings.flight_heel_strike else last
        if made != asked:
            raise ValueError(f"{folder} started from the run cut at node {made}, this chain cuts it at node {asked}: "
                             f"use the same --flight-heel-strike, or another --out")


def _check_sprint_source(folder: Path, source: str, resume: bool) -> None:
    """With ``resume``, a sprint stage in ``folder`` solved from another stage (run or flight) than
    this chain's is an error, not a read-back."""
    if resume and (folder / "stage.json").is_file():
        solved_from = read_json(folder / "stage.json").get("guess", "run")
        if solved_from != source:
            raise ValueError(f"{folder} was solved from the {solved_from} stage, this chain starts the sprint from the "
                             f"{source} stage: use another --out, or the same --flight-liftoffs")


def _sprint_factory(model, *, n_nodes: int, substeps: int, final_time_max: float, step_length: float):
    return sprint_problem(model, n_nodes=n_nodes, substeps=substeps, step_length=step_length,
                          final_time_bounds=(SPRINT_FINAL_TIME[0], final_time_max))


def _run_factory(model, *, n_nodes: int, substeps: int, final_time_max: float, speed: float):
    return run_problem(model, n_nodes=n_nodes, substeps=substeps, speed=speed, stride_frequency=0.5 / final_time_max)


def verify_run(model, run_sol: dict, *, threads: int, verify_timestep: float | None = None):
    """``StageDriver.verify`` of a periodic run (``run_problem`` at its own speed and step time, t_f
    held) at ``verify_steps``' finer RK4 step: is it feasible for finer dynamics, or only at its own?"""
    build = partial(_run_factory, model, speed=own_pace(run_sol)["speed"])
    driver = StageDriver(build, max_timestep=MAX_TIMESTEP, threads=threads, projection_tolerance=PROJECTION_TOLERANCE)
    return driver.verify(run_sol, **verify_steps(run_sol, verify_timestep))


MEASURES = ("speed", "mean_node_hip_speed", "stride_length", "step_length", "stride_frequency", "step_time",
            "peak_grf_bw", "contact_time", "contact_fraction", "swing_time", "effective_impulse", "propulsive_work",
            "peak_ankle_power", "touchdowns_per_stride", "brush_time", "brush_peak_grf_bw", "brush_horizontal_impulse")


def run_readout(model, run_sol: dict, *, liftoff: float | None = None) -> dict:
    """A periodic run's measures, its objective (the trapezoid integral of the summed squared
    activations), loophole audit, and the bounds and trajectory constraints active on its problem
    (``run_problem`` at its own speed and step time, with the run's ``run_liftoff`` or the flight
    stage's last ``liftoff``)."""
    fine = replay(model, run_sol, REPLAY_SUBSTEPS)
    measures = step_measures(model, run_sol, fine)
    act = run_sol["act"][:, model.actuator_actadr[np.arange(model.nu)] + 1]
    problem = run_problem(model, n_nodes=len(run_sol["t"]), substeps=1, liftoff=liftoff,  # the bounds need no step
                          **own_pace(run_sol))
    shooting = MultipleShooting(problem, threads=1)
    guess = solution_guess(run_sol)
    w = shooting.scale(shooting.pack(guess.final_time, guess.states, guess.controls))
    active = {"active_bounds": active_bounds(shooting, w),
              "active_constraints": active_trajectory_constraints(problem, guess.final_time, guess.states,
                                                                  guess.controls)}
    shooting.close()
    return {**{k: measures[k] for k in MEASURES}, "activation_integral": float(np.trapezoid((act ** 2).sum(axis=1),
                                                                                            run_sol["t"])),
            "audit": loophole_audit(model, fine), **active}


def report(model, sol: dict, *, build, threads: int, out: Path, quick: bool, stages: dict, verification,
           wall_time: float, video: Path | None = None, run_sol: dict | None = None,
           flight_sol: dict | None = None, final_time_max: float | None = None) -> dict:
    """summary.json's content: the measures of the step, its checks and the active bounds on the sprint's
    problem with t_f <= ``final_time_max`` (the run's step time, as the sprint stage had it; None: the
    step's own t_f, which is then always listed as at its bound) (and ``run_sol``'s and ``flight_sol``'s
    read-outs); writes solution.npz, the figures and (``video``) an MP4 of a few strides."""
    from gait_envs.studies.musculo_figures import stride_video, write_all

    n = len(sol["t"])
    substeps = solution_substeps(sol)
    tf_max = float(sol["t"][-1]) if final_time_max is None else max(final_time_max, float(sol["t"][-1]))
    shooting = MultipleShooting(build(n_nodes=n, substeps=substeps, final_time_max=tf_max), threads=threads)
    w = shooting.check_guess(solution_guess(sol), tolerance=1e-6)
    defects = shooting.defects(w)
    problem = shooting.problem
    tf, states, controls = shooting.unpack(shooting.unscale(w))
    fine = replay(model, sol, REPLAY_SUBSTEPS)
    measures = step_measures(model, sol, fine)
    audit = loophole_audit(model, fine)
    write_solution(out / "solution.npz", model=MUSCULO_BIPED, **{k: sol[k] for k in ("t", "qpos", "qvel", "act", "ctrl", "timestep")})
    figures = [p.name for p in write_all(out, model=model, sol=sol, fine=fine)]
    iterations = sum(int(stages[k].get("iterations", 0)) for k in ("run", "flight", "sprint") if k in stages)
    summary = {
        "study": "max-speed",
        "quick": quick,
        **{k: measures[k] for k in MEASURES},
        "peak_joint_power": measures["peak_joint_power"],
        "max_continuity_violation": float(np.max(np.abs(defects))),
        "periodicity_violation": periodicity_violation(problem, states),
        "feasible": bool(stages["sprint"]["feasible"]),
        "converged": bool(stages["sprint"]["ipopt_converged"]),
        "verified": None if verification is None else bool(verification.report["converged"]),
        "verification": None if verification is None else verification.report,
        "n_nodes": n, "n_variables": shooting.n_var, "substeps": substeps, "timestep": float(np.min(sol["timestep"])),
        "timestep_max": float(np.max(sol["timestep"])),
        "iterations": iterations,
        "wall_time": wall_time,
        "stages_wall_time": float(sum(stages[k].get("wall_time", 0.0) for k in ("contact", "run", "flight", "sprint") if k in stages)),
        "stages": stages,
        "run": None if run_sol is None else run_readout(model, run_sol, liftoff=stages["run"].get("run_liftoff")),
        "flight": flight_readout(model, flight_sol, stages),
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
