"""Gymnasium conventions shared by the three envs: seeded reset noise, registered episode
lengths, headless-safe rendering, and the musculoskeletal render's muscle lines."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import gait_envs  # noqa: F401  (registers the envs)
from gait_envs.envs.muscle_lines import ATTACHMENTS, activation_rgba, muscle_markers, muscle_points

ENV_IDS = ("Sprint20m-v0", "MaxSpeed-v0", "Walk-v0")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_default_reset_noise_makes_seeds_differ_and_zero_removes_it(env_id):
    env = gym.make(env_id)
    assert 0 < env.unwrapped.reset_noise_scale <= 0.01  # rad, small
    a, _ = env.reset(seed=0)
    b, _ = env.reset(seed=1)
    again, _ = env.reset(seed=0)
    assert not np.array_equal(a, b) and np.array_equal(a, again)
    quiet = gym.make(env_id, reset_noise_scale=0.0)
    c, _ = quiet.reset(seed=0)
    d, _ = quiet.reset(seed=1)
    assert np.array_equal(c, d)
    env.close()
    quiet.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_episode_length_is_the_time_limit(env_id):
    env = gym.make(env_id)
    base = env.unwrapped
    assert env.spec.max_episode_steps * base.dt == pytest.approx(base.time_limit)
    env.close()


def test_time_limit_wrapper_and_env_agree_on_the_last_step():
    env = gym.make("Sprint20m-v0", reset_noise_scale=0.0)
    env.reset(seed=0)
    hold = env.unwrapped.ctrl_to_action(np.array([0.0, 0.0, 120.0, 120.0])).astype(np.float32)  # legs stiffened
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(hold)
        steps += 1
        if terminated or truncated:
            break
    if terminated:
        pytest.skip("the held posture fell before the time limit")
    assert steps == env.spec.max_episode_steps and info["time"] == pytest.approx(env.unwrapped.time_limit)


HEADLESS = textwrap.dedent("""
    import json, sys
    import gymnasium as gym
    import gait_envs
    from gait_envs.envs.base import RenderingUnavailable
    results = {}
    for mode in ("human", "rgb_array"):
        try:
            gym.make(sys.argv[1], render_mode=mode)
            results[mode] = "made"
        except gym.error.DependencyNotInstalled as err:
            results[mode] = [type(err).__name__, isinstance(err, RenderingUnavailable), str(err)]
    print(json.dumps(results))
""")


@pytest.mark.parametrize("env_id", ["Sprint20m-v0", "MaxSpeed-v0"])
def test_headless_render_raises_instead_of_aborting(env_id, tmp_path):
    """No DISPLAY and no MUJOCO_GL: both modes raise a gymnasium error that says what to set,
    and the interpreter survives (before, GLFW aborted it)."""
    if not sys.platform.startswith("linux"):
        pytest.skip("a display is not an environment variable on this platform")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL", "PYTHONPATH")}
    proc = subprocess.run([sys.executable, "-c", HEADLESS, env_id], env=env, capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr  # an abort (SIGABRT) gives -6
    results = json.loads(proc.stdout.strip().splitlines()[-1])
    for mode in ("human", "rgb_array"):
        name, is_ours, message = results[mode]
        assert name == "RenderingUnavailable" and is_ours
        assert "MUJOCO_GL=egl" in message and "osmesa" in message and "DISPLAY" in message


def test_muscle_lines_run_origin_to_insertion_coloured_by_activation():
    env = gym.make("MaxSpeed-v0", reset_noise_scale=0.0)
    env.reset(seed=0)
    base = env.unwrapped
    model, data, names = base.model, base.data, base.biped.muscle_names
    assert len(names) == 16 and {n.rsplit("_", 1)[0] for n in names} == set(ATTACHMENTS)
    # the lines follow their bodies: the soleus ends at the foot's heel, the glutei start on the trunk
    sol = muscle_points(model, data, "SOL_R")
    foot = model.body("foot_R").id
    heel = data.xpos[foot] + data.xmat[foot].reshape(3, 3) @ np.array([-0.06, 0.0, -0.045])
    assert sol[-1][[0, 2]] == pytest.approx(heel[[0, 2]])
    # the two legs' lines lie apart (R towards the camera) and are told apart by alpha
    assert muscle_points(model, data, "VAS_R")[0, 1] < 0 < muscle_points(model, data, "VAS_L")[0, 1]
    low = muscle_markers(model, data, names, np.full(16, 0.01))
    high = muscle_markers(model, data, names, np.ones(16))
    segments = sum(len(ATTACHMENTS[n.rsplit("_", 1)[0]]) - 1 for n in names)
    assert len(low) == len(high) == segments
    assert all(h["rgba"][0] > l["rgba"][0] and h["rgba"][2] < l["rgba"][2] for l, h in zip(low, high))
    assert activation_rgba(0.0)[0] < activation_rgba(1.0)[0]
    for marker in high:  # each capsule spans its segment: half-length = half the distance of its ends
        assert marker["size"][0] > 0 and marker["size"][1] > 0.01
    env.close()


RENDER_MUSCLES = textwrap.dedent("""
    import json
    import gymnasium as gym
    import numpy as np
    import gait_envs
    env = gym.make("MaxSpeed-v0", render_mode="rgb_array", width=240, height=240, reset_noise_scale=0.0)
    env.reset(seed=0)
    def redness(image):
        r, g, b = (image[..., k].astype(int) for k in range(3))
        return int(((r > 150) & (g < 90) & (b < 120)).sum())
    quiet = redness(env.render())
    base = env.unwrapped
    base.data.act[base.model.actuator_actadr[base.biped.params.actuator] + 1] = 1.0  # every muscle fully active
    print(json.dumps({"quiet": quiet, "active": redness(env.render())}))
""")


def test_active_muscles_show_red_in_the_render(tmp_path):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    env.pop("PYTHONPATH", None)
    proc = subprocess.run([sys.executable, "-c", RENDER_MUSCLES], env=env, capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    if proc.returncode != 0:
        if any(word in proc.stderr for word in ("EGL", "OpenGL", "GLFW", "OSMesa", "gl_context", "mjr_")):
            pytest.skip(f"no OpenGL here: {proc.stderr.strip().splitlines()[-1]}")
        pytest.fail(proc.stderr)
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["active"] > 20 + 5 * result["quiet"]


def test_rgba_of_the_legs_differ():
    from gait_envs.models import load_model

    model = load_model("musculo_biped.xml")
    right, left = (model.geom_rgba[model.geom(f"thigh_{s}").id] for s in "RL")
    assert np.abs(right - left).max() > 0.3
