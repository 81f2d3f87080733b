"""The time-optimal sprint study (thesis Ch. 3): problem construction and its quick variant."""
from __future__ import annotations

import argparse

import casadi as ca
import mujoco
import numpy as np
import pytest

from gait_envs.io import read_solution

from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.studies import sprint20m
from gait_envs.optimizers import MultipleShooting, substeps_for


def test_trunk_com_expression_matches_mujoco(slip_model, rng):
    """The boundary-condition expression x - z_t sin(theta_t) is MuJoCo's trunk COM x."""
    data = mujoco.MjData(slip_model)
    com = sprint20m.trunk_com_x(slip_model)
    s = ca.MX.sym("s", slip_model.nq + slip_model.nv)
    f = ca.Function("com", [s], [com(s)])
    for _ in range(5):
        data.qpos[:] = rng.uniform(-1.0, 1.0, slip_model.nq)
        mujoco.mj_kinematics(slip_model, data)
        value = float(f(np.concatenate([data.qpos, data.qvel])))
        assert value == pytest.approx(data.xipos[slip_model.body("trunk").id][0], abs=1e-12)


def test_sprint_problem_bounds_follow_appendix_a(slip_model):
    p = sprint20m.sprint_problem(slip_model, n_nodes=5, distance=20.0, substeps=2, final_time_max=8.0)
    shooting = MultipleShooting(p)
    lo, hi = shooting.unpack(shooting.lower), shooting.unpack(shooting.upper)
    ix, iy, il = (p.layout.state(n) for n in ("qpos.x", "qpos.y", "qpos.l_R"))
    assert (lo[1][2, ix], hi[1][2, ix]) == (-0.5, 21.0)
    assert (lo[1][2, iy], hi[1][2, iy]) == (0.7, 1.3)
    assert (lo[1][0, il], hi[1][0, il]) == (1.0, 1.0)  # initial leg length fixed
    nq = slip_model.nq
    assert np.all(lo[1][0, nq:] == 0) and np.all(hi[1][0, nq:] == 0)  # starts at rest
    np.testing.assert_array_equal(hi[2][0], [140, 140, 400, 400])
    w = shooting.scaled_lower, shooting.scaled_upper
    assert np.all(w[0][1:] >= -0.5) and np.all(w[1][1:] <= 0.5) and (w[0][0], w[1][0]) == (0.0, 1.0)
    with pytest.raises(ValueError, match="distance"):
        sprint20m.sprint_problem(slip_model, n_nodes=5, distance=-1.0, substeps=2, final_time_max=8.0)


def test_jog_guess_is_the_jog_at_its_own_nodes():
    """At 40 Hz the guess is the jog's 25 ms nodes and controls, so it has no defect at the
    MJCF's 0.25 ms RK4 (100 substeps per interval)."""
    from gait_envs.controllers.jog import run_jog

    jog = run_jog(distance=0.5)
    guess = sprint20m.jog_guess(jog, 40.0)
    model = load_model(SLIP_BIPED)
    n = len(guess.states)
    assert n == len(jog.t)
    substeps = substeps_for(guess.final_time, n, model.opt.timestep)
    assert substeps == 100
    p = sprint20m.sprint_problem(model, n_nodes=n, distance=0.5, substeps=substeps, final_time_max=guess.final_time)
    shooting = MultipleShooting(p)
    assert np.max(np.abs(shooting.defects(shooting.check_guess(guess)))) < 1e-9
    with pytest.raises(ValueError, match="nodes_per_second"):
        sprint20m.jog_guess(jog, 0.0)


