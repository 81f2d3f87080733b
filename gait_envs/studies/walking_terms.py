"""The terms of the thesis' walking objective (eq. 4.3),

    J = w1 eps + w2 (1/n) sum_i theta_t,i^2 [deg^2] + w3 (1/(2n)) sum_i sum_feet GRF_y,i^4 [BW^4],

with the effort eps one of eq. 4.4 (activations), 4.5 (joint mechanical work) and 4.7
(Umberger metabolic energy).  Activations and the trunk angle are NLP states, so eps1 and the
trunk term are CasADi expressions with exact derivatives.  Contact forces, muscle moments and
metabolic rates are computed by the model's native callbacks, so those terms read them at the
nodes through ``optimizers.readouts.NodeReadout`` (central-difference Jacobians, Gauss-Newton
Hessians).  Quadratures are over the nodes, as the thesis' node sums are (docs/model-notes.md,
"Walking objective").
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np

from gait_envs import muscle as hill
from gait_envs.models import SIDES, body_mass, body_weight
from gait_envs.models.musculo import LEG_JOINTS, MusculoBiped
from gait_envs.optimizers import ShootingProblem
from gait_envs.optimizers.objectives import Variables
from gait_envs.optimizers.readouts import NodeReadout, input_scales, node_values

EFFORTS = ("activation", "mechanical", "metabolic")  # eps1 (eq. 4.4), eps2 (eq. 4.5), eps3 (eq. 4.7)
POWER_SMOOTHING = 0.1  # W: |p| is taken as sqrt(p^2 + c^2) - c in eq. 4.5 (|p| is not differentiable at 0)
LEG_JOINT_NAMES = tuple(f"{j}_{s}" for s in SIDES for j in LEG_JOINTS)


class _PhysicsReadout:
    """A read(model, data) through a ``MusculoBiped`` of that data (made once per data)."""

    def __init__(self):
        self._physics: MusculoBiped | None = None

    def physics(self, model: mujoco.MjModel, data: mujoco.MjData) -> MusculoBiped:
        if self._physics is None or self._physics.data is not data:
            self._physics = MusculoBiped(model, data)
        return self._physics


class VerticalFootForces(_PhysicsReadout):
    """(right, left) vertical ground reaction force on each foot [N]."""

    def __call__(self, model, data) -> np.ndarray:
        physics = self.physics(model, data)
        return np.array([physics.contact_force(side)[1] for side in SIDES])


class LegMuscleMoments:
    """Muscle moments about the six leg joints (``LEG_JOINT_NAMES``) [N m]: the actuated tendons'
    generalised forces (passive joint moments are elastic, not the muscles' work)."""

    def __init__(self):
        self._dofs: np.ndarray | None = None  # looked up once: this runs at every finite-difference point

    def __call__(self, model, data) -> np.ndarray:
        if self._dofs is None:
            self._dofs = np.array([model.joint(j).dofadr[0] for j in LEG_JOINT_NAMES])
        return data.qfrc_actuator[self._dofs]


class WholeBodyMetabolicRate(_PhysicsReadout):
    """Whole-body metabolic rate [W/kg], the integrand of eq. 4.7 (``energy.whole_body_rate``)."""

    def __call__(self, model, data) -> np.ndarray:
        return np.array([self.physics(model, data).metabolic_rate()])


def _step_length(v: Variables) -> ca.MX:
    k = v.problem.layout.state("qpos.x")
    return v.states[-1, k] - v.states[0, k]


def _trapezoid(values: ca.MX, h: ca.MX) -> ca.MX:
    """Trapezoid rule of node values (n, 1) at spacing h."""
    return h * (ca.sum1(values) - 0.5 * (values[0] + values[-1]))


@dataclass(frozen=True)
class ActivationEffort:
    """eps1 (eq. 4.4) = (1/(h sum V)) sum_m V_m int a_m^2 dt, V_m the muscle volume (F_max/sigma
    l_opt, from the MJCF) and h the interval duration; the integral is the trapezoid rule over the
    node activations, so eps1 is the trapezoid sum of the volume-weighted squared activations."""

    def expression(self, v: Variables) -> ca.MX:
        p = hill.parameters(v.problem.model)
        volume = p.f_max * p.l_opt
        names = [f"act.{v.problem.model.actuator(int(a)).name}[1]" for a in p.actuator]
        columns = [v.problem.layout.state(n) for n in names]
        weighted = (v.states[:, columns] ** 2) @ ca.DM(volume / volume.sum())
        return _trapezoid(weighted, 1.0)


@dataclass(frozen=True)
class TrunkAngleTerm:
    """(1/n) sum_i theta_t,i^2, the trunk angle from the vertical in degrees at the nodes (eq. 4.3)."""

    def expression(self, v: Variables) -> ca.MX:
        theta = np.degrees(1.0) * v.states[:, v.problem.layout.state("qpos.theta_t")]
        return ca.sumsqr(theta) / v.problem.n_nodes


class VerticalGrfTerm:
    """(1/(2n)) sum_i (GRF_y,right^4 + GRF_y,left^4) in body weights at the nodes (eq. 4.3)."""

    def __init__(self, problem: ShootingProblem):
        self.weight = body_weight(problem.model)
        self.readout = NodeReadout(problem.model, VerticalFootForces(), size=len(SIDES), steps=input_scales(problem),
                                   depends=("qpos", "qvel"), name="vertical_foot_forces")

    def expression(self, v: Variables) -> ca.MX:
        grf = node_values(v, self.readout) / self.weight
        return ca.sum1(ca.sum2(grf ** 4)) / (2 * v.problem.n_nodes)


class JointWorkEffort:
    """eps2 (eq. 4.5) = (1/(m_body s_L)) sum_j int |tau_j omega_j| dt over the six leg joints
    [J/(kg m)]: muscle moments read at the nodes, angular velocities from the states, the
    trapezoid rule, |p| smoothed by ``POWER_SMOOTHING``, s_L = x_n - x_1 the step length."""

    def __init__(self, problem: ShootingProblem):
        self.mass = body_mass(problem.model)
        self.readout = NodeReadout(problem.model, LegMuscleMoments(), size=len(LEG_JOINT_NAMES),
                                   steps=input_scales(problem), depends=("qpos", "qvel", "act"),
                                   name="leg_muscle_moments")

    def expression(self, v: Variables) -> ca.MX:
        moments = node_values(v, self.readout)
        omega = v.states[:, [v.problem.layout.state(f"qvel.{j}") for j in LEG_JOINT_NAMES]]
        power = moments * omega
        smooth = ca.sum2(ca.sqrt(power ** 2 + POWER_SMOOTHING ** 2) - POWER_SMOOTHING)
        return _trapezoid(smooth, v.interval_duration) / (self.mass * _step_length(v))


class MetabolicEffort:
    """eps3 (eq. 4.7) = (1/(m_body s_L)) (m_nonmuscle 1.2 W/kg t_f + sum_m m_m int E_m dt)
    [J/(kg m)]: ``energy.whole_body_rate`` (which already divides by m_body) at the n - 1 nodes
    that start an interval, under that interval's excitation (a rectangle rule, as the controls
    are held), over the step length x_n - x_1."""

    def __init__(self, problem: ShootingProblem):
        self.readout = NodeReadout(problem.model, WholeBodyMetabolicRate(), size=1, steps=input_scales(problem),
                                   name="whole_body_metabolic_rate")

    def expression(self, v: Variables) -> ca.MX:
        rate = node_values(v, self.readout, nodes="intervals")
        return v.interval_duration * ca.sum1(rate) / _step_length(v)


def effort_term(effort: str, problem: ShootingProblem):
    """The eps of ``effort`` (one of ``EFFORTS``) for ``problem``."""
    if effort == "activation":
        return ActivationEffort()
    if effort == "mechanical":
        return JointWorkEffort(problem)
    if effort == "metabolic":
        return MetabolicEffort(problem)
    raise ValueError(f"unknown effort {effort!r}; choose one of {EFFORTS}")


def add_walking_objective(problem: ShootingProblem, effort: str, weights: tuple[float, float, float]) -> dict:
    """Adds eq. 4.3 with ``weights`` (w1, w2, w3) to ``problem``; returns its terms by name (also
    those of weight 0, for the report)."""
    weights = tuple(float(w) for w in weights)
    if len(weights) != 3 or not all(np.isfinite(w) and w >= 0 for w in weights) or not any(weights):
        raise ValueError(f"weights must be three non-negative numbers, not all zero, got {weights!r}")
    terms = {"effort": effort_term(effort, problem), "trunk": TrunkAngleTerm(), "grf": VerticalGrfTerm(problem)}
    for (name, term), w in zip(terms.items(), weights):
        if w > 0:
            problem.add_objective(term, w)
    return terms


def term_values(terms: dict, shooting, w: np.ndarray) -> dict[str, float]:
    """Each term's value at the scaled point ``w`` of ``shooting``'s NLP."""
    sym = ca.MX.sym("w", shooting.n_var)
    v = shooting.variables(sym)
    return {name: float(ca.Function(name, [sym], [term.expression(v)])(w)) for name, term in terms.items()}
