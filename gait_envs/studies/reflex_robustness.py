"""Robustness of the reflex walker: does it keep walking when one tuned parameter moves by ±5 %?

``python -m gait_envs.studies.reflex_robustness [--change 0.05] [--duration 20] [--params JSON]
[--out DIR] [--workers N] [--backend local|ray] [--resume]``

One case per parameter of ``reflex_tune.TUNED`` and sign (34 walks), run on the sweep runner;
``DIR/summary.json`` has the fraction that walks the whole duration and each case's time
walked (issue 13's criterion for a usable initial guess).  ``--params`` moves from a candidate
walker (overrides of ``reflex_params.json``, e.g. a search's best) instead of the packaged one.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gait_envs.commandline import json_object
from gait_envs.controllers.reflex import load_params
from gait_envs.io import write_json
from gait_envs.optimizers.sweep import Case, add_arguments, run_sweep
from gait_envs.studies.reflex_tune import TUNED, score

TASK = "gait_envs.studies.reflex_robustness:walk_case"


def walk_case(params: dict) -> dict:
    """Sweep task: walks ``params["duration"]`` s with ``params["overrides"]`` (the tuner's walk)."""
    from gait_envs.models import MUSCULO_BIPED, load_model

    result = score(load_model(MUSCULO_BIPED), load_params(params["overrides"]), float(params["duration"]))
    return {k: result[k] for k in ("walked", "fell", "speed")}


def cases(change: float, duration: float, names=tuple(TUNED), params: dict | None = None) -> list[Case]:
    """Each parameter moved by -change and +change (relative), the others at their values (the
    packaged ones with ``params``' overrides)."""
    params = dict(params or {})
    base = load_params(params)  # unknown names raise here, before any walk
    out = []
    for name in names:
        for sign in (-1, 1):
            value = base[name] * (1.0 + sign * change)
            out.append(Case(f"{name}{'+' if sign > 0 else '-'}{change * 100:g}pct",
                            {"overrides": params | {name: value}, "duration": duration}))
    return out


def summarise(records: list[dict], change: float, duration: float) -> dict:
    done = [r for r in records if r["status"] == "ok"]
    walking = [r for r in done if not r["result"]["fell"]]
    return {
        "change": change, "duration": duration, "cases": len(records), "completed": len(done),
        "fraction_walking": len(walking) / len(done) if done else None,
        "falls": sorted((r["name"], round(r["result"]["walked"], 3)) for r in done if r["result"]["fell"]),
        "failed": [(r["name"], r["error"]) for r in records if r["status"] != "ok"],
        "units": {"change": "fraction of the value", "duration": "s", "falls": "case, s walked"},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gait_envs.studies.reflex_robustness",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--change", type=float, default=0.05, help="relative change of each parameter")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds each walk lasts")
    parser.add_argument("--params", type=json_object, default=None,
                        help="the walker moved from: reflex parameter overrides, a JSON object or file")
    parser.add_argument("--out", type=Path, default=Path("out") / "reflex-robustness")
    add_arguments(parser)
    args = parser.parse_args(argv)
    if not (np.isfinite(args.change) and 0 < args.change < 1):
        parser.error(f"--change must be in (0, 1), got {args.change!r}")
    if not (np.isfinite(args.duration) and args.duration > 0):
        parser.error(f"--duration must be positive, got {args.duration!r}")
    try:
        walks = cases(args.change, args.duration, params=args.params)
    except ValueError as err:
        parser.error(str(err))
    records = run_sweep(TASK, walks, args.out, backend=args.backend,
                        workers=args.workers, address=args.address, resume=args.resume,
                        retry_failed=args.retry_failed)
    summary = summarise(records, args.change, args.duration) | {"params": args.params or {}}
    write_json(args.out / "summary.json", summary)
    print(f"reflex robustness: {summary['fraction_walking']:.0%} of {summary['completed']} walks at "
          f"±{args.change:.0%} keep walking {args.duration:g} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
