"""The max-speed study's pieces (Ch. 5): its objective terms, the guess stretched to the run,
the problems' declarations, the restoration, and the read-outs and loophole checks of a step."""
from __future__ import annotations

import json
from dataclasses import replace
from functools import partial
from pathlib import Path

import casadi as ca
import mujoco
import numpy as np
import pytest

from gait_envs.io import read_solution, write_json, write_solution
from gait_envs.models import body_weight, load_model
from gait_envs.models.musculo import MUSCULO_BIPED, set_contact_points, standing_state
from gait_envs.optimizers import Guess, MultipleShooting, SquaredStateIntegral, solution_arrays, solution_guess
from gait_envs.optimizers.examples import POINT_MASS, line_guess, point_mass_problem
from gait_envs.optimizers.feasibility import restore
from gait_envs.optimizers.objectives import Variables
from gait_envs.optimizers.stability import RK4_LIMIT, stiffest_rates
from gait_envs.studies import max_speed
from gait_envs.studies.musculo_figures import strides
from gait_envs.studies.musculo_step import loophole_audit, replay, step_measures, swing_brush, symmetry, touchdowns


@pytest.fixture(scope="module")
def model():
    m = load_model(MUSCULO_BIPED)
    set_contact_points(m, "sprint")
    return m


def simulated(model, *, n_nodes=6, interval=0.01, excitation=0.05, vx=0.0, start=None):
    """A standing start (or ``start``, a (qpos, qvel, act)) simulated with constant excitations,
    recorded at its nodes: a solution without defects (the replay's and the transcription's reference)."""
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.act[:] = standing_state(model, excitation) if start is None else start
    data.qvel[0] = vx
    steps = int(round(interval / model.opt.timestep))
    q, v, a = [data.qpos.copy()], [data.qvel.copy()], [data.act.copy()]
    data.ctrl[:] = excitation
    for _ in range(n_nodes - 1):
        mujoco.mj_step(model, data, nstep=steps)
        q.append(data.qpos.copy()), v.append(data.qvel.copy()), a.append(data.act.copy())
    return {"t": interval * np.arange(n_nodes), "qpos": np.array(q), "qvel": np.array(v), "act": np.array(a),
            "ctrl": np.full((n_nodes - 1, model.nu), excitation), "timestep": np.full(n_nodes - 1, model.opt.timestep)}


def test_squared_state_integral_is_the_trapezoid_rule(model):
    problem = max_speed.run_problem(model, n_nodes=5, substeps=1)
    names = max_speed.activation_states()
    assert len(names) == 16 and all(n.endswith("[1]") for n in names)
    states = np.zeros((5, problem.layout.nx))
    cols = [problem.layout.state(n) for n in names]
    states[:, cols] = np.array([0.1, 0.2, 0.4, 0.2, 0.1])[:, None]  # every muscle alike
    v = Variables(final_time=ca.DM(0.4), states=ca.DM(states), controls=ca.DM(np.zeros((4, 16))), problem=problem)
    value = float(SquaredStateIntegral(names).expression(v))
    per_muscle = 0.1 * (0.5 * 0.01 + 0.04 + 0.16 + 0.04 + 0.5 * 0.01)  # h (f0/2 + f1 + f2 + f3 + f4/2)
    assert value == pytest.approx(16 * per_muscle, rel=1e-12)


def test_run_problem_prescribes_speed_and_stride_frequency(model):
    p = max_speed.run_problem(model, n_nodes=8, substeps=2)
    step_time = 0.5 / max_speed.RUN_STRIDE_FREQUENCY
    assert p.final_time_bounds == pytest.approx((step_time, step_time))
    (c,) = p.trajectory_constraints
    assert c.lower == pytest.approx([max_speed.RUN_SPEED]) and c.upper == pytest.approx([max_speed.RUN_SPEED])
    assert p.state_upper[1, p.layout.state("qpos.x")] == pytest.approx(2 * max_speed.RUN_SPEED * step_time)
    sprint = max_speed.sprint_problem(model, n_nodes=8, substeps=2, step_length=1.2)
    assert not sprint.trajectory_constraints and sprint.final_time_bounds == max_speed.SPRINT_FINAL_TIME
    # a run verified at its own speed and step time (max_speed.verify_run's problem): 2.85 m/s, 0.3623 s
    slower = max_speed._run_factory(model, n_nodes=8, substeps=2, final_time_max=step_time, speed=2.85)
    (c,) = slower.trajectory_constraints
    assert c.lower == pytest.approx([2.85]) and c.upper == pytest.approx([2.85])
    assert slower.final_time_bounds == pytest.approx((step_time, step_time))
    assert slower.state_upper[1, slower.layout.state("qpos.x")] == pytest.approx(2 * 2.85 * step_time)


def test_flight_clearance_holds_the_feet_off_the_floor_where_a_run_flies(model):
    """The run's clearance rows are the heel and ball heights (mj_kinematics) of the left foot at
    nodes 0..n-2 and of the right from the liftoff node to n-2: a standing body has every one
    at the floor (loaded points a little below it), and lifting the body 0.1 m lifts each by 0.1 m."""
    sol = simulated(model, n_nodes=6)
    p = max_speed.run_problem(model, n_nodes=6, substeps=1, liftoff=0.6)
    clearance = p.trajectory_constraints[-1]
    assert clearance.name == "flight clearance [m]"
    right, left = clearance.term.nodes(6)
    assert list(right) == [3, 4] and list(left) == [0, 1, 2, 3, 4] and len(clearance.lower) == 2 * (2 + 5)
    states = np.hstack([sol["qpos"], sol["qvel"], sol["act"]])
    data = mujoco.MjData(model)

    def rows(qpos_shift):
        s = states.copy()
        s[:, 1] += qpos_shift
        v = Variables(final_time=ca.DM(0.05), states=ca.DM(s), controls=ca.DM(sol["ctrl"]), problem=p)
        return np.asarray(clearance.term.expression(v)).ravel()

    def heights(node, side):
        data.qpos[:] = sol["qpos"][node]
        mujoco.mj_kinematics(model, data)
        return [data.site_xpos[model.site(f"contact_{side}{i}").id, 2] for i in (0, 10)]

    expected = [h for k in right for h in heights(k, "R")] + [h for k in left for h in heights(k, "L")]
    np.testing.assert_allclose(rows(0.0), expected, atol=1e-12)
    np.testing.assert_allclose(clearance.term.values(model, sol["qpos"]), expected, atol=1e-12)  # numpy twin
    assert np.all(np.abs(rows(0.0)) < 0.02) and np.any(rows(0.0) < 0.0)
    np.testing.assert_allclose(rows(0.1), rows(0.0) + 0.1, atol=1e-9)  # the root's height moves them all
    with pytest.raises(ValueError, match="liftoff"):
        max_speed.run_problem(model, n_nodes=6, substeps=1, liftoff=0.0)


def test_clearance_schedule_lets_the_walks_depths_in_less_each_step(model):
    """The run continuation's clearance bounds: the depths a guess holds its feet in the floor (a
    standing body: every row loaded a little, 0 where a point is lifted off), shrunk so that eq.
    5.8's cubic load at the bound falls linearly with the share of the way, to none at the run;
    ``run_problem`` takes them as the rows' lower bounds and names a bad one."""
    sol = simulated(model, n_nodes=6)
    states = np.hstack([sol["qpos"], sol["qvel"], sol["act"]])
    states[2, 1] += 0.05  # node 2 lifted 5 cm: its rows are off the floor
    depths = max_speed.walk_depths(model, states, 0.6)
    p = max_speed.run_problem(model, n_nodes=6, substeps=1, liftoff=0.6)
    clearance = p.trajectory_constraints[-1]
    heights = clearance.term.values(model, states[:, :model.nq])
    np.testing.assert_array_equal(depths, np.minimum(heights, 0.0))
    assert np.sum(depths == 0.0) == 2 and np.all(depths[heights < 0] < 0)  # node 2's left heel and ball
    np.testing.assert_array_equal(max_speed.clearance_schedule(depths, 0.0), depths)
    assert np.all(max_speed.clearance_schedule(depths, 1.0) == 0.0)
    for share in (0.25, 0.5, 0.9):  # the load at the bound, ~ depth^3, is (1 - share) of the walk's
        lower = max_speed.clearance_schedule(depths, share)
        loaded = depths < 0
        np.testing.assert_allclose((lower[loaded] / depths[loaded]) ** 3, 1.0 - share, rtol=1e-12)
    half = max_speed.clearance_schedule(depths, 0.5)
    relaxed = max_speed.run_problem(model, n_nodes=6, substeps=1, liftoff=0.6, clearance_lower=half)
    np.testing.assert_array_equal(relaxed.trajectory_constraints[-1].lower, half)
    np.testing.assert_array_equal(clearance.lower, np.zeros_like(half))
    with pytest.raises(ValueError, match="share"):
        max_speed.clearance_schedule(depths, 1.5)
    bad = half.copy()
    bad[3] = 0.01
    with pytest.raises(ValueError, match=r"0\.01 in row 3"):
        max_speed.run_problem(model, n_nodes=6, substeps=1, liftoff=0.6, clearance_lower=bad)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="nan in row 3"):
        max_speed.run_problem(model, n_nodes=6, substeps=1, liftoff=0.6, clearance_lower=bad)
    with pytest.raises(ValueError, match=f"{half.size} depths"):
        max_speed.run_problem(model, n_nodes=6, substeps=1, liftoff=0.6, clearance_lower=half[:-1])


def test_lifted_feet_meet_the_clearance_and_the_periodicity(model):
    """A standing body (both feet loaded) lifted for the run's flight: every clearance row at
    ``FLIGHT_LIFT`` or above, by knee flexion alone (hips, ankles and the trunk as they were but
    at the last node, which is the first one's mirror)."""
    sol = simulated(model, n_nodes=6)
    p = max_speed.run_problem(model, n_nodes=6, substeps=1, liftoff=0.6)
    clearance = p.trajectory_constraints[-1].term
    states = np.hstack([sol["qpos"], sol["qvel"], sol["act"]])
    guess = Guess(0.05, states, sol["ctrl"])
    lifted = max_speed.lifted_feet(p, guess)
    v = Variables(final_time=ca.DM(0.05), states=ca.DM(lifted.states), controls=ca.DM(sol["ctrl"]), problem=p)
    rows = np.asarray(clearance.expression(v)).ravel()
    assert rows.min() >= max_speed.FLIGHT_LIFT - 1e-9
    knees = [p.layout.state(f"qpos.knee_{side}") for side in ("R", "L")]
    changed = np.flatnonzero(np.any(lifted.states[:-1] != states[:-1], axis=0))
    assert set(changed) <= set(knees) | {p.layout.state(f"qvel.knee_{side}") for side in ("R", "L")}
    assert np.all(lifted.states[:-1, knees] <= states[:-1, knees])  # flexed, never extended
    mirror = p.periodicity[0].mapping.matrix() @ lifted.states[0]
    np.testing.assert_array_equal(lifted.states[-1, 1:], mirror[1:])


