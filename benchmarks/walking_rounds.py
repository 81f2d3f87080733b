"""What each round of a walking run (``gait-reproduce walking --rounds K``) reached: per round, eq. 4.3's
J and its terms at the round's end, the stride, the peak vertical GRF and metabolic rate over a fine
replay, the mechanical rate (eq. 4.5's joint work per second), a swinging toe's brush of the floor
(its peak vertical GRF), the restoration that re-seated its start on its RK4 steps, its iterations and
wall time; round 0 is the run's start (OUT/start/).

    python benchmarks/walking_rounds.py OUT [--effort E --weights W1,W2,W3] [--json FILE]

OUT is the run's --out folder (OUT/run/round<k>/); the effort and weights default to OUT/summary.json's.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from gait_envs.io import read_json, read_solution, write_json
from gait_envs.optimizers import MultipleShooting, solution_guess, solution_substeps
from gait_envs.studies import max_speed, walking
from gait_envs.studies.musculo_step import replay, step_measures
from gait_envs.studies.walking_terms import term_values


def round_folders(out: Path) -> list[Path]:
    """OUT/run/round<k>/ that hold a finished round, in order."""
    return [p for p in max_speed.round_folders(out / "run") if (p / "round.json").is_file()]


def round_row(model, folder: Path, *, effort: str, weights, step_length: float) -> dict:
    """One round's end: J's terms on the problem it was solved on, its gait measures and the record's
    bookkeeping (a folder without round.json, the start, has none: round 0)."""
    sol = read_solution(folder / "solution.npz")
    info = read_json(folder / "round.json") if (folder / "round.json").is_file() else {}
    problem, terms = walking.declared_at(model, sol, step_length=step_length, effort=effort, weights=weights)
    shooting = MultipleShooting(problem, threads=1)
    try:
        values = term_values(terms, shooting, shooting.check_guess(solution_guess(sol), tolerance=1e-6))
    finally:
        shooting.close()
    fine = replay(model, sol, max_speed.REPLAY_SUBSTEPS)
    measures = step_measures(model, sol, fine)
    restoration = info.get("restoration") or {}
    return {"round": int(folder.name[5:]) if info else 0, "terms": values,
            "objective": info["objective"] if info else sum(w * v for w, v in zip(weights, values.values())),
            "stride_length": measures["stride_length"], "stride_frequency": measures["stride_frequency"],
            "peak_grf_bw": measures["peak_grf_bw"], "brush_peak_grf_bw": measures["brush_peak_grf_bw"],
            "brush_time": measures["brush_time"], "metabolic_rate": walking.metabolic_rate(model, sol, fine),
            "mechanical_rate": measures["mechanical_rate"],
            "feasible": bool((info or read_json(folder / "stage.json"))["feasible"]),
            "max_defect": info.get("max_defect"),
            "iterations": info.get("iterations", 0), "restoration_iterations": restoration.get("iterations"),
            "status": info.get("status", "start"), "substeps": int(solution_substeps(sol).sum()),
            "wall_time": info.get("wall_time", 0.0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("out", type=Path, help="a walking run's --out folder, run with --rounds K > 1")
    parser.add_argument("--effort", choices=walking.EFFORTS, default=None)
    parser.add_argument("--weights", default=None, help="W1,W2,W3 (default: OUT/summary.json's)")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args()
    summary = read_json(args.out / "summary.json") if (args.out / "summary.json").is_file() else {}
    effort = args.effort or summary.get("effort")
    weights = walking.parse_weights(args.weights) if args.weights else tuple(summary.get("weights") or ())
    if effort is None or len(weights) != 3:
        parser.error(f"{args.out} has no summary.json with the effort and weights: give --effort and --weights")
    folders = round_folders(args.out)
    if not folders:
        parser.error(f"{args.out / 'run'} holds no finished round (round<k>/round.json): was it run with --rounds?")
    model = walking.walking_model()
    start = read_solution(args.out / "start" / "solution.npz")
    step_length = walking.bounds_step_length(start)
    rows = []
    print(f"{'round':>5} {'J':>8} {'effort':>8} {'SL [m]':>7} {'SF [Hz]':>7} {'GRF [BW]':>8} {'brush [BW]':>10} {'met [W/kg]':>10} "
          f"{'mech [W/kg]':>11} {'iters':>5} {'restor.':>7} {'time [s]':>8}  status")
    for folder in [args.out / "start", *folders]:
        r = round_row(model, folder, effort=effort, weights=weights, step_length=step_length)
        rows.append(r)
        print(f"{r['round']:>5} {r['objective']:>8.4f} {r['terms']['effort']:>8.4f} {r['stride_length']:>7.3f} "
              f"{r['stride_frequency']:>7.3f} {r['peak_grf_bw']:>8.2f} {r['brush_peak_grf_bw']:>10.3f} {r['metabolic_rate']:>10.2f} "
              f"{r['mechanical_rate']:>11.3f} {r['iterations']:>5} {str(r['restoration_iterations']):>7} "
              f"{r['wall_time']:>8.0f}  {r['status']}"
              f"{'' if r['feasible'] else ' (not feasible)'}", flush=True)
    if args.json is not None:
        write_json(args.json, {"out": str(args.out), "effort": effort, "weights": list(weights), "rounds": rows})


if __name__ == "__main__":
    main()
