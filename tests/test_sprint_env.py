"""Sprint20m-v0: the Gymnasium contract, input checking, episode ends and rendering."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gait_envs  # noqa: F401  (registers the envs)

# 30 % hip extension: the planted legs drive the hip forward (at full torque the trunk pitches
# back past pi/2 before the COM has moved 5 cm: the cone-bounded floor lets the feet slide)
PUSH = np.array([-0.3, -0.3, 0.0, 0.0], dtype=np.float32)
RETRACT = np.array([0.0, 0.0, -1.0, -1.0], dtype=np.float32)  # legs pulled in: 400 N + spring sink the hip


def make(**kwargs) -> gym.Env:
    return gym.make("Sprint20m-v0", **kwargs)


def rollout(env: gym.Env, seed: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Observations and rewards under the action space's random actions, resetting on episode end."""
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards = [obs], []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            obs, _ = env.reset()
            observations.append(obs)
    return np.array(observations), np.array(rewards)


def test_gymnasium_check_env_without_warnings():
    env = make()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_stable_baselines3_check_env_without_warnings():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = make()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(env.unwrapped, warn=True)
    env.close()


def test_same_seed_same_trajectory():
    a, b = make(reset_noise_scale=0.05), make(reset_noise_scale=0.05)
    obs_a, rew_a = rollout(a, seed=7, steps=60)
    obs_b, rew_b = rollout(b, seed=7, steps=60)
    assert np.array_equal(obs_a, obs_b)
    assert np.array_equal(rew_a, rew_b)


def test_reset_noise_depends_on_seed():
    env = make(reset_noise_scale=0.05)
    first, _ = env.reset(seed=1)
    second, _ = env.reset(seed=2)
    angles = slice(3, 6)  # theta_t, theta_R, theta_L
    assert not np.allclose(first[angles], second[angles])
    assert np.all(np.abs(first[angles]) <= 0.05) and np.all(np.abs(second[angles]) <= 0.05)
    quiet = make(reset_noise_scale=0.0)
    assert np.array_equal(quiet.reset(seed=1)[0], quiet.reset(seed=2)[0])


def test_rest_state_has_trunk_com_at_start_and_feet_in_the_floor():
    env = make(reset_noise_scale=0.1)
    obs, _ = env.reset(seed=3)
    assert obs[19] == pytest.approx(20.0, abs=1e-12)  # trunk COM at x = 0
    assert np.all(obs[6:13] == 0.0)  # at rest
    # the more inclined foot sits at the static penetration (m_body g / 2a)^(1/3), the other one deeper
    assert max(obs[13:15]) == pytest.approx(-0.010553, abs=1e-6)


def test_standing_feet_carry_body_weight():
    """Zero action holds the biped up on its springs: after 1 s the GRFs sum to one body weight."""
    env = make(reset_noise_scale=0.0)
    env.reset(seed=0)
    for _ in range(40):
        obs, _, terminated, truncated, _ = env.step(np.zeros(4, dtype=np.float32))
        assert not (terminated or truncated)
    assert obs[16] + obs[18] == pytest.approx(1.0, abs=1e-3)  # vertical GRF, body weights
    assert obs[15] == pytest.approx(0.0, abs=1e-3) and obs[17] == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize("bad, message", [
    (np.array([0.0, np.nan, 0.0, 0.0]), "NaN"),
    (np.array([0.0, 0.0, np.inf, 0.0]), "inf"),
    (np.zeros(3), "shape"),
    (np.zeros((2, 2)), "shape"),
])
def test_bad_actions_raise_value_error(bad, message):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(bad)


def test_out_of_range_action_is_clipped():
    a, b = make(), make()
    a.reset(seed=0)
    b.reset(seed=0)
    wild = np.array([3.0, -7.0, 0.25, 1.5])
    for _ in range(4):
        obs_a, rew_a, *_ = a.step(wild)
        obs_b, rew_b, *_ = b.step(np.clip(wild, -1.0, 1.0))
    assert np.array_equal(obs_a, obs_b) and rew_a == rew_b
    np.testing.assert_array_equal(a.unwrapped.data.ctrl, [140.0, -140.0, 0.25 * 400.0, 400.0])


