"""Small optimal-control problems with closed-form optima, for the sweep runner's tests and
docs: a point mass moved rest-to-rest over ``distance`` in minimum time under |F| <= F_max,
t* = 2 sqrt(distance m / F_max) (bang-bang; RK4 integrates the constant acceleration exactly)."""
from __future__ import annotations

import mujoco
import numpy as np

from gait_envs.models import apply_edits
from gait_envs.optimizers.ipopt import SolverOptions, solve
from gait_envs.optimizers.objectives import FinalTime
from gait_envs.optimizers.problem import ShootingProblem
from gait_envs.optimizers.shooting import Guess, MultipleShooting

POINT_MASS = """
<mujoco model="point_mass"><option timestep="0.01" integrator="RK4" gravity="0 0 0"/>
  <worldbody><body name="mass"><joint name="x" type="slide" axis="1 0 0"/>
    <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body></worldbody>
  <actuator><motor name="F" joint="x" ctrlrange="-1 1"/></actuator>
</mujoco>"""


def point_mass_problem(model: mujoco.MjModel, distance: float, n_nodes: int, *,
                       final_time_bounds: tuple[float, float] = (0.1, 10.0), objective=None) -> ShootingProblem:
    """Rest at x = 0 to rest at x = ``distance`` in minimum time (or with another ``objective`` term,
    e.g. ``ControlEffort()`` over a fixed t_f)."""
    problem = ShootingProblem(model, n_nodes=n_nodes, substeps=4, final_time_bounds=final_time_bounds)
    problem.bound_state("qpos.x", -1.0, distance + 1.5)
    problem.bound_state("qvel.x", -5.0, 5.0)
    for node, x in ((0, 0.0), (-1, distance)):
        problem.fix_state("qpos.x", x, nodes=node)
        problem.fix_state("qvel.x", 0.0, nodes=node)
    problem.add_objective(FinalTime() if objective is None else objective)
    return problem


def line_guess(problem: ShootingProblem, distance: float, final_time: float) -> Guess:
    """Constant speed over ``final_time``, at rest at both ends, no force."""
    n = problem.n_nodes
    t = np.linspace(0.0, final_time, n)
    speed = np.full(n, distance / final_time)
    speed[[0, -1]] = 0.0
    return Guess(final_time, np.column_stack([distance * t / final_time, speed]), np.zeros((n - 1, 1)))


def point_mass_min_time(params: dict) -> dict:
    """Sweep task: ``params`` = {"edits": model edits of POINT_MASS (gait_envs.models.apply_edits),
    "distance": m, "n_nodes": even count of intervals + 1}; returns t_f, the closed form, IPOPT's
    iterations and the defect."""
    model = apply_edits(mujoco.MjModel.from_xml_string(POINT_MASS), params.get("edits", []))
    distance, n_nodes = float(params.get("distance", 1.0)), int(params.get("n_nodes", 21))
    problem = point_mass_problem(model, distance, n_nodes)
    result = solve(MultipleShooting(problem), line_guess(problem, distance, 3.0),
                   SolverOptions(tolerance=1e-10, constraint_tolerance=1e-10, progress=False, checkpoint_every=0))
    force = float(model.actuator_ctrlrange[0, 1] * model.actuator_gear[0, 0])
    return {"final_time": float(result.objective), "iterations": int(result.iterations),
            "max_defect": float(result.max_defect), "converged": bool(result.success),
            "closed_form": float(2.0 * np.sqrt(distance * model.body("mass").mass[0] / force))}