def test_quick_sprint_beats_the_jog(tmp_path):
    """Quick variant (1 m from rest, 40 Hz nodes, two stages of 15 IPOPT iterations, each
    projected onto the constraints): feasible to 1e-6 in the optimiser's rollouts and in a
    plain mj_step replay, and under 60 % of the PD jog's time."""
    parser = argparse.ArgumentParser()
    sprint20m.add_arguments(parser)
    args = parser.parse_args(["--threads", "2"])
    args.out, args.quick, args.video = tmp_path, True, None
    summary = sprint20m.run(args)
    assert summary["max_continuity_violation"] <= 1e-6
    assert summary["max_continuity_violation_mj_step"] <= 1e-6
    assert summary["stages"][0]["projected"]  # the first IPOPT burst already projects onto the constraints
    # The optimum is feasible for RK4 at 0.05 ms too (t_f held), and its replay there agrees.
    assert summary["verified"]["converged"] and summary["verified"]["timestep"] <= 5e-5 + 1e-12
    fine = read_solution(tmp_path / "solution_verified.npz")
    assert fine["t"][-1] == pytest.approx(summary["finish_time"])
    assert np.max(sprint20m.replay_defects(load_model(SLIP_BIPED), fine)) <= 1e-6
    assert summary["finish_time"] <= 0.6 * summary["jog_finish_time"]
    assert summary["feasible"] and summary["thesis"] is None  # the thesis' values are for its 20 m race
    # No loopholes: the floor never pulls, friction stays in the cone, the start stands at rest on
    # 0.9-1.1 body weights with no foot deeper than one foot carrying the whole body.
    audit = summary["audit"]
    assert audit["min_vertical_grf_n"] > -1e-3 and audit["max_friction_cone_excess_n"] < 1e-3
    assert audit["impulse_beyond_friction_cone_bw_s"] < 1e-6
    assert audit["start_max_speed"] == 0.0 and 0.9 - 1e-6 <= audit["start_vertical_grf_bw"] <= 1.1 + 1e-6
    assert audit["start_max_penetration_m"] <= sprint20m.static_depth(load_model(SLIP_BIPED), 11.98 * 9.81) + 1e-7
    assert summary["n_variables"] == 1 + summary["n_nodes"] * 14 + (summary["n_nodes"] - 1) * 4
    # active limits are listed: the load constraint is reported when the start sits on it
    at_light_start = abs(audit["start_vertical_grf_bw"] - 0.9) < 1e-6
    assert at_light_start == any("total vertical GRF" in c and "lower" in c for c in summary["active_constraints"])
    assert summary["steps_table"] and all(r["contact_time"] > 0 for r in summary["steps_table"])
    timesteps = np.load(tmp_path / "solution.npz")["timestep"]
    assert np.all(timesteps <= load_model(SLIP_BIPED).opt.timestep + 1e-12)  # RK4 never above the MJCF's 0.25 ms
    assert (tmp_path / "solution.npz").is_file() and (tmp_path / "fig3-3_hip_velocity.png").is_file()
    # --resume with the budget spent re-solves nothing; the multi-start (thesis §3.4) re-optimises
    # the perturbed optimum, and a restart that projects is feasible.
    again = parser.parse_args(["--threads", "2", "--resume", "--multistart", "1", "--multistart-iterations", "10"])
    again.out, again.quick, again.video = tmp_path, True, None
    resumed = sprint20m.run(again)
    assert resumed["stages"] == summary["stages"] and resumed["finish_time"] == pytest.approx(summary["finish_time"])
    summary = resumed
    (start,) = summary["multistart"]
    assert summary["multistart_spread"]["starts"] == 1
    assert summary["multistart_spread"]["projected"] == (start["finish_time"] is not None)
    if start["finish_time"] is not None:
        assert start["max_defect"] <= 1e-6 and start["finish_time"] < summary["jog_finish_time"]
    bad = parser.parse_args(["--noise", "-1"])
    bad.out, bad.quick, bad.video = tmp_path, True, None
    with pytest.raises(ValueError, match="noise"):
        sprint20m.run(bad)


