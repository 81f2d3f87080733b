"""Where a run-continuation step's restoration stalls, and whether re-seating the muscle states finishes it.

For the last step written in ``RUN_FOLDER``'s continuation (``continuation.npz``,
``continuation.json``; ``WALK`` is the solution it started from, e.g. the contact stage's), with
its problem rebuilt (``max_speed.written_step``), this prints:

- the largest continuity defects at its end (interval and state) and the largest constraint
  violations (by name), and the largest defect among the muscle states (fibre lengths and
  activations) and among the joint states;
- Newton's steps from the end as it is (``project`` within the step's widened bounds);
- ``max_speed.finish_step``: rounds of the muscle states re-made by integrating each interval from
  the node before (``reseat``; the max defect it leaves), each followed by Newton's steps.

Each Newton step costs one defect Jacobian (about 40 s at 50 nodes on 2 cores).

    python benchmarks/finish_step.py results/max-speed-contact12/contact/solution.npz \\
        results/max-speed-contact12/run [--newton-iterations 6] [--threads 2]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import casadi as ca
import numpy as np

from gait_envs.io import read_solution
from gait_envs.optimizers.feasibility import Projection, project, restoration_residual
from gait_envs.studies import max_speed


def defect_split(shooting, w: np.ndarray, muscles: list[int]) -> str:
    """The largest defect, and the largest among the muscle and among the joint states."""
    d = shooting.defects(w).reshape(shooting.m, -1)
    names = shooting.problem.layout.state_names
    j, k = np.unravel_index(np.argmax(np.abs(d)), d.shape)
    joints = [i for i in range(d.shape[1]) if i not in muscles]
    return (f"max defect {abs(d[j, k]):.3e} ({names[k]}, interval {j}); muscle states {np.max(np.abs(d[:, muscles])):.3e}, "
            f"joint states {np.max(np.abs(d[:, joints])):.3e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("walk", type=Path, help="solution.npz the continuation started from (the contact stage)")
    parser.add_argument("run_folder", type=Path, help="a run stage folder with continuation.npz and continuation.json")
    parser.add_argument("--newton-iterations", type=int, default=max_speed.FINISH_ROUNDS * max_speed.FINISH_NEWTON_MAX,
                        help="Newton steps from the end as it is (default: as many as finish_step may take)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--show", type=int, default=8, help="defects and constraint rows to list")
    args = parser.parse_args()

    shooting, bounds, end, k, steps = max_speed.written_step(read_solution(args.walk), args.run_folder,
                                                             threads=args.threads)
    scaled = max_speed.scaled_bounds(shooting, bounds)
    w = shooting.scale(shooting.pack(end.final_time, end.states, end.controls))
    muscles = max_speed.muscle_state_columns(shooting.problem)
    names = shooting.problem.layout.state_names
    print(f"step {k} of {steps}: {defect_split(shooting, w, muscles)}")
    d = shooting.defects(w).reshape(shooting.m, -1)
    for o in np.argsort(-np.abs(d).ravel())[:args.show]:
        j, s = divmod(int(o), d.shape[1])
        print(f"  defect in interval {j:2d} of {names[s]:>16s}: {d[j, s]: .3e}")
    rows = shooting.constraints(ca.MX.sym("w", shooting.n_var))[3]
    r = restoration_residual(shooting, w, bounds=scaled)[0](w)[shooting.n_defect:]
    for o in np.argsort(-np.abs(r))[:args.show]:
        if r[o] != 0:
            print(f"  constraint {rows[o]}: violated by {r[o]: .3e}")
    plain_start = (float(np.max(np.abs(d))), float(np.max(np.abs(r), initial=0.0)))
    print("Newton from the end:")
    plain = project(shooting, w, tolerance=max_speed.PROJECTION_TOLERANCE, max_iterations=args.newton_iterations,
                    bounds=scaled)
    print(f"  {'converged' if plain.converged else 'not converged'}: max defect {plain.max_defect:.3e}, constraints "
          f"{plain.max_violation:.3e} after {plain.iterations} steps")
    print("finish_step (the muscle states re-seated, then Newton, in rounds):")
    finished, _ = max_speed.finish_step(shooting, Projection(w, plain_start[0], plain_start[1], 0, False), bounds)
    print(f"  {'converged' if finished.converged else 'not converged'}: max defect {finished.max_defect:.3e}, "
          f"constraints {finished.max_violation:.3e} after {finished.iterations} Newton steps")
    shooting.close()


if __name__ == "__main__":
    main()
