"""Objective terms of a ``ShootingProblem``.

Each term maps the NLP's physical variables (final time, node states, interval
controls, as CasADi symbols) to a scalar CasADi expression, so its gradient is exact
(automatic differentiation), as the thesis' analytic gradient of t_f (eq. 3.29).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Variables:
    """Physical NLP variables: t_f [s], states (n, nx), controls (n - 1, nu), problem."""

    final_time: ca.MX
    states: ca.MX
    controls: ca.MX
    problem: object

    @property
    def interval_duration(self) -> ca.MX:
        return self.final_time / (self.problem.n_nodes - 1)


class FinalTime:
    """min t_f (eq. 3.14): the time-optimal sprint."""

    def expression(self, v: Variables) -> ca.MX:
        return v.final_time


@dataclass(frozen=True)
class AverageSpeed:
    """-(1/n) sum_i v_i of one generalised speed (eq. 5.14); minimising it maximises
    the mean forward speed at the nodes."""

    state: str = "qvel.x"

    def expression(self, v: Variables) -> ca.MX:
        k = v.problem.layout.state(self.state)
        return -ca.sum1(v.states[:, k]) / v.problem.n_nodes


@dataclass(frozen=True)
class MeanVelocity:
    """(x_n - x_1) / t_f of one coordinate [its unit per s]: the average speed over the motion,
    as a constraint term (``ShootingProblem.add_constraint``)."""

    state: str = "qpos.x"

    def expression(self, v: Variables) -> ca.MX:
        k = v.problem.layout.state(self.state)
        return (v.states[-1, k] - v.states[0, k]) / v.final_time


@dataclass(frozen=True)
class Displacement:
    """-(x_n - x_1) / t_f of one coordinate (eq. 5.10): minimising it maximises the average speed."""

    state: str = "qpos.x"

    def expression(self, v: Variables) -> ca.MX:
        return -MeanVelocity(self.state).expression(v)


class ControlEffort:
    """sum over intervals of dt * sum_a (z_a / z_max_a)^2, z_max_a = the larger bound
    magnitude of actuator a (so muscle excitations in [0, 1] enter unscaled)."""

    def expression(self, v: Variables) -> ca.MX:
        p = v.problem
        z_max = np.maximum(np.abs(p.control_lower), np.abs(p.control_upper)).max(axis=0)
        if not np.all(np.isfinite(z_max)) or np.any(z_max <= 0):
            raise ValueError(f"ControlEffort needs finite nonzero control bounds, got magnitudes {z_max.tolist()}")
        scaled = v.controls / ca.repmat(ca.DM(z_max).T, p.n_nodes - 1, 1)
        return v.interval_duration * ca.sumsqr(scaled)


@dataclass(frozen=True)
class SquaredStateIntegral:
    """Integral over the motion of sum_k s_k(t)^2 for the named states, by the trapezoid rule
    over the nodes [state unit^2 s]; over the activations (``act.MUSCLE[1]``) it is the
    thesis' "sum of the squared muscle activation integrals" (§5.2.3)."""

    states: tuple[str, ...]

    def expression(self, v: Variables) -> ca.MX:
        if not self.states:
            raise ValueError("SquaredStateIntegral needs at least one state name")
        columns = [v.problem.layout.state(name) for name in self.states]
        squares = ca.sum2(v.states[:, columns] ** 2)
        return v.interval_duration * (ca.sum1(squares) - 0.5 * (squares[0] + squares[-1]))
