"""Where one feasible-SLP iteration of the muscle sprint spends its time.

Builds the sprint problem at a step (a solution.npz in the common format, e.g. a sprint stage's
end) on RK4 steps re-derived from it, as each ``--sprint-rounds`` round does, and times the parts
of one ``optimizers.fslp`` iteration there: the defect Jacobian (1 + nx + nu rollouts of every
interval), the objective's and node constraints' linearisation, the LP, and the projection of its
step (chord steps on the LP's Jacobian, then Newton).  Each is printed as a ratio to one rollout
of the step, timed in the same process (these machines are noisy), and the LP's predicted and the
projected step's actual speed gain are printed with them.  ``--solved-steps`` keeps the RK4 steps
the solution was solved on: where a round ended with every projection failing, does a fresh
derivation of the steps let the same step project?

    python benchmarks/fslp_iteration.py results/max-speed-jog-s28-fslp-resumed2/solution.npz \\
        --bounds-from results/max-speed-jog-s26/run/solution.npz
"""
from __future__ import annotations

import argparse
import time

from gait_envs.io import read_solution
from gait_envs.optimizers import MultipleShooting, solution_guess, solution_substeps
from gait_envs.optimizers.feasibility import project
from gait_envs.optimizers.fslp import CONTRACTION, FSLPOptions, _Linearisation, step_lp
from gait_envs.studies import max_speed


def timed(fun, *args, **kwargs):
    start = time.perf_counter()
    value = fun(*args, **kwargs)
    return value, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="the step (solution.npz format)")
    parser.add_argument("--bounds-from", default=None,
                        help="the run whose step length and t_f bound the sprint (default: the step itself)")
    parser.add_argument("--radius", type=float, default=8e-3, help="the LP's trust radius (scaled variables)")
    parser.add_argument("--solved-steps", action="store_true",
                        help="the RK4 steps the solution was solved on (its timestep array), not re-derived ones")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    sol = read_solution(args.solution)
    bounds = sol if args.bounds_from is None else read_solution(args.bounds_from)
    model = max_speed.sprint_model()
    guess = solution_guess(sol)
    n_nodes = len(sol["t"])
    substeps = solution_substeps(sol) if args.solved_steps else max_speed.stable_substeps(model, guess, n_nodes)
    which = "solved" if args.solved_steps else "re-derived"
    problem = max_speed.sprint_problem(model, n_nodes=n_nodes, substeps=substeps,
                                       step_length=float(bounds["qpos"][-1, 0] - bounds["qpos"][0, 0]),
                                       final_time_bounds=(max_speed.SPRINT_FINAL_TIME[0], float(bounds["t"][-1])))
    shooting = MultipleShooting(problem, threads=args.threads)
    options = FSLPOptions(tolerance=max_speed.PROJECTION_TOLERANCE)
    try:
        ratio = max_speed.stability_ratio(shooting, shooting.check_guess(guess))
        start = project(shooting, shooting.check_guess(max_speed.interior(problem, guess)),
                        tolerance=options.tolerance, max_iterations=6, verbose=False)
        if not start.converged:
            raise SystemExit(f"{args.solution} does not project onto its {which} RK4 steps "
                             f"(max violation {start.worst:.2e})")
        w = start.w
        lin = _Linearisation(shooting)
        nudged = w.copy()
        nudged[0] += 1e-12  # past the defect cache
        _, rollout = timed(shooting.defects, nudged)
        (f, g, e, je), linearise = timed(lin, w)
        jac, jacobian = timed(shooting.jacobian_matrix, w)
        lower, upper = shooting.scaled_lower - w, shooting.scaled_upper - w
        d, lp = timed(step_lp, g, shooting.defects(w), jac, e, je, lin.lower, lin.upper, lower, upper,
                      upper > lower, args.radius)
        if d is None:
            raise SystemExit(f"HiGHS found no step at radius {args.radius:g}")
        chord, chord_time = timed(project, shooting, w + d, tolerance=options.tolerance,
                                  max_iterations=options.chord_iterations, verbose=False, chord=jac,
                                  contraction=CONTRACTION)
        newton, newton_time = chord, 0.0
        if not chord.converged:
            newton, newton_time = timed(project, shooting, chord.w, tolerance=options.tolerance,
                                        max_iterations=options.newton_iterations, verbose=False,
                                        contraction=CONTRACTION, min_iterations=1)
    finally:
        shooting.close()
    parts = {"jacobian": jacobian, "linearisation": linearise, "lp": lp, "chord_projection": chord_time,
             "newton_projection": newton_time}
    print(f"{args.solution}: {n_nodes} nodes, {int(substeps.sum())} RK4 steps per rollout "
          f"({which}), max stability ratio {ratio:.2f}, "
          f"one rollout {rollout:.3f} s")
    for name, seconds in parts.items():
        print(f"  {name:18s} {seconds:8.2f} s  = {seconds / rollout:7.1f} rollouts")
    print(f"  chord steps {chord.iterations} ({'converged' if chord.converged else 'not converged'}), "
          f"Newton steps {newton.iterations if newton is not chord else 0} "
          f"({'converged' if newton.converged else 'not converged'})")
    gain = -(lin.objective(newton.w) - f) if newton.converged else float("nan")
    print(f"  radius {args.radius:g}: predicted +{-float(g @ d):.4f} m/s, projected +{gain:.4f} m/s; "
          f"iteration {sum(parts.values()):.1f} s")


if __name__ == "__main__":
    main()
