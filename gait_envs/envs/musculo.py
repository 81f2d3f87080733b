"""``MaxSpeed-v0`` and ``Walk-v0``: the 16-muscle musculoskeletal biped (thesis Ch. 4-6)."""
from __future__ import annotations

import mujoco
import numpy as np
from gymnasium import spaces

from gait_envs import energy
from gait_envs.envs.base import BipedEnv
from gait_envs.envs.muscle_lines import muscle_markers
from gait_envs.models.musculo import JOINTS, MUSCULO_BIPED, SIDES, MusculoBiped, set_contact_points, standing_state

LEG_JOINTS = JOINTS[3:]
OBS_SIZE = 2 + 6 + 9 + 3 * 16 + 4
# Saturation limits of the observation (docstring table), so the space is bounded.
OBS_LIMIT = np.array([3.0] + [np.pi] * 7 + [100.0] * 9 + [1.0] * 16 + [3.0] * 16 + [5.0] * 16 + [100.0] * 4)
EFFORTS = ("activation", "mechanical", "metabolic")
RESET_NOISE_SCALE = 0.005  # rad, uniform noise on the trunk and leg angles at reset (0: standing exactly still)


class MusculoEnv(BipedEnv):
    """Shared part of the musculoskeletal-biped tasks (see ``MaxSpeedEnv``, ``WalkEnv``)."""

    model_file = MUSCULO_BIPED
    contact_variant = "walk"

    def __init__(self, *, control_dt: float, time_limit: float, fall_penalty: float, alive_bonus: float,
                 reset_noise_scale: float, initial_activation: float, min_hip_height: float,
                 max_trunk_angle: float, render_mode: str | None, width: int, height: int):
        for name, value in (("min_hip_height", min_hip_height), ("max_trunk_angle", max_trunk_angle)):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not 0.01 <= initial_activation <= 1:
            raise ValueError(f"initial_activation must lie in [0.01, 1], got {initial_activation!r}")
        self.reset_noise_scale = self.check_reset_noise(reset_noise_scale)
        self.fall_penalty = float(fall_penalty)
        self.alive_bonus = float(alive_bonus)
        self.initial_activation = float(initial_activation)
        self.min_hip_height = float(min_hip_height)
        self.max_trunk_angle = float(max_trunk_angle)
        self.initial_state: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        super().__init__(control_dt=control_dt, time_limit=time_limit,
                         observation_space=spaces.Box(-OBS_LIMIT, OBS_LIMIT, dtype=np.float64),
                         render_mode=render_mode, width=width, height=height, camera_name="track")
        self.biped = MusculoBiped(self.model, self.data)
        self._leg_dofs = np.array([self.model.joint(n).dofadr[0] for n in LEG_JOINTS])
        self._leg_qpos = np.array([self.model.joint(n).qposadr[0] for n in LEG_JOINTS])
        self._hip_x = self.model.joint("x").qposadr[0]

    def edit_model(self, model: mujoco.MjModel) -> None:
        set_contact_points(model, self.contact_variant)

    # state ----------------------------------------------------------------------------
    def check_state(self, state) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validates an initial state (qpos, qvel, act)."""
        try:
            qpos, qvel, act = (np.asarray(s, dtype=np.float64) for s in state)
        except (TypeError, ValueError) as err:
            raise ValueError(f"initial state must be (qpos, qvel, act) arrays, got {state!r}") from err
        m = self.model
        for name, value, size in (("qpos", qpos, m.nq), ("qvel", qvel, m.nv), ("act", act, m.na)):
            if value.shape != (size,):
                raise ValueError(f"initial {name} must have shape ({size},), got {value.shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"initial {name} contains NaN or inf: {value.tolist()}")
        return qpos, qvel, act

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """``options={"initial_state": (qpos, qvel, act)}`` starts from that state (e.g. a
        reflex-controlled gait) and keeps it for later resets; ``None`` there restores the
        default standing start."""
        if options and "initial_state" in options:
            state = options["initial_state"]
            self.initial_state = None if state is None else self.check_state(state)
        return super().reset(seed=seed, options=options)

    def reset_model(self):
        if self.initial_state is not None:
            qpos, qvel, act = (s.copy() for s in self.initial_state)
        else:
            noise = self.np_random.uniform(-self.reset_noise_scale, self.reset_noise_scale, size=7)
            qpos, qvel, act = standing_state(self.model, self.initial_activation, noise[0], leg_angles=noise[1:])
        self.set_state(qpos, qvel)
        self.data.act[:] = act
        p = self.biped.params
        self.data.ctrl[self.model.actuator_ctrladr[p.actuator]] = act[self.model.actuator_actadr[p.actuator] + 1]
        mujoco.mj_forward(self.model, self.data)
        self._start_x = float(self.biped.hip_position[0])
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        b, d = self.biped, self.data
        p = b.params
        grf = np.concatenate([b.contact_force(s) for s in SIDES]) / b.body_weight
        obs = np.concatenate([
            [b.hip_position[1], b.trunk_angle], d.qpos[self._leg_qpos], d.qvel,
            b.activations, b.fiber_lengths / p.l_opt, b.muscle_forces / p.f_max, grf,
        ])
        return np.clip(obs, -OBS_LIMIT, OBS_LIMIT)

    # step hooks (the loop is BipedEnv.step) ---------------------------------------------
    def _forward_position(self) -> float:
        return float(self.data.qpos[self._hip_x])

    def _fell(self) -> bool:
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))
                and np.all(np.isfinite(self.data.act))):
            return True
        return bool(self.biped.hip_position[1] < self.min_hip_height or abs(self.biped.trunk_angle) > self.max_trunk_angle)

    def _step_info(self, advance: float) -> dict:
        elapsed, hip_x = float(self.data.time), self._forward_position()
        return {
            "speed": advance / self.dt if np.isfinite(advance) else float("nan"),
            "average_speed": (hip_x - self._start_x) / elapsed if elapsed > 0 and np.isfinite(hip_x) else 0.0,
        }

    def _get_reset_info(self):
        return {"time": 0.0, "fell": False, "speed": 0.0, "average_speed": 0.0}

    # rendering ------------------------------------------------------------------------
    def render(self):
        """The scene plus a visual-only line per muscle, coloured by activation (``muscle_lines``)."""
        if self.render_mode is not None:
            viewer = self.mujoco_renderer._get_viewer(self.render_mode)  # Gymnasium's only hook for extra geoms
            for marker in muscle_markers(self.model, self.data, self.biped.muscle_names, self.biped.activations):
                viewer.add_marker(**marker)
        return super().render()


_COMMON_DOC = """
    ## Action space
    ``Box(-1, 1, (16,), float32)``: the excitations u of ``SOL, TA, GAS, VAS, HAM, RF,
    GLU, HFL`` (right leg, then left), mapped linearly to [0.01, 1] and held for one
    control period (``control_dt``, 10 ms by default).  Values outside [-1, 1] are
    clipped; NaN/inf or a wrong shape raise ``ValueError``.

    ## Observation space
    ``Box(-OBS_LIMIT, OBS_LIMIT, (69,), float64)``; values saturate at ±limit:

    | Num | Observation | Limit | Unit |
    |-----|-------------|-------|------|
    | 0 | hip height ``y`` | 3 | m |
    | 1 | trunk angle ``theta_t`` (negative = forward lean) | π | rad |
    | 2-7 | ``hip_R, knee_R, ankle_R, hip_L, knee_L, ankle_L`` (plantarflexion, knee flexion, hip extension negative) | π | rad |
    | 8-16 | velocities of ``x, y, theta_t`` and the six leg joints | 100 | m/s, rad/s |
    | 17-32 | muscle activations a (actuator order) | 1 | - |
    | 33-48 | fibre lengths l_CE / l_opt | 3 | - |
    | 49-64 | musculotendon forces F_MT / F_max | 5 | - |
    | 65-68 | ground reaction forces on the feet: x_R, z_R, x_L, z_L | 100 | body weights |

    ## Starting state
    ``reset(options={"initial_state": (qpos, qvel, act)})`` starts from a given state
    (e.g. one of a reflex-controlled gait; act = [l_CE, a] per muscle) and keeps it for
    later resets.  By default: standing still, legs straight and feet flat at their
    static penetration, every muscle at ``initial_activation`` and its equilibrium fibre
    length, with uniform noise in ±``reset_noise_scale`` rad on the trunk and leg angles
    (0.005 by default, so that seeds give different starts; 0 stands exactly still).

    ## Episode end
    Terminates on a fall: a non-finite state, hip height below ``min_hip_height`` or
    |trunk angle| above ``max_trunk_angle`` (``info["fell"]``).  Truncates at
    ``time_limit`` seconds (registered as ``max_episode_steps`` at the default 10 ms
    period: with another ``time_limit`` or ``control_dt`` pass ``max_episode_steps`` to
    ``gym.make`` too).  ``info`` also has ``time``, ``speed`` (hip speed over the
    step) and ``average_speed`` (since the reset) in m/s.

    ## Rendering
    Each muscle is drawn as a visual-only line from a schematic origin to its insertion,
    blue at activation 0 to red at 1 (``gait_envs.envs.muscle_lines``); the right leg is
    blue, the left orange, its muscle lines fainter.  The MJCF's tendon paths are a
    computational device at 1/1000 scale (gear 1000): ``data.ten_length`` reads about
    1 m and ``data.actuator_length`` about 1000 for every muscle; only changes of
    ``actuator_length`` are physical [m] (l_MT = l_MT0 + rho (actuator_length -
    actuator_length0), ``MusculoBiped.musculotendon_length``).
