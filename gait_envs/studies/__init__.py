"""Reproduction studies run by ``gait-reproduce STUDY``.

Each study module defines ``add_arguments(parser)`` (its own options) and
``run(args) -> dict`` (writes ``args.out/summary.json``, ``solution.npz`` and
figures, and returns the summary).  Register a study by adding it here, with the
one-line description that ``gait-reproduce --help`` shows without importing it.
"""
from typing import NamedTuple


class Study(NamedTuple):
    module: str
    description: str


STUDIES: dict[str, Study] = {
    "jog": Study("gait_envs.studies.jog", "PD jog of the SLIP biped from rest over 20 m (thesis §3.2.5)"),
    "reflex-walk": Study("gait_envs.studies.reflex_walk",
                         "Geyer & Herr reflex walking of the musculoskeletal biped (thesis §4.2.3)"),
    "max-speed": Study("gait_envs.studies.max_speed",
                       "maximum-speed periodic sprint of the musculoskeletal biped by direct multiple shooting "
                       "(thesis Ch. 5)"),
    "sensitivity": Study("gait_envs.studies.sensitivity",
                         "maximum-speed sensitivity to plantarflexor parameters (thesis Ch. 5) or to each muscle's "
                         "F_max (Ch. 6), on the sweep runner"),
    "walking": Study("gait_envs.studies.walking",
                     "optimal walking at 1.306 m/s under an effort, trunk and GRF criterion (thesis Ch. 4, eq. 4.3); "
                     "--all: the twelve, on the sweep runner"),
    "sprint20m": Study("gait_envs.studies.sprint20m",
                       "time-optimal 20 m sprint of the SLIP biped by direct multiple shooting (thesis Ch. 3)"),
}
