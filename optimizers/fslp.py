"""Feasible sequential linear programming (FSLP) on a ``MultipleShooting`` NLP.

From a feasible iterate, each iteration solves the linear programme

    min  grad f . d   s.t.  the defects' and node constraints' linearisations hold at w + d,
                            w + d within the variable bounds, |d|_inf <= radius

(HiGHS, through ``scipy.optimize.linprog``), then projects w + d back onto the constraints
(``feasibility.project`` with t_f held at its stepped value: first chord steps on the LP's
Jacobian, then Newton).  A step is taken when its projection converges and lowers the objective;
the trust radius follows the ratio of the actual fall to the predicted one.  Every iterate is
feasible, so a stopped run ends at a point that needs no projection, and the LP's predicted fall
per unit radius is the first-order optimality measure: it vanishes, for small radii, at a KKT point.

This is the feasible-SLP idea of Kiessling et al. (2021, "A feasible sequential linear programming
algorithm with application to time-optimal path planning problems", IEEE CDC), with the interval
integrations' finite-difference Jacobian of ``MultipleShooting``.  On the muscle sprint IPOPT's
iterates creep at a violation of about 1e-3 while this ascent gains in every step
(docs/model-notes.md, "Session 28").
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from gait_envs.io import write_npz
from gait_envs.optimizers.feasibility import past, project
from gait_envs.optimizers.shooting import MultipleShooting

CHECKPOINT = "fslp_checkpoint.npz"
GOOD_RATIO = 0.75  # actual / predicted fall above which the radius doubles
POOR_RATIO = 0.25  # ... below which it halves
CONTRACTION = 0.5  # a projection stops once a step cuts the largest violation by less than this factor
# The radius grows only after a step whose chord steps alone projected it: where Newton's were needed the
# linearisation is near its reach (on the sprint, projections from twice such a radius failed; "Session 28").


@dataclass(frozen=True)
class FSLPOptions:
    """How far the ascent runs and how it steps (radii in scaled variables, each in [-0.5, 0.5])."""

    max_iterations: int = 100
    max_wall_time: float = 1e20  # s
    radius: float = 1e-3  # initial trust radius |d|_inf
    max_radius: float = 5e-2
    min_radius: float = 1e-6  # the ascent stops below it (every step refused)
    tolerance: float = 1e-7  # max violation [physical units] of every iterate
    chord_iterations: int = 8  # projection steps on the LP's Jacobian before Newton's
    newton_iterations: int = 4
    # first-order optimal: the LP's predicted fall per unit radius below this x max(1, |f|) (it vanishes at a KKT point)
    stationarity: float = 1e-6
    progress: bool = True  # one line per iteration

    def __post_init__(self):
        for name in ("max_iterations", "chord_iterations", "newton_iterations"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 0:
                raise ValueError(f"FSLPOptions.{name} must be a non-negative integer, got {value!r}")
        for name in ("max_wall_time", "radius", "max_radius", "min_radius", "tolerance", "stationarity"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"FSLPOptions.{name} must be a positive number, got {value!r}")
        if not self.min_radius <= self.radius <= self.max_radius:
            raise ValueError(f"FSLPOptions needs min_radius <= radius <= max_radius, got {self.min_radius!r}, "
                             f"{self.radius!r}, {self.max_radius!r}")


@dataclass
class FSLPResult:
    w: np.ndarray  # scaled variables of the last (feasible) iterate
    objective: float
    iterations: int  # LPs solved, over all resumed runs
    steps: int  # of which taken
    # "first-order optimal", "radius below min_radius", "iteration limit", "wall time", "deadline", or stop's reason
    status: str
    converged: bool  # first-order optimal
    max_defect: float  # [physical units]
    max_violation: float  # node constraints
    predicted: float | None  # the last solved LP's predicted objective change (<= 0; None: no LP solved)
    radius: float
    wall_time: float  # s, this run
    history: list = field(default_factory=list)  # dicts per iteration


class _Linearisation:
    """The objective's gradient and the node constraints (with their Jacobian) as CasADi functions."""

    def __init__(self, shooting: MultipleShooting):
        sym = ca.MX.sym("w", shooting.n_var)
        expr, self.lower, self.upper, _ = shooting.constraints(sym)
        f = shooting.objective(sym)
        self._fun = ca.Function("fslp", [sym], [f, ca.gradient(f, sym), expr, ca.jacobian(expr, sym)])
        self._objective = ca.Function("objective", [sym], [f])

    def objective(self, w: np.ndarray) -> float:
        return float(self._objective(w))

    def __call__(self, w: np.ndarray):
        f, g, e, je = self._fun(w)
        return float(f), np.asarray(g).ravel(), np.asarray(e).ravel(), sp.csr_matrix(je.sparse())


