"""What eq. 4.3's model read-outs add to an IPOPT iteration of the walking problem.

At a walking step (``SOLUTION``, e.g. ``results/walking/start/solution.npz``, at its own nodes and
RK4 step) it times, in this process, the continuity defects' Jacobian (the finite-difference
rollouts an iteration needs once) and, for each effort with all three terms on (weights 1,1,1), the
objective's gradient and its exact (Gauss-Newton for the read-outs) Hessian, each at a fresh point
so that no node Jacobian is cached.  It prints each as a ratio to the defect Jacobian.

    python benchmarks/walking_objective.py results/walking/start/solution.npz [--threads 2]
"""
from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np

from gait_envs.io import read_solution
from gait_envs.optimizers import MultipleShooting, solution_guess, solution_substeps
from gait_envs.studies import walking
from gait_envs.studies.walking_terms import EFFORTS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="a walking step's solution.npz")
    parser.add_argument("--threads", type=int, default=2, help="rollout threads of the defect Jacobian")
    args = parser.parse_args()
    sol = read_solution(args.solution)
    guess = solution_guess(sol)
    n = len(guess.states)
    substeps = solution_substeps(sol)
    model = walking.walking_model()
    step_length = float(guess.states[-1, 0] - guess.states[0, 0])
    rng = np.random.default_rng(0)
    baseline = None
    for effort in EFFORTS:
        problem, _ = walking.declare(model, n_nodes=n, substeps=substeps, step_length=step_length, effort=effort,
                                     weights=(1, 1, 1))
        shooting = MultipleShooting(problem, threads=args.threads)
        w = shooting.check_guess(guess, tolerance=1e-6)
        if baseline is None:
            start = time.perf_counter()
            shooting.jacobian(w)
            baseline = time.perf_counter() - start
            print(f"defect Jacobian ({n} nodes, {substeps} RK4 steps per interval, {args.threads} threads): "
                  f"{baseline:.2f} s")
        sym = ca.MX.sym("w", shooting.n_var)
        objective = shooting.objective(sym)
        gradient = ca.Function("gradient", [sym], [ca.gradient(objective, sym)])
        hessian = ca.Function("hessian", [sym], [ca.hessian(objective, sym)[0]])
        point = w + 1e-9 * rng.standard_normal(shooting.n_var)  # not a cached node Jacobian
        start = time.perf_counter()
        gradient(point)
        g_time = time.perf_counter() - start
        point = point + 1e-9 * rng.standard_normal(shooting.n_var)
        start = time.perf_counter()
        hessian(point)
        h_time = time.perf_counter() - start
        print(f"{effort:>10} (1,1,1): gradient {g_time:.2f} s = {g_time / baseline:.3f} x, Hessian {h_time:.2f} s = "
              f"{h_time / baseline:.3f} x the defect Jacobian")
        shooting.close()


if __name__ == "__main__":
    main()
