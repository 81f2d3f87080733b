"""Objective terms from quantities that only the MuJoCo model computes at a node (contact
forces of the native contact law, muscle moments about the joints, metabolic rates).

A ``NodeReadout`` is a CasADi callback q = read(s, z) of one node's state s = (qpos, qvel,
act) and control z, evaluated by ``mj_forward`` on the problem's own model (same MJCF and
native callbacks as the integrator).  Its Jacobian is a central finite difference over the
inputs the readout depends on, and its second derivative is declared zero: a term
f(q(s, z)) then gets the Gauss-Newton Hessian J_q^T f''(q) J_q from CasADi, positive
semi-definite for a convex f, without differencing the callback twice.

    grf = NodeReadout(model, foot_vertical_force, size=2, depends=("qpos", "qvel"), steps=...)
    values = node_values(v, grf)          # (n, 2) CasADi matrix at the nodes
"""
from __future__ import annotations

import copy
from collections import OrderedDict
from typing import Callable, Sequence

import casadi as ca
import mujoco
import numpy as np

from gait_envs.optimizers.objectives import Variables
from gait_envs.optimizers.problem import ShootingProblem

FD_STEP = 1e-6  # central-difference step as a share of each input's scale (its bound range)
PARTS = ("qpos", "qvel", "act", "ctrl")
CACHED_JACOBIANS = 512  # node Jacobians kept (more than the nodes of one problem)


class NodeReadout(ca.Callback):
    """q = read(model, data) after ``mj_forward`` at one node's (qpos, qvel, act, ctrl) [read's units].

    ``depends`` names the parts of the input the readout can change with (the others get
    zero Jacobian columns and cost no evaluations); ``steps`` (nx + nu,) are the inputs'
    scales (e.g. their bound ranges), the finite-difference step being ``FD_STEP`` of each."""

    def __init__(self, model: mujoco.MjModel, read: Callable[[mujoco.MjModel, mujoco.MjData], np.ndarray], *,
                 size: int, steps: np.ndarray, depends: Sequence[str] = PARTS, name: str = "readout"):
        ca.Callback.__init__(self)
        unknown = sorted(set(depends) - set(PARTS))
        if unknown:
            raise ValueError(f"NodeReadout depends on unknown parts {unknown}; parts are {PARTS}")
        self.model = copy.copy(model)
        self.data = mujoco.MjData(self.model)
        self.read, self.size = read, int(size)
        self.nq, self.nv, self.na, self.nu = model.nq, model.nv, model.na, model.nu
        self.n_in = self.nq + self.nv + self.na + self.nu
        steps = np.asarray(steps, dtype=float)
        if steps.shape != (self.n_in,) or not np.all(np.isfinite(steps) & (steps > 0)):
            raise ValueError(f"NodeReadout needs {self.n_in} positive finite input scales, got {steps!r}")
        self.steps = FD_STEP * steps
        sizes = dict(zip(PARTS, (self.nq, self.nv, self.na, self.nu)))
        starts = np.cumsum([0] + [sizes[p] for p in PARTS])
        self.columns = np.concatenate([np.arange(starts[k], starts[k + 1]) for k, p in enumerate(PARTS)
                                       if p in depends]).astype(int)
        self.evaluations = 0  # mj_forward calls, for benchmarks
        # The gradient and the Hessian ask for the same nodes' Jacobians: keep the latest ones.
        self._jacobians: OrderedDict[bytes, np.ndarray] = OrderedDict()
        self.construct(name, {"enable_fd": False})

    def value(self, x: np.ndarray) -> np.ndarray:
        """read(...) at one input vector x = (qpos, qvel, act, ctrl)."""
        d, nq, nv, na = self.data, self.nq, self.nv, self.na
        d.qpos[:], d.qvel[:], d.act[:] = x[:nq], x[nq:nq + nv], x[nq + nv:nq + nv + na]
        d.ctrl[:] = x[nq + nv + na:]
        mujoco.mj_forward(self.model, d)
        self.evaluations += 1
        out = np.asarray(self.read(self.model, d), dtype=float).ravel()
        if out.shape != (self.size,):
            raise ValueError(f"readout {self.name()} returned {out.shape[0]} values, declared {self.size}")
        return out

    def jacobian_at(self, x: np.ndarray) -> np.ndarray:
        """(size, n_in) central differences at x (the latest ``CACHED_JACOBIANS`` kept)."""
        key = x.tobytes()
        if key in self._jacobians:
            return self._jacobians[key].copy()
        jac = np.zeros((self.size, self.n_in))
        for k in self.columns:
            h = self.steps[k]
            up, down = x.copy(), x.copy()
            up[k] += h
            down[k] -= h
            jac[:, k] = (self.value(up) - self.value(down)) / (2.0 * h)
        self._jacobians[key] = jac
        if len(self._jacobians) > CACHED_JACOBIANS:
            self._jacobians.popitem(last=False)
        return jac.copy()

    # --- CasADi callback interface -------------------------------------------------------
    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n_in, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.size, 1)

    def eval(self, arg):
        return [ca.DM(self.value(np.asarray(arg[0], dtype=float).ravel()))]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _ReadoutJacobian(name, self, opts)
        return self._jacobian


class _ReadoutJacobian(ca.Callback):
    """d(read)/d(input) by central differences; its own derivative is zero (Gauss-Newton)."""

    def __init__(self, name, readout: NodeReadout, opts):
        ca.Callback.__init__(self)
        self.readout = readout
        self.construct(name, opts)

    def get_n_in(self):
        return 2  # input, nominal output

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.readout.n_in if i == 0 else self.readout.size, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.readout.size, self.readout.n_in)

    def eval(self, arg):
        return [ca.DM(self.readout.jacobian_at(np.asarray(arg[0], dtype=float).ravel()))]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        r = self.readout
        x, nominal = ca.MX.sym("x", r.n_in), ca.MX.sym("nominal", r.size)
        jac = ca.MX.sym("jac", r.size, r.n_in)
        zero_x, zero_nominal = ca.MX(r.size * r.n_in, r.n_in), ca.MX(r.size * r.n_in, r.size)
        return ca.Function(name, [x, nominal, jac], [zero_x, zero_nominal], inames, onames, opts)


def node_values(v: Variables, readout: NodeReadout, *, nodes: str = "all") -> ca.MX:
    """The readout at the nodes as a CasADi matrix (rows: nodes).  ``nodes="all"``: all n nodes,
    each with the control of the interval it starts (the last node with the last interval's);
    ``"intervals"``: the n - 1 nodes that start an interval, with its control."""
    n = v.problem.n_nodes
    if nodes not in ("all", "intervals"):
        raise ValueError(f"nodes must be 'all' or 'intervals', got {nodes!r}")
    count = n if nodes == "all" else n - 1
    controls = ca.vertcat(v.controls, v.controls[-1, :]) if nodes == "all" else v.controls
    inputs = ca.horzcat(v.states[:count, :], controls[:count, :]).T  # (n_in, count)
    return readout.map(count)(inputs).T


def input_scales(problem: ShootingProblem) -> np.ndarray:
    """Each node input's scale (qpos, qvel, act, ctrl): its widest bound range over the nodes (1
    where a state is unbounded or fixed everywhere), for the readouts' difference steps."""
    states = np.max(problem.state_upper - problem.state_lower, axis=0)
    controls = np.max(problem.control_upper - problem.control_lower, axis=0)
    scales = np.concatenate([states, controls])
    return np.where(np.isfinite(scales) & (scales > 0), scales, 1.0)
