"""walking: the musculoskeletal biped's optimal walking step under the thesis' twelve criteria
(Ch. 4, eq. 4.3): effort eps1 (activations), eps2 (joint mechanical work) or eps3 (Umberger
metabolic energy), each with the weight sets (w1, w2, w3) = (1,0,0), (1,0,1), (1,1,0), (1,1,1)
of the effort, trunk-angle and vertical-GRF terms (``walking_terms``).

The problem (§4.2.3): one step under bilateral symmetry (``musculo_step``), n = 50 nodes,
piecewise-constant excitations, free t_f, Appendix B's bounds, the eleven-point foot contact,
and the average speed (x_n - x_1)/t_f fixed at 1.306 m/s (Kadaba et al. 1989).

The chain of guesses:

1. ``walk``: one step of the Geyer-Herr reflex walk re-simulated at the nodes (the max-speed
   study's first stage, ``max_speed.walk_nodes``);
2. ``start``: Levenberg-Marquardt restorations along a continuation from the walk's speed, step
   time and widened bounds to 1.306 m/s at Kadaba's stride frequency and Appendix B's bounds
   (``max_speed.periodic_run``, no IPOPT): a feasible walk that every run starts from (the
   thesis started each from the reflex walk itself; its 1.10 m/s is not the prescribed speed);
3. each run: IPOPT on its criterion with t_f free (``max_speed.optimise_stage``), the end
   projected onto the constraints and verified at half its RK4 step.

``gait-reproduce walking --effort E --weights W1,W2,W3 --out DIR`` writes DIR/walk/, DIR/start/,
DIR/run/ (the stage) and DIR/summary.json, solution.npz and figures; ``--all`` runs the twelve
on the sweep runner into DIR/runs/NAME/ (resumable, ``--resume``) and writes the table and the
figures like 4-1 to 4-8 to DIR.
"""
from __future__ import annotations

import argparse
import os
import time
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from gait_envs.io import read_json, read_solution, write_json, write_solution
from gait_envs.models import load_model
from gait_envs.models.musculo import MUSCULO_BIPED, MusculoBiped
from gait_envs.optimizers import (MeanVelocity, MultipleShooting, ShootingProblem, StageDriver, solution_guess,
                                  solution_substeps, sweep)
from gait_envs.optimizers.diagnostics import active_bounds, active_trajectory_constraints
from gait_envs.studies import max_speed
from gait_envs.studies.musculo_step import loophole_audit, periodicity_violation, replay, step_measures, step_problem
from gait_envs.studies.walking_terms import EFFORTS, add_walking_objective, term_values

