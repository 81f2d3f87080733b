"""Evolution-strategy search over the reflex gains, for a walker that walks like a person.

``python -m gait_envs.studies.reflex_tune --budget N [--out DIR] [--eval-time S]
[--objective gait|gait-clearance|distance] [--method es|cma] [--sigma S] [--timestep H] [--workers W]
[--params JSON] [--apply]``

An elitist (1+lambda) evolution strategy from the values in the parameter file (with ``--params``' overrides):
each generation perturbs the best candidate so far with Gaussian steps (one
scale per parameter, see ``TUNED``) times a global factor that grows after a
generation that improved and shrinks after one that did not (a 1/5-rule-like
adaptation; a simple CMA-like search without covariance adaptation).
Each candidate walks ``--eval-time`` seconds from the GH start posture at the RK4 step
``--timestep`` (default the model file's).  Two scores:

- ``gait`` (default; issue 13's targets): a walk that falls scores ``-FALL_PENALTY`` plus the time
  walked; one that stands scores minus the sum of squared, scaled misses of the targets over its
  strides after ``SETTLE`` s: speed in ``SPEED_BAND``, stride frequency ``STRIDE_FREQUENCY``
  (scaled by 10 % of it), peak vertical GRF at most ``MAX_PEAK_GRF`` BW, and no knee
  hyperextension (Appendix B's upper bound 0; the passive stop begins at +5 deg).  0 meets all.
- ``gait-clearance``: ``gait`` plus the swing foot's clearance: each mid-swing whose lowest
  contact point passes below ``CLEARANCE`` (Winter 1992's 1.29 cm, rounded down) costs its
  squared miss per ``CLEARANCE_SCALE``, averaged over the swings.  A toe that scuffs the floor
  in every swing is what trips the walker when a gain moves (docs/model-notes.md).
- ``goals``: issue 13's goals as bands, each aimed inside its limit by a margin: speed in
  ``SPEED_BAND``; stride frequency within ``SF_BAND`` of ``STRIDE_FREQUENCY`` (the goal allows
  10 %), a miss scaled by ``SF_BAND_SCALE``; peak vertical GRF at most ``GOAL_PEAK_GRF`` (the
  goal allows 1.5 BW), scaled by ``GOAL_GRF_SCALE``; knee and toe clearance as in
  ``gait-clearance``.  Inside the bands a walker's stride frequency costs nothing, so the search
  may trade it for a lower peak GRF, which ``gait`` and ``gait-clearance`` do not allow.
- ``distance`` (the first tune's): distance walked before a fall or the end, less a penalty
  for a mean speed above ``MAX_SPEED``.

Two methods: ``es`` (the elitist one above) and ``cma`` (``optimizers.cmaes.CMAES`` in the
tuned parameters scaled by their steps in ``TUNED``, initial step ``--sigma``; the distribution
is saved with the generation's walks, in one write, so a search resumes with the same samples
and a kill mid-generation walks that generation again without logging any walk twice; the
``es`` step factor is written with its generation likewise).

Every evaluation is appended to ``DIR/search.json`` (atomic), so an interrupted
search resumes where it stopped; ``--workers`` walks a generation's children in parallel
processes (the same records as one worker).  ``--apply`` writes the best candidate into
``gait_envs/data/reflex_params.json``, marking each changed value "tuned-here".
"""
from __future__ import annotations

import argparse
import json
import sys
from importlib.resources import files
from pathlib import Path

import numpy as np

from gait_envs.commandline import json_object
from gait_envs.controllers.reflex import PARAMS_FILE, control_substeps, load_params, walk
from gait_envs.io import read_json, write_json

