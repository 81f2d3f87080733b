"""What the run continuation's first guess violates, taken apart: the stretch, the contact model, the periodicity.

The walk stage (``SOLUTION``, e.g. ``results/max-speed-walk17/walk/solution.npz``) has no
continuity defects on its own model, the walking model's 11 contact points.  The run
continuation's first step stretches it to a faster, shorter step (``max_speed.continuation_guess``, the
first of ``--steps`` continuation steps) and integrates it on the sprint model (heel and ball), each
interval at its stable RK4 step.  This prints the max and 2-norm of the continuity defects of the
walk step and of the stretched step on each model, the largest defects of each, and the
periodicity violation, so that the part each change brings to the restoration's start is measured
apart.

    python benchmarks/run_start.py results/max-speed-walk17/walk/solution.npz [--steps 3]
"""
from __future__ import annotations

import argparse

import numpy as np

from gait_envs.io import read_solution
from gait_envs.models import load_model
from gait_envs.models.musculo import MUSCULO_BIPED
from gait_envs.optimizers import Guess, MultipleShooting, solution_guess
from gait_envs.studies import max_speed
from gait_envs.studies.musculo_step import periodicity_violation, step_problem


def defects(model, guess: Guess, threads: int) -> tuple[np.ndarray, object]:
    n = len(guess.states)
    problem = step_problem(model, n_nodes=n, substeps=max_speed.stable_substeps(model, guess, n),
                           step_length=float(guess.states[-1, 0] - guess.states[0, 0]),
                           final_time_bounds=(guess.final_time, guess.final_time))
    shooting = MultipleShooting(problem, threads=threads)
    try:
        return shooting.defects(shooting.check_guess(guess)), problem
    finally:
        shooting.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="the max-speed walk stage's solution.npz")
    parser.add_argument("--steps", type=int, default=3,
                        help="continuation steps from the walk to the run (the first one is taken; default 3, the "
                             "chain's until session 17, whose first step the README's numbers are)")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    if args.steps < 1:
        parser.error(f"--steps must be at least 1, got {args.steps}")
    walking, sprint = load_model(MUSCULO_BIPED), max_speed.sprint_model()
    walk = solution_guess(read_solution(args.solution))
    stretched, _, _ = max_speed.continuation_guess(walk, walk, 1.0 / args.steps, n_nodes=len(walk.states),
                                                   nq=walking.nq)
    print(f"walk step {walk.final_time:.4f} s; first continuation step of {args.steps}: {stretched.final_time:.4f} s at "
          f"{(stretched.states[-1, 0] - stretched.states[0, 0]) / stretched.final_time:.3f} m/s")
    for label, guess in (("walk step", walk), ("stretched step", stretched)):
        for model_name, model in (("walking model (11 points)", walking), ("sprint model (heel, ball)", sprint)):
            d, problem = defects(model, guess, args.threads)
            nx, names = problem.layout.nx, problem.layout.state_names
            worst = np.argsort(-np.abs(d))[:4]
            print(f"{label:<15} on the {model_name:<26}: max defect {np.max(np.abs(d)):.3e}, 2-norm "
                  f"{np.linalg.norm(d):.3e}; largest: " + ", ".join(
                      f"interval {i // nx} {names[i % nx]} {d[i]:+.2e}" for i in worst))
        print(f"{label:<15} periodicity violation {periodicity_violation(problem, guess.states):.3e}")


if __name__ == "__main__":
    main()
