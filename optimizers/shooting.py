"""Direct multiple-shooting transcription of a ``ShootingProblem`` into an NLP.

NLP variables (eq. 3.26) q = [t_f; s_1 .. s_n; z_1 .. z_{n-1}], each scaled by its
bounds into [-0.5, 0.5] ([0, 1] for t_f), as the thesis does.  Continuity defects
(eqs. 3.24-3.25) d_j = s_hat_j(s_j, z_j, t_f) - s_{j+1} are in physical units, so the
1e-6 tolerance reads in m, rad, m/s, rad/s.  Every interval is integrated by
``mujoco.rollout`` with its ``substeps`` steps of the model's own integrator (RK4) at
dt_j = t_f / ((n - 1) substeps_j), one count per interval (stiff stance intervals take more);
the native callbacks keep its threads parallel.

The Jacobian is the thesis' sparse forward difference: interval j depends only on
s_j, z_j and t_f, so one column of *all* intervals is perturbed at once, and the
whole Jacobian costs 1 + nx + nu batched rollouts (t_f's through a model copy with
the perturbed timestep), all in a single ``rollout`` call.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np
import scipy.sparse as sp
from mujoco import rollout

from gait_envs.optimizers.objectives import Variables
from gait_envs.optimizers.problem import ShootingProblem

FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS.value


@dataclass
class Guess:
    """A trajectory at the problem's nodes: t_f [s], states (n, nx), controls (n - 1, nu)."""

    final_time: float
    states: np.ndarray
    controls: np.ndarray


def resample(t: np.ndarray, states: np.ndarray, controls: np.ndarray, *, n_nodes: int,
             final_time: float | None = None) -> Guess:
    """Resamples a trajectory (states at times t, controls held between them) onto
    ``n_nodes`` equally spaced nodes over [0, final_time]: states by linear
    interpolation, controls by their mean over each new interval (impulse-preserving)."""
    t = np.asarray(t, dtype=float)
    states, controls = np.asarray(states, dtype=float), np.asarray(controls, dtype=float)
    if n_nodes < 2:
        raise ValueError(f"n_nodes must be >= 2, got {n_nodes!r}")
    if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("t must be a strictly increasing 1-D array of at least 2 times")
    if states.shape[0] != len(t) or controls.shape[0] != len(t) - 1:
        raise ValueError(f"need {len(t)} states and {len(t) - 1} controls, got {states.shape} and {controls.shape}")
    tf = t[-1] if final_time is None else float(final_time)
    if not (t[0] < tf <= t[-1] + 1e-12):
        raise ValueError(f"final_time {final_time!r} is outside the trajectory's ({t[0]}, {t[-1]}]")
    nodes = t[0] + np.linspace(0.0, tf - t[0], n_nodes)
    new_states = np.column_stack([np.interp(nodes, t, states[:, k]) for k in range(states.shape[1])])
    # Integral of the zero-order-hold control, differenced over the new intervals.
    area = np.vstack([np.zeros((1, controls.shape[1])), np.cumsum(controls * np.diff(t)[:, None], axis=0)])
    cumulative = np.column_stack([np.interp(nodes, t, area[:, a]) for a in range(controls.shape[1])])
    new_controls = np.diff(cumulative, axis=0) / np.diff(nodes)[:, None]
    return Guess(final_time=tf - t[0], states=new_states, controls=new_controls)


