"""Reproduction studies run by ``gait-reproduce STUDY``.

Each study module defines ``add_arguments(parser)`` (its own options) and
``run(args) -> dict`` (writes ``args.out/summary.json``, ``solution.npz`` and
figures, and returns the summary).  Register a study by adding it here.
"""
STUDIES: dict[str, str] = {
    "jog": "gait_envs.studies.jog",
    "reflex-walk": "gait_envs.studies.reflex_walk",
    "sprint20m": "gait_envs.studies.sprint20m",
}