def test_action_scaling_and_bounds_scale():
    env = make(bounds_scale=1.1)
    u = env.unwrapped
    ctrl = u.action_to_ctrl(np.array([1.0, -1.0, 0.5, 0.0]))
    np.testing.assert_allclose(ctrl, [154.0, -154.0, 220.0, 0.0])
    np.testing.assert_allclose(u.ctrl_to_action(ctrl), [1.0, -1.0, 0.5, 0.0])


def test_unknown_kwarg_raises_type_error():
    with pytest.raises(TypeError, match="max_speed"):
        make(max_speed=3.0)


@pytest.mark.parametrize("kwargs, name", [
    ({"distance": -1.0}, "distance"),
    ({"time_limit": float("nan")}, "time_limit"),
    ({"reset_noise_scale": -0.1}, "reset_noise_scale"),
    ({"control_dt": 0.0123}, "control_dt"),
])
def test_bad_arguments_raise_value_error(kwargs, name):
    with pytest.raises(ValueError, match=name):
        make(**kwargs)


def test_finish_time_is_interpolated_within_the_last_step():
    distance = 0.05  # m
    env = make(distance=distance, reset_noise_scale=0.0)
    env.reset(seed=0)
    x_before, t_before = 0.0, 0.0
    for _ in range(40):
        obs, _, terminated, truncated, info = env.step(PUSH)
        if terminated:
            break
        assert info["finish_time"] is None
        x_before, t_before = info["trunk_com_x"], info["time"]
    assert terminated and info["finished"] and not info["fell"] and not truncated
    x_after, t_after = info["trunk_com_x"], info["time"]
    assert x_before < distance <= x_after
    assert t_before < info["finish_time"] <= t_after
    linear = t_before + (distance - x_before) / (x_after - x_before) * (t_after - t_before)
    assert info["finish_time"] == pytest.approx(linear, abs=1e-12)
    assert obs[19] == pytest.approx(distance - x_after)


def test_fall_terminates():
    env = make(fall_penalty=10.0)
    env.reset(seed=0)
    for _ in range(80):
        obs, reward, terminated, truncated, info = env.step(RETRACT)
        if terminated:
            break
    assert terminated and info["fell"] and not info["finished"] and not truncated
    assert env.unwrapped.biped.hip_height < 0.7  # below Appendix A's y bound
    assert info["reward_terms"]["fall"] == -10.0
    assert np.all(np.isfinite(obs))


def test_time_limit_truncates():
    env = make(time_limit=0.1)  # four 25 ms control periods
    env.reset(seed=0)
    for step in range(1, 5):
        _, _, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
        assert not terminated
        assert truncated == (step == 4)
    assert info["time"] == pytest.approx(0.1)


RENDER_SCRIPT = textwrap.dedent("""
    import json
    import gymnasium as gym
    import numpy as np
    import gait_envs
    env = gym.make("Sprint20m-v0", render_mode="rgb_array", width=320, height=240)
    env.reset(seed=0)
    first = env.render()
    for _ in range(6):
        env.step(np.array([-1.0, 1.0, 0.0, 0.0], dtype=np.float32))
    second = env.render()
    env.close()
    print(json.dumps({"shape": list(first.shape), "dtype": str(first.dtype), "std": float(first.std()),
                      "changed": float(np.abs(first.astype(int) - second.astype(int)).mean())}))
""")


def test_rgb_array_render_headless(tmp_path):
    """Offscreen rendering through MuJoCo; in a subprocess so that a GL failure cannot take pytest down.
    It runs in an empty folder: ``python -c`` puts its working directory first on sys.path, and the
    repository root would shadow the installed package with the uncompiled source tree."""
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    proc = subprocess.run([sys.executable, "-c", RENDER_SCRIPT], env=env, capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    if proc.returncode != 0:
        gl_failure = any(word in proc.stderr for word in ("EGL", "OpenGL", "GLFW", "OSMesa", "gl_context", "mjr_"))
        if gl_failure:
            pytest.skip(f"no OpenGL for MUJOCO_GL={env['MUJOCO_GL']}: {proc.stderr.strip().splitlines()[-1]}")
        pytest.fail(proc.stderr)
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["shape"] == [240, 320, 3] and result["dtype"] == "uint8"
    assert result["std"] > 5.0  # a picture, not a blank frame
    assert result["changed"] > 0.01  # the biped moved in the picture
