"""How each tuned reflex value moves the walk's gait measures: a finite-difference probe.

Walks the packaged reflex walker (with ``--params`` overrides), then the same walker with one tuned
value (``reflex_tune.TUNED``, or those in ``--names``) moved by ``--fraction`` times its search step,
each for ``--eval-time`` s, and prints a row per walk with the measures the "goals" search scores
(speed, stride frequency, peak vertical GRF, largest knee angle, lowest toe clearance over the
swings) and whether it keeps issue 13's four bands. A search that scores one number hides which
value trades which measure; this shows it.

    python benchmarks/reflex_probe.py --fraction 0.5 --out probe.json
    python benchmarks/reflex_probe.py --names l_off_TA --fraction 1.0
"""
from __future__ import annotations

import argparse

import numpy as np

from gait_envs.commandline import json_object
from gait_envs.controllers.reflex import load_params
from gait_envs.io import write_json
from gait_envs.models import MUSCULO_BIPED, load_model
from gait_envs.studies import reflex_tune


def keeps_goals(walk: dict) -> bool:
    """Issue 13's bands: stands, 1.2-1.4 m/s, within 10 % of 0.96 Hz, peak vertical GRF <= 1.5 BW."""
    low, high = reflex_tune.SPEED_BAND
    return (not walk["fell"] and low <= walk["speed"] <= high
            and abs(walk["stride_frequency"] / reflex_tune.STRIDE_FREQUENCY - 1.0) <= 0.1
            and walk["peak_grf_bw"] <= reflex_tune.MAX_PEAK_GRF)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", type=json_object, default=None,
                        help="reflex parameter overrides of the walker probed, a JSON object or file")
    parser.add_argument("--names", default=None, help="comma-separated tuned values to move (default: all)")
    parser.add_argument("--fraction", type=float, default=0.5, help="each move, in units of its search step")
    parser.add_argument("--eval-time", type=float, default=20.0, help="seconds each walk lasts")
    parser.add_argument("--out", default=None, help="JSON file for the walks")
    args = parser.parse_args()
    names = list(reflex_tune.TUNED) if args.names is None else args.names.split(",")
    unknown = [n for n in names if n not in reflex_tune.TUNED]
    if unknown:
        parser.error(f"--names {','.join(unknown)}: not tuned values; choose from {', '.join(reflex_tune.TUNED)}")
    if not (np.isfinite(args.fraction) and args.fraction != 0.0):
        parser.error(f"--fraction must be a finite, non-zero number, got {args.fraction!r}")
    base = load_params(args.params)
    model = load_model(MUSCULO_BIPED)
    moves = [("walker", {})] + [(f"{n}{args.fraction * reflex_tune.TUNED[n]:+.4g}",
                                 {n: base[n] + args.fraction * reflex_tune.TUNED[n]}) for n in names]
    print(f"{'walk':>22} {'s walked':>8} {'speed':>6} {'SF [Hz]':>7} {'GRF [BW]':>8} {'knee max':>8} "
          f"{'toe [mm]':>8}  goals", flush=True)
    walks = []
    for tag, change in moves:
        walk = reflex_tune.gait_score(model, base | change, args.eval_time, clearance=True, goals=True)
        clearance = walk.pop("swing_clearance", None) or [float("nan")]
        walk |= {"walk": tag, "change": change, "min_clearance": float(min(clearance)), "keeps_goals": keeps_goals(walk)}
        walks.append(walk)
        print(f"{tag:>22} {walk['walked']:>8.2f} {walk['speed']:>6.3f} {walk['stride_frequency']:>7.3f} "
              f"{walk['peak_grf_bw']:>8.3f} {walk['knee_max']:>8.3f} {1e3 * walk['min_clearance']:>8.1f}  "
              f"{'yes' if walk['keeps_goals'] else 'no'}", flush=True)
        if args.out:
            write_json(args.out, {"params": args.params or {}, "fraction": args.fraction,
                                  "eval_time": args.eval_time, "walks": walks})


if __name__ == "__main__":
    main()
