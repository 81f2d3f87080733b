"""Random search over a few reflex gains so the Geyer-Herr walker walks in this model.

``python -m gait_envs.studies.reflex_tune --budget N [--out DIR] [--eval-time S] [--apply]``

An elitist (1+lambda) evolution strategy from the values in the parameter file:
each generation perturbs the best candidate so far with Gaussian steps (one
scale per parameter, see ``TUNED``) times a global factor that grows after a
generation that improved and shrinks after one that did not (a 1/5-rule-like
adaptation; a simple CMA-like search without covariance adaptation).
Each candidate walks ``--eval-time`` seconds from the GH start posture; the score
is the distance walked before a fall or the end, less a penalty for a mean speed
above ``MAX_SPEED`` (so it rewards staying up, then walking faster, up to 1.5 m/s).
Every evaluation is appended to ``DIR/search.json`` (atomic), so an interrupted
search resumes where it stopped.  ``--apply`` writes the best candidate into
``gait_envs/data/reflex_params.json``, marking each changed value "tuned-here".
"""
from __future__ import annotations

import argparse
import json
import sys
from importlib.resources import files
from pathlib import Path

import numpy as np

from gait_envs.controllers.reflex import PARAMS_FILE, load_params, walk
from gait_envs.io import read_json, write_json

MAX_SPEED = 1.5  # m/s, top of the study's 1.1-1.5 m/s walking band
# Parameters searched, with the initial search step of each (in the parameter's unit).
TUNED = {
    "G_SOL": 0.15, "G_GAS": 0.15, "G_VAS": 0.15, "S0_VAS": 0.03, "G_TA": 0.15, "l_off_TA": 0.03,
    "k_p": 0.4, "k_d": 0.08, "theta_ref": 0.02, "delta_S": 0.06, "G_HFL": 0.1, "l_off_HFL": 0.04,
    "k_lean": 0.3, "G_HAM": 0.1, "G_GLU": 0.08, "G_HAM_HFL": 0.6, "init_speed": 0.1,
}
SIGNED = {"theta_ref"}  # may go negative; every other tuned value is kept >= 0
POPULATION = 6
INITIAL_SCALE = 0.5  # global step factor of the first generation
GROW, SHRINK = 1.3, 0.8  # step factor change after a generation that did / did not improve


def score(model, params: dict, eval_time: float) -> dict:
    """Walks ``eval_time`` s; score = distance [m] - 2 (v - MAX_SPEED)^+ x time walked [s]."""
    traj = walk(model, duration=eval_time, params=params, record=False)
    walked = float(traj["duration"])
    x = traj["qpos"][:, model.joint("x").qposadr[0]]
    speed = float((x[-1] - x[0]) / max(walked, 1e-9))
    value = float(x[-1] - x[0]) - 2.0 * max(speed - MAX_SPEED, 0.0) * walked
    return {"score": value, "walked": walked, "speed": speed, "fell": bool(traj["fell"])}


def search(*, budget: int, out: Path, eval_time: float, seed: int) -> dict:
    """Runs (or resumes) the search; returns the best record."""
    from gait_envs.models import MUSCULO_BIPED, load_model

    model = load_model(MUSCULO_BIPED)
    base = load_params()
    log_path = out / "search.json"
    log = read_json(log_path) if log_path.exists() else {"eval_time": eval_time, "evaluations": []}
    if log["eval_time"] != eval_time:
        raise ValueError(f"{log_path} was made with --eval-time {log['eval_time']}, not {eval_time}")
    rng = np.random.default_rng(seed + len(log["evaluations"]))
    names = list(TUNED)
    step0 = np.array([TUNED[n] for n in names])

    def candidate(delta) -> dict[str, float]:
        return {n: base[n] + d if n in SIGNED else max(base[n] + d, 0.0) for n, d in zip(names, delta)}

    def record(delta: np.ndarray) -> dict:
        params = dict(base) | candidate(delta)
        result = score(model, params, eval_time) | {"delta": delta.tolist()}
        log["evaluations"].append(result)
        write_json(log_path, log)
        print(f"reflex-tune {len(log['evaluations'])}/{budget}: score {result['score']:.2f} walked "
              f"{result['walked']:.2f} s at {result['speed']:.2f} m/s", file=sys.stderr, flush=True)
        return result

    if not log["evaluations"]:
        record(np.zeros(len(names)))
    log.setdefault("scale", INITIAL_SCALE)
    while len(log["evaluations"]) < budget:
        evals = log["evaluations"]
        parent = max(evals, key=lambda e: e["score"])
        children = [record(np.asarray(parent["delta"]) + log["scale"] * step0 * rng.standard_normal(len(names)))
                    for _ in range(min(POPULATION, budget - len(evals)))]
        improved = max(c["score"] for c in children) > parent["score"]
        log["scale"] *= GROW if improved else SHRINK
        write_json(log_path, log)
    best = max(log["evaluations"], key=lambda e: e["score"])
    best_params = candidate(best["delta"])
    log["best"] = best | {"params": best_params}
    write_json(log_path, log)
    return log["best"]


def apply(best_params: dict[str, float], note: str) -> Path:
    """Writes tuned values into the packaged parameter file, keeping the literature value."""
    path = Path(str(files("gait_envs") / "data" / PARAMS_FILE))
    table = json.loads(path.read_text())
    for name, value in best_params.items():
        entry = table["parameters"][name]
        if abs(value - entry["value"]) <= 1e-9 * max(abs(value), 1.0):
            continue
        entry.setdefault("literature", {"value": entry["value"], "source": entry["source"]})
        entry["value"] = round(float(value), 4)
        entry["source"] = f"tuned-here ({note}); literature value in 'literature'"
    write_json(path, table)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gait_envs.studies.reflex_tune", description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, required=True, help="total number of walks (resumes)")
    parser.add_argument("--out", type=Path, default=Path("out") / "reflex-tune")
    parser.add_argument("--eval-time", type=float, default=20.0, help="seconds each candidate walks")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--apply", action="store_true", help="write the best candidate into reflex_params.json")
    args = parser.parse_args(argv)
    if args.budget < 1:
        raise ValueError(f"--budget must be at least 1, got {args.budget}")
    if not np.isfinite(args.eval_time) or args.eval_time <= 0:
        raise ValueError(f"--eval-time must be positive, got {args.eval_time}")
    args.out.mkdir(parents=True, exist_ok=True)
    best = search(budget=args.budget, out=args.out, eval_time=args.eval_time, seed=args.seed)
    print(json.dumps({k: v for k, v in best.items() if k != "delta"}, indent=2))
    if args.apply:
        apply(best["params"], f"reflex_tune budget {args.budget}, {args.eval_time} s walks, score {best['score']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
