"""Multiple-shooting optimiser on problems with known optima, and its building blocks."""
from __future__ import annotations

from dataclasses import replace

import casadi as ca
import mujoco
import numpy as np
import pytest

from gait_envs.io import read_solution, write_solution
from gait_envs.optimizers import (AverageSpeed, ControlEffort, Displacement, FinalTime, Guess, MeanVelocity,
                        MultipleShooting,
                        ShootingProblem, SolverOptions, StateLayout, SymmetryMapping, resample, solution_arrays,
                        solution_substeps,
                        solve)
from gait_envs.optimizers import examples
from gait_envs.optimizers.checkpoint import CHECKPOINT
from gait_envs.optimizers.diagnostics import active_trajectory_constraints
from gait_envs.optimizers.examples import line_guess

MASS = 2.0  # kg
FORCE = 3.0  # N, motor bound
POINT_MASS = f"""
<mujoco><option timestep="0.01" integrator="RK4" gravity="0 0 0"/>
  <worldbody><body><joint name="x" type="slide" axis="1 0 0"/>
    <inertial pos="0 0 0" mass="{MASS}" diaginertia="1 1 1"/></body></worldbody>
  <actuator><motor name="F" joint="x" ctrlrange="-{FORCE} {FORCE}"/></actuator>
</mujoco>"""
# Two unit masses on parallel rails, a mirror-symmetric pair ("R" and "L").
TWO_MASSES = """
<mujoco><option timestep="0.01" integrator="RK4" gravity="0 0 0"/>
  <worldbody>
    <body><joint name="x_R" type="slide" axis="1 0 0"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>
    <body><joint name="x_L" type="slide" axis="1 0 0"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>
  </worldbody>
  <actuator><motor name="F_R" joint="x_R" ctrlrange="-10 10"/><motor name="F_L" joint="x_L" ctrlrange="-10 10"/></actuator>
</mujoco>"""
QUIET = SolverOptions(tolerance=1e-10, constraint_tolerance=1e-10, progress=False, checkpoint_every=0)


def point_mass_problem(distance: float = 1.5, n_nodes: int = 21) -> ShootingProblem:
    return examples.point_mass_problem(mujoco.MjModel.from_xml_string(POINT_MASS), distance, n_nodes)


def test_minimum_time_point_mass_is_bang_bang():
    """Rest-to-rest in minimum time under |F| <= F_max: t* = 2 sqrt(D m / F_max), full
    force forward for the first half, full braking for the second (exact with an even
    number of intervals: RK4 integrates constant acceleration exactly)."""
    distance = 1.5
    p = point_mass_problem(distance)
    shooting = MultipleShooting(p)
    result = solve(shooting, line_guess(p, distance, 3.0), QUIET)
    assert result.success, result.status
    assert result.objective == pytest.approx(2.0 * np.sqrt(distance * MASS / FORCE), rel=1e-7)
    _, _, u = shooting.unpack(shooting.unscale(result.w))
    np.testing.assert_allclose(u[:10, 0], FORCE, atol=1e-5)
    np.testing.assert_allclose(u[10:, 0], -FORCE, atol=1e-5)
    assert result.max_defect < 1e-8


def test_average_speed_constraint_over_the_trajectory():
    """(x_n - x_1) / t_f <= 0.6 m/s binds a minimum-time motion whose free optimum averages
    0.75 m/s: t_f = 1.5 m / 0.6 m/s = 2.5 s, with the constraint active; an equality works too."""
    for lower, upper in ((0.0, 0.6), (0.6, 0.6)):
        p = point_mass_problem(1.5)
        p.add_constraint("average speed [m/s]", MeanVelocity(), lower=lower, upper=upper)
        shooting = MultipleShooting(p)
        result = solve(shooting, line_guess(p, 1.5, 3.0), QUIET)
        assert result.success, result.status
        assert result.objective == pytest.approx(2.5, rel=1e-7)
        tf, states, _ = shooting.unpack(shooting.unscale(result.w))
        assert (states[-1, 0] - states[0, 0]) / tf == pytest.approx(0.6, rel=1e-7)
        _, _, u = shooting.unpack(shooting.unscale(result.w))
        listed = active_trajectory_constraints(p, tf, states, u)
        assert listed == ([] if lower == upper else ["average speed [m/s][0] upper"])  # equalities are left out
    with pytest.raises(ValueError, match="lower <= upper"):
        point_mass_problem().add_constraint("speed", MeanVelocity(), lower=1.0, upper=0.5)
    with pytest.raises(ValueError, match="expression"):
        point_mass_problem().add_constraint("speed", 0.5, lower=0.5)