MAX_SPEED = 1.5  # m/s, top of the study's 1.1-1.5 m/s walking band (objective "distance")
# Objective "gait" (issue 13): targets over the strides after SETTLE s of the walk.
SPEED_BAND = (1.2, 1.4)  # m/s
SPEED_SCALE = 0.05  # m/s outside the band that costs 1
STRIDE_FREQUENCY = 0.96  # Hz, Chao et al. 1983 (thesis Fig. 4-1); a miss of 10 % of it costs 1
MAX_PEAK_GRF = 1.5  # body weights; experiment 1.10 +- 0.08 (Chao et al. 1983)
GRF_SCALE = 0.25  # BW above MAX_PEAK_GRF that costs 1
KNEE_SCALE = 0.05  # rad of knee hyperextension (above Appendix B's 0) that costs 1
CLEARANCE = 0.01  # m, mid-swing toe clearance aimed at (Winter 1992: 1.29 cm; thesis section 4.4)
CLEARANCE_SCALE = 0.005  # m below CLEARANCE that costs 1
# Objective "goals": the bands of issue 13's goals, with margins inside them.
SF_BAND = 0.08  # fraction of STRIDE_FREQUENCY: within 8 % costs nothing (the goal: within 10 %)
SF_BAND_SCALE = 0.02  # fraction of STRIDE_FREQUENCY outside SF_BAND that costs 1
GOAL_PEAK_GRF = 1.45  # body weights, 0.05 under the goal's 1.5
GOAL_GRF_SCALE = 0.05  # BW above GOAL_PEAK_GRF that costs 1
SETTLE = 4.0  # s before the strides that are scored
FALL_PENALTY = 100.0  # a fall scores -FALL_PENALTY + seconds walked: below any walk that stands
OBJECTIVES = ("gait", "gait-clearance", "goals", "distance")
METHODS = ("es", "cma")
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


def gait_score(model, params: dict, eval_time: float, *, clearance: bool = False, goals: bool = False) -> dict:
    """Walks ``eval_time`` s; the "gait" score (module docstring) with the measures it is made of:
    speed [m/s], stride frequency [Hz], peak vertical GRF [BW] and largest knee angle [rad]
    over the strides after ``SETTLE`` s; with ``clearance`` ("gait-clearance") also the lowest
    mid-swing toe height of each swing [m] (``reflex_walk.swing_clearance``); with ``goals`` the
    "goals" bands (``goal_cost``) instead of ``gait_cost``."""
    from gait_envs.models import body_weight
    from gait_envs.studies.reflex_walk import analyse, swing_clearance

    traj = walk(model, duration=eval_time, params=params, metabolic=False)  # the rate is not scored
    walked, fell = float(traj["duration"]), bool(traj["fell"])
    settle = min(SETTLE, 0.5 * walked)
    m = analyse(traj, body_weight=body_weight(model), x_index=model.joint("x").qposadr[0], settle=settle)
    knees = [model.joint(f"knee_{side}").qposadr[0] for side in "RL"]
    knee_max = float(traj["qpos"][traj["t"] >= settle][:, knees].max())
    record = {"walked": walked, "fell": fell, "speed": m["speed"], "stride_frequency": m["stride_frequency"],
              "peak_grf_bw": m["peak_grf_bw"], "knee_max": knee_max}
    swings = None
    if clearance:
        swings = swing_clearance(model, traj, body_weight=body_weight(model), settle=settle)
        record["swing_clearance"] = swings.tolist()
    if fell or m["strides"] < 2 or (swings is not None and len(swings) == 0):
        return record | {"score": -FALL_PENALTY + walked}
    cost = goal_cost if goals else gait_cost
    return record | {"score": -cost(m["speed"], m["stride_frequency"], m["peak_grf_bw"], knee_max,
                                    swing_clearance=swings)}


def gait_cost(speed: float, stride_frequency: float, peak_grf_bw: float, knee_max: float, *,
              swing_clearance=None) -> float:
    """Sum of the squared, scaled misses of the "gait" targets by a walk that stands (0: all met);
    with ``swing_clearance`` (each swing's lowest toe height [m]) also their mean squared miss of
    ``CLEARANCE``."""
    cost = ((stride_frequency - STRIDE_FREQUENCY) / (0.1 * STRIDE_FREQUENCY)) ** 2
    cost += (max(peak_grf_bw - MAX_PEAK_GRF, 0.0) / GRF_SCALE) ** 2
    return float(cost + _speed_knee_and_clearance_cost(speed, knee_max, swing_clearance))


def goal_cost(speed: float, stride_frequency: float, peak_grf_bw: float, knee_max: float, *,
              swing_clearance=None) -> float:
    """The "goals" cost: squared, scaled misses of the bands (module docstring); 0 inside all."""
    sf_miss = max(abs(stride_frequency / STRIDE_FREQUENCY - 1.0) - SF_BAND, 0.0)
    cost = (sf_miss / SF_BAND_SCALE) ** 2
    cost += (max(peak_grf_bw - GOAL_PEAK_GRF, 0.0) / GOAL_GRF_SCALE) ** 2
    return float(cost + _speed_knee_and_clearance_cost(speed, knee_max, swing_clearance))


