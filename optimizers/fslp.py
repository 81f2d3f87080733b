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

``FSLPOptions.second_order`` turns the LP's step into an SLQP step (``eqp_step``): the LP only
picks the active set, and an equality-constrained QP on it, with the block-BFGS Hessian of the
Lagrangian (``optimizers.hessian``, scaled along the steps by ``_secant_scale``), gives the step.
On smooth problems with interior optima, where LP steps end at the trust box's vertices and creep,
it converges like SQP (tests/test_optimizer.py); on the muscle sprint see "Session 30".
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
import scipy.sparse.linalg as spla
from scipy.optimize import linprog

from gait_envs.io import write_npz
from gait_envs.optimizers.feasibility import past, project
from gait_envs.optimizers.hessian import BlockBFGS
from gait_envs.optimizers.shooting import MultipleShooting

CHECKPOINT = "fslp_checkpoint.npz"
GOOD_RATIO = 0.75  # actual / predicted fall above which the radius doubles
POOR_RATIO = 0.25  # ... below which it halves
# linprog's status where HiGHS' dual simplex stopped on numerical difficulties: at the walking start re-seated on
# its re-derived RK4 steps it does so at radii below 5e-3, where the interior-point method solves the LP ("Session 30")
NUMERICAL_DIFFICULTIES = 4
SCALE_MIN, SCALE_MAX = 1e-8, 1e8  # of the quasi-Newton Hessian (_secant_scale)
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
    # SLQP: the LP picks the active set, then an equality-constrained QP on it with the block-BFGS Hessian of the
    # Lagrangian (optimizers.hessian) gives the step (``eqp_step``); False: the LP's own step (plain FSLP).  The
    # Hessian, its scale and the multipliers are checkpointed with the iterate (``read_hessian``)
    second_order: bool = False
    initial_curvature: float = 1e-3  # x identity: each Hessian block until its first BFGS update (scaled units)

    def __post_init__(self):
        for name in ("max_iterations", "chord_iterations", "newton_iterations"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 0:
                raise ValueError(f"FSLPOptions.{name} must be a non-negative integer, got {value!r}")
        for name in ("max_wall_time", "radius", "max_radius", "min_radius", "tolerance", "stationarity",
                     "initial_curvature"):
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
    # second_order: the quasi-Newton state at the end (``read_hessian``'s form), for a next run's ``hessian_start``
    hessian: dict | None = None

    def progress(self) -> dict:
        """Where this run stopped on its climb: the last taken step's objective change
        (``last_step_change``, < 0) and the last LP's first-order measure (``last_first_order``);
        None where it took no step or solved no LP."""
        taken = [h for h in self.history if h["taken"]]
        measured = [h for h in self.history if h.get("first_order") is not None]
        return {"last_step_change": taken[-1]["actual"] if taken else None,
                "last_first_order": measured[-1]["first_order"] if measured else None}


class _Linearisation:
    """The objective's gradient and the node constraints (with their Jacobian) as CasADi functions."""

    def __init__(self, shooting: MultipleShooting, initial_curvature: float | None = None):
        sym = ca.MX.sym("w", shooting.n_var)
        expr, self.lower, self.upper, _ = shooting.constraints(sym)
        f = shooting.objective(sym)
        self._fun = ca.Function("fslp", [sym], [f, ca.gradient(f, sym), expr, ca.jacobian(expr, sym)])
        self._objective = ca.Function("objective", [sym], [f])
        # The Lagrangian's quasi-Newton Hessian, for second-order steps (None: plain FSLP)
        self.hessian = None if initial_curvature is None else BlockBFGS(
            shooting, sym, f, expr, n_con=shooting.n_defect + expr.numel(), initial_curvature=initial_curvature,
            rayleigh_start=True)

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
    lo, hi = _box(lower, upper, movable, radius)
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
    problem = dict(A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=np.column_stack([lo, hi]))
    res = linprog(gradient, method="highs", **problem)
    if res.status == NUMERICAL_DIFFICULTIES:  # HiGHS' simplex gave up: its interior-point method (with crossover)
        res = linprog(gradient, method="highs-ipm", **problem)
    return res.x if res.status == 0 else None


def _box(lower: np.ndarray, upper: np.ndarray, movable: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The step's bounds: the variable bounds within the trust box, 0 for fixed variables."""
    return (np.where(movable, np.maximum(lower, -radius), 0.0), np.where(movable, np.minimum(upper, radius), 0.0))


def _largest_fraction(start: np.ndarray, direction: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """The largest t in [0, 1] with lower <= start + t direction <= upper (start within them)."""
    t = 1.0
    up, down = direction > 0, direction < 0
    if up.any():
        t = min(t, float(np.min(np.maximum(upper[up] - start[up], 0.0) / direction[up])))
    if down.any():
        t = min(t, float(np.min(np.minimum(lower[down] - start[down], 0.0) / direction[down])))
    return max(t, 0.0)


def eqp_step(gradient: np.ndarray, hessian: sp.spmatrix, lp_step: np.ndarray, defects: np.ndarray,
             defect_jacobian: sp.spmatrix, node_values: np.ndarray, node_jacobian: sp.spmatrix,
             node_lower: np.ndarray, node_upper: np.ndarray, lower: np.ndarray, upper: np.ndarray,
             movable: np.ndarray, radius: float) -> tuple[np.ndarray, float, np.ndarray | None]:
    """SLQP's step (Byrd, Gould, Nocedal and Waltz 2003, "An algorithm for nonlinear optimization
    using linear programming and equality constrained subproblems", Math. Program. B 100):
    (step, the quadratic model's predicted change, multipliers or None).

    The variable bounds and node inequalities that the LP's step ``lp_step`` holds on their bounds
    (not the trust box's faces) are the working set.  The equality-constrained QP
    min g.d + d.H.d / 2 on the linearised defects, node equalities and the working set is one
    sparse KKT solve; its multipliers (defects, then node constraints; 0 off the working set)
    update the Hessian.  The step is the Cauchy point (the model's minimum along the LP step) plus
    the model's minimum along the segment towards the QP's point, as far as the trust box and
    the linearised inequalities allow.  Where the KKT matrix is singular it is the Cauchy point."""
    lo, hi = _box(lower, upper, movable, radius)

    def model(d):
        return float(gradient @ d + 0.5 * d @ (hessian @ d))

    curvature = float(lp_step @ (hessian @ lp_step))
    slope = float(gradient @ lp_step)
    cauchy = lp_step * (1.0 if curvature <= 0 else min(1.0, -slope / curvature))
    slack = 1e-9 * max(1.0, radius)
    at_lower = movable & (np.abs(lp_step - lower) <= slack)
    at_upper = movable & (np.abs(lp_step - upper) <= slack) & ~at_lower
    fixed_value = np.where(at_lower, lower, np.where(at_upper, upper, 0.0))
    free = movable & ~at_lower & ~at_upper
    linear = node_values + node_jacobian @ lp_step
    eq = node_lower == node_upper
    on_upper = ~eq & np.isfinite(node_upper) & (np.abs(linear - node_upper) <= slack * (1.0 + np.abs(node_upper)))
    on_lower = ~eq & ~on_upper & np.isfinite(node_lower) & (
        np.abs(linear - node_lower) <= slack * (1.0 + np.abs(node_lower)))
    rows = eq | on_upper | on_lower
    target = np.where(on_upper, node_upper, node_lower)
    a = sp.vstack([defect_jacobian, node_jacobian[rows]]).tocsr()
    b = np.concatenate([-defects, target[rows] - node_values[rows]]) - a @ fixed_value
    a_free = a[:, free]
    keep = np.diff(a_free.tocsr().indptr) > 0  # a row on fixed variables alone has nothing to solve
    a_free = a_free[keep]
    h = sp.csc_matrix(hessian)
    h_free = h[free][:, free]
    rhs_top = -(gradient[free] + (h @ fixed_value)[free])
    n_free, n_rows = int(free.sum()), a_free.shape[0]
    diag_scale = max(1.0, float(np.max(np.abs(h_free.diagonal()), initial=0.0)))
    kkt = sp.bmat([[h_free + 1e-10 * diag_scale * sp.identity(n_free), a_free.T],
                   [a_free, -1e-12 * sp.identity(n_rows)]], format="csc")
    try:
        solution = spla.splu(kkt).solve(np.concatenate([rhs_top, b[keep]]))
    except RuntimeError:  # singular: no QP point
        return cauchy, model(cauchy), None
    if not np.all(np.isfinite(solution)):
        return cauchy, model(cauchy), None
    qp_point = fixed_value.copy()
    qp_point[free] = solution[:n_free]
    all_rows = np.zeros(a.shape[0])
    all_rows[np.flatnonzero(keep)] = solution[n_free:]
    multipliers = np.concatenate([all_rows[:defects.size], np.zeros(node_values.size)])
    multipliers[defects.size + np.flatnonzero(rows)] = all_rows[defects.size:]
    towards = qp_point - cauchy
    reach = _largest_fraction(cauchy, towards, lo, hi)
    ineq = ~eq
    if ineq.any():  # the linearised node inequalities along the segment
        start = (node_values + node_jacobian @ cauchy)[ineq]
        change = (node_jacobian @ towards)[ineq]
        lower_i = np.where(np.isfinite(node_lower[ineq]), node_lower[ineq], -np.inf)
        upper_i = np.where(np.isfinite(node_upper[ineq]), node_upper[ineq], np.inf)
        reach = min(reach, _largest_fraction(np.clip(start, lower_i, upper_i), change, lower_i, upper_i))
    bend = float(towards @ (h @ towards))
    rate = float((gradient + h @ cauchy) @ towards)
    fraction = reach if bend <= 0 else float(np.clip(-rate / bend, 0.0, reach))
    if rate >= 0:
        fraction = 0.0
    step = cauchy + fraction * towards
    return step, model(step), multipliers


def _hessian_state(hessian: BlockBFGS, scale: float, multipliers: np.ndarray) -> dict[str, np.ndarray]:
    """The SLQP's quasi-Newton state as checkpoint arrays: the BFGS blocks (``BlockBFGS.state``), the
    scale ``_secant_scale`` set and the multipliers of the next update."""
    return ({f"hessian_{k}": v for k, v in hessian.state().items()}
            | {"hessian_scale": np.array(scale), "hessian_multipliers": np.asarray(multipliers, dtype=float).copy()})


def _hessian_entries(checkpoint) -> dict[str, np.ndarray]:
    """The ``hessian_*`` arrays of an open checkpoint (``np.load``'s NpzFile)."""
    return {k: checkpoint[k].copy() for k in checkpoint.files if k.startswith("hessian_")}


def read_hessian(path: Path, same_discretisation: bool = True) -> dict[str, np.ndarray] | None:
    """The quasi-Newton state in an FSLP checkpoint (None: it holds none, a plain FSLP run's).  With
    ``same_discretisation`` False (the next round of a sprint, on RK4 steps re-derived from this end) it
    leaves out the previous iterate's block Jacobians, which belong to the old steps: the next run's first
    update then only records, and the blocks, scale and multipliers carry over."""
    with np.load(path, allow_pickle=False) as z:
        state = _hessian_entries(z)
    if not same_discretisation:
        state = {k: v for k, v in state.items() if not k.startswith("hessian_previous_")}
    return state or None


def _start_hessian(lin: "_Linearisation", state: dict[str, np.ndarray], n_con: int) -> tuple[float, np.ndarray]:
    """Set ``lin.hessian`` from ``state`` (``read_hessian``'s form); returns its scale and multipliers."""
    multipliers = np.asarray(state["hessian_multipliers"], dtype=float)
    if multipliers.shape != (n_con,):
        raise ValueError(f"the Hessian state holds {multipliers.size} multipliers; this problem has {n_con} "
                         f"constraints")
    lin.hessian.set_state({k[len("hessian_"):]: v for k, v in state.items()})
    return float(state["hessian_scale"]), multipliers.copy()


def _secant_scale(scale: float, linear: float, predicted: float, actual: float) -> float:
    """The Hessian's scale after a taken step d: times the ratio of the objective's second-order change
    along the projected step (actual - g.d) to the model's (predicted - g.d), within [1/10, 10] per step and
    [SCALE_MIN, SCALE_MAX] in all.  Damped BFGS keeps every block positive definite, so where the
    Lagrangian's curvature is indefinite or noisy (stiff contact, finite differences) it overstates
    the curvature along the steps; on the muscle sprint the QP's interior steps then gained about
    twice what the model predicted, every step ("Session 30")."""
    model = predicted - linear
    if not model > 0:
        return scale
    return float(np.clip(scale * np.clip((actual - linear) / model, 0.1, 10.0), SCALE_MIN, SCALE_MAX))


def fslp(shooting: MultipleShooting, w: np.ndarray, options: FSLPOptions = FSLPOptions(), *,
         out_dir: Path | None = None, resume: bool = False, deadline: float | None = None,
         label: str = "fslp", stop: Callable[[np.ndarray], str | None] | None = None,
         hessian_start: dict[str, np.ndarray] | None = None) -> FSLPResult:
    """Feasible SLP from ``w`` (scaled; first projected if it is not feasible to ``options.tolerance``:
    ValueError if that fails).  With ``out_dir`` every taken step, and the end, is checkpointed atomically
    (``CHECKPOINT``), and ``resume`` goes on from it (with second_order, from its quasi-Newton state too, so
    that it takes the steps the uninterrupted run takes).  ``hessian_start`` (``read_hessian``; second_order
    only) starts the quasi-Newton Hessian from another run's end instead of ``options.initial_curvature``;
    a checkpoint that is resumed takes precedence.  No iteration starts after ``deadline``.
    ``stop(w)``, asked after each taken step, ends the ascent there with the status it returns
    (None: go on), e.g. where the problem's discretisation no longer suits the iterate."""
    start = time.perf_counter()
    lin = _Linearisation(shooting, options.initial_curvature if options.second_order else None)
    lower, upper = shooting.scaled_lower, shooting.scaled_upper
    movable = upper > lower
    radius, done, taken = options.radius, 0, 0
    w = np.clip(np.asarray(w, dtype=float).copy(), lower, upper)
    path = None if out_dir is None else Path(out_dir) / CHECKPOINT
    n_con = shooting.n_defect + lin.lower.size
    multipliers, step_multipliers = np.zeros(n_con), np.zeros(n_con)  # at the iterate; of the last QP
    scale = 1.0  # of the quasi-Newton Hessian in the QP (_secant_scale)
    if hessian_start is not None and lin.hessian is None:
        raise ValueError(f"{label}: hessian_start needs FSLPOptions(second_order=True)")
    if resume and path is not None and path.is_file():
        with np.load(path, allow_pickle=False) as z:
            if z["w"].shape != w.shape:
                raise ValueError(f"{path} holds {z['w'].shape[0]} variables; this problem has {w.shape[0]}")
            w, radius, done, taken = z["w"].copy(), float(z["radius"]), int(z["iteration"]), int(z["steps"])
            saved = _hessian_entries(z)
        hessian_start = saved if saved and lin.hessian is not None else hessian_start
        print(f"{label}: resuming from {path} (iteration {done}, radius {radius:.2e})", flush=True)
    if hessian_start is not None:
        scale, multipliers = _start_hessian(lin, hessian_start, n_con)

    current = project(shooting, w, tolerance=options.tolerance, max_iterations=0, verbose=False)  # its violations
    if not current.converged:
        first = current.worst
        current = project(shooting, w, tolerance=options.tolerance, max_iterations=options.newton_iterations,
                          verbose=False)
        if not current.converged:
            raise ValueError(f"{label}: the start is not feasible (max violation {first:.3e}) and Newton's projection "
                             f"stopped at {current.worst:.3e}; FSLP needs a "
                             f"feasible start")
    w = current.w
    history, status, predicted, linear = [], "iteration limit", None, None

    def checkpoint() -> None:
        state = {} if lin.hessian is None else _hessian_state(lin.hessian, scale, multipliers)
        write_npz(path, w=w, radius=np.array(radius), iteration=np.array(done), steps=np.array(taken), **state)

    while done < options.max_iterations:
        if time.perf_counter() - start > options.max_wall_time:
            status = "wall time"
            break
        if past(deadline):
            status = "deadline"
            break
        if linear is None:  # a refused step leaves w, and so its linearisation, as it was
            linear = (*lin(w), shooting.defects(w), shooting.jacobian_matrix(w))
            if lin.hessian is not None:  # the blocks' BFGS update from the step that reached w, and the matrix
                lin.hessian.update(w, multipliers)
                hessian = lin.hessian.matrix(w, 1.0, multipliers)
        f, g, e, je, d0, jac = linear
        box_radius = radius  # this LP's trust box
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
        first_order = -predicted / (max(1.0, abs(f)) * radius)  # the LP's fall per unit radius, relative
        if first_order <= options.stationarity:
            status = "first-order optimal"
            history.append({"iteration": done, "objective": f, "predicted": predicted, "actual": 0.0,
                            "radius": radius, "taken": False, "first_order": first_order,
                            "wall_time": time.perf_counter() - start})
            break
        if lin.hessian is not None:
            step, model_change, qp_multipliers = eqp_step(g, scale * hessian, d, d0, jac, e, je, lin.lower,
                                                          lin.upper, lower - w, upper - w, movable, radius)
            step_multipliers = multipliers if qp_multipliers is None else qp_multipliers
            if model_change < 0:  # else (rounding at a tiny step) the LP's own
                d, predicted = step, model_change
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
        if step_taken and lin.hessian is not None:
            scale = _secant_scale(scale, float(g @ d), predicted, actual)
        if step_taken:
            current, w, taken, linear, multipliers = trial, trial.w, taken + 1, None, step_multipliers
        if ratio > GOOD_RATIO and chord_only:
            radius = min(2.0 * radius, options.max_radius)
        elif ratio < POOR_RATIO:
            radius *= 0.5
        step_size = float(np.max(np.abs(d), initial=0.0))  # |d|_inf: below the box's radius, the QP's own minimum
        history.append({"iteration": done, "objective": f + (actual if step_taken else 0.0), "predicted": predicted,
                        "actual": actual if trial.converged else None, "step": step_size, "box": box_radius,
                        "radius": radius, "taken": bool(step_taken), "first_order": first_order,
                        "projection_steps": projections, "wall_time": time.perf_counter() - start})
        if options.progress:
            print(f"{label} {done:4d}  objective {history[-1]['objective']:.6g}  predicted {predicted:+.3e}  "
                  f"actual {actual:+.3e}  {'taken' if step_taken else 'refused'}  step {step_size:.2e} of "
                  f"{box_radius:.2e}  radius {radius:.2e}  first-order {first_order:.1e}  "
                  + (f"curvature {np.max(np.abs(lin.hessian.blocks)):.1e} x {scale:.1e}  "
                     if lin.hessian is not None else "") +
                  f"{time.perf_counter() - start:7.1f} s", flush=True, file=sys.stdout)
        if path is not None and step_taken:
            checkpoint()
        reason = stop(w) if stop is not None and step_taken else None
        if reason is not None:
            status = reason
            if options.progress:
                print(f"{label}: stopped, {reason}", flush=True)
            break
        if radius < options.min_radius:
            status = "radius below min_radius"
            break
    if path is not None:
        checkpoint()
    return FSLPResult(w=w, objective=lin.objective(w), iterations=done, steps=taken, status=status,
                      converged=status == "first-order optimal", max_defect=current.max_defect,
                      max_violation=current.max_violation,
                      predicted=predicted, radius=radius, wall_time=time.perf_counter() - start, history=history,
                      hessian=None if lin.hessian is None else _hessian_state(lin.hessian, scale, multipliers))
