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

from gait_envs.models import load_model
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
    """Gains and targets of the PD jog (units in the comments)."""

    # (i) trunk posture, by the stance hip torque
    trunk_kp: float = 300.0  # N m/rad, trunk angle error -> stance hip torque
    trunk_kd: float = 40.0  # N m s/rad, trunk angular rate -> stance hip torque
    # (ii) swing-leg placement (Raibert): foot lands half a stance ahead plus a speed correction
    swing_kp: float = 150.0  # N m/rad, swing hip angle error -> hip torque
    swing_kd: float = 12.0  # N m s/rad
    target_speed: float = 4.3  # m/s, the speed the foot placement servoes to
    speed_gain: float = 0.06  # m per m/s of speed shortfall, foot placed closer under the hip
    max_placement_offset: float = 0.12  # m, cap on the speed correction (limits the acceleration)
    stance_time_guess: float = 0.2  # s, stance duration assumed before the first one is measured
    max_touchdown_angle: float = 0.6  # rad, cap on the swing-leg target angle
    # (iii) leg forces: stance leg as a stiff spring with thrust, swing leg retracted
    stance_kp: float = 1700.0  # N/m, virtual stance-leg stiffness added to the leg spring
    stance_kd: float = 0.0  # N s/m, added stance-leg damping
    stance_length: float = 1.0  # m, rest length of the virtual stance spring
    thrust: float = 120.0  # N, extra leg force while the stance leg extends (push-off)
    sweep_torque: float = 0.0  # N m, stance-hip extension torque during push-off
    swing_length: float = 0.8  # m, retracted swing-leg length (foot clearance)
    touchdown_length: float = 1.0  # m, swing-leg length at touchdown
    extend_angle: float = 0.0  # rad, swing hip angle past which the leg re-extends for landing
    swing_leg_kp: float = 3000.0  # N/m, swing-leg length servo
    swing_leg_kd: float = 100.0  # N s/m
    # phase detection
    contact_threshold: float = 0.02  # body weights, vertical GRF that marks a contact
    min_swing_time: float = 0.1  # s, a swing shorter than this cannot end in a touchdown

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not np.isfinite(value):
                raise ValueError(f"JogConfig.{name} must be finite, got {value!r}")
        for name in ("stance_time_guess", "min_swing_time", "swing_length", "touchdown_length", "stance_length"):
            if getattr(self, name) <= 0:
                raise ValueError(f"JogConfig.{name} must be positive, got {getattr(self, name)!r}")


class JogController:
    """Event-based PD controller: Sprint20m-v0 observation in, actuator controls (N m, N) out."""

    def __init__(self, config: JogConfig, control_dt: float, ctrl_low: np.ndarray, ctrl_high: np.ndarray):
        self.config = config
        self.control_dt = control_dt
        self.ctrl_low = np.asarray(ctrl_low, dtype=float)
        self.ctrl_high = np.asarray(ctrl_high, dtype=float)
        self.reset()

    def reset(self) -> None:
        # From rest the right leg stands and the left leg starts its first swing.
        self.phase = {"R": STANCE, "L": SWING}
        self.phase_time = {"R": 0.0, "L": 0.0}
        self.stance_time = self.config.stance_time_guess

    def _update_phases(self, obs: np.ndarray) -> None:
        c = self.config
        for side in SIDES:
            self.phase_time[side] += self.control_dt
            loaded = obs[_OBS_GRF_Z[side]] > c.contact_threshold
            if self.phase[side] == SWING and loaded and self.phase_time[side] >= c.min_swing_time:
                self.phase[side], self.phase_time[side] = STANCE, 0.0
            elif self.phase[side] == STANCE and not loaded and self.phase_time[side] > 0.0:
                self.stance_time = self.phase_time[side]
                self.phase[side], self.phase_time[side] = SWING, 0.0

    def touchdown_angle(self, speed: float) -> float:
        """Raibert foot placement: the hip angle that puts the foot at the neutral point
        v T_stance / 2 ahead of the hip, minus a capped correction for a speed shortfall."""
        c = self.config
        offset = np.clip(c.speed_gain * (c.target_speed - speed), -c.max_placement_offset, c.max_placement_offset)
        reach = 0.5 * speed * self.stance_time - offset
        angle = np.arcsin(np.clip(reach / c.touchdown_length, -1.0, 1.0))
        return float(np.clip(angle, -c.max_touchdown_angle, c.max_touchdown_angle))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        c = self.config
        self._update_phases(obs)
        speed = obs[_OBS_HIP_SPEED]
        target = self.touchdown_angle(speed)
        torque = dict.fromkeys(SIDES, 0.0)
        force = dict.fromkeys(SIDES, 0.0)
        stance = [s for s in SIDES if self.phase[s] == STANCE]
        for side in SIDES:
            length, rate = obs[_OBS_LEG_LENGTH[side]], obs[_OBS_LEG_RATE[side]]
            if self.phase[side] == SWING:
                angle, angle_rate = obs[_OBS_HIP_ANGLE[side]], obs[_OBS_HIP_RATE[side]]
                torque[side] = float(np.clip(c.swing_kp * (target - angle) - c.swing_kd * angle_rate,
                                             self.ctrl_low[0], self.ctrl_high[0]))
                length_ref = c.touchdown_length if angle > c.extend_angle else c.swing_length
                force[side] = c.swing_leg_kp * (length_ref - length) - c.swing_leg_kd * rate
            else:
                force[side] = c.stance_kp * (c.stance_length - length) - c.stance_kd * rate
                if rate > 0.0:
                    force[side] += c.thrust
        if stance:
            # The stance hip torque holds the trunk upright and cancels the swing torque's
            # reaction on the trunk; in double stance the legs share it.
            trunk = c.trunk_kp * obs[_OBS_TRUNK_ANGLE] + c.trunk_kd * obs[_OBS_TRUNK_RATE]
            swing_reaction = sum(torque[s] for s in SIDES if s not in stance)
            for side in stance:
                pushing = obs[_OBS_LEG_RATE[side]] > 0.0
                torque[side] = (trunk - swing_reaction) / len(stance) - (c.sweep_torque if pushing else 0.0)
        return np.clip(np.array([torque["R"], torque["L"], force["R"], force["L"]]), self.ctrl_low, self.ctrl_high)