SPEED = 1.306  # m/s, average walking speed (Kadaba et al. 1989; thesis §4.2.4)
EXPERIMENT = {  # normal walking at 1.306 m/s, as the thesis compares
    "stride_length": 1.361, "stride_frequency": 0.9596,  # m, Hz (Kadaba et al. 1989)
    "peak_grf_bw": 1.10,  # body weights (Chao et al. 1983, +-0.08)
    "metabolic_rate": 4.7,  # W/kg (Burdett et al. 1983)
    "mechanical_rate": 1.09,  # W/kg of joint work (Umberger & Martin 2007, as thesis §4.4 compares)
}
WEIGHT_SETS = ((1.0, 0.0, 0.0), (1.0, 0.0, 1.0), (1.0, 1.0, 0.0), (1.0, 1.0, 1.0))  # (w1, w2, w3), §4.2.4
STEP_TIME = (0.3, 1.0)  # s, bounds of t_f (the thesis prints none): stride frequencies 0.5-1.67 Hz
# IPOPT from the feasible start: the sprint's settings with IPOPT's limited-memory Hessian and a filter
# that admits iterates up to a 1-norm violation of 0.1 (the sprint's 1e-2 held the walk's steps to
# 0.2-1 % of eps1 per iteration); the stage's Newton projection brings the end back onto the
# constraints (benchmarks/walking_solver.py; docs/model-notes.md, "Walking objective").  No stall stop: every
# walking run's IPOPT was still lowering its objective at the budget.
SOLVER = replace(max_speed.SOLVER, hessian="limited-memory", infeasibility_limit=0.1, stall_iterations=0)
# Feasible SLP (``--optimiser fslp``) starts at half the sprint's trust radius: from the walking start a step of
# 1e-3 (scaled) did not project back, one of 5e-4 did, keeping the whole predicted fall (docs/model-notes.md,
# "Session 28").
FSLP = replace(max_speed.FSLP, radius=5e-4)
FIGURES = {"activation": ("fig4-2", "fig4-3"), "mechanical": ("fig4-4", "fig4-5"), "metabolic": ("fig4-6", "fig4-7")}
THESIS = {  # §4.3: ranges over the four weight sets of each effort
    "stride_length": {"activation": [1.15, 1.26], "mechanical (1,1,0), (1,1,1)": 1.35},
    "stride_frequency": {"activation": [1.04, 1.14], "mechanical (1,1,0), (1,1,1)": 0.97},
    "peak_grf_bw": {"effort only (1,0,0)": "> 4", "grf term on (1,0,1)": {"activation": 1.22, "mechanical": 1.34,
                                                                          "metabolic": 1.13},
                    "(1,1,1)": {"activation": 1.17, "mechanical": 1.19, "metabolic": 1.13}},
    "metabolic_rate": {"activation": [4.46, 4.83], "metabolic": [3.37, 3.83], "mechanical": [7.82, 8.63]},
    "mechanical_rate": {"activation": [1.59, 2.62], "metabolic": [1.32, 1.90], "mechanical": [0.57, 0.93]},  # §4.4
    "trunk_excursion": "up to -7.8 deg without the trunk term, within +-1 deg with it",
    "activation_effort_decrease_percent_100": 65.7,
    "wall_time_h": {"activation": 1.0, "mechanical and metabolic": [1.5, 26.0]},
}
UNITS = {
    "speed": "m/s, (x_n - x_1) / t_f of the hip", "stride_length": "m (two steps)", "step_length": "m",
    "stride_frequency": "Hz", "step_time": "s", "peak_grf_bw": "body weights, largest vertical GRF of a foot (fine replay)",
    **{k: max_speed.UNITS[k] for k in ("touchdowns_per_stride", "brush_time", "brush_peak_grf_bw",
                                       "brush_horizontal_impulse")},
    "metabolic_rate": "W/kg, whole-body Umberger (2010) rate with 1.2 W/kg for non-muscle tissue, mean over the step",
    "mechanical_rate": "W/kg, eq. 4.5's integrand: sum over the six leg joints of |muscle moment x angular velocity| "
                       "per body mass, mean over the step (fine replay); eps2 x speed",
    "trunk_angle_range": "deg from the vertical (min, max), fine replay", "trunk_excursion": "deg, max - min",
    "contact_fraction": "share of the gait cycle one foot is loaded",
    "objective_terms": "effort (eq. 4.4: -, eqs. 4.5/4.7: J/(kg m)), trunk (deg^2), grf (BW^4)",
    "max_continuity_violation": "max |defect| [m, rad, m/s, rad/s, m, -]",
    "periodicity_violation": "max |s_n - mirror(s_1)| over every state but x", "wall_time": "s",
}


