"""Newton projection of an iterate onto the continuity and node constraints (``project``), and
a Levenberg-Marquardt restoration for guesses far from them (``restore``).

IPOPT's iterates on the SLIP sprint improve t_f long before their continuity defects
reach 1e-6 (the contact law is stiff, the Hessian a quasi-Newton one).  With t_f held,
the minimum-norm Newton step dw = -A^T (A A^T)^-1 r on the violated constraints r
(scaled variables, fixed variables excluded, those on a bound held there unless the step
frees them inwards; halved until the largest violation falls) converges quadratically from
such iterates, so an improved, feasible trajectory comes out of any stopped solve.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from gait_envs.optimizers.shooting import MultipleShooting

REGULARISATION = 1e-12  # added to A A^T's diagonal (scaled units)
MAX_HALVINGS = 8  # step halvings before the projection gives up
LM_DAMPING = 1e-6  # restore: initial Levenberg-Marquardt damping (scaled units)
LM_RETRIES = 12  # restore: damping increases (x 2, 4, 8, ...: at most 2^78) before it gives up
LM_MIN_GAIN = 1e-3  # restore: least gain ratio (actual over predicted fall of |r|^2) of an accepted step
FINISH_ITERATIONS = 5  # restore_then_project: Levenberg-Marquardt iterations after a stalled Newton projection
ACTIVE_SET_PASSES = 4  # project, restore: step computations of the bounds' active set (_bounded_step)


def past(deadline: float | None, verbose: bool = False, what: str = "") -> bool:
    """Whether ``deadline`` (a ``time.perf_counter()`` value; None: none) has passed: a projection or
    restoration then starts no further iteration, so the time after a solve is bounded too."""
    if deadline is None or time.perf_counter() < deadline:
        return False
    if verbose:
        print(f"{what}: deadline passed; stopped", flush=True)
    return True


@dataclass
class Projection:
    w: np.ndarray  # scaled variables
    max_defect: float  # max |continuity defect| [physical units]
    max_violation: float  # max violation of the node constraints
    iterations: int
    converged: bool

    @property
    def worst(self) -> float:
        """The larger of the two violations [physical units]."""
        return max(self.max_defect, self.max_violation)


def project(shooting: MultipleShooting, w: np.ndarray, *, tolerance: float = 1e-9, max_iterations: int = 30,
            verbose: bool = True, bounds: tuple[np.ndarray, np.ndarray] | None = None,
            contraction: float | None = None, min_iterations: int = 0, deadline: float | None = None,
            chord: sp.spmatrix | None = None, release_bounds: bool = True) -> Projection:
    """Newton iterations on the defects and node constraints with t_f fixed, until the
    largest violation is below ``tolerance`` (physical units) or ``max_iterations``; ``bounds``
    (scaled lower, upper) as ``restore``'s.  With ``contraction``, also once an iteration past
    ``min_iterations`` cut the largest violation by less than that factor: Newton has left its
    quadratic convergence, and more steps of it are spent in vain.  No iteration starts after
    ``deadline`` (a ``time.perf_counter()`` value; ``past``).  ``chord``: a defect Jacobian taken
    near ``w`` (``shooting.jacobian_matrix``) used for every step instead of a fresh one (the chord
    method: each step costs one rollout of the intervals instead of 1 + nx + nu; it converges
    linearly, as fast as that Jacobian is close to the one at the iterates).  A variable on a bound
    is held there unless the minimum-norm step's multipliers move it inwards (``_bounded_step``;
    ``release_bounds=False`` holds every one: the plain Newton step): an end with activations on
    their floor may need some of them off it."""
    if contraction is not None and not 0.0 < contraction < 1.0:
        raise ValueError(f"contraction={contraction!r} must lie in (0, 1)")
    _check_tolerance(tolerance)
    node_fun, lower, upper, lo, hi, movable, w = _setup(shooting, w, bounds)

    def violations(v):
        d = shooting.defects(v)
        e, je = node_fun(v)
        e = np.asarray(e).ravel()
        r = e - np.clip(e, lower, upper)
        worst = max(float(np.max(np.abs(d))), float(np.max(np.abs(r), initial=0.0)))
        return d, r, je, (worst if np.isfinite(worst) else np.inf)

    best, before = None, np.inf
    d, r_node, je, worst = violations(w)
    for iteration in range(max_iterations + 1):
        defect, node_violation = float(np.max(np.abs(d))), float(np.max(np.abs(r_node), initial=0.0))
        if not np.isfinite(worst):
            if best is None:
                best = Projection(w.copy(), np.inf, np.inf, iteration, False)  # a diverging simulation
            break
        if best is None or max(defect, node_violation) < best.worst:
            best = Projection(w.copy(), defect, node_violation, iteration, False)
        if verbose:
            print(f"projection {iteration:2d}: max defect {defect:.3e}, node constraints {node_violation:.3e}",
                  flush=True)
        if max(defect, node_violation) <= tolerance:
            best.converged = True
            break
        if iteration == max_iterations or (contraction is not None and iteration >= max(min_iterations, 1)
                                           and worst > contraction * before) or past(deadline, verbose, "projection"):
            break
        rows = np.flatnonzero((lower == upper) | (r_node != 0))
        defect_jacobian = shooting.jacobian_matrix(w) if chord is None else chord
        jac = sp.vstack([defect_jacobian, sp.csc_matrix(je.sparse())[rows]]).tocsc()
        residual = np.concatenate([d, r_node[rows]])
        step = _bounded_step(jac, residual, w, lo, hi, movable, REGULARISATION, hold=True,
                              release=release_bounds)
        # Halve the Newton step until the largest violation falls (a stiff contact can make
        # the full step overshoot into a diverging simulation).
        for _ in range(MAX_HALVINGS):
            trial = np.clip(w + step, lo, hi)
            d_t, r_t, je_t, worst_t = violations(trial)
            if worst_t < worst:
                break
            step *= 0.5
        else:
            break
        before, (w, d, r_node, je, worst) = worst, (trial, d_t, r_t, je_t, worst_t)
    return best


def restore(shooting: MultipleShooting, w: np.ndarray, *, tolerance: float = 1e-7, max_iterations: int = 60,
            verbose: bool = True, bounds: tuple[np.ndarray, np.ndarray] | None = None,
            hold_final_time: bool = True, stall: tuple[int, float] | None = None,
            deadline: float | None = None) -> Projection:
    """Levenberg-Marquardt on the sum of squared violations (defects, node, trajectory and
    periodicity constraints) with t_f fixed, for a guess far from feasible (e.g. a resampled
    reflex walk clipped to the bounds), where ``project``'s max-norm step halving stalls:
    the step dw = -A^T (A A^T + lam I)^-1 r is accepted when the gain ratio rho (the fall of
    |r|^2 over the fall its linearisation predicts) is above ``LM_MIN_GAIN``, and lam follows
    rho (Nielsen's update: lam x max(1/3, 1 - (2 rho - 1)^3) on acceptance, x 2, 4, 8, ... on
    rejection), so the step grows where the linearisation holds and shrinks where it does not.
    A variable on a bound that the step would push outwards is held there and the step
    recomputed without it (an active set); one moved inwards leaves the bound.
    ``bounds`` (scaled lower, upper) replace the transcription's variable bounds, e.g. wider ones
    that hold a guess outside them.  ``hold_final_time=False`` lets t_f move within its bounds too
    (a continuation whose constraints fix no step time).  ``stall`` = (k, fall) also stops once the
    residual's 2-norm fell by less than the fraction ``fall`` over the last k iterations: they
    creep there, and a finish from that end (``max_speed.finish_step``) gains more per Jacobian.
    No iteration starts after ``deadline`` (a ``time.perf_counter()`` value; ``past``)."""
    if stall is not None and not (int(stall[0]) >= 1 and 0.0 < stall[1] < 1.0):
        raise ValueError(f"stall={stall!r} must be (iterations >= 1, a fall in (0, 1))")
    _check_tolerance(tolerance)
    residual, jacobian, lo, hi, movable, w = restoration_residual(shooting, w, bounds=bounds,
                                                                  hold_final_time=hold_final_time)
    n_defect = shooting.n_defect

    def result(v, r, iteration, converged):
        return Projection(v, float(np.max(np.abs(r[:n_defect]))), float(np.max(np.abs(r[n_defect:]), initial=0.0)),
                          iteration, converged)

    damping, r = LM_DAMPING, residual(w)
    if not np.all(np.isfinite(r)):
        return result(w, np.full_like(r, np.inf), 0, False)
    norms = []
    for iteration in range(max_iterations + 1):
        norms.append(float(np.linalg.norm(r)))
        if verbose:
            print(f"restoration {iteration:2d}: max violation {np.max(np.abs(r)):.3e}, 2-norm {norms[-1]:.3e}, "
                  f"damping {damping:.1e}", flush=True)
        if np.max(np.abs(r)) <= tolerance or iteration == max_iterations or past(deadline, verbose, "restoration"):
            break
        if stall is not None and iteration >= stall[0] and norms[-1] > (1.0 - stall[1]) * norms[-1 - int(stall[0])]:
            if verbose:
                print(f"restoration: the 2-norm fell by less than {stall[1]:.0%} in {int(stall[0])} iterations; "
                      f"stopped", flush=True)
            break
        jac = jacobian(w, r)
        growth = 2.0
        for _ in range(LM_RETRIES):
            step = _bounded_step(jac, r, w, lo, hi, movable, damping)
            trial = np.clip(w + step, lo, hi)
            r_trial = residual(trial)
            predicted = r @ r - np.sum((r + jac @ (trial - w)) ** 2)
            gain = (r @ r - r_trial @ r_trial) / predicted if predicted > 0 else -np.inf
            if np.all(np.isfinite(r_trial)) and gain > LM_MIN_GAIN:
                w, r = trial, r_trial
                damping = max(damping * max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3), REGULARISATION)
                break
            damping *= growth
            growth *= 2.0
        else:
            break
    return result(w, r, iteration, bool(np.max(np.abs(r)) <= tolerance))


def restoration_residual(shooting: MultipleShooting, w: np.ndarray, *,
                         bounds: tuple[np.ndarray, np.ndarray] | None = None, hold_final_time: bool = True):
    """(residual, jacobian, lo, hi, movable, w clipped) of ``restore``: residual(v) is the
    continuity defects, then each constraint's violation e - clip(e, lower, upper) [physical
    units]; jacobian(v, r) its own Jacobian at v (r = residual(v)); lo, hi the scaled variable
    bounds (``bounds``, else the transcription's); movable the variables that may move."""
    node_fun, lower, upper, lo, hi, movable, w = _setup(shooting, w, bounds, hold_final_time)
    n_defect = shooting.n_defect

    def residual(v):
        e = np.asarray(node_fun(v)[0]).ravel()
        return np.concatenate([shooting.defects(v), e - np.clip(e, lower, upper)])

    def jacobian(v, r):
        # A row of e - clip(e, lower, upper) is e's row where the constraint is an equality or
        # violated, and zero where an inequality holds (taking e's row there would freeze that
        # constraint's value, e.g. every foot height of a flight clearance).
        e_jac = sp.csr_matrix(node_fun(v)[1].sparse())
        binding = (lower == upper) | (r[n_defect:] != 0)
        e_jac = sp.diags(binding.astype(float)) @ e_jac
        return sp.vstack([shooting.jacobian_matrix(v), e_jac]).tocsc()

    return residual, jacobian, lo, hi, movable, w


def restore_then_project(shooting: MultipleShooting, w: np.ndarray, *, tolerance: float, iterations: int,
                         verbose: bool = True, deadline: float | None = None) -> Projection:
    """``restore`` (at most ``iterations``), then ``project`` from its end if it stopped short:
    Levenberg-Marquardt reaches the region where Newton's steps converge, Newton finishes there.
    Where Newton stalls too (a walking round's re-seat stopped so at 2.5e-7 against 1e-7, when
    Newton's steps still held every variable on a bound), ``restore`` goes on from the better of
    the two ends for at most ``FINISH_ITERATIONS`` (and at most ``iterations``: no iterations asked, none run); its
    active set frees the variables its step moves inwards.  The best of the three ends is returned.
    None starts an iteration after ``deadline``."""
    restored = restore(shooting, w, tolerance=tolerance, max_iterations=iterations, verbose=verbose, deadline=deadline)
    if restored.converged:
        return restored
    projected = project(shooting, restored.w, tolerance=tolerance, max_iterations=iterations, verbose=verbose,
                        deadline=deadline)
    projected = replace(projected, iterations=restored.iterations + projected.iterations)
    finish = min(FINISH_ITERATIONS, iterations)
    if projected.converged or not finish or not np.isfinite(projected.worst) or past(deadline):
        return projected
    start = projected if projected.worst <= restored.worst else restored
    finished = restore(shooting, start.w, tolerance=tolerance, max_iterations=finish, verbose=verbose,
                       deadline=deadline)
    finished = replace(finished, iterations=projected.iterations + finished.iterations)
    return finished if finished.converged or finished.worst <= start.worst else replace(
        start, iterations=finished.iterations)


def reseat(shooting: MultipleShooting, w: np.ndarray, columns, *, sweeps: int = 2) -> np.ndarray:
    """``w`` (scaled) with the states ``columns`` (indices into a node's state) re-made at every node
    but the first by integrating each interval from the node before, the other states and the
    controls kept; between sweeps the first node's ``columns`` are taken from the last one's
    mirror image (the problem's periodicity, if it has one, for the columns it does not exclude).
    Their defects vanish without a derivative: where Gauss-Newton steps creep on them (the fibre of a
    near-isometric soleus in late stance, docs/model-notes.md "Session 17"), the drift moves onto
    the other states, where Newton's steps converge."""
    columns = np.asarray(columns, dtype=int)
    if sweeps < 1 or columns.ndim != 1 or np.any((columns < 0) | (columns >= shooting.problem.layout.nx)):
        raise ValueError(f"reseat needs sweeps >= 1 and state columns in [0, {shooting.problem.layout.nx}), got "
                         f"sweeps={sweeps!r}, columns={columns.tolist()!r}")
    tf, states, controls = shooting.unpack(shooting.unscale(np.asarray(w, dtype=float)))
    states = states.copy()
    for sweep in range(sweeps):
        if sweep:
            for per in shooting.problem.periodicity:  # s_last = mirror(s_first), solved for s_first
                first = np.empty_like(states[-1])
                first[per.mapping.source] = states[-1] / per.mapping.sign
                wrapped = [c for c in columns if c not in per.exclude]
                states[0, wrapped] = first[wrapped]
        for j in range(len(states) - 1):
            states[j + 1, columns] = shooting.integrate(tf, states[j:j + 1], controls[j:j + 1], intervals=[j])[0, columns]
    return shooting.scale(shooting.pack(tf, states, controls))


def _check_tolerance(tolerance: float) -> None:
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be a positive number, got {tolerance!r}")


def _setup(shooting: MultipleShooting, w: np.ndarray,
           bounds: tuple[np.ndarray, np.ndarray] | None = None, hold_final_time: bool = True):
    """What both Newton schemes need: the constraints' function and Jacobian with their bounds,
    the scaled variable bounds (``bounds``, else the transcription's), the movable variables (t_f
    held unless ``hold_final_time`` is false) and ``w`` clipped to the bounds."""
    sym = ca.MX.sym("w", shooting.n_var)
    expr, lower, upper, _ = shooting.constraints(sym)
    node_fun = ca.Function("constraints", [sym], [expr, ca.jacobian(expr, sym)])
    lo, hi = (shooting.scaled_lower, shooting.scaled_upper) if bounds is None else bounds
    movable = hi > lo
    movable[0] &= not hold_final_time
    return node_fun, lower, upper, lo, hi, movable, np.clip(np.asarray(w, dtype=float).copy(), lo, hi)


def _bounded_step(jac: sp.csc_matrix, r: np.ndarray, w: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  movable: np.ndarray, damping: float, *, hold: bool = False, release: bool = False) -> np.ndarray:
    """Damped minimum-norm Gauss-Newton step dw = -A^T m, (A A^T + damping I) m = r, over the movable
    variables not held on a bound (at most ``ACTIVE_SET_PASSES`` computations).  A free variable on
    a bound that the step pushes outwards is held there for good.  ``hold`` starts with every
    variable on a bound held (else free); ``release`` then frees each held one once where -A^T m,
    the step it would take (the sign of its bound multiplier), points inwards: the minimum-norm step
    subject to the bounds wants it off its bound."""
    on_lower, on_upper = movable & (w <= lo), movable & (w >= hi)
    held = (on_lower | on_upper) if hold else np.zeros_like(movable)
    releasable = held & release
    step = np.zeros_like(w)
    for _ in range(ACTIVE_SET_PASSES):
        free = movable & ~held
        a = jac[:, free]
        multipliers = spla.spsolve((a @ a.T + damping * sp.identity(a.shape[0])).tocsc(), r)
        direction = -(jac.T @ multipliers)
        step = np.zeros_like(w)
        step[free] = direction[free]
        outward = free & ((on_lower & (step < 0)) | (on_upper & (step > 0)))
        inward = releasable & ((on_lower & (direction > 0)) | (on_upper & (direction < 0)))
        if not (outward.any() or inward.any()):
            break
        held = (held | outward) & ~inward
        releasable &= ~inward
    return step
