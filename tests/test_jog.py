"""The PD jog (§3.2.5): an alternating gait from rest that covers 20 m near the thesis' 6.64 s,
and the ``gait-reproduce jog`` study's files."""
from __future__ import annotations

import json
from dataclasses import asdict

import mujoco
import numpy as np
import pytest

from gait_envs import gait
from gait_envs.cli import main
from gait_envs.controllers.jog import JogConfig, run_jog
from gait_envs.gait import REPLAY_SUBSTEPS, resimulate
from gait_envs.io import read_solution
from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.models.slip import SlipBiped

THESIS_FINISH_TIME = 6.64  # s, §3.3
SUMMARY_KEYS = {"finish_time", "foot_contacts", "mean_contact_time", "top_speed", "thesis", "contacts", "config"}


@pytest.fixture(scope="module")
def jog20():
    """The 20 m jog and its integrator-step replay."""
    result = run_jog(distance=20.0)
    return result, resimulate(load_model(result.model_file), result.solution(), substeps=REPLAY_SUBSTEPS)


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("jog")
    assert main(["jog", "--quick", "--out", str(out)]) == 0
    return out


def test_jog_finishes_20m_near_the_thesis_time(jog20):
    """Issue 9: the guess is the thesis' jog, 6.64 s within 5 %, its top speed (about 4.3 m/s)
    reached well before the line, and its 40 Hz grid is the thesis' n = 265 nodes to within 2 %."""
    result, fine = jog20
    assert not result.fell
    assert result.finish_time is not None
    assert abs(result.finish_time / THESIS_FINISH_TIME - 1.0) < 0.05
    metrics, _ = gait.gait_metrics(load_model(result.model_file), fine, result.body_weight)
    assert metrics["top_speed"] == pytest.approx(4.3, abs=0.3)
    assert metrics["time_to_top_speed"] < result.finish_time - 1.0
    assert abs(int(np.floor(result.t[-1] * 40.0 + 1e-6)) + 1 - 265) <= 5


def test_jog_respects_the_friction_cone_and_starts_at_rest(jog20):
    """Loophole audit of the whole 20 m jog: the floor never pulls, never pushes a foot sideways by
    more than mu times its load (beyond the height smoothing's 1e-4 N residue), and the start is a
    standing body at rest carrying its weight."""
    result, fine = jog20
    audit = gait.contact_audit(load_model(result.model_file), fine)
    assert audit["min_vertical_grf_n"] > -1e-3
    assert audit["max_friction_cone_excess_n"] < 1e-3
    assert audit["impulse_beyond_friction_cone_bw_s"] < 1e-6
    assert audit["start_max_speed"] == 0.0
    assert audit["start_vertical_grf_bw"] == pytest.approx(1.0, abs=1e-3)
    assert audit["start_max_penetration_m"] < 0.0111  # two-foot static depth 10.55 mm


def test_feet_alternate_and_every_contact_is_a_step(jog20):
    result, fine = jog20
    contacts = gait.foot_contacts(fine["t"], fine["grf"], result.body_weight)
    sides = "".join(c.side for c in contacts)
    assert len(sides) >= 15
    assert sides == ("RL" * len(sides))[: len(sides)], sides
    # Running, not walking: once under way (2 s), a flight phase separates consecutive contacts.
    flights = [b.start - a.end for a, b in zip(contacts, contacts[1:]) if a.start > 2.0]
    assert len(flights) >= 10 and min(flights) > 0.0


def test_trunk_is_held_upright(jog20):
    """Part (i) of the controller: the stance hip servoes theta_t to 0."""
    result, fine = jog20
    model = load_model(result.model_file)
    trunk = fine["qpos"][:, model.joint("theta_t").qposadr[0]]
    assert np.max(np.abs(trunk)) < np.radians(30.0)
    assert np.max(np.abs(trunk[fine["t"] > 2.0])) < np.radians(15.0)


def _forward_momentum(model, qpos, qvel) -> float:
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, data)
    mujoco.mj_subtreeVel(model, data)
    return float(model.body_subtreemass[0] * data.subtree_linvel[0, 0])


def test_horizontal_impulse_equals_the_momentum_gained(jog20):
    """Impulse-momentum, interval by interval: the horizontal GRF read out of the contact
    callback, integrated over a 0.05 ms replay of each 25 ms interval from its node, is the
    system's forward momentum change over that replay (gravity and leg/hip forces are vertical
    or internal).  Over the first 2 s of the jog, to 0.2 %."""
    result, _ = jog20
    model = load_model(result.model_file)
    data = mujoco.MjData(model)
    biped = SlipBiped(model, data)
    model.opt.timestep = result.timestep / 10
    impulse = gained = 0.0
    for j in range(int(round(2.0 / (result.t[1] - result.t[0])))):
        data.qpos[:], data.qvel[:], data.ctrl[:] = result.qpos[j], result.qvel[j], result.ctrl[j]
        start = _forward_momentum(model, data.qpos, data.qvel)
        forces = []
        for _ in range(int(round((result.t[j + 1] - result.t[j]) / model.opt.timestep))):
            mujoco.mj_forward(model, data)
            forces.append(biped.contact_force("R")[0] + biped.contact_force("L")[0])
            mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        forces.append(biped.contact_force("R")[0] + biped.contact_force("L")[0])
        impulse += np.trapezoid(forces, dx=model.opt.timestep)
        gained += _forward_momentum(model, data.qpos, data.qvel) - start
    assert abs(gained) > 5.0  # N s: the jog accelerates
    assert impulse == pytest.approx(gained, rel=2e-3)


