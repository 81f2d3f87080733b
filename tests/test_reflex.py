"""Geyer-Herr reflex controller: the reflex laws on synthetic sensor streams, and
the closed loop on the musculoskeletal biped."""
from __future__ import annotations

import numpy as np
import pytest

from gait_envs.controllers.reflex import (GLU, HAM, HFL, MUSCLES, RF, SOL, TA, VAS, ReflexController,
                                          Sensors, load_params)

DT = 0.001  # s, controller period of the synthetic streams
N = len(MUSCLES)


def sensors(*, load=(1.0, 0.0), force=None, length=None, knee=(3.0, 3.0), knee_vel=(0.0, 0.0),
            lean=0.105, lean_rate=0.0, foot_ahead=None) -> Sensors:
    """A sensor sample: by default right leg loaded, left in the air, trunk at its reference lean."""
    return Sensors(force=np.zeros((2, N)) if force is None else np.asarray(force, float),
                   length=np.ones((2, N)) if length is None else np.asarray(length, float),
                   knee_angle=np.array(knee, float), knee_velocity=np.array(knee_vel, float),
                   load=np.array(load, float), lean=lean, lean_rate=lean_rate,
                   foot_ahead=None if foot_ahead is None else np.array(foot_ahead, float))


def excitation(u: np.ndarray, leg: int, muscle: int) -> float:
    return float(u[leg * N + muscle])


def test_sol_positive_force_feedback_is_delayed_by_the_long_loop():
    ctrl = ReflexController(dt=DT)
    p = ctrl.p
    delay = round(p["delay_long"] / DT)
    assert delay == 20
    ctrl(sensors())
    force = np.zeros((2, N))
    force[0, SOL] = 0.5
    outputs = [excitation(ctrl(sensors(force=force)), 0, SOL) for _ in range(delay + 2)]
    before, after = p["S0_SOL"] + 0.0, p["S0_SOL"] + p["G_SOL"] * 0.5
    # The force step is sensed at list index 0; the excitation sees it exactly `delay` calls later.
    assert outputs[delay - 1] == pytest.approx(before)
    assert outputs[delay] == pytest.approx(after)
    assert outputs[-1] == pytest.approx(after)


def test_vas_uses_the_medium_and_hip_muscles_the_short_delay():
    ctrl = ReflexController(dt=DT)
    p = ctrl.p
    ctrl(sensors())
    force = np.zeros((2, N))
    force[0, VAS] = 0.4
    out = [excitation(ctrl(sensors(force=force)), 0, VAS) for _ in range(12)]
    m = round(p["delay_medium"] / DT)
    assert out[m - 1] == pytest.approx(p["S0_VAS"])
    assert out[m] == pytest.approx(p["S0_VAS"] + p["G_VAS"] * 0.4)

    ctrl.reset()
    ctrl(sensors(load=(0.0, 1.0)))  # right leg swings
    force = np.zeros((2, N))
    force[0, HAM] = 0.5
    out = [excitation(ctrl(sensors(load=(0.0, 1.0), force=force)), 0, HAM) for _ in range(8)]
    s = round(p["delay_short"] / DT)
    assert out[s - 1] == pytest.approx(p["S0_HAM"])
    assert out[s] == pytest.approx(p["S0_HAM"] + p["G_HAM"] * 0.5)


def test_stance_swing_switch_on_contact_after_the_contact_delay():
    ctrl = ReflexController(dt=DT)
    p = ctrl.p
    force = np.full((2, N), 0.5)
    ctrl(sensors(load=(1.0, 1.0), force=force))
    assert ctrl.stance.all()
    lift = [ctrl(sensors(load=(1.0, 0.0), force=force)) for _ in range(15)]
    m = round(p["delay_medium"] / DT)
    assert ctrl.stance.tolist() == [True, False]
    # Before the delayed contact signal drops, the left SOL is still on F+; afterwards at prestimulation.
    assert excitation(lift[m - 1], 1, SOL) == pytest.approx(p["S0_SOL"] + p["G_SOL"] * 0.5)
    assert excitation(lift[m], 1, SOL) == pytest.approx(p["S0_SOL"])
    assert excitation(lift[-1], 1, VAS) == pytest.approx(p["excitation_min"])  # VAS silent in swing
    assert excitation(lift[-1], 0, SOL) == pytest.approx(p["S0_SOL"] + p["G_SOL"] * 0.5)  # right stays in stance