def test_solution_replays_with_plain_mj_step(tmp_path):
    """solution.npz: every interval re-simulated with mj_step at its timestep from its
    start node lands on the next node within the continuity tolerance."""
    p = point_mass_problem(1.0, n_nodes=11)
    shooting = MultipleShooting(p)
    result = solve(shooting, line_guess(p, 1.0, 2.0), QUIET)
    write_solution(tmp_path / "solution.npz", **solution_arrays(shooting, result.w))
    sol = read_solution(tmp_path / "solution.npz")
    model = mujoco.MjModel.from_xml_string(POINT_MASS)
    data = mujoco.MjData(model)
    worst = 0.0
    for j in range(len(sol["t"]) - 1):
        data.qpos[:], data.qvel[:], data.ctrl[:] = sol["qpos"][j], sol["qvel"][j], sol["ctrl"][j]
        model.opt.timestep = sol["timestep"][j]
        mujoco.mj_step(model, data, nstep=int(round((sol["t"][j + 1] - sol["t"][j]) / sol["timestep"][j])))
        worst = max(worst, abs(data.qpos[0] - sol["qpos"][j + 1, 0]), abs(data.qvel[0] - sol["qvel"][j + 1, 0]))
    assert worst < QUIET.constraint_tolerance * 10


def two_mass_problem(mapping_negates_velocity: bool, final_time: float = 1.0) -> ShootingProblem:
    """Half-period problem: R starts at 0 and L at 1; after t_f each takes the other's
    place (mirror symmetry), with minimum control effort."""
    p = ShootingProblem(mujoco.MjModel.from_xml_string(TWO_MASSES), n_nodes=11, substeps=2,
                        final_time_bounds=(final_time, final_time))
    for side in ("R", "L"):
        p.bound_state(f"qpos.x_{side}", -2.0, 3.0)
        p.bound_state(f"qvel.x_{side}", -5.0, 5.0)
    p.fix_state("qpos.x_R", 0.0, nodes=0)
    p.fix_state("qpos.x_L", 1.0, nodes=0)
    negate = ("qvel.x_R", "qvel.x_L") if mapping_negates_velocity else ()
    p.add_periodicity(SymmetryMapping.from_pairs(p.layout, [("x_R", "x_L")], negate=negate))
    p.add_objective(ControlEffort())
    return p


def discrete_rest_to_rest_effort(distance: float, final_time: float, intervals: int, f_max: float) -> float:
    """Minimum of sum_i dt (u_i / f_max)^2 moving a unit mass by ``distance`` from rest to rest
    with zero-order-hold forces (linear least squares)."""
    dt = final_time / intervals
    t = dt * np.arange(intervals)
    a = np.vstack([dt * (final_time - t - dt / 2), np.full(intervals, dt)])  # x(T), v(T) per unit force
    u = np.linalg.lstsq(a, np.array([distance, 0.0]), rcond=None)[0]
    return float(dt * np.sum((u / f_max) ** 2))


@pytest.mark.parametrize("negate", [False, True])
def test_periodicity_with_symmetry_mapping(negate):
    """With s_n = mirror(s_1) swapping R and L, the endpoint speeds are free only through
    the mapping: if it also negates speeds, both masses coast at 1/t_f (zero effort);
    a plain swap forces v_R(0) = v_L(t_f) and v_L(0) = v_R(t_f), whose optimum is
    rest to rest for both masses."""
    p = two_mass_problem(negate)
    shooting = MultipleShooting(p)
    guess = Guess(1.0, np.tile([0.0, 1.0, 0.0, 0.0], (p.n_nodes, 1)), np.zeros((p.n_nodes - 1, 2)))
    result = solve(shooting, guess, QUIET)
    assert result.success, result.status
    _, s, _ = shooting.unpack(shooting.unscale(result.w))
    if negate:
        assert result.objective == pytest.approx(0.0, abs=1e-8)
        np.testing.assert_allclose(s[:, 2], 1.0, atol=1e-6)  # v_R = 1/t_f
        np.testing.assert_allclose(s[:, 3], -1.0, atol=1e-6)
    else:
        expected = 2 * discrete_rest_to_rest_effort(1.0, 1.0, p.n_nodes - 1, 10.0)
        assert result.objective == pytest.approx(expected, rel=1e-6)
        np.testing.assert_allclose(s[[0, -1]][:, 2:], 0.0, atol=1e-6)
    np.testing.assert_allclose(s[-1, :2], [1.0, 0.0], atol=1e-7)  # R and L swapped places


