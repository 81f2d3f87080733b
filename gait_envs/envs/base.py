"""What every gait_envs environment shares: model loading, the control period,
action checking and scaling, the step loop, and headless-safe rendering."""
from __future__ import annotations

import os
import sys
from importlib.resources import as_file, files

import mujoco
import numpy as np
from gymnasium import error, spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from gait_envs.models import load_model

DEFAULT_CAMERA = {"trackbodyid": 1, "distance": 4.0, "elevation": -5.0, "azimuth": 90.0, "lookat": np.array([0.0, 0.0, 0.8])}


def frame_skip_for(model: mujoco.MjModel, control_dt: float) -> int:
    """Integrator steps per control period; the period must be a whole number of them."""
    if not np.isfinite(control_dt) or control_dt <= 0:
        raise ValueError(f"control_dt must be a positive number of seconds, got {control_dt!r}")
    steps = control_dt / model.opt.timestep
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ValueError(
            f"control_dt={control_dt!r} s is not a whole multiple of the model timestep "
            f"{model.opt.timestep} s"
        )
    return int(round(steps))


class RenderingUnavailable(error.DependencyNotInstalled):
    """The requested ``render_mode`` needs a display or an offscreen GL that this process lacks."""


HEADLESS_HINT = ("set MUJOCO_GL=egl (Debian: libegl1, libgl1-mesa-dri) or MUJOCO_GL=osmesa (libosmesa6) "
                 "before importing mujoco, or provide a display (DISPLAY, e.g. through xvfb-run)")


def gl_backend() -> str:
    """The GL backend mujoco chose at import from ``MUJOCO_GL`` (``glfw``, ``egl``, ``osmesa``, ...)."""
    return mujoco.GLContext.__module__.split(".")[-1] if hasattr(mujoco, "GLContext") else "none"


def check_rendering(render_mode: str | None) -> None:
    """Raises ``RenderingUnavailable`` before GLFW is touched when ``render_mode`` cannot work:
    ``human`` needs a display; offscreen modes through GLFW (no ``MUJOCO_GL``) need one too on Linux."""
    if render_mode is None:
        return
    headless = sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if not headless:
        return
    if render_mode == "human":
        raise RenderingUnavailable(f"render_mode='human' needs a display and none is set (DISPLAY is empty); "
                                   f"render offscreen with render_mode='rgb_array': {HEADLESS_HINT}")
    if gl_backend() == "glfw":
        raise RenderingUnavailable(f"render_mode={render_mode!r} on a machine without a display: {HEADLESS_HINT}")


class BipedEnv(MujocoEnv):
    """MujocoEnv over a packaged model, with actions in [-1, 1] mapped to ctrlrange, and
    one step loop: hold the action for ``frame_skip`` integrator steps, then ask the
    subclass's hooks for the progress coordinate, the fall test, the reward terms, the
    finish test and extra ``info``.

    Actions outside [-1, 1] are clipped; NaN/inf or a wrong shape raise ``ValueError``.
    Episodes truncate at ``time_limit`` seconds (registered with Gymnasium as
    ``max_episode_steps`` for the default ``control_dt``).
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"]}
    model_file: str = ""

    def __init__(self, *, control_dt: float, time_limit: float, observation_space: spaces.Box,
                 render_mode: str | None, width: int, height: int, camera_name: str | None = None):
        if not np.isfinite(time_limit) or time_limit <= 0:
            raise ValueError(f"time_limit must be a positive number, got {time_limit!r}")
        check_rendering(render_mode)
        self.time_limit = float(time_limit)
        self._loaded = load_model(self.model_file)  # compiled once; _initialize_simulation hands it over
        frame_skip = frame_skip_for(self._loaded, control_dt)
        self.metadata = dict(self.metadata, render_fps=int(np.round(1.0 / (self._loaded.opt.timestep * frame_skip))))
        with as_file(files("gait_envs.assets") / self.model_file) as path:
            MujocoEnv.__init__(
                self, str(path), frame_skip, observation_space, render_mode=render_mode,
                width=width, height=height, camera_name=camera_name,
                default_camera_config=None if camera_name else DEFAULT_CAMERA,
            )
        self._ctrl_low = self.model.actuator_ctrlrange[:, 0].copy()
        self._ctrl_high = self.model.actuator_ctrlrange[:, 1].copy()

    # MujocoEnv hooks ----------------------------------------------------------------
    def _initialize_simulation(self):
        model, self._loaded = self._loaded, None
        self.edit_model(model)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    def edit_model(self, model: mujoco.MjModel) -> None:
        """Task-level model edits (e.g. scaled actuator bounds); none by default."""

    def _set_action_space(self):
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        return self.action_space

    # actions ------------------------------------------------------------------------
    def check_action(self, action) -> np.ndarray:
        """Validates an action and returns it clipped to [-1, 1] as float64."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.model.nu,):
            raise ValueError(f"action must have shape ({self.model.nu},), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or inf: {a.tolist()}")
        return np.clip(a, -1.0, 1.0)

    def action_to_ctrl(self, action: np.ndarray) -> np.ndarray:
        """Maps [-1, 1] to the actuators' ctrlrange (physical units)."""
        return self._ctrl_low + 0.5 * (action + 1.0) * (self._ctrl_high - self._ctrl_low)

    def ctrl_to_action(self, ctrl: np.ndarray) -> np.ndarray:
        """Inverse of ``action_to_ctrl``."""
        return 2.0 * (np.asarray(ctrl) - self._ctrl_low) / (self._ctrl_high - self._ctrl_low) - 1.0

    def check_reset_noise(self, scale: float) -> float:
        if not np.isfinite(scale) or scale < 0:
            raise ValueError(f"reset_noise_scale must be >= 0, got {scale!r}")
        return float(scale)

    # the step loop ----------------------------------------------------------------------
    def step(self, action):
        a = self.check_action(action)
        x_before, t_before = self._forward_position(), float(self.data.time)
        self.data.ctrl[:] = self.action_to_ctrl(a)
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        mujoco.mj_forward(self.model, self.data)  # read-outs (contact forces, muscle forces) at the new state
        x_after = self._forward_position()
        advance = x_after - x_before  # NaN after a blow-up
        fell = self._fell()
        finished = not fell and self._finished(x_before, x_after, t_before)
        terms = self._reward_terms(a, advance, fell)
        obs = self._get_obs()
        if fell:
            obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)
        terminated = fell or finished
        truncated = not terminated and self.data.time >= self.time_limit - 1e-9
        info = {"reward_terms": terms, "time": float(self.data.time), "fell": bool(fell), **self._step_info(advance)}
        if self.render_mode == "human":
            self.render()
        return obs, float(sum(terms.values())), bool(terminated), truncated, info

    # hooks of the step loop ---------------------------------------------------------------
    def _forward_position(self) -> float:
        """The coordinate whose advance is the task's progress [m]."""
        raise NotImplementedError

    def _fell(self) -> bool:
        """Whether the state just reached ends the episode as a fall."""
        raise NotImplementedError

    def _finished(self, x_before: float, x_after: float, t_before: float) -> bool:
        """Whether the task was completed in this step (none by default)."""
        return False

    def _reward_terms(self, action: np.ndarray, advance: float, fell: bool) -> dict[str, float]:
        """The step's reward terms; the reward is their sum."""
        raise NotImplementedError

    def _step_info(self, advance: float) -> dict:
        """Task-specific ``info`` entries beside ``reward_terms``, ``time`` and ``fell``."""
        return {}