def test_a_swinging_foot_lands_only_ahead_of_the_hip():
    """A toe that scuffs the floor behind the hip leaves the leg in swing; the same load with the
    foot ahead of the hip (``landing_threshold``) starts its stance, after the contact delay."""
    ctrl = ReflexController(dt=DT)
    m = round(ctrl.p["delay_medium"] / DT)
    ctrl(sensors(load=(1.0, 0.0), foot_ahead=(0.1, -0.3)))
    assert ctrl.stance.tolist() == [True, False]
    for _ in range(3 * m):
        ctrl(sensors(load=(0.8, 0.3), foot_ahead=(-0.1, -0.12)))
    assert ctrl.stance.tolist() == [True, False]  # a scuff, and the stance leg stays in stance behind the hip
    landing = ctrl.p["landing_threshold"] + 0.05
    steps = []
    for _ in range(m + 1):
        ctrl(sensors(load=(0.8, 0.3), foot_ahead=(-0.1, landing)))
        steps.append(bool(ctrl.stance[1]))
    assert steps == [False] * m + [True]


def test_ta_stretch_reflex_and_soleus_inhibition():
    ctrl = ReflexController(dt=DT)
    p = ctrl.p
    force, length = np.zeros((2, N)), np.ones((2, N))
    length[:, TA] = p["l_off_TA"] + 0.4 / p["G_TA"]  # a stretch reflex of 0.4, inside the excitation bounds
    force[:, SOL] = 0.2
    for _ in range(30):
        u = ctrl(sensors(force=force, length=length))
    stretch = p["G_TA"] * (length[0, TA] - p["l_off_TA"])
    assert stretch == pytest.approx(0.4)
    assert excitation(u, 0, TA) == pytest.approx(p["S0_TA"] + stretch - p["G_SOL_TA"] * 0.2)  # stance
    assert excitation(u, 1, TA) == pytest.approx(p["S0_TA"] + stretch)  # swing: no inhibition
    length[:, TA] = p["l_off_TA"] - 0.1  # below the offset: no stretch reflex
    for _ in range(30):
        u = ctrl(sensors(length=length))
    assert excitation(u, 1, TA) == pytest.approx(max(p["S0_TA"], p["excitation_min"]))


def test_knee_overextension_inhibits_vas_only_while_extending():
    ctrl = ReflexController(dt=DT)
    p = ctrl.p
    force = np.zeros((2, N))
    force[0, VAS] = 0.5
    knee = p["phi_k_off"] + 0.1
    for _ in range(20):
        extending = ctrl(sensors(force=force, knee=(knee, 3.0), knee_vel=(1.0, 0.0)))
    for _ in range(20):
        flexing = ctrl(sensors(force=force, knee=(knee, 3.0), knee_vel=(-1.0, 0.0)))
    base = p["S0_VAS"] + p["G_VAS"] * 0.5
    assert excitation(flexing, 0, VAS) == pytest.approx(base)
    assert excitation(extending, 0, VAS) == pytest.approx(base - p["k_phi"] * 0.1)


def test_trunk_pd_in_stance_scales_with_leg_load():
    ctrl = ReflexController(dt=DT)
    p = ctrl.p
    lean = p["theta_ref"] + 0.1  # leaning forward: hip extensors fire
    for _ in range(10):
        u = ctrl(sensors(load=(0.5, 0.0), lean=lean))
    pd = p["k_p"] * 0.1
    assert excitation(u, 0, HAM) == pytest.approx(p["S0_BAL"] + 0.5 * pd)
    assert excitation(u, 0, GLU) == pytest.approx(p["glu_stance_factor"] * (p["S0_BAL"] + 0.5 * pd))
    assert excitation(u, 0, HFL) == pytest.approx(p["S0_BAL"])
    for _ in range(10):
        u = ctrl(sensors(load=(0.5, 0.0), lean=p["theta_ref"] - 0.1))  # leaning back: hip flexors fire
    assert excitation(u, 0, HFL) == pytest.approx(p["S0_BAL"] + 0.5 * pd)
    assert excitation(u, 0, HAM) == pytest.approx(p["S0_BAL"])


def test_double_support_shifts_the_trailing_leg_to_swing_preparation():
    ctrl = ReflexController(dt=DT)
    p = ctrl.p
    for _ in range(20):
        ctrl(sensors(load=(1.0, 0.0)))
    for _ in range(20):  # left foot strikes: right leg now trails
        u = ctrl(sensors(load=(0.5, 0.5)))
    assert ctrl.trailing().tolist() == [True, False]
    assert excitation(u, 0, HFL) == pytest.approx(p["S0_BAL"] + p["delta_S"])
    assert excitation(u, 1, HFL) == pytest.approx(p["S0_BAL"])
    assert excitation(u, 0, GLU) == pytest.approx(p["excitation_min"])  # 0.7 (0.05 - 0.25) < 0.01
    assert excitation(u, 0, VAS) == pytest.approx(max(p["S0_VAS"] - p["k_bw"] * 0.5, p["excitation_min"]))


