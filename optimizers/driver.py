"""Staged solve of a family of ``ShootingProblem``s: IPOPT bursts between Newton projections.

A study declares its problem as a factory ``build(n_nodes=, substeps=, final_time_max=)``
(dynamics, objective, constraints, bounds); a ``StageDriver`` solves it from a guess.
Each stage bounds t_f by its feasible start's t_f and takes the fewest RK4 substeps for
dt <= ``max_timestep`` there, projects its start (``optimizers.feasibility``), runs IPOPT
for ``StageSettings.stage_iterations`` and projects, with t_f held, IPOPT's last iterate or
else its lowest-t_f near-feasible iterates (``SolverOptions.candidate_violations``: on stiff
contact IPOPT cycles near the constraints without converging).  If all fail, the start run
``shrink`` times faster is projected instead; if that fails too, the stage is repeated with
half the iterations.  The solve stops when IPOPT converges, t_f gains less than ``stall``,
or the iteration or wall-time budget is spent.  Every stage ends feasible and is written to
``stageK/`` (``optimizers.checkpoint``), so ``resume`` continues after the last one.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

import numpy as np

from gait_envs.optimizers.checkpoint import load_stages, save_stage, stage_dir
from gait_envs.optimizers.feasibility import Projection, past, project, restore_then_project
from gait_envs.optimizers.ipopt import SolveResult, SolverOptions, solve
from gait_envs.optimizers.problem import ShootingProblem
from gait_envs.optimizers.shooting import Guess, MultipleShooting, solution_arrays, solution_guess

DEADLINE_CONTRACTION = 0.5  # under a deadline, a Newton projection stops once a step cuts the violation by less
DEADLINE_MIN_NEWTON = 3  # ... but not before this many steps (its first, damped, steps may fall slowly)


class ProblemFactory(Protocol):
    """Builds the problem for a node count, RK4 substeps (one count, or one per interval) and an
    upper bound on t_f."""

    def __call__(self, *, n_nodes: int, substeps, final_time_max: float) -> ShootingProblem: ...


@dataclass(frozen=True)
class StageSettings:
    """How the stages run: IPOPT's options (``max_iterations`` is the budget over all stages)
    and when a stage ends the solve."""

    options: SolverOptions = SolverOptions()
    stage_iterations: int = 0  # IPOPT iterations per stage, between projections (0: one stage)
    max_wall_time: float = np.inf  # s of solving: IPOPT stops and no new stage starts after this
    min_stage_wall_time: float = 30.0  # s: a stage started near the budget still gets this much
    stall: float = 1e-3  # a stage that shortens t_f by less than this fraction ends the solve
    min_stage_iterations: int = 2  # a stage this short whose end does not project ends the solve
    shrink: float = 0.97  # t_f factor of the time-scaled start tried when IPOPT's iterate does not project
    slow_down: tuple[float, ...] = (1.0,)  # time factors tried on the first stage's start (``StageDriver.start``)

    def __post_init__(self):
        if self.stage_iterations < 0 or self.min_stage_iterations < 1:
            raise ValueError(f"StageSettings needs stage_iterations >= 0 and min_stage_iterations >= 1, got "
                             f"{self.stage_iterations!r} and {self.min_stage_iterations!r}")
        if not (self.max_wall_time > 0 and self.min_stage_wall_time > 0 and 0 < self.stall < 1
                and 0 < self.shrink < 1):
            raise ValueError("StageSettings needs max_wall_time > 0, min_stage_wall_time > 0 and stall, shrink "
                             "in (0, 1)")
        if not self.slow_down or not all(np.isfinite(f) and f >= 1.0 for f in self.slow_down):
            raise ValueError(f"StageSettings.slow_down must be factors >= 1, got {self.slow_down!r}")


@dataclass
class ProjectedStart:
    """A start projected onto the constraints: its transcription, substeps and projection."""

    shooting: MultipleShooting
    substeps: int
    projection: Projection


@dataclass
class StagedSolution:
    """The best stage's transcription and feasible iterate, the stage log (resumed stages first)
    and the last IPOPT result (None when ``resume`` found the iteration budget spent)."""

    shooting: MultipleShooting
    w: np.ndarray
    stages: list[dict]
    result: SolveResult | None
    resumed_stages: int = 0  # stages read from an earlier run

    @property
    def converged(self) -> bool:
        """IPOPT converged in the last stage and its end projected."""
        return bool(self.stages[-1]["ipopt_converged"]) and bool(self.stages[-1]["projected"])


@dataclass(frozen=True)
class Verification:
    """A solution projected, t_f held, onto finer RK4: the report and, if feasible, the solution."""

    report: dict
    solution: dict | None = field(default=None, repr=False)


def substeps_for(final_time: float, n_nodes: int, max_timestep: float) -> int:
    """Fewest RK4 steps per interval that keep dt <= ``max_timestep`` up to ``final_time``."""
    return max(1, int(np.ceil(final_time / ((n_nodes - 1) * max_timestep) - 1e-9)))


def time_scaled(states: np.ndarray, factor: float, problem: ShootingProblem) -> np.ndarray:
    """Node states of the same path run in ``factor`` times the time: speeds / factor, clipped
    to the bounds (so speeds fixed by equal bounds, e.g. a start at rest, stay)."""
    scaled = states.copy()
    nq = problem.layout.nq
    scaled[:, nq:nq + problem.layout.nv] /= factor
    return np.clip(scaled, problem.state_lower, problem.state_upper)


def project_result(shooting: MultipleShooting, result: SolveResult, *, tolerance: float,
                   final_time_limit: float = np.inf, label: str = "",
                   restoration_iterations: int = 0, deadline: float | None = None) -> Projection | None:
    """The first of IPOPT's last iterate and its near-feasible candidates (``solve`` sorts them,
    lowest t_f first) that projects onto the constraints with t_f held and t_f <=
    ``final_time_limit``; None if none does.  With ``restoration_iterations``, a last iterate
    from which Newton's projection fails is restored first (``restore_then_project``) before the
    candidates are tried: the walking problem's IPOPT iterates stay about 1e-2 off the
    constraints, and from the (1,0,1) run's last one Newton stalled at 1.6e-4, where the
    restoration reached 8e-9 in 9 iterations at its objective (docs/model-notes.md).

    With a ``deadline`` (a ``time.perf_counter()`` value) what comes after IPOPT has a bound of its
    own: no projection or restoration starts an iteration past it, and the candidates' Newton
    projections come before the last iterate's restoration.  The restored last iterate is the end if
    it converges in time, else the first candidate that projected: a restoration that creeps
    (walking's metabolic (1,1,1): 1.5e-5 after 180 s) no longer costs the run every candidate.
    There a Newton projection also stops once a step past the ``DEADLINE_MIN_NEWTON``-th cuts the
    violation by less than ``DEADLINE_CONTRACTION``: a metabolic round's failed projections (8.9e-7,
    8.1e-7 against 1e-7) spent up to 30 Jacobians each and left the restoration no time.

    The last iterate's restoration starts from its Newton projection's best point (never worse
    than the iterate itself), where it is finite: Levenberg-Marquardt starts nearer the constraints
    (walking rounds: 1e-5 to 6e-4 where the iterate is about 1e-2 off; 3-7 iterations to 1e-7).
    A candidate equal to one already tried is skipped."""

    stop = {} if deadline is None else {"contraction": DEADLINE_CONTRACTION, "min_iterations": DEADLINE_MIN_NEWTON}

    def newton(w, tf):
        trial = project(shooting, w, tolerance=tolerance, verbose=False, deadline=deadline, **stop)
        print(f"{label}: projecting an iterate at t_f {tf:.4f} s: "
              f"{'converged' if trial.converged else f'failed (max defect {trial.max_defect:.1e})'}", flush=True)
        return trial

    def restoration(w):
        trial = restore_then_project(shooting, w, tolerance=tolerance, iterations=restoration_iterations,
                                     deadline=deadline)
        print(f"{label}: restoring the last iterate: "
              f"{'converged' if trial.converged else f'failed (max defect {trial.max_defect:.1e})'}", flush=True)
        return trial

    tries = []
    for k, w in enumerate([result.last_w] + [c.w for c in result.candidates]):
        tf = shooting.unscale(w)[0]
        if tf <= final_time_limit and not any(np.array_equal(w, t[1]) for t in tries):
            tries.append((k, w, tf))
    restore_last = bool(restoration_iterations) and bool(tries) and tries[0][0] == 0
    restore_from = result.last_w  # Newton's best point from the last iterate, once tried

    def newton_best(trial):
        return trial.w if np.isfinite(trial.worst) else result.last_w

    if deadline is None:  # the last iterate (restored where Newton fails), then each candidate
        for k, w_try, tf in tries:
            trial = newton(w_try, tf)
            if not trial.converged and k == 0 and restore_last:
                trial = restoration(newton_best(trial))
            if trial.converged:
                return trial
        return None
    # under the deadline: Newton from each until one converges, then the last iterate's restoration
    fallback = None
    for n, (k, w_try, tf) in enumerate(tries):
        if n and past(deadline):
            print(f"{label}: projection deadline passed; {len(tries) - n} candidates not tried", flush=True)
            break
        trial = newton(w_try, tf)
        if trial.converged and k == 0:
            return trial
        if k == 0:
            restore_from = newton_best(trial)
        if trial.converged:
            fallback = trial  # a candidate: the last iterate's restoration may still beat it
            break
    if restore_last and not past(deadline):
        trial = restoration(restore_from)
        if trial.converged:
            return trial
    return fallback


@dataclass(frozen=True)
class StageDriver:
    """Solves the problems of ``build`` in stages that shrink t_f (module docstring); every
    transcription rolls out on ``threads`` threads, every projection ends at ``projection_tolerance``."""

    build: ProblemFactory
    max_timestep: float  # s: the largest RK4 step a stage may take (e.g. the MJCF's)
    threads: int = 1
    projection_tolerance: float = 1e-7  # max violation after a Newton projection (physical units)

    def transcribe(self, *, n_nodes: int, substeps: int, final_time_max: float) -> MultipleShooting:
        """The NLP of one member of the family."""
        problem = self.build(n_nodes=n_nodes, substeps=substeps, final_time_max=final_time_max)
        return MultipleShooting(problem, threads=self.threads)

    def start(self, guess: Guess, *, previous_substeps: int | None = None, slow_down: tuple[float, ...] = (1.0,),
              label: str = "start") -> ProjectedStart:
        """Projects ``guess`` (clipped to the bounds) onto the constraints with t_f held, at the
        substeps for dt <= ``max_timestep`` (else ``previous_substeps``); a guess that does not
        project (e.g. a stronger model's optimum) is retried run ``slow_down`` times slower.
        RuntimeError if none projects."""
        n_nodes, worst = len(guess.states), np.inf
        for factor in slow_down:
            tf = guess.final_time * factor
            for substeps in dict.fromkeys(s for s in (substeps_for(tf, n_nodes, self.max_timestep),
                                                      previous_substeps) if s):
                shooting = self.transcribe(n_nodes=n_nodes, substeps=substeps, final_time_max=tf)
                first = project(shooting, self._scaled_start(shooting, guess, factor),
                                tolerance=self.projection_tolerance, verbose=False)
                if first.converged:
                    if factor != 1.0:
                        print(f"{label}: start projected run {factor:g} x slower (t_f {tf:.4f} s)", flush=True)
                    return ProjectedStart(shooting, substeps, first)
                worst = min(worst, first.max_defect)
                shooting.close()
        raise RuntimeError(f"{label}: its start does not project onto the constraints (max defect {worst:.2e}), "
                           f"also run up to {max(slow_down):g} x slower")

    @staticmethod
    def _scaled_start(shooting: MultipleShooting, guess: Guess, factor: float) -> np.ndarray:
        """Scaled variables of ``guess`` run ``factor`` times slower, clipped to the bounds."""
        p = shooting.problem
        states = time_scaled(guess.states, factor, p) if factor != 1.0 else guess.states
        controls = np.clip(guess.controls, p.control_lower, p.control_upper)
        z = shooting.pack(guess.final_time * factor, np.clip(states, p.state_lower, p.state_upper), controls)
        return shooting.scale(z)

    def solve(self, guess: Guess, settings: StageSettings = StageSettings(), *, out: Path,
              resume: bool = False) -> StagedSolution:
        """Stages from ``guess`` (or, with ``resume``, from ``out``'s last finished stage) until
        IPOPT converges, t_f stalls or the budget is spent; the last stage's feasible result."""
        out, clock = Path(out), time.perf_counter()
        stages, guess = self._resumed(out, guess) if resume else ([], guess)
        done, resumed = sum(st["iterations"] for st in stages), len(stages)
        if stages and done >= settings.options.max_iterations:
            return self._budget_spent(guess, stages, done)
        k = stages[-1]["stage"] + 1 if stages else 0
        iterations = settings.stage_iterations or settings.options.max_iterations
        previous = stages[-1]["substeps"] if stages else None
        while True:
            first = self.start(guess, previous_substeps=previous, slow_down=settings.slow_down if k == 0 else (1.0,),
                               label=f"stage {k}")
            previous = first.substeps
            limit = min(iterations, settings.options.max_iterations - done)
            remaining = max(settings.max_wall_time - (time.perf_counter() - clock), settings.min_stage_wall_time)
            info, end, result = self._stage(k, first, settings, limit=limit, remaining=remaining,
                                            folder=stage_dir(out, k))
            done += result.iterations
            stages.append(info)
            print(f"stage {k} done: {result.status}, projected {info['projected']} ({info['method']}), "
                  f"t_f {info['start_final_time']:.4f} -> {info['final_time']:.4f} s, {done} iterations, "
                  f"{time.perf_counter() - clock:.0f} s", flush=True)
            out_of_budget = (done >= settings.options.max_iterations
                             or time.perf_counter() - clock >= settings.max_wall_time)
            if self._finished(info, result, settings, iterations) or out_of_budget:
                return StagedSolution(first.shooting, end.w, stages, result, resumed)
            iterations = iterations if info["projected"] else max(settings.min_stage_iterations, iterations // 2)
            guess = Guess(*first.shooting.unpack(first.shooting.unscale(end.w)))
            first.shooting.close()
            k += 1

    @staticmethod
    def _resumed(out: Path, guess: Guess) -> tuple[list[dict], Guess]:
        """The finished stages in ``out`` and the guess to go on from (``guess`` if none)."""
        stages, end = load_stages(out)
        if end is None:
            return [], guess
        print(f"resuming after stage {stages[-1]['stage']}: t_f {end.final_time:.4f} s, "
              f"{sum(st['iterations'] for st in stages)} iterations done", flush=True)
        return stages, end

    def _budget_spent(self, end: Guess, stages: list[dict], done: int) -> StagedSolution:
        """Nothing left to solve (e.g. a resume to add a multi-start): the last stage's result."""
        last = stages[-1]
        shooting = self.transcribe(n_nodes=len(end.states), substeps=last["substeps"],
                                   final_time_max=last["start_final_time"])
        print(f"iteration budget spent ({done}): keeping stage {len(stages) - 1}'s t_f {end.final_time:.4f} s",
              flush=True)
        return StagedSolution(shooting, shooting.check_guess(end), stages, None, len(stages))

    def _stage(self, k: int, first: ProjectedStart, settings: StageSettings, *, limit: int, remaining: float,
               folder: Path) -> tuple[dict, Projection, SolveResult]:
        """One stage from its projected start: IPOPT for ``limit`` iterations (and at most
        ``remaining`` seconds), then its projected end; writes ``folder``."""
        shooting, n_nodes = first.shooting, first.shooting.n
        folder.mkdir(parents=True, exist_ok=True)
        tf_start, st0, u0 = shooting.unpack(shooting.unscale(first.projection.w))
        print(f"stage {k}: t_f {tf_start:.4f} s, {first.substeps} substeps "
              f"(dt {tf_start / ((n_nodes - 1) * first.substeps) * 1e3:.3f} ms), {limit} IPOPT iterations",
              flush=True)
        stage_start = time.perf_counter()
        options = replace(settings.options, max_iterations=max(limit, 1),
                          max_wall_time=float(min(settings.options.max_wall_time, remaining)))
        result = solve(shooting, Guess(tf_start, st0, u0), options, out_dir=folder)
        end, method = self._stage_end(shooting, result, Guess(tf_start, st0, u0), settings, label=f"stage {k}")
        projected = end is not None
        end = end if projected else first.projection
        tf, states, controls = shooting.unpack(shooting.unscale(end.w))
        info = {"stage": k, "start_final_time": tf_start, "substeps": first.substeps, "iterations": result.iterations,
                "ipopt_final_time": float(shooting.unscale(result.last_w)[0]),
                "ipopt_max_defect": float(np.max(np.abs(shooting.defects(result.last_w)))),
                "status": result.status, "ipopt_converged": result.success, "projected": projected, "method": method,
                "final_time": tf, "max_defect": end.max_defect, "wall_time": result.wall_time,
                "stage_wall_time": time.perf_counter() - stage_start}
        save_stage(folder, Guess(tf, states, controls), info)
        return info, end, result

    def _stage_end(self, shooting: MultipleShooting, result: SolveResult, start: Guess, settings: StageSettings, *,
                   label: str) -> tuple[Projection | None, str]:
        """IPOPT's end projected with t_f held ("ipopt"), else the start run ``shrink`` times
        faster ("shrink": IPOPT ran beyond the linearisation or made no progress); None if neither."""
        end = project_result(shooting, result, tolerance=self.projection_tolerance,
                             final_time_limit=(1 - settings.stall) * start.final_time, label=label)
        if end is not None:
            return end, "ipopt"
        faster = shooting.pack(settings.shrink * start.final_time,
                               time_scaled(start.states, settings.shrink, shooting.problem), start.controls)
        shrunk = project(shooting, shooting.scale(faster), tolerance=self.projection_tolerance, verbose=False)
        return (shrunk, "shrink") if shrunk.converged else (None, "ipopt")

    @staticmethod
    def _finished(info: dict, result: SolveResult, settings: StageSettings, iterations: int) -> bool:
        """Whether a stage ends the solve: IPOPT converged and projected, or t_f stalled."""
        projected = info["projected"]
        if result.success and projected:
            return True
        if projected:
            return info["final_time"] > (1 - settings.stall) * info["start_final_time"]
        return iterations <= settings.min_stage_iterations

    def verify(self, solution: dict, *, max_timestep: float | None = None, substeps=None,
               max_iterations: int = 20) -> Verification:
        """Is the solution's t_f feasible for finer dynamics?  Newton-projects it, t_f held, onto
        RK4 at <= ``max_timestep`` in every interval, or at the given ``substeps`` (one count or
        one per interval; a coarse step may leave stiff contact unresolved, so an optimum could
        exploit integration error).  Where Newton stalls short of the tolerance (its halved steps
        no longer cut the largest violation: walking's activation (1,0,0) end stopped at 1.6e-7
        against 1e-7), Levenberg-Marquardt goes on from its best point (``restore_then_project``, at
        most ``max_iterations`` each); ``restored`` says so, and ``max_state_change`` is how far
        the feasible node states lie from the solution's [physical units]."""
        if (max_timestep is None) == (substeps is None):
            raise ValueError("verify needs exactly one of max_timestep and substeps")
        guess = solution_guess(solution)
        tf, n = guess.final_time, len(guess.states)
        substeps = substeps_for(tf, n, max_timestep) if substeps is None else substeps
        shooting = self.transcribe(n_nodes=n, substeps=substeps, final_time_max=tf)
        start = time.perf_counter()
        try:
            w = shooting.check_guess(guess)
            initial = float(np.max(np.abs(shooting.defects(w))))
            result = project(shooting, w, tolerance=self.projection_tolerance, max_iterations=max_iterations,
                             verbose=False)
            restored = not result.converged and np.isfinite(result.max_defect)
            if restored:
                newton = result
                result = restore_then_project(shooting, newton.w, tolerance=self.projection_tolerance,
                                              iterations=max_iterations, verbose=False)
                result = replace(result, iterations=newton.iterations + result.iterations)
            change = np.max(np.abs(shooting.unpack(shooting.unscale(result.w))[1] - guess.states))
        finally:
            shooting.close()
        print(f"verification at {shooting.timestep(tf) * 1e3:.3f} ms: defect {initial:.2e} -> {result.max_defect:.2e}"
              f"{' (Newton, then Levenberg-Marquardt)' if restored else ''} "
              f"({'feasible' if result.converged else 'not feasible'}, t_f {tf:.4f} s held)", flush=True)
        report = {"timestep": shooting.timestep(tf), "substeps": substeps, "initial_max_defect": initial,
                  "converged": bool(result.converged), "max_defect": float(result.max_defect),
                  "iterations": int(result.iterations), "restored": bool(restored),
                  "max_state_change": float(change), "wall_time": time.perf_counter() - start}
        return Verification(report, solution_arrays(shooting, result.w) if result.converged else None)