def test_run_guess_meets_the_prescribed_speed_and_time():
    t = np.linspace(0.0, 0.7, 71)
    nq = 9
    states = np.zeros((71, 2 * nq + 32))
    states[:, 0] = 1.1 * t  # 1.1 m/s walk
    states[:, nq] = 1.1
    states[:, 3] = np.sin(t)  # some joint
    states[:, nq + 3] = np.cos(t)
    g = max_speed.run_guess((t, states, np.zeros((70, 16))), n_nodes=11, nq=nq, speed=3.15, step_time=0.35)
    assert g.final_time == 0.35
    assert (g.states[-1, 0] - g.states[0, 0]) / g.final_time == pytest.approx(3.15)
    assert g.states[:, nq] == pytest.approx(np.full(11, 3.15))
    np.testing.assert_allclose(g.states[:, nq + 3], np.cos(np.linspace(0, 0.7, 11)) * 2.0)  # time x 1/2
    np.testing.assert_allclose(g.states[:, 3], np.sin(np.linspace(0, 0.7, 11)))  # positions kept


def test_continuation_moves_the_step_time_or_the_step_length_evenly():
    """A 1.1 m/s walk of 0.7 s steps (0.77 m) towards the 3.15 m/s run (0.362 s, 1.141 m): a third of
    the way the speed is 1.783 m/s, and the step is 0.7 - 0.338 / 3 s long ("time") or 0.894 m long
    ("length": 0.501 s, shorter than the 0.587 s of the even step time)."""
    t = np.linspace(0.0, 0.7, 11)
    nq = 9
    states = np.zeros((11, 2 * nq + 32))
    states[:, 0], states[:, nq] = 1.1 * t, 1.1
    walk = Guess(0.7, states, np.zeros((10, 16)))
    run_time = 0.5 / max_speed.RUN_STRIDE_FREQUENCY
    v = 1.1 + (max_speed.RUN_SPEED - 1.1) / 3
    g, speed, tf = max_speed.continuation_guess(walk, walk, 1 / 3, n_nodes=11, nq=nq)
    assert speed == pytest.approx(v) and tf == pytest.approx(0.7 + (run_time - 0.7) / 3) and g.final_time == tf
    g, speed, tf = max_speed.continuation_guess(walk, walk, 1 / 3, n_nodes=11, nq=nq, schedule="length")
    length = 0.77 + (max_speed.RUN_SPEED * run_time - 0.77) / 3
    assert speed == pytest.approx(v) and tf == pytest.approx(length / v)
    assert g.states[-1, 0] - g.states[0, 0] == pytest.approx(length)
    for share in (0.0, 1.0):  # both schedules start at the walk and end at the run
        ends = [max_speed.continuation_guess(walk, walk, share, n_nodes=11, nq=nq, schedule=s)[2]
                for s in max_speed.STEP_SCHEDULES]
        assert ends == pytest.approx([0.7 if share == 0 else run_time] * 2)
    with pytest.raises(ValueError, match="schedule"):
        max_speed.continuation_guess(walk, walk, 0.5, n_nodes=11, nq=nq, schedule="frequency")
    with pytest.raises(ValueError, match="step_schedule"):
        max_speed.ChainSettings(step_schedule="frequency")
    with pytest.raises(ValueError, match="run_source must be one of"):
        max_speed.ChainSettings(run_source="reflex")


def shifted_point_mass_guess(problem) -> Guess:
    """The point mass' straight-line guess (1 m in 3 s, 11 nodes) with its inner nodes shifted by
    0.3 sin(k) m: position defects of about 0.3 m to restore."""
    states = line_guess(problem, 1.0, 3.0).states.copy()
    states[1:-1, 0] += 0.3 * np.sin(np.arange(1, 10))
    return Guess(3.0, states, np.full((10, 1), 0.2))


def test_restoration_reaches_the_constraints_from_far_away():
    """From a guess whose nodes are all shifted (defects ~ 0.3 m), Levenberg-Marquardt lands on
    the point mass' constraints to 1e-9, t_f held."""
    problem = point_mass_problem(mujoco.MjModel.from_xml_string(POINT_MASS), 1.0, 11)
    shooting = MultipleShooting(problem)
    w = shooting.check_guess(shifted_point_mass_guess(problem))
    assert np.max(np.abs(shooting.defects(w))) > 0.2
    result = restore(shooting, w, tolerance=1e-9, verbose=False)
    assert result.converged and result.max_defect <= 1e-9
    assert shooting.unscale(result.w)[0] == 3.0


class _NodePositions:
    """x at every node: a trajectory constraint term whose rows a guess meets with a margin."""

    def expression(self, v: Variables) -> ca.MX:
        return v.states[:, 0]


def test_restoration_is_not_held_by_an_inequality_that_holds():
    """-5 m <= x <= 5 m at every node holds with a margin of 3.7 m all along the shifted guess, so
    Levenberg-Marquardt must take the same steps as without it: to 1e-9 in as many iterations.
    Taking those rows' Jacobian where they hold would ask each step to leave every node's x as it
    is, and the 0.3 m position defects would close only slowly (46 iterations)."""
    model = mujoco.MjModel.from_xml_string(POINT_MASS)
    results = []
    for bounded in (False, True):
        problem = point_mass_problem(model, 1.0, 11)
        if bounded:
            problem.add_constraint("node positions [m]", _NodePositions(), lower=np.full(11, -5.0),
                                   upper=np.full(11, 5.0))
        shooting = MultipleShooting(problem)
        w = shooting.check_guess(shifted_point_mass_guess(problem))
        results.append(restore(shooting, w, tolerance=1e-9, max_iterations=10, verbose=False))
    free, bounded = results
    assert free.converged and bounded.converged and bounded.max_violation == 0.0
    assert bounded.iterations == free.iterations <= 3
    np.testing.assert_allclose(bounded.w, free.w, atol=1e-9)


def test_restoration_moves_the_final_time_when_free():
    """A mean speed of 0.45 m/s over the point mass' 1 m (rest to rest, |F| <= 1 N: at least 2 s)
    needs t_f <= 2.22 s: from a 3 s guess, Newton steps with t_f held cannot meet it, with t_f free
    they land on the constraints with t_f in [2, 2.22] s."""
    from gait_envs.optimizers import MeanVelocity

    problem = point_mass_problem(mujoco.MjModel.from_xml_string(POINT_MASS), 1.0, 11)
    problem.add_constraint("mean speed", MeanVelocity(), lower=0.45)
    shooting = MultipleShooting(problem)
    w = shooting.check_guess(line_guess(problem, 1.0, 3.0))
    held = restore(shooting, w, tolerance=1e-9, max_iterations=20, verbose=False)
    free = restore(shooting, w, tolerance=1e-9, max_iterations=40, verbose=False, hold_final_time=False)
    assert not held.converged and shooting.unscale(held.w)[0] == 3.0
    assert free.converged and free.max_defect <= 1e-9
    assert 2.0 - 1e-6 <= shooting.unscale(free.w)[0] <= 1.0 / 0.45 + 1e-9


def test_model_edits_make_the_chains_model_and_a_resume_keeps_them(tmp_path):
    """--model-edits: apply_edits entries (a JSON list) applied to the sprint model and written to
    OUT/model_edits.json (no edits, no file); a resume whose stages were made with other edits is
    refused naming both; a bad entry is named before anything is written; a JSON object is not a list."""
    import argparse

    sole = [{"element": "actuator", "name": "SOL_R", "field": "gainprm", "index": 0, "scale": 1.2}]
    parser = argparse.ArgumentParser()
    max_speed.add_arguments(parser)
    assert parser.parse_args(["--model-edits", json.dumps(sole)]).model_edits == sole
    with pytest.raises(SystemExit):
        parser.parse_args(["--model-edits", '{"scale": 1.2}'])
    nominal = max_speed.sprint_model()
    model = max_speed.chain_model(tmp_path, sole, resume=False)
    i = model.actuator("SOL_R").id
    assert model.actuator_gainprm[i, 0] == pytest.approx(1.2 * nominal.actuator_gainprm[i, 0])
    np.testing.assert_array_equal(np.delete(model.actuator_gainprm, i, axis=0),
                                  np.delete(nominal.actuator_gainprm, i, axis=0))
    assert json.loads((tmp_path / "model_edits.json").read_text()) == sole
    (tmp_path / "run").mkdir()
    with pytest.raises(ValueError, match=r'made with --model-edits \[\{"element".*asks for \[\]'):
        max_speed.chain_model(tmp_path, None, resume=True)
    max_speed.chain_model(tmp_path, sole, resume=True)  # the same edits resume
    max_speed.chain_model(tmp_path, [], resume=False)  # a new chain without edits: no record
    assert not (tmp_path / "model_edits.json").exists()
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    with pytest.raises(ValueError, match="no actuator named 'SOL_X'"):
        max_speed.chain_model(fresh, [dict(sole[0], name="SOL_X")], resume=False)
    assert not (fresh / "model_edits.json").exists()


def test_restoration_stops_where_it_creeps(monkeypatch):
    """``stall`` = (3, 0.1) stops Levenberg-Marquardt at the first iteration whose 2-norm is within
    10 % of its value 3 iterations before.  From a damping of 1e4 the shifted point mass' steps are
    short at first (the 2-norm 0.829 -> 0.786 in 3 iterations): stopped there, at the end 3
    iterations reach, where unstopped it converges in 17; from the default damping it converges
    unstopped.  A stall of no iterations or of a fall outside (0, 1) is refused by name."""
    from gait_envs.optimizers import feasibility

    problem = point_mass_problem(mujoco.MjModel.from_xml_string(POINT_MASS), 1.0, 11)
    shooting = MultipleShooting(problem)
    w = shooting.check_guess(shifted_point_mass_guess(problem))
    assert restore(shooting, w, tolerance=1e-9, verbose=False, stall=(3, 0.1)).converged
    monkeypatch.setattr(feasibility, "LM_DAMPING", 1e4)
    unstopped = restore(shooting, w, tolerance=1e-9, max_iterations=40, verbose=False)
    assert unstopped.converged and unstopped.iterations > 10
    stopped = restore(shooting, w, tolerance=1e-9, max_iterations=40, verbose=False, stall=(3, 0.1))
    assert stopped.iterations == 3 and not stopped.converged
    np.testing.assert_array_equal(stopped.w, restore(shooting, w, tolerance=1e-9, max_iterations=3, verbose=False).w)
    for bad in ((0, 0.1), (3, 1.5)):
        with pytest.raises(ValueError, match="stall="):
            restore(shooting, w, verbose=False, stall=bad)


