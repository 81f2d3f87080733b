"""Direct multiple-shooting trajectory optimisation on gait_envs' MuJoCo models.

Declare a ``ShootingProblem`` (model, nodes, bounds, objective, constraints),
transcribe it with ``MultipleShooting`` and ``solve`` it with IPOPT.
"""
from optimizers.ipopt import SolveResult, SolverOptions, solve
from optimizers.objectives import AverageSpeed, ControlEffort, Displacement, FinalTime
from optimizers.problem import ShootingProblem, StateLayout, SymmetryMapping
from optimizers.shooting import Guess, MultipleShooting, resample, solution_arrays

__all__ = [
    "AverageSpeed", "ControlEffort", "Displacement", "FinalTime", "Guess", "MultipleShooting",
    "ShootingProblem", "SolveResult", "SolverOptions", "StateLayout", "SymmetryMapping",
    "resample", "solution_arrays", "solve",
]
