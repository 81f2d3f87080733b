"""Effect of the Heaviside smoothing constant of eqs. 3.10-3.12 on the SLIP biped's contact.

The seed prints one constant, s = 0.05.  Read as metres in the height Heaviside it
makes the floor attract a foot above it and deepens the static penetration; the
model uses s_height = 0.001 m there (friction is mu GRF_y tanh(c x_f'), c = 50 s/m).
This prints, for both readings: the largest attractive (negative) vertical force
on a foot above the floor, the static penetration in double and single support,
the friction on a swinging foot near the floor, and, in simulated drops and
hops of the full model, the most negative GRF_y (eq. 3.9 goes negative when the
penetration rate is below -1/b).  Quoted in docs/model-notes.md.

    python benchmarks/contact_smoothing.py
"""
from __future__ import annotations

import mujoco
import numpy as np
from scipy.optimize import brentq, minimize_scalar

from gait_envs.contact import ContactParameters, marhefka_orin
from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.models.slip import SIDES, SlipBiped

MODEL_S_HEIGHT = 0.001  # m
SEED_S = 0.05  # m, the seed's constant read literally


def contact_params(model: mujoco.MjModel, s_height: float) -> np.ndarray:
    """The right foot's Marhefka-Orin parameters with ``s_height`` replaced."""
    foot = ContactParameters(model, "foot_R")
    params = foot.values.copy()
    params[foot.names.index("s_height")] = s_height
    return params


def max_attraction(params) -> tuple[float, float]:
    """Most negative GRF_y on a resting foot above the floor [N], and the height where it acts [m]."""
    grid = np.geomspace(1e-6, 0.2, 4001)
    forces = [marhefka_orin(params, h, 0.0, 0.0)[1] for h in grid]
    k = int(np.argmin(forces))
    res = minimize_scalar(lambda h: marhefka_orin(params, h, 0.0, 0.0)[1], method="bounded",
                          bounds=(grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]), options={"xatol": 1e-12})
    return float(res.fun), float(res.x)


def smoothed_static_penetration(params, load: float) -> float:
    """Depth -y_f [m] at which one foot at rest carries ``load`` newtons under the full, smoothed
    law (``ContactParameters.static_penetration`` is the unsmoothed a delta^3 = load)."""
    return -brentq(lambda h: marhefka_orin(params, h, 0.0, 0.0)[1] - load, -0.2, 0.0, xtol=1e-14)


def drop_or_hop(model: mujoco.MjModel, drop_height: float, leg_force: float, seconds: float = 1.0) -> dict:
    """Legs vertical, trunk upright; dropped from ``drop_height`` [m] (feet above the floor) with the
    leg actuators at ``leg_force`` [N].  Returns the extremes of GRF_y and the penetration rate."""
    data = mujoco.MjData(model)
    biped = SlipBiped(model, data)
    data.qpos[model.joint("y").qposadr[0]] = 1.0 + drop_height
    for side in SIDES:
        data.qpos[model.joint(f"l_{side}").qposadr[0]] = 1.0
    data.ctrl[[model.actuator(f"F_{s}").id for s in SIDES]] = leg_force
    grf_min, grf_max, rate_min = np.inf, -np.inf, np.inf
    airborne_after_contact = False
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        fz = biped.contact_force("R")[1]
        grf_min, grf_max = min(grf_min, fz), max(grf_max, fz)
        if biped.penetration("R") > 1e-4:
            rate_min = min(rate_min, -biped.foot_velocity("R")[1])
        airborne_after_contact |= grf_max > 0 and biped.foot_position("R")[1] > 0.01
    return {"grf_y_min": grf_min, "grf_y_max": grf_max, "penetration_rate_min": rate_min,
            "left_the_floor": bool(airborne_after_contact)}


