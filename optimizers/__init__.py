"""Direct multiple-shooting trajectory optimisation on gait_envs' MuJoCo models.

Declare a ``ShootingProblem`` (model, nodes, bounds, objective, constraints),
transcribe it with ``MultipleShooting`` and ``solve`` it with IPOPT; or give a factory of
such problems to a ``StageDriver``, which solves it in stages that shrink t_f, each ended
by a Newton projection onto the constraints (``optimizers.driver``).
"""
from gait_envs.optimizers.driver import (ProblemFactory, ProjectedStart, StagedSolution, StageDriver, StageSettings,
                                         Verification, project_result, substeps_for)
from gait_envs.optimizers.ipopt import SolveResult, SolverOptions, solve
from gait_envs.optimizers.objectives import (AverageSpeed, ControlEffort, Displacement, FinalTime, MeanVelocity,
                                             SquaredStateIntegral)
from gait_envs.optimizers.problem import ShootingProblem, StateLayout, SymmetryMapping
from gait_envs.optimizers.shooting import (Guess, MultipleShooting, resample, solution_arrays, solution_guess,
                                          solution_substeps)

__all__ = [
    "AverageSpeed", "ControlEffort", "Displacement", "FinalTime", "Guess", "MeanVelocity", "MultipleShooting",
    "ProblemFactory", "ProjectedStart", "ShootingProblem", "SolveResult", "SolverOptions", "SquaredStateIntegral",
    "StageDriver", "StageSettings", "StagedSolution", "StateLayout", "SymmetryMapping", "Verification", "project_result",
    "resample", "solution_arrays", "solution_guess", "solution_substeps", "solve", "substeps_for",
]
