"""Declaration of a direct multiple-shooting optimal control problem on a MuJoCo model.

A ``ShootingProblem`` says *what* to solve, in the words of the thesis (eqs. 3.21-3.28,
5.14-5.17): ``n_nodes`` nodes with free final time t_f, states s_i = (qpos, qvel, act)
at every node, controls z_i held constant over each of the n - 1 intervals, simple
bounds on every variable (they also scale it), an objective, node constraints
(boundary conditions) and optional periodicity under a left/right symmetry mapping.
``optimizers.shooting.MultipleShooting`` transcribes it into an NLP; the dynamics are
the MuJoCo model's own (same MJCF, native callbacks and integrator as the envs).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import casadi as ca
import mujoco
import numpy as np

NodeSelection = int | slice | Sequence[int] | None


class StateLayout:
    """Names of the state s = (qpos, qvel, act) and control entries of a model.

    States are named ``qpos.JOINT``, ``qvel.JOINT`` and ``act.ACTUATOR`` (a suffix
    ``[k]`` for multi-dof joints), controls by their actuator names.
    """

    def __init__(self, model: mujoco.MjModel):
        self.nq, self.nv, self.na, self.nu = model.nq, model.nv, model.na, model.nu
        self.nx = self.nq + self.nv + self.na
        names: list[str] = []
        for kind, size_of, adr_of in (("qpos", _joint_nq, "jnt_qposadr"), ("qvel", _joint_nv, "jnt_dofadr")):
            entries = [""] * (self.nq if kind == "qpos" else self.nv)
            for j in range(model.njnt):
                name = model.joint(j).name or f"joint{j}"
                size = size_of(model, j)
                start = int(getattr(model, adr_of)[j])
                for k in range(size):
                    entries[start + k] = f"{kind}.{name}" + (f"[{k}]" if size > 1 else "")
            names += entries
        for a in range(model.nu):
            if model.actuator_actadr[a] >= 0:
                name = model.actuator(a).name or f"actuator{a}"
                for k in range(model.actuator_actnum[a]):
                    names.append(f"act.{name}" + (f"[{k}]" if model.actuator_actnum[a] > 1 else ""))
        self.state_names = tuple(names)
        self.control_names = tuple(model.actuator(a).name or f"actuator{a}" for a in range(model.nu))

    def state(self, name: str) -> int:
        """Index of a named state entry."""
        try:
            return self.state_names.index(name)
        except ValueError:
            raise ValueError(f"unknown state {name!r}; states are {list(self.state_names)}") from None

    def control(self, name: str) -> int:
        try:
            return self.control_names.index(name)
        except ValueError:
            raise ValueError(f"unknown control {name!r}; controls are {list(self.control_names)}") from None


def _joint_nq(model: mujoco.MjModel, j: int) -> int:
    return {mujoco.mjtJoint.mjJNT_FREE: 7, mujoco.mjtJoint.mjJNT_BALL: 4}.get(model.jnt_type[j], 1)


def _joint_nv(model: mujoco.MjModel, j: int) -> int:
    return {mujoco.mjtJoint.mjJNT_FREE: 6, mujoco.mjtJoint.mjJNT_BALL: 3}.get(model.jnt_type[j], 1)


@dataclass(frozen=True)
class SymmetryMapping:
    """Left/right mirror of a state vector: ``mirror(s)[k] = sign[k] * s[source[k]]``.

    A symmetric half-stride is periodic up to this mapping (eq. 5.17 with bilateral
    symmetry): s_n = mirror(s_1), except for the progression coordinate.
    """

    source: np.ndarray
    sign: np.ndarray

    @classmethod
    def from_pairs(cls, layout: StateLayout, pairs: Sequence[tuple[str, str]],
                   negate: Sequence[str] = ()) -> "SymmetryMapping":
        """Swaps the states of each (right, left) pair of names; ``negate`` flips signs.

        A pair names joints/actuators (``"theta_R", "theta_L"``): their qpos, qvel and
        act entries (``act.SOL_R[0]``, ``act.SOL_R[1]``, ... for several) are all swapped.
        """
        source = np.arange(layout.nx)
        sign = np.ones(layout.nx)
        names = set(layout.state_names)
        for right, left in pairs:
            matched = False
            for r in layout.state_names:  # "qpos.NAME", "qvel.NAME", "act.NAME" or "act.NAME[k]"
                kind, _, entry = r.partition(".")
                element, bracket, index = entry.partition("[")
                l = f"{kind}.{left}{bracket}{index}"
                if element == right and l in names:
                    i, k = layout.state(r), layout.state(l)
                    source[i], source[k] = k, i
                    matched = True
            if not matched:
                raise ValueError(f"symmetry pair ({right!r}, {left!r}) names no pair of states")
        for name in negate:
            sign[layout.state(name)] = -1.0
        return cls(source=source, sign=sign)

    def __call__(self, state):
        return self.sign * np.asarray(state)[..., self.source]

    def matrix(self) -> np.ndarray:
        """The mapping as a signed permutation matrix P (mirror(s) = P s)."""
        n = len(self.source)
        p = np.zeros((n, n))
        p[np.arange(n), self.source] = self.sign
        return p


@dataclass(frozen=True)
class TrajectoryConstraint:
    """lower <= term(t_f, all states, all controls) <= upper; ``term`` is an
    ``optimizers.objectives``-style term (``expression(Variables)``), e.g. ``MeanVelocity``:
    a constraint over several nodes and t_f, such as walking's prescribed average speed."""

    name: str
    term: object
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class NodeConstraint:
    """lower <= fun(s_node) <= upper at one node; ``fun`` maps a CasADi state vector
    (physical units, layout order) to a CasADi expression (exact derivatives by AD)."""

    name: str
    node: int
    fun: Callable[[ca.MX], ca.MX]
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class Periodicity:
    """s_last[k] - mirror(s_first)[k] = 0 for every state k not excluded."""

    mapping: SymmetryMapping
    exclude: tuple[int, ...]


