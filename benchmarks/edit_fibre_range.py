"""Where a sensitivity edit puts the start's fibres against Appendix B's fibre-length bounds.

A case starts from the nominal's step on the edited model.  At each node this keeps the nominal's
tendon length (l_MT - l_CE, the tendon carrying the same force at the same stretch) and reads the
fibre length that the edited model's musculotendon length then leaves, l_CE' = l_MT'(q) - l_SEE,
over the edited optimal fibre length.  Per case and plantarflexor it prints that range of
l_CE' / l_opt' and the nodes below or above ``musculo_step.FIBRE_BOUNDS`` (0.25, 1.35): where a
start needs fibres outside them at the nominal's kinematics, the restoration must change the
step's motion, not only its muscle states.  ``--solved-on CASE``: the step is that case's optimum
(e.g. a --start-from continuation's start), so the edit is read against that case's model.
``--residual``: also each case's restoration residual (continuity defects and node constraints, max and
2-norm) on the edited problem at the start as it is and at ``sensitivity.tendon_kept_start``'s start
(--fibre-start nominal and tendon), at the step's own RK4 steps.

    python benchmarks/edit_fibre_range.py results/max-speed-jog-s32-round6/solution.npz \
        [--cases l_opt_-2sd,l_opt_-1sd] [--solved-on l_opt_-1sd] [--residual]
"""
from __future__ import annotations

import argparse

import numpy as np

from gait_envs.io import read_solution
from gait_envs.optimizers import MultipleShooting, feasibility, solution_guess, solution_substeps, sweep
from gait_envs.studies import max_speed, sensitivity
from gait_envs.studies.musculo_step import FIBRE_BOUNDS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="the nominal step (a max-speed solution.npz)")
    parser.add_argument("--cases", default=None, help="plantarflexor cases, comma-separated (default: all)")
    parser.add_argument("--solved-on", default=None, metavar="CASE",
                        help="the plantarflexor case whose model the step was solved on (default: the unedited one)")
    parser.add_argument("--residual", action="store_true",
                        help="also the restoration residual at both --fibre-start starts")
    args = parser.parse_args()
    sol = read_solution(args.solution)
    todo = sensitivity.cases("plantarflexor")
    chosen = set(sweep.pick_names(args.cases, [case.name for case in todo]))
    by_name = {case.name: case for case in todo}
    if args.solved_on is not None and args.solved_on not in by_name:
        parser.error(f"--solved-on {args.solved_on!r}: not a plantarflexor case ({', '.join(by_name)})")
    solved_on = by_name.get(args.solved_on)
    model = sensitivity.edited_model(solved_on.params["edit"] if solved_on else None)
    low, high = FIBRE_BOUNDS
    print(f"l_CE'/l_opt' at the start's {len(sol['t'])} nodes (the nominal's tendon lengths kept); bounds {low}-{high}")
    for case in (case for case in todo if case.name in chosen):
        edited = sensitivity.edited_model(case.params["edit"])
        muscles = tuple(case.params["edit"]["muscles"])
        for name, values in sensitivity.start_fibre_lengths(model, edited, sol, muscles).items():
            print(f"{case.name:24s} {name:6s} {values.min():6.3f} .. {values.max():6.3f}   "
                  f"below {low}: {int(np.sum(values < low)):2d}   above {high}: {int(np.sum(values > high)):2d}")
        if args.residual:
            print(f"{case.name:24s} restoration residual at the start: " + "; ".join(
                f"{label} max {r_max:.3e}, 2-norm {r_norm:.3e}"
                for label, (r_max, r_norm) in start_residuals(model, edited, sol).items()))


def start_residuals(model, edited, sol: dict) -> dict[str, tuple[float, float]]:
    """{fibre start: (max, 2-norm)} of ``feasibility.restoration_residual`` on ``edited``'s sprint problem
    at ``sol``'s nodes and RK4 steps, from ``sol`` as it is and from its tendon-kept start."""
    problem = max_speed.sprint_problem(edited, n_nodes=len(sol["t"]), substeps=solution_substeps(sol),
                                       step_length=float(sol["qpos"][-1, 0] - sol["qpos"][0, 0]))
    shooting = MultipleShooting(problem, threads=1)
    out = {}
    try:
        start = solution_guess(sol)
        for label, guess in (("nominal", start), ("tendon", sensitivity.tendon_kept_start(model, edited, start))):
            w = shooting.scale(shooting.pack(guess.final_time, guess.states, guess.controls))
            residual, *_, clipped = feasibility.restoration_residual(shooting, w)
            r = residual(clipped)  # w clipped to the bounds, where the restoration starts
            out[label] = (float(np.max(np.abs(r))), float(np.linalg.norm(r)))
    finally:
        shooting.close()
    return out


if __name__ == "__main__":
    main()
