"""One periodic step of the musculoskeletal biped under bilateral symmetry (thesis Ch. 4-6):
the declaration the max-speed sprint and the walking optimisations share.

n nodes, piecewise-constant excitations, free t_f; the last node is the first one mirrored
(right leg's states onto the left's and back), every state but x; Appendix B's bounds.
A study adds its objective and its own constraints (e.g. an average speed) to the problem.
"""
from __future__ import annotations

import numpy as np

from gait_envs.models import SIDES
from gait_envs.models.musculo import MUSCLES
from gait_envs.optimizers import ShootingProblem, StateLayout, SymmetryMapping

DEG = np.pi / 180.0  # rad per degree (the thesis' d2r)
VELOCITY_BOUND = 25.0  # |generalised velocity| (m/s, rad/s), Appendix B: never active, for scaling
FIBRE_BOUNDS = (0.25, 1.35)  # x l_opt, Appendix B
ACTIVATION_BOUNDS = (0.01, 1.0)  # activations and excitations, Ch. 5 and Appendix B
HIP_HEIGHT = (0.85, 1.0)  # m, Appendix B LB/UB of y
TRUNK_ANGLE = (-120.0 * DEG, 120.0 * DEG)
# Appendix B's LB/UB of the leg angles are printed in Geyer & Herr's convention, as Table B-1 is
# (docs/model-notes.md, "Sign conflict in Appendix B"): ankle -20..40 deg, knee -150..0 deg,
# hip -100..30 deg there; mirrored for ankle and hip into the model's convention:
LEG_ANGLES = {"ankle": (-40.0 * DEG, 20.0 * DEG), "knee": (-150.0 * DEG, 0.0), "hip": (-30.0 * DEG, 100.0 * DEG)}
X_START_BOUND = -0.1  # m, LB of x; its UB is twice the guess' step length


def symmetry(layout: StateLayout) -> SymmetryMapping:
    """Swaps each right joint and muscle with its left twin (qpos, qvel, act); the planar body
    mirrors without sign changes."""
    right, left = SIDES
    pairs = [(f"{j}_{right}", f"{j}_{left}") for j in LEG_ANGLES]
    pairs += [(f"{m}_{right}", f"{m}_{left}") for m in MUSCLES]
    return SymmetryMapping.from_pairs(layout, pairs)


def state_bounds(problem: ShootingProblem, step_length: float) -> None:
    """Appendix B's bounds on every state of every node."""
    if not (np.isfinite(step_length) and step_length > 0):
        raise ValueError(f"step_length must be a positive number of metres, got {step_length!r}")
    model, layout = problem.model, problem.layout
    problem.bound_state("qpos.x", X_START_BOUND, 2.0 * step_length)
    problem.bound_state("qpos.y", *HIP_HEIGHT)
    problem.bound_state("qpos.theta_t", *TRUNK_ANGLE)
    for joint, (lo, hi) in LEG_ANGLES.items():
        for side in SIDES:
            problem.bound_state(f"qpos.{joint}_{side}", lo, hi)
    for name in layout.state_names:
        if name.startswith("qvel."):
            problem.bound_state(name, -VELOCITY_BOUND, VELOCITY_BOUND)
    for a in range(model.nu):
        muscle = model.actuator(a).name
        l_opt = float(model.actuator_gainprm[a, 1])
        problem.bound_state(f"act.{muscle}[0]", FIBRE_BOUNDS[0] * l_opt, FIBRE_BOUNDS[1] * l_opt)
        problem.bound_state(f"act.{muscle}[1]", *ACTIVATION_BOUNDS)
        problem.bound_control(muscle, *ACTIVATION_BOUNDS)


def step_problem(model, *, n_nodes: int, substeps: int, step_length: float,
                 final_time_bounds: tuple[float, float]) -> ShootingProblem:
    """The periodic symmetric step with Appendix B's bounds; x starts at 0 (the step is
    translation-invariant otherwise).  No objective yet."""
    problem = ShootingProblem(model, n_nodes=n_nodes, substeps=substeps, final_time_bounds=final_time_bounds)
    state_bounds(problem, step_length)
    problem.fix_state("qpos.x", 0.0, nodes=0)
    problem.add_periodicity(symmetry(problem.layout), exclude=("qpos.x",))
    return problem
