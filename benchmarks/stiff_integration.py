"""Integration schemes for the stiff contact and fibre dynamics: accuracy and cost against
the model files' RK4 (issue 10).

For each trajectory, every ``--every``-th interval is re-integrated from its node with its
held control by each scheme, and the end state is compared with RK4 at an 8x finer step
(re-anchoring at every node keeps an unstable gait from amplifying the error: this is pure
integration error of one interval).  The schemes are MuJoCo's RK4 and semi-implicit Euler,
each with or without the native stiffness filter (``z0``: gait_envs/native/stiffness.c).
Speed is the wall time of the same replays relative to the model file's own scheme, in the
same process: > 1 is faster, i.e. that many times the simulated seconds per wall second.

    python benchmarks/stiff_integration.py                       # jog + a 3 s reflex walk
    python benchmarks/stiff_integration.py results/jog/solution.npz --every 1
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from gait_envs.io import read_solution
from gait_envs.models import load_filtered_model, load_model
from interval_convergence import interval_end  # benchmarks/, beside this script

REPO = Path(__file__).resolve().parents[1]
# (integrator, step as a fraction of the file's step, stiffness limit z0 or None)
SCHEMES = (
    ("RK4", 0.5, None), ("RK4", 2.0, None),
    ("RK4", 1.0, 2.0), ("RK4", 2.0, 2.0), ("RK4", 2.0, 2.5), ("RK4", 4.0, 2.0),
    ("Euler", 0.25, None), ("Euler", 0.5, None), ("Euler", 0.5, 1.0), ("Euler", 1.0, 1.0),
)


def replay(model, sol, intervals, timestep: float) -> tuple[list[np.ndarray], float]:
    """End states of ``intervals`` and the wall time [s] they took."""
    data = mujoco.MjData(model)
    start = time.perf_counter()
    with np.errstate(all="ignore"):
        ends = [interval_end(model, data, sol, i, timestep) for i in intervals]
    return ends, time.perf_counter() - start


def scheme_model(name: str, integrator: str, z0: float | None) -> mujoco.MjModel:
    model = load_model(name) if z0 is None else load_filtered_model(name, z0)
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    return model


def error_row(ends, reference) -> dict:
    err = np.array([np.abs(e - r).max() for e, r in zip(ends, reference)])
    err[~np.isfinite(err)] = np.inf
    return {"max": err.max(), "median": np.median(err), "above": np.mean(err > 1e-3)}


def study(path: Path, every: int) -> None:
    sol = read_solution(path)
    name = str(sol["model"])
    own = float(np.median(sol["timestep"]))
    intervals = range(0, len(sol["t"]) - 1, every)
    base = load_model(name)
    file_integrator = mujoco.mjtIntegrator(base.opt.integrator).name.removeprefix("mjINT_")
    reference, _ = replay(base, sol, intervals, own / 8)
    ends, base_wall = replay(base, sol, intervals, own)
    rows = [(f"{file_integrator} (model file)", own, error_row(ends, reference), 1.0)]
    for integrator, factor, z0 in SCHEMES:
        ends, wall = replay(scheme_model(name, integrator, z0), sol, intervals, own * factor)
        label = integrator + (f" + filter z0={z0:g}" if z0 else "")
        rows.append((label, own * factor, error_row(ends, reference), base_wall / wall))
    print(f"\n{path}: {len(intervals)} intervals of {name} ({sol['t'][1] - sol['t'][0]:.4g} s each), "
          f"reference RK4 at {own / 8 * 1e3:.4g} ms")
    print(f"{'scheme':28s} {'step [ms]':>9} {'max |dx|':>9} {'median':>9} {'> 1e-3':>7} {'speed':>6}")
    for label, step, err, speed in rows:
        print(f"{label:28s} {step * 1e3:9.4g} {err['max']:9.2e} {err['median']:9.2e} "
              f"{err['above']:7.1%} {speed:6.2f}")


def reflex_walk(folder: Path) -> Path:
    """A 3 s reflex walk of the muscle model (its solution.npz)."""
    subprocess.run([sys.executable, "-c", "from gait_envs.cli import main; main()", "reflex-walk", "--duration", "3",
                    "--out", str(folder)], check=True, stdout=subprocess.DEVNULL)
    return folder / "solution.npz"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solutions", nargs="*", type=Path,
                        help="solution.npz files (default: results/jog and a fresh 3 s reflex walk)")
    parser.add_argument("--every", type=int, default=3, help="use every k-th interval (default 3)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        paths = args.solutions or [REPO / "results/jog/solution.npz", reflex_walk(Path(tmp) / "walk")]
        for path in paths:
            study(path, args.every)


if __name__ == "__main__":
    main()