def _speed_knee_and_clearance_cost(speed: float, knee_max: float, swing_clearance) -> float:
    """The terms both gait costs share: speed outside ``SPEED_BAND``, knee hyperextension, and the
    mean squared miss of ``CLEARANCE`` over the swings if given."""
    low, high = SPEED_BAND
    cost = ((speed - np.clip(speed, low, high)) / SPEED_SCALE) ** 2
    cost += (max(knee_max, 0.0) / KNEE_SCALE) ** 2
    if swing_clearance is not None:
        misses = np.maximum(CLEARANCE - np.asarray(swing_clearance, dtype=float), 0.0) / CLEARANCE_SCALE
        cost += float(np.mean(misses ** 2)) if misses.size else 0.0
    return cost


_WORKER: dict = {}


def _worker_init(timestep: float | None) -> None:
    from gait_envs.models import MUSCULO_BIPED, load_model

    model = load_model(MUSCULO_BIPED)
    if timestep is not None:
        model.opt.timestep = timestep
    _WORKER["model"] = model


def _evaluate(objective: str, params: dict, eval_time: float) -> dict:
    if objective == "distance":
        return score(_WORKER["model"], params, eval_time)
    return gait_score(_WORKER["model"], params, eval_time, clearance=objective in ("gait-clearance", "goals"),
                      goals=objective == "goals")


def search(*, budget: int, out: Path, eval_time: float, seed: int, objective: str = "gait",
           timestep: float | None = None, workers: int = 1, method: str = "es", sigma: float = 0.5,
           start: dict | None = None) -> dict:
    """Runs (or resumes) the search from the packaged parameters with ``start``'s overrides;
    returns the best record.  The log records the tuned parameters' start values (its deltas are
    from them), so a resume from another start is refused."""
    from gait_envs.optimizers.cmaes import CMAES
    from gait_envs.optimizers.sweep import worker_pool

    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {OBJECTIVES}")
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {METHODS}")
    base = load_params(start)
    log_path = out / "search.json"
    settings = {"eval_time": eval_time, "objective": objective, "timestep": timestep, "method": method}
    if method == "cma":
        settings["sigma"] = sigma
    start_values = {name: base[name] for name in TUNED}
    log = read_json(log_path) if log_path.exists() else settings | {"start": start_values, "evaluations": []}
    if "start" in log and log["start"] != start_values:
        changed = sorted(n for n in TUNED if log["start"].get(n) != start_values[n])
        raise ValueError(f"{log_path} started from other values of {changed}: pass them with --params "
                         f"(its 'start'), or use another --out")
    made = {"eval_time": log["eval_time"], "objective": log.get("objective", "distance"),
            "timestep": log.get("timestep"), "method": log.get("method", "es")} | (
        {"sigma": log.get("sigma")} if log.get("method") == "cma" else {})
    if made != settings:
        raise ValueError(f"{log_path} was made with {made}, not {settings}: use another --out")
    rng = np.random.default_rng(seed + len(log["evaluations"]))
    names = list(TUNED)
    step0 = np.array([TUNED[n] for n in names])

    def candidate(delta) -> dict[str, float]:
        return {n: base[n] + d if n in SIGNED else max(base[n] + d, 0.0) for n, d in zip(names, delta)}

    with worker_pool(workers, initializer=_worker_init, initargs=(timestep,)) as pool:
        def record(deltas: list[np.ndarray]) -> list[dict]:
            """Walks the candidates and appends their records to the log (its caller writes it)."""
            futures = [pool.submit(_evaluate, objective, dict(base) | candidate(d), eval_time) for d in deltas]
            results = []
            for delta, future in zip(deltas, futures):
                result = future.result() | {"delta": delta.tolist()}
                log["evaluations"].append(result)
                results.append(result)
                print(_progress_line(len(log["evaluations"]), budget, result), file=sys.stderr, flush=True)
            return results

        # Each write holds a generation's walks with the search state they updated (the CMA
        # distribution, the ES step factor): a search killed between them walks that generation again.
        if not log["evaluations"]:
            record([np.zeros(len(names))])
            write_json(log_path, log)
        if method == "cma":
            es = CMAES.from_state(log["cma"]) if "cma" in log else CMAES(np.zeros(len(names)), sigma, seed=seed)
            while len(log["evaluations"]) + es.popsize <= budget:
                x = es.ask()
                children = record([row * step0 for row in x])
                es.tell(x, [-c["score"] for c in children])
                log["cma"] = es.state()
                write_json(log_path, log)
                best = max(log["evaluations"], key=lambda e: e["score"])
                print(f"reflex-tune generation {es.generation}: best score {best['score']:.2f}, "
                      f"step {es.sigma:.3f}", file=sys.stderr, flush=True)
        else:
            log.setdefault("scale", INITIAL_SCALE)
            while len(log["evaluations"]) < budget:
                evals = log["evaluations"]
                parent = max(evals, key=lambda e: e["score"])
                children = record([np.asarray(parent["delta"]) + log["scale"] * step0 * rng.standard_normal(len(names))
                                   for _ in range(min(POPULATION, budget - len(evals)))])
                improved = max(c["score"] for c in children) > parent["score"]
                log["scale"] *= GROW if improved else SHRINK
                write_json(log_path, log)
    best = max(log["evaluations"], key=lambda e: e["score"])
    best_params = candidate(best["delta"])
    log["best"] = best | {"params": best_params}
    write_json(log_path, log)
    return log["best"]


