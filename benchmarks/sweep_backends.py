"""Ray against the local process pool on the same sweep, in this process.

Runs one sweep with ``--backend local`` and then with ``--backend ray`` (a Ray cluster started here
with ``--workers`` CPUs), each into its own empty folder, and prints each backend's wall time
(start-up included: the process pool's spawn, ``ray.init``), the mean case time inside the workers,
and the ratios ray / local.  The results must agree case by case (the same deterministic solve),
else it exits non-zero.  The sweep is either

- minimum-time point-mass problems (``optimizers.examples.point_mass_min_time``, each case a mass
  edit, IPOPT to 1e-10): the default; or
- with ``--sensitivity NOMINAL``, the sensitivity study's own cases (``gait-reproduce sensitivity
  --study fmax --cases ...``) from a max-speed output, each for ``--iterations`` FSQP LPs (no wall-time
  limit, so that both backends take the same steps).

Run it from outside the source tree, as the Ray test does, so that Ray's workers import the installed
package:

    cd /tmp && python /path/to/benchmarks/sweep_backends.py [--cases 8] [--nodes 41] [--workers 2]
    cd /tmp && python /path/to/benchmarks/sweep_backends.py --sensitivity /path/to/results/max-speed-... \
        --sensitivity-cases SOL_+20pct,SOL_-20pct,GAS_+20pct,GAS_-20pct --iterations 3
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from gait_envs.optimizers.sweep import Case, run_sweep

TASK = "gait_envs.optimizers.examples:point_mass_min_time"


def cases(count: int, nodes: int) -> list[Case]:
    """``count`` point masses from 0.5 kg up, 1 m each."""
    out = []
    for k in range(count):
        mass = 0.5 + 0.25 * k
        out.append(Case(f"m{mass:g}", {"edits": [{"element": "body", "name": "mass", "field": "mass", "value": mass}],
                                       "distance": 1.0, "n_nodes": nodes}))
    return out


def point_mass_sweep(args: argparse.Namespace, backend: str, out: Path) -> list[tuple[str, float, float]]:
    """(name, case time, minimum time) per point-mass case."""
    records = run_sweep(TASK, cases(args.cases, args.nodes), out, backend=backend, workers=args.workers,
                        progress=False)
    failed = [r["name"] for r in records if r["status"] != "ok"]
    if failed:
        raise SystemExit(f"{backend}: cases failed: {failed}")
    return [(r["name"], r["wall_time"], r["result"]["final_time"]) for r in records]


def sensitivity_sweep(args: argparse.Namespace, backend: str, out: Path) -> list[tuple[str, float, float]]:
    """(name, case time, speed) per sensitivity case."""
    from gait_envs.studies import sensitivity

    parser = argparse.ArgumentParser()
    sensitivity.add_arguments(parser)
    study = parser.parse_args(["--study", "fmax", "--nominal", str(args.sensitivity), "--cases", args.sensitivity_cases,
                               "--optimiser", "fsqp", "--iterations", str(args.iterations), "--max-wall-time", "1e6",
                               "--backend", backend, "--workers", str(args.workers)])
    study.out, study.quick = out, False
    rows = sensitivity.run(study)["cases"]
    failed = [r["name"] for r in rows if r["status"] != "ok"]
    if failed:
        raise SystemExit(f"{backend}: cases failed: {failed}")
    return [(r["name"], r["wall_time"], r["speed"]) for r in rows]


def timed(backend: str, sweep, args: argparse.Namespace, out: Path) -> tuple[float, list[tuple[str, float, float]]]:
    start = time.perf_counter()
    if backend == "ray":
        import ray

        ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
        try:
            rows = sweep(args, backend, out)
        finally:
            ray.shutdown()
    else:
        rows = sweep(args, backend, out)
    return time.perf_counter() - start, rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=8)
    parser.add_argument("--nodes", type=int, default=41, help="odd node count of each point-mass problem")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--sensitivity", type=Path, default=None, metavar="NOMINAL",
                        help="time the sensitivity study's cases from this max-speed output instead")
    parser.add_argument("--sensitivity-cases", default="SOL_+20pct,SOL_-20pct",
                        help="the fmax study's cases to run (with --sensitivity)")
    parser.add_argument("--iterations", type=int, default=3, help="FSQP LPs per sensitivity case")
    args = parser.parse_args()
    if args.sensitivity is not None:
        args.sensitivity = args.sensitivity.resolve()
    sweep = point_mass_sweep if args.sensitivity is None else sensitivity_sweep
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("local", "ray"):
            wall, rows = timed(backend, sweep, args, Path(tmp) / backend)
            results[backend] = (wall, sum(r[1] for r in rows) / len(rows), [(r[0], r[2]) for r in rows])
    for backend, (wall, case, _) in results.items():
        print(f"{backend:5s}: sweep {wall:7.2f} s wall, {case:6.3f} s per case inside the worker")
    (wall_l, case_l, t_l), (wall_r, case_r, t_r) = results["local"], results["ray"]
    what = (f"{len(t_l)} sensitivity cases, {args.iterations} FSQP LPs each" if args.sensitivity is not None
            else f"{args.cases} cases, {args.nodes} nodes")
    print(f"ratio ray / local: sweep wall time {wall_r / wall_l:.2f}, per-case time {case_r / case_l:.2f} "
          f"({what}, {args.workers} workers)")
    if t_l != t_r:
        raise SystemExit(f"the backends disagree: local {t_l}, ray {t_r}")


if __name__ == "__main__":
    main()
