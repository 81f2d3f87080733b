"""Gait measures and loophole audit of any symmetric step of the musculoskeletal biped (a walking or
max-speed solution.npz, on its foot contact: ``--contact walk``, eleven points a foot, or ``sprint``,
heel and ball): replayed at the studies' fine step, a row per file with the stride, the peak
vertical GRF, the landings of a foot per stride, the swinging toe's brush of the floor
(``musculo_step.swing_brush``), the mechanical rate (eq. 4.5's joint work per body mass and second),
and the audit's floor pull and friction beyond the cone.

    python benchmarks/step_audit.py results/walking-s20/start/solution.npz results/walking-s20/runs/*/solution.npz
    python benchmarks/step_audit.py --contact sprint results/max-speed-jog-s31-fsqp-rounds/solution.npz
"""
from __future__ import annotations

import argparse
from pathlib import Path

from gait_envs.io import read_solution
from gait_envs.models import load_model
from gait_envs.models.musculo import MUSCULO_BIPED, set_contact_points
from gait_envs.studies import max_speed
from gait_envs.studies.musculo_step import loophole_audit, replay, step_measures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solutions", nargs="+", type=Path, help="solution.npz files of one symmetric step")
    parser.add_argument("--contact", choices=("walk", "sprint"), default="walk",
                        help="foot contact points: walking's eleven a foot, or the sprint's heel and ball")
    args = parser.parse_args()
    model = load_model(MUSCULO_BIPED)
    set_contact_points(model, args.contact)
    print(f"{'SL [m]':>7} {'SF [Hz]':>7} {'GRF [BW]':>8} {'landings':>8} {'brush [ms]':>10} {'brush [BW]':>10} "
          f"{'brush Fx [N s]':>14} {'mech [W/kg]':>11} {'pull [N]':>8} {'cone [N]':>8}  file")
    for path in args.solutions:
        sol = read_solution(path)
        if str(sol["model"]) != MUSCULO_BIPED:
            parser.error(f"{path} is a step of {sol['model']}, not of {MUSCULO_BIPED}")
        fine = replay(model, sol, max_speed.REPLAY_SUBSTEPS)
        m, audit = step_measures(model, sol, fine), loophole_audit(model, fine)
        print(f"{m['stride_length']:>7.3f} {m['stride_frequency']:>7.3f} {m['peak_grf_bw']:>8.2f} "
              f"{m['touchdowns_per_stride']:>8d} {1e3 * m['brush_time']:>10.1f} {m['brush_peak_grf_bw']:>10.3f} "
              f"{m['brush_horizontal_impulse']:>14.2f} {m['mechanical_rate']:>11.3f} {-audit['min_vertical_grf_n']:>8.2f} "
              f"{audit['max_friction_cone_excess_n']:>8.2f}  {path}", flush=True)


if __name__ == "__main__":
    main()