@dataclass(frozen=True)
class WalkingSettings:
    """How far each part of a walking optimisation runs."""

    nodes: int = max_speed.N_NODES
    continuation_steps: int = 3  # restorations from the reflex walk to the 1.306 m/s start
    restoration_iterations: int = max_speed.RESTORATION_ITERATIONS  # per restoration
    iterations: int = 300  # IPOPT iterations of a run
    # s of restoration and IPOPT per run: results/walking-s20's budget, where the projection, verification
    # and report after it took 1-5.5 min (runs of 11-15.5 min in all; issue 13 asks <= 15)
    max_wall_time: float = 600.0
    # s after IPOPT for projecting its iterates (results/walking-s25-budget540: 235-410 s with no deadline); past it
    # the run ends at its feasible start if nothing projected. 600 + 180 + verification and report (30-65 s) < 15 min
    projection_time: float | None = 180.0
    burst: int = 10  # IPOPT iterations per restart while infeasible
    timestep: float | None = None  # s: RK4 step (None: from the guess' stiffest mode, max_speed.stable_substeps)
    verify_timestep: float | None = None  # s (None: the run's step / VERIFY_REFINEMENT; 0: no verification)
    optimiser: str = "ipopt"  # from the feasible start: IPOPT and its projection, or feasible SLP (max_speed.OPTIMISERS)
    # optimiser runs per criterion, each (max_wall_time) from the last one's projected end on RK4 steps re-derived
    # from it (max_speed.sprint_rounds): IPOPT's iterates creep at a violation of about 1e-2 after some 20
    # iterations (results/walking-s20), and a round restarts its filter and quasi-Newton memory on the constraints
    rounds: int = 1

    def __post_init__(self):
        if self.iterations < 0 or not float(self.iterations).is_integer():
            raise ValueError(f"WalkingSettings needs iterations >= 0, got {self!r}")
        if self.rounds < 1 or not float(self.rounds).is_integer():
            raise ValueError(f"WalkingSettings needs rounds >= 1 (--rounds), got {self.rounds!r}")
        if self.optimiser not in max_speed.OPTIMISERS:
            raise ValueError(f"WalkingSettings.optimiser must be one of {max_speed.OPTIMISERS}, got {self.optimiser!r}")
        self.chain()  # the shared checks

    def chain(self) -> max_speed.ChainSettings:
        """The max-speed chain's settings of the shared pieces (``periodic_run`` without IPOPT,
        ``optimise_stage``)."""
        return max_speed.ChainSettings(nodes=self.nodes, continuation_steps=self.continuation_steps,
                                       restoration_iterations=self.restoration_iterations, run_iterations=0,
                                       sprint_iterations=self.iterations, sprint_optimiser=self.optimiser,
                                       sprint_rounds=self.rounds,
                                       max_wall_time=self.max_wall_time, projection_time=self.projection_time,
                                       burst=self.burst, timestep=self.timestep,
                                       verify_timestep=self.verify_timestep)


QUICK = WalkingSettings(nodes=12, continuation_steps=1, restoration_iterations=1, iterations=1,
                        timestep=max_speed.MAX_TIMESTEP, verify_timestep=0.0)  # a pipeline check, not a solve


def case_name(effort: str, weights) -> str:
    return f"{effort}_{''.join(str(int(w)) if float(w).is_integer() else str(w) for w in weights)}"


def parse_weights(text: str) -> tuple[float, float, float]:
    """'W1,W2,W3' -> three non-negative weights, not all zero; ValueError naming the bad text."""
    try:
        weights = tuple(float(part) for part in str(text).split(","))
    except ValueError:
        weights = ()
    if len(weights) != 3 or not all(np.isfinite(w) and w >= 0 for w in weights) or not any(weights):
        raise ValueError(f"--weights {text!r}: needs three non-negative numbers W1,W2,W3, not all zero, e.g. 1,0,1")
    return weights


def declare(model, *, n_nodes: int, substeps: int, step_length: float, effort: str, weights,
            final_time_bounds: tuple[float, float] = STEP_TIME, speed: float = SPEED) -> tuple[ShootingProblem, dict]:
    """Eq. 4.3's problem: the periodic symmetric step at ``speed`` with t_f free in
    ``final_time_bounds``; also its three terms by name (weighted or not) for the report."""
    problem = step_problem(model, n_nodes=n_nodes, substeps=substeps, step_length=step_length,
                           final_time_bounds=final_time_bounds)
    problem.add_constraint("average speed [m/s]", MeanVelocity(), lower=speed, upper=speed)
    return problem, add_walking_objective(problem, effort, weights)


def declared_at(model, sol: dict, *, step_length: float, effort: str, weights) -> tuple[ShootingProblem, dict]:
    """``declare``'s problem and terms at ``sol``'s nodes and RK4 steps: the one it was solved on."""
    return declare(model, n_nodes=len(sol["t"]), substeps=solution_substeps(sol), step_length=step_length,
                   effort=effort, weights=weights)


def bounds_step_length(start_sol: dict) -> float:
    """The step length Appendix B's x bounds are drawn from (x up to twice it): the start stage's."""
    return float(start_sol["qpos"][-1, 0] - start_sol["qpos"][0, 0])


