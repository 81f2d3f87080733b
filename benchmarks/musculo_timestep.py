"""Integrator and timestep of the musculoskeletal biped: error against a fine reference.

Two scenes of 0.4 s: quiet stance from the standing state at constant excitation
0.05, and a landing from a 5 cm drop at excitation 0.2.  Prints, per integrator and
timestep, the largest deviation of joint angles [rad], fibre lengths [mm] and
vertical GRF [N] from RK4 at 0.05 ms, and whether the run stayed finite.

    python benchmarks/musculo_timestep.py
"""
from __future__ import annotations

import mujoco
import numpy as np

from gait_envs.models import load_model
from gait_envs.models.musculo import MUSCULO_BIPED, MusculoBiped, start_standing

DURATION = 0.4  # s
SAMPLE = 0.01  # s between compared samples
SCENES = {"stance": (0.0, 0.05), "drop 5 cm": (0.05, 0.2)}  # (drop height [m], excitation)


def run(integrator: str, timestep: float, drop: float, excitation: float) -> np.ndarray:
    model = load_model(MUSCULO_BIPED)
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
    model.opt.timestep = timestep
    data = mujoco.MjData(model)
    biped = MusculoBiped(model, data)
    start_standing(model, data, excitation, drop)
    per_sample = int(round(SAMPLE / timestep))
    rows = []
    for _ in range(int(round(DURATION / SAMPLE))):
        mujoco.mj_step(model, data, nstep=per_sample)
        mujoco.mj_forward(model, data)
        grf = biped.contact_force("R")[1] + biped.contact_force("L")[1]
        rows.append(np.concatenate([data.qpos[2:], 1e3 * biped.fiber_lengths, [grf]]))
    return np.array(rows)


def main() -> None:
    for scene, (drop, excitation) in SCENES.items():
        reference = run("RK4", 5e-5, drop, excitation)
        print(f"{scene}: peak vertical GRF {reference[:, -1].max():.0f} N")
        for integrator in ("RK4", "EULER", "IMPLICITFAST"):
            for timestep in (1e-3, 5e-4, 2.5e-4):
                with np.errstate(all="ignore"):
                    r = run(integrator, timestep, drop, excitation)
                err = np.abs(r - reference)
                finite = bool(np.all(np.isfinite(r)))
                print(f"  {integrator:12s} {1e3 * timestep:5.2f} ms  finite={finite!s:5s} "
                      f"angle {err[:, :7].max():.2e} rad  fibre {err[:, 7:-1].max():.2e} mm  GRF {err[:, -1].max():.2e} N")


if __name__ == "__main__":
    main()