"""


class MaxSpeedEnv(MusculoEnv):
    __doc__ = """
    ## Description
    The musculoskeletal biped of Celik's dissertation (Chapter 5, Appendix B): seven
    segments, nine degrees of freedom, sixteen Hill-type muscles with compliant tendons
    and He et al. activation dynamics, computed natively; the foot touches the floor at
    the heel and the ball (eqs. 5.8/5.9).  Run as fast as possible on flat ground: the
    thesis' optimal-control sprint reaches 6.10 m/s average hip speed (eq. 5.10).
""" + _COMMON_DOC + """
    ## Rewards
    Per step, with terms in ``info["reward_terms"]``:
    ``forward`` = ``forward_reward_weight`` × hip advance in the step [m] (summed: the
    distance, i.e. the eq. 5.10 average speed times the time);
    ``alive`` = ``alive_bonus`` × control period [s];
    ``ctrl`` = −``ctrl_cost_weight`` × mean(u²) × control period;
    ``fall`` = −``fall_penalty`` on the step that falls.

    ## Arguments
    ``control_dt`` [s], ``time_limit`` [s], the reward weights, ``reset_noise_scale``
    [rad], ``initial_activation``, ``min_hip_height`` [m], ``max_trunk_angle`` [rad],
    ``render_mode``, ``width``, ``height``.
    """

    contact_variant = "sprint"

    def __init__(self, control_dt: float = 0.01, time_limit: float = 5.0, forward_reward_weight: float = 1.0,
                 alive_bonus: float = 0.0, ctrl_cost_weight: float = 0.01, fall_penalty: float = 10.0,
                 reset_noise_scale: float = RESET_NOISE_SCALE, initial_activation: float = 0.05,
                 min_hip_height: float = 0.6, max_trunk_angle: float = 1.0,
                 render_mode: str | None = None, width: int = 640, height: int = 480):
        self.forward_reward_weight = float(forward_reward_weight)
        self.ctrl_cost_weight = float(ctrl_cost_weight)
        super().__init__(control_dt=control_dt, time_limit=time_limit, fall_penalty=fall_penalty,
                         alive_bonus=alive_bonus, reset_noise_scale=reset_noise_scale,
                         initial_activation=initial_activation, min_hip_height=min_hip_height,
                         max_trunk_angle=max_trunk_angle, render_mode=render_mode, width=width, height=height)

    def _reward_terms(self, action: np.ndarray, advance: float, fell: bool) -> dict[str, float]:
        u = self.action_to_ctrl(action)
        return {
            "forward": self.forward_reward_weight * (advance if np.isfinite(advance) else 0.0),
            "alive": 0.0 if fell else self.alive_bonus * self.dt,
            "ctrl": -self.ctrl_cost_weight * float(np.mean(u**2)) * self.dt,
            "fall": -self.fall_penalty if fell else 0.0,
        }


class WalkEnv(MusculoEnv):
    __doc__ = """
    ## Description
    The musculoskeletal biped of Celik's dissertation (Chapter 4, Appendix B) with 11
    contact points per foot: walk at ``target_speed`` (1.306 m/s, Kadaba et al.) with
    the cost of eq. 4.3, J = w1 ε + w2 mean(θ_t[deg]²) + w3 mean over feet of GRF_y[BW]⁴.
