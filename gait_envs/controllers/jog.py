"""Raibert-style PD "jog" of the SLIP biped: the thesis' initial guess (§3.2.5).

Celik produced the optimiser's initial guess with "a three-phase PD control
scheme similar to that described by Raibert (1986)": (i) servo the trunk upright
in single stance, (ii) servo the swing leg to a desired angle, (iii) sweep the
contact leg and contract the swing leg for clearance.  ``JogController`` does
this from the ``Sprint20m-v0`` observation, one decision per 25 ms control
period, and ``run_jog`` rolls it out through ``env.step`` so the jog is exactly
an environment episode.  The trajectory comes back as a ``JogResult`` whose
``solution()`` is the common ``solution.npz`` content.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import gymnasium as gym
import mujoco
import numpy as np

from gait_envs.models import SLIP_BIPED
from gait_envs.models.slip import SIDES

# Sprint20m-v0 observation indices (see SprintEnv's docstring).
_OBS_LEG_LENGTH = {"R": 1, "L": 2}
_OBS_TRUNK_ANGLE = 3
_OBS_HIP_ANGLE = {"R": 4, "L": 5}
_OBS_HIP_SPEED = 6
_OBS_LEG_RATE = {"R": 8, "L": 9}
_OBS_TRUNK_RATE = 10
_OBS_HIP_RATE = {"R": 11, "L": 12}
_OBS_GRF_Z = {"R": 16, "L": 18}

STANCE, SWING = "stance", "swing"


@dataclass(frozen=True)
class JogConfig:
    """Gains and targets of the PD jog (units in the comments).  The defaults were tuned with
    ``python -m gait_envs.studies.jog_tune`` towards the thesis' jog: 20 m in 6.64 s with a top
    speed of about 4.3 m/s well before the line (docs/model-notes.md, "PD jog")."""

    # (i) trunk posture, by the stance hip torque
    trunk_kp: float = 384.0  # N m/rad, trunk angle -> stance hip torque
    trunk_kd: float = 40.0  # N m s/rad, trunk angular rate -> stance hip torque
    # (ii) swing-leg placement (Raibert): land half a stance ahead of the hip, less a speed correction
    swing_kp: float = 178.8  # N m/rad, swing hip angle error -> hip torque
    swing_kd: float = 15.92  # N m s/rad
    target_speed: float = 4.886  # m/s, the speed the foot placement servoes to
    speed_gain: float = 0.1228  # m of foot-placement shift per m/s of speed shortfall
    max_placement_offset: float = 0.2021  # m, cap on that shift (it sets the acceleration)
    stance_time_guess: float = 0.2  # s, stance duration assumed before one is measured
    max_touchdown_angle: float = 0.5773  # rad, cap on the touchdown hip angle
    # (iii) stance-leg sweep and thrust, swing-leg retraction
    start_sweep: float = 21.46  # N m, stance-hip extension torque of the first stance (falls forward from rest)
    start_sweep_time: float = 0.1924  # s, how long the first stance sweeps
    stance_kp: float = 2262.0  # N/m, virtual stance-leg stiffness added to the leg spring
    stance_length: float = 0.975  # m, rest length of that virtual spring
    thrust: float = 301.5  # N, extra stance-leg force for the push-off
    thrust_angle: float = 0.1144  # rad, the push-off starts once the extending stance leg is behind this hip angle
    swing_length: float = 0.8119  # m, retracted swing-leg length (foot clearance)
    touchdown_length: float = 0.9734  # m, swing-leg length for the landing
    extend_angle: float = 0.2461  # rad, hip flexion past which the swing leg re-extends
    swing_leg_kp: float = 800.0  # N/m, swing-leg length feedback on top of the spring feedforward
    # phase detection
    # output: commands stay this fraction inside the actuator ranges, so the jog, as the optimiser's
    # initial guess, has no control on a bound (an interior-point solver moves such a variable
    # only by tiny steps; with 7-9 % of leg forces saturated IPOPT barely shortened t_f)
    ctrl_margin: float = 0.97  # of the actuator range
    contact_threshold: float = 0.02  # body weights, vertical GRF that marks a contact
    min_swing_time: float = 0.1  # s, a swing shorter than this cannot end in a touchdown

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not np.isfinite(value):
                raise ValueError(f"JogConfig.{name} must be finite, got {value!r}")
        if not 0 < self.ctrl_margin <= 1:
            raise ValueError(f"JogConfig.ctrl_margin must be in (0, 1], got {self.ctrl_margin!r}")
        for name in ("stance_time_guess", "min_swing_time", "swing_length", "touchdown_length", "stance_length"):
            if getattr(self, name) <= 0:
                raise ValueError(f"JogConfig.{name} must be positive, got {getattr(self, name)!r}")


class JogController:
    """Event-based PD controller: Sprint20m-v0 observation in, actuator controls (N m, N) out.

    Each leg is in stance (loaded foot) or swing.  The stance hip holds the trunk
    upright; the swing leg that lands next servoes to the Raibert touchdown angle,
    the other swing leg mirrors the stance (or landing) leg, scissor-fashion.
    """

    def __init__(self, model: mujoco.MjModel, config: JogConfig, control_dt: float):
        if not (np.isfinite(control_dt) and control_dt > 0):
            raise ValueError(f"control_dt must be a positive number of seconds, got {control_dt!r}")
        self.config = config
        self.control_dt = float(control_dt)
        self.ctrl_low = model.actuator_ctrlrange[:, 0].copy()
        self.ctrl_high = model.actuator_ctrlrange[:, 1].copy()
        leg = model.joint("l_R")
        self.leg_stiffness = float(model.jnt_stiffness[leg.id])  # N/m, the leg spring of the MJCF
        self.leg_rest_length = float(model.qpos_spring[leg.qposadr[0]])  # m
        self.reset()

    def reset(self) -> None:
        # From rest the right leg stands and the left leg starts the first swing.
        self.phase = {"R": STANCE, "L": SWING}
        self.phase_time = {"R": 0.0, "L": 0.0}
        self.time = 0.0
        self.next_lander = "L"
        self.stance_time = self.config.stance_time_guess

    def _update_phases(self, obs: np.ndarray) -> None:
        c = self.config
        self.time += self.control_dt
        for side in SIDES:
            self.phase_time[side] += self.control_dt
            loaded = obs[_OBS_GRF_Z[side]] > c.contact_threshold
            if self.phase[side] == SWING and loaded and self.phase_time[side] >= c.min_swing_time:
                self.phase[side], self.phase_time[side] = STANCE, 0.0
                self.next_lander = _other(side)
            elif self.phase[side] == STANCE and not loaded:
                if self.time > self.phase_time[side] + self.control_dt:  # a full stance, not the start
                    self.stance_time = self.phase_time[side]
                self.phase[side], self.phase_time[side] = SWING, 0.0

    def touchdown_angle(self, speed: float) -> float:
        """Raibert foot placement: the hip angle that puts the foot v T_stance / 2 ahead
        of the hip (the neutral point) less a capped shift for a speed shortfall."""
        c = self.config
        shift = np.clip(c.speed_gain * (c.target_speed - speed), -c.max_placement_offset, c.max_placement_offset)
        reach = 0.5 * speed * self.stance_time - shift
        angle = np.arcsin(np.clip(reach / c.touchdown_length, -1.0, 1.0))
        return float(np.clip(angle, -c.max_touchdown_angle, c.max_touchdown_angle))

    def _leg_force_for(self, length_ref: float, length: float, gain: float) -> float:
        """Leg force that holds ``length_ref`` against the leg spring, plus feedback."""
        return self.leg_stiffness * (length_ref - self.leg_rest_length) + gain * (length_ref - length)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        c = self.config
        self._update_phases(obs)
        angle = {s: obs[_OBS_HIP_ANGLE[s]] for s in SIDES}
        angle_rate = {s: obs[_OBS_HIP_RATE[s]] for s in SIDES}
        length = {s: obs[_OBS_LEG_LENGTH[s]] for s in SIDES}
        length_rate = {s: obs[_OBS_LEG_RATE[s]] for s in SIDES}
        target = self.touchdown_angle(obs[_OBS_HIP_SPEED])
        stance = [s for s in SIDES if self.phase[s] == STANCE]
        torque = dict.fromkeys(SIDES, 0.0)
        force = dict.fromkeys(SIDES, 0.0)
        for side in SIDES:
            if self.phase[side] == SWING:
                other = _other(side)
                leading = side == self.next_lander and self.phase[other] == SWING
                angle_ref = target if leading else -angle[other]
                torque[side] = float(np.clip(c.swing_kp * (angle_ref - angle[side]) - c.swing_kd * angle_rate[side],
                                             self.ctrl_low[0], self.ctrl_high[0]))
                extend = leading or angle[side] > c.extend_angle
                length_ref = c.touchdown_length if extend else c.swing_length
                force[side] = self._leg_force_for(length_ref, length[side], c.swing_leg_kp)
            else:
                force[side] = c.stance_kp * (c.stance_length - length[side])
                if length_rate[side] > 0.0 and angle[side] < c.thrust_angle:
                    force[side] += c.thrust
                # A stance leg pushes, never pulls: spring plus actuator stay compressive.
                force[side] = max(force[side], self.leg_stiffness * (length[side] - self.leg_rest_length))
        if stance:
            # The stance hip torque holds the trunk upright and cancels the swing torque's
            # reaction on the trunk; in double stance the legs share it.
            trunk = c.trunk_kp * obs[_OBS_TRUNK_ANGLE] + c.trunk_kd * obs[_OBS_TRUNK_RATE]
            swing_reaction = sum(torque[s] for s in SIDES if s not in stance)
            for side in stance:
                torque[side] = (trunk - swing_reaction) / len(stance)
            if self.time <= c.start_sweep_time and "R" in stance:
                torque["R"] -= c.start_sweep
        margin = c.ctrl_margin
        return np.clip(np.array([torque["R"], torque["L"], force["R"], force["L"]]), margin * self.ctrl_low,
                       margin * self.ctrl_high)


def _other(side: str) -> str:
    return "L" if side == "R" else "R"


@dataclass
class JogResult:
    """A PD jog as node arrays, one node per control period (MuJoCo qpos/qvel order)."""

    t: np.ndarray  # s, node times, shape (N,)
    qpos: np.ndarray  # (N, nq)
    qvel: np.ndarray  # (N, nv)
    ctrl: np.ndarray  # N m, N: controls held over each interval, shape (N-1, nu)
    grf: np.ndarray  # N: ground reaction forces on the feet at the nodes, x_R, z_R, x_L, z_L, shape (N, 4)
    timestep: float  # s, integrator step of every interval
    finish_time: float | None  # s, trunk COM crossing the finish (interpolated), None if never
    fell: bool
    body_weight: float  # N
    config: JogConfig = field(default_factory=JogConfig)
    model_file: str = SLIP_BIPED

    def solution(self) -> dict[str, np.ndarray]:
        """The ``solution.npz`` fields (``gait_envs.io.write_solution`` keywords), grf included."""
        n = len(self.t)
        return {"t": self.t, "qpos": self.qpos, "qvel": self.qvel, "act": np.zeros((n, 0)), "ctrl": self.ctrl,
                "timestep": np.full(n - 1, self.timestep), "model": self.model_file, "grf": self.grf}


def run_jog(distance: float = 20.0, config: JogConfig = JogConfig(), time_limit: float = 15.0,
            bounds_scale: float = 1.0) -> JogResult:
    """Runs the PD jog from rest over ``distance`` metres as a ``Sprint20m-v0`` episode.

    Deterministic (no reset noise).  ``bounds_scale`` scales the actuator ranges (the env's, so the
    controller's commands stay inside them).  Stops at the finish, a fall or ``time_limit`` seconds;
    ``JogResult.finish_time`` is None unless the finish was reached.
    """
    env = gym.make("Sprint20m-v0", distance=distance, time_limit=time_limit, reset_noise_scale=0.0,
                   bounds_scale=bounds_scale)
    try:
        sim = env.unwrapped
        obs, _ = env.reset(seed=0)
        controller = JogController(sim.model, config, sim.dt)
        biped = sim.biped
        qpos, qvel, ctrl, grf, t = [sim.data.qpos.copy()], [sim.data.qvel.copy()], [], [], [0.0]
        grf.append(np.concatenate([biped.contact_force(s) for s in SIDES]))
        info = {"fell": False, "finish_time": None}
        done = False
        while not done:
            action = sim.ctrl_to_action(controller(obs))
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            ctrl.append(sim.data.ctrl.copy())
            t.append(float(sim.data.time))
            qpos.append(sim.data.qpos.copy())
            qvel.append(sim.data.qvel.copy())
            grf.append(np.concatenate([biped.contact_force(s) for s in SIDES]))
        return JogResult(t=np.array(t), qpos=np.array(qpos), qvel=np.array(qvel), ctrl=np.array(ctrl),
                         grf=np.array(grf), timestep=float(sim.model.opt.timestep),
                         finish_time=info["finish_time"], fell=bool(info["fell"]),
                         body_weight=biped.body_weight, config=config)
    finally:
        env.close()

