"""The periodic symmetric step of the muscle model (Ch. 4-6): its mirror map and Appendix B's
bounds."""
from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest

from gait_envs.models import MUSCULO_BIPED, load_model
from gait_envs.models.musculo import MUSCLES, standing_state
from gait_envs.optimizers import Guess, MultipleShooting, StateLayout
from gait_envs.studies.musculo_step import DEG, step_problem, symmetry

STEP = 1.39  # m, a step length of the guess


@pytest.fixture(scope="module")
def problem():
    return step_problem(load_model(MUSCULO_BIPED), n_nodes=50, substeps=4, step_length=STEP,
                        final_time_bounds=(0.2, 0.8))


def test_mirror_swaps_the_legs_and_nothing_else(problem, rng):
    layout = problem.layout
    mirror = symmetry(layout)
    s = rng.normal(size=layout.nx)
    m = mirror(s)
    np.testing.assert_array_equal(mirror(m), s)  # an involution
    for name in ("qpos.x", "qpos.y", "qpos.theta_t", "qvel.x", "qvel.theta_t"):
        assert m[layout.state(name)] == s[layout.state(name)]
    pairs = [(f"{kind}.{j}_R", f"{kind}.{j}_L") for kind in ("qpos", "qvel") for j in ("hip", "knee", "ankle")]
    pairs += [(f"act.{mu}_R[{k}]", f"act.{mu}_L[{k}]") for mu in MUSCLES for k in (0, 1)]
    for right, left in pairs:
        assert m[layout.state(right)] == s[layout.state(left)]
        assert m[layout.state(left)] == s[layout.state(right)]
    assert len(pairs) == (layout.nx - 6) // 2  # every leg state is in a pair


def test_a_symmetric_stance_is_its_own_mirror(problem):
    qpos, qvel, act = standing_state(problem.model, 0.05)
    s = np.concatenate([qpos, qvel, act])
    np.testing.assert_allclose(symmetry(problem.layout)(s), s, atol=1e-12)


def test_periodicity_rows_of_the_transcription(problem):
    """The NLP's periodicity rows vanish for a step whose last node is the first mirrored with x
    advanced (x is free), and show a swap that was not made."""
    shooting = MultipleShooting(problem)
    layout = problem.layout
    qpos, qvel, act = standing_state(problem.model, 0.05)
    first = np.concatenate([qpos, qvel, act])
    first[layout.state("qpos.hip_R")], first[layout.state("qpos.hip_L")] = 0.4, -0.2  # legs apart
    states = np.linspace(first, symmetry(layout)(first), problem.n_nodes)
    states[:, layout.state("qpos.x")] = np.linspace(0.0, STEP, problem.n_nodes)
    controls = np.full((problem.n_nodes - 1, layout.nu), 0.05)
    w = ca.MX.sym("w", shooting.n_var)
    expr, lower, upper, names = shooting.constraints(w)
    rows = ca.Function("g", [w], [expr])
    periodic = [i for i, n in enumerate(names) if n.startswith("periodicity")]
    assert len(periodic) == layout.nx - 1 and "periodicity qpos.x" not in names
    scaled = shooting.scale(shooting.pack(0.4, states, controls))
    np.testing.assert_allclose(np.asarray(rows(scaled)).ravel()[periodic], 0.0, atol=1e-12)
    states[-1] = first  # not mirrored: the hips' rows see +-0.6 rad
    states[-1, layout.state("qpos.x")] = STEP
    g = np.asarray(rows(shooting.scale(shooting.pack(0.4, states, controls)))).ravel()
    assert g[names.index("periodicity qpos.hip_R")] == pytest.approx(0.6)
    assert g[names.index("periodicity qpos.hip_L")] == pytest.approx(-0.6)
    shooting.close()


def test_appendix_b_bounds(problem):
    lo, hi, layout = problem.state_lower, problem.state_upper, problem.layout

    def bounds(name, node=10):
        k = layout.state(name)
        return lo[node, k], hi[node, k]

    assert bounds("qpos.x") == (-0.1, pytest.approx(2 * STEP))
    assert bounds("qpos.x", node=0) == (0.0, 0.0)
    assert bounds("qpos.y") == (0.85, 1.0)
    assert bounds("qpos.theta_t") == pytest.approx((-120 * DEG, 120 * DEG))
    for side in ("R", "L"):  # Appendix B printed in Geyer & Herr's convention, mirrored for ankle and hip
        assert bounds(f"qpos.ankle_{side}") == pytest.approx((-40 * DEG, 20 * DEG))
        assert bounds(f"qpos.knee_{side}") == pytest.approx((-150 * DEG, 0.0))
        assert bounds(f"qpos.hip_{side}") == pytest.approx((-30 * DEG, 100 * DEG))
    qvel = [layout.state(n) for n in layout.state_names if n.startswith("qvel.")]
    assert np.all(lo[:, qvel] == -25.0) and np.all(hi[:, qvel] == 25.0)
    model = problem.model
    for a in range(model.nu):
        name, l_opt = model.actuator(a).name, model.actuator_gainprm[a, 1]
        assert bounds(f"act.{name}[0]") == pytest.approx((0.25 * l_opt, 1.35 * l_opt))
        assert bounds(f"act.{name}[1]") == (0.01, 1.0)
    assert np.all(problem.control_lower == 0.01) and np.all(problem.control_upper == 1.0)