""" + _COMMON_DOC + """
    ## Rewards
    Per step, with terms in ``info["reward_terms"]``; integrands are sampled at the end
    of the control period and multiplied by it (dt), so an episode sums to time integrals:
    ``speed`` = −``speed_weight`` × (hip speed − ``target_speed``)² × dt (the thesis
    constrains the average speed instead);
    ``effort`` = −w1 × ε × dt, ``effort`` selecting ε1 (eq. 4.4, volume-weighted mean a²),
    ε2 (eq. 4.5, Σ|τ ω| over the six leg joints, muscle plus passive moments, / (m_body
    target_speed), J/(kg m) per s) or ε3 (eq. 4.7, Umberger 2010 metabolic rate incl.
    1.2 W/kg basal, / target_speed);
    ``trunk`` = −w2 × θ_t[deg]² × dt;
    ``grf`` = −w3 × ½ (GRF_y,R⁴ + GRF_y,L⁴) [BW] × dt;
    ``alive`` = ``alive_bonus`` × dt; ``fall`` = −``fall_penalty`` on the step that falls.
    ``info`` also has ``metabolic_rate`` [W/kg] and each effort integrand under ``efforts``.

    ## Arguments
    ``target_speed`` [m/s], ``effort`` (``"activation"``, ``"mechanical"`` or
    ``"metabolic"``), ``w1``, ``w2``, ``w3`` (the thesis uses 0 or 1), ``speed_weight``,
    ``control_dt`` [s], ``time_limit`` [s], ``alive_bonus``, ``fall_penalty``,
    ``reset_noise_scale`` [rad], ``initial_activation``, ``min_hip_height`` [m],
    ``max_trunk_angle`` [rad], ``render_mode``, ``width``, ``height``.
    """

    contact_variant = "walk"

    def __init__(self, target_speed: float = 1.306, effort: str = "activation", w1: float = 1.0, w2: float = 0.0,
                 w3: float = 0.0, speed_weight: float = 1.0, control_dt: float = 0.01, time_limit: float = 10.0,
                 alive_bonus: float = 1.0, fall_penalty: float = 10.0, reset_noise_scale: float = RESET_NOISE_SCALE,
                 initial_activation: float = 0.05, min_hip_height: float = 0.6, max_trunk_angle: float = 1.0,
                 render_mode: str | None = None, width: int = 640, height: int = 480):
        if effort not in EFFORTS:
            raise ValueError(f"effort must be one of {EFFORTS}, got {effort!r}")
        if not np.isfinite(target_speed) or target_speed <= 0:
            raise ValueError(f"target_speed must be a positive speed in m/s, got {target_speed!r}")
        for name, value in (("w1", w1), ("w2", w2), ("w3", w3), ("speed_weight", speed_weight)):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite weight >= 0, got {value!r}")
        self.target_speed = float(target_speed)
        self.effort = effort
        self.w1, self.w2, self.w3 = float(w1), float(w2), float(w3)
        self.speed_weight = float(speed_weight)
        self._efforts: dict[str, float] = {}
        super().__init__(control_dt=control_dt, time_limit=time_limit, fall_penalty=fall_penalty,
                         alive_bonus=alive_bonus, reset_noise_scale=reset_noise_scale,
                         initial_activation=initial_activation, min_hip_height=min_hip_height,
                         max_trunk_angle=max_trunk_angle, render_mode=render_mode, width=width, height=height)

    def efforts(self) -> dict[str, float]:
        """The three effort integrands of eqs. 4.4, 4.5, 4.7 at the current state."""
        b, p, d = self.biped, self.biped.params, self.data
        torque = d.qfrc_actuator[self._leg_dofs] + d.qfrc_spring[self._leg_dofs] + d.qfrc_damper[self._leg_dofs]
        metabolic = energy.whole_body_rate(self.model, d, p)
        return {
            "activation": energy.activation_effort_rate(b.activations, p.f_max, p.l_opt),
            "mechanical": energy.joint_power(torque, d.qvel[self._leg_dofs]) / (b.body_mass * self.target_speed),
            "metabolic": metabolic / self.target_speed,
            "metabolic_rate": metabolic,
        }

    def _reward_terms(self, action: np.ndarray, advance: float, fell: bool) -> dict[str, float]:
        dt = self.dt
        if fell:
            efforts = dict.fromkeys(("activation", "mechanical", "metabolic", "metabolic_rate"), 0.0)
            trunk_deg, grf = 0.0, np.zeros(2)
        else:
            efforts = self.efforts()
            trunk_deg = np.degrees(self.biped.trunk_angle)
            grf = np.array([self.biped.contact_force(s)[1] for s in SIDES]) / self.biped.body_weight
        self._efforts = efforts  # for _step_info
        speed = advance / dt if np.isfinite(advance) else 0.0
        return {
            "speed": -self.speed_weight * (speed - self.target_speed) ** 2 * dt,
            "effort": -self.w1 * efforts[self.effort] * dt,
            "trunk": -self.w2 * float(trunk_deg) ** 2 * dt,
            "grf": -self.w3 * 0.5 * float(np.sum(grf**4)) * dt,
            "alive": 0.0 if fell else self.alive_bonus * dt,
            "fall": -self.fall_penalty if fell else 0.0,
        }

    def _step_info(self, advance: float) -> dict:
        efforts = self._efforts
        return {**super()._step_info(advance), "metabolic_rate": efforts["metabolic_rate"],
                "efforts": {k: efforts[k] for k in EFFORTS}}