def test_stable_substeps_follow_each_intervals_stiffness(model):
    """A drop from 3 cm: the flight intervals take MAX_TIMESTEP, the landing's (contact damping
    under load) a finer step, and every interval's step keeps RK4 stable at its own stiffest
    point, at its nodes within STABILITY_SAFETY of the limit."""
    lifted = standing_state(model, 0.05)
    lifted[0][1] += 0.03
    sol = simulated(model, n_nodes=7, interval=0.02, start=lifted)
    guess = solution_guess(sol)
    counts = max_speed.stable_substeps(model, guess, 7)
    steps = 0.02 / counts
    assert np.all(steps <= max_speed.MAX_TIMESTEP * (1 + 1e-9))
    assert np.allclose(steps[:2], max_speed.MAX_TIMESTEP)  # in flight the cap holds
    assert counts[-1] > 2 * counts[0]  # on landing the contact stiffens the dynamics
    nodes = stiffest_rates(model, guess.states, guess.controls)
    assert np.all(steps * np.maximum(nodes[:-1], nodes[1:]) <= max_speed.STABILITY_SAFETY * RK4_LIMIT * (1 + 1e-9))
    shooting = MultipleShooting(max_speed.run_problem(model, n_nodes=7, substeps=counts))
    record = max_speed.step_record(shooting, guess)
    shooting.close()
    assert record["rk4_stability_ratio"] < 1
    assert record["timestep"] == pytest.approx(steps.min()) and record["timestep_max"] == pytest.approx(steps.max())
    uniform = max_speed.stable_substeps(model, guess, 7, timestep=1e-4)
    assert uniform.tolist() == [200] * 6
    # the record counts the node muscles at the fibre's lengthening cap: one fibre 6 mm short of
    # its equilibrium at one node is one more
    fibre = 2 * model.nq + model.actuator_actadr[model.actuator("HFL_L").id]
    short = guess.states.copy()
    short[3, fibre] -= 6e-3
    shooting = MultipleShooting(max_speed.run_problem(model, n_nodes=7, substeps=counts))
    moved = max_speed.step_record(shooting, Guess(guess.final_time, short, guess.controls))
    shooting.close()
    assert moved["eccentric_cap_nodes"] == record["eccentric_cap_nodes"] + 1 and moved["eccentric_excess_max"] > 0


def test_replay_is_the_integrator(model):
    """Replayed at the solution's own step, each interval ends on the next node; the stance of a
    standing body carries its weight."""
    sol = simulated(model)
    fine = replay(model, sol, substeps=1)
    steps = int(round(0.01 / model.opt.timestep))
    np.testing.assert_allclose(fine["qpos"][::steps], sol["qpos"], atol=1e-10)
    np.testing.assert_allclose(fine["act"][::steps], sol["act"], atol=1e-10)
    assert fine["point_grf"].shape[1] == 4  # heel and ball of each foot
    total = fine["grf"][:, :, 1].sum(axis=1) / body_weight(model)
    assert total[-1] == pytest.approx(1.0, abs=0.1)  # settled: the floor carries the body


def test_audit_finds_a_pulling_floor_and_friction_beyond_the_cone(model):
    fine = replay(model, simulated(model), substeps=1)
    clean = loophole_audit(model, fine)
    assert clean["max_friction_cone_excess_n"] <= 1e-9 and clean["min_vertical_grf_n"] >= 0.0
    assert clean["impulse_beyond_friction_cone_bw_s"] == 0.0
    forged = {**fine, "point_grf": fine["point_grf"].copy()}
    forged["point_grf"][3, 0] = [50.0, 10.0]  # 50 N of friction on 10 N of load (mu = 1)
    forged["point_grf"][4, 1, 1] = -5.0
    audit = loophole_audit(model, forged)
    assert audit["max_friction_cone_excess_n"] == pytest.approx(40.0)
    assert audit["min_vertical_grf_n"] == pytest.approx(-5.0)
    # standing, the feet stick (friction in tanh's core); a point at the cone's edge slides
    assert clean["sliding_friction_impulse_bw_s"] == 0.0 and clean["sliding_share_of_friction_impulse"] == 0.0
    forged["point_grf"][:, 0] = [9.6, 10.0]  # 0.96 mu x load at one point, all the time
    audit = loophole_audit(model, forged)
    t = fine["t"]
    assert audit["sliding_friction_impulse_bw_s"] == pytest.approx(9.6 * (t[-1] - t[0]) / body_weight(model))
    assert 0.0 < audit["sliding_share_of_friction_impulse"] <= 1.0


def test_touchdowns_count_landings_per_stride():
    """One foot's loading over the stride (its step, then its mirror's), read cyclically."""
    stance = np.array([1, 1, 1, 0, 0, 0], bool)  # the right foot loaded early in the step
    swing = np.array([0, 0, 0, 0, 0, 0], bool)
    assert touchdowns(stance, swing) == 1  # a run: one landing per stride
    relanding = np.array([1, 1, 0, 1, 1, 0], bool)
    assert touchdowns(relanding, swing) == 2  # lifts and lands again within its stance
    assert touchdowns(np.ones(6, bool), np.ones(6, bool)) == 0  # standing
    assert touchdowns(np.array([0, 0, 0, 0, 1, 1], bool), np.array([1, 1, 0, 0, 0, 0], bool)) == 1  # across steps


def test_swing_brush_is_the_loading_outside_a_foots_stance():
    """A step of 10 ms samples: the right foot stands through it; the left (its mirror in the next
    step) pushes off, swings, touches the floor for 20 ms with 5 N that brakes by 3 N, and lands
    at the step's end; the brush is that touch, not the stance that wraps round the stride's end."""
    t = np.linspace(0.0, 0.1, 11)
    right = np.tile([10.0, 500.0], (11, 1))
    left = np.zeros((11, 2))
    left[:3] = [20.0, 300.0]  # push-off
    left[5:7] = [-3.0, 5.0]  # the brush: samples 5 and 6, each held 10 ms
    left[10] = [0.0, 400.0]  # landing (the next step's first sample)
    brush = swing_brush(t, right, left, weight=100.0)
    assert brush["brush_time"] == pytest.approx(0.02)
    assert brush["brush_peak_grf_bw"] == pytest.approx(0.05)
    assert brush["brush_horizontal_impulse"] == pytest.approx(-0.06)
    assert touchdowns(right[:, 1] > 1.0, left[:, 1] > 1.0) == 2  # the brush is the second landing
    left[5:7] = 0.0
    assert swing_brush(t, right, left, weight=100.0)["brush_time"] == 0.0  # a walk with a clear swing
    below = left.copy()
    below[5] = [0.0, 0.5]  # under the 0.01 BW contact threshold: not a loading
    assert swing_brush(t, right, below, weight=100.0)["brush_peak_grf_bw"] == 0.0
    standing = swing_brush(t, right, right, weight=100.0)
    assert standing == {"brush_time": 0.0, "brush_peak_grf_bw": 0.0, "brush_horizontal_impulse": 0.0}


def test_audit_reports_the_knee_stop_and_the_velocity_clamp(model):
    sol = simulated(model, n_nodes=3)
    knee = model.joint("knee_R").qposadr[0]
    sol["qpos"][:, knee] = 0.3  # 0.21 rad beyond the 5 deg stop
    fine = replay(model, sol, substeps=1)
    audit = loophole_audit(model, fine)
    k4 = float(model.jnt_user[model.joint("knee_R").id, 2])
    expected = k4 * (0.3 - model.jnt_range[model.joint("knee_R").id, 1]) ** 2
    assert audit["max_joint_stop_moment_nm"]["knee_R"] == pytest.approx(expected, rel=0.05)
    assert audit["max_joint_stop_moment_nm"]["knee_L"] == 0.0
    assert set(audit["fibre_velocity_clamp_samples"]) == {"shortening", "lengthening", "of"}


def test_a_slack_tendon_reads_as_an_unloaded_fibre_not_the_clamp(model):
    """A fibre longer than its musculotendon less the slack length carries no tendon force; with
    no passive force either it shortens at v_max (vbar -1, f_v's argument 0): the audit counts it
    as a slack tendon, not as the velocity clamp (the max-speed flight end's vbar minimum)."""
    from gait_envs import muscle as hill

    sol = simulated(model, n_nodes=3)
    params = hill.parameters(model)
    sol_r = list(params.names).index("SOL_R")
    data = mujoco.MjData(model)
    data.qpos[:], data.act[:] = sol["qpos"][0], sol["act"][0]
    mujoco.mj_forward(model, data)
    l_mt = hill.musculotendon_length(model, data, params)[sol_r]
    l_slack, l_opt = params.bias[sol_r, 0], params.l_opt[sol_r]
    fibre = min(l_mt - 0.9 * l_slack, 1.0 * l_opt)  # tendon 10 % short of slack, fibre at most l_opt
    assert l_mt - fibre < l_slack
    sol["act"][:, model.actuator_actadr[params.actuator[sol_r]]] = fibre
    audit = loophole_audit(model, replay(model, sol, substeps=1))
    assert audit["slack_tendon_samples"] >= 1 and "SOL_R" in audit["slack_tendon_muscles"]
    assert audit["vbar_range"][0] == pytest.approx(-1.0)
    assert "SOL_R" not in audit["fibre_velocity_clamp_muscles"]