def test_variable_count(problem):
    """50 nodes x 50 states + 49 intervals x 16 excitations + t_f.  (The thesis counts
    3301 = 50*50 + 16*50 + 1: one excitation per node, the last of which acts on no interval.)"""
    shooting = MultipleShooting(problem)
    assert shooting.n_var == 50 * 50 + 49 * 16 + 1 == 3285
    shooting.close()


def test_bad_step_length_is_named():
    with pytest.raises(ValueError, match="step_length"):
        step_problem(load_model(MUSCULO_BIPED), n_nodes=5, substeps=1, step_length=-1.0,
                     final_time_bounds=(0.2, 0.8))


def test_an_added_actuator_keeps_its_ctrlrange_and_the_muscles_their_bounds():
    """A what-if edit (an ankle exoskeleton motor, +-40 N m, added to the MJCF) is bounded by its own
    ctrlrange, the muscles by Appendix B; the native muscle callbacks leave the motor alone, so its
    moment adds to the muscles' at the ankle and nowhere else."""
    import mujoco

    from gait_envs.models import asset_text, check_sites

    load_model(MUSCULO_BIPED)  # installs the native callbacks
    spec = mujoco.MjSpec.from_string(asset_text(MUSCULO_BIPED))
    spec.add_actuator(name="exo_ankle_R", target="ankle_R", trntype=mujoco.mjtTrn.mjTRN_JOINT, ctrllimited=True,
                      ctrlrange=[-40.0, 40.0])
    model = spec.compile()
    check_sites(model)
    problem = step_problem(model, n_nodes=5, substeps=1, step_length=STEP, final_time_bounds=(0.2, 0.8))
    exo = model.actuator("exo_ankle_R").id
    assert np.all(problem.control_lower[:, exo] == -40.0) and np.all(problem.control_upper[:, exo] == 40.0)
    muscles = [model.actuator(f"{m}_{side}").id for m in MUSCLES for side in ("R", "L")]
    assert np.all(problem.control_lower[:, muscles] == 0.01) and np.all(problem.control_upper[:, muscles] == 1.0)
    assert problem.layout.state_names == step_problem(load_model(MUSCULO_BIPED), n_nodes=5, substeps=1,
                                                      step_length=STEP, final_time_bounds=(0.2, 0.8)).layout.state_names
    data = mujoco.MjData(model)
    qpos, qvel, act = standing_state(model)
    data.qpos[:], data.qvel[:], data.act[:] = qpos, qvel, act
    data.ctrl[muscles] = 0.2
    mujoco.mj_forward(model, data)
    off = data.qfrc_actuator.copy()
    data.ctrl[exo] = 25.0
    mujoco.mj_forward(model, data)
    ankle = model.joint("ankle_R").dofadr[0]
    expected = off.copy()
    expected[ankle] += 25.0
    np.testing.assert_allclose(data.qfrc_actuator, expected, rtol=0, atol=1e-9)