class MultipleShooting:
    """The NLP of a ``ShootingProblem``: scaling, defects, their sparse FD Jacobian."""

    def __init__(self, problem: ShootingProblem, *, threads: int = 1, fd_step: float = 1e-8):
        if not isinstance(threads, (int, np.integer)) or threads < 1:
            raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
        if not (np.isfinite(fd_step) and fd_step > 0):
            raise ValueError(f"fd_step must be a positive number, got {fd_step!r}")
        self.problem = p = problem
        self.fd_step = float(fd_step)
        self.n, self.nx, self.nu = p.n_nodes, p.layout.nx, p.layout.nu
        self.m = self.n - 1
        self.n_var = 1 + self.n * self.nx + self.m * self.nu
        self.n_defect = self.m * self.nx
        self.lower = self.pack(p.final_time_bounds[0], p.state_lower, p.control_lower)
        self.upper = self.pack(p.final_time_bounds[1], p.state_upper, p.control_upper)
        bad = np.flatnonzero(~(np.isfinite(self.lower) & np.isfinite(self.upper)))
        if bad.size:
            raise ValueError(f"every variable needs finite bounds (they scale it); unbounded: "
                             f"{sorted({self.variable_name(i).split(' ')[0] for i in bad})}")
        span = self.upper - self.lower
        fixed = span <= 0
        self.range = np.where(fixed, 1.0, span)
        self.offset = np.where(fixed, self.lower, 0.5 * (self.lower + self.upper))
        if not fixed[0]:
            self.offset[0] = self.lower[0]  # t_f scales into [0, 1]
        self.scaled_lower = (self.lower - self.offset) / self.range
        self.scaled_upper = (self.upper - self.offset) / self.range

        self._model = copy.copy(p.model)
        # Energy read-outs change no dynamics; skipping them saves ~15 % per step.
        self._model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_ENERGY)
        self._models: dict[tuple[int, int], mujoco.MjModel] = {}
        self._datas = [mujoco.MjData(self._model) for _ in range(int(threads))]
        self._pool = rollout.Rollout(nthread=int(threads) if threads > 1 else 0)
        template = mujoco.MjData(self._model)
        self._state_template = np.zeros(mujoco.mj_stateSize(self._model, FULL))
        mujoco.mj_getState(self._model, template, self._state_template, FULL)
        self._x0 = mujoco.mj_stateSize(self._model, mujoco.mjtState.mjSTATE_TIME.value)
        self._cache_key: bytes | None = None
        self._cache_value: np.ndarray | None = None
        self._jac_key: bytes | None = None
        self._jac_value: np.ndarray | None = None
        self.rollout_count = 0  # interval integrations done, for benchmarks
        self._build_sparsity()

    # --- variables ---------------------------------------------------------------------
    def pack(self, final_time, states, controls) -> np.ndarray:
        """Physical variable vector [t_f, s.ravel(), z.ravel()]."""
        states = np.broadcast_to(np.asarray(states, float), (self.n, self.nx))
        controls = np.broadcast_to(np.asarray(controls, float), (self.m, self.nu))
        return np.concatenate([[float(final_time)], states.ravel(), controls.ravel()])

    def unpack(self, z: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(t_f, states (n, nx), controls (n - 1, nu)) of a physical variable vector."""
        z = np.asarray(z, dtype=float)
        s_end = 1 + self.n * self.nx
        return float(z[0]), z[1:s_end].reshape(self.n, self.nx), z[s_end:].reshape(self.m, self.nu)

    def variable_name(self, i: int) -> str:
        if i == 0:
            return "t_f"
        i -= 1
        if i < self.n * self.nx:
            return f"{self.problem.layout.state_names[i % self.nx]} at node {i // self.nx}"
        i -= self.n * self.nx
        return f"control {self.problem.layout.control_names[i % self.nu]} in interval {i // self.nu}"

    def scale(self, z: np.ndarray) -> np.ndarray:
        return (np.asarray(z, float) - self.offset) / self.range

    def unscale(self, w: np.ndarray) -> np.ndarray:
        return self.offset + self.range * np.asarray(w, float)

    def check_guess(self, guess: Guess, *, tolerance: float = 1e-9) -> np.ndarray:
        """Scaled vector of an initial guess; ValueError naming any value outside its bounds."""
        if guess.states.shape != (self.n, self.nx) or guess.controls.shape != (self.m, self.nu):
            raise ValueError(f"initial guess needs states ({self.n}, {self.nx}) and controls ({self.m}, {self.nu}), "
                             f"got {guess.states.shape} and {guess.controls.shape}")
        z = self.pack(guess.final_time, guess.states, guess.controls)
        if not np.all(np.isfinite(z)):
            first = int(np.flatnonzero(~np.isfinite(z))[0])
            raise ValueError(f"initial guess has non-finite values at {self.variable_name(first)}")
        slack = tolerance * np.maximum(1.0, np.abs(self.range))
        bad = np.flatnonzero((z < self.lower - slack) | (z > self.upper + slack))
        if bad.size:
            shown = "; ".join(f"{self.variable_name(i)} = {z[i]:.6g} outside [{self.lower[i]:.6g}, {self.upper[i]:.6g}]"
                              for i in bad[:5])
            raise ValueError(f"initial guess violates {bad.size} bounds: {shown}")
        return np.clip(self.scale(z), self.scaled_lower, self.scaled_upper)

    def timestep(self, final_time: float) -> float:
        """The finest interval's integrator step at ``final_time`` (every interval's, if uniform)."""
        return final_time / (self.m * self.problem.substeps)

    def interval_timesteps(self, final_time: float) -> np.ndarray:
        """Each interval's integrator step (m,) at ``final_time``."""
        return final_time / (self.m * self.problem.interval_substeps)

    # --- dynamics ----------------------------------------------------------------------
    def _model_for(self, substeps: int, final_time: float, slot: int) -> mujoco.MjModel:
        """A model copy (one per step count and ``slot``: 0 nominal, 1 perturbed t_f) stepping
        an interval of ``final_time`` in ``substeps`` steps."""
        key = (int(substeps), slot)
        if key not in self._models:
            self._models[key] = copy.copy(self._model)
        model = self._models[key]
        model.opt.timestep = final_time / (self.m * substeps)
        return model

    def _integrate(self, starts: np.ndarray, controls: np.ndarray, intervals: np.ndarray, final_time: float,
                   perturbed: tuple[np.ndarray, float] | None = None) -> np.ndarray:
        """End states of intervals ``intervals`` (b,) integrated from ``starts`` (b, nx) under
        ``controls`` (b, nu), each in its own substeps at ``final_time`` (rows of the mask
        ``perturbed[0]`` at t_f ``perturbed[1]``); one rollout per step count."""
        b = len(starts)
        counts = self.problem.interval_substeps[intervals]
        initial = np.tile(self._state_template, (b, 1))
        initial[:, self._x0:self._x0 + self.nx] = starts
        end = np.empty((b, self.nx))
        for k in np.unique(counts):
            rows = np.flatnonzero(counts == k)
            nominal = self._model_for(k, final_time, 0)
            if perturbed is not None and perturbed[0][rows].any():
                shifted = self._model_for(k, perturbed[1], 1)
                models = [shifted if perturbed[0][r] else nominal for r in rows]
            else:
                models = [nominal]
            ctrl = np.repeat(controls[rows, None, :], k, axis=1)
            state, _ = self._pool.rollout(models, self._datas, initial[rows], ctrl, nstep=int(k))
            end[rows] = state[:, -1, self._x0:self._x0 + self.nx]
            # MuJoCo resets a diverged simulation (time restarts): mark such intervals NaN.
            expected = k * np.array([mm.opt.timestep for mm in models])
            diverged = (~np.isclose(state[:, -1, 0], expected, rtol=1e-9, atol=0.0)
                        | ~np.all(np.isfinite(end[rows]), axis=1))
            end[rows[diverged]] = np.nan
        self.rollout_count += b
        return end

    def integrate(self, final_time: float, starts: np.ndarray, controls: np.ndarray,
                  intervals=None) -> np.ndarray:
        """End states (b, nx) of b intervals from ``starts`` (b, nx) under ``controls`` (b, nu)
        at ``final_time``; ``intervals`` (b,) says whose substeps each takes (default: all m
        in order, or any one if the substeps are uniform)."""
        starts, controls = np.atleast_2d(starts), np.atleast_2d(controls)
        if intervals is None:
            if len(starts) != self.m and not self.problem.uniform_substeps:
                raise ValueError(f"integrate: {len(starts)} intervals of a problem with per-interval substeps "
                                 f"need their interval indices")
            intervals = np.arange(len(starts)) if len(starts) == self.m else np.zeros(len(starts), dtype=int)
        intervals = np.atleast_1d(np.asarray(intervals, dtype=int))
        if intervals.shape != (len(starts),) or np.any((intervals < 0) | (intervals >= self.m)):
            raise ValueError(f"intervals must be {len(starts)} indices in 0..{self.m - 1}, got {intervals!r}")
        return self._integrate(starts, controls, intervals, final_time)

    def simulate(self, z: np.ndarray) -> np.ndarray:
        """End states s_hat_j of all intervals (m, nx) from a physical vector."""
        tf, s, u = self.unpack(z)
        return self.integrate(tf, s[:-1], u)

    def defects(self, w: np.ndarray) -> np.ndarray:
        """Continuity defects s_hat_j - s_{j+1}, flattened (m nx,), of a scaled vector (cached)."""
        w = np.asarray(w, dtype=float)
        key = w.tobytes()
        if key != self._cache_key:
            z = self.unscale(w)
            _, s, _ = self.unpack(z)
            self._cache_value = (self.simulate(z) - s[1:]).ravel()
            self._cache_key = key
        return self._cache_value.copy()

    # --- Jacobian ----------------------------------------------------------------------
    def _build_sparsity(self) -> None:
        m, nx, nu = self.m, self.nx, self.nu
        g = 1 + nx + nu  # columns an interval's end state depends on: t_f, s_j, z_j
        j = np.arange(m)[:, None, None]
        r = np.arange(nx)[None, :, None]
        cols = np.empty((m, nx, g + 1), dtype=np.int64)
        cols[..., 0] = 0
        cols[..., 1:1 + nx] = 1 + j * nx + np.arange(nx)[None, None, :]
        cols[..., 1 + nx:g] = 1 + self.n * nx + j * nu + np.arange(nu)[None, None, :]
        cols[..., g] = (1 + (j + 1) * nx + r)[..., 0]
        rows = np.broadcast_to(j * nx + r, cols.shape)
        order = sp.coo_matrix((np.arange(cols.size) + 1.0, (rows.ravel(), cols.ravel())),
                              shape=(self.n_defect, self.n_var)).tocsc()
        order.sort_indices()
        self._ccs_order = order.data.astype(np.int64) - 1  # triplet index of each CCS entry
        self.jacobian_sparsity = ca.Sparsity(self.n_defect, self.n_var, order.indptr.tolist(), order.indices.tolist())
        self.jacobian_rows, self.jacobian_cols = rows.ravel()[self._ccs_order], cols.ravel()[self._ccs_order]

    def jacobian(self, w: np.ndarray) -> np.ndarray:
        """Nonzeros of d(defects)/dw in the CCS order of ``jacobian_sparsity`` (cached:
        CasADi asks for it once per batch of directional derivatives)."""
        w = np.asarray(w, dtype=float)
        if w.tobytes() == self._jac_key:
            return self._jac_value.copy()
        m, nx, nu, h = self.m, self.nx, self.nu, self.fd_step
        nominal = self.defects(w).reshape(m, nx)
        z = self.unscale(w)
        tf, s, u = self.unpack(z)
        _, range_s, range_u = self.unpack(self.range)
        s_hat = nominal + s[1:]
        g = 1 + nx + nu
        starts = np.broadcast_to(s[:-1], (g, m, nx)).copy()
        ctrls = np.broadcast_to(u, (g, m, nu)).copy()
        for k in range(nx):
            starts[1 + k, :, k] += h * range_s[:-1, k]
        for a in range(nu):
            ctrls[1 + nx + a, :, a] += h * range_u[:, a]
        shifted = np.zeros(g * m, dtype=bool)
        shifted[:m] = True  # the t_f column's rollouts
        ends = self._integrate(starts.reshape(-1, nx), ctrls.reshape(-1, nu), np.tile(np.arange(m), g), tf,
                               perturbed=(shifted, tf + h * self.range[0])).reshape(g, m, nx)
        blocks = np.empty((m, nx, g + 1))
        blocks[..., :g] = ((ends - s_hat[None]) / h).transpose(1, 2, 0)
        blocks[..., g] = -range_s[1:]
        # A perturbed interval that diverged (NaN) while its nominal did not: no derivative information.
        values = np.nan_to_num(blocks.ravel()[self._ccs_order], nan=0.0, posinf=0.0, neginf=0.0)
        self._jac_key, self._jac_value = w.tobytes(), values
        return values.copy()

    def jacobian_matrix(self, w: np.ndarray) -> sp.csc_matrix:
        """The defect Jacobian as a scipy matrix (tests, diagnostics)."""
        return sp.csc_matrix((self.jacobian(w), (self.jacobian_rows, self.jacobian_cols)),
                             shape=(self.n_defect, self.n_var))

    # --- symbolic parts: objective, node constraints, periodicity ----------------------
    def variables(self, w: ca.MX) -> Variables:
        z = ca.DM(self.offset) + ca.DM(self.range) * w
        s_end = 1 + self.n * self.nx
        states = ca.reshape(z[1:s_end], self.nx, self.n).T
        controls = ca.reshape(z[s_end:], self.nu, self.m).T
        return Variables(final_time=z[0], states=states, controls=controls, problem=self.problem)

    def objective(self, w: ca.MX) -> ca.MX:
        v = self.variables(w)
        if not self.problem.objectives:
            raise ValueError("the problem has no objective; add one with add_objective")
        return sum(weight * term.expression(v) for weight, term in self.problem.objectives)

    def constraints(self, w: ca.MX) -> tuple[ca.MX, np.ndarray, np.ndarray, list[str]]:
        """Node constraints, trajectory constraints and periodicity: expressions, bounds, a name per row."""
        v = self.variables(w)
        exprs, lower, upper, names = [], [], [], []
        declared = [(c, ca.vec(c.fun(v.states[c.node, :].T))) for c in self.problem.node_constraints]
        declared += [(c, ca.vec(c.term.expression(v))) for c in self.problem.trajectory_constraints]
        for c, e in declared:
            if e.numel() != len(c.lower):
                raise ValueError(f"constraint {c.name!r} has {e.numel()} rows but {len(c.lower)} bounds")
            exprs.append(e)
            lower.append(c.lower)
            upper.append(c.upper)
            names += [c.name] * e.numel()
        for per in self.problem.periodicity:
            keep = [k for k in range(self.nx) if k not in per.exclude]
            mirror = ca.DM(per.mapping.matrix()) @ v.states[0, :].T
            e = v.states[-1, :].T - mirror
            exprs.append(e[keep])
            lower.append(np.zeros(len(keep)))
            upper.append(np.zeros(len(keep)))
            names += [f"periodicity {self.problem.layout.state_names[k]}" for k in keep]
        if not exprs:
            return ca.MX(0, 1), np.zeros(0), np.zeros(0), []
        return ca.vertcat(*exprs), np.concatenate(lower), np.concatenate(upper), names

    def close(self) -> None:
        self._pool.close()


