"""The stiffest mode of a heel-and-ball step at its nodes and between them, against RK4's limit
at the step's own integration step.

The heel strike's load peak falls between nodes, so a step chosen from the nodes alone can be
past RK4's stability limit inside an interval (docs/model-notes.md, "Maximum-speed sprint").
``max_speed.stable_substeps`` samples the intervals for this reason; this prints what it sees.

    python benchmarks/impact_stiffness.py results/max-speed/run/solution.npz
"""
from __future__ import annotations

import argparse

import numpy as np

from gait_envs.io import read_solution
from gait_envs.optimizers import solution_guess
from gait_envs.optimizers.stability import RK4_LIMIT, stiffest_rates
from gait_envs.studies.max_speed import STIFFNESS_SAMPLES, interval_samples, sprint_model, stable_substeps


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("solution", help="a max-speed stage's solution.npz (heel and ball contact)")
    args = parser.parse_args(argv)
    sol = read_solution(args.solution)
    model = sprint_model()
    guess = solution_guess(sol)
    h = np.asarray(sol["timestep"], dtype=float)  # each interval's RK4 step
    nodes = stiffest_rates(model, guess.states, guess.controls)
    states, controls = interval_samples(model, guess, h)
    inside = stiffest_rates(model, states, controls)
    worst = int(np.argmax(inside))
    j = worst // STIFFNESS_SAMPLES
    node_h = np.append(h, h[-1])  # the last node takes the last interval's step
    print(f"{args.solution}: RK4 steps {h.min() * 1e3:.4f}-{h.max() * 1e3:.4f} ms, {len(nodes)} nodes, "
          f"{len(inside)} points between them")
    print(f"stiffest rate at the nodes {nodes.max():.0f} 1/s (h|lambda| / {RK4_LIMIT} = "
          f"{np.max(node_h * nodes) / RK4_LIMIT:.2f} at most); between them {inside.max():.0f} 1/s (= "
          f"{h[j] * inside.max() / RK4_LIMIT:.2f}, in the interval from t = {j * guess.final_time / len(h):.3f} s); "
          f"{np.mean(np.repeat(h, STIFFNESS_SAMPLES) * inside > RK4_LIMIT):.1%} of those points are past the limit")
    for fraction in (0.5, 0.25):
        finer = stiffest_rates(model, *interval_samples(model, guess, fraction * h))
        ratio = np.max(np.repeat(h, STIFFNESS_SAMPLES) * finer) / RK4_LIMIT
        print(f"between the nodes integrated at {fraction:g} x the step: stiffest rate {finer.max():.0f} 1/s "
              f"(h|lambda| / {RK4_LIMIT} at the step = {ratio:.2f} at most)")
    substeps = stable_substeps(model, guess, len(guess.states))
    steps = guess.final_time / ((len(guess.states) - 1) * substeps)
    print(f"max_speed.stable_substeps: {substeps.min()}-{substeps.max()} RK4 steps per interval "
          f"({steps.min() * 1e3:.4f}-{steps.max() * 1e3:.4f} ms), {substeps.sum()} in all")

if __name__ == "__main__":
    main()
