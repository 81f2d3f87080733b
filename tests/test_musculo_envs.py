"""MaxSpeed-v0 and Walk-v0: Gymnasium API, initial states, reward terms, bad input."""
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gait_envs  # noqa: F401  (registers the environments)
from gait_envs import energy
from gait_envs.models.musculo import standing_state


@pytest.mark.parametrize("env_id", ["MaxSpeed-v0", "Walk-v0"])
def test_check_env(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (69,) and not info["fell"]
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert np.isfinite(reward) and reward == pytest.approx(sum(info["reward_terms"].values()))
    env.close()


@pytest.mark.parametrize("env_id", ["MaxSpeed-v0", "Walk-v0"])
def test_stable_baselines3_check_env_without_warnings(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(env.unwrapped, warn=True)
    env.close()


def test_contact_variants():
    sprint, walk = gym.make("MaxSpeed-v0").unwrapped, gym.make("Walk-v0").unwrapped
    assert len(sprint.biped.foot_points("R")) == 2 and len(walk.biped.foot_points("L")) == 11


def test_reset_starts_standing_and_from_given_state():
    env = gym.make("Walk-v0", reset_noise_scale=0.0).unwrapped
    obs, _ = env.reset(seed=1)
    b = env.biped
    # standing still: the feet carry the body weight, muscles at the initial activation
    assert obs[65:69].sum() == pytest.approx(1.0, rel=1e-6) and np.allclose(obs[17:33], 0.05)
    qpos, qvel, act = standing_state(env.model, 0.2, leg_angles=[0.2, -0.3, 0.0, -0.1, -0.1, 0.05])
    qvel[0] = 1.3
    env.reset(options={"initial_state": (qpos, qvel, act)})
    assert env.data.qvel[0] == 1.3 and b.activation("GLU_L") == 0.2
    env.step(np.zeros(16))
    env.reset()  # the given state is kept
    assert env.data.qpos == pytest.approx(qpos) and b.activation("GLU_L") == 0.2
    env.reset(options={"initial_state": None})
    assert b.activation("GLU_L") == 0.05


def test_reset_noise_is_seeded():
    env = gym.make("MaxSpeed-v0", reset_noise_scale=0.05).unwrapped
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    c, _ = env.reset(seed=8)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_walk_effort_terms():
    env = gym.make("Walk-v0", w1=1.0, w2=1.0, w3=1.0).unwrapped
    env.reset(seed=0)
    e = env.efforts()
    assert e["activation"] == pytest.approx(0.05**2)  # every muscle at a = 0.05
    assert e["mechanical"] == pytest.approx(0.0, abs=1e-9)  # standing still: no joint power
    # static muscles: only activation/maintenance heat, at most h_AM A^0.6 S per kg (less when stretched)
    p = env.biped.params
    mass = energy.muscle_mass(p.f_max, p.l_opt)
    basal = energy.BASAL_RATE * (75.0 - mass.sum()) / 75.0
    upper = basal + np.sum(mass * (128 * p.fast_twitch + 25) * 0.05**0.6 * 1.5) / 75.0
    assert basal + 0.5 * (upper - basal) < e["metabolic_rate"] <= upper + 1e-9
    assert e["metabolic"] == pytest.approx(e["metabolic_rate"] / 1.306)
    _, _, _, _, info = env.step(env.ctrl_to_action(np.full(16, 0.05)))
    assert set(info["reward_terms"]) == {"speed", "effort", "trunk", "grf", "alive", "fall"}
    assert info["reward_terms"]["grf"] < 0 and info["reward_terms"]["effort"] < 0


def test_maxspeed_forward_reward_is_hip_advance():
    env = gym.make("MaxSpeed-v0").unwrapped
    qpos, qvel, act = standing_state(env.model, 0.05)
    qvel[0] = 2.0
    env.reset(options={"initial_state": (qpos, qvel, act)})
    x0 = env.biped.hip_position[0]
    _, _, _, _, info = env.step(np.zeros(16))
    assert info["reward_terms"]["forward"] == pytest.approx(env.biped.hip_position[0] - x0)
    assert info["speed"] > 1.0


def test_bad_input():
    env = gym.make("Walk-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(15))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(16, np.nan))
    with pytest.raises(ValueError, match="qvel"):
        env.reset(options={"initial_state": (env.data.qpos, np.zeros(3), env.data.act)})
    with pytest.raises(ValueError, match="act"):
        env.reset(options={"initial_state": (env.data.qpos, env.data.qvel, np.full(32, np.inf))})
    with pytest.raises(ValueError, match="effort"):
        gym.make("Walk-v0", effort="fatigue")
    with pytest.raises(ValueError, match="target_speed"):
        gym.make("Walk-v0", target_speed=-1.0)
    with pytest.raises(ValueError, match="w2"):
        gym.make("Walk-v0", w2=float("nan"))
    with pytest.raises(ValueError, match="control_dt"):
        gym.make("MaxSpeed-v0", control_dt=0.0103)
    with pytest.raises(ValueError, match="initial_activation"):
        gym.make("MaxSpeed-v0", initial_activation=0.0)


def test_fall_terminates():
    env = gym.make("MaxSpeed-v0").unwrapped
    env.reset(seed=0)
    for _ in range(400):  # all muscles off: the biped collapses
        _, reward, terminated, truncated, info = env.step(-np.ones(16))
        if terminated:
            break
    assert terminated and info["fell"] and info["reward_terms"]["fall"] == -10.0
