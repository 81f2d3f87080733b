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


def test_projection_frees_the_controls_it_must_move_off_their_bound():
    """Bang-bang at |F| <= 0.9 N from rest overshoots the 1 m of a 2.2 s move (1.089 m): with the
    end fixed at rest at 1 m, the defects close only if every control moves inwards, to about
    0.83 N.  Newton holding each variable on its bound stalls at a 6.4e-3 m defect; the active set
    frees those whose step points inwards, and the projection converges with the controls inside
    their bounds.  (The bound is inside the ctrlrange: at MuJoCo's clamp the control's derivative
    is one-sided.)"""
    from gait_envs.optimizers.feasibility import project

    problem = examples.point_mass_problem(mujoco.MjModel.from_xml_string(examples.POINT_MASS), 1.0, 11)
    problem.bound_control("F", -0.9, 0.9)
    shooting = MultipleShooting(problem)
    final_time, n = 2.2, problem.n_nodes
    h = final_time / (n - 1)
    force = np.where(np.arange(n - 1) < (n - 1) // 2, 0.9, -0.9)
    x, v = np.zeros(n), np.zeros(n)
    for i in range(n - 1):  # exact for a constant force on a unit mass
        x[i + 1], v[i + 1] = x[i] + v[i] * h + 0.5 * force[i] * h * h, v[i] + force[i] * h
    assert x[-1] == pytest.approx(1.089)
    x[-1], v[-1] = 1.0, 0.0
    w = shooting.check_guess(Guess(final_time, np.column_stack([x, v]), force[:, None]))
    assert np.max(np.abs(shooting.defects(w))) == pytest.approx(0.089)
    result = project(shooting, w, tolerance=1e-9, verbose=False)
    assert result.converged and result.iterations <= 3
    _, states, controls = shooting.unpack(shooting.unscale(result.w))
    assert np.all(np.abs(controls) < 0.9) and np.all(np.abs(controls) > 0.7)
    assert states[-1] == pytest.approx([1.0, 0.0], abs=1e-12)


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


def bang_bang_start(problem: ShootingProblem, distance: float, final_time: float) -> Guess:
    """The rest-to-rest motion over ``distance`` in ``final_time`` under a constant force, reversed at the
    middle node: feasible (RK4 integrates the constant accelerations exactly)."""
    n = problem.n_nodes
    a = 4.0 * distance / final_time ** 2
    t = np.linspace(0.0, final_time, n)
    first = t <= 0.5 * final_time
    x = np.where(first, 0.5 * a * t ** 2, distance - 0.5 * a * (final_time - t) ** 2)
    v = np.where(first, a * t, a * (final_time - t))
    controls = MASS * np.where(np.arange(n - 1) < (n - 1) // 2, a, -a)[:, None]
    return Guess(final_time, np.column_stack([x, v]), controls)


def half_force_start(problem: ShootingProblem, distance: float) -> Guess:
    """The bang-bang motion under half the force bound: slower than the optimum by sqrt(2)."""
    return bang_bang_start(problem, distance, 2.0 * np.sqrt(distance * MASS / (0.5 * FORCE)))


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
    # the first-order measure (the LP's relative fall per unit radius) is what ends it, and it fell to get there
    first_order = [h["first_order"] for h in result.history if h.get("first_order") is not None]
    assert first_order[-1] <= options.stationarity < first_order[0]
    assert all(f > options.stationarity for f in first_order[:-1])
    # where it stopped on its climb: the last taken step's fall and the measure that ended it
    last = max(k for k, h in enumerate(result.history) if h["taken"])
    assert result.progress() == {"last_step_change": result.history[last]["actual"],
                                 "last_first_order": first_order[-1]}
    assert result.history[last]["actual"] == pytest.approx(objectives[last] - objectives[last - 1], abs=1e-12)
    assert result.history[last]["actual"] < 0  # t_f fell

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
    assert result.progress()["last_step_change"] is None  # no step taken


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


PENDULUM = """
<mujoco><option timestep="0.01" integrator="RK4"/>
  <worldbody><body><joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 1"/>
    <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/></body></worldbody>
  <actuator><motor name="tau" joint="hinge" ctrlrange="-4 4"/></actuator>
</mujoco>"""


def pendulum_swing(n_nodes: int = 21, final_time: float = 2.0) -> tuple[MultipleShooting, np.ndarray]:
    """A pendulum (1 m, 1 kg, gravity) swung up from rest at the bottom for a fixed ``final_time``:
    maximise its mean angular speed at the nodes less twice the control effort.  Its dynamics are
    nonlinear (sin of the angle), its optimum smooth (interior controls).  Returns the NLP and a
    feasible start: the rollout under a constant 1 N m."""
    p = ShootingProblem(mujoco.MjModel.from_xml_string(PENDULUM), n_nodes=n_nodes, substeps=5,
                        final_time_bounds=(final_time, final_time))
    p.bound_state("qpos.hinge", -3.0, 3.0)
    p.bound_state("qvel.hinge", -10.0, 10.0)
    p.fix_state("qpos.hinge", 0.0, nodes=0)
    p.fix_state("qvel.hinge", 0.0, nodes=0)
    p.add_objective(AverageSpeed("qvel.hinge"))
    p.add_objective(ControlEffort(), 2.0)
    shooting = MultipleShooting(p)
    controls = np.ones((n_nodes - 1, 1))
    states = np.zeros((n_nodes, 2))
    for j in range(n_nodes - 1):
        states[j + 1] = shooting.integrate(final_time, states[j:j + 1], controls[j:j + 1], np.array([j]))[0]
    return shooting, shooting.check_guess(Guess(final_time, states, controls))


def test_second_order_fslp_reaches_a_smooth_optimum_where_linear_steps_creep():
    """On the pendulum swing (nonlinear dynamics, an interior optimum) FSLP's LP steps end at vertices
    of the trust box, so near the optimum they overshoot and the radius shrinks: within 25 LPs they
    are not first-order optimal.  The SLQP steps (``second_order``: the LP's active set, then the
    equality-constrained QP on the block-BFGS Hessian) are, at IPOPT's optimum, through feasible
    iterates whose objective never rises."""
    from gait_envs.optimizers.fslp import FSLPOptions, fslp

    shooting, w0 = pendulum_swing()
    assert np.max(np.abs(shooting.defects(w0))) < 1e-12
    reference = solve(shooting, Guess(*shooting.unpack(shooting.unscale(w0))), QUIET)
    assert reference.success
    options = FSLPOptions(radius=0.05, max_radius=0.5, tolerance=1e-10, progress=False, max_iterations=25)
    linear = fslp(shooting, w0, options)
    second = fslp(shooting, w0, replace(options, second_order=True))
    assert not linear.converged
    assert second.converged, second.status
    assert second.objective == pytest.approx(reference.objective, abs=1e-9)
    assert second.objective < linear.objective
    assert second.max_defect <= 1e-10
    objectives = [h["objective"] for h in second.history]
    assert all(b <= a + 1e-15 for a, b in zip(objectives, objectives[1:]))
    # the LP's steps end on the trust box; near the optimum the QP's lie inside it
    steps = [(h["step"], h["box"]) for h in linear.history if "step" in h]
    assert all(step == pytest.approx(box, rel=1e-9) for step, box in steps)
    steps = [(h["step"], h["box"]) for h in second.history if "step" in h]
    assert all(step <= box * (1 + 1e-12) for step, box in steps) and steps[-2][0] < 0.5 * steps[-2][1]


def test_second_order_fslp_resumes_with_its_hessian_and_starts_from_anothers(tmp_path):
    """The SLQP's quasi-Newton state (BFGS blocks, scale, multipliers) is checkpointed with the iterate:
    stopped after 4 LPs and resumed, the pendulum swing takes exactly the uninterrupted run's steps, and so
    does a run started from the stopped one's end with its state and radius (``hessian_start``).  Without
    the previous iterate's Jacobians (the next sprint round's steps are another discretisation) the blocks
    carry over unchanged into the first LP."""
    from gait_envs.optimizers.fslp import CHECKPOINT as FSLP_CHECKPOINT, FSLPOptions, fslp, read_hessian

    shooting, w0 = pendulum_swing()
    options = FSLPOptions(radius=0.05, max_radius=0.5, tolerance=1e-10, progress=False, max_iterations=25,
                          second_order=True)
    whole = fslp(shooting, w0, options)
    fslp(shooting, w0, replace(options, max_iterations=4), out_dir=tmp_path)
    state = read_hessian(tmp_path / FSLP_CHECKPOINT)
    assert {"hessian_blocks", "hessian_previous_jacobian", "hessian_scale", "hessian_multipliers"} <= set(state)
    resumed = fslp(shooting, w0, options, out_dir=tmp_path, resume=True)
    assert resumed.iterations == whole.iterations and resumed.steps == whole.steps
    np.testing.assert_allclose(resumed.w, whole.w, rtol=0, atol=1e-12)
    assert [h["objective"] for h in resumed.history] == [h["objective"] for h in whole.history][4:]

    partial = fslp(shooting, w0, replace(options, max_iterations=4))
    assert not partial.converged
    carried = fslp(shooting, partial.w, replace(options, radius=partial.radius), hessian_start=partial.hessian)
    assert carried.iterations == whole.iterations - 4
    np.testing.assert_allclose(carried.w, whole.w, rtol=0, atol=1e-12)
    # on another discretisation only the blocks, scale and multipliers carry: the first update only records
    blocks_only = {k: v for k, v in partial.hessian.items() if not k.startswith("hessian_previous_")}
    one = fslp(shooting, partial.w, replace(options, max_iterations=1), hessian_start=blocks_only)
    assert one.steps == 1
    np.testing.assert_array_equal(one.hessian["hessian_blocks"], partial.hessian["hessian_blocks"])
    assert not partial.hessian["hessian_fresh"].all()  # blocks that have learnt their curvature
    with pytest.raises(ValueError, match="hessian_start needs FSLPOptions"):
        fslp(shooting, w0, replace(options, second_order=False), hessian_start=state)
    with pytest.raises(ValueError, match="multipliers; this problem has"):
        fslp(shooting, w0, options, hessian_start=state | {"hessian_multipliers": np.zeros(3)})


def test_second_order_fslp_finds_the_discrete_minimum_effort_rest_to_rest_motion():
    """Linear dynamics, fixed t_f, min sum dt (u / F_max)^2: a QP whose minimum is a linear least-squares
    solution (``discrete_rest_to_rest_effort``, here for a 2 kg mass).  The SLQP steps reach it from a
    bang-bang start; its constraints have no curvature, so no Hessian block is ever updated."""
    from gait_envs.optimizers.fslp import FSLPOptions, fslp

    distance, final_time, n = 1.0, 3.0, 21
    p = examples.point_mass_problem(mujoco.MjModel.from_xml_string(POINT_MASS), distance, n,
                                    final_time_bounds=(final_time, final_time), objective=ControlEffort())
    shooting = MultipleShooting(p)
    w0 = shooting.check_guess(bang_bang_start(p, distance, final_time))  # 0.44 of the force bound
    result = fslp(shooting, w0, FSLPOptions(radius=0.05, max_radius=0.5, tolerance=1e-10, progress=False,
                                            max_iterations=30, second_order=True))
    # the unit-mass least squares with distance scaled by the mass: u = MASS * u_unit
    expected = discrete_rest_to_rest_effort(distance * MASS, final_time, n - 1, FORCE)
    assert result.converged, result.status
    assert result.objective == pytest.approx(expected, rel=1e-8)


def test_eqp_step_solves_the_qp_on_the_lp_active_set():
    """min g.d + d.H.d/2 s.t. d1 + d2 = 0 (one 'defect'), d3 >= -0.1 (a variable bound the LP holds),
    |d| <= radius: with a wide box the step is the QP's point on d3 = -0.1 and its multiplier solves
    the KKT equations; with a narrow one it stays in the box and falls at least as far as the Cauchy point."""
    import scipy.sparse as sp
    from gait_envs.optimizers.fslp import eqp_step, step_lp

    g = np.array([1.0, -1.0, 1.0])
    h = sp.diags([1.0, 2.0, 1.0]).tocsc()
    jac = sp.csc_matrix(np.array([[1.0, 1.0, 0.0]]))
    no_rows = sp.csr_matrix((0, 3))
    lower, upper, movable = np.array([-5.0, -5.0, -0.1]), np.full(3, 5.0), np.ones(3, bool)
    args = (np.zeros(1), jac, np.zeros(0), no_rows, np.zeros(0), np.zeros(0), lower, upper, movable)
    d_lp = step_lp(g, np.zeros(1), jac, np.zeros(0), no_rows, np.zeros(0), np.zeros(0), lower, upper, movable, 1.0)
    step, change, multipliers = eqp_step(g, h, d_lp, *args, 1.0)
    # on d3 = -0.1 and d1 = -d2: minimise (d1 - d2) + (d1^2 + 2 d2^2)/2 over d1 = -d2 -> d1 = -2/3
    np.testing.assert_allclose(step, [-2.0 / 3.0, 2.0 / 3.0, -0.1], atol=1e-9)
    assert change == pytest.approx(g @ step + 0.5 * step @ (h @ step))
    assert g[0] + h[0, 0] * step[0] + multipliers[0] == pytest.approx(0.0, abs=1e-9)  # stationarity in d1
    d_small = step_lp(g, np.zeros(1), jac, np.zeros(0), no_rows, np.zeros(0), np.zeros(0), lower, upper, movable, 0.05)
    small, small_change, _ = eqp_step(g, h, d_small, *args, 0.05)
    assert np.max(np.abs(small)) <= 0.05 + 1e-12 and small[0] + small[1] == pytest.approx(0.0, abs=1e-12)
    alpha = min(1.0, -(g @ d_small) / (d_small @ (h @ d_small)))
    cauchy = alpha * d_small
    assert small_change <= g @ cauchy + 0.5 * cauchy @ (h @ cauchy) + 1e-15


def test_step_lp_retries_with_interior_point_where_the_simplex_meets_numerical_difficulties(monkeypatch):
    """Where HiGHS' dual simplex stops on numerical difficulties (linprog status 4; it did so on the
    walking start at radii below 5e-3), the step comes from its interior-point method instead of none."""
    import scipy.sparse as sp
    from gait_envs.optimizers import fslp as fslp_module

    calls = []
    original = fslp_module.linprog

    def flaky(c, method, **kwargs):
        calls.append(method)
        if method == "highs":
            return type("Result", (), {"status": fslp_module.NUMERICAL_DIFFICULTIES, "x": None})()
        return original(c, method=method, **kwargs)

    monkeypatch.setattr(fslp_module, "linprog", flaky)
    jac = sp.csc_matrix(np.array([[1.0, 1.0]]))
    d = fslp_module.step_lp(np.array([1.0, 0.5]), np.array([0.1]), jac, np.zeros(0), sp.csr_matrix((0, 2)),
                            np.zeros(0), np.zeros(0), np.full(2, -1.0), np.full(2, 1.0), np.ones(2, bool), 0.5)
    assert calls == ["highs", "highs-ipm"]
    np.testing.assert_allclose(d, [-0.5, 0.4], atol=1e-8)  # d1 + d2 = -0.1, d1 at the box (cheaper to lower)


def test_secant_scale_follows_the_curvature_met_along_the_step():
    """The QP's Hessian scale times (actual - g.d) / (predicted - g.d): a step whose objective bent a quarter
    as much as the model said quarters it; the factor is held within [1/10, 10] per step; a model without
    positive curvature leaves it."""
    from gait_envs.optimizers.fslp import _secant_scale

    linear = -1.0
    assert _secant_scale(1.0, linear, predicted=-0.6, actual=-0.9) == pytest.approx(0.25)
    assert _secant_scale(1.0, linear, predicted=-0.6, actual=-1.2) == pytest.approx(0.1)  # bent the other way
    assert _secant_scale(0.5, linear, predicted=-0.99, actual=0.0) == pytest.approx(5.0)  # 100 x, held to 10 x
    assert _secant_scale(0.5, linear, predicted=-1.0, actual=-0.5) == 0.5


def test_block_bfgs_matrix_is_the_symmetric_hessian_ipopt_gets(slip_model):
    """``BlockBFGS.matrix`` is the whole symmetric matrix whose upper triangle IPOPT's callback returns, without
    an update; with ``rayleigh_start`` a block's first update starts from s.y / s.s (not |y|^2 / s.y) and still
    meets the secant equation."""
    from gait_envs.optimizers.hessian import BlockBFGS

    p, guess = slip_stance_problem(slip_model, n_nodes=4)
    shooting = MultipleShooting(p)
    w_sym = ca.MX.sym("w", shooting.n_var)
    hess = BlockBFGS(shooting, w_sym, shooting.objective(w_sym), ca.MX(0, 1), n_con=shooting.n_defect,
                     initial_curvature=1.0, rayleigh_start=True)
    rng = np.random.default_rng(1)
    s = rng.standard_normal((shooting.m, hess.g))
    y = 3.0 * s + 0.1 * rng.standard_normal(s.shape)
    hess._bfgs(s, y)
    np.testing.assert_allclose(np.einsum("jab,jb->ja", hess.blocks, s), y, rtol=1e-9, atol=1e-9)
    w = shooting.check_guess(guess)
    lam = np.zeros(shooting.n_defect)
    full = hess.matrix(w, 1.0, lam).toarray()
    np.testing.assert_array_equal(full, full.T)
    upper = np.array(hess.eval([ca.DM(w), ca.DM(), ca.DM(1.0), ca.DM(lam)])[0].full())
    np.testing.assert_allclose(np.triu(full), upper, atol=1e-12)
    block = hess.blocks[0]
    np.testing.assert_allclose(full[np.ix_(hess.index[0][1:], hess.index[0][1:])], block[1:, 1:])