def solution_arrays(shooting: MultipleShooting, w: np.ndarray) -> dict[str, np.ndarray]:
    """``gait_envs.io.write_solution`` fields of a scaled iterate (MuJoCo ordering)."""
    tf, s, u = shooting.unpack(shooting.unscale(w))
    nq, nv = shooting.problem.layout.nq, shooting.problem.layout.nv
    return {"t": np.linspace(0.0, tf, shooting.n), "qpos": s[:, :nq], "qvel": s[:, nq:nq + nv],
            "act": s[:, nq + nv:], "ctrl": u, "timestep": shooting.interval_timesteps(tf)}


def solution_substeps(sol: dict) -> np.ndarray:
    """Integrator steps per interval (m,) of a ``solution_arrays`` dict: its interval over its
    recorded step."""
    return np.rint(np.diff(sol["t"]) / np.asarray(sol["timestep"], dtype=float)).astype(np.int64)


def solution_guess(sol: dict) -> Guess:
    """The guess of a ``solution_arrays`` (or ``gait_envs.io.read_solution``) dict at its own
    nodes: the inverse of ``solution_arrays``."""
    act = sol.get("act", np.zeros((len(sol["t"]), 0)))
    return Guess(float(sol["t"][-1]), np.hstack([sol["qpos"], sol["qvel"], act]), sol["ctrl"])