def test_swing_hfl_uses_the_take_off_lean_and_ham_inhibition():
    ctrl = ReflexController(dt=DT)
    p = ctrl.p
    lean_at_takeoff = p["theta_ref"] + 0.05
    for _ in range(20):
        ctrl(sensors(load=(1.0, 1.0), lean=lean_at_takeoff))
    length = np.ones((2, N))
    length[0, HFL], length[0, HAM] = 0.8, 0.9
    for _ in range(20):
        u = ctrl(sensors(load=(0.0, 1.0), lean=0.0, length=length))  # right leg swings, trunk now upright
    expected = (p["S0_HFL"] + p["G_HFL"] * (0.8 - p["l_off_HFL"]) - p["G_HAM_HFL"] * (0.9 - p["l_off_HAM"])
                + p["k_lean"] * 0.05)
    assert excitation(u, 0, HFL) == pytest.approx(max(expected, p["excitation_min"]))
    assert excitation(u, 0, RF) == pytest.approx(p["S0_RF"])  # RF at l_opt: no stretch


def test_excitations_stay_in_bounds_for_any_sensor_input():
    rng = np.random.default_rng(0)
    ctrl = ReflexController(dt=DT)
    lo, hi = ctrl.p["excitation_min"], ctrl.p["excitation_max"]
    for _ in range(500):
        s = sensors(load=rng.uniform(0, 2, 2), force=rng.uniform(0, 3, (2, N)), length=rng.uniform(0.2, 2, (2, N)),
                    knee=rng.uniform(2, 3.3, 2), knee_vel=rng.normal(0, 10, 2), lean=rng.normal(0, 1),
                    lean_rate=rng.normal(0, 10))
        u = ctrl(s)
        assert u.shape == (2 * N,)
        assert np.all(u >= lo) and np.all(u <= hi)


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="G_SOLE"):
        load_params({"G_SOLE": 1.0})
    with pytest.raises(ValueError, match="G_SOL"):
        load_params({"G_SOL": float("nan")})
    with pytest.raises(ValueError, match="dt"):
        ReflexController(dt=0.0)
    assert load_params({"G_SOL": 2.0})["G_SOL"] == 2.0


# --- gait analysis of the study --------------------------------------------------------------
def test_gait_measures_of_a_synthetic_walk():
    from gait_envs.studies.reflex_walk import analyse

    dt, bw, period, speed = 0.001, 700.0, 1.1, 1.3  # s, N, s (stride), m/s
    t = np.arange(0.0, 6.0, dt)
    phase = (t % period) / period
    left = np.where(phase < 0.6, 1.2 * bw * np.sin(np.pi * phase / 0.6), 0.0)  # 60 % stance, peak 1.2 BW
    right = np.roll(left, int(round(0.5 * period / dt)))
    grf = np.zeros((len(t), 2, 2))
    grf[:, 0, 1], grf[:, 1, 1] = right, left
    qpos = np.zeros((len(t) + 1, 9))
    qpos[:-1, 0] = speed * t
    traj = {"t": np.append(t, t[-1] + dt), "qpos": qpos, "grf": grf, "metabolic": np.full(len(t), 4.0)}  # W/kg
    m = analyse(traj, body_weight=bw, x_index=0, settle=1.0)
    assert m["strides"] >= 3
    assert m["stride_frequency"] == pytest.approx(1 / period, rel=1e-3)
    assert m["stride_length"] == pytest.approx(speed * period, rel=1e-3)
    assert m["speed"] == pytest.approx(speed, rel=1e-3)
    assert m["peak_grf_bw"] == pytest.approx(1.2, rel=1e-3)
    assert m["metabolic_rate"] == pytest.approx(4.0)


# --- closed loop on the musculoskeletal biped --------------------------------------------------
@pytest.fixture(scope="module")
def musculo_model():
    from gait_envs.models import MUSCULO_BIPED, load_model

    return load_model(MUSCULO_BIPED)


@pytest.fixture(scope="module")
def quick_walk(musculo_model):
    from gait_envs.controllers.reflex import walk

    return walk(musculo_model, duration=3.0)


