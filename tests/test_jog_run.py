"""The max-speed chain's jog stage (studies.jog_run): residual motors, the static optimisation's
muscle physics, the jog's step mapped onto the musculoskeletal legs, and the stage's pipeline."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gait_envs import muscle as hill
from gait_envs.io import read_json, read_solution, write_json, write_solution
from gait_envs.models import MUSCULO_BIPED, load_model_with_residuals
from gait_envs.models.musculo import JOINTS, LEG_JOINTS, SIDES, equilibrium_act, standing_state
from gait_envs.studies import jog_run, max_speed
from gait_envs.studies.musculo_step import LEG_ANGLES


@pytest.fixture(scope="module")
def step():
    return jog_run.jog_step()


@pytest.fixture(scope="module")
def model():
    return max_speed.sprint_model()


def test_residual_motors_push_their_joint_by_gear_x_control_and_nothing_at_zero(model):
    gears = np.arange(1.0, 10.0) * 100.0
    residual = jog_run.residual_model(gears)
    assert residual.nu == model.nu + 9
    np.testing.assert_array_equal(jog_run.residual_columns(residual), np.arange(model.nu, model.nu + 9))
    qpos, qvel, act = standing_state(model, activation=0.2)
    datas = [mujoco.MjData(m) for m in (model, residual)]
    for d in datas:
        d.qpos[:], d.qvel[:], d.act[:] = qpos, qvel, act
        d.ctrl[:model.nu] = 0.3
    mujoco.mj_forward(model, datas[0])
    mujoco.mj_forward(residual, datas[1])
    np.testing.assert_allclose(datas[1].qacc, datas[0].qacc, rtol=1e-12, atol=1e-9)  # residual controls at 0
    datas[1].ctrl[model.nu:] = 0.5
    before = datas[1].qfrc_actuator.copy()
    mujoco.mj_forward(residual, datas[1])
    for j, name in enumerate(JOINTS):
        dof = residual.joint(name).dofadr[0]
        assert datas[1].qfrc_actuator[dof] - before[dof] == pytest.approx(0.5 * gears[j], rel=1e-12)
    with pytest.raises(ValueError, match="no joint 'elbow'"):
        load_model_with_residuals(MUSCULO_BIPED, {"elbow": 1.0})
    with pytest.raises(ValueError, match="residual gear of 'x' must be a positive number, got -1.0"):
        load_model_with_residuals(MUSCULO_BIPED, {"x": -1.0})


def test_moment_arms_give_the_muscles_generalised_forces(model):
    data = mujoco.MjData(model)
    q = model.qpos0.copy()
    q[model.joint("y").qposadr[0]] += 0.3  # in the air: no contact
    for name, angle in (("hip_R", 0.4), ("knee_R", -0.7), ("ankle_R", 0.2), ("hip_L", -0.2), ("knee_L", -0.3)):
        q[model.joint(name).qposadr[0]] = angle
    data.qpos[:] = q
    data.act[:] = equilibrium_act(model, q, 0.4)
    mujoco.mj_forward(model, data)
    p = hill.parameters(model)
    tendon = hill.state(model, data, p)[:, 0]
    arms = jog_run.moment_arms(model, mujoco.MjData(model), p, q)
    np.testing.assert_allclose(arms.T @ tendon, data.qfrc_actuator, atol=1e-5 * np.abs(data.qfrc_actuator).max())


def test_static_optimisation_carries_a_swinging_legs_moments_with_consistent_muscle_states(model):
    # legs swinging in the air: small moments, within every muscle's capacity
    t = np.linspace(0.0, 0.4, 21)
    qpos = np.tile(model.qpos0, (len(t), 1))
    qpos[:, model.joint("y").qposadr[0]] += 0.3
    for name, amplitude in (("hip_R", 0.3), ("knee_R", -0.4), ("hip_L", -0.2), ("ankle_L", 0.15)):
        qpos[:, model.joint(name).qposadr[0]] = amplitude * np.sin(np.pi * t / t[-1]) ** 2
    so = jog_run.static_optimisation(model, t, qpos)
    p = hill.parameters(model)
    legs = [model.joint(f"{j}_{s}").dofadr[0] for s in SIDES for j in LEG_JOINTS]
    weight = mujoco.mj_getTotalmass(model) * 9.81
    assert np.abs(so.residual[:, legs]).max() < 0.5  # N m: the muscles carry the legs' moments
    # in the air the root carries the body: m (g + the centre of mass's acceleration), x and z
    data = mujoco.MjData(model)
    com = np.zeros((len(t), 2))
    for i in range(len(t)):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        com[i] = data.subtree_com[0][[0, 2]]
    mass = weight / 9.81
    expected = mass * (np.gradient(np.gradient(com, t, axis=0), t, axis=0) + [0.0, 9.81])
    np.testing.assert_allclose(so.residual[2:-2, :2], expected[2:-2], atol=0.02 * weight)
    assert np.all(so.tendon_force >= jog_run.FORCE_FLOOR * p.f_max * (1 - 1e-9))
    assert np.all(so.tendon_force <= p.f_max * (1 + 1e-9))
    # each fibre's length gives back its tendon force (the series element, eq. 5.1), and where the activation
    # is not clipped the fibre velocity the Hill model gives at that state is the motion's (its lengths differenced)
    data = mujoco.MjData(model)
    adr = model.actuator_actadr[p.actuator]
    fibre, velocity = so.act[:, adr], np.gradient(so.act[:, adr], t, axis=0)
    free = (so.needed_activation > p.a_min) & (so.needed_activation < 1.0)
    assert free.mean() > 0.5
    for i in range(len(t)):
        data.qpos[:] = qpos[i]
        mujoco.mj_fwdPosition(model, data)
        state = hill.muscle_state(p.gain, p.bias, hill.musculotendon_length(model, data, p), fibre[i], so.act[i, adr + 1])
        np.testing.assert_allclose(state[:, 0], so.tendon_force[i], rtol=1e-9)
        np.testing.assert_allclose(state[free[i], 2], velocity[i, free[i]], rtol=1e-6, atol=1e-9)
    # the excitations move the activations from node to node (He et al.'s dynamics at the interval's start)
    a = so.act[:, model.actuator_actadr[p.actuator] + 1]
    rate = hill.activation_rate(np.stack([p.t_act, p.t_deact, p.a_min], axis=-1), so.excitation, a[:-1])
    inside = (so.excitation > p.a_min) & (so.excitation < 1.0)
    np.testing.assert_allclose((rate * np.diff(t)[:, None])[inside], np.diff(a, axis=0)[inside], atol=1e-9)


def test_jog_step_is_one_right_to_left_step_of_a_run(step):
    assert 0.3 < step.t[-1] < 0.6 and 3.0 < step.speed < 4.5  # results/jog: 3.8 m/s near the finish
    assert step.loaded[0, 0] and not step.loaded[0, 1] and step.loaded[-1, 1]
    flight = ~step.loaded.any(axis=1)
    assert flight.mean() > 0.2  # a run: both feet off the floor for part of the step


def test_scaled_step_runs_at_the_wanted_speed_with_its_flight_still_ballistic(step):
    """``JogStep.scaled`` to the 3.15 m/s run: its speed and step time, the hip falling at g in flight as the
    jog's does (the vertical excursions scale with the square of the time), the loading and lean kept."""
    run_time = 0.5 / max_speed.RUN_STRIDE_FREQUENCY
    run = step.scaled(max_speed.RUN_SPEED, run_time)
    assert run.t[-1] == pytest.approx(run_time) and run.speed == pytest.approx(max_speed.RUN_SPEED)
    flight = ~step.loaded.any(axis=1)
    inner = np.flatnonzero(flight)[5:-5]
    for s in (step, run):
        fall = np.gradient(np.gradient(s.hip[:, 1], s.t), s.t)[inner]
        assert np.median(fall) == pytest.approx(-9.81, rel=0.05)  # ballistic (the SLIP's legs weigh little)
    assert np.ptp(run.hip[:, 1]) == pytest.approx(np.ptp(step.hip[:, 1]) * (run_time / step.t[-1]) ** 2)
    np.testing.assert_array_equal(run.loaded, step.loaded)
    for bad in ((float("nan"), run_time), (3.0, 0.0)):
        with pytest.raises(ValueError, match="speed > 0 and step_time > 0"):
            step.scaled(*bad)