def test_step_measures_of_a_mirrored_stride(model):
    """Measures of a simulated piece against their definitions; the stride's second half is the
    first mirrored."""
    sol = simulated(model, n_nodes=5, vx=0.5)
    fine = replay(model, sol, substeps=2)
    m = step_measures(model, sol, fine)
    tf = sol["t"][-1]
    assert m["step_time"] == pytest.approx(tf) and m["stride_frequency"] == pytest.approx(0.5 / tf)
    assert m["speed"] == pytest.approx((sol["qpos"][-1, 0] - sol["qpos"][0, 0]) / tf)
    assert m["stride_length"] == pytest.approx(2 * m["step_length"])
    assert m["contact_fraction"] == pytest.approx(1.0)  # standing: each foot loaded all the cycle
    assert m["peak_grf_bw"] == pytest.approx(fine["grf"][:, :, 1].max() / body_weight(model))
    cycle = strides(model, fine)
    n = len(fine["t"])
    mirror = symmetry(max_speed.MultipleShooting(max_speed.run_problem(model, n_nodes=3, substeps=1)).problem.layout)
    states = np.hstack([fine["qpos"], fine["qvel"], fine["act"]])
    second = np.hstack([cycle["qpos"], cycle["qvel"], cycle["act"]])[n - 1:]
    expected = mirror(states)
    expected[:, 0] += m["step_length"]
    np.testing.assert_allclose(second, expected, atol=1e-12)
    np.testing.assert_allclose(cycle["grf"][n - 1:, 0], fine["grf"][:, 1])


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """The CI variant of ``gait-reproduce max-speed``: the whole chain at 12 nodes with one
    iteration per stage (not feasible; the report must say so and measure what it got)."""
    import argparse

    out = tmp_path_factory.mktemp("max-speed")
    parser = argparse.ArgumentParser()
    max_speed.add_arguments(parser)
    args = parser.parse_args(["--threads", "2"])
    args.out, args.quick, args.video = out, True, None
    return out, max_speed.run(args)


def test_quick_variant_reports_what_it_got(quick_run, model):
    from gait_envs.io import read_solution
    from gait_envs.optimizers.diagnostics import replay_defects
    from gait_envs.optimizers.problem import StateLayout

    out, summary = quick_run
    assert summary["quick"] is True and summary["thesis"] is None
    assert summary["n_nodes"] == max_speed.QUICK.nodes
    assert summary["n_variables"] == 1 + 12 * 50 + 11 * 16
    for key in ("speed", "stride_length", "stride_frequency", "peak_grf_bw", "contact_fraction", "propulsive_work",
                "peak_ankle_power", "max_continuity_violation", "periodicity_violation", "wall_time"):
        assert np.isfinite(summary[key]) and any(u.split(".")[-1] == key for u in summary["units"]), key
    assert summary["timestep"] <= max_speed.MAX_TIMESTEP * (1 + 1e-9)
    sol = read_solution(out / "solution.npz")
    # The report's continuity violation is that of plain mj_step from each node.
    assert summary["max_continuity_violation"] == pytest.approx(np.max(replay_defects(model, sol)), rel=1e-6)
    states = np.hstack([sol["qpos"], sol["qvel"], sol["act"]])
    mirrored = symmetry(StateLayout(model))(states[0])
    assert summary["periodicity_violation"] == pytest.approx(np.max(np.abs(states[-1] - mirrored)[1:]), abs=1e-12)
    assert summary["feasible"] == (summary["max_continuity_violation"] <= 1e-6)
    # the stage's objective is eq. 5.14 at its end (after the projection): minus the mean node hip speed
    assert summary["stages"]["sprint"]["objective"] == pytest.approx(-summary["mean_node_hip_speed"], rel=1e-12)
    assert summary["touchdowns_per_stride"] >= 0 and 0.0 <= summary["audit"]["sliding_share_of_friction_impulse"] <= 1.0
    assert summary["stride_frequency"] == pytest.approx(0.5 / sol["t"][-1])
    audit = summary["audit"]
    assert audit["min_vertical_grf_n"] > -1.0  # the floor pulls only through eq. 5.8's 1 N/m term
    assert set(audit["max_joint_stop_moment_nm"]) == {f"{j}_{s}" for s in "RL" for j in ("hip", "knee", "ankle")}
    # the contact stage: the walk stage's step (defect-free on the reflex walk's 11 contact points) on
    # the sprint's heel and ball at its own speed and step time, where it is not continuous
    walk, contact = summary["stages"]["walk"], summary["stages"]["contact"]
    assert contact["step_time"] == walk["step_time"]
    assert contact["speed"] == pytest.approx(walk["step_length"] / walk["step_time"], rel=1e-12)
    assert contact["start_max_violation"] > 1e-3 and contact["iterations"] == 0 and not contact["feasible"]
    contact_sol = read_solution(out / "contact" / "solution.npz")
    assert contact_sol["t"][-1] == pytest.approx(walk["step_time"], rel=1e-12)
    # the run's read-out lists its problem's active bounds: the excitations at Appendix B's 0.01 are
    # the run's interval controls within 1e-4 of the 0.01-1 range from it
    run_ctrl = read_solution(out / "run" / "solution.npz")["ctrl"]
    floor = [v for k, v in summary["run"]["active_bounds"].items() if k.startswith("control ") and k.endswith(" lower")]
    assert sum(floor) == int(np.sum(run_ctrl <= 0.01 + 1e-4 * 0.99))
    assert all(c.startswith("average speed") for c in summary["run"]["active_constraints"])
    for name in ("fig5-1_kinematics_kinetics.png", "fig5-2_activations.png", "fig5-3_energy_power.png",
                 "stick_figure.png", "walk/solution.npz", "run/solution.npz", "sprint/solution.npz"):
        assert (out / name).is_file(), name
    assert summary["figures"] == ["fig5-1_kinematics_kinetics.png", "fig5-2_activations.png",
                                  "fig5-3_energy_power.png", "stick_figure.png"]  # names in OUT


def test_quick_variant_resumes_from_its_stages(quick_run, capsys):
    """--resume reads the finished walk stage back and continues the run and sprint stages, which
    ended infeasible, from their ends (the quick variant is infeasible by design), the sprint's
    speed continuation from its checkpoint.  No iterations this time: what is tested is what is
    read back and where each stage goes on from."""
    import argparse

    out, first = quick_run
    parser = argparse.ArgumentParser()
    max_speed.add_arguments(parser)
    args = parser.parse_args(["--threads", "2", "--resume", "--run-iterations", "0", "--sprint-iterations", "0"])
    args.out, args.quick, args.video = out, True, None
    again = max_speed.run(args)
    printed = capsys.readouterr().out
    assert printed.count("stage read from") == 1 and "walk stage read from" in printed
    assert "run: continuing the infeasible stage from its end" in printed
    assert again["stages"]["walk"] == first["stages"]["walk"]
    # the sprint's speed continuation goes on from its checkpoint: its one step (QUICK.speed_steps) is done
    assert "sprint continuation resumed at" in printed
    assert again["stages"]["sprint"]["speed_continuation"] == first["stages"]["sprint"]["speed_continuation"]
    assert again["n_nodes"] == first["n_nodes"] and np.isfinite(again["speed"])


