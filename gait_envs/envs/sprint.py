"""``Sprint20m-v0``: the SLIP biped sprints a fixed distance from rest (thesis Ch. 3)."""
from __future__ import annotations

import mujoco
import numpy as np
from gymnasium import spaces

from gait_envs import _native
from gait_envs.envs.base import BipedEnv
from gait_envs.models import SIDES, SLIP_BIPED
from gait_envs.models.slip import SlipBiped

OBS_SIZE = 20
TIME_LIMIT = 15.0  # s, the default episode length
CONTROL_DT = 0.025  # s, the thesis' 40 Hz nodes
RESET_NOISE_SCALE = 0.005  # rad, uniform noise on the three angles at reset (0: the deterministic rest state)
# Saturation of each observation: far beyond any state short of a fall (which ends the episode),
# finite so that the space is a proper Box.  m, m, m, rad x3, m/s | rad/s x7, m x2, body weights x4, m
OBS_LIMIT = np.array([3.0] * 3 + [np.pi] * 3 + [100.0] * 7 + [3.0] * 2 + [100.0] * 4 + [1000.0])


class SprintEnv(BipedEnv):
    """
    ## Description
    The modified SLIP biped of Celik's dissertation (Chapter 3, Appendix A): a trunk
    on a hip, two telescoping spring legs with point feet, hip torques and axial leg
    forces, and the Marhefka–Orin foot contact of eqs. 3.9–3.13 computed natively.
    From rest, move the trunk's centre of mass past ``distance`` metres (20 m) as
    fast as possible.  The figure of merit is ``info["finish_time"]``; the thesis'
    PD jog takes 6.64 s and its time-optimal sprint 2.79 s.

    ## Action space
    ``Box(-1, 1, (4,), float32)``, held for one control period (``control_dt``,
    25 ms by default: the thesis' 40 Hz nodes) and mapped linearly to the
    actuator ranges (Appendix A bounds, times ``bounds_scale``).  Values outside
    [-1, 1] are clipped; NaN/inf or a wrong shape raise ``ValueError``.

    | Num | Actuator | Range (bounds_scale = 1) | Unit |
    |-----|----------|--------------------------|------|
    | 0 | ``T_R`` right hip torque (+ flexes the hip, − on the trunk) | ±140 | N·m |
    | 1 | ``T_L`` left hip torque | ±140 | N·m |
    | 2 | ``F_R`` right leg axial force (+ extends) | ±400 | N |
    | 3 | ``F_L`` left leg axial force | ±400 | N |

    ## Observation space
    ``Box(-OBS_LIMIT, OBS_LIMIT, (20,), float64)``; values saturate at ±limit:

    | Num | Observation | Limit | Unit |
    |-----|-------------|-------|------|
    | 0 | hip height ``y`` | 3 | m |
    | 1–2 | leg lengths ``l_R``, ``l_L`` | 3 | m |
    | 3 | trunk angle ``theta_t`` (negative = forward lean) | π | rad |
    | 4–5 | hip angles ``theta_R``, ``theta_L`` (positive = flexed) | π | rad |
    | 6–12 | velocities of ``x, y, l_R, l_L, theta_t, theta_R, theta_L`` | 100 | m/s, rad/s |
    | 13–14 | foot heights above the floor (R, L) | 3 | m |
    | 15–18 | ground reaction forces on the feet: x_R, z_R, x_L, z_L | 100 | body weights |
    | 19 | distance the trunk COM still has to go | 1000 | m |

    ## Rewards
    Per step, with terms in ``info["reward_terms"]``:
    ``forward`` = ``forward_reward_weight`` × trunk-COM advance in the step [m];
    ``time`` = −``time_cost`` × control period [s];
    ``ctrl`` = −``ctrl_cost_weight`` × mean(action²) × control period;
    ``fall`` = −``fall_penalty`` on the step that falls.

    ## Starting state
    Rest: zero velocities, leg lengths 1.0 m, trunk upright and legs vertical, plus
    uniform noise in ±``reset_noise_scale`` rad (0.005 by default, so that seeds give
    different starts; 0 gives the thesis' exact rest state, which the jog and the
    optimiser use) on the three angles; both feet at the floor's static penetration,
    trunk COM at x = 0.

    ## Episode end
    Terminates when the trunk COM passes ``distance`` (``info["finish_time"]`` is
    interpolated within the step to the crossing instant) or on a fall: a NaN state,
    hip height outside [0.7, 1.3] m or an angle outside ±π/2 (Appendix A bounds)
    sets ``info["fell"] = True``.  Truncates at ``time_limit`` seconds (15 s; registered
    as ``max_episode_steps=600`` at the default 25 ms period: with another ``time_limit``
    or ``control_dt`` pass ``max_episode_steps`` to ``gym.make`` too).

    ## Arguments
    ``distance`` [m], ``control_dt`` [s], ``bounds_scale`` (scales the actuator
    ranges, thesis §3.4 uses 0.9 and 1.1), ``time_limit`` [s], the reward weights,
    ``reset_noise_scale`` [rad], ``render_mode``, ``width``, ``height``.
    Rendering is offscreen through MuJoCo; headless machines set ``MUJOCO_GL=egl``
    (Debian package ``libegl1``) or ``MUJOCO_GL=osmesa`` (``libosmesa6``).
    """

    model_file = SLIP_BIPED

    def __init__(
        self,
        distance: float = 20.0,
        control_dt: float = CONTROL_DT,
        bounds_scale: float = 1.0,
        time_limit: float = TIME_LIMIT,
        forward_reward_weight: float = 1.0,
        time_cost: float = 1.0,
        ctrl_cost_weight: float = 0.01,
        fall_penalty: float = 10.0,
        reset_noise_scale: float = RESET_NOISE_SCALE,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
    ):
        for name, value in (("distance", distance), ("bounds_scale", bounds_scale)):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        self.reset_noise_scale = self.check_reset_noise(reset_noise_scale)
        self.distance = float(distance)
        self.bounds_scale = float(bounds_scale)
        self.forward_reward_weight = forward_reward_weight
        self.time_cost = time_cost
        self.ctrl_cost_weight = ctrl_cost_weight
        self.fall_penalty = fall_penalty
        super().__init__(control_dt=control_dt, time_limit=time_limit,
                         observation_space=spaces.Box(-OBS_LIMIT, OBS_LIMIT, dtype=np.float64),
                         render_mode=render_mode, width=width, height=height, camera_name="track")
        self.biped = SlipBiped(self.model, self.data)
        self._angle_bounds = self.model.jnt_range[[self.model.joint(n).id for n in ("theta_t", "theta_R", "theta_L")]]
        self._height_bounds = self.model.jnt_range[self.model.joint("l_R").id]  # y shares l's [0.7, 1.3]
        self._finish_time: float | None = None
        self._weight = self.biped.body_weight
        m, b = self.model, self.biped
        grf_slots = [_native.CONTACT_OUT * b.contact_row[s] + k for s in SIDES for k in (0, 1)]
        self._idx = {  # precomputed read-out indices: the step's hot path avoids name look-ups
            "p_obs": b.thesis_index[1:],
            "v": b.dof_index,
            "feet": np.array([b.foot_site[s] for s in SIDES]),
            "grf": np.array(grf_slots),
            "trunk": b.trunk_body,
            "y": m.joint("y").qposadr[0],
            "angles": np.array([m.joint(n).qposadr[0] for n in ("theta_t", "theta_R", "theta_L")]),
        }

    def edit_model(self, model: mujoco.MjModel) -> None:
        model.actuator_ctrlrange[:] *= self.bounds_scale

    # state ----------------------------------------------------------------------------
    def rest_state(self, trunk_angle: float = 0.0, hip_angles=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
        """qpos, qvel at rest: legs 1.0 m, feet at the static penetration, trunk COM at x = 0."""
        m = self.model
        qpos = m.qpos0.copy()
        static_penetration = self.biped.static_penetration(feet=2)
        z_t = m.body_ipos[self.biped.trunk_body][2]
        qpos[m.joint("theta_t").qposadr[0]] = trunk_angle
        for side, angle in zip(SIDES, hip_angles):
            qpos[m.joint(f"theta_{side}").qposadr[0]] = angle
            qpos[m.joint(f"l_{side}").qposadr[0]] = 1.0
        qpos[m.joint("y").qposadr[0]] = min(np.cos(hip_angles[0]), np.cos(hip_angles[1])) - static_penetration
        qpos[m.joint("x").qposadr[0]] = z_t * np.sin(trunk_angle)  # trunk COM x = x - z_t sin(theta_t) = 0
        return qpos, np.zeros(m.nv)

    def reset_model(self):
        noise = self.np_random.uniform(-self.reset_noise_scale, self.reset_noise_scale, size=3)
        qpos, qvel = self.rest_state(noise[0], (noise[1], noise[2]))
        self.set_state(qpos, qvel)
        self._finish_time = None
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        d, idx = self.data, self._idx
        obs = np.concatenate([
            d.qpos[idx["p_obs"]],
            d.qvel[idx["v"]],
            d.site_xpos[idx["feet"], 2],
            d.userdata[idx["grf"]] / self._weight,
            [self.distance - d.xipos[idx["trunk"], 0]],
        ])
        return np.clip(obs, -OBS_LIMIT, OBS_LIMIT, out=obs)

    # step hooks (the loop is BipedEnv.step) ---------------------------------------------
    def _forward_position(self) -> float:
        return float(self.data.xipos[self._idx["trunk"], 0])

    def _finished(self, x_before: float, x_after: float, t_before: float) -> bool:
        """Past ``distance``: ``finish_time`` is interpolated within the step to the crossing."""
        if not x_after >= self.distance:
            return False
        frac = (self.distance - x_before) / (x_after - x_before)
        self._finish_time = t_before + frac * (self.data.time - t_before)
        return True

    def _reward_terms(self, action: np.ndarray, advance: float, fell: bool) -> dict[str, float]:
        dt = self.dt
        return {
            "forward": self.forward_reward_weight * (advance if np.isfinite(advance) else 0.0),
            "time": -self.time_cost * dt,
            "ctrl": -self.ctrl_cost_weight * float(action @ action) / action.size * dt,
            "fall": -self.fall_penalty if fell else 0.0,
        }

    def _step_info(self, advance: float) -> dict:
        x = self._forward_position()
        return {"trunk_com_x": x if np.isfinite(x) else float("nan"), "finished": self._finish_time is not None,
                "finish_time": self._finish_time}

    def _fell(self) -> bool:
        """NaN state, or hip height / angles outside Appendix A's bounds."""
        q = self.data.qpos
        if not (np.isfinite(q).all() and np.isfinite(self.data.qvel).all()):
            return True
        y_lo, y_hi = self._height_bounds
        if not y_lo <= q[self._idx["y"]] <= y_hi:
            return True
        angles = q[self._idx["angles"]]
        return bool((angles < self._angle_bounds[:, 0]).any() or (angles > self._angle_bounds[:, 1]).any())

    def _get_reset_info(self):
        return {"time": 0.0, "fell": False, "finished": False, "finish_time": None}