def test_eccentric_limit_reads_where_the_eccentric_damper_engages(problem):
    """EccentricLimit's rows are each muscle's demanded f_v over f_v(VBAR_MAX): at rest at the
    equilibrium fibre length the demand is f_v(0) = 1 (and the fibre static); with one fibre 6 mm
    short of it, its tendon pulls past the cap, its row turns positive and the native fibre
    lengthens faster than the cap's 2 v_max l_opt (the eccentric damper); the others' rows do not move.  As a constraint it has one
    row per node and muscle, and its Jacobian is the finite difference of its values."""
    import mujoco

    from gait_envs import muscle as hill
    from gait_envs.studies.musculo_step import ECCENTRIC_LIMIT, EccentricLimit, add_eccentric_limit

    model = problem.model
    limit = EccentricLimit(problem)
    p = limit.muscles
    data = mujoco.MjData(model)
    qpos, qvel, act = standing_state(model, activation=0.3)
    data.qpos[:], data.qvel[:], data.act[:] = qpos, qvel, act
    mujoco.mj_forward(model, data)
    rest = limit._excess(model, data)
    np.testing.assert_allclose(rest, 1.0 - limit.cap, atol=1e-9)  # static fibres: f_v(0) = 1
    assert np.all(limit.cap == pytest.approx(hill.force_velocity(2.0, p.K, p.N)))
    adr = model.actuator_actadr[p.actuator]
    np.testing.assert_allclose(data.act_dot[adr], 0.0, atol=1e-9)
    k = list(p.names).index("HFL_L")
    data.act[adr[k]] -= 6e-3
    mujoco.mj_forward(model, data)
    short = limit._excess(model, data)
    assert short[k] > 0 and np.allclose(np.delete(short, k), np.delete(rest, k), atol=1e-12)
    # the native fibre lengthens past the cap: there the eccentric damper carries the excess
    cap_rate = hill.VBAR_MAX * p.v_max[k] * p.l_opt[k]
    state = hill.state(model, data, p)[k]
    assert data.act_dot[adr[k]] == pytest.approx(state[2], rel=1e-12) and state[2] > 1.5 * cap_rate

    small = step_problem(model, n_nodes=4, substeps=1, step_length=STEP, final_time_bounds=(0.2, 0.8))
    assert not small.trajectory_constraints  # a step problem does not have it: it is added
    add_eccentric_limit(small)
    (c,) = small.trajectory_constraints
    assert c.name == ECCENTRIC_LIMIT
    assert c.upper.shape == (4 * 16,) and np.all(c.upper == 0) and np.all(c.lower == -np.inf)
    shooting = MultipleShooting(small)
    states = np.tile(np.concatenate([qpos, qvel, act]), (4, 1))
    column = model.nq + model.nv + adr[k]
    states[2, column] -= 6e-3
    w = shooting.check_guess(Guess(0.5, states, np.full((3, 16), 0.3)))
    sym = ca.MX.sym("w", shooting.n_var)
    expr = ca.vec(c.term.expression(shooting.variables(sym)))
    f = ca.Function("f", [sym], [expr, ca.jacobian(expr, sym)])
    values, jac = (np.asarray(x) for x in f(w))
    rows = values.reshape(4, 16)  # node-major
    np.testing.assert_allclose(limit.at_nodes(states), rows, atol=1e-12)  # the stage read-out's
    np.testing.assert_allclose(rows[[0, 1, 3]], np.tile(rest, (3, 1)), atol=1e-9)
    np.testing.assert_allclose(rows[2], short, atol=1e-9)
    # the column of that node's HFL_L fibre length, against a central difference of the values
    h = 1e-6
    plus, minus = w.copy(), w.copy()
    col = 1 + 2 * small.layout.nx + column  # t_f first, then the nodes' states
    plus[col] += h
    minus[col] -= h
    fd = (np.asarray(f(plus)[0]) - np.asarray(f(minus)[0])).ravel() / (2 * h)
    np.testing.assert_allclose(jac[:, col], fd, rtol=1e-4, atol=1e-6)
    assert np.count_nonzero(jac[:, col]) == np.count_nonzero(fd) >= 1 and np.all(jac[:16 * 2, col] == 0)
    shooting.close()


def test_a_step_cut_at_another_node_is_the_same_periodic_step():
    """``rephased`` at the 2.85 m/s jog-chain step's left landing (node 43, results/max-speed-jog-s25): the
    same intervals, so its defects stay those of the step (4.5e-10) and it is periodic; its right heel
    is on the floor at node 0; cut back at the complementary node it is the step again."""
    from gait_envs.io import read_solution
    from gait_envs.optimizers import solution_guess, solution_substeps
    from gait_envs.studies import max_speed
    from gait_envs.studies.musculo_step import ContactPointHeights, periodicity_violation, rephased, swing_landing

    model = max_speed.sprint_model()
    sol = read_solution("results/max-speed-jog-s25/speed_2.85.npz")
    sol.pop("model")
    n, tf = len(sol["t"]), float(sol["t"][-1])
    assert swing_landing(model, sol["qpos"]) == 43  # the left heel is in the floor from node 43 on
    cut = rephased(model, sol, 43)
    assert swing_landing(model, cut["qpos"]) == n - 1  # heel strike to heel strike
    assert cut["qpos"][0, 0] == 0.0 and cut["qpos"][-1, 0] == pytest.approx(sol["qpos"][-1, 0], rel=1e-12)
    for s in (sol, cut):  # each at its own RK4 steps
        problem = max_speed.run_problem(model, n_nodes=n, substeps=solution_substeps(s), speed=2.85,
                                        stride_frequency=0.5 / tf)
        shooting, g = MultipleShooting(problem, threads=1), solution_guess(s)
        try:
            defects = shooting.defects(shooting.scale(shooting.pack(g.final_time, g.states, g.controls)))
        finally:
            shooting.close()
        assert np.abs(defects).max() < 1e-9
        assert periodicity_violation(problem, g.states) < 1e-12
    heights, data = ContactPointHeights(model), mujoco.MjData(model)

    def right_heel(qpos):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        return heights(model, data)[0]

    assert right_heel(cut["qpos"][0]) < 0.0 < right_heel(sol["qpos"][43])  # the landing foot is now the right
    # cut again at the complementary node: the step after the original, i.e. the original with the legs swapped
    back, mirror = rephased(model, cut, n - 1 - 43), symmetry(StateLayout(model))
    np.testing.assert_allclose(np.hstack([back["qpos"], back["qvel"], back["act"]]),
                               mirror(np.hstack([sol["qpos"], sol["qvel"], sol["act"]])), rtol=0, atol=1e-12)
    twin = {"R": "L", "L": "R"}
    swapped = [model.actuator(name[:-1] + twin[name[-1]]).id for name in (model.actuator(u).name for u in range(model.nu))]
    np.testing.assert_array_equal(back["ctrl"], sol["ctrl"][:, swapped])
    np.testing.assert_array_equal(back["timestep"], sol["timestep"])
    with pytest.raises(ValueError, match="node must be an inner node 1..48"):
        rephased(model, sol, n - 1)