def test_symmetry_mapping_swaps_and_is_an_involution(slip_model):
    layout = StateLayout(slip_model)
    mirror = SymmetryMapping.from_pairs(layout, [("theta_R", "theta_L"), ("l_R", "l_L")])
    s = np.arange(layout.nx, dtype=float)
    m = mirror(s)
    for a, b in (("qpos.theta_R", "qpos.theta_L"), ("qvel.l_R", "qvel.l_L")):
        assert m[layout.state(a)] == s[layout.state(b)] and m[layout.state(b)] == s[layout.state(a)]
    assert m[layout.state("qpos.x")] == s[layout.state("qpos.x")]
    np.testing.assert_array_equal(mirror(m), s)
    np.testing.assert_array_equal(mirror.matrix() @ s, m)
    with pytest.raises(ValueError, match="names no pair"):
        SymmetryMapping.from_pairs(layout, [("theta_R", "knee_L")])


def slip_stance_problem(slip_model, n_nodes: int = 4, substeps=10) -> tuple[ShootingProblem, Guess]:
    """A short SLIP-biped problem whose nodes are a forward simulation in double stance."""
    p = ShootingProblem(slip_model, n_nodes=n_nodes, substeps=substeps, final_time_bounds=(0.01, 1.0))
    for name in p.layout.state_names:
        if name.startswith("qvel."):
            p.bound_state(name, -20.0, 20.0)
    p.bound_state("qpos.x", -1.0, 2.0)
    p.bound_state("qpos.y", 0.7, 1.3)
    p.add_objective(FinalTime())
    data = mujoco.MjData(slip_model)
    data.qpos[slip_model.joint("y").qposadr[0]] = 0.985
    data.qvel[slip_model.joint("x").dofadr[0]] = 1.5  # sliding feet: friction and damping active
    state = np.concatenate([data.qpos, data.qvel])
    controls = np.tile([20.0, -15.0, 150.0, 120.0], (n_nodes - 1, 1))
    final_time = 0.02 * (n_nodes - 1)
    shooting = MultipleShooting(p)
    states = [state]
    for j in range(n_nodes - 1):
        states.append(shooting.integrate(final_time, states[-1], controls[j], intervals=[j])[0])
    shooting.close()
    return p, Guess(final_time, np.array(states), controls)


def test_sparse_fd_jacobian_matches_central_differences(slip_model):
    """The batched forward-difference Jacobian (one column of all intervals at once,
    t_f through a model copy) equals dense central differences of the defects."""
    p, guess = slip_stance_problem(slip_model)
    shooting = MultipleShooting(p)
    w = shooting.check_guess(guess)
    assert np.max(np.abs(shooting.defects(w))) < 1e-12  # nodes are a forward simulation
    jac = shooting.jacobian_matrix(w).toarray()
    h = 1e-6
    dense = np.column_stack([(shooting.defects(w + h * e) - shooting.defects(w - h * e)) / (2 * h)
                             for e in np.eye(shooting.n_var)])
    scale = np.maximum(1.0, np.abs(dense))
    # forward differences (h = 1e-8) against central: truncation h f''/2 of the steep friction tanh(c xdot), c = 50 s/m
    assert np.max(np.abs(jac - dense) / scale) < 5e-4
    outside = np.ones_like(dense, dtype=bool)
    outside[shooting.jacobian_rows, shooting.jacobian_cols] = False
    assert np.all(np.abs(dense[outside]) < 1e-9)  # the declared sparsity holds every nonzero


def test_rollout_intervals_equal_mj_step(slip_model):
    """Interval ends from mujoco.rollout equal plain mj_step at dt = t_f/((n-1) substeps)."""
    p, guess = slip_stance_problem(slip_model, n_nodes=3, substeps=8)
    data = mujoco.MjData(slip_model)
    nq = slip_model.nq
    slip_model.opt.timestep = guess.final_time / (2 * 8)
    data.qpos[:], data.qvel[:] = guess.states[0, :nq], guess.states[0, nq:]
    data.ctrl[:] = guess.controls[0]
    mujoco.mj_step(slip_model, data, nstep=8)
    np.testing.assert_allclose(np.concatenate([data.qpos, data.qvel]), guess.states[1], atol=1e-12)


