"""Whether bounds hold a stalled run-continuation step: its Gauss-Newton step with and without them.

A Levenberg-Marquardt restoration (``optimizers.feasibility.restore``) that creeps can be stuck
in two ways: the linearisation fails (its damping rises), or the variables it may move cannot
close the residual within their bounds.  For the last step written in ``RUN_FOLDER``'s
continuation (``continuation.npz``, ``continuation.json``; the walk it started from, e.g. the
contact stage's solution, is ``WALK``) this rebuilds that step's problem (its speed and step time
from the log, its RK4 steps from the end itself, its bounds widened as ``max_speed.periodic_run``
widens them) and prints, at the end:

- the residual (continuity defects, node and periodicity constraints): max and 2-norm;
- the 2-norm that the restoration's own bounded step predicts (``_bounded_step``, then clipped to
  the bounds), at several dampings;
- the 2-norm that the minimum-norm step over every movable variable predicts, bounds ignored, and
  the variables that this step would carry past their bounds (counted by kind, the largest listed);
- a step within the bounds (each variable that crosses one set on it and held, the others
  recomputed, until none crosses), at two dampings: its predicted 2-norm, and the residual when
  it is taken.

If the step with every variable free closes the residual and the steps within the bounds do not,
the bounds hold the restoration.

    python benchmarks/restoration_bounds.py results/max-speed-contact/contact/solution.npz \
        results/max-speed-contact/run [--threads 2]

``--case OUT/cases/NAME.json`` does the same for a sensitivity case's end (``OUT/cases/NAME/solution.npz``,
its edited model and problem at that end's RK4 steps, the problem's own bounds), e.g. one whose restoration
stalled:

    python benchmarks/restoration_bounds.py --case results/sensitivity-plantarflexor-s35/cases/l_opt_-1sd.json
"""
from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from gait_envs.io import read_json, read_solution
from gait_envs.optimizers import MultipleShooting, feasibility, solution_guess
from gait_envs.studies import max_speed, sensitivity

DAMPINGS = (1e-6, 1e-4, 1e-2)  # scaled units, the range the stalled restorations' damping spans
HELD_DAMPINGS = (1e-6, 1e-4)  # the step within the bounds (undamped, it runs away: |step| ~ 6, 2-norm 0.5)


def case_end(record_path: Path, threads: int):
    """(shooting, scaled w, bounds, header) of a sensitivity case's end: its edited model's problem at the
    end's nodes and RK4 steps, the problem's own bounds."""
    record = read_json(record_path)
    params = record["params"]
    end = read_solution(record_path.with_suffix("") / "solution.npz")  # the sweep's layout: cases/NAME/solution.npz
    shooting = MultipleShooting(sensitivity.case_problem(params, end), threads=threads)
    guess = solution_guess(end)
    w = shooting.scale(shooting.pack(guess.final_time, guess.states, guess.controls))
    return shooting, w, None, f"{record['name']}'s end ({record_path})"


