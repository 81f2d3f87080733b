"""What the projection's active set of bounds does on a walking step.

Perturbs the nodes of ``SOLUTION`` (a walking step's solution.npz, at its own nodes and RK4 step) by
seeded uniform noise of ``--noise`` (scaled units), clipped to the bounds, so that the activations and
excitations near their 0.01 floor land on it, and projects the result back onto the defects and node
constraints (t_f held) twice in this process: with every variable on a bound held there (the plain
Newton step, ``release_bounds=False``) and with the active set that frees those the step moves inwards
(``optimizers.feasibility.project``'s default).  Prints each one's iterations, largest violation and
time, and the ratios.

    python benchmarks/projection_bounds.py results/walking-s39-mechanical-rounds/solution.npz
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from gait_envs.io import read_solution
from gait_envs.optimizers import MultipleShooting, solution_guess, solution_substeps
from gait_envs.optimizers.feasibility import project
from gait_envs.studies import walking


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="a walking step's solution.npz")
    parser.add_argument("--noise", type=float, default=1e-3, help="largest perturbation of a variable (scaled units)")
    parser.add_argument("--iterations", type=int, default=10, help="Newton iterations of each projection")
    parser.add_argument("--tolerance", type=float, default=1e-9, help="largest violation aimed at (physical units)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2, help="rollout threads of the defect Jacobian")
    args = parser.parse_args()
    if not args.noise > 0.0:
        parser.error(f"--noise must be > 0, got {args.noise!r}")
    sol = read_solution(args.solution)
    guess = solution_guess(sol)
    step_length = float(guess.states[-1, 0] - guess.states[0, 0])
    problem, _ = walking.declare(walking.walking_model(), n_nodes=len(guess.states), substeps=solution_substeps(sol),
                                 step_length=step_length, effort="activation", weights=(1, 0, 0))
    shooting = MultipleShooting(problem, threads=args.threads)
    w = shooting.check_guess(guess, tolerance=1e-6)
    rng = np.random.default_rng(args.seed)
    noisy = np.clip(w + args.noise * rng.uniform(-1.0, 1.0, w.shape), shooting.scaled_lower, shooting.scaled_upper)
    noisy[0] = w[0]  # t_f held
    on_bound = (noisy <= shooting.scaled_lower) | (noisy >= shooting.scaled_upper)
    print(f"{args.solution}: {shooting.n_var} variables, {np.count_nonzero(on_bound)} on a bound after noise "
          f"{args.noise:g}; largest defect {np.max(np.abs(shooting.defects(noisy))):.3e}", flush=True)
    rows = {}
    for release in (False, True):
        start = time.perf_counter()
        result = project(shooting, noisy, tolerance=args.tolerance, max_iterations=args.iterations, verbose=False,
                         release_bounds=release)
        elapsed = time.perf_counter() - start
        moved = int(np.count_nonzero(on_bound & (result.w != noisy)))
        rows[release] = (result, elapsed)
        print(f"{'active set' if release else 'bounds held':>11}: {result.iterations:2d} iterations, largest violation "
              f"{result.worst:.3e}, converged {result.converged}, {moved} variables moved off a bound, {elapsed:.1f} s",
              flush=True)
    (held, t_held), (freed, t_freed) = rows[False], rows[True]
    print(f"ratios active set / bounds held: violation {freed.worst / max(held.worst, 1e-300):.3g}, "
          f"iterations {freed.iterations / max(held.iterations, 1):.3g}, time {t_freed / t_held:.3g}", flush=True)


if __name__ == "__main__":
    main()