def test_each_interval_steps_at_its_own_substeps(slip_model):
    """Per-interval substeps: interval j takes substeps_j RK4 steps of t_f/((n-1) substeps_j), as plain
    mj_step does; its defects and Jacobian rows are those of the problem with substeps_j in every
    interval (whose Jacobian the test above checks against central differences), and the solution
    file records each interval's step."""
    counts = [8, 12, 10]
    p, guess = slip_stance_problem(slip_model, n_nodes=4, substeps=counts)
    assert p.substeps == 12 and not p.uniform_substeps
    shooting = MultipleShooting(p)
    w = shooting.check_guess(guess)
    assert np.max(np.abs(shooting.defects(w))) < 1e-12
    nq, data = slip_model.nq, mujoco.MjData(slip_model)
    for j, k in enumerate(counts):
        slip_model.opt.timestep = guess.final_time / (3 * k)
        data.qpos[:], data.qvel[:] = guess.states[j, :nq], guess.states[j, nq:]
        data.ctrl[:] = guess.controls[j]
        mujoco.mj_step(slip_model, data, nstep=k)
        np.testing.assert_allclose(np.concatenate([data.qpos, data.qvel]), guess.states[j + 1], atol=1e-12)
    jac = shooting.jacobian_matrix(w).toarray()
    for j, k in enumerate(counts):  # interval j's rows: those of the problem with k substeps everywhere
        uniform = MultipleShooting(slip_stance_problem(slip_model, n_nodes=4, substeps=k)[0])
        rows = slice(j * shooting.nx, (j + 1) * shooting.nx)
        np.testing.assert_array_equal(uniform.defects(w)[rows], shooting.defects(w)[rows])
        np.testing.assert_array_equal(uniform.jacobian_matrix(w).toarray()[rows], jac[rows])
        if k != counts[0]:
            assert np.max(np.abs(uniform.defects(w)[:shooting.nx])) > 1e-9  # interval 0 does not take k steps
        uniform.close()
    sol = solution_arrays(shooting, w)
    np.testing.assert_allclose(sol["timestep"], guess.final_time / (3 * np.array(counts)))
    assert solution_substeps(sol).tolist() == counts
    assert shooting.timestep(guess.final_time) == pytest.approx(guess.final_time / 36)  # the finest
    with pytest.raises(ValueError, match="interval indices"):
        shooting.integrate(guess.final_time, guess.states[:2], guess.controls[:2])
    shooting.close()


@pytest.mark.parametrize("bad", [[3, 0, 5], [3, 8], [1.5, 2, 2], "4"])
def test_per_interval_substeps_name_the_bad_value(slip_model, bad):
    with pytest.raises(ValueError, match="substeps"):
        ShootingProblem(slip_model, n_nodes=4, substeps=bad, final_time_bounds=(0.1, 1))


def test_objective_terms_evaluate_their_definitions():
    p = point_mass_problem(1.5, n_nodes=5)
    shooting = MultipleShooting(p)
    rng = np.random.default_rng(3)
    states = np.column_stack([np.linspace(0, 1.5, 5), rng.uniform(0, 2, 5)])
    controls = rng.uniform(-3, 3, (4, 1))
    w = shooting.scale(shooting.pack(2.5, states, controls))
    sym = ca.MX.sym("w", shooting.n_var)
    v = shooting.variables(sym)
    value = lambda term: float(ca.Function("f", [sym], [term.expression(v)])(w))  # noqa: E731
    assert value(FinalTime()) == pytest.approx(2.5)
    assert value(AverageSpeed("qvel.x")) == pytest.approx(-states[:, 1].mean())
    assert value(Displacement("qpos.x")) == pytest.approx(-1.5 / 2.5)
    assert value(ControlEffort()) == pytest.approx(2.5 / 4 * np.sum((controls / FORCE) ** 2))


def test_resample_keeps_states_and_control_impulse():
    t = np.linspace(0.0, 1.0, 11)
    states = np.column_stack([t**2, 2 * t])
    controls = np.arange(10.0)[:, None]
    g = resample(t, states, controls, n_nodes=6, final_time=0.8)
    nodes = np.linspace(0, 0.8, 6)
    np.testing.assert_allclose(g.states[:, 1], 2 * nodes)
    assert g.final_time == pytest.approx(0.8)
    assert np.sum(g.controls[:, 0] * np.diff(nodes)) == pytest.approx(np.sum(controls[:8, 0] * 0.1))


