"""What every gait_envs environment shares: model loading, the control period,
action checking and scaling, and headless rendering."""
from __future__ import annotations

from importlib.resources import as_file, files

import mujoco
import numpy as np
from gymnasium import spaces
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


class BipedEnv(MujocoEnv):
    """MujocoEnv over a packaged model, with actions in [-1, 1] mapped to ctrlrange.

    Actions outside [-1, 1] are clipped; NaN/inf or a wrong shape raise ``ValueError``.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"]}
    model_file: str = ""

    def __init__(self, control_dt: float, observation_space: spaces.Box, render_mode: str | None,
                 width: int, height: int, camera_name: str | None = None):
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
