"""How long the tuned reflex walker walks under other integration schemes of the same model.

The packaged parameters walk 20 s under the model file's RK4 at 0.25 ms; this walks them for
``--duration`` s with the model's integrator and step changed (a model edit) and prints the
time walked, the mean speed and whether it fell (docs/model-notes.md, "Integration of the stiff
modes").

    python benchmarks/reflex_integration.py --duration 6
"""
from __future__ import annotations

import argparse

import mujoco

from gait_envs.controllers.reflex import load_params
from gait_envs.models import MUSCULO_BIPED, load_model
from gait_envs.studies.reflex_tune import score

SCHEMES = (("RK4", 2.5e-4), ("RK4", 1.25e-4), ("RK4", 6.25e-5), ("EULER", 6.25e-5), ("EULER", 3.125e-5))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=6.0, help="seconds to walk (default 6)")
    duration = parser.parse_args().duration
    params = load_params()
    print(f"{'integrator':<10} {'step [ms]':>9} {'walked [s]':>10} {'speed [m/s]':>11} fell")
    for integrator, timestep in SCHEMES:
        model = load_model(MUSCULO_BIPED)
        model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
        model.opt.timestep = timestep
        result = score(model, params, duration)
        print(f"{integrator:<10} {timestep * 1e3:9.4g} {result['walked']:10.3f} {result['speed']:11.3f} {result['fell']}")


if __name__ == "__main__":
    main()