def test_checkpoint_and_resume(tmp_path, capsys):
    p = point_mass_problem(1.5)
    shooting = MultipleShooting(p)
    options = SolverOptions(max_iterations=4, tolerance=1e-10, constraint_tolerance=1e-10, checkpoint_every=2)
    first = solve(shooting, line_guess(p, 1.5, 3.0), options, out_dir=tmp_path)
    assert not first.success and "Maximum_Iterations" in first.status
    assert (tmp_path / CHECKPOINT).is_file()
    assert "iter     4" in capsys.readouterr().out  # one progress line per iteration
    resumed = solve(shooting, line_guess(p, 1.5, 3.0), QUIET, out_dir=tmp_path, resume=True)
    assert resumed.success
    assert resumed.history[0][0] == first.iterations  # the count continues
    assert resumed.objective == pytest.approx(2.0 * np.sqrt(1.5 * MASS / FORCE), rel=1e-7)


def test_bad_settings_raise_before_solving():
    model = mujoco.MjModel.from_xml_string(POINT_MASS)
    with pytest.raises(ValueError, match="n_nodes"):
        ShootingProblem(model, n_nodes=1, substeps=4, final_time_bounds=(0.1, 1))
    with pytest.raises(ValueError, match="substeps"):
        ShootingProblem(model, n_nodes=3, substeps=0, final_time_bounds=(0.1, 1))
    with pytest.raises(ValueError, match="final_time_bounds"):
        ShootingProblem(model, n_nodes=3, substeps=1, final_time_bounds=(-1, 1))
    p = point_mass_problem()
    with pytest.raises(ValueError, match="qpos.x"):
        p.bound_state("qpos.x", 2.0, 1.0)
    with pytest.raises(ValueError, match="unknown state"):
        p.bound_state("qpos.y", 0, 1)
    unbounded = ShootingProblem(model, n_nodes=3, substeps=1, final_time_bounds=(0.1, 1))
    with pytest.raises(ValueError, match="qvel.x"):
        MultipleShooting(unbounded)
    shooting = MultipleShooting(p)
    bad = line_guess(p, 1.5, 3.0)
    bad.controls[3, 0] = 5.0  # beyond the 3 N bound
    with pytest.raises(ValueError, match="control F in interval 3"):
        solve(shooting, bad, QUIET)
    with pytest.raises(ValueError, match="max_iterations"):
        SolverOptions(max_iterations=-1)
    with pytest.raises(ValueError, match="constraint_tolerance"):
        SolverOptions(constraint_tolerance=0.0)


def test_one_ipopt_iteration_takes_a_defect_jacobian_per_iterate(monkeypatch):
    """IPOPT takes its gradient scaling at the start it is given and iterates from that start
    pushed off its bounds; ``solve`` pushes it first (``pushed_start``), so one Jacobian serves
    both: two for one iteration, not three (each is 1 + nx + nu rollouts of every interval)."""
    from dataclasses import replace

    from gait_envs.optimizers import ipopt

    distance = 1.5
    p = point_mass_problem(distance)
    line = line_guess(p, distance, 3.0)
    guess = Guess(line.final_time, line.states, np.full_like(line.controls, FORCE))  # on the bound

    def points(push) -> int:
        monkeypatch.setattr(ipopt, "pushed_start", push)
        shooting = MultipleShooting(p)
        seen, jacobian = set(), shooting.jacobian
        shooting.jacobian = lambda w: seen.add(np.asarray(w).tobytes()) or jacobian(w)
        solve(shooting, guess, replace(QUIET, max_iterations=1))
        return len(seen)

    pushed_start = ipopt.pushed_start
    assert points(pushed_start) == 2
    assert points(lambda w, lower, upper, options: w) == 3  # IPOPT's own push: one Jacobian more
    w = np.array([0.0, 0.5, -0.5, 0.2, 0.3])
    lower, upper = np.array([0.0, -0.5, -0.5, -np.inf, 0.3]), np.array([1.0, 0.5, np.inf, np.inf, 0.3])
    pushed = pushed_start(w, lower, upper, QUIET)
    push = QUIET.bound_push
    np.testing.assert_allclose(pushed, [push, 0.5 - push, -0.5 + push, 0.2, 0.3])


