"""Direct multiple-shooting trajectory optimisation on gait_envs' MuJoCo models.

Declare a ``ShootingProblem`` (model, nodes, bounds, objective, constraints),
transcribe it with ``MultipleShooting`` and ``solve`` it with IPOPT.
"""
from gait_envs.optimizers.ipopt import SolveResult, SolverOptions, solve
from gait_envs.optimizers.objectives import AverageSpeed, ControlEffort, Displacement, FinalTime
from gait_envs.optimizers.problem import ShootingProblem, StateLayout, SymmetryMapping
from gait_envs.optimizers.shooting import Guess, MultipleShooting, resample, solution_arrays

__all__ = [
    "AverageSpeed", "ControlEffort", "Displacement", "FinalTime", "Guess", "MultipleShooting",
    "ShootingProblem", "SolveResult", "SolverOptions", "StateLayout", "SymmetryMapping",
    "resample", "solution_arrays", "solve",
]
