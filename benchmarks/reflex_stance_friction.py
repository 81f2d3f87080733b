"""Is the stance foot's friction resolved by the integrator step?  (docs/model-notes.md, Reflex controller)

Walks the reflex controller to mid-stance, then from that one state integrates 5 ms
with fixed excitations at several RK4 steps.  Prints the whole body's horizontal
momentum change (the impulse the floor really applied) and the impulse of the
contact law sampled at the step starts, with their ratios to the finest step.

    python benchmarks/reflex_stance_friction.py
"""
from __future__ import annotations

import mujoco
import numpy as np

from gait_envs.controllers.reflex import walk
from gait_envs.models import MUSCULO_BIPED, load_model
from gait_envs.models.musculo import MusculoBiped

WALK_TIME = 2.2  # s: the state at this time (single stance of the left leg)
WINDOW = 0.005  # s integrated from it
STEPS = (0.0005, 0.00025, 0.0002, 0.0001, 0.00005)  # s; the last is the reference


def main() -> None:
    model = load_model(MUSCULO_BIPED)
    traj = walk(model, duration=WALK_TIME + 0.01)
    k = int(np.searchsorted(traj["t"], WALK_TIME))
    data = mujoco.MjData(model)
    biped = MusculoBiped(model, data)
    mass = model.body_subtreemass[0]
    rows = []
    for h in STEPS:
        model.opt.timestep = h
        data.qpos[:], data.qvel[:], data.act[:] = traj["qpos"][k], traj["qvel"][k], traj["act"][k]
        data.ctrl[:] = traj["ctrl"][k]
        mujoco.mj_forward(model, data)
        mujoco.mj_subtreeVel(model, data)
        p0 = data.subtree_linvel[0][0] * mass
        sampled = 0.0
        for _ in range(int(round(WINDOW / h))):
            mujoco.mj_forward(model, data)
            sampled += sum(biped.contact_force(s)[0] for s in "RL") * h
            mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        mujoco.mj_subtreeVel(model, data)
        rows.append((h, data.subtree_linvel[0][0] * mass - p0, sampled))
    reference = rows[-1][1]
    print(f"state at t = {traj['t'][k]:.3f} s, vertical GRF R/L {traj['grf'][k, :, 1].round(0)} N")
    print("step [ms]  momentum change [N s]  / finest   contact law at step starts [N s]  / finest")
    for h, dp, sampled in rows:
        print(f"{h * 1e3:8.3f}  {dp:21.4f}  {dp / reference:8.2f}   {sampled:32.4f}  {sampled / reference:8.2f}")


if __name__ == "__main__":
    main()
