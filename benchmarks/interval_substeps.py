"""What per-interval RK4 steps save on a muscle step's defect Jacobian, and what they change.

On a heel-and-ball step (``SOLUTION``, e.g. ``results/max-speed/solution.npz``) or a walking step
(``--contact walk``), ``max_speed.stable_substeps`` gives each interval its own RK4 step count.
This times, in this process and at the same point, the defect Jacobian (the 1 + nx + nu
finite-difference rollouts an iteration needs) with those counts and with the largest of them in
every interval (one step for all, what a stage took before), and the defects alone (one rollout
of every interval), and prints the ratios of the wall times and of the RK4 steps.  It also prints the step's largest continuity defect under each
(the solution's own discretisation differs from both), and the largest h|lambda| over RK4's limit.

    python benchmarks/interval_substeps.py results/max-speed/solution.npz [--threads 2] [--repeat 2]
    python benchmarks/interval_substeps.py results/walking/runs/activation_100/solution.npz --contact walk
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from gait_envs.io import read_solution
from gait_envs.models import load_model
from gait_envs.models.musculo import MUSCULO_BIPED, set_contact_points
from gait_envs.optimizers import MultipleShooting, solution_guess
from gait_envs.studies import max_speed
from gait_envs.studies.musculo_step import step_problem


def best_time(shooting: MultipleShooting, w: np.ndarray, what: str, repeat: int) -> float:
    """Best wall time [s] of ``repeat`` evaluations at ``w``, each with the cache cleared:
    ``what`` "jacobian" (the defect Jacobian) or "defects" (one rollout of every interval;
    per-interval counts split it into one small batch per count)."""
    best = np.inf
    for _ in range(repeat):
        shooting._jac_key = shooting._cache_key = None
        start = time.perf_counter()
        getattr(shooting, what)(w)
        best = min(best, time.perf_counter() - start)
    return best


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="a muscle step's solution.npz")
    parser.add_argument("--contact", choices=("sprint", "walk"), default="sprint", help="foot contact points")
    parser.add_argument("--threads", type=int, default=2, help="rollout threads")
    parser.add_argument("--repeat", type=int, default=2, help="Jacobians timed per variant (the best is kept)")
    args = parser.parse_args(argv)
    model = load_model(MUSCULO_BIPED)
    set_contact_points(model, args.contact)
    sol = read_solution(args.solution)
    guess = solution_guess(sol)
    n, step_length = len(guess.states), float(guess.states[-1, 0] - guess.states[0, 0])
    per_interval = max_speed.stable_substeps(model, guess, n)
    rows = []
    for name, substeps in (("one step for all", int(per_interval.max())), ("per interval", per_interval)):
        problem = step_problem(model, n_nodes=n, substeps=substeps, step_length=step_length,
                               final_time_bounds=(guess.final_time, guess.final_time))
        shooting = MultipleShooting(problem, threads=args.threads)
        w = shooting.scale(shooting.pack(guess.final_time, guess.states, guess.controls))
        seconds = best_time(shooting, w, "jacobian", args.repeat)
        simulate = best_time(shooting, w, "defects", 3 * args.repeat)
        record = max_speed.step_record(shooting, guess)
        rows.append((name, int(problem.interval_substeps.sum()), seconds, simulate,
                     float(np.max(np.abs(shooting.defects(w)))), record["rk4_stability_ratio"]))
        shooting.close()
    print(f"{args.solution}: {n} nodes, t_f {guess.final_time:.4f} s, substeps {per_interval.min()}-"
          f"{per_interval.max()} per interval")
    print(f"{'variant':<18} {'RK4 steps':>9} {'Jacobian [s]':>12} {'defects [s]':>11} {'max defect':>10} "
          f"{'h|lambda|/limit':>15}")
    for name, steps, seconds, simulate, defect, ratio in rows:
        print(f"{name:<18} {steps:>9} {seconds:>12.2f} {simulate:>11.3f} {defect:>10.2e} {ratio:>15.2f}")
    print(f"per interval / one step for all: RK4 steps {rows[1][1] / rows[0][1]:.3f}, "
          f"Jacobian wall time {rows[1][2] / rows[0][2]:.3f}, defects wall time {rows[1][3] / rows[0][3]:.3f}")


if __name__ == "__main__":
    main()
