"""Integrator accuracy and cost for the SLIP biped in stance with sliding.

From double support at the static penetration, the whole biped slides forward at
3 m/s with the actuators off: the feet decelerate under Coulomb + viscous friction
(eq. 3.13) while the trunk pitches and the leg springs load.  Each integrator
(MuJoCo's semi-implicit Euler, RK4, implicitfast) runs 0.5 s at several
timesteps; the error is the largest deviation of the generalised coordinates
from an RK4 reference at 1e-5 s, sampled every 25 ms (the control period).
Throughput is ``mj_step`` steps per wall second of each integrator, measured in
the same process, with the ratio to RK4 (the model's integrator).  The cost column
is wall time per simulated second at that timestep.  Quoted in docs/model-notes.md.

    python benchmarks/integrator_convergence.py [--steps 20000]
"""
from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.models.slip import SIDES, SlipBiped

INTEGRATORS = {"Euler": mujoco.mjtIntegrator.mjINT_EULER, "RK4": mujoco.mjtIntegrator.mjINT_RK4,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
TIMESTEPS = (2.5e-3, 1e-3, 5e-4, 2.5e-4, 1e-4)  # s, each divides the 25 ms sample period
REFERENCE_TIMESTEP = 1e-5  # s, RK4
DURATION = 0.5  # s
SAMPLE = 0.025  # s
SLIDE_SPEED = 3.0  # m/s


def sliding_stance(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Double support at the static penetration, legs loaded to their static length, sliding forward."""
    biped = SlipBiped(model, mujoco.MjData(model))
    k_leg = model.jnt_stiffness[model.joint("l_R").id]
    penetration = biped.static_penetration(feet=2)
    leg = 1.0 - biped.body_weight / (2 * k_leg)
    qpos, qvel = model.qpos0.copy(), np.zeros(model.nv)
    for side, angle in zip(SIDES, (0.15, -0.15)):
        qpos[model.joint(f"theta_{side}").qposadr[0]] = angle
        qpos[model.joint(f"l_{side}").qposadr[0]] = leg
    qpos[model.joint("y").qposadr[0]] = leg * np.cos(0.15) - penetration
    qvel[model.joint("x").dofadr[0]] = SLIDE_SPEED
    return qpos, qvel


def trajectory(model: mujoco.MjModel, integrator: int, timestep: float) -> np.ndarray:
    """qpos at every sample time over DURATION."""
    model.opt.integrator = integrator
    model.opt.timestep = timestep
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = sliding_stance(model)
    per_sample = round(SAMPLE / timestep)
    samples = [data.qpos.copy()]
    for _ in range(round(DURATION / SAMPLE)):
        mujoco.mj_step(model, data, nstep=per_sample)
        samples.append(data.qpos.copy())
    return np.array(samples)


def throughput(model: mujoco.MjModel, integrator: int, steps: int) -> float:
    """mj_step steps per wall second from the sliding stance, at the model's own timestep."""
    model.opt.integrator = integrator
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = sliding_stance(model)
    mujoco.mj_step(model, data, nstep=100)  # warm-up
    start = time.perf_counter()
    mujoco.mj_step(model, data, nstep=steps)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000, help="mj_step calls per throughput measurement")
    args = parser.parse_args()

    model = load_model(SLIP_BIPED)
    shipped = model.opt.timestep, mujoco.mjtIntegrator(model.opt.integrator).name
    reference = trajectory(load_model(SLIP_BIPED), INTEGRATORS["RK4"], REFERENCE_TIMESTEP)
    trunk_x = model.joint("x").qposadr[0]
    print(f"model: {shipped[1]} at {shipped[0] * 1e3:g} ms; reference RK4 at {REFERENCE_TIMESTEP:g} s; "
          f"hip slides {reference[-1, trunk_x] - reference[0, trunk_x]:.3f} m in {DURATION} s")

    rates = {name: throughput(load_model(SLIP_BIPED), kind, args.steps) for name, kind in INTEGRATORS.items()}
    print(f"{'integrator':>12} {'steps/s':>10} {'vs RK4':>7}")
    for name, rate in rates.items():
        print(f"{name:>12} {rate:10.0f} {rate / rates['RK4']:7.2f}")

    print(f"\n{'integrator':>12} {'dt [ms]':>8} {'max |dq| [m|rad]':>17} {'hip x error [m]':>16} "
          f"{'wall ms per sim s':>18}")
    for name, kind in INTEGRATORS.items():
        for dt in TIMESTEPS:
            with np.errstate(invalid="ignore", over="ignore"):
                run = trajectory(load_model(SLIP_BIPED), kind, dt)
                error = np.abs(run - reference).max()
                hip_x = np.abs(run[:, trunk_x] - reference[:, trunk_x]).max()
            error_text = f"{error:17.2e}" if np.isfinite(error) else f"{'diverged':>17}"
            hip_text = f"{hip_x:16.2e}" if np.isfinite(hip_x) else f"{'diverged':>16}"
            print(f"{name:>12} {dt * 1e3:8.2f} {error_text} {hip_text} {1e3 / (rates[name] * dt):18.1f}")


if __name__ == "__main__":
    main()
