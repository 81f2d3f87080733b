"""Each muscle's peak and time-averaged activation over a walking or running stride, per solution.

Thesis §4.3 reads the optimal walks' muscle use off Figs. 4-3 to 4-7: with metabolic effort "knee
muscles HAM, VAS, RF were not activated throughout the stride", and the mean muscle utilisation rises
with the trunk and GRF terms. This prints the activation of each muscle over a fine replay of each
step (``musculo_step.replay``); under bilateral symmetry one step of both legs is one stride of one
leg, so a muscle's peak and mean are taken over both sides' samples.

    python benchmarks/muscle_activity.py results/walking-s20/start/solution.npz DIR/solution.npz [--json FILE]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gait_envs.io import read_solution, write_json
from gait_envs.models.musculo import MUSCLES
from gait_envs.studies import max_speed, walking
from gait_envs.studies.musculo_step import SIDES, replay


def muscle_activity(model, sol: dict) -> dict[str, dict[str, float]]:
    """Per muscle: ``peak`` and ``mean`` activation over the step's fine replay, both sides pooled
    (the mean is the time average, by the trapezoid rule)."""
    fine = replay(model, sol, max_speed.REPLAY_SUBSTEPS)
    t, act = fine["t"], fine["act"]
    out = {}
    for muscle in MUSCLES:
        columns = [model.actuator_actadr[model.actuator(f"{muscle}_{side}").id] + 1 for side in SIDES]
        a = act[:, columns]
        out[muscle] = {"peak": float(a.max()), "mean": float(np.trapezoid(a, t, axis=0).mean() / (t[-1] - t[0]))}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solutions", type=Path, nargs="+", help="solution.npz files of one step each")
    parser.add_argument("--json", type=Path, default=None, help="also write the table here")
    args = parser.parse_args()
    model = walking.walking_model()
    rows = {}
    print(f"{'solution':<60} " + " ".join(f"{m:>11}" for m in MUSCLES) + "   (peak/mean activation)")
    for path in args.solutions:
        rows[str(path)] = activity = muscle_activity(model, read_solution(path))
        print(f"{str(path)[-60:]:<60} " + " ".join(f"{activity[m]['peak']:.3f}/{activity[m]['mean']:.3f}"
                                                  for m in MUSCLES), flush=True)
    if args.json is not None:
        write_json(args.json, rows)


if __name__ == "__main__":
    main()
