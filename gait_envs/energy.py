"""Muscle energetics: Umberger et al. (2003) / Umberger (2010) heat and work rates,
and the thesis' effort measures (eqs. 4.4-4.7).

Rates per muscle are in W per kg of muscle; ``muscle_power`` multiplies by the
muscle mass m = (F_max / sigma) rho l_opt.  Fibre velocities are negative when
shortening and are normalised by l_opt (l_opt/s), as in Umberger's model.
"""
from __future__ import annotations

import mujoco
import numpy as np

from gait_envs import muscle as hill
from gait_envs.models import body_mass

SPECIFIC_TENSION = 0.25e6  # Pa, sigma (Umberger et al. 2003)
MUSCLE_DENSITY = 1059.7  # kg/m^3
AEROBIC_SCALE = 1.5  # S, aerobic conditions
SLOW_TWITCH_VMAX_RATIO = 1.0 / 2.5  # v_max,ST / v_max,FT (Umberger 2010 as in OpenSim)
HEAT_FLOOR = 1.0  # W/kg, minimum total heat rate of a muscle
BASAL_RATE = 1.2  # W/kg, non-muscle tissue (standing rate, eq. 4.7)


def muscle_mass(f_max, l_opt):
    """Muscle mass [kg] from its PCSA F_max/sigma and optimal fibre length."""
    return np.asarray(f_max) / SPECIFIC_TENSION * MUSCLE_DENSITY * np.asarray(l_opt)


def heat_and_work_rates(u, a, lbar, vbar, f_l, f_ce, v_ce, mass, fast_twitch, v_max, version: int = 2010):
    """(activation+maintenance, shortening/lengthening, work) rates [W/kg of muscle].

    ``vbar`` is the fibre velocity in l_opt/s, ``f_l`` the active force-length value
    (F_iso), ``f_ce`` the contractile force [N], ``v_ce`` its velocity [m/s], ``v_max``
    the fast-twitch maximum velocity [l_opt/s].  ``version`` 2003 counts negative work
    and uses the larger lengthening coefficient; 2010 does neither."""
    if version not in (2003, 2010):
        raise ValueError(f"Umberger model version must be 2003 or 2010, got {version!r}")
    u, a, lbar, vbar = (np.asarray(x, float) for x in (u, a, lbar, vbar))
    A = np.where(u > a, u, 0.5 * (u + a))
    stretched = lbar > 1.0
    h_am = 128.0 * fast_twitch + 25.0
    am = np.where(stretched, (0.4 + 0.6 * f_l) * h_am, h_am) * A**0.6 * AEROBIC_SCALE
    v_max_st = v_max * SLOW_TWITCH_VMAX_RATIO
    alpha_st = 100.0 / v_max_st
    alpha_ft = 153.0 / v_max
    alpha_l = (4.0 if version == 2003 else 0.3) * alpha_st
    slow = np.minimum(-alpha_st * vbar, 100.0) * (1.0 - fast_twitch)
    shortening = (slow - alpha_ft * vbar * fast_twitch) * A**2 * AEROBIC_SCALE
    lengthening = alpha_l * vbar * A * AEROBIC_SCALE
    sl = np.where(vbar <= 0, shortening, lengthening) * np.where(stretched, f_l, 1.0)
    heat_total = np.maximum(am + sl, HEAT_FLOOR)
    sl = heat_total - am  # the floor lifts the velocity-dependent part
    work = -np.asarray(f_ce) * np.asarray(v_ce) / mass
    if version == 2010:
        work = np.maximum(work, 0.0)
    return am, sl, work


def muscle_power(model: mujoco.MjModel, data: mujoco.MjData, p: hill.MuscleParameters | None = None,
                 version: int = 2010) -> np.ndarray:
    """Metabolic power E_muscle [W] of every muscle of a simulation (eq. 4.6)."""
    p = p or hill.parameters(model)
    s = hill.state(model, data, p)
    adr = model.actuator_actadr[p.actuator]
    u = np.clip(data.ctrl[model.actuator_ctrladr[p.actuator]], p.a_min, 1.0)
    a = np.clip(data.act[adr + 1], p.a_min, 1.0)
    mass = muscle_mass(p.f_max, p.l_opt)
    am, sl, work = heat_and_work_rates(u, a, data.act[adr] / p.l_opt, s[:, 2] / p.l_opt, s[:, 3], s[:, 1], s[:, 2],
                                       mass, p.fast_twitch, p.v_max, version)
    return mass * (am + sl + work)


def whole_body_rate(model: mujoco.MjModel, data: mujoco.MjData, p: hill.MuscleParameters | None = None,
                    version: int = 2010) -> float:
    """(m_nonmuscle 1.2 W/kg + sum E_muscle) / m_body [W/kg] (integrand of eq. 4.7)."""
    p = p or hill.parameters(model)
    body = body_mass(model)
    nonmuscle = body - float(np.sum(muscle_mass(p.f_max, p.l_opt)))
    return (BASAL_RATE * nonmuscle + float(np.sum(muscle_power(model, data, p, version)))) / body


def activation_effort_rate(a, f_max, l_opt) -> float:
    """Integrand of eq. 4.4 without 1/h: sum V_m a^2 / sum V_m (volume-weighted a^2)."""
    volume = np.asarray(f_max) / SPECIFIC_TENSION * np.asarray(l_opt)
    return float(np.sum(volume * np.asarray(a) ** 2) / np.sum(volume))


def joint_power(torque, angular_velocity) -> float:
    """Integrand of eq. 4.5: sum |tau_j omega_j| over the leg joints [W]."""
    return float(np.sum(np.abs(np.asarray(torque) * np.asarray(angular_velocity))))