def step_lp(gradient: np.ndarray, defects: np.ndarray, defect_jacobian: sp.spmatrix, node_values: np.ndarray,
            node_jacobian: sp.spmatrix, node_lower: np.ndarray, node_upper: np.ndarray, lower: np.ndarray,
            upper: np.ndarray, movable: np.ndarray, radius: float) -> np.ndarray | None:
    """The LP's step d (None where HiGHS finds none): minimise gradient . d subject to
    defects + J d = 0, node_lower <= node_values + J_e d <= node_upper, lower <= d <= upper, |d| <= radius
    (``movable`` false: d = 0).  Linear in d throughout, so the step ends on the trust box's or a
    constraint's face: a vertex."""
    lo = np.where(movable, np.maximum(lower, -radius), 0.0)
    hi = np.where(movable, np.minimum(upper, radius), 0.0)
    eq = node_lower == node_upper
    a_eq = sp.vstack([defect_jacobian, node_jacobian[eq]]).tocsr()
    b_eq = np.concatenate([-defects, node_lower[eq] - node_values[eq]])
    ineq = ~eq
    a_ub, b_ub = None, None
    if ineq.any():
        rows = node_jacobian[ineq]
        keep_hi, keep_lo = np.isfinite(node_upper[ineq]), np.isfinite(node_lower[ineq])
        a_ub = sp.vstack([rows[keep_hi], -rows[keep_lo]]).tocsr()
        b_ub = np.concatenate([(node_upper - node_values)[ineq][keep_hi], (node_values - node_lower)[ineq][keep_lo]])
    res = linprog(gradient, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=np.column_stack([lo, hi]),
                  method="highs")
    return res.x if res.status == 0 else None


