"""Loophole audit of any SLIP solution.npz (an optimum, the jog, an RL episode): replayed at a
fifth of its step, the floor's largest pull, the largest excess over the friction cone and the
impulse beyond it, and the start (``gait_envs.gait.contact_audit``).

    python benchmarks/contact_audit.py results/rl/sprint20m_ppo/solution.npz results/rl/sprint20m_sac/solution.npz
"""
from __future__ import annotations

import argparse

from gait_envs.gait import REPLAY_SUBSTEPS, contact_audit, resimulate
from gait_envs.io import read_solution
from gait_envs.models import load_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solutions", nargs="+", help="solution.npz files of the SLIP biped")
    for path in parser.parse_args().solutions:
        sol = read_solution(path)
        model = load_model(str(sol["model"]))
        audit = contact_audit(model, resimulate(model, sol, substeps=REPLAY_SUBSTEPS))
        print(path)
        for key, value in audit.items():
            print(f"  {key:36s} {value: .4g}")


if __name__ == "__main__":
    main()
