"""Random search over the PD jog's gains so the jog matches the thesis' initial guess (§3.2.5).

``python -m gait_envs.studies.jog_tune --budget N [--out DIR] [--seed S]``

The thesis' jog finishes 20 m in 6.64 s with 22 foot contacts and reaches its top speed,
≈ 4.3 m/s, at about 4.3 s (Fig. 3-3, grey).  An elitist (1 + lambda) search from
``JogConfig()`` perturbs the best config so far (Gaussian steps, one scale per field in
``TUNED``, a global factor that grows after an improving generation and shrinks otherwise)
and scores each jog by ``score``.  Every evaluation is appended to ``DIR/search.json``
(atomic), so an interrupted search resumes; the best config is ``DIR/best_config.json``,
a ``--config`` file for ``gait-reproduce jog``.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from gait_envs.controllers.jog import JogConfig, run_jog
from gait_envs.io import read_json, write_json

TARGET = {"finish_time": 6.64, "foot_contacts": 22, "top_speed": 4.3}  # thesis §3.2.5, Fig. 3-3
LATEST_TOP_SPEED = 5.0  # s: the top speed must come well before the line
# Fields searched, with the initial search step of each (in the field's unit).
TUNED = {
    "target_speed": 0.3, "speed_gain": 0.05, "max_placement_offset": 0.04, "thrust": 30.0,
    "thrust_angle": 0.03, "start_sweep": 4.0, "start_sweep_time": 0.04, "stance_kp": 200.0,
    "stance_length": 0.01, "trunk_kp": 30.0, "extend_angle": 0.03, "touchdown_length": 0.01,
    "swing_kp": 20.0, "swing_kd": 2.0, "swing_length": 0.02, "max_touchdown_angle": 0.04,
}
POPULATION = 6
INITIAL_SCALE = 0.5
GROW, SHRINK = 1.3, 0.8


def _steps(grf_z: np.ndarray, weight: float, threshold: float) -> int:
    """Touchdowns at the control nodes: a foot's vertical GRF rising through ``threshold`` BW."""
    loaded = grf_z / weight > threshold
    return int(np.sum(loaded[1:] & ~loaded[:-1]))


def objective(record: dict, distance: float = 20.0) -> float:
    """|t_f - 6.64| / 0.05 s + |foot contacts - 22| + |v_top - 4.3| / 0.05 m/s + (t_top - 5 s)^+ / 0.1 s;
    a fall or no finish: 100 + metres short."""
    if record["finish_time"] is None:
        return 100.0 + distance - record["distance_covered"]
    return (abs(record["finish_time"] - TARGET["finish_time"]) / 0.05 + abs(record["foot_contacts"] - TARGET["foot_contacts"])
            + abs(record["top_speed"] - TARGET["top_speed"]) / 0.05
            + max(record["time_to_top_speed"] - LATEST_TOP_SPEED, 0.0) / 0.1)


def score(config: JogConfig, distance: float = 20.0) -> dict:
    """Jogs ``distance`` m: finish time, steps, top speed and its time, and ``objective``."""
    result = run_jog(distance=distance, config=config)
    weight = result.body_weight
    speed = result.qvel[:, 0]
    k = int(np.argmax(speed))
    steps = _steps(result.grf[:, 1], weight, config.contact_threshold) + _steps(result.grf[:, 3], weight,
                                                                               config.contact_threshold)
    record = {"finish_time": result.finish_time, "fell": result.fell, "top_speed": float(speed[k]),
              "time_to_top_speed": float(result.t[k]), "foot_contacts": steps,
              "distance_covered": float(result.qpos[-1, 0])}
    record["score"] = objective(record, distance)
    return record


def search(*, budget: int, out: Path, seed: int, start: JogConfig = JogConfig(),
           tuned: dict[str, float] | None = None) -> dict:
    """Runs (or resumes) the search from ``start`` over the fields of ``tuned`` (field: initial
    step; default ``TUNED``); returns the best record (with its config)."""
    tuned = TUNED if tuned is None else tuned
    log_path = out / "search.json"
    log = read_json(log_path) if log_path.is_file() else []
    for record in log:  # (re-scored: the objective may have changed since it was written)
        record.setdefault("distance_covered", 20.0)
        record["score"] = objective(record)
    if not log:
        log.append({"config": asdict(start), **score(start)})
        write_json(log_path, log)
    rng = np.random.default_rng(seed + len(log))
    scale = INITIAL_SCALE
    while len(log) < budget:
        best = min(log, key=lambda r: r["score"])
        generation = []
        for _ in range(POPULATION):
            values = {k: best["config"][k] + scale * step * rng.standard_normal() for k, step in tuned.items()}
            values = {k: max(v, 1e-3) for k, v in values.items()}
            try:
                config = replace(JogConfig(**best["config"]), **values)
            except ValueError:
                continue
            generation.append({"config": asdict(config), **score(config)})
        log.extend(generation)
        write_json(log_path, log)
        improved = min(r["score"] for r in generation) < best["score"]
        scale *= GROW if improved else SHRINK
        top = min(log, key=lambda r: r["score"])
        print(f"[jog-tune] {len(log):4d} jogs  best score {top['score']:.3f}: t_f {top['finish_time']}, "
              f"{top['foot_contacts']} foot contacts, top speed {top['top_speed']:.2f} m/s at {top['time_to_top_speed']:.2f} s; "
              f"step scale {scale:.2f}", flush=True)
    best = min(log, key=lambda r: r["score"])
    write_json(out / "best_config.json", best["config"])
    return best


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--budget", type=int, default=120, help="jogs to evaluate in all")
    parser.add_argument("--out", type=Path, default=Path("runs/jog_tune"), help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the search")
    parser.add_argument("--config", type=Path, default=None, help="JSON file of JogConfig fields to start from")
    parser.add_argument("--fields", default=",".join(TUNED),
                        help="comma-separated JogConfig fields to search (each with its step in TUNED)")
    args = parser.parse_args(argv)
    if args.budget < 1:
        parser.error(f"--budget must be >= 1, got {args.budget}")
    fields = [f for f in args.fields.split(",") if f]
    unknown = sorted(set(fields) - set(TUNED))
    if unknown or not fields:
        parser.error(f"--fields must name some of {', '.join(TUNED)}; unknown: {unknown}")
    from gait_envs.studies.jog import load_config

    args.out.mkdir(parents=True, exist_ok=True)
    best = search(budget=args.budget, out=args.out, seed=args.seed, start=load_config(args.config),
                  tuned={f: TUNED[f] for f in fields})
    print(json.dumps({k: v for k, v in best.items() if k != "config"}))


if __name__ == "__main__":
    main()