def random_actions(model: mujoco.MjModel, seeds: int = 5, seconds: float = 2.0, hold: float = 0.025) -> dict:
    """Random full-range controls held ``hold`` s from rest until a fall: extremes of GRF_y at every
    integrator step."""
    data = mujoco.MjData(model)
    biped = SlipBiped(model, data)
    low, high = model.actuator_ctrlrange.T
    grf_min, rate_min, negative_steps, steps = np.inf, np.inf, 0, 0
    substeps = round(hold / model.opt.timestep)
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        mujoco.mj_resetData(model, data)
        data.qpos[model.joint("y").qposadr[0]] = 1.0 - 0.0106  # static penetration of double support
        for side in SIDES:
            data.qpos[model.joint(f"l_{side}").qposadr[0]] = 1.0
        for _ in range(round(seconds / hold)):
            data.ctrl[:] = rng.uniform(low, high)
            for _ in range(substeps):
                mujoco.mj_step(model, data)
                mujoco.mj_forward(model, data)
                angles = [biped.trunk_angle, biped.hip_angle("R"), biped.hip_angle("L")]
                if not np.isfinite(data.qpos).all() or biped.hip_height < 0.7 or np.abs(angles).max() > np.pi / 2:
                    break  # Sprint20m-v0's fall (Appendix A bounds)
                for side in SIDES:
                    fz = biped.contact_force(side)[1]
                    grf_min = min(grf_min, fz)
                    negative_steps += fz < -1.0
                    steps += 1
                    if biped.penetration(side) > 1e-4:
                        rate_min = min(rate_min, -biped.foot_velocity(side)[1])
            else:
                continue
            break
    return {"grf_y_min": grf_min, "penetration_rate_min": rate_min, "fraction_below_minus_1N": negative_steps / steps}


def main() -> None:
    model = load_model(SLIP_BIPED)
    weight = SlipBiped(model, mujoco.MjData(model)).body_weight
    print(f"body weight {weight:.2f} N; contact parameters (a, b, c, mu, s_height, s_tension) = "
          f"{contact_params(model, MODEL_S_HEIGHT).tolist()}")
    print(f"{'s_height [m]':>12} {'max attraction [N]':>19} {'at height [m]':>14} {'static pen. 2 feet [m]':>23} "
          f"{'1 foot [m]':>11} {'drag 1 cm up, 8 m/s [N]':>24} {'drag 2 cm up [N]':>17}")
    for s_height in (MODEL_S_HEIGHT, SEED_S):
        params = contact_params(model, s_height)
        force, height = max_attraction(params)
        drag_1cm = -marhefka_orin(params, 0.01, 8.0, 0.0)[0]
        drag_2cm = -marhefka_orin(params, 0.02, 8.0, 0.0)[0]
        print(f"{s_height:12.3f} {force:19.4g} {height:14.4f} {smoothed_static_penetration(params, weight / 2):23.5f} "
              f"{smoothed_static_penetration(params, weight):11.5f} {drag_1cm:24.4g} {drag_2cm:17.4g}")
    print("\nfull model, right foot (the model's s_height); GRF_y < 0 needs a penetration rate < -1/b "
          f"= {-1 / ContactParameters(model, 'foot_R').b:.3f} m/s")
    print(f"{'case':>30} {'min GRF_y [N]':>14} {'max GRF_y [N]':>14} {'min d(delta)/dt [m/s]':>22} {'took off':>9}")
    for label, drop, force in (("drop 0.1 m, legs passive", 0.1, 0.0), ("drop 0.3 m, legs passive", 0.3, 0.0),
                               ("hop: stand, legs +400 N", 0.0, 400.0), ("hop: drop 0.3 m, legs +400 N", 0.3, 400.0)):
        r = drop_or_hop(model, drop, force)
        print(f"{label:>30} {r['grf_y_min']:14.4g} {r['grf_y_max']:14.1f} {r['penetration_rate_min']:22.3f} "
              f"{str(r['left_the_floor']):>9}")
    r = random_actions(model)
    print(f"random full-range controls (5 seeds x 2 s, held 25 ms, until a fall): min GRF_y {r['grf_y_min']:.4g} N, "
          f"min d(delta)/dt {r['penetration_rate_min']:.3f} m/s, "
          f"GRF_y < -1 N in {100 * r['fraction_below_minus_1N']:.3f} % of foot-steps")


if __name__ == "__main__":
    main()