def test_run_continuation_resumes_after_its_last_written_step(quick_run, tmp_path, monkeypatch, capsys):
    """Each continuation step's end is written as it is reached: a run interrupted in its second
    step goes on from the first one's end on --resume and logs what an uninterrupted run logs; a
    resume that asks for another number of steps is refused; a last step written just short of the
    tolerance is finished again first.  No iterations: the bookkeeping is
    tested, not the restorations."""
    import shutil

    from gait_envs.io import read_json, read_solution, write_json

    out, _ = quick_run
    start = read_solution(out / "contact" / "solution.npz")
    settings = max_speed.ChainSettings(nodes=max_speed.QUICK.nodes, continuation_steps=2, restoration_iterations=0,
                                       run_iterations=0, timestep=max_speed.MAX_TIMESTEP, verify_timestep=0.0)
    whole, interrupted = tmp_path / "whole", tmp_path / "interrupted"
    whole.mkdir(), interrupted.mkdir()
    _, info = max_speed.periodic_run(max_speed.sprint_model(), start, settings, threads=2, folder=whole)
    calls, restore_within = [], max_speed.restore_within

    def second_fails(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return restore_within(*args, **kwargs)

    monkeypatch.setattr(max_speed, "restore_within", second_fails)
    with pytest.raises(KeyboardInterrupt):
        max_speed.periodic_run(max_speed.sprint_model(), start, settings, threads=2, folder=interrupted)
    assert len(read_json(interrupted / "continuation.json")["continuation"]) == 1
    monkeypatch.setattr(max_speed, "restore_within", restore_within)
    shutil.copytree(interrupted, tmp_path / "short")
    capsys.readouterr()
    _, resumed = max_speed.periodic_run(max_speed.sprint_model(), start, settings, threads=2, folder=interrupted,
                                        resume=True)
    assert "run continuation: 1 of 2 steps read from" in capsys.readouterr().out
    assert resumed["continuation"] == info["continuation"]
    assert [s["speed"] for s in info["continuation"]][-1] == max_speed.RUN_SPEED
    with pytest.raises(ValueError, match="continuation_steps=3"):
        max_speed.periodic_run(max_speed.sprint_model(), start, replace(settings, continuation_steps=3), threads=2,
                               folder=interrupted, resume=True)
    # A last step written short of the tolerance but below NEWTON_START is finished again on --resume,
    # on its problem rebuilt: the finish sees the violation the step was logged with.
    short = tmp_path / "short"
    saved = read_json(short / "continuation.json")
    logged = saved["continuation"][0]["max_violation"]
    assert logged > max_speed.NEWTON_START  # no restoration iterations: the quick step is far off
    saved["continuation"][0]["max_violation"] = max_speed.NEWTON_START
    write_json(short / "continuation.json", saved)
    seen = []

    def finish(shooting, end, bounds, **kwargs):
        seen.append(end.worst)
        return replace(end, converged=True, iterations=end.iterations + 3), True

    monkeypatch.setattr(max_speed, "finish_step", finish)
    _, finished = max_speed.periodic_run(max_speed.sprint_model(), start, settings, threads=2, folder=short,
                                         resume=True)
    assert "run continuation 1/2 finished again: feasible" in capsys.readouterr().out
    assert seen[0] == pytest.approx(logged, rel=1e-9) and len(seen) == 2  # then step 2's own finish
    first = finished["continuation"][0]
    assert first["feasible"] and first["reseated"] and first["iterations"] == info["continuation"][0]["iterations"] + 3


def test_quick_flight_stage_starts_the_sprint(quick_run, tmp_path):
    """--flight-liftoffs puts the flight stage between the run and the sprint: the quick chain,
    resumed from the quick run's walk and run stages, solves it (``--stop-after flight``: and ends
    there) and starts the sprint from it; a sprint stage solved from the run is refused, not read
    back.  No IPOPT iterations: the stages' order and records are tested, not their solves."""
    import argparse
    import shutil

    out, _ = quick_run
    for name in ("walk", "contact", "run"):
        shutil.copytree(out / name, tmp_path / name)
    parser = argparse.ArgumentParser()
    max_speed.add_arguments(parser)
    args = parser.parse_args(["--threads", "2", "--resume", "--flight-liftoffs", "1,0.8", "--stop-after", "flight",
                              "--run-iterations", "0", "--sprint-iterations", "0"])
    args.out, args.quick, args.video = tmp_path, True, None
    stopped = max_speed.run(args)
    assert stopped["stopped_after"] == "flight" and set(stopped["stages"]) == {"walk", "contact", "run", "flight"}
    assert not (tmp_path / "sprint").exists() and stopped["flight"]["touchdowns_per_stride"] >= 0
    assert all(c.startswith(("average speed", "flight clearance")) for c in stopped["flight"]["active_constraints"])
    args.stop_after = None
    summary = max_speed.run(args)  # resumed: the flight stage is read back
    assert [c["liftoff"] for c in stopped["stages"]["flight"]["continuation"]] == [1.0]
    assert summary["stages"]["flight"]["liftoffs"] == [1.0, 0.8]
    assert summary["stages"]["sprint"]["guess"] == "flight" and (tmp_path / "flight" / "solution.npz").is_file()
    # not feasible with no restoration iterations: one back-off (QUICK's), 0.15 m/s slower than the run; the
    # resumed (infeasible) stage went on from that end at its speed, and backed off once more
    (first,), (backoff,) = stopped["stages"]["flight"]["backoff"], summary["stages"]["flight"]["backoff"]
    assert first["speed"] == pytest.approx(summary["run"]["speed"] - max_speed.BACKOFF, abs=1e-5)
    assert backoff["speed"] == pytest.approx(first["speed"] - max_speed.BACKOFF, abs=1e-5)
    assert summary["stages"]["flight"]["end"] == "backoff" and summary["stages"]["flight"]["speed"] == backoff["speed"]
    assert summary["flight"]["speed"] == pytest.approx(backoff["speed"], rel=1e-3) and np.isfinite(summary["speed"])
    args.out = out
    with pytest.raises(ValueError, match="solved from the run stage"):
        max_speed.run(args)
    with pytest.raises(SystemExit):
        parser.parse_args(["--flight-liftoffs", "1,1.5"])
    args.flight_liftoffs, args.stop_after = None, "flight"
    with pytest.raises(ValueError, match="needs --flight-liftoffs"):
        max_speed.run(args)
    with pytest.raises(ValueError, match="flight_liftoffs"):
        max_speed.ChainSettings(flight_liftoffs=(0.0,))


def test_run_continuation_brings_the_clearance_in_step_by_step(quick_run, tmp_path, capsys):
    """``run_liftoff``: each continuation step's problem holds the feet off the floor to the
    walk's depths by ``clearance_schedule`` of its share, the run's to the floor itself; the
    liftoff is logged and written, ``written_step`` rebuilds a step's bounds, and a resume or a
    read-back with another liftoff is refused.  No iterations: the declarations are tested."""
    import argparse

    from gait_envs.io import read_json, read_solution, write_json

    out, _ = quick_run
    start = read_solution(out / "contact" / "solution.npz")
    model = max_speed.sprint_model()
    settings = max_speed.ChainSettings(nodes=max_speed.QUICK.nodes, continuation_steps=2, restoration_iterations=0,
                                       run_iterations=0, timestep=max_speed.MAX_TIMESTEP, verify_timestep=0.0,
                                       run_liftoff=0.8)
    _, info = max_speed.periodic_run(model, start, settings, threads=2, folder=tmp_path)
    assert "clearance x0.79" in capsys.readouterr().out
    assert [c["clearance_widened"] for c in info["continuation"]] == pytest.approx([0.5 ** (1 / 3), 0.0])
    assert info["run_liftoff"] == 0.8 and read_json(tmp_path / "continuation.json")["run_liftoff"] == 0.8
    # every step's end is kept beside the last one, from which a resume goes on
    steps = [read_solution(max_speed.continuation_step(tmp_path, k)) for k in (1, 2)]
    last = read_solution(tmp_path / "continuation.npz")
    for key in ("t", "qpos", "act", "ctrl"):
        np.testing.assert_array_equal(steps[1][key], last[key])
    for entry, step in zip(info["continuation"], steps):
        assert step["t"][-1] == pytest.approx(entry["step_time"], rel=1e-12)
    assert steps[0]["t"][-1] > steps[1]["t"][-1]  # the walk's longer step first
    with pytest.raises(ValueError, match="k=0"):
        max_speed.continuation_step(tmp_path, 0)
    guess = solution_guess(start)
    stretched = max_speed.continuation_guess(guess, guess, 0.5, n_nodes=len(guess.states), nq=model.nq)[0].states
    depths = max_speed.walk_depths(model, stretched, 0.8)
    assert depths.min() < -0.005  # the walk on heel and ball stands its push-off foot in the floor
    # an earlier step rebuilt from its own file: its speed, step time, bounds and clearance
    shooting, bounds, end, k, _ = max_speed.written_step(start, tmp_path, model=model, step=1)
    entry = info["continuation"][0]
    assert k == 1 and end.final_time == pytest.approx(entry["step_time"], rel=1e-12)
    np.testing.assert_array_equal(end.states[:, :model.nq], steps[0]["qpos"])
    assert shooting.problem.final_time_bounds == pytest.approx((entry["step_time"],) * 2, rel=1e-12)
    np.testing.assert_allclose(bounds[0], max_speed.relaxed_bounds(shooting.problem, stretched, 0.5)[0])
    np.testing.assert_allclose(shooting.problem.trajectory_constraints[-1].lower,
                               max_speed.clearance_schedule(depths, 0.5))
    shooting.close()
    for bad in (0, 3):
        with pytest.raises(ValueError, match=f"steps 1 to 2, got step={bad}"):
            max_speed.written_step(start, tmp_path, model=model, step=bad)
    max_speed.continuation_step(tmp_path, 1).unlink()
    with pytest.raises(ValueError, match="step 1's end is not in"):
        max_speed.written_step(start, tmp_path, model=model, step=1)
    saved = read_json(tmp_path / "continuation.json")
    for k in (2, 1):
        write_json(tmp_path / "continuation.json", saved | {"continuation": saved["continuation"][:k]})
        shooting, *_ = max_speed.written_step(start, tmp_path, model=model)
        clearance = shooting.problem.trajectory_constraints[-1]
        assert clearance.name == "flight clearance [m]" and clearance.term.liftoff == 0.8
        np.testing.assert_allclose(clearance.lower, max_speed.clearance_schedule(depths, k / 2), rtol=1e-12)
        shooting.close()
    assert read_json(tmp_path / "continuation.json")["step_schedule"] == "time"
    with pytest.raises(ValueError, match="step_schedule='time', this chain asks for step_schedule='length'"):
        max_speed.periodic_run(model, start, replace(settings, step_schedule="length"), threads=2, folder=tmp_path,
                               resume=True)
    with pytest.raises(ValueError, match="run_liftoff=0.8, this chain asks for run_liftoff=0.7"):
        max_speed.periodic_run(model, start, replace(settings, run_liftoff=0.7), threads=2, folder=tmp_path,
                               resume=True)
    write_json(tmp_path / "stage.json", {"feasible": True, "run_liftoff": 0.8})
    with pytest.raises(ValueError, match="solved with run_liftoff=0.8, this chain asks for run_liftoff=None"):
        max_speed._check_run_stage(tmp_path, replace(settings, run_liftoff=None), True)
    max_speed._check_run_stage(tmp_path, replace(settings, run_liftoff=None), False)  # a fresh chain overwrites
    max_speed._check_run_stage(tmp_path, settings, True)  # no step_schedule recorded: the default, "time"
    with pytest.raises(ValueError, match="solved with step_schedule='time', this chain asks for step_schedule='length'"):
        max_speed._check_run_stage(tmp_path, replace(settings, step_schedule="length"), True)
    with pytest.raises(ValueError, match="solved with run_source='walk', this chain asks for run_source='jog'"):
        max_speed._check_run_stage(tmp_path, replace(settings, run_source="jog"), True)  # none recorded: the walk
    parser = argparse.ArgumentParser()
    max_speed.add_arguments(parser)
    assert parser.parse_args(["--run-liftoff", "0.75"]).run_liftoff == 0.75
    for bad in ("0", "1,0.8", "x"):
        with pytest.raises(SystemExit):
            parser.parse_args(["--run-liftoff", bad])
    with pytest.raises(ValueError, match="run_liftoff"):
        max_speed.ChainSettings(run_liftoff=1.5)


def test_flight_clearance_steps_meet_the_liftoff_from_the_runs_own_depths(quick_run, tmp_path, monkeypatch):
    """``flight_clearance_steps`` K: the flight stage's last liftoff is met in K steps from the run
    itself, step k's problem bounded by ``clearance_schedule`` (k / K) of the run's depths in the
    floor, and its feet not lifted (the guesses are the steps' ends).  No iterations."""
    from gait_envs.io import read_solution

    out, _ = quick_run
    run = read_solution(out / "run" / "solution.npz")
    model = max_speed.sprint_model()
    lowers = []
    run_problem = max_speed.run_problem

    def recorded(*args, **kwargs):
        lowers.append(kwargs.get("clearance_lower"))
        return run_problem(*args, **kwargs)

    def no_lift(problem, guess, **kwargs):
        raise AssertionError("the clearance steps start from the run's own feet")

    depths = max_speed.walk_depths(model, solution_guess(run).states, 0.8)
    monkeypatch.setattr(max_speed, "run_problem", recorded)
    monkeypatch.setattr(max_speed, "lifted_feet", no_lift)
    settings = replace(max_speed.QUICK, flight_liftoffs=(1.0, 0.8), flight_clearance_steps=3, run_iterations=0,
                       backoff=0.0)  # no back-off of its (infeasible) end
    _, info = max_speed.flight_run(model, run, settings, threads=2, folder=tmp_path)
    assert len(lowers) == 3 + 1  # the depths' probe, steps 1 and 2, then the stage's own problem
    for k, lower in ((1, lowers[1]), (2, lowers[2])):
        np.testing.assert_allclose(lower, max_speed.clearance_schedule(depths, k / 3), rtol=1e-12)
    assert lowers[3] is None and info["clearance_steps"] == 3
    assert [c["liftoff"] for c in info["continuation"]] == [0.8, 0.8]
    assert [c["clearance_widened"] for c in info["continuation"]] == pytest.approx([(2 / 3) ** (1 / 3),
                                                                                   (1 / 3) ** (1 / 3)])
    with pytest.raises(ValueError, match="iteration counts"):
        max_speed.ChainSettings(flight_clearance_steps=-1)


def test_chain_settings_name_the_bad_value():
    with pytest.raises(ValueError, match="continuation_steps"):
        max_speed.ChainSettings(continuation_steps=0)
    with pytest.raises(ValueError, match="verify_timestep"):
        max_speed.ChainSettings(verify_timestep=float("nan"))


def test_simulated_nodes_have_no_defects_and_relaxed_bounds_hold_them(model):
    """Re-simulated nodes are continuous by construction; bounds widened by 1 hold states that
    leave Appendix B's (a hyperextended knee), by 0 they are Appendix B's."""
    sol = simulated(model, n_nodes=4, interval=0.005)
    p = max_speed.sprint_problem(model, n_nodes=4, substeps=int(round(0.005 / model.opt.timestep)), step_length=1.0,
                                 final_time_bounds=(0.015, 0.015))
    shooting = MultipleShooting(p)
    states = np.hstack([sol["qpos"], sol["qvel"], sol["act"]])
    knee = p.layout.state("qpos.knee_R")
    states[1:, knee] += 0.01  # nodes off the trajectory
    guess = max_speed.simulated_nodes(shooting, Guess(0.015, states, sol["ctrl"]))
    w = shooting.scale(shooting.pack(0.015, guess.states, guess.controls))
    assert np.max(np.abs(shooting.defects(w))) <= 1e-12
    hyper = guess.states.copy()
    hyper[:, knee] = 0.15  # 8.6 deg past Appendix B's 0 deg
    lo, hi = max_speed.relaxed_bounds(p, hyper, 1.0)
    assert np.all(hyper <= hi) and np.all(hyper >= lo) and hi[0, knee] > 0.15
    lo0, hi0 = max_speed.relaxed_bounds(p, hyper, 0.0)
    np.testing.assert_array_equal(lo0, p.state_lower)
    np.testing.assert_array_equal(hi0, p.state_upper)
    assert max_speed.relaxed_bounds(p, hyper, 0.5)[1][0, knee] == pytest.approx(0.5 * hi[0, knee])


def test_reseat_closes_the_muscle_state_defects_and_keeps_the_rest(model):
    """Fibre lengths and activations moved off a simulated trajectory (+0.3 mm, +0.02) are re-made
    by integration: their defects vanish, the joint states and the controls stay as they were,
    node 0 is kept by one sweep and, by the next, is the periodicity's mirror image of the last
    node of the sweep before (s_last = mirror(s_first), solved for s_first)."""
    from gait_envs.optimizers.feasibility import reseat

    sol = simulated(model, n_nodes=4, interval=0.005)
    p = max_speed.sprint_problem(model, n_nodes=4, substeps=int(round(0.005 / model.opt.timestep)), step_length=1.0,
                                 final_time_bounds=(0.015, 0.015))
    shooting = MultipleShooting(p)
    muscles = max_speed.muscle_state_columns(p)
    assert len(muscles) == 2 * model.nu and all(p.layout.state_names[i].startswith("act.") for i in muscles)
    states = np.hstack([sol["qpos"], sol["qvel"], sol["act"]])
    moved = states.copy()
    moved[:, muscles] += np.tile([3e-4, 0.02], model.nu)
    w = shooting.scale(shooting.pack(0.015, moved, sol["ctrl"]))
    assert np.max(np.abs(shooting.defects(w).reshape(3, -1)[:, muscles])) > 1e-4
    once = reseat(shooting, w, muscles, sweeps=1)
    d = shooting.defects(once).reshape(3, -1)
    assert np.max(np.abs(d[:, muscles])) <= 1e-12
    tf, seated, controls = shooting.unpack(shooting.unscale(once))
    joints = [i for i in range(p.layout.nx) if i not in muscles]
    np.testing.assert_allclose(seated[:, joints], moved[:, joints], rtol=0, atol=1e-12)  # scaling's round-off
    np.testing.assert_allclose(seated[0], moved[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(controls, sol["ctrl"], rtol=0, atol=1e-12)
    twice = shooting.unpack(shooting.unscale(reseat(shooting, w, muscles, sweeps=2)))[1]
    mirror = p.periodicity[0].mapping
    np.testing.assert_allclose(mirror(twice[0])[muscles], seated[-1, muscles], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="sweeps=0"):
        reseat(shooting, w, muscles, sweeps=0)
    with pytest.raises(ValueError, match=str(p.layout.nx)):
        reseat(shooting, w, [p.layout.nx])


def test_finish_step_reseats_then_takes_newton_steps(model):
    """A restoration's end that stops short of the tolerance (fibre lengths 3 um and the right knee
    1e-5 rad off a simulated trajectory) is finished to 1e-7 by the re-seat, which closes the
    muscle-state defects, and Newton's steps on the knee's; an end above ``NEWTON_START`` or one
    that converged is returned as it is."""
    from gait_envs.optimizers import ShootingProblem
    from gait_envs.optimizers.feasibility import Projection
    from gait_envs.studies.musculo_step import state_bounds

    sol = simulated(model, n_nodes=4, interval=0.005)
    p = ShootingProblem(model, n_nodes=4, substeps=int(round(0.005 / model.opt.timestep)),
                        final_time_bounds=(0.015, 0.015))
    state_bounds(p, 1.0)  # Appendix B's; no periodicity: only the defects to meet
    shooting = MultipleShooting(p)
    states = np.hstack([sol["qpos"], sol["qvel"], sol["act"]])
    bounds = max_speed.relaxed_bounds(p, states, 1.0)  # they hold the standing start
    muscles = max_speed.muscle_state_columns(p)
    states[1:, muscles[::2]] += 3e-6  # fibre lengths (alone: joint-velocity defects of 2.9e-3 rad/s)
    states[1:, p.layout.state("qpos.knee_R")] += 1e-5
    w = shooting.scale(shooting.pack(0.015, states, sol["ctrl"]))
    defect = float(np.max(np.abs(shooting.defects(w))))
    assert max_speed.PROJECTION_TOLERANCE < defect < max_speed.NEWTON_START
    end = Projection(w, defect, 0.0, 7, False)
    finished, reseated = max_speed.finish_step(shooting, end, bounds, verbose=False)
    assert reseated and finished.converged and finished.iterations > 7
    assert finished.worst <= max_speed.PROJECTION_TOLERANCE
    assert np.max(np.abs(shooting.defects(finished.w))) <= max_speed.PROJECTION_TOLERANCE
    for kept in (Projection(w, 2 * max_speed.NEWTON_START, 0.0, 7, False), finished):
        returned, reseated = max_speed.finish_step(shooting, kept, bounds, verbose=False)
        assert returned is kept and not reseated


def stage_recorder(model):
    """A stage's ``compute`` maker that returns a 3-node solution with the given info, and the starts it saw."""
    sol, seen = simulated(model, n_nodes=3), []

    def compute(info):
        def run(folder, start):
            seen.append(start)
            return sol, info
        return run

    return compute, seen, sol


def test_resume_continues_an_infeasible_stage_from_its_end(model, tmp_path):
    """--resume reads a feasible stage back; one that ended infeasible is computed again, from its end."""
    compute, seen, sol = stage_recorder(model)
    max_speed.stage("run", tmp_path, True, compute({"feasible": False}))
    max_speed.stage("run", tmp_path, True, compute({"feasible": True}))
    max_speed.stage("run", tmp_path, True, compute({"feasible": True}))
    assert seen[0] is None and len(seen) == 2
    np.testing.assert_array_equal(seen[1]["qpos"], sol["qpos"])


def test_resume_goes_on_with_a_sprint_stage_that_has_rounds_to_do(model, tmp_path):
    """A feasible sprint stage read back with more ``--sprint-rounds`` asked than it holds is computed again
    from its own start (its rounds read back there), not from its end; one that holds them all, or whose last
    round ended first-order optimal, converged or infeasible, is read back."""
    compute, seen, _ = stage_recorder(model)
    two = {"feasible": True, "ipopt_converged": False, "fslp": {"first_order_optimal": False},
           "rounds": [{"round": 1}, {"round": 2}]}
    finished = partial(max_speed.rounds_finished, rounds=3)
    max_speed.stage("sprint", tmp_path, True, compute(two), finished=finished)
    max_speed.stage("sprint", tmp_path, True, compute(two), finished=finished)  # 2 of 3: again, from its start
    assert seen == [None, None]
    for done in (two | {"rounds": [{}, {}, {}]}, two | {"fslp": {"first_order_optimal": True}},
                 two | {"ipopt_converged": True}, {"feasible": True, "ipopt_converged": False, "fslp": None}):
        assert max_speed.rounds_finished(done, 1 if "rounds" not in done else 3)
    assert not max_speed.rounds_finished({"feasible": True, "ipopt_converged": False, "fslp": None}, 2)
    assert max_speed.rounds_finished(two | {"feasible": False}, 3)


def test_quick_sensitivity_reoptimises_each_edit_from_the_nominal(quick_run, tmp_path, monkeypatch):
    """gait-reproduce sensitivity --quick on the quick max-speed output: two plantarflexor cases
    (F_max at -2 and +2 SD) re-optimised on edited models, each row what its own solution says; a
    feasible case is verified at half its RK4 step (asked for here: the quick variant skips it)."""
    import argparse

    from gait_envs.io import read_solution
    from gait_envs.studies import sensitivity

    from gait_envs.io import read_json

    nominal, _ = quick_run
    monkeypatch.setattr(max_speed, "QUICK", replace(max_speed.QUICK, verify_timestep=None))
    parser = argparse.ArgumentParser()
    sensitivity.add_arguments(parser)
    args = parser.parse_args(["--study", "plantarflexor", "--nominal", str(nominal)])
    args.out, args.quick, args.video = tmp_path, True, None
    summary = sensitivity.run(args)
    assert summary["baseline_speed"] == read_json(nominal / "summary.json")["speed"]  # as the resume test left it
    assert [c["sd"] for c in summary["cases"]] == [-2, 2]
    for row in summary["cases"]:
        assert row["status"] == "ok", row.get("error")
        for key in ("parameter", "muscles", "perturbation", "speed", "change_percent", "stride_length",
                    "stride_frequency", "contact_time", "feasible", "wall_time"):
            assert key in row, key
        sol = read_solution(tmp_path / "cases" / row["name"] / "solution.npz")
        assert row["speed"] == pytest.approx((sol["qpos"][-1, 0] - sol["qpos"][0, 0]) / sol["t"][-1], rel=1e-9)
        assert row["change_percent"] == pytest.approx(100 * (row["speed"] / summary["baseline_speed"] - 1))
        assert not row["feasible"] or row["max_defect"] <= 1e-6
        record = read_json(tmp_path / "cases" / f"{row['name']}.json")
        verification = record["result"]["verification"]
        assert (verification is not None) == row["feasible"]
        assert row["verified"] == bool(verification and verification["converged"])
        assert row["active_bounds"] == record["result"]["active_bounds"] == \
            sensitivity.recorded_activity(record["params"])["active_bounds"]  # as listed in the case: its own end
        climb, stage = row["climb"], record["result"]["stage"]
        if stage["fslp"] is not None:  # a feasible start: every FSLP iterate is feasible and none loses speed
            assert -stage["objective"] >= climb["start_speed"] - 1e-9
            assert climb["last_gain"] is None or climb["last_gain"] > 0
    assert (tmp_path / "fig5-4_5-6_plantarflexor.png").is_file()
    assert (tmp_path / "summary.md").read_text().count("\n| f_max_") == 2  # the table of the two cases
    # a record made before the cases listed their active bounds gets them from its solution on --resume
    first = tmp_path / "cases" / f"{summary['cases'][0]['name']}.json"
    record = read_json(first)
    listed = record["result"].pop("active_bounds")
    write_json(first, record)
    args.resume = True
    assert sensitivity.run(args)["cases"][0]["active_bounds"] == listed


def test_flight_stage_from_a_run_cut_at_its_swing_landing(tmp_path):
    """``flight_heel_strike``: the flight stage starts from the run cut where its swing foot lands (the
    2.85 m/s jog-chain step of results/max-speed-jog-s25 lands at node 43 of 49), at the run's own speed
    and step time, and its infeasible end backs off in speed; the node is recorded, and a resume that
    would cut elsewhere is refused.  No restoration or IPOPT iterations: what the stage starts from and
    the order of its parts are tested, not its solve."""
    from gait_envs.studies.musculo_step import rephased

    model = max_speed.sprint_model()
    run = read_solution("results/max-speed-jog-s25/speed_2.85.npz")
    run.pop("model")
    settings = replace(max_speed.QUICK, nodes=50, flight_liftoffs=(1.0,), run_iterations=0, flight_heel_strike=True)
    sol, info = max_speed.flight_run(model, run, settings, threads=2, folder=tmp_path)
    cut = rephased(model, run, 43)
    assert info["heel_strike_node"] == 43
    np.testing.assert_allclose(sol["qpos"][0, :3], cut["qpos"][0, :3], atol=1e-3)  # x, hip height, trunk
    # not feasible with no iterations: restored 0.15 m/s slower once (QUICK's back-off), the step time held
    assert [e["speed"] for e in info["backoff"]] == [2.7] and info["speed"] == 2.7 and not info["feasible"]
    assert info["end"] == "backoff" and info["max_defect"] == info["backoff"][0]["max_defect"]
    assert (sol["qpos"][-1, 0] - sol["qpos"][0, 0]) / sol["t"][-1] == pytest.approx(2.7, rel=1e-3)
    assert sol["t"][-1] == pytest.approx(run["t"][-1])
    write_json(tmp_path / "stage.json", info)
    with pytest.raises(ValueError, match="started from the run cut at node 43, this chain cuts it at node 49"):
        max_speed._check_flight_cut(tmp_path, model, run, replace(settings, flight_heel_strike=False), True)
    max_speed._check_flight_cut(tmp_path, model, run, settings, True)  # the same cut: read back


@pytest.mark.parametrize("optimiser", ["fslp", "fsqp"])
def test_fslp_raises_the_speed_of_an_ipopt_end_through_feasible_iterates(model, tmp_path, optimiser):
    """The sprint stage's IPOPT end of results/max-speed-jog-s27-stall (IPOPT stopped where it crept at a
    violation of 1e-3, then projected) is not first-order optimal: the sprint stage with feasible SLP takes
    one LP step from it that, projected back onto the constraints, is faster by about the LP's predicted
    0.010 m/s, and the end meets the constraints and bounds with nothing left to project.  Its first SLQP
    step (fsqp; no BFGS update yet, the Hessian 1e-3 x identity) is almost that LP step, and gains as much."""
    sol = read_solution("results/max-speed-jog-s27-stall/solution.npz")
    from gait_envs.optimizers import solution_substeps

    step_length = float(sol["qpos"][-1, 0] - sol["qpos"][0, 0])
    shooting = MultipleShooting(max_speed.sprint_problem(model, n_nodes=len(sol["t"]), substeps=solution_substeps(sol),
                                                         step_length=step_length,
                                                         final_time_bounds=(0.1, float(sol["t"][-1]))),
                                threads=2)
    start = solution_guess(sol)
    w0 = shooting.check_guess(start)
    speed0 = -max_speed._objective(shooting, w0)
    end, info = max_speed.optimise_stage(shooting, start, settings=max_speed.ChainSettings(), iterations=1,
                                         folder=tmp_path, label="t", optimiser=optimiser)
    shooting.close()
    assert info["end"] == optimiser and info["feasible"] and info["fslp"]["steps"] == 1
    assert info["restoration"]["iterations"] == 0  # the start was feasible already
    assert info["max_defect"] <= max_speed.PROJECTION_TOLERANCE and info["max_violation"] <= max_speed.PROJECTION_TOLERANCE
    gain = info["objective"] * -1 - speed0
    assert 0.008 < gain < 0.012, gain
    assert -info["fslp"]["predicted"] == pytest.approx(gain, rel=0.1)
    assert end["t"][-1] < sol["t"][-1]  # the LP shortened the step too
    with pytest.raises(ValueError, match="optimiser must be one of"):
        max_speed.optimise_stage(shooting, start, settings=max_speed.ChainSettings(), iterations=1, folder=tmp_path,
                                 label="t", optimiser="snopt")


def test_optimiser_wall_time_starts_at_the_feasible_start(tmp_path, monkeypatch):
    """With ``optimiser_wall_time`` FSLP gets that many seconds however long the restoration took; without
    it, what ``max_wall_time`` leaves after the restoration (at least 1 s).  The restoration is a real one
    (the point mass' constant-speed guess is not at rest at its ends), slowed by 0.5 s."""
    import time

    from gait_envs.optimizers.examples import POINT_MASS, line_guess, point_mass_problem

    class Stop(Exception):
        pass

    given = []
    restore = max_speed.restore_then_project

    def slow_restoration(*args, **kwargs):
        time.sleep(0.5)
        return restore(*args, **kwargs)

    def fslp(shooting, w, options, **kwargs):
        given.append(options.max_wall_time)
        assert np.max(np.abs(shooting.defects(w))) <= max_speed.PROJECTION_TOLERANCE  # a feasible start
        raise Stop

    monkeypatch.setattr(max_speed, "restore_then_project", slow_restoration)
    monkeypatch.setattr(max_speed, "fslp", fslp)
    problem = point_mass_problem(mujoco.MjModel.from_xml_string(POINT_MASS), 1.0, 11)
    shooting = MultipleShooting(problem)
    for settings in (max_speed.ChainSettings(max_wall_time=0.4),
                     max_speed.ChainSettings(max_wall_time=0.4, optimiser_wall_time=30.0)):
        with pytest.raises(Stop):
            max_speed.optimise_stage(shooting, line_guess(problem, 1.0, 3.0), settings=settings, iterations=5,
                                     folder=tmp_path, label="t", optimiser="fslp")
    assert given[0] == 1.0  # the restoration spent max_wall_time
    assert 29.0 < given[1] <= 30.0
    with pytest.raises(ValueError, match="optimiser_wall_time"):
        max_speed.ChainSettings(optimiser_wall_time=0.0)


def test_bursts_stop_where_one_gains_no_feasibility(tmp_path, monkeypatch):
    """A burst whose most feasible iterate is no better than its start is not repeated (IPOPT would repeat it
    identically until the budget ran out): bursts that gain go on from their most feasible iterate, the first
    that gains nothing is the last, marked stalled.  IPOPT and the defects are stand-ins here: iterate k
    (w0 shifted by k steps in its first entry) has a max defect of 2^-k."""
    from types import SimpleNamespace

    from gait_envs.optimizers.examples import POINT_MASS, line_guess, point_mass_problem

    class Stop(Exception):
        pass

    problem = point_mass_problem(mujoco.MjModel.from_xml_string(POINT_MASS), 1.0, 11)
    shooting = MultipleShooting(problem)
    guess = line_guess(problem, 1.0, 3.0)
    w0, shift = shooting.check_guess(guess), 1e-3

    def index(w):
        return int(round((w[0] - w0[0]) / shift))

    monkeypatch.setattr(shooting, "defects", lambda w: np.array([0.5 ** index(w)]))
    starts = []

    def solve(shooting_, start, options, out_dir=None):  # two bursts that halve the defect, then one that does not
        k = index(shooting_.check_guess(start))
        starts.append(k)
        w = w0.copy()
        w[0] += min(k + 1, 2) * shift
        return SimpleNamespace(iterations=options.max_iterations, w=w, objective=3.0)

    def end(*args, **kwargs):  # the stage's end, after the bursts: the point of this test
        raise Stop

    monkeypatch.setattr(max_speed, "solve", solve)
    monkeypatch.setattr(max_speed, "restore_then_project", end)
    settings = max_speed.ChainSettings(restoration_iterations=0, burst=10, max_wall_time=60.0)
    with pytest.raises(Stop):
        max_speed.optimise_stage(shooting, guess, settings=settings, iterations=100, folder=tmp_path, label="t")
    assert starts == [0, 1, 2]  # the third burst, from iterate 2, ended at iterate 2: no fourth


def test_sprint_start_names_a_file_it_cannot_start_from(model, tmp_path):
    """--sprint-start takes a musculo_biped solution with the chain's node count; anything else is
    refused before a stage runs, naming the file and what is wrong with it."""
    good = "results/max-speed-jog-s28-fslp-resumed2/solution.npz"
    assert len(max_speed.starting_solution(Path(good), model, 50)["t"]) == 50
    with pytest.raises(ValueError, match="has 50 nodes, this chain has 12"):
        max_speed.starting_solution(Path(good), model, 12)
    with pytest.raises(ValueError, match="no such file"):
        max_speed.starting_solution(tmp_path / "none.npz", model, 50)
    write_solution(tmp_path / "slip.npz", model="slip_biped.xml", t=np.arange(50.0), qpos=np.zeros((50, 7)),
                   qvel=np.zeros((50, 7)), ctrl=np.zeros((49, 4)), timestep=np.full(49, 1e-4))
    with pytest.raises(ValueError, match="slip.npz is not a musculo_biped.xml solution"):
        max_speed.starting_solution(tmp_path / "slip.npz", model, 50)
    with pytest.raises(ValueError, match="sprint_rounds >= 1"):
        max_speed.ChainSettings(sprint_rounds=0)


def test_steps_rederived_from_an_end_keep_rk4_stable_where_the_starts_drifted(model):
    """results/max-speed-jog-s28-fslp-resumed2's end was solved on RK4 steps derived from the run
    (2.85 m/s) it started from: the solve shortened the step and moved the load, so those steps are
    finer than needed (6837 in all) and yet within 0.93 of RK4's limit where the heel strike went,
    past ``RESTEP_RATIO``: a round's ``restep_stop`` ends there.  ``stable_substeps`` of the end itself,
    what each sprint round re-derives, keep every interval within ``STABILITY_SAFETY`` (up to the
    sampling of the stiffness) with about a third fewer steps, and the stop lets it go on."""
    sol = read_solution("results/max-speed-jog-s28-fslp-resumed2/solution.npz")
    from gait_envs.optimizers import solution_substeps

    guess = solution_guess(sol)
    build = partial(max_speed._sprint_factory, model, n_nodes=50, final_time_max=float(sol["t"][-1]),
                    step_length=float(sol["qpos"][-1, 0] - sol["qpos"][0, 0]))
    found = {}
    cases = (("solved", solution_substeps(sol)), ("rederived", max_speed.stable_substeps(model, guess, 50)))
    for name, substeps in cases:
        shooting = MultipleShooting(build(substeps=substeps), threads=1)
        w = shooting.check_guess(guess)
        found[name] = (max_speed.stability_ratio(shooting, w), int(substeps.sum()), max_speed.restep_stop(shooting)(w))
        shooting.close()
    assert found["solved"][0] > 0.9 and found["rederived"][0] < max_speed.STABILITY_SAFETY * 1.1, found
    assert found["rederived"][1] < 0.75 * found["solved"][1], found
    assert found["solved"][2] == f"RK4 steps near their stability limit (ratio {found['solved'][0]:.2f})"
    assert found["rederived"][2] is None


def test_sprint_rounds_go_on_from_each_end_on_its_own_steps(model, tmp_path, monkeypatch):
    """Each round starts from the last one's end on ``stable_substeps`` of that end and writes it in
    round<k>/; a resume reads the feasible rounds back and goes on; a first-order optimal end stops
    the rounds.  The optimiser is replaced by one that shortens the step by 1 % (the bookkeeping is
    tested here, the ascent in test_fslp_raises_the_speed_of_an_ipopt_end_through_feasible_iterates)."""
    sol0 = read_solution("results/max-speed-jog-s28-fslp-resumed2/solution.npz")
    step_length = float(sol0["qpos"][-1, 0] - sol0["qpos"][0, 0])
    build = partial(max_speed._sprint_factory, model, step_length=step_length)
    seen = []

    def optimiser(shooting, guess, *, folder, label, wall_time, resume, ascent, optimal_after=99, **_):
        seen.append((label, folder.name, shooting.problem.interval_substeps.copy(), guess.final_time, wall_time,
                     ascent.radius))
        shorter = Guess(0.99 * guess.final_time, guess.states, guess.controls)
        info = {"objective": -1.0 - len(seen), "status": "wall time", "iterations": 2, "feasible": True,
                "ipopt_converged": False, "fslp": {"first_order_optimal": len(seen) >= optimal_after,
                                                   "radius": 0.004 if len(seen) > 1 else 1e-7},
                **max_speed.step_record(shooting, shorter), "wall_time": 10.0}
        return solution_arrays(shooting, shooting.scale(shooting.pack(shorter.final_time, shorter.states,
                                                                       shorter.controls))), info

    monkeypatch.setattr(max_speed, "optimise_stage", optimiser)
    settings = max_speed.ChainSettings(sprint_rounds=2, max_wall_time=300.0)
    guess = solution_guess(sol0)
    kwargs = dict(settings=settings, folder=tmp_path, threads=1, final_time_max=float(sol0["t"][-1]),
                  first_wall_time=250.0)
    sol, info = max_speed.sprint_rounds(model, guess, build, **kwargs)
    assert [s[:2] for s in seen] == [("sprint round 1", "round1"), ("sprint round 2", "round2")]
    assert [s[4] for s in seen] == [250.0, 300.0]
    # each round's first LP at FSLP's first radius, whatever the last one ended with (1e-7, then 0.004)
    assert [s[5] for s in seen] == [max_speed.FSLP.radius, max_speed.FSLP.radius]
    assert seen[1][3] == pytest.approx(0.99 * guess.final_time)  # round 2 starts at round 1's end ...
    np.testing.assert_array_equal(seen[1][2], max_speed.stable_substeps(model, solution_guess(
        read_solution(tmp_path / "round1" / "solution.npz")), 50))  # ... on steps derived from it
    assert not np.array_equal(seen[0][2], seen[1][2])  # (the 1 % shorter step takes fewer)
    assert info["iterations"] == 4 and [r["round"] for r in info["rounds"]] == [1, 2]
    assert info["rounds"][1]["substeps"] == int(seen[1][2].sum())
    assert [(r["objective"], r["speed"]) for r in info["rounds"]] == [(-2.0, 2.0), (-3.0, 3.0)]  # eq. 5.14's
    assert sol["t"][-1] == pytest.approx(0.99 ** 2 * guess.final_time)

    seen.clear()  # three rounds asked on resume: two are read back, the third runs from the second's end
    sol3, info3 = max_speed.sprint_rounds(model, guess, build, resume=True,
                                          **kwargs | {"settings": replace(settings, sprint_rounds=3)})
    assert [s[1] for s in seen] == ["round3"] and seen[0][3] == pytest.approx(sol["t"][-1])
    assert seen[0][5] == max_speed.FSLP.radius  # not round 2's 0.004
    assert len(info3["rounds"]) == 3
    seen.clear()  # all three read back: the stage writes their end as it writes a computed one
    sol3_again, _ = max_speed.sprint_rounds(model, guess, build, resume=True,
                                            **kwargs | {"settings": replace(settings, sprint_rounds=3)})
    assert not seen and set(sol3_again) == set(sol3)
    np.testing.assert_array_equal(sol3_again["qpos"], sol3["qpos"])
    write_solution(tmp_path / "stage.npz", model=MUSCULO_BIPED, **sol3_again)

    seen.clear()  # an end that is first-order optimal ends the rounds
    monkeypatch.setattr(max_speed, "optimise_stage", partial(optimiser, optimal_after=1))
    _, info1 = max_speed.sprint_rounds(model, guess, build, **kwargs | {"folder": tmp_path / "again"})
    assert len(seen) == 1 and len(info1["rounds"]) == 1


def test_fsqp_sprint_rounds_carry_the_quasi_newton_hessian(model, tmp_path, monkeypatch):
    """With fsqp each round's Hessian starts from the last round's FSLP checkpoint: its blocks, scale and
    multipliers, not the previous iterate's Jacobians (the next round's RK4 steps are re-derived).  The
    first round starts afresh, or from ``hessian_start`` (a sensitivity case from its nominal's); every round's
    FSLP at its first radius.  The optimiser is replaced by one that writes such a checkpoint."""
    from gait_envs.io import write_npz
    from gait_envs.optimizers.fslp import CHECKPOINT as FSLP_CHECKPOINT

    sol0 = read_solution("results/max-speed-jog-s28-fslp-resumed2/solution.npz")
    build = partial(max_speed._sprint_factory, model, step_length=float(sol0["qpos"][-1, 0] - sol0["qpos"][0, 0]))
    received = []

    def optimiser(shooting, guess, *, folder, ascent, hessian_start=None, **_):
        received.append(hessian_start)
        assert ascent.radius == max_speed.FSLP.radius  # not the last round's 0.004
        write_npz(folder / FSLP_CHECKPOINT, w=np.zeros(1), hessian_blocks=np.full((2, 3, 3), len(received)),
                  hessian_scale=np.array(0.5), hessian_multipliers=np.ones(4), hessian_previous_w=np.zeros(1))
        info = {"objective": -1.0, "status": "wall time", "iterations": 1, "feasible": True, "ipopt_converged": False,
                "fslp": {"first_order_optimal": False, "radius": 0.004}, **max_speed.step_record(shooting, guess),
                "wall_time": 1.0}
        return solution_arrays(shooting, shooting.scale(shooting.pack(guess.final_time, guess.states,
                                                                       guess.controls))), info

    monkeypatch.setattr(max_speed, "optimise_stage", optimiser)
    settings = max_speed.ChainSettings(sprint_rounds=3, sprint_optimiser="fsqp")
    max_speed.sprint_rounds(model, solution_guess(sol0), build, settings=settings, folder=tmp_path, threads=1,
                            final_time_max=float(sol0["t"][-1]), first_wall_time=10.0)
    assert received[0] is None
    assert [float(h["hessian_blocks"].flat[0]) for h in received[1:]] == [1.0, 2.0]  # the last round's
    assert all(set(h) == {"hessian_blocks", "hessian_scale", "hessian_multipliers"} for h in received[1:])
    received.clear()
    start = {"hessian_blocks": np.ones((2, 3, 3)), "hessian_scale": np.array(0.5), "hessian_multipliers": np.ones(4)}
    max_speed.sprint_rounds(model, solution_guess(sol0), build, settings=replace(settings, sprint_rounds=1),
                            folder=tmp_path / "case", threads=1, final_time_max=float(sol0["t"][-1]),
                            first_wall_time=10.0, hessian_start=start)
    assert received == [start]


def test_sprint_checkpoint_is_the_last_rounds(tmp_path):
    """``sprint_checkpoint`` finds a max-speed output's last round's FSLP checkpoint (whose Hessian a sensitivity
    case can start from), and None where the checkpoints were not kept."""
    from gait_envs.io import write_npz
    from gait_envs.optimizers.fslp import CHECKPOINT as FSLP_CHECKPOINT

    assert max_speed.sprint_checkpoint(tmp_path) is None
    for k in (1, 2, 10):  # round10 is the last, not round2 (sorted as numbers)
        (tmp_path / "sprint" / f"round{k}").mkdir(parents=True)
        write_npz(tmp_path / "sprint" / f"round{k}" / FSLP_CHECKPOINT, w=np.zeros(1))
    assert max_speed.sprint_checkpoint(tmp_path) == tmp_path / "sprint" / "round10" / FSLP_CHECKPOINT
    (tmp_path / "sprint" / "round10" / FSLP_CHECKPOINT).unlink()  # the last round's state is gone: none, not round 2's
    assert max_speed.sprint_checkpoint(tmp_path) is None