def test_mapped_motion_keeps_loaded_feet_put_in_the_floor_and_swing_feet_clear(model, step):
    n = 50
    t, qpos = jog_run.mapped_motion(model, step, n)
    assert qpos[0, 0] == 0.0 and qpos[-1, 0] / t[-1] == pytest.approx(step.speed, rel=0.02)
    for k, side in enumerate(SIDES):
        for j in LEG_JOINTS:
            angle = qpos[:, model.joint(f"{j}_{side}").qposadr[0]]
            assert LEG_ANGLES[j][0] - 0.02 <= angle.min() and angle.max() <= LEG_ANGLES[j][1] + 0.02
    data = mujoco.MjData(model)
    ball = {s: model.site(f"contact_{s}10").id for s in SIDES}
    ankle = model.body("foot_R").id
    heights, ankle_x = np.zeros((n, 2)), np.zeros(n)
    for i in range(n):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        ankle_x[i] = data.xpos[ankle][0]
        for k, s in enumerate(SIDES):
            heights[i, k] = data.site_xpos[ball[s]][2]
    nearest = np.searchsorted(step.t, t).clip(0, len(step.t) - 1)
    stance = step.loaded[nearest, 0]
    loaded = np.flatnonzero(stance)
    middle = loaded[len(loaded) // 4:3 * len(loaded) // 4]  # the central half of the right foot's stance
    assert heights[loaded[2:-2], 0].max() < 0.0  # in the floor, carrying the body
    # the ankle stays put (the ball moves as the foot pitches; at touchdown the leg falls short of the SLIP's
    # foot by up to 4 cm, which the residual motors carry)
    assert np.ptp(ankle_x[middle]) < 0.005
    swing = ~step.loaded[nearest, 1]
    assert heights[swing, 1].min() > -0.005  # the left foot clear of the floor while the SLIP's is up


def test_jog_stage_writes_its_homotopy_and_resumes_it(model, tmp_path):
    """Two homotopy steps, the second at half the range, the root's motors removed, and at the run's speed
    and step time: the ranges bound the motors, the step is stretched to the run (t_f, x_n / t_f), both
    ends kept and read back on resume (also from a log written before root ranges), and another or a
    malformed schedule refused."""
    schedule = ((1.0, 0.0), (0.5, 1.0, 0.0))
    sol, info = jog_run.jog_stage(model, n_nodes=12, threads=1, folder=tmp_path, iterations=0, backoff_steps=0, schedule=schedule)
    assert sol["qpos"].shape == (12, model.nq) and sol["ctrl"].shape == (11, model.nu)
    first_step, second = info["homotopy"]
    assert [(e["range"], e["share"], e["root_range"]) for e in info["homotopy"]] == [(1.0, 0.0, 1.0), (0.5, 1.0, 0.0)]
    assert first_step["speed"] == pytest.approx(info["jog_speed"]) and info["jog_speed"] > 3.5
    run_time = 0.5 / max_speed.RUN_STRIDE_FREQUENCY
    assert second["speed"] == pytest.approx(max_speed.RUN_SPEED) and second["step_time"] == pytest.approx(run_time)
    assert sol["t"][-1] == pytest.approx(run_time)  # t_f is fixed by the run's stride frequency
    assert (sol["qpos"][-1, 0] - sol["qpos"][0, 0]) / sol["t"][-1] == pytest.approx(max_speed.RUN_SPEED, rel=1e-6)
    assert all(p <= 0.5 * g * (1 + 1e-9) for p, g in zip(second["residual_peak"], info["gears"]))
    assert second["residual_peak"][:3] == [0.0, 0.0, 0.0] and min(first_step["residual_peak"][:3]) > 0.0
    assert read_json(tmp_path / "homotopy.json")["homotopy"] == info["homotopy"]
    last, first = np.load(tmp_path / "homotopy.npz"), np.load(jog_run.homotopy_step(tmp_path, 1))
    np.testing.assert_array_equal(np.load(jog_run.homotopy_step(tmp_path, 2))["states"], last["states"])
    assert np.abs(first["controls"][:, 16:]).max() > 0.5 and np.abs(last["controls"][:, 16:]).max() <= 0.5
    again, info2 = jog_run.jog_stage(model, n_nodes=12, threads=1, folder=tmp_path, iterations=0, backoff_steps=0,
                                     schedule=schedule, resume=True)
    assert info2["homotopy"] == info["homotopy"]  # both steps read back, none re-made
    np.testing.assert_allclose(again["qpos"], sol["qpos"])
    # another second step: the first step's kept end is where it goes on, the second re-made
    other = ((1.0, 0.0), (0.4, 1.0))
    _, info3 = jog_run.jog_stage(model, n_nodes=12, threads=1, folder=tmp_path, iterations=0, backoff_steps=0, schedule=other,
                                 resume=True)
    assert info3["homotopy"][0] == info["homotopy"][0]
    assert (info3["homotopy"][1]["range"], info3["homotopy"][1]["share"]) == (0.4, 1.0)
    assert [(e["range"], e["share"]) for e in read_json(tmp_path / "homotopy.json")["homotopy"]] == list(other)
    with pytest.raises(ValueError, match="this stage asks for \\[\\(0.5, 0.0, 0.5\\)\\]: use another folder"):
        jog_run.jog_stage(model, n_nodes=12, threads=1, folder=tmp_path, iterations=0, backoff_steps=0, schedule=((0.5, 0.0),),
                          resume=True)
    old = read_json(tmp_path / "homotopy.json")  # session 22's logs: no root range, the root's motors with the joints'
    for entry in old["homotopy"]:
        del entry["root_range"]
    write_json(tmp_path / "homotopy.json", old)
    _, info_old = jog_run.jog_stage(model, n_nodes=12, threads=1, folder=tmp_path, iterations=0, backoff_steps=0,
                                    schedule=other, resume=True)
    assert len(info_old["homotopy"]) == 2 and "root_range" not in info_old["homotopy"][1]  # both read back


def test_run_mapping_starts_the_homotopy_at_the_run(model, tmp_path):
    """``mapping="run"``: every step at the run's speed and step time within Appendix B's bounds, the mapping
    recorded, and a resume with the other mapping refused."""
    schedule = ((1.0, 1.0), (0.5, 1.0, 0.0))
    sol, info = jog_run.jog_stage(model, n_nodes=12, threads=1, folder=tmp_path, iterations=0, backoff_steps=0, schedule=schedule,
                                  mapping="run")
    run_time = 0.5 / max_speed.RUN_STRIDE_FREQUENCY
    assert info["mapping"] == "run" and read_json(tmp_path / "homotopy.json")["mapping"] == "run"
    assert info["jog_speed"] == pytest.approx(max_speed.RUN_SPEED) and info["jog_step_time"] == pytest.approx(run_time)
    for entry in info["homotopy"]:
        assert entry["speed"] == pytest.approx(max_speed.RUN_SPEED) and entry["step_time"] == pytest.approx(run_time)
    problem = max_speed.run_problem(model, n_nodes=12, substeps=1)
    qpos = problem.state_lower[..., :model.nq], problem.state_upper[..., :model.nq]
    assert np.all(sol["qpos"] >= qpos[0] - 1e-9) and np.all(sol["qpos"] <= qpos[1] + 1e-9)  # Appendix B's
    assert jog_run.checked_schedule(jog_run.SCHEDULES["run"])[0] == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="homotopy of the 'run' mapping, this stage asks for 'slip'"):
        jog_run.jog_stage(model, n_nodes=12, threads=1, folder=tmp_path, iterations=0, backoff_steps=0, schedule=schedule,
                          resume=True)
    with pytest.raises(ValueError, match="mapping must be one of"):
        jog_run.jog_stage(model, n_nodes=12, threads=1, folder=tmp_path, mapping="walk")
    with pytest.raises(ValueError, match="jog_mapping must be one of"):
        max_speed.ChainSettings(jog_mapping="run")  # the walk's chain has no jog stage