def start_problem(model, *, n_nodes: int, substeps: int, speed: float, stride_frequency: float) -> ShootingProblem:
    """A continuation step of the start stage: the walking constraints at ``speed`` with t_f
    fixed at 1/(2 ``stride_frequency``); eps1 as the objective (the stage does not optimise it)."""
    step_time = 0.5 / stride_frequency
    return declare(model, n_nodes=n_nodes, substeps=substeps, step_length=speed * step_time, effort="activation",
                   weights=(1.0, 0.0, 0.0), final_time_bounds=(step_time, step_time), speed=speed)[0]


def _factory(model, *, effort: str, weights, step_length: float, n_nodes: int, substeps: int,
             final_time_max: float) -> ShootingProblem:
    return declare(model, n_nodes=n_nodes, substeps=substeps, step_length=step_length, effort=effort,
                   weights=weights, final_time_bounds=(STEP_TIME[0], final_time_max))[0]


def walking_model() -> mujoco.MjModel:
    """The Ch. 4 model: musculo_biped.xml as it is (eleven contact points per foot)."""
    return load_model(MUSCULO_BIPED)


def chain_start(out: Path, settings: WalkingSettings, *, threads: int, resume: bool) -> dict:
    """Stages 1 and 2 in OUT/walk/ and OUT/start/ (read back with ``resume``): the start's solution."""
    model = walking_model()

    def walk_stage(folder, start):
        return max_speed.walk_nodes(model, max_speed.walk_step(model), n_nodes=settings.nodes,
                                    timestep=settings.timestep)

    walk_sol, _ = max_speed.stage("walk", out, resume, walk_stage, study="walking")

    def start_stage(folder, start):
        return max_speed.periodic_run(model, walk_sol, settings.chain(), threads=threads, folder=folder,
                                      resume=resume, resume_from=start, speed=SPEED,
                                      stride_frequency=EXPERIMENT["stride_frequency"], build=start_problem,
                                      label="start")

    start_sol, _ = max_speed.stage("start", out, resume, start_stage, study="walking")
    return start_sol


def optimise(start_sol: dict, *, effort: str, weights, settings: WalkingSettings, threads: int, out: Path,
             resume: bool, quick: bool) -> dict:
    """One criterion from the start: IPOPT (``settings.rounds`` runs, each from the last one's end) in
    OUT/run/ (OUT/run/round<k>/ with several), verification, report; writes OUT/summary.json."""
    clock = time.perf_counter()
    model = walking_model()
    weights = tuple(float(w) for w in weights)
    name = case_name(effort, weights)
    step_length = bounds_step_length(start_sol)
    build = partial(_factory, model, effort=effort, weights=weights, step_length=step_length)
    guess = solution_guess(start_sol)

    def run_stage(folder, start):
        return run_rounds(model, guess if start is None else solution_guess(start), build, settings=settings,
                          folder=folder, threads=threads, resume=resume, label=name)

    sol, info = max_speed.stage("run", out, resume, run_stage, study="walking",
                                finished=partial(max_speed.rounds_finished, rounds=settings.rounds))
    verification = None
    if settings.verify_timestep != 0 and info["feasible"]:
        driver = StageDriver(build, max_timestep=max_speed.MAX_TIMESTEP, threads=threads,
                             projection_tolerance=max_speed.PROJECTION_TOLERANCE)
        verification = driver.verify(sol, **max_speed.verify_steps(sol, settings.verify_timestep)).report
    summary = report(model, sol, start_sol, effort=effort, weights=weights, step_length=step_length, info=info,
                     verification=verification, threads=threads, out=out, quick=quick,
                     wall_time=time.perf_counter() - clock)
    write_json(out / "summary.json", summary)
    return summary


def run_rounds(model, guess, build, *, settings: WalkingSettings, folder: Path, threads: int, resume: bool,
               label: str) -> tuple[dict, dict]:
    """``settings.rounds`` runs of the settings' optimiser (walking's ``SOLVER`` or ``FSLP``) from ``guess``,
    each from the last one's end on RK4 steps re-derived from it (``max_speed.sprint_rounds``), each
    with ``settings.max_wall_time``; each round's record gives its end's J (eq. 4.3) as ``objective``."""
    chain = replace(settings.chain(), nodes=len(guess.states))
    return max_speed.sprint_rounds(model, guess, build, settings=chain, folder=folder, threads=threads,
                                   final_time_max=STEP_TIME[1], first_wall_time=settings.max_wall_time, resume=resume,
                                   label=label, solver=SOLVER, ascent=FSLP, objective_is_speed=False)