def interval_substeps(substeps, intervals: int) -> np.ndarray:
    """Integrator steps of each of ``intervals`` intervals: one integer >= 1 for all, or one per
    interval; ValueError naming the bad value."""
    if isinstance(substeps, (int, np.integer)) and not isinstance(substeps, bool):
        counts = np.full(intervals, int(substeps))
    else:
        try:
            counts = np.asarray(substeps)
        except (TypeError, ValueError):
            counts = np.asarray([None])
        if counts.shape != (intervals,) or not np.issubdtype(counts.dtype, np.integer):
            raise ValueError(f"substeps must be an integer >= 1 or {intervals} integers (one per interval), "
                             f"got {substeps!r}")
        counts = counts.astype(np.int64)
    if np.any(counts < 1):
        raise ValueError(f"substeps must be >= 1, got {substeps!r}")
    return counts


class ShootingProblem:
    """n nodes, free t_f, piecewise-constant controls, ``substeps`` integrator steps per
    interval (so interval j's timestep is t_f / ((n - 1) substeps_j)), bounds, objective,
    constraints.  ``substeps`` is one count for every interval or one per interval: a stiff
    stance interval needs a finer RK4 step than a swing (``optimizers.stability``)."""

    def __init__(self, model: mujoco.MjModel, *, n_nodes: int, substeps,
                 final_time_bounds: tuple[float, float]):
        if not isinstance(n_nodes, (int, np.integer)) or n_nodes < 2:
            raise ValueError(f"n_nodes must be an integer >= 2, got {n_nodes!r}")
        self.interval_substeps = interval_substeps(substeps, int(n_nodes) - 1)
        lo, hi = (float(v) for v in final_time_bounds)
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"final_time_bounds must satisfy 0 < lower <= upper < inf, got {final_time_bounds!r}")
        self.model = model
        self.n_nodes = int(n_nodes)
        self.final_time_bounds = (lo, hi)
        self.layout = StateLayout(model)
        nx, nu = self.layout.nx, self.layout.nu
        self.state_lower = np.full((self.n_nodes, nx), -np.inf)
        self.state_upper = np.full((self.n_nodes, nx), np.inf)
        for j in range(model.njnt):
            if model.jnt_range[j, 0] < model.jnt_range[j, 1] and _joint_nq(model, j) == 1:
                k = int(model.jnt_qposadr[j])
                self.state_lower[:, k], self.state_upper[:, k] = model.jnt_range[j]
        self.control_lower = np.full((self.n_nodes - 1, nu), -np.inf)
        self.control_upper = np.full((self.n_nodes - 1, nu), np.inf)
        for a in range(nu):
            if model.actuator_ctrllimited[a]:
                self.control_lower[:, a], self.control_upper[:, a] = model.actuator_ctrlrange[a]
        self.objectives: list[tuple[float, object]] = []
        self.node_constraints: list[NodeConstraint] = []
        self.trajectory_constraints: list[TrajectoryConstraint] = []
        self.periodicity: list[Periodicity] = []

    @property
    def substeps(self) -> int:
        """The largest count of integrator steps per interval (every interval's, if uniform)."""
        return int(self.interval_substeps.max())

    @property
    def uniform_substeps(self) -> bool:
        return bool(np.all(self.interval_substeps == self.interval_substeps[0]))

    # --- bounds -----------------------------------------------------------------------
    def _nodes(self, nodes: NodeSelection, count: int) -> np.ndarray:
        index = np.arange(count)
        if nodes is None:
            return index
        try:
            return index[nodes]
        except IndexError:
            raise ValueError(f"node selection {nodes!r} is outside 0..{count - 1}") from None

    @staticmethod
    def _check_bounds(what: str, lower, upper) -> None:
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if np.any(np.isnan(lower)) or np.any(np.isnan(upper)) or np.any(lower > upper):
            raise ValueError(f"bounds of {what} need lower <= upper, got lower={lower!r}, upper={upper!r}")

    def bound_state(self, name: str, lower: float, upper: float, *, nodes: NodeSelection = None) -> None:
        """Bounds a named state (e.g. ``"qvel.x"``) at the selected nodes (all by default)."""
        self._check_bounds(name, lower, upper)
        k = self.layout.state(name)
        rows = self._nodes(nodes, self.n_nodes)
        self.state_lower[rows, k], self.state_upper[rows, k] = lower, upper

    def fix_state(self, name: str, value: float, *, nodes: NodeSelection) -> None:
        """Fixes a state by equal bounds (how the thesis removes initial velocities)."""
        self.bound_state(name, value, value, nodes=nodes)

    def bound_control(self, name: str, lower: float, upper: float, *, intervals: NodeSelection = None) -> None:
        self._check_bounds(name, lower, upper)
        a = self.layout.control(name)
        rows = self._nodes(intervals, self.n_nodes - 1)
        self.control_lower[rows, a], self.control_upper[rows, a] = lower, upper

    # --- objective and constraints ----------------------------------------------------
    def add_objective(self, objective, weight: float = 1.0) -> None:
        """Adds ``weight * objective`` (an ``optimizers.objectives`` term) to the cost."""
        if not np.isfinite(weight):
            raise ValueError(f"objective weight must be finite, got {weight!r}")
        self.objectives.append((float(weight), objective))

    def add_node_constraint(self, name: str, fun: Callable[[ca.MX], ca.MX], *, node: int,
                            lower, upper=None) -> None:
        """lower <= fun(s_node) <= upper (upper = lower: an equality, e.g. eqs. 3.27-3.28)."""
        upper = lower if upper is None else upper
        self._check_bounds(name, lower, upper)
        node = int(self._nodes(node, self.n_nodes))
        self.node_constraints.append(NodeConstraint(name, node, fun, np.atleast_1d(np.asarray(lower, float)),
                                                    np.atleast_1d(np.asarray(upper, float))))

    def add_constraint(self, name: str, term, *, lower, upper=None) -> None:
        """lower <= term <= upper over the whole trajectory (upper = lower: an equality), e.g.
        ``add_constraint("average speed [m/s]", MeanVelocity(), lower=1.306)`` (eq. 4.3's speed)."""
        upper = lower if upper is None else upper
        self._check_bounds(name, lower, upper)
        if not callable(getattr(term, "expression", None)):
            raise ValueError(f"constraint {name!r}: {term!r} has no expression(Variables) method")
        self.trajectory_constraints.append(TrajectoryConstraint(name, term, np.atleast_1d(np.asarray(lower, float)),
                                                                np.atleast_1d(np.asarray(upper, float))))

    def add_periodicity(self, mapping: SymmetryMapping | None = None, *, exclude: Sequence[str] = ()) -> None:
        """s_last = mirror(s_first) for all states but ``exclude`` (e.g. ``"qpos.x"``)."""
        if mapping is None:
            mapping = SymmetryMapping(source=np.arange(self.layout.nx), sign=np.ones(self.layout.nx))
        if len(mapping.source) != self.layout.nx:
            raise ValueError(f"symmetry mapping has {len(mapping.source)} entries, the state has {self.layout.nx}")
        excluded = tuple(sorted(self.layout.state(n) for n in exclude))
        self.periodicity.append(Periodicity(mapping, excluded))