def test_an_infeasible_motor_free_end_backs_off_in_speed_and_resumes(model, tmp_path):
    """With no restoration iterations the motor-free end is not feasible: it is restored 0.15 m/s slower
    twice, the step time held and x_n / t_f at each speed, every end kept; a resume reads them back
    (none re-made), one asking for more back-offs goes on from the last, another step is refused, and
    a stage.json written before back-offs gives the motor-free end."""
    schedule = ((1.0, 1.0), (0.5, 1.0, 0.0))
    kwargs = dict(n_nodes=12, threads=1, folder=tmp_path, iterations=0, schedule=schedule, mapping="run")
    sol, info = jog_run.jog_stage(model, **kwargs, backoff=0.15, backoff_steps=2)
    run_time = 0.5 / max_speed.RUN_STRIDE_FREQUENCY
    assert not info["motor_free"]["feasible"] and info["motor_free"]["speed"] == pytest.approx(max_speed.RUN_SPEED)
    assert [e["speed"] for e in info["backoff"]] == [3.0, 2.85] and info["speed"] == 2.85 and info["run_speed"] == 3.15
    assert all(e["step_time"] == pytest.approx(run_time) for e in info["backoff"])
    assert info["feasible"] == info["backoff"][-1]["feasible"] and info["max_defect"] == info["backoff"][-1]["max_defect"]
    assert sol["t"][-1] == pytest.approx(run_time)
    assert (sol["qpos"][-1, 0] - sol["qpos"][0, 0]) / sol["t"][-1] == pytest.approx(2.85, rel=1e-6)
    for v in (None, 3.0, 2.85):
        assert jog_run.backoff_file(tmp_path, v).is_file()
    np.testing.assert_array_equal(read_solution(jog_run.backoff_file(tmp_path, 2.85))["qpos"], sol["qpos"])
    before = jog_run.backoff_file(tmp_path, 2.85).stat().st_mtime_ns
    again, info2 = jog_run.jog_stage(model, **kwargs, backoff=0.15, backoff_steps=2, resume=True)
    assert info2["backoff"] == info["backoff"] and jog_run.backoff_file(tmp_path, 2.85).stat().st_mtime_ns == before
    np.testing.assert_array_equal(again["qpos"], sol["qpos"])
    _, info3 = jog_run.jog_stage(model, **kwargs, backoff=0.15, backoff_steps=3, resume=True)
    assert info3["backoff"][:2] == info["backoff"] and info3["backoff"][2]["speed"] == 2.7
    with pytest.raises(ValueError, match="back-offs of 0.15 m/s from 3.15 m/s, this stage asks for 0.1 m/s"):
        jog_run.jog_stage(model, **kwargs, backoff=0.1, backoff_steps=3, resume=True)
    # a stage written before back-offs: its solution (the motor-free end) and stage.json, no backoff.json
    write_solution(tmp_path / "solution.npz", **read_solution(jog_run.backoff_file(tmp_path)))
    old = {k: v for k, v in info["motor_free"].items()} | {"homotopy": info["homotopy"]}
    write_json(tmp_path / "stage.json", old)
    (tmp_path / "backoff.json").unlink()
    _, info4 = jog_run.jog_stage(model, **kwargs, backoff=0.15, backoff_steps=1, resume=True)
    assert info4["motor_free"] == info["motor_free"] and [e["speed"] for e in info4["backoff"]] == [3.0]
    with pytest.raises(ValueError, match="backoff >= 0 m/s and backoff_steps a count"):
        jog_run.jog_stage(model, **kwargs, backoff=float("nan"))
    with pytest.raises(ValueError, match="backoff must be a speed step"):
        max_speed.ChainSettings(run_source="jog", backoff=-0.1)


