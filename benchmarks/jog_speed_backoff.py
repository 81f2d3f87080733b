"""The jog stage's motor-free end restored at falling speeds until one is feasible.

The jog stage (``studies.jog_run.jog_stage``) ends with its residual motors removed and the step
restored at the 3.15 m/s run. On `results/max-speed-jog-s23` that end is not feasible (max defect
4.3e-4). The stance soleus is asked for more than it gives (``benchmarks/muscle_capacity.py``).
This script restores that end at each of ``--speeds`` in turn (m/s, the step time held, so the step
shortens), each from the last end, by ``studies.max_speed.slower_run``: the restoration the jog stage
itself backs off with (``--backoff``), here at any speeds. The script stops at the first feasible
end. Each end is written to OUT/speed_V.npz in the common format.
OUT/summary.json holds each restoration's record and the read-out of the last end
(``max_speed.run_readout``: gait, loophole audit, active bounds).

    python benchmarks/jog_speed_backoff.py results/max-speed-jog-s23/jog/solution.npz \
        --speeds 3.0,2.85 --out results/max-speed-jog-s25
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gait_envs.io import read_solution, write_json, write_solution
from gait_envs.optimizers import solution_guess
from gait_envs.studies import max_speed


def speeds(text: str) -> list[float]:
    values = [float(v) for v in text.split(",")]
    if not values or not all(np.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"--speeds needs positive m/s values, e.g. 3.0,2.85; got {text!r}")
    return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="the jog stage's end (jog/solution.npz)")
    parser.add_argument("--speeds", type=speeds, default=[3.0, 2.85], help="m/s, in turn (3.0,2.85)")
    parser.add_argument("--out", required=True, help="folder for speed_V.npz and summary.json")
    parser.add_argument("--iterations", type=int, default=25, help="Levenberg-Marquardt iterations per speed")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = max_speed.sprint_model()
    guess = solution_guess(read_solution(args.solution))
    log, sol = [], None
    for v in args.speeds:
        sol, guess, entry = max_speed.slower_run(model, guess, v, threads=args.threads, iterations=args.iterations)
        write_solution(out / f"speed_{v:g}.npz", model=max_speed.MUSCULO_BIPED, **sol)
        log.append(entry)
        if entry["feasible"]:
            break
    readout = max_speed.run_readout(model, sol)
    write_json(out / "summary.json", {"source": str(args.solution), "restorations": log, "readout": readout})
    print(f"last end: contact {readout['contact_fraction']:.1%} of the cycle, {readout['touchdowns_per_stride']} "
          f"touchdowns per stride, peak vertical GRF {readout['peak_grf_bw']:.2f} BW", flush=True)


if __name__ == "__main__":
    main()
