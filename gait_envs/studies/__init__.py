"""Reproduction studies run by ``gait-reproduce STUDY``.

Each study module defines ``add_arguments(parser)`` (its own options) and
``run(args) -> dict`` (writes ``args.out/summary.json``, ``solution.npz`` and
figures, and returns the summary).  Register a study by adding it here.
"""
STUDIES: dict[str, str] = {
    "jog": "gait_envs.studies.jog",
}