def residual_names(shooting: MultipleShooting) -> list[str]:
    """What each entry of ``restoration_residual`` is: a continuity defect's state and interval, then each
    node, trajectory or periodicity constraint's row."""
    names = shooting.problem.layout.state_names
    defects = [f"defect of {names[k]} in interval {j}" for j in range(shooting.m) for k in range(shooting.nx)]
    return defects + shooting.constraints(ca.MX.sym("w", shooting.n_var))[3]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("walk", type=Path, nargs="?",
                        help="solution.npz the continuation started from (the contact stage)")
    parser.add_argument("run_folder", type=Path, nargs="?",
                        help="a run stage folder with continuation.npz and continuation.json")
    parser.add_argument("--case", type=Path, default=None, help="a sensitivity case's record, OUT/cases/NAME.json")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--show", type=int, default=12, help="variables past their bounds to list")
    args = parser.parse_args()
    if (args.case is None) == (args.walk is None or args.run_folder is None):
        parser.error("give WALK and RUN_FOLDER, or --case RECORD")
    if args.case is not None:
        shooting, w, bounds, header = case_end(args.case, args.threads)
    else:
        shooting, (lo_s, hi_s), end, k, steps = max_speed.written_step(read_solution(args.walk), args.run_folder,
                                                                       threads=args.threads)
        entry = read_json(args.run_folder / "continuation.json")["continuation"][-1]
        bounds = max_speed.scaled_bounds(shooting, (lo_s, hi_s))
        w = shooting.scale(shooting.pack(end.final_time, end.states, end.controls))
        header = (f"step {k} of {steps}: {entry['speed']:.3f} m/s, step {entry['step_time']:.4f} s, bounds widened "
                  f"x{1 - k / steps:.2f}")
    residual, jacobian, lo, hi, movable, w = feasibility.restoration_residual(shooting, w, bounds=bounds)
    r = residual(w)
    jac = jacobian(w, r)
    print(f"{header}; residual max {np.max(np.abs(r)):.3e}, 2-norm {np.linalg.norm(r):.3e}")
    largest = np.argsort(-np.abs(r))[:args.show // 2]
    labels = residual_names(shooting)
    print("largest residual entries: " + ", ".join(f"{labels[i]} {r[i]:+.2e}" for i in largest))
    for damping in DAMPINGS:
        step = feasibility._bounded_step(jac, r, w, lo, hi, movable, damping)
        trial = np.clip(w + step, lo, hi)
        print(f"restoration's bounded step, damping {damping:.0e}: predicted 2-norm "
              f"{np.linalg.norm(r + jac @ (trial - w)):.3e} ({int(np.sum(np.abs(trial - w - step) > 1e-12))} entries "
              f"clipped), |step| {np.linalg.norm(step):.2e}")
    a = jac[:, movable]
    free = np.zeros_like(w)
    free[movable] = -a.T @ spla.spsolve((a @ a.T + 1e-10 * sp.identity(a.shape[0])).tocsc(), r)
    past = np.maximum(lo - (w + free), (w + free) - hi)
    out = np.flatnonzero(past > 0)
    print(f"minimum-norm step, every movable variable free: predicted 2-norm {np.linalg.norm(r + jac @ free):.3e}, "
          f"|step| {np.linalg.norm(free):.2e}; it carries {len(out)} variables past their bounds")

    def kind(i: int) -> str:
        name = shooting.variable_name(i)
        side = "lower" if w[i] + free[i] < lo[i] else "upper"
        return f"{name.split(' at node')[0].split(' in interval')[0]} ({side})"

    floors = [i for i in out if w[i] + free[i] < lo[i] and (shooting.variable_name(i).startswith("control ")
                                                          or "[1] at node" in shooting.variable_name(i))]
    print(f"  {len(floors)} of them excitations or activations carried below their lower bound")
    for label, count in Counter(kind(i) for i in out).most_common(args.show):
        print(f"  {count:3d} x {label}")
    print("largest excursions (scaled units of each variable's range):")
    for i in out[np.argsort(-past[out])][:args.show]:
        physical = shooting.unscale(w + free)[i]
        print(f"  {shooting.variable_name(i):>40s}: {past[i]:.4f} past, to {physical: .4f}")
    # A step within the bounds: each variable that the damped minimum-norm step carries past a bound is
    # set on it and held, and the step recomputed for the others with that share of the residual, until
    # none crosses (an active set).  What it leaves is what the bounds hold at that damping.
    for damping in HELD_DAMPINGS:
        free_now, fixed, delta = movable.copy(), np.zeros_like(movable), np.zeros_like(w)
        for passes in range(1, 31):
            a = jac[:, free_now]
            step = np.zeros_like(w)
            step[free_now] = -a.T @ spla.spsolve((a @ a.T + damping * sp.identity(a.shape[0])).tocsc(),
                                                 r + jac[:, fixed] @ delta[fixed])
            crossing = free_now & ((w + step < lo) | (w + step > hi))
            if not crossing.any():
                break
            delta[crossing] = np.where(w[crossing] + step[crossing] < lo[crossing], lo[crossing],
                                       hi[crossing]) - w[crossing]
            fixed |= crossing
            free_now &= ~crossing
        step[fixed] = delta[fixed]
        trial = np.clip(w + step, lo, hi)
        r_t = residual(trial)
        print(f"step within the bounds, damping {damping:.0e} ({int(fixed.sum())} variables set on a bound, {passes} "
              f"passes): predicted 2-norm {np.linalg.norm(r + jac @ (trial - w)):.3e}, |step| {np.linalg.norm(step):.2e}; "
              f"taken: max {np.max(np.abs(r_t)):.3e}, 2-norm {np.linalg.norm(r_t):.3e}")
    shooting.close()


if __name__ == "__main__":
    main()