@pytest.mark.parametrize("schedule", [(1.0, 0.5), ((0.5, 0.0), (1.0, 0.0)), ((1.0, 0.5), (0.5, 0.0)),
                                      ((1.0, 0.0), (1.0, 0.0)), ((0.0, 0.0),), ((1.0, 1.5),), ((float("nan"), 0.0),),
                                      (), ((0.5, 0.0, -0.1),), ((0.5, 0.0, 1.5),), ((0.5, 0.0, 0.0, 1.0),),
                                      ((0.1, 1.0, 0.0), (0.05, 1.0, 0.1)), ((0.1, 1.0, 0.0), (0.2, 1.0, 0.0)),
                                      ((0.1, 1.0, 0.0), (0.1, 1.0, 0.0))])
def test_a_malformed_homotopy_schedule_is_named(schedule):
    with pytest.raises(ValueError, match="schedule must be"):
        jog_run.checked_schedule(schedule)
    # the range may widen again where the share moves, the joints' also where the root's falls
    assert jog_run.checked_schedule([[0.1, 0], [0.5, 1]]) == ((0.1, 0.0, 0.1), (0.5, 1.0, 0.5))
    assert jog_run.checked_schedule([(0.025, 1.0), (0.05, 1.0, 0.0)]) == ((0.025, 1.0, 0.025), (0.05, 1.0, 0.0))


