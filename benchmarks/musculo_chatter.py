"""Does an integrator chatter on the musculoskeletal biped's quiet stance?

0.5 s of open-loop standing at excitation 0.05 (the scene of
``tests/test_musculo_model.py::test_quiet_stance_bounded_and_smooth``), per integrator and
step: the number of steps on which the change of total vertical GRF flips sign (chatter
flips on nearly every step), the largest change per step [BW], and mj_step/s of each;
"+ filter" rows run the native stiffness filter (``load_filtered_model``, limit z0).

    python benchmarks/musculo_chatter.py
"""
from __future__ import annotations

import time

import mujoco
import numpy as np

from gait_envs.models import load_filtered_model, load_model
from gait_envs.models.musculo import MUSCULO_BIPED, MusculoBiped, standing_state

DURATION = 0.5  # s
EXCITATION = 0.05


SCHEMES = (  # integrator, step [s], stiffness limit z0 or None
    ("RK4", 5e-4, None), ("RK4", 2.5e-4, None), ("EULER", 5e-4, None), ("EULER", 2.5e-4, None),
    ("EULER", 6.25e-5, None), ("RK4", 5e-4, 2.0), ("EULER", 2.5e-4, 1.0), ("EULER", 1.25e-4, 1.0),
)


def stance(integrator: str, timestep: float, z0: float | None = None) -> tuple[int, int, float, float]:
    model = load_model(MUSCULO_BIPED) if z0 is None else load_filtered_model(MUSCULO_BIPED, z0)
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
    model.opt.timestep = timestep
    data = mujoco.MjData(model)
    biped = MusculoBiped(model, data)
    data.qpos[:], data.qvel[:], data.act[:] = standing_state(model, EXCITATION)
    data.ctrl[:] = EXCITATION
    grf, wall = [], 0.0
    for _ in range(int(round(DURATION / timestep))):
        start = time.perf_counter()
        mujoco.mj_step(model, data)
        wall += time.perf_counter() - start
        mujoco.mj_forward(model, data)
        grf.append(biped.contact_force("R")[1] + biped.contact_force("L")[1])
    change = np.diff(np.array(grf) / biped.body_weight)
    moving = change[np.abs(change) > 1e-4]
    flips = int(np.sum(np.diff(np.sign(moving)) != 0))
    return flips, len(change), float(np.abs(change).max()), len(grf) / wall


def main() -> None:
    print(f"{'integrator':<21} {'step [ms]':>9} {'dGRF sign flips':>16} {'max |dGRF| [BW]':>16} {'mj_step/s':>10}")
    for integrator, timestep, z0 in SCHEMES:
        flips, steps, largest, rate = stance(integrator, timestep, z0)
        label = integrator + (f" + filter z0={z0:g}" if z0 else "")
        print(f"{label:<21} {timestep * 1e3:9.4g} {flips:>7}/{steps:<8} {largest:16.4f} {rate:10.0f}")


if __name__ == "__main__":
    main()