def fslp(shooting: MultipleShooting, w: np.ndarray, options: FSLPOptions = FSLPOptions(), *,
         out_dir: Path | None = None, resume: bool = False, deadline: float | None = None,
         label: str = "fslp", stop: Callable[[np.ndarray], str | None] | None = None) -> FSLPResult:
    """Feasible SLP from ``w`` (scaled; first projected if it is not feasible to ``options.tolerance``:
    ValueError if that fails).  With ``out_dir`` every taken step is checkpointed atomically
    (``CHECKPOINT``), and ``resume`` goes on from it.  No iteration starts after ``deadline``.
    ``stop(w)``, asked after each taken step, ends the ascent there with the status it returns
    (None: go on), e.g. where the problem's discretisation no longer suits the iterate."""
    start = time.perf_counter()
    lin = _Linearisation(shooting)
    lower, upper = shooting.scaled_lower, shooting.scaled_upper
    movable = upper > lower
    radius, done, taken = options.radius, 0, 0
    w = np.clip(np.asarray(w, dtype=float).copy(), lower, upper)
    path = None if out_dir is None else Path(out_dir) / CHECKPOINT
    if resume and path is not None and path.is_file():
        with np.load(path, allow_pickle=False) as z:
            if z["w"].shape != w.shape:
                raise ValueError(f"{path} holds {z['w'].shape[0]} variables; this problem has {w.shape[0]}")
            w, radius, done, taken = z["w"].copy(), float(z["radius"]), int(z["iteration"]), int(z["steps"])
        print(f"{label}: resuming from {path} (iteration {done}, radius {radius:.2e})", flush=True)

    current = project(shooting, w, tolerance=options.tolerance, max_iterations=0, verbose=False)  # its violations
    if not current.converged:
        first = max(current.max_defect, current.max_violation)
        current = project(shooting, w, tolerance=options.tolerance, max_iterations=options.newton_iterations,
                          verbose=False)
        if not current.converged:
            raise ValueError(f"{label}: the start is not feasible (max violation {first:.3e}) and Newton's projection "
                             f"stopped at {max(current.max_defect, current.max_violation):.3e}; FSLP needs a "
                             f"feasible start")
    w = current.w
    history, status, predicted, linear = [], "iteration limit", None, None
    while done < options.max_iterations:
        if time.perf_counter() - start > options.max_wall_time:
            status = "wall time"
            break
        if past(deadline):
            status = "deadline"
            break
        if linear is None:  # a refused step leaves w, and so its linearisation, as it was
            linear = (*lin(w), shooting.defects(w), shooting.jacobian_matrix(w))
        f, g, e, je, d0, jac = linear
        d = step_lp(g, d0, jac, e, je, lin.lower, lin.upper, lower - w, upper - w, movable, radius)
        done += 1
        if d is None:  # HiGHS found no step (numerical trouble at tiny falls): a smaller box is a new LP
            radius *= 0.5
            history.append({"iteration": done, "objective": f, "predicted": None, "actual": None, "radius": radius,
                            "taken": False, "wall_time": time.perf_counter() - start})
            if radius < options.min_radius:
                status = "radius below min_radius"
                break
            continue
        predicted = float(g @ d)
        if -predicted <= options.stationarity * max(1.0, abs(f)) * radius:
            status = "first-order optimal"
            history.append({"iteration": done, "objective": f, "predicted": predicted, "actual": 0.0,
                            "radius": radius, "taken": False, "wall_time": time.perf_counter() - start})
            break
        trial = project(shooting, w + d, tolerance=options.tolerance, max_iterations=options.chord_iterations,
                        verbose=False, chord=jac, contraction=CONTRACTION)
        chord_only, projections = trial.converged, trial.iterations
        if not trial.converged and options.newton_iterations:
            trial = project(shooting, trial.w, tolerance=options.tolerance, max_iterations=options.newton_iterations,
                            verbose=False, contraction=CONTRACTION, min_iterations=1)
            projections += trial.iterations
        actual = lin.objective(trial.w) - f if trial.converged else np.inf
        ratio = actual / predicted if trial.converged else -np.inf
        step_taken = trial.converged and actual < 0
        if step_taken:
            current, w, taken, linear = trial, trial.w, taken + 1, None
        if ratio > GOOD_RATIO and chord_only:
            radius = min(2.0 * radius, options.max_radius)
        elif ratio < POOR_RATIO:
            radius *= 0.5
        history.append({"iteration": done, "objective": f + (actual if step_taken else 0.0), "predicted": predicted,
                        "actual": actual if trial.converged else None, "radius": radius, "taken": bool(step_taken),
                        "projection_steps": projections, "wall_time": time.perf_counter() - start})
        if options.progress:
            print(f"{label} {done:4d}  objective {history[-1]['objective']:.6g}  predicted {predicted:+.3e}  "
                  f"actual {actual:+.3e}  {'taken' if step_taken else 'refused'}  radius {radius:.2e}  "
                  f"{time.perf_counter() - start:7.1f} s", flush=True, file=sys.stdout)
        if path is not None and step_taken:
            write_npz(path, w=w, radius=np.array(radius), iteration=np.array(done), steps=np.array(taken))
        reason = stop(w) if stop is not None and step_taken else None
        if reason is not None:
            status = reason
            if options.progress:
                print(f"{label}: stopped, {reason}", flush=True)
            break
        if radius < options.min_radius:
            status = "radius below min_radius"
            break
    return FSLPResult(w=w, objective=lin.objective(w), iterations=done, steps=taken, status=status,
                      converged=status == "first-order optimal", max_defect=current.max_defect,
                      max_violation=current.max_violation,
                      predicted=predicted, radius=radius, wall_time=time.perf_counter() - start, history=history)