def test_the_default_homotopy_ends_at_the_run_with_the_smallest_range():
    steps = jog_run.checked_schedule(jog_run.RESIDUAL_SCHEDULE)
    assert steps[0] == (1.0, 0.0, 1.0) and steps[-1][1] == 1.0 and steps[-1][0] <= 0.0015 and steps[-1][2] == 0.0


def test_max_speed_chain_starts_its_run_from_the_jog(tmp_path):
    """``gait-reproduce max-speed --quick --run-source jog --stop-after jog``, then ``--resume --stop-after
    run``: the jog stage in place of the walk and contact stages, read back, the run continuation from
    it; ``--stop-after jog`` without the jog refused, and a resume with the walk refused."""
    import argparse

    parser = argparse.ArgumentParser()
    max_speed.add_arguments(parser)
    args = parser.parse_args(["--threads", "1", "--run-source", "jog", "--stop-after", "jog"])
    args.out, args.quick, args.video = tmp_path, True, None
    alone = max_speed.run(args)
    assert alone["stopped_after"] == "jog" and set(alone["stages"]) == {"jog"} and not (tmp_path / "run").exists()
    # --quick's motor-free end is not feasible (no restoration iterations): one back-off, 0.15 m/s slower
    backed_off = max_speed.RUN_SPEED - max_speed.BACKOFF
    assert alone["jog"]["speed"] == pytest.approx(backed_off, rel=1e-6)
    assert [e["speed"] for e in alone["stages"]["jog"]["backoff"]] == [pytest.approx(backed_off)]
    assert read_json(tmp_path / "summary.json")["stopped_after"] == "jog"
    walk_args = parser.parse_args(["--threads", "1", "--stop-after", "jog"])
    walk_args.out, walk_args.quick, walk_args.video = tmp_path / "walk_chain", True, None
    with pytest.raises(ValueError, match="--stop-after jog needs --run-source jog"):
        max_speed.run(walk_args)
    args.resume, args.stop_after = True, "run"
    summary = max_speed.run(args)
    assert summary["stages"]["jog"]["homotopy"] == alone["stages"]["jog"]["homotopy"]  # its steps read back
    assert set(summary["stages"]) == {"jog", "run"}
    assert not (tmp_path / "walk").exists() and not (tmp_path / "contact").exists()
    jog = read_json(tmp_path / "jog" / "stage.json")
    assert [(e["range"], e["share"], e["root_range"]) for e in jog["homotopy"]] == list(
        jog_run.checked_schedule(jog_run.RESIDUAL_SCHEDULE))
    assert jog["run_speed"] == pytest.approx(max_speed.RUN_SPEED)  # the homotopy ends at the run's speed
    assert read_json(tmp_path / "run" / "continuation.json")["run_source"] == "jog"
    run = summary["stages"]["run"]["continuation"]
    assert len(run) == 1 and run[0]["speed"] == pytest.approx(backed_off)  # one step, at the jog stage's end
    assert run[0]["step_time"] == pytest.approx(jog["step_time"])
    args.jog_mapping = "run"  # the stages were made from the jog's own step
    with pytest.raises(ValueError, match="jog_mapping='slip', this chain asks for jog_mapping='run'"):
        max_speed.run(args)
    args.jog_mapping, args.run_source = None, None
    with pytest.raises(ValueError, match="run_source='jog', this chain asks for run_source='walk'"):
        max_speed.run(args)