def test_standing_start_expressions_match_mujoco(slip_model, rng):
    """The start constraints' foot height and resting GRF are MuJoCo's site height and the
    native contact law's vertical force at zero velocity."""
    from gait_envs.models.slip import SlipBiped

    data = mujoco.MjData(slip_model)
    biped = SlipBiped(slip_model, data)
    s = ca.MX.sym("s", slip_model.nq + slip_model.nv)
    for side in ("R", "L"):
        height = ca.Function("h", [s], [sprint20m.foot_height(slip_model, side)(s)])
        delta, grf = sprint20m.resting_grf(slip_model, side)
        pen = ca.Function("d", [s], [delta(s), grf(s)])
        for _ in range(20):
            data.qpos[:] = slip_model.qpos0
            for name, (lo, hi) in {"y": (0.95, 1.02), f"l_{side}": (0.95, 1.05), f"theta_{side}": (-0.3, 0.3)}.items():
                data.qpos[slip_model.joint(name).qposadr[0]] = rng.uniform(lo, hi)
            data.qvel[:] = 0
            mujoco.mj_forward(slip_model, data)
            state = np.concatenate([data.qpos, data.qvel])
            assert float(height(state)) == pytest.approx(biped.foot_position(side)[1], abs=1e-12)
            d, f = (float(v) for v in pen(state))
            assert d == pytest.approx(biped.penetration(side), rel=1e-10, abs=1e-15)
            assert f == pytest.approx(biped.contact_force(side)[1], rel=1e-10, abs=1e-12)


def test_standing_start_is_a_constraint(slip_model):
    """A start with a foot buried 40 mm (the first wave's optimum) violates the problem's
    start constraints; the jog's standing start satisfies them."""
    from gait_envs.controllers.jog import run_jog

    jog = run_jog(distance=0.5)
    guess = sprint20m.jog_guess(jog, 40.0)
    n = len(guess.states)
    p = sprint20m.sprint_problem(slip_model, n_nodes=n, distance=0.5, substeps=100, final_time_max=guess.final_time)
    start = [c for c in p.node_constraints if c.name.startswith("standing start")]
    assert len(start) == 2
    s0 = guess.states[0]
    weight = 11.98 * 9.81
    load = float(start[0].fun(ca.DM(s0)))
    assert 0.9 * weight <= load <= 1.1 * weight
    assert np.all(np.asarray(start[1].fun(ca.DM(s0))).ravel() <= start[1].upper)
    assert sprint20m.static_depth(slip_model, weight) == pytest.approx((weight / 5e7) ** (1 / 3), rel=1e-4)
    buried = s0.copy()
    buried[p.layout.state("qpos.y")] -= 0.03  # feet 40 mm deep
    assert float(start[0].fun(ca.DM(buried))) > 10 * weight
    assert np.any(np.asarray(start[1].fun(ca.DM(buried))).ravel() > start[1].upper)


def test_warm_start_is_cut_at_the_finish(slip_model, tmp_path):
    """A 20 m solution warm-starts a shorter race: its nodes up to the first one past the line."""
    from gait_envs.controllers.jog import run_jog
    from gait_envs.gait import trunk_com_x
    from gait_envs.io import write_solution

    jog = run_jog(distance=2.0)
    write_solution(tmp_path / "solution.npz", **jog.solution())
    guess = sprint20m.warm_start_guess(slip_model, tmp_path / "solution.npz", 1.0)
    com = trunk_com_x(slip_model, guess.states[:, :slip_model.nq])
    assert com[-1] >= 1.0 > com[-2]
    assert guess.controls.shape == (len(guess.states) - 1, 4)
    assert guess.final_time == pytest.approx(jog.t[len(guess.states) - 1])
    with pytest.raises(ValueError, match="already past"):
        sprint20m.warm_start_guess(slip_model, tmp_path / "solution.npz", -1.0)


def test_variant_rows_flag_a_stronger_model_that_is_slower():
    row = sprint20m._variant_row({"finish_time": 2.9, "feasible": True, "verified": {"converged": True},
                                  "converged": False}, 1.1, 20.0, 2.65, base_time=2.8)
    assert row["not_slower_than_base"] is False and row["error_percent"] == pytest.approx(100 * 0.25 / 2.65)
    weaker = sprint20m._variant_row({"finish_time": 3.0, "feasible": True, "verified": None, "converged": False},
                                    0.9, 20.0, 2.93, base_time=2.8)
    assert weaker["not_slower_than_base"] is None and not weaker["verified"]