def test_quick_reflex_walk_moves_forward_without_falling(quick_walk, musculo_model):
    traj = quick_walk
    assert not bool(traj["fell"])
    assert float(traj["duration"]) == pytest.approx(3.0, abs=1e-6)
    x = traj["qpos"][:, musculo_model.joint("x").qposadr[0]]
    assert (x[-1] - x[0]) / 3.0 > 0.8  # m/s
    # Both feet take turns: each is loaded and unloaded during the walk.
    bw = musculo_model.body_subtreemass[0] * -musculo_model.opt.gravity[2]
    for side in range(2):
        fz = traj["grf"][:, side, 1] / bw
        assert fz.max() > 0.8 and fz.min() < 0.01
    ctrl = traj["ctrl"]
    assert ctrl.min() >= 0.01 - 1e-12 and ctrl.max() <= 1.0 + 1e-12


def test_swing_clearance_reads_the_swinging_foot_height(quick_walk, musculo_model):
    """Each complete swing gives the lowest height of its foot in mid-swing; lifting the whole
    walk by 5 cm (the GRF record kept) lifts every swing's clearance by exactly 5 cm, and the
    clearance is below the foot's highest point in that swing (it is a minimum, not the start)."""
    from gait_envs.models import body_weight
    from gait_envs.studies.reflex_walk import swing_clearance

    bw = body_weight(musculo_model)
    low = swing_clearance(musculo_model, quick_walk, body_weight=bw, settle=0.0)
    assert len(low) >= 2 and np.all(np.abs(low) < 0.05)
    lifted = dict(quick_walk)
    lifted["qpos"] = quick_walk["qpos"].copy()
    lifted["qpos"][:, musculo_model.joint("y").qposadr[0]] += 0.05
    np.testing.assert_allclose(swing_clearance(musculo_model, lifted, body_weight=bw, settle=0.0), low + 0.05,
                               atol=1e-12)
    assert len(swing_clearance(musculo_model, quick_walk, body_weight=bw, settle=2.9)) == 0


def test_a_walk_without_the_metabolic_read_out_is_the_same_walk(quick_walk, musculo_model):
    """``walk(metabolic=False)`` (the tuner's: the rate is not scored) only skips the read-out:
    the states and GRFs are the recorded walk's, and the gait analysis gives the rate as nan."""
    from gait_envs.controllers.reflex import walk
    from gait_envs.models import body_weight
    from gait_envs.studies.reflex_walk import analyse

    lean = walk(musculo_model, duration=3.0, metabolic=False)
    assert lean["metabolic"].size == 0 and quick_walk["metabolic"].shape == (3000,)
    np.testing.assert_array_equal(lean["qpos"], quick_walk["qpos"])
    np.testing.assert_array_equal(lean["grf"], quick_walk["grf"])
    kwargs = dict(body_weight=body_weight(musculo_model), x_index=musculo_model.joint("x").qposadr[0], settle=0.5)
    with_rate, without = analyse(quick_walk, **kwargs), analyse(lean, **kwargs)
    assert np.isfinite(with_rate["metabolic_rate"]) and np.isnan(without["metabolic_rate"])
    assert without["peak_grf_bw"] == with_rate["peak_grf_bw"] and without["speed"] == with_rate["speed"]


def test_walk_obeys_sol_force_feedback_in_stance(musculo_model):
    """In closed loop, SOL's excitation in stance is S0 + G F_SOL/F_max of 20 ms before."""
    import mujoco

    from gait_envs.controllers.reflex import CONTROL_DT, walking_posture
    from gait_envs.models.musculo import MusculoBiped

    data = mujoco.MjData(musculo_model)
    biped = MusculoBiped(musculo_model, data)
    ctrl = ReflexController(dt=CONTROL_DT)
    data.qpos[:], data.qvel[:], data.act[:] = walking_posture(musculo_model, ctrl.p)
    sol, force, stance = [], [], []
    for _ in range(400):
        mujoco.mj_forward(musculo_model, data)
        u = ctrl(biped)
        sol.append(excitation(u, 0, SOL))
        force.append(biped.muscle_force("SOL_R") / biped.max_isometric_force("SOL_R"))
        stance.append(bool(ctrl.stance[0]))
        data.ctrl[ctrl.order_for(musculo_model)] = u
        mujoco.mj_step(musculo_model, data, nstep=round(CONTROL_DT / musculo_model.opt.timestep))
    lag = round(ctrl.p["delay_long"] / CONTROL_DT)
    k = np.array([i for i in range(lag, 400) if stance[i]])
    assert len(k) > 100
    expected = np.clip(ctrl.p["S0_SOL"] + ctrl.p["G_SOL"] * np.array(force)[k - lag], 0.01, 1.0)
    np.testing.assert_allclose(np.array(sol)[k], expected, rtol=1e-9)
    assert max(force) > 0.1  # the soleus does carry load in stance