def metabolic_rate(model, sol: dict, fine: dict) -> float:
    """Mean whole-body metabolic rate [W/kg] over the fine replay, each sample under its interval's excitation."""
    data = mujoco.MjData(model)
    physics = MusculoBiped(model, data)
    interval = np.clip(np.searchsorted(sol["t"], fine["t"], side="right") - 1, 0, len(sol["ctrl"]) - 1)
    rates = np.empty(len(fine["t"]))
    for k in range(len(fine["t"])):
        data.qpos[:], data.qvel[:], data.act[:] = fine["qpos"][k], fine["qvel"][k], fine["act"][k]
        data.ctrl[:] = sol["ctrl"][interval[k]]
        mujoco.mj_forward(model, data)
        rates[k] = physics.metabolic_rate()
    return float(np.trapezoid(rates, fine["t"]) / (fine["t"][-1] - fine["t"][0]))


MEASURES = ("speed", "stride_length", "step_length", "stride_frequency", "step_time", "peak_grf_bw", "contact_fraction",
            "touchdowns_per_stride", "brush_time", "brush_peak_grf_bw", "brush_horizontal_impulse", "mechanical_rate")


def report(model, sol: dict, start_sol: dict, *, effort: str, weights, step_length: float, info: dict,
           verification: dict | None, threads: int, out: Path, quick: bool, wall_time: float) -> dict:
    """summary.json of one run: gait measures, metabolic rate, trunk excursion, the objective's terms
    at the start and the end, the checks, the active bounds; writes solution.npz and figures."""
    from gait_envs.studies.musculo_figures import write_all

    n = len(sol["t"])
    substeps = solution_substeps(sol)
    problem, terms = declared_at(model, sol, step_length=step_length, effort=effort, weights=weights)
    shooting = MultipleShooting(problem, threads=threads)
    try:
        w = shooting.check_guess(solution_guess(sol), tolerance=1e-6)
        defects = shooting.defects(w)
        tf, states, controls = shooting.unpack(shooting.unscale(w))
        start = solution_guess(start_sol)
        w_start = shooting.scale(shooting.pack(start.final_time, start.states, start.controls))
        end_terms, start_terms = term_values(terms, shooting, w), term_values(terms, shooting, w_start)
        bounds = active_bounds(shooting, w)
        constraints = active_trajectory_constraints(problem, tf, states, controls)
        n_variables = shooting.n_var
    finally:
        shooting.close()
    fine = replay(model, sol, max_speed.REPLAY_SUBSTEPS)
    measures = step_measures(model, sol, fine)
    trunk = np.degrees(fine["qpos"][:, model.joint("theta_t").qposadr[0]])
    write_solution(out / "solution.npz", model=MUSCULO_BIPED,
                   **{k: sol[k] for k in ("t", "qpos", "qvel", "act", "ctrl", "timestep")})
    title = f"Walking, {effort} effort, weights {tuple(int(x) if float(x).is_integer() else x for x in weights)}"
    figures = write_all(out, model=model, sol=sol, fine=fine, title=title, names=(*FIGURES[effort], None))
    return {
        "study": "walking", "quick": quick, "effort": effort, "weights": list(weights),
        **{k: measures[k] for k in MEASURES},
        "metabolic_rate": metabolic_rate(model, sol, fine),
        "trunk_angle_range": [float(trunk.min()), float(trunk.max())],
        "trunk_excursion": float(trunk.max() - trunk.min()),
        "objective_terms": {"start": start_terms, "end": end_terms},
        "effort_decrease_percent": 100.0 * (1.0 - end_terms["effort"] / start_terms["effort"]),
        "max_continuity_violation": float(np.max(np.abs(defects))),
        "periodicity_violation": periodicity_violation(problem, states),
        "feasible": bool(info["feasible"]), "converged": bool(info["ipopt_converged"]),
        "status": info["status"],
        "verified": None if verification is None else bool(verification["converged"]),
        "verification": verification,
        "n_nodes": n, "n_variables": n_variables, "substeps": substeps, "timestep": float(np.min(sol["timestep"])),
        "timestep_max": float(np.max(sol["timestep"])),
        "iterations": int(info["iterations"]), "stage": info, "wall_time": wall_time,
        "audit": loophole_audit(model, fine), "active_bounds": bounds, "active_constraints": constraints,
        "experiment": EXPERIMENT, "units": UNITS, "figures": [p.name for p in figures],
    }