def test_ipopt_sees_the_sparse_defect_jacobian(slip_model):
    """CasADi's Jacobian of the defect callback has the declared sparsity, not a dense
    block (a dense one made IPOPT factor a dense KKT matrix: 860k instead of 16k nonzeros
    on a 59-node sprint)."""
    from gait_envs.optimizers.ipopt import _Defects

    p, _ = slip_stance_problem(slip_model, n_nodes=6)
    shooting = MultipleShooting(p)
    w = ca.MX.sym("w", shooting.n_var)
    defects = _Defects(shooting)  # CasADi keeps no reference to a Python callback
    jac = ca.jacobian(defects(w), w)
    assert jac.sparsity() == shooting.jacobian_sparsity


def test_block_bfgs_satisfies_the_secant_equation(slip_model):
    """Each interval's block gets a BFGS update: H_new s = y whenever s^T y is large enough
    that no damping applies; a block whose curvature is zero (linear dynamics) stays zero."""
    from gait_envs.optimizers.hessian import BlockBFGS

    p, guess = slip_stance_problem(slip_model, n_nodes=4)
    shooting = MultipleShooting(p)
    w = ca.MX.sym("w", shooting.n_var)
    hess = BlockBFGS(shooting, w, shooting.objective(w), ca.MX(0, 1), n_con=shooting.n_defect, initial_curvature=1.0)
    rng = np.random.default_rng(0)
    a = np.stack([np.eye(hess.g) + 0.1 * rng.standard_normal((hess.g, hess.g)) for _ in range(shooting.m)])
    a = a @ a.transpose(0, 2, 1)  # SPD curvature per block
    hess._fresh[:] = False
    s = rng.standard_normal((shooting.m, hess.g))
    y = np.einsum("jab,jb->ja", a, s)
    hess._bfgs(s, y)
    np.testing.assert_allclose(np.einsum("jab,jb->ja", hess.blocks, s), y, rtol=1e-10, atol=1e-10)
    zero = BlockBFGS(shooting, w, shooting.objective(w), ca.MX(0, 1), n_con=shooting.n_defect)
    zero._bfgs(s, np.zeros_like(s))
    assert np.all(zero.blocks == 0.0)


def perturbed_stance(slip_model):
    """(shooting, w, noisy): the SLIP stance simulation's transcription, its guess, and the guess
    with every variable but t_f perturbed by up to 1e-3 (scaled)."""
    p, guess = slip_stance_problem(slip_model, n_nodes=6)
    shooting = MultipleShooting(p)
    w = shooting.check_guess(guess)
    rng = np.random.default_rng(1)
    noisy = np.clip(w + 1e-3 * rng.uniform(-1, 1, w.shape), shooting.scaled_lower, shooting.scaled_upper)
    noisy[0] = w[0]
    return shooting, w, noisy


def test_projection_restores_continuity_quadratically(slip_model):
    """A perturbed forward simulation projects back onto the defects (t_f held) to 1e-9
    within a few Newton steps."""
    from gait_envs.optimizers.feasibility import project

    shooting, w, noisy = perturbed_stance(slip_model)
    assert np.max(np.abs(shooting.defects(noisy))) > 1e-3
    result = project(shooting, noisy, tolerance=1e-9, verbose=False)
    assert result.converged and result.iterations <= 5
    assert np.max(np.abs(shooting.defects(result.w))) <= 1e-9
    assert result.w[0] == w[0]  # t_f held


def test_projection_stops_where_newton_stops_contracting(slip_model):
    """With ``contraction``, Newton goes on past ``min_iterations`` only while each step cuts the
    largest violation by that factor: quadratic convergence passes a factor of 0.5 to the
    tolerance; a factor no step can reach stops it at ``min_iterations``; a factor outside (0, 1)
    is refused by name."""
    from gait_envs.optimizers.feasibility import project

    shooting, _, noisy = perturbed_stance(slip_model)
    plain = project(shooting, noisy, tolerance=1e-9, verbose=False)
    halving = project(shooting, noisy, tolerance=1e-9, verbose=False, contraction=0.5, min_iterations=1)
    assert halving.converged and halving.iterations == plain.iterations
    stopped = project(shooting, noisy, tolerance=1e-9, verbose=False, contraction=1e-30, min_iterations=2)
    assert not stopped.converged and stopped.iterations == 2 < plain.iterations
    with pytest.raises(ValueError, match="contraction=1.5"):
        project(shooting, noisy, verbose=False, contraction=1.5)


