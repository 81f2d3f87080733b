"""Ray against the local process pool on the same sweep, in this process.

Runs one sweep of minimum-time point-mass problems (``optimizers.examples.point_mass_min_time``,
each case a mass edit, IPOPT to 1e-10) with ``--backend local`` and then with ``--backend ray``
(a Ray cluster started here with ``--workers`` CPUs), each into its own empty folder, and prints
each backend's wall time (start-up included: the process pool's spawn, ``ray.init``), the mean
case time inside the workers, and the ratios ray / local.  The results must agree case by case
(the same deterministic solve), else it exits non-zero.  Run it from outside the source tree,
as the Ray test does, so that Ray's workers import the installed package:

    cd /tmp && python /path/to/benchmarks/sweep_backends.py [--cases 8] [--nodes 41] [--workers 2]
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


def timed(backend: str, todo: list[Case], out: Path, workers: int) -> tuple[float, list[dict]]:
    start = time.perf_counter()
    if backend == "ray":
        import ray

        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        try:
            records = run_sweep(TASK, todo, out, backend="ray", workers=workers, progress=False)
        finally:
            ray.shutdown()
    else:
        records = run_sweep(TASK, todo, out, backend="local", workers=workers, progress=False)
    return time.perf_counter() - start, records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=8)
    parser.add_argument("--nodes", type=int, default=41, help="odd node count of each point-mass problem")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    todo = cases(args.cases, args.nodes)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("local", "ray"):
            wall, records = timed(backend, todo, Path(tmp) / backend, args.workers)
            failed = [r["name"] for r in records if r["status"] != "ok"]
            if failed:
                raise SystemExit(f"{backend}: cases failed: {failed}")
            results[backend] = (wall, sum(r["wall_time"] for r in records) / len(records),
                                [r["result"]["final_time"] for r in records])
    for backend, (wall, case, _) in results.items():
        print(f"{backend:5s}: sweep {wall:7.2f} s wall, {case:6.3f} s per case inside the worker")
    (wall_l, case_l, t_l), (wall_r, case_r, t_r) = results["local"], results["ray"]
    print(f"ratio ray / local: sweep wall time {wall_r / wall_l:.2f}, per-case time {case_r / case_l:.2f} "
          f"({args.cases} cases, {args.nodes} nodes, {args.workers} workers)")
    if t_l != t_r:
        raise SystemExit(f"the backends disagree: local {t_l}, ray {t_r}")


if __name__ == "__main__":
    main()
