"""optimizers.stability: the stiffest rate of the linearised dynamics and the RK4 step it allows,
against a damped slider whose eigenvalues are known in closed form."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gait_envs.optimizers.stability import RK4_LIMIT, stable_timestep, stiffest_rates

MASS = 2.0  # kg
DAMPING = 400.0  # N s/m: one real mode at -DAMPING / MASS = -200 1/s
STIFFNESS = 800.0  # N/m: an undamped slider oscillates at sqrt(STIFFNESS / MASS) = 20 rad/s


def slider(*, damping=0.0, stiffness=0.0, timestep=1e-3) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(f"""
<mujoco><option timestep="{timestep}" integrator="RK4" gravity="0 0 0"/>
  <worldbody><body><joint name="x" type="slide" axis="1 0 0" damping="{damping}" stiffness="{stiffness}"/>
    <geom type="sphere" size="0.1" mass="{MASS}"/></body></worldbody></mujoco>""")


def test_rates_are_the_closed_form_eigenvalues():
    state = np.array([[0.1, 0.5]])
    assert stiffest_rates(slider(damping=DAMPING), state, np.zeros((1, 0)))[0] == pytest.approx(DAMPING / MASS,
                                                                                                 rel=1e-6)
    assert stiffest_rates(slider(stiffness=STIFFNESS), state, np.zeros((1, 0)))[0] == pytest.approx(
        np.sqrt(STIFFNESS / MASS), rel=1e-6)


@pytest.mark.parametrize("share, grows", [(0.9, False), (1.1, True)])
def test_rk4_diverges_just_past_the_limit(share, grows):
    """RK4's amplification of the -200 1/s mode passes 1 at h |lambda| = 2.785."""
    h = share * RK4_LIMIT * MASS / DAMPING
    model = slider(damping=DAMPING, timestep=h)
    data = mujoco.MjData(model)
    data.qvel[0] = 1.0
    mujoco.mj_step(model, data, nstep=20)
    assert (abs(data.qvel[0]) > 1.0) == grows


def test_stable_timestep_keeps_the_margin_and_the_cap():
    model = slider(damping=DAMPING)
    states, controls = np.array([[0.0, 1.0], [0.2, -1.0]]), np.zeros((2, 0))
    assert stable_timestep(model, states, controls, max_timestep=1.0, safety=0.5) == pytest.approx(
        0.5 * RK4_LIMIT * MASS / DAMPING, rel=1e-6)
    assert stable_timestep(model, states, controls, max_timestep=1e-3) == 1e-3
    with pytest.raises(ValueError, match="safety"):
        stable_timestep(model, states, controls, max_timestep=1e-3, safety=1.5)
    with pytest.raises(ValueError, match="columns"):
        stiffest_rates(model, np.zeros((2, 3)), controls)
