"""Is a periodic run feasible for finer dynamics, or only at its own RK4 step?

Projects the run (a solution.npz in the common format: a run stage's end, a jog-stage back-off's)
onto ``max_speed.run_problem`` at its own speed and step time, t_f held, with RK4 at
``max_speed.VERIFY_REFINEMENT`` times its substeps (``max_speed.verify_run``, ``StageDriver.verify``:
Newton steps from the run's nodes). A run whose defects vanish only at its own step could lean on
integration error; one that projects at the finer step with a small first defect does not. Prints the
report and writes it to --out (JSON).

    python benchmarks/verify_run.py results/max-speed-jog-s25/speed_2.85.npz --out results/max-speed-jog-s25/verification.json
"""
from __future__ import annotations

import argparse

from gait_envs.io import read_solution, write_json
from gait_envs.studies import max_speed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="the run (solution.npz format)")
    parser.add_argument("--verify-timestep", type=float, default=None,
                        help=f"RK4 step [s] of every interval (default: {max_speed.VERIFY_REFINEMENT} x the run's substeps)")
    parser.add_argument("--out", default=None, help="JSON file for the report")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    sol = read_solution(args.solution)
    report = max_speed.verify_run(max_speed.sprint_model(), sol, threads=args.threads,
                                  verify_timestep=args.verify_timestep).report
    report = {"solution": args.solution, "speed": float(sol["qpos"][-1, 0] - sol["qpos"][0, 0]) / float(sol["t"][-1]),
              "step_time": float(sol["t"][-1]), "solved_timestep": float(sol["timestep"].min()), **report}
    if args.out:
        write_json(args.out, report)
    print({k: v for k, v in report.items() if k != "substeps"}, flush=True)


if __name__ == "__main__":
    main()
