"""How far the sprint's speed-continuation step can trust its linearisation.

From a feasible max-speed step (``SOLUTION``, e.g. ``results/max-speed/sprint/solution.npz``) the
sprint problem gets a ``MeanVelocity`` bound ``--increment`` m/s above the step's speed, t_f free,
at the step's own RK4 step, as ``max_speed.speed_continuation`` builds it.  Along the
Levenberg-Marquardt step of ``optimizers.feasibility.restore`` (damping ``--damping``) it prints, at
shares 1, 0.1 and 0.01 of the step, the 2-norm of the residual, that of its linearisation and the
largest gap between them.  A gap that shrinks with the square of the share is curvature; one that
does not shrink is finite-difference noise; one that shrinks linearly is a kink.  Then the intervals
and states where the gap at share 0.1 is largest.

    python benchmarks/continuation_curvature.py results/max-speed/sprint/solution.npz [--increment 0.1]
"""
from __future__ import annotations

import argparse

import numpy as np
import scipy.sparse as sp

from gait_envs.io import read_solution
from gait_envs.optimizers import MeanVelocity, MultipleShooting, solution_guess, solution_substeps
from gait_envs.optimizers.feasibility import _bounded_step, _setup
from gait_envs.studies import max_speed

RUN = "results/max-speed/run/solution.npz"  # its step length bounds x, its t_f bounds t_f (as the study)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution")
    parser.add_argument("--run", default=RUN, help=f"the run stage's solution.npz ({RUN})")
    parser.add_argument("--increment", type=float, default=0.1, help="m/s above the step's speed")
    parser.add_argument("--damping", type=float, default=1e-6, help="Levenberg-Marquardt damping (scaled units)")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    model = max_speed.sprint_model()
    sol, run = read_solution(args.solution), read_solution(args.run)
    guess = solution_guess(sol)
    n = len(guess.states)
    substeps = solution_substeps(sol)
    speed = (guess.states[-1, 0] - guess.states[0, 0]) / guess.final_time
    problem = max_speed.sprint_problem(model, n_nodes=n, substeps=substeps,
                                       step_length=float(run["qpos"][-1, 0] - run["qpos"][0, 0]),
                                       final_time_bounds=(max_speed.SPRINT_FINAL_TIME[0], float(run["t"][-1])))
    problem.add_constraint("average speed [m/s]", MeanVelocity(), lower=speed + args.increment)
    shooting = MultipleShooting(problem, threads=args.threads)
    w = shooting.check_guess(max_speed.interior(problem, guess))
    node_fun, lower, upper, lo, hi, movable, w = _setup(shooting, w, None, False)

    def residual(v):
        e = np.asarray(node_fun(v)[0]).ravel()
        return np.concatenate([shooting.defects(v), e - np.clip(e, lower, upper)])

    r = residual(w)
    jac = sp.vstack([shooting.jacobian_matrix(w), sp.csc_matrix(node_fun(w)[1].sparse())]).tocsc()
    step = _bounded_step(jac, r, w, lo, hi, movable, args.damping)
    print(f"{speed:.4f} m/s + {args.increment:g}, RK4 {sol['timestep'][0] * 1e3:.4f} ms, t_f free; "
          f"2-norm at the start {np.linalg.norm(r):.3e}")
    gaps = {}
    for share in (1.0, 0.1, 0.01):
        trial = np.clip(w + share * step, lo, hi)
        actual, linear = residual(trial), r + jac @ (trial - w)
        gaps[share] = actual - linear
        print(f"share {share:5.2f}: |step| max {np.abs(trial - w).max():.2e}, 2-norm {np.linalg.norm(actual):.3e} "
              f"(linearisation {np.linalg.norm(linear):.3e}), largest gap {np.abs(gaps[share]).max():.2e}")
    print(f"gap ratio share 0.1 / 0.01: {np.abs(gaps[0.1]).max() / np.abs(gaps[0.01]).max():.1f} "
          f"(100: curvature, 10: a kink, 1: noise)")
    defect_gap = np.abs(gaps[0.1][:shooting.n_defect]).reshape(shooting.m, shooting.nx)
    for flat in np.argsort(-defect_gap.ravel())[:6]:
        j, k = divmod(int(flat), shooting.nx)
        print(f"  interval {j:2d} {problem.layout.state_names[k]:16s} gap {defect_gap[j, k]:.2e}")
    shooting.close()


if __name__ == "__main__":
    main()