def test_solve_keeps_near_feasible_candidates():
    """Every ``candidate_violations`` level keeps its lowest-objective iterate within that
    violation; the candidates come sorted by objective."""
    distance = 1.5
    p = point_mass_problem(distance)
    shooting = MultipleShooting(p)
    levels = (1e-8, 1e-2, 10.0)
    result = solve(shooting, line_guess(p, distance, 3.0), SolverOptions(
        tolerance=1e-10, constraint_tolerance=1e-10, progress=False, checkpoint_every=0, candidate_violations=levels))
    assert result.success
    assert result.candidates
    objectives = [c.objective for c in result.candidates]
    assert objectives == sorted(objectives)
    for level in levels:
        within = [(it, f) for it, f, v in result.history if v <= level]
        assert min(c.objective for c in result.candidates if c.violation <= level) == \
            pytest.approx(min(f for _, f in within))
    with pytest.raises(ValueError, match="candidate_violations"):
        SolverOptions(candidate_violations=(0.0,))


def test_a_stalled_solve_stops_where_its_objective_stops_moving():
    """``stall_iterations``: IPOPT stops at the first iterate, within the largest candidate violation,
    whose objective moved by at most ``stall_change`` (relative) over that many iterations with the
    violation not halved; found here on the unstopped solve's own history (IPOPT is deterministic),
    and the stopped solve is that history's prefix, with status "Stalled"."""
    distance = 1.5
    p = point_mass_problem(distance)
    shooting = MultipleShooting(p)
    base = SolverOptions(tolerance=1e-10, constraint_tolerance=1e-10, progress=False, checkpoint_every=0)
    full = solve(shooting, line_guess(p, distance, 3.0), base)
    k, change = 2, 1e-3
    fires = [n for n in range(k, len(full.history))
             if full.history[n][2] <= max(base.candidate_violations) and full.history[n][2] >= 0.5 * full.history[n - k][2]
             and abs(full.history[n][1] - full.history[n - k][1]) <= change * max(1.0, abs(full.history[n][1]))]
    assert full.success and fires and fires[0] < len(full.history) - 1  # it fires before IPOPT's own stop
    stopped = solve(shooting, line_guess(p, distance, 3.0), replace(base, stall_iterations=k, stall_change=change))
    assert stopped.status == "Stalled" and not stopped.success
    assert stopped.history == full.history[:fires[0] + 1]
    assert solve(shooting, line_guess(p, distance, 3.0), replace(base, stall_iterations=k, stall_change=1e-14)).success
    with pytest.raises(ValueError, match="stall_change"):
        SolverOptions(stall_change=0.0)