def test_solution_replays_with_plain_mujoco(quick_study):
    """mj_step from the saved start, each interval's ctrl held, lands on the saved nodes."""
    sol = read_solution(quick_study / "solution.npz")
    model = load_model(str(sol["model"]))
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = sol["qpos"][0], sol["qvel"][0]
    worst = 0.0
    for j in range(len(sol["t"]) - 1):
        model.opt.timestep = sol["timestep"][j]
        data.ctrl[:] = sol["ctrl"][j]
        mujoco.mj_step(model, data, nstep=int(round((sol["t"][j + 1] - sol["t"][j]) / sol["timestep"][j])))
        worst = max(worst, np.max(np.abs(data.qpos - sol["qpos"][j + 1])), np.max(np.abs(data.qvel - sol["qvel"][j + 1])))
    assert worst < 1e-9


def test_quick_study_writes_consistent_files(quick_study):
    summary = json.loads((quick_study / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["thesis"] is None  # the thesis' jog values are for its 20 m run, not the 5 m quick one
    assert summary["units"]["finish_time"].startswith("s")
    assert summary["config"] == asdict(JogConfig())
    sol = read_solution(quick_study / "solution.npz")
    assert np.allclose(np.diff(sol["t"]), 0.025)
    assert sol["ctrl"].shape == (len(sol["t"]) - 1, 4)
    assert sol["act"].shape == (len(sol["t"]), 0)
    assert sol["grf"].shape == (len(sol["t"]), 4)
    # Steps counted from the saved 40 Hz GRFs agree with the summary's (from the replay).
    # A 50 ms floor drops only the unloading of the swing foot at t = 0 (one node).
    weight = float(-load_model(str(sol["model"])).opt.gravity[2]) * 11.98
    node_contacts = gait.foot_contacts(sol["t"], sol["grf"], weight, min_duration=0.05)
    assert len(node_contacts) == summary["foot_contacts"] == len(summary["contacts"])
    assert summary["mean_contact_time"] == pytest.approx(
        np.mean([c["duration"] for c in summary["contacts"] if c["complete"]]))
    for name in summary["figures"]:
        assert (quick_study / name).stat().st_size > 5000


def test_config_rejects_bad_values(tmp_path, capsys):
    with pytest.raises(ValueError, match="trunk_kp"):
        JogConfig(trunk_kp=float("nan"))
    with pytest.raises(ValueError, match="swing_length"):
        JogConfig(swing_length=-0.8)
    bad = tmp_path / "config.json"
    bad.write_text(json.dumps({"trunk_gain": 1.0}))
    assert main(["jog", "--quick", "--out", str(tmp_path / "out"), "--config", str(bad)]) == 2
    assert "trunk_gain" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_video_is_written(tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    from gait_envs.video import write_video

    model = load_model(SLIP_BIPED)
    try:
        mujoco.Renderer(model, height=48, width=64).close()
    except Exception as err:  # no offscreen GL on this machine
        pytest.skip(f"no offscreen rendering: {err}")
    t = np.arange(5) * 0.025
    qpos = np.repeat(model.qpos0[None], 5, axis=0)
    qpos[:, 0] = np.linspace(0.0, 0.1, 5)
    path = write_video(tmp_path / "jog.mp4", model, t, qpos, fps=40.0, width=64, height=48)
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert frames == 5 and seconds == pytest.approx(5 / 40.0, abs=0.03)


def test_gait_metrics_cut_at_the_finish_line(jog20):
    """With a distance, the measures stop where the trunk COM crosses it; the crossing is
    the env's own finish time to within one 0.1 ms replay sample."""
    result, fine = jog20
    model = load_model(result.model_file)
    whole, _ = gait.gait_metrics(model, fine, result.body_weight)
    cut, contacts = gait.gait_metrics(model, fine, result.body_weight, distance=10.0)
    com = gait.trunk_com_x(model, fine["qpos"])
    assert cut["finish_time"] == pytest.approx(gait.crossing_time(fine["t"], com, 10.0))
    assert whole["finish_time"] == pytest.approx(fine["t"][-1])
    assert all(c["start"] <= cut["finish_time"] for c in cut["contacts"])
    assert cut["foot_contacts"] < whole["foot_contacts"]
    env_finish, _ = gait.gait_metrics(model, fine, result.body_weight, distance=20.0)
    assert env_finish["finish_time"] == pytest.approx(result.finish_time, abs=2e-4)
    assert gait.crossing_time(np.array([0.0, 1.0, 2.0]), np.array([0.0, 2.0, 4.0]), 3.0) == pytest.approx(1.5)
    assert gait.crossing_time(np.array([0.0, 1.0]), np.array([0.0, 1.0]), 5.0) is None


def test_jog_commands_stay_inside_the_actuator_ranges():
    """The jog's commands keep ``ctrl_margin`` inside the ranges, also for a weaker model (the
    sprint's x0.9 variant starts from such a jog): no control of the guess sits on a bound."""
    for scale in (1.0, 0.5):
        result = run_jog(distance=0.5, bounds_scale=scale)
        limit = JogConfig().ctrl_margin * scale * np.array([140.0, 140.0, 400.0, 400.0])
        assert np.all(np.abs(result.ctrl) <= limit + 1e-9)
        if scale < 1.0:  # the weak model's leg forces saturate: the margin is what bounds them
            assert np.any(np.isclose(np.abs(result.ctrl), limit))