def test_controller_drives_the_walk_env(musculo_model):
    import gymnasium as gym

    import gait_envs  # noqa: F401  registers the envs
    from gait_envs.controllers.reflex import walking_posture

    env = gym.make("Walk-v0", control_dt=0.001, time_limit=1.0)
    ctrl = ReflexController(dt=env.unwrapped.dt)
    env.reset(options={"initial_state": walking_posture(env.unwrapped.model, ctrl.p)})
    for _ in range(1000):
        action = ctrl.action(env)
        assert np.all(np.abs(action) <= 1.0 + 1e-9)
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert not info["fell"] and truncated
    assert info["average_speed"] > 0.8
    env.close()


def test_reflex_walk_study_quick(tmp_path):
    import argparse
    import json

    from gait_envs.io import read_solution
    from gait_envs.studies import reflex_walk

    args = argparse.Namespace(out=tmp_path, quick=True, video=None, duration=None, params=None)
    summary = reflex_walk.run(args)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    metrics = ("speed", "stride_length", "stride_frequency", "peak_grf_bw", "metabolic_rate")
    assert all(key in on_disk and key in on_disk["reference"] for key in metrics)
    assert on_disk["fell"] is False and on_disk["duration"] == pytest.approx(3.0, abs=1e-6)
    assert summary["speed"] > 0.8
    # Walking physics: stride length = speed / stride frequency over the same strides; a heel-strike peak near 1 BW.
    assert summary["stride_length"] == pytest.approx(summary["speed"] / summary["stride_frequency"], rel=0.05)
    assert 0.9 < summary["peak_grf_bw"] < 3.0
    assert summary["metabolic_rate"] > 1.2  # above the basal rate [W/kg]
    sol = read_solution(tmp_path / "solution.npz")
    assert sol["qpos"].shape[0] == sol["ctrl"].shape[0] + 1
    from gait_envs.models import MUSCULO_BIPED, load_model

    assert sol["timestep"][0] == pytest.approx(load_model(MUSCULO_BIPED).opt.timestep)
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["activations.png", "gait_cycle.png"]


def test_walking_state_is_a_right_heel_strike_that_maxspeed_accepts(musculo_model):
    import gymnasium as gym
    import mujoco

    import gait_envs  # noqa: F401  registers the envs
    from gait_envs.controllers.reflex import walking_state
    from gait_envs.models.musculo import MusculoBiped

    qpos, qvel, act = walking_state(musculo_model, settle=1.0)
    data = mujoco.MjData(musculo_model)
    data.qpos[:], data.qvel[:], data.act[:] = qpos, qvel, act
    mujoco.mj_forward(musculo_model, data)
    biped = MusculoBiped(musculo_model, data)
    assert qvel[musculo_model.joint("x").dofadr[0]] > 0.8  # walking forward [m/s]
    assert 0.1 < biped.contact_force("R")[1] / biped.body_weight < 0.5  # right foot just loaded
    env = gym.make("MaxSpeed-v0")
    obs, _ = env.reset(options={"initial_state": (qpos, qvel, act)})
    assert obs[0] == pytest.approx(qpos[musculo_model.joint("y").qposadr[0]])
    env.close()


@pytest.mark.slow  # ~35 s; CI runs test_reflex_walk_study_quick (3 s walk) instead
def test_reflex_walk_study_full_20_s(tmp_path):
    """Issue 13's goals in full: 20 s without a fall at 1.2-1.4 m/s, the stride frequency within 10 % of
    0.96 Hz and the peak vertical GRF at most 1.5 BW (20-60 s of wall time)."""
    import argparse

    from gait_envs.studies import reflex_walk

    args = argparse.Namespace(out=tmp_path, quick=False, video=None, duration=None, params=None)
    summary = reflex_walk.run(args)
    assert summary["fell"] is False and summary["duration"] == pytest.approx(20.0, abs=1e-6)
    assert 1.2 <= summary["speed"] <= 1.4
    assert abs(summary["stride_frequency"] / 0.96 - 1.0) <= 0.10
    assert summary["peak_grf_bw"] <= 1.5
