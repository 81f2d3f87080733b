"""How far IPOPT gets on a walking problem in a few iterations, per Hessian approximation.

From a feasible walking step (``SOLUTION``, e.g. ``results/walking/start/solution.npz``) clipped
inside its bounds (``max_speed.interior``), IPOPT runs ``--iterations`` iterations of the
activation-effort problem (weights ``--weights``) at the step's own nodes and RK4 step, with the
max-speed stages' settings, ``--hessian`` (the per-interval block BFGS or IPOPT's limited-memory
one) and ``--infeasibility-limit`` (IPOPT's theta_max_fact).  Then its candidates are Newton-projected onto the constraints; it prints the projected
end's objective, max defect and t_f (a Hessian that lowers the objective only by leaving the
constraints shows up here).

    python benchmarks/walking_solver.py results/walking/start/solution.npz --hessian limited-memory --iterations 15
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace

import casadi as ca

from gait_envs.io import read_solution
from gait_envs.optimizers import MultipleShooting, project_result, solution_guess, solution_substeps, solve
from gait_envs.studies import max_speed, walking


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="a feasible walking step's solution.npz")
    parser.add_argument("--hessian", choices=("block-bfgs", "limited-memory"), default="limited-memory")
    parser.add_argument("--iterations", type=int, default=15)
    parser.add_argument("--effort", choices=walking.EFFORTS, default="activation")
    parser.add_argument("--weights", default="1,0,0")
    parser.add_argument("--infeasibility-limit", type=float, default=max_speed.SOLVER.infeasibility_limit,
                        help="IPOPT's theta_max_fact: the filter's largest violation x max(1, initial violation)")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    sol = read_solution(args.solution)
    guess = solution_guess(sol)
    substeps = solution_substeps(sol)
    problem, _ = walking.declare(walking.walking_model(), n_nodes=len(guess.states), substeps=substeps,
                                 step_length=float(guess.states[-1, 0] - guess.states[0, 0]), effort=args.effort,
                                 weights=walking.parse_weights(args.weights))
    shooting = MultipleShooting(problem, threads=args.threads)
    sym = ca.MX.sym("w", shooting.n_var)
    objective = ca.Function("objective", [sym], [shooting.objective(sym)])
    start = max_speed.interior(problem, guess)
    print(f"start objective {float(objective(shooting.check_guess(start))):.4f}")
    clock = time.perf_counter()
    options = replace(max_speed.SOLVER, hessian=args.hessian, infeasibility_limit=args.infeasibility_limit,
                      max_iterations=args.iterations)
    result = solve(shooting, start, options)
    end = project_result(shooting, result, tolerance=max_speed.PROJECTION_TOLERANCE, label=args.hessian)
    wall = time.perf_counter() - clock
    if end is None:
        print(f"{args.hessian}: {result.iterations} iterations, {wall:.0f} s; no candidate projects onto the constraints")
    else:
        print(f"{args.hessian}: {result.iterations} iterations, {wall:.0f} s; projected objective "
              f"{float(objective(end.w)):.4f}, max defect {end.max_defect:.1e}, "
              f"t_f {shooting.unpack(shooting.unscale(end.w))[0]:.4f} s")
    shooting.close()


if __name__ == "__main__":
    main()
