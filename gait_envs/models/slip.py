"""Read-outs of the SLIP biped (Chapter 3) by the names the thesis uses.

``SlipBiped`` wraps an ``MjModel``/``MjData`` pair of ``slip_biped.xml``; it holds
no physics of its own (that is in the MJCF), only named views of it.
"""
from __future__ import annotations

import mujoco
import numpy as np

from gait_envs import _native
from gait_envs.contact import ContactParameters
from gait_envs.models import SIDES, body_weight, contact_rows

# The thesis' generalised coordinates p (eq. 3.2), in its order.
COORDINATES = ("x", "y", "l_R", "l_L", "theta_t", "theta_R", "theta_L")
ACTUATORS = ("T_R", "T_L", "F_R", "F_L")  # eq. 3.1: hip torques [N m], leg forces [N]
__all__ = ["ACTUATORS", "COORDINATES", "SIDES", "SlipBiped"]


class SlipBiped:
    """Named physics read-outs of one SLIP-biped simulation."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        self.model = model
        self.data = data
        # qpos/qvel index of each thesis coordinate (MuJoCo orders them by the tree).
        self.thesis_index = np.array([model.joint(n).qposadr[0] for n in COORDINATES])
        self.dof_index = np.array([model.joint(n).dofadr[0] for n in COORDINATES])
        self.foot_site = {s: model.site(f"foot_{s}").id for s in SIDES}
        rows = contact_rows(model)
        self.contact_row = {s: rows[self.foot_site[s]] for s in SIDES}  # userdata row of each foot
        self.trunk_body = model.body("trunk").id

    # --- generalised coordinates -------------------------------------------------
    @property
    def p(self) -> np.ndarray:
        """Generalised coordinates p (eq. 3.2) [m, rad]."""
        return self.data.qpos[self.thesis_index].copy()

    @property
    def v(self) -> np.ndarray:
        """Generalised speeds v = dp/dt (eq. 3.4) [m/s, rad/s]."""
        return self.data.qvel[self.dof_index].copy()

    def coordinate(self, name: str) -> float:
        return float(self.data.qpos[self.model.joint(name).qposadr[0]])

    @property
    def hip_height(self) -> float:
        return self.coordinate("y")

    @property
    def trunk_angle(self) -> float:
        """theta_t [rad]; negative leans the trunk forward."""
        return self.coordinate("theta_t")

    def leg_length(self, side: str) -> float:
        return self.coordinate(f"l_{side}")

    def hip_angle(self, side: str) -> float:
        """theta_R/theta_L [rad] from the vertical; positive = flexed (foot ahead)."""
        return self.coordinate(f"theta_{side}")

    # --- Cartesian read-outs -----------------------------------------------------
    @property
    def trunk_com(self) -> np.ndarray:
        """Trunk centre of mass (x, z) [m]."""
        return self.data.xipos[self.trunk_body][[0, 2]].copy()

    @property
    def trunk_com_velocity(self) -> np.ndarray:
        """Trunk COM velocity (x, z) [m/s]."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, self.trunk_body, vel, 0)
        # mj_objectVelocity gives the velocity at the body frame (the hip); shift to the COM.
        offset = self.data.xipos[self.trunk_body] - self.data.xpos[self.trunk_body]
        lin = vel[3:] + np.cross(vel[:3], offset)
        return lin[[0, 2]]

    def foot_position(self, side: str) -> np.ndarray:
        """Foot point (x, z) [m]; z is the height above the floor."""
        return self.data.site_xpos[self.foot_site[side]][[0, 2]].copy()

    def foot_velocity(self, side: str) -> np.ndarray:
        """Foot point velocity (x, z) [m/s]."""
        jac = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jac, None, self.foot_site[side])
        return (jac @ self.data.qvel)[[0, 2]]

    def contact_force(self, side: str) -> np.ndarray:
        """Ground reaction force on the foot (x forward, z up) [N], as the native
        callback computed it in the last passive-force evaluation."""
        k = _native.CONTACT_OUT * self.contact_row[side]
        return self.data.userdata[k : k + 2].copy()

    def penetration(self, side: str) -> float:
        """Floor penetration delta of eq. 3.10 [m]."""
        return float(self.data.userdata[_native.CONTACT_OUT * self.contact_row[side] + 2])

    @property
    def body_weight(self) -> float:
        """m_body g [N]."""
        return body_weight(self.model)

    def contact_params(self, side: str) -> ContactParameters:
        """The foot's contact law and its named parameters (``.a``, ``.b``, ``.mu`` ...)."""
        return ContactParameters(self.model, self.foot_site[side])

    def static_penetration(self, feet: int = 2) -> float:
        """Depth [m] at which ``feet`` equally loaded feet carry the body weight at rest."""
        return self.contact_params("R").static_penetration(self.body_weight / feet)