def _progress_line(done: int, budget: int, result: dict) -> str:
    line = f"reflex-tune {done}/{budget}: score {result['score']:.2f} walked {result['walked']:.2f} s"
    if result.get("speed") is not None and np.isfinite(result["speed"]):
        line += f" at {result['speed']:.2f} m/s"
    if result.get("stride_frequency") is not None and np.isfinite(result["stride_frequency"]):
        line += (f", SF {result['stride_frequency']:.2f} Hz, peak GRF {result['peak_grf_bw']:.2f} BW, "
                 f"knee max {np.degrees(result['knee_max']):.1f} deg")
    if result.get("swing_clearance"):
        line += f", toe clearance min {1000 * min(result['swing_clearance']):.1f} mm"
    return line


def apply(best_params: dict[str, float], note: str) -> Path:
    """Writes tuned values into the packaged parameter file, keeping the literature value."""
    path = Path(str(files("gait_envs") / "data" / PARAMS_FILE))
    table = json.loads(path.read_text())
    for name, value in best_params.items():
        entry = table["parameters"][name]
        if abs(value - entry["value"]) <= 1e-9 * max(abs(value), 1.0):
            continue
        entry.setdefault("literature", {"value": entry["value"], "source": entry["source"]})
        entry["value"] = float(value)
        entry["source"] = f"tuned-here ({note}); literature value in 'literature'"
    write_json(path, table)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gait_envs.studies.reflex_tune", description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, required=True, help="total number of walks (resumes)")
    parser.add_argument("--out", type=Path, default=Path("out") / "reflex-tune")
    parser.add_argument("--eval-time", type=float, default=20.0, help="seconds each candidate walks")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objective", choices=OBJECTIVES, default="gait",
                        help="gait: issue 13's speed, stride frequency, peak GRF and knee targets; gait-clearance: "
                             "with the toe clearance; goals: issue 13's goals as bands, with the toe clearance; "
                             "distance: the first tune's distance walked")
    parser.add_argument("--timestep", type=float, default=None,
                        help="RK4 step of the walks [s] (default: the model file's); must divide the 1 ms control period")
    parser.add_argument("--workers", type=int, default=1, help="children walked in parallel processes")
    parser.add_argument("--method", choices=METHODS, default="es",
                        help="es: the elitist (1+6)-ES; cma: CMA-ES (optimizers.cmaes)")
    parser.add_argument("--sigma", type=float, default=0.5,
                        help="cma: initial step, in units of each parameter's step in TUNED")
    parser.add_argument("--params", type=json_object, default=None,
                        help="start from the packaged parameters with these overrides (a JSON object or file)")
    parser.add_argument("--apply", action="store_true", help="write the best candidate into reflex_params.json")
    args = parser.parse_args(argv)
    if args.budget < 1:
        raise ValueError(f"--budget must be at least 1, got {args.budget}")
    if not np.isfinite(args.eval_time) or args.eval_time <= 0:
        raise ValueError(f"--eval-time must be positive, got {args.eval_time}")
    if args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    if not (np.isfinite(args.sigma) and args.sigma > 0):
        raise ValueError(f"--sigma must be positive, got {args.sigma}")
    if args.timestep is not None:
        control_substeps(args.timestep)  # ValueError unless it divides the control period
    args.out.mkdir(parents=True, exist_ok=True)
    best = search(budget=args.budget, out=args.out, eval_time=args.eval_time, seed=args.seed,
                  objective=args.objective, timestep=args.timestep, workers=args.workers,
                  method=args.method, sigma=args.sigma, start=args.params)
    print(json.dumps({k: v for k, v in best.items() if k != "delta"}, indent=2))
    if args.apply:
        apply(best["params"], f"reflex_tune budget {args.budget}, {args.eval_time} s walks, score {best['score']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