# --- the twelve, on the sweep runner -------------------------------------------------------
TASK = "gait_envs.studies.walking:walking_case"


def walking_case(params: dict) -> dict:
    """Sweep task: one criterion from the start stage's solution into ``params["folder"]`` (a run
    stage it finished before the sweep was stopped is read back)."""
    folder = Path(params["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    return optimise(read_solution(Path(params["start"])), effort=params["effort"], weights=params["weights"],
                    settings=WalkingSettings(**params["settings"]), threads=int(params["threads"]), out=folder,
                    resume=True, quick=bool(params["quick"]))


ROW = ("effort", "weights", "stride_length", "stride_frequency", "peak_grf_bw", "metabolic_rate", "trunk_excursion",
       "effort_decrease_percent", "feasible", "converged", "verified", "iterations", "wall_time", "status")


def chosen_cases(names: str | None) -> list[tuple[str, tuple[float, float, float]]]:
    """(effort, weights) of the twelve, or of the comma-separated ``names`` among them (e.g.
    ``activation_100,metabolic_111``); ValueError naming an unknown one."""
    every = {case_name(e, w): (e, w) for e in EFFORTS for w in WEIGHT_SETS}
    return [every[n] for n in sweep.pick_names(names, list(every))]


def recorded_cases(out: Path, chosen: list[tuple[str, tuple[float, float, float]]]) -> list[dict]:
    """``--tabulate``: the sweep records in ``out`` of the ``chosen`` criteria, whatever settings
    each was run with (each row keeps its own budget); ValueError naming those not recorded."""
    names = [case_name(effort, weights) for effort, weights in chosen]
    missing = [n for n in names if not sweep.case_path(out, n).is_file()]
    if missing:
        raise ValueError(f"--tabulate: {out} has no record of {missing} (run them with --all --cases first, or "
                         f"leave them out of --cases)")
    return [read_json(sweep.case_path(out, n)) for n in names]


def run_all(args: argparse.Namespace, settings: WalkingSettings) -> dict:
    """The twelve criteria from one start on the sweep runner (``--tabulate``: none run, the
    recorded ones read); the table and figures 4-1 to 4-8."""
    out = Path(args.out)
    clock = time.perf_counter()
    threads = max(1, (os.cpu_count() or 1) // args.workers) if args.backend == "local" else 1
    chosen = chosen_cases(args.cases)
    if args.tabulate:
        records = recorded_cases(out, chosen)
    else:
        chain_start(out, settings, threads=threads, resume=args.resume)  # OUT/start/solution.npz, read by every case
        cases = []
        for effort, weights in chosen:
            name = case_name(effort, weights)
            cases.append(sweep.Case(name, {"effort": effort, "weights": list(weights), "settings": asdict(settings),
                                           "start": str((out / "start" / "solution.npz").resolve()),
                                           "folder": str((out / "runs" / name).resolve()), "threads": threads,
                                           "quick": bool(args.quick)}))
        records = sweep.run_sweep(TASK, cases, out, backend=args.backend, workers=args.workers, address=args.address,
                                  resume=args.resume, retry_failed=args.retry_failed)
    rows = []
    for record in records:
        result = record.get("result") or {}
        rows.append({"name": record["name"], "status": record["status"], "error": record.get("error"),
                     **{k: result.get(k) for k in ROW if k != "status"}, "ipopt_status": result.get("status"),
                     "max_wall_time": record["params"]["settings"]["max_wall_time"],
                     "projection_time": record["params"]["settings"].get("projection_time"),
                     "optimiser": record["params"]["settings"].get("optimiser", "ipopt"),
                     "rounds": record["params"]["settings"].get("rounds", 1)})
    summary = {"study": "walking", "quick": bool(args.quick), "speed": SPEED, "runs": rows,
               "experiment": EXPERIMENT, "thesis": THESIS, "units": UNITS, "wall_time": time.perf_counter() - clock,
               "settings": None if args.tabulate else asdict(settings), "tabulated": bool(args.tabulate)}
    summary["figures"] = [p.name for p in _overview_figures(out, rows)]
    write_json(out / "summary.json", summary)
    return summary


def _overview_figures(out: Path, rows: list[dict]) -> list[Path]:
    """Like Figs. 4-1 (SL against SF), 4-2 to 4-7 (per effort, the weight sets overlaid) and 4-8
    (metabolic rate per run), from the runs that finished."""
    from gait_envs import plotting
    from gait_envs.studies.musculo_figures import activations_figure, kinematics_figure, strides

    done = [r for r in rows if r["status"] == "ok"]
    colors = dict(zip((tuple(w) for w in WEIGHT_SETS), ("c", "r", "b", "g")))
    markers = {"activation": "o", "mechanical": "s", "metabolic": "^"}
    paths = []
    fig, ax = plotting.new_figure(5.5, 4.5)
    for r in done:
        ax.scatter(r["stride_frequency"], r["stride_length"], marker=markers[r["effort"]],
                   color=colors.get(tuple(r["weights"]), "k"), label=f"{r['effort']} {tuple(r['weights'])}")
    ax.scatter(EXPERIMENT["stride_frequency"], EXPERIMENT["stride_length"], marker="*", s=160, color="k",
               label="experiment (Kadaba et al. 1989)")
    ax.set_xlabel("stride frequency [Hz]")
    ax.set_ylabel("stride length [m]")
    ax.legend(frameon=False, fontsize=6)
    ax.set_title(f"Stride length against frequency\nat {SPEED} m/s (cf. thesis Fig. 4-1)", fontsize=10)
    paths.append(plotting.save_figure(fig, out / "fig4-1_stride.png", dpi=110))

    model = walking_model()
    for effort in EFFORTS:
        cycles = {}
        for r in done:
            if r["effort"] == effort:
                sol = read_solution(out / "runs" / r["name"] / "solution.npz")
                cycles[str(tuple(int(w) for w in r["weights"]))] = strides(model, replay(model, sol,
                                                                                        max_speed.REPLAY_SUBSTEPS))
        if not cycles:
            continue
        kin, act = FIGURES[effort]
        paths.append(plotting.save_figure(kinematics_figure(model, cycles, f"Walking, {effort} effort: weight sets "
                                                                           f"(cf. thesis Fig. {kin[3:]})"),
                                          out / f"{kin}_kinematics_kinetics.png", dpi=110))
        paths.append(plotting.save_figure(activations_figure(model, cycles, f"Activations, {effort} effort "
                                                                            f"(cf. thesis Fig. {act[3:]})"),
                                          out / f"{act}_activations.png", dpi=110))

    fig, ax = plotting.new_figure(7.0, 4.0)
    for k, r in enumerate(done):
        ax.bar(k, r["metabolic_rate"], color=colors.get(tuple(r["weights"]), "k"))
    ax.set_xticks(range(len(done)), [r["name"] for r in done], rotation=60, fontsize=7)
    ax.axhline(EXPERIMENT["metabolic_rate"], color="k", ls="--", label="experiment 4.7 W/kg (Burdett et al. 1983)")
    ax.set_ylabel("metabolic rate [W/kg]")
    ax.legend(frameon=False, fontsize=7)
    ax.set_title("Average metabolic rate per run (cf. thesis Fig. 4-8)")
    paths.append(plotting.save_figure(fig, out / "fig4-8_metabolic_rate.png", dpi=110))
    return paths


# --- the command ---------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = WalkingSettings()
    parser.add_argument("--effort", choices=EFFORTS, default=None,
                        help="activation (eq. 4.4), mechanical (eq. 4.5) or metabolic (eq. 4.7) effort term")
    parser.add_argument("--weights", default=None, help="W1,W2,W3 of effort, trunk and GRF terms (eq. 4.3), e.g. 1,0,1")
    parser.add_argument("--all", action="store_true", help="the twelve criteria (3 efforts x 4 weight sets)")
    parser.add_argument("--cases", default=None,
                        help="with --all, only these of the twelve, comma-separated (e.g. activation_100,metabolic_111)")
    parser.add_argument("--nodes", type=int, default=None, help=f"nodes per step ({d.nodes}; --quick: {QUICK.nodes})")
    parser.add_argument("--iterations", type=int, default=None,
                        help=f"IPOPT iterations per run ({d.iterations}; --quick: {QUICK.iterations})")
    parser.add_argument("--continuation-steps", type=int, default=None,
                        help=f"restorations from the reflex walk to the start ({d.continuation_steps}; --quick: "
                             f"{QUICK.continuation_steps})")
    parser.add_argument("--restoration-iterations", type=int, default=None,
                        help=f"iterations per restoration ({d.restoration_iterations}; --quick: "
                             f"{QUICK.restoration_iterations})")
    parser.add_argument("--max-wall-time", type=float, default=None,
                        help=f"seconds of restoration and IPOPT per run ({d.max_wall_time:g})")
    parser.add_argument("--projection-time", type=float, default=None,
                        help=f"seconds after IPOPT for projecting its iterates onto the constraints "
                             f"({d.projection_time:g})")
    parser.add_argument("--optimiser", choices=max_speed.OPTIMISERS, default=None,
                        help=f"what optimises each run from its feasible start: IPOPT and the projection of its "
                             f"iterates (ipopt), feasible SLP, every iterate projected (fslp), or feasible SLP with "
                             f"second-order (SLQP) steps (fsqp) ({d.optimiser})")
    parser.add_argument("--rounds", type=int, default=None,
                        help=f"optimiser runs per criterion, each (--max-wall-time) from the last one's end on RK4 "
                             f"steps re-derived from it, in OUT/run/round<k> ({d.rounds}: one, in OUT/run); with "
                             f"--resume, more rounds than recorded go on from the last")
    parser.add_argument("--timestep", type=float, default=None,
                        help=f"RK4 step [s] (default: from the guess' stiffest mode, at most {max_speed.MAX_TIMESTEP:g})")
    parser.add_argument("--verify-timestep", type=float, default=None,
                        help=f"project each optimum, t_f held, onto RK4 at this step [s] (its own / "
                             f"{max_speed.VERIFY_REFINEMENT}; 0 and --quick: skip)")
    parser.add_argument("--threads", type=int, default=None, help="rollout threads of a single run (all CPUs)")
    parser.add_argument("--tabulate", action="store_true",
                        help="with --all: write the table and figures of the cases recorded in --out, running none "
                             "(cases run with other settings, e.g. another --max-wall-time, side by side)")
    sweep.add_arguments(parser)  # --backend, --workers, --address, --resume, --retry-failed (for --all)


def settings_from(args: argparse.Namespace) -> WalkingSettings:
    base = QUICK if args.quick else WalkingSettings()
    given = {name: getattr(args, name) for name in ("nodes", "iterations", "continuation_steps",
                                                    "restoration_iterations", "max_wall_time", "projection_time",
                                                    "timestep", "verify_timestep", "optimiser", "rounds")
             if getattr(args, name) is not None}
    return replace(base, **given)


def run(args: argparse.Namespace) -> dict:
    settings = settings_from(args)
    if args.all:
        if args.effort is not None or args.weights is not None:
            raise ValueError("--all runs every effort and weight set: drop --effort and --weights")
        return run_all(args, settings)
    if args.cases is not None or args.tabulate:
        raise ValueError("--cases and --tabulate are for --all (the twelve)")
    if args.effort is None or args.weights is None:
        raise ValueError("give --effort and --weights for one run, or --all for the twelve")
    weights = parse_weights(args.weights)
    if args.backend != "local" or args.workers != 1 or args.address is not None:
        raise ValueError("--backend, --workers and --address are for --all (one run is one process)")
    threads = args.threads if args.threads is not None else max(1, os.cpu_count() or 1)
    if threads < 1:
        raise ValueError(f"--threads must be >= 1, got {threads}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start_sol = chain_start(out, settings, threads=threads, resume=args.resume)
    return optimise(start_sol, effort=args.effort, weights=weights, settings=settings, threads=threads, out=out,
                    resume=args.resume, quick=bool(args.quick))
