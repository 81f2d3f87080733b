"""IPOPT (CasADi's bundled build) on a ``MultipleShooting`` NLP.

CasADi's ``nlpsol("ipopt")`` gets the objective and the linear/boundary constraints as
CasADi expressions (exact derivatives) and the continuity defects as a
``casadi.Callback`` whose Jacobian is the transcription's sparse finite difference.
The Hessian is a block-wise damped BFGS per shooting interval (``optimizers.hessian``) or
IPOPT's limited-memory quasi-Newton approximation.  Each iteration
prints one progress line; every ``checkpoint_every`` iterations the iterate goes to
``out_dir/checkpoint.npz``; at the end it holds IPOPT's last iterate (``resume`` goes on
from there) and ``best_iterate.npz`` the best one seen, which a failed solve returns.
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from gait_envs.optimizers.checkpoint import BEST, CHECKPOINT, Checkpoint
from gait_envs.optimizers.hessian import BlockBFGS
from gait_envs.optimizers.shooting import Guess, MultipleShooting


@dataclass(frozen=True)
class SolverOptions:
    """IPOPT settings (names follow IPOPT's options where there is one)."""

    max_iterations: int = 3000
    tolerance: float = 1e-4  # IPOPT tol: scaled overall optimality error
    constraint_tolerance: float = 1e-6  # constr_viol_tol: max |defect| [m, rad, m/s, rad/s] (thesis 1e-6)
    acceptable_tolerance: float = 1e-2  # acceptable_tol, with the same constraint tolerance
    acceptable_iterations: int = 15  # acceptable_iter
    hessian: str = "block-bfgs"  # "block-bfgs" (optimizers.hessian) or IPOPT's "limited-memory"
    hessian_memory: int = 20  # limited_memory_max_history (limited-memory only)
    hessian_start: float = 0.0  # block-bfgs: curvature x identity of each block before its first update
    mu_strategy: str = "adaptive"
    mu_init: float = 0.1  # initial barrier parameter (small: the guess is a good, feasible point)
    bound_push: float = 1e-2  # bound_push and bound_frac: how far IPOPT moves the guess off its bounds
    bound_frac: float = 1e-2
    objective_scaling: float = 1.0  # obj_scaling_factor (< 1: feasibility weighs more in the filter)
    infeasibility_limit: float = 1e4  # theta_max_fact: the filter rejects steps above this x max(1, initial violation)
    second_order_corrections: int = 4  # max_soc: each one costs a rollout of all intervals
    max_wall_time: float = 1e20  # s
    checkpoint_every: int = 10  # iterations between checkpoints (0: none)
    # Projection candidates: the lowest-objective iterate at or below each of these max
    # violations [physical units] is kept (IPOPT's iterates on stiff contact cycle near,
    # not on, the constraints; ``optimizers.feasibility.project`` finishes the job).
    candidate_violations: tuple[float, ...] = (1e-3, 3e-3, 1e-2)
    # Stall stop (0: none): IPOPT stops once its iterate, near-feasible (within the largest candidate violation),
    # has moved the objective by at most stall_change x max(1, |objective|) over the last stall_iterations
    # iterations while the violation did not halve. On the muscle sprint the iterates creep at violations of
    # about 1e-3 for the rest of the budget there (docs/model-notes.md, "Session 27"); the projection then ends it.
    stall_iterations: int = 0
    stall_change: float = 1e-4
    print_level: int = 0  # IPOPT's own output (0: only the progress lines below)
    progress: bool = True  # one line per iteration

    def __post_init__(self):
        for name in ("max_iterations", "acceptable_iterations", "hessian_memory", "checkpoint_every", "print_level",
                     "second_order_corrections", "stall_iterations"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 0:
                raise ValueError(f"SolverOptions.{name} must be a non-negative integer, got {value!r}")
        if not (np.isfinite(self.hessian_start) and self.hessian_start >= 0):
            raise ValueError(f"SolverOptions.hessian_start must be a non-negative number, got {self.hessian_start!r}")
        for name in ("tolerance", "constraint_tolerance", "acceptable_tolerance", "max_wall_time", "mu_init",
                     "bound_push", "bound_frac", "objective_scaling", "infeasibility_limit", "stall_change"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"SolverOptions.{name} must be a positive number, got {value!r}")
        if self.mu_strategy not in ("adaptive", "monotone"):
            raise ValueError(f"SolverOptions.mu_strategy must be 'adaptive' or 'monotone', got {self.mu_strategy!r}")
        if self.hessian not in ("block-bfgs", "limited-memory"):
            raise ValueError(f"SolverOptions.hessian must be 'block-bfgs' or 'limited-memory', got {self.hessian!r}")
        if not all(np.isfinite(v) and v > 0 for v in self.candidate_violations):
            raise ValueError(f"SolverOptions.candidate_violations must be positive numbers, "
                             f"got {self.candidate_violations!r}")
        if self.print_level > 12:
            raise ValueError(f"SolverOptions.print_level must be 0..12, got {self.print_level!r}")

    def ipopt(self) -> dict:
        return {
            "hessian_approximation": "exact" if self.hessian == "block-bfgs" else "limited-memory",
            "limited_memory_max_history": self.hessian_memory,
            "max_iter": self.max_iterations,
            "tol": self.tolerance,
            "constr_viol_tol": self.constraint_tolerance,
            "acceptable_tol": self.acceptable_tolerance,
            "acceptable_constr_viol_tol": self.constraint_tolerance,
            "acceptable_iter": self.acceptable_iterations,
            "mu_strategy": self.mu_strategy,
            "mu_init": self.mu_init,
            "bound_push": self.bound_push,
            "bound_frac": min(self.bound_frac, 0.5),
            "obj_scaling_factor": self.objective_scaling,
            "theta_max_fact": self.infeasibility_limit,
            "max_soc": self.second_order_corrections,
            "max_wall_time": float(self.max_wall_time),
            "print_level": self.print_level,
            "sb": "yes",
        }


@dataclass
class SolveResult:
    w: np.ndarray  # scaled NLP variables of the returned iterate
    status: str  # IPOPT's return status
    success: bool  # IPOPT converged (to tolerance or to the acceptable level)
    iterations: int  # over all resumed runs
    objective: float
    max_defect: float  # max |continuity defect| of the returned iterate [physical units]
    max_violation: float  # max violation of all constraints and bounds
    wall_time: float  # s, this run
    history: list  # (iteration, objective, violation) per iteration
    last_w: np.ndarray | None = None  # IPOPT's own last iterate (w is the best one when it failed)
    # Checkpoints, sorted by objective: the lowest one per SolverOptions.candidate_violations level
    candidates: list = field(default_factory=list)


class _Defects(ca.Callback):
    """g(w) = continuity defects, with the sparse FD Jacobian."""

    def __init__(self, shooting: MultipleShooting):
        ca.Callback.__init__(self)
        self.shooting = shooting
        self._jacobian = None
        self.construct("defects", {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.shooting.n_var, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.shooting.n_defect, 1)

    def eval(self, arg):
        return [ca.DM(self.shooting.defects(np.asarray(arg[0]).ravel()))]

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        # Without it CasADi takes the defect Jacobian as dense, and IPOPT factors a dense KKT matrix.
        return self.shooting.jacobian_sparsity

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _DefectJacobian(name, self.shooting, opts)
        return self._jacobian


class _DefectJacobian(ca.Callback):
    def __init__(self, name, shooting: MultipleShooting, opts):
        ca.Callback.__init__(self)
        self.shooting = shooting
        self._last: tuple[bytes, ca.DM] | None = None
        self.construct(name, opts)

    def get_n_in(self):
        return 2  # w, nominal defects

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.shooting.n_var if i == 0 else self.shooting.n_defect, 1)

    def get_sparsity_out(self, i):
        return self.shooting.jacobian_sparsity

    def eval(self, arg):
        w = np.asarray(arg[0]).ravel()
        if self._last is None or self._last[0] != w.tobytes():
            self._last = (w.tobytes(), ca.DM(self.shooting.jacobian_sparsity, self.shooting.jacobian(w)))
        return [self._last[1]]


class _Monitor(ca.Callback):
    """IPOPT's intermediate callback: progress line, best iterate, checkpoints."""

    def __init__(self, *, n_var: int, lbg, ubg, lbx, ubx, options: SolverOptions, out_dir: Path | None,
                 first_iteration: int):
        ca.Callback.__init__(self)
        self.n_var, self.n_con = n_var, len(lbg)
        self.lbg, self.ubg, self.lbx, self.ubx = lbg, ubg, lbx, ubx
        self.options, self.out_dir = options, out_dir
        self.iteration = first_iteration - 1
        self.history: list[tuple[int, float, float]] = []
        self.best: Checkpoint | None = None
        self.candidates: dict[float, Checkpoint] = {}
        self.start = time.perf_counter()
        self.stalled = False
        self.construct("monitor", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = {"x": self.n_var, "f": 1, "g": self.n_con, "lam_x": self.n_var, "lam_g": self.n_con, "lam_p": 0}
        return ca.Sparsity.dense(n[ca.nlpsol_out(i)], 1)

    def violation(self, w, g) -> float:
        return float(max(np.max(self.lbg - g, initial=0.0), np.max(g - self.ubg, initial=0.0),
                         np.max(self.lbx - w, initial=0.0), np.max(w - self.ubx, initial=0.0)))

    def eval(self, arg):
        self.iteration += 1
        w, f, g = (np.asarray(a).ravel() for a in arg[:3])
        cp = Checkpoint(w=w.copy(), lam_x=np.asarray(arg[3]).ravel(), lam_g=np.asarray(arg[4]).ravel(),
                        iteration=self.iteration, objective=float(f[0]), violation=self.violation(w, g))
        self.history.append((cp.iteration, cp.objective, cp.violation))
        if self.best is None or self._better(cp, self.best):
            self.best = cp
        for level in self.options.candidate_violations:
            held = self.candidates.get(level)
            if cp.violation <= level and (held is None or cp.objective < held.objective):
                self.candidates[level] = cp
        if self.options.progress:
            print(f"iter {cp.iteration:5d}  objective {cp.objective:.6g}  violation {cp.violation:.3e}  "
                  f"{time.perf_counter() - self.start:7.1f} s", flush=True, file=sys.stdout)
        every = self.options.checkpoint_every
        if self.out_dir is not None and every and cp.iteration % every == 0:
            cp.save(self.out_dir / CHECKPOINT)
            self.best.save(self.out_dir / BEST)
        self.stalled = self._stalled()
        if self.stalled:
            print(f"IPOPT stalled: the objective moved by at most {self.options.stall_change:g} (relative) in "
                  f"{self.options.stall_iterations} iterations near the constraints; stopped", flush=True)
        return [int(self.stalled)]  # non-zero: IPOPT stops (User_Requested_Stop)

    def _stalled(self) -> bool:
        """``SolverOptions.stall_iterations``' test on the history of this solve."""
        k = self.options.stall_iterations
        if not k or len(self.history) <= k:
            return False
        (_, f0, v0), (_, f, v) = self.history[-1 - k], self.history[-1]
        return (v <= max(self.options.candidate_violations) and v >= 0.5 * v0
                and abs(f - f0) <= self.options.stall_change * max(1.0, abs(f)))

    def _better(self, a: Checkpoint, b: Checkpoint) -> bool:
        """Feasible beats infeasible; among feasible the lower objective, else the lower violation."""
        tol = self.options.constraint_tolerance
        fa, fb = a.violation <= tol, b.violation <= tol
        if fa != fb:
            return fa
        return a.objective < b.objective if fa else a.violation < b.violation


def pushed_start(w: np.ndarray, lower: np.ndarray, upper: np.ndarray, options: SolverOptions) -> np.ndarray:
    """``w`` moved off its bounds as IPOPT's initialisation moves it (by bound_push x max(1, |bound|),
    at most bound_frac of a two-sided range).  IPOPT pushes off bounds it has first relaxed by
    bound_relax_factor (1e-8), so it leaves this start where it is.  IPOPT takes its gradient-based
    scaling at the start it is given and iterates from the pushed one: given an unpushed start it
    evaluates the defect Jacobian (1 + nx + nu rollouts of every interval) at both.  Fixed
    variables (lower == upper) are left alone."""
    w = np.asarray(w, dtype=float).copy()
    frac = min(options.bound_frac, 0.5)
    width = upper - lower
    free = width > 0
    with np.errstate(invalid="ignore"):  # an infinite bound's push is inf, and masked below
        p_lo = np.minimum(options.bound_push * np.maximum(1.0, np.abs(lower)), frac * width)  # one-sided: width inf
        p_hi = np.minimum(options.bound_push * np.maximum(1.0, np.abs(upper)), frac * width)
        lo = np.where(free & np.isfinite(lower), lower + p_lo, -np.inf)
        hi = np.where(free & np.isfinite(upper), upper - p_hi, np.inf)
    return np.where(free, np.minimum(np.maximum(w, lo), hi), w)


def solve(shooting: MultipleShooting, guess: Guess, options: SolverOptions = SolverOptions(), *,
          out_dir: Path | None = None, resume: bool = False) -> SolveResult:
    """Solves the NLP from ``guess`` (or from ``out_dir``'s checkpoint with ``resume``), the
    guess first moved off its bounds as IPOPT would move it (``pushed_start``)."""
    w0 = pushed_start(shooting.check_guess(guess), shooting.scaled_lower, shooting.scaled_upper, options)
    w = ca.MX.sym("w", shooting.n_var)
    defects = _Defects(shooting)
    extra, lbe, ube, _ = shooting.constraints(w)
    g = ca.vertcat(defects(w), extra)
    lbg = np.concatenate([np.zeros(shooting.n_defect), lbe])
    ubg = np.concatenate([np.zeros(shooting.n_defect), ube])
    lbx, ubx = shooting.scaled_lower, shooting.scaled_upper
    out_dir = None if out_dir is None else Path(out_dir)
    first_iteration, lam_x0, lam_g0 = 0, None, None
    warm = {}
    if resume:
        if out_dir is None:
            raise ValueError("resume needs an out_dir holding a checkpoint")
        path = out_dir / CHECKPOINT
        if path.is_file():
            cp = Checkpoint.load(path, n_var=shooting.n_var, n_con=len(lbg))
            w0, lam_x0, lam_g0, first_iteration = cp.w, cp.lam_x, cp.lam_g, cp.iteration
            warm = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-9, "warm_start_mult_bound_push": 1e-9}
            print(f"resuming from {path} (iteration {cp.iteration}, violation {cp.violation:.3e})", flush=True)
        else:
            print(f"no checkpoint at {path}: starting from the initial guess", flush=True)
    monitor = _Monitor(n_var=shooting.n_var, lbg=lbg, ubg=ubg, lbx=lbx, ubx=ubx, options=options,
                       out_dir=out_dir, first_iteration=first_iteration)
    objective = shooting.objective(w)
    nlp = {"x": w, "f": objective, "g": g}
    solver_options = {
        "ipopt": {**options.ipopt(), **warm},
        "print_time": False,
        "iteration_callback": monitor,
        "iteration_callback_ignore_errors": False,
    }
    if options.hessian == "block-bfgs":
        hessian = BlockBFGS(shooting, w, objective, extra, n_con=len(lbg), initial_curvature=options.hessian_start)
        solver_options["hess_lag"] = hessian
    solver = ca.nlpsol("shooting", "ipopt", nlp, solver_options)
    args = {"x0": w0, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
    if lam_x0 is not None:
        args.update(lam_x0=lam_x0, lam_g0=lam_g0)
    start = time.perf_counter()
    sol = solver(**args)
    wall = time.perf_counter() - start
    stats = solver.stats()
    status = "Stalled" if monitor.stalled else str(stats.get("return_status", "unknown"))
    success = bool(stats.get("success", False))
    w_final = np.asarray(sol["x"]).ravel()
    final = Checkpoint(w=w_final, lam_x=np.asarray(sol["lam_x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel(),
                       iteration=monitor.iteration, objective=float(sol["f"]),
                       violation=monitor.violation(w_final, np.asarray(sol["g"]).ravel()))
    last = final
    if not success and monitor.best is not None and monitor._better(monitor.best, final):
        final = monitor.best
    if out_dir is not None:
        last.save(out_dir / CHECKPOINT)  # --resume continues where IPOPT stopped
        final.save(out_dir / BEST)
    max_defect = float(np.max(np.abs(shooting.defects(final.w))))
    if not success:
        print(f"IPOPT did not converge: {status}; its most feasible iterate is iteration {final.iteration} "
              f"(objective {final.objective:.6g}, violation {final.violation:.3e}); the last one and the "
              f"near-feasible ones are kept as candidates for projection", flush=True)
    candidates = sorted({id(c): c for c in monitor.candidates.values()}.values(), key=lambda c: c.objective)
    return SolveResult(w=final.w, status=status, success=success, iterations=monitor.iteration,
                       objective=final.objective, max_defect=max_defect, max_violation=final.violation,
                       wall_time=wall, history=monitor.history, last_w=w_final, candidates=candidates)


def default_threads() -> int:
    """Rollout threads: the CPUs this process may use."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def options_dict(options: SolverOptions) -> dict:
    return asdict(options)
