"""Does the reflex walk lean on the passive knee stop?  One step of the tuned reflex walk (the
max-speed chain's first guess) replayed at the model's own step and audited like an optimum.

Prints the step's gait measures, the largest knee angles, the share of the step each knee spends
past the stop (the MJCF's range, +5 deg) and the stop's largest moment beside the knee's total
moment at that instant (docs/model-notes.md, "Maximum-speed sprint").

    python benchmarks/reflex_knee_stop.py
"""
from __future__ import annotations

import numpy as np

from gait_envs.models import MUSCULO_BIPED, load_model
from gait_envs.studies.max_speed import walk_step
from gait_envs.studies.musculo_step import loophole_audit, replay, step_measures


def main() -> None:
    model = load_model(MUSCULO_BIPED)
    t, states, ctrl = walk_step(model)
    nq, nv = model.nq, model.nv
    step = {"t": t, "qpos": states[:, :nq], "qvel": states[:, nq:nq + nv], "act": states[:, nq + nv:],
            "ctrl": ctrl, "timestep": np.full(len(t) - 1, model.opt.timestep)}
    fine = replay(model, step, 1)
    m = step_measures(model, step, fine)
    audit = loophole_audit(model, fine)
    print(f"step: {m['speed']:.3f} m/s, SL {m['stride_length']:.2f} m, SF {m['stride_frequency']:.2f} Hz, "
          f"peak GRF {m['peak_grf_bw']:.2f} BW, floor pull down to {audit['min_vertical_grf_n']:.2f} N")
    joints = list(fine["leg_joints"])
    for side in ("R", "L"):
        k = joints.index(f"knee_{side}")
        angle = fine["qpos"][:, model.joint(f"knee_{side}").qposadr[0]]
        stop = fine["stop_moment"][:, k]
        worst = int(np.argmax(np.abs(stop)))
        print(f"knee_{side}: max {np.degrees(angle.max()):+.1f} deg (Appendix B bound 0, stop from "
              f"{np.degrees(model.jnt_range[model.joint(f'knee_{side}').id, 1]):+.0f}), past the stop "
              f"{100 * np.mean(stop != 0):.0f} % of the step, stop moment up to {abs(stop[worst]):.1f} N m "
              f"(knee moment then {fine['moment'][worst, k]:.1f} N m)")


if __name__ == "__main__":
    main()