def half_force_start(problem: ShootingProblem, distance: float) -> Guess:
    """The rest-to-rest motion under half the force bound, bang-bang switched at the middle node:
    feasible (RK4 integrates the constant accelerations exactly) and slower than the optimum by sqrt(2)."""
    n = problem.n_nodes
    half = 0.5 * FORCE
    tf = 2.0 * np.sqrt(distance * MASS / half)
    t = np.linspace(0.0, tf, n)
    a = half / MASS
    first = t <= 0.5 * tf
    x = np.where(first, 0.5 * a * t ** 2, distance - 0.5 * a * (tf - t) ** 2)
    v = np.where(first, a * t, a * (tf - t))
    controls = np.where(np.arange(n - 1) < (n - 1) // 2, half, -half)[:, None]
    return Guess(tf, np.column_stack([x, v]), controls)


def test_fslp_reaches_the_bang_bang_optimum_through_feasible_iterates(tmp_path):
    """From a feasible but slow rest-to-rest motion, feasible SLP reaches t* = 2 sqrt(d m / F_max):
    every iterate meets the constraints, no step raises t_f, and at the end the LP predicts no
    further fall (first-order optimal).  Interrupted and resumed from its checkpoint, it ends at
    the same point."""
    from gait_envs.optimizers.fslp import CHECKPOINT as FSLP_CHECKPOINT, FSLPOptions, fslp

    distance = 1.5
    p = point_mass_problem(distance)
    shooting = MultipleShooting(p)
    w0 = shooting.check_guess(half_force_start(p, distance))
    assert np.max(np.abs(shooting.defects(w0))) < 1e-12
    options = FSLPOptions(radius=0.05, max_radius=0.5, tolerance=1e-10, progress=False, max_iterations=100)
    result = fslp(shooting, w0, options)
    t_star = 2.0 * np.sqrt(distance * MASS / FORCE)
    assert result.converged, result.status
    assert result.objective == pytest.approx(t_star, rel=1e-6)
    assert result.max_defect <= 1e-10
    objectives = [h["objective"] for h in result.history]
    assert all(b <= a + 1e-15 for a, b in zip(objectives, objectives[1:]))
    assert objectives[0] < 2.0 * np.sqrt(distance * MASS / (0.5 * FORCE))

    stopped = fslp(shooting, w0, replace(options, max_iterations=3), out_dir=tmp_path)
    assert stopped.status == "iteration limit" and (tmp_path / FSLP_CHECKPOINT).is_file()
    resumed = fslp(shooting, w0, options, out_dir=tmp_path, resume=True)
    assert resumed.iterations == result.iterations
    assert resumed.objective == pytest.approx(result.objective, rel=1e-9)


def test_fslp_linearises_once_per_iterate(monkeypatch):
    """A refused step leaves the iterate where it was, so the next (smaller) LP reuses its
    linearisation: with no projection steps allowed every step is refused (t_f enters the defects
    bilinearly, so a linearised step is never feasible to 1e-10) and one Jacobian serves them all."""
    from gait_envs.optimizers.fslp import FSLPOptions, fslp

    distance = 1.5
    p = point_mass_problem(distance)
    shooting = MultipleShooting(p)
    w0 = shooting.check_guess(half_force_start(p, distance))
    calls = []
    original = shooting.jacobian_matrix
    monkeypatch.setattr(shooting, "jacobian_matrix", lambda v: calls.append(1) or original(v))
    result = fslp(shooting, w0, FSLPOptions(radius=0.05, max_radius=0.5, min_radius=0.01, tolerance=1e-10,
                                            chord_iterations=0, newton_iterations=0, progress=False))
    assert result.status == "radius below min_radius" and result.steps == 0 and result.iterations == 3
    assert [h["taken"] for h in result.history] == [False] * 3
    assert len(calls) == 1
    np.testing.assert_array_equal(result.w, w0)


def test_fslp_stops_where_its_stop_says_so():
    """``stop(w)`` is asked after each taken step; the first reason it returns ends the ascent there,
    with that status, at a feasible iterate."""
    from gait_envs.optimizers.fslp import FSLPOptions, fslp

    p = point_mass_problem(1.5)
    shooting = MultipleShooting(p)
    w0 = shooting.check_guess(half_force_start(p, 1.5))
    asked = []

    def stop(w):
        asked.append(shooting.unscale(w)[0])
        return "steps too coarse" if len(asked) == 2 else None

    result = fslp(shooting, w0, FSLPOptions(radius=0.05, max_radius=0.5, tolerance=1e-10, progress=False), stop=stop)
    assert result.status == "steps too coarse" and not result.converged and result.steps == 2
    assert asked[1] == pytest.approx(shooting.unscale(result.w)[0]) and asked[1] < asked[0]
    assert result.max_defect <= 1e-10


def test_fslp_refuses_a_start_it_cannot_project_and_bad_options():
    from gait_envs.optimizers.fslp import FSLPOptions, fslp

    p = point_mass_problem(1.5)
    shooting = MultipleShooting(p)
    far = shooting.check_guess(line_guess(p, 1.5, 3.0))  # moves with no force: off the dynamics
    with pytest.raises(ValueError, match=r"not feasible \(max violation 5\.000e-01"):
        fslp(shooting, far, FSLPOptions(newton_iterations=0, progress=False))  # no Newton step allowed
    with pytest.raises(ValueError, match="FSLPOptions.radius"):
        FSLPOptions(radius=float("nan"))
    with pytest.raises(ValueError, match="min_radius <= radius <= max_radius"):
        FSLPOptions(radius=1.0, max_radius=0.5)


def test_chord_projection_reuses_one_jacobian(slip_model, monkeypatch):
    """``project(chord=J)`` steps on the given Jacobian (here the one at the feasible point the noise
    left): it reaches the tolerance without taking one of its own, where plain Newton takes one per step."""
    from gait_envs.optimizers.feasibility import project

    shooting, w, noisy = perturbed_stance(slip_model)
    jac = shooting.jacobian_matrix(w)  # at the feasible point, as FSLP takes it
    calls = []
    original = shooting.jacobian_matrix
    monkeypatch.setattr(shooting, "jacobian_matrix", lambda v: calls.append(1) or original(v))
    chord = project(shooting, noisy, tolerance=1e-9, verbose=False, chord=jac, max_iterations=30)
    assert chord.converged and not calls
    newton = project(shooting, noisy, tolerance=1e-9, verbose=False)
    assert newton.converged and len(calls) == newton.iterations
