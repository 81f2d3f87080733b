"""Read-outs of the musculoskeletal biped (Chapters 4-6, Appendix B) by the thesis' names.

``MusculoBiped`` wraps an ``MjModel``/``MjData`` pair of ``musculo_biped.xml``; the
physics is in the MJCF and the native callbacks, this holds only named views of it,
the contact-point variants, and a standing initial state.
"""
from __future__ import annotations

import mujoco
import numpy as np

from gait_envs import _native, energy
from gait_envs import muscle as hill
from gait_envs.contact import BOGERT, ContactParameters
from gait_envs.models import MUSCULO_BIPED, SIDES, body_mass, body_weight, contact_rows

MUSCLES = ("SOL", "TA", "GAS", "VAS", "HAM", "RF", "GLU", "HFL")  # per leg, in actuator order
LEG_JOINTS = ("hip", "knee", "ankle")
JOINTS = ("x", "y", "theta_t") + tuple(f"{j}_{s}" for s in SIDES for j in LEG_JOINTS)
__all__ = ["CONTACT_POINTS", "JOINTS", "LEG_JOINTS", "MUSCLES", "MUSCULO_BIPED", "SIDES", "MusculoBiped",
           "set_contact_points", "standing_state", "static_penetration"]
CONTACT_POINTS = 11  # per foot: x = -0.06 + 0.021 i m from the ankle, i = 0..10
SPRINT_POINTS = (0, CONTACT_POINTS - 1)  # heel and ball (Chapter 5)
# Geyer & Herr inner angle phi = PHI0 + SIGN * joint angle (Table B-2 is written in phi).
INNER_ANGLE = {"hip": (np.pi, -1.0), "knee": (np.pi, 1.0), "ankle": (0.5 * np.pi, -1.0)}


def set_contact_points(model: mujoco.MjModel, variant: str) -> None:
    """Switches the foot contact points: ``"walk"`` all 11 per foot (Ch. 4),
    ``"sprint"`` heel and ball only (Ch. 5-6).  A model edit of site_user[0]."""
    if variant not in ("walk", "sprint"):
        raise ValueError(f"contact variant must be 'walk' or 'sprint', got {variant!r}")
    for side in SIDES:
        for i in range(CONTACT_POINTS):
            on = variant == "walk" or i in SPRINT_POINTS
            model.site_user[model.site(f"contact_{side}{i}").id, 0] = BOGERT if on else 0


class MusculoBiped:
    """Named physics read-outs of one musculoskeletal-biped simulation."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        self.model = model
        self.data = data
        self.params = hill.parameters(model)
        self.muscle_names = self.params.names
        self._muscle = {n: k for k, n in enumerate(self.muscle_names)}
        self._qadr = {n: model.joint(n).qposadr[0] for n in JOINTS}
        self._dadr = {n: model.joint(n).dofadr[0] for n in JOINTS}
        self._points = {s: [model.site(f"contact_{s}{i}").id for i in range(CONTACT_POINTS)] for s in SIDES}
        self.trunk_body = model.body("trunk").id
        self.hip_site = model.site("hip").id
        self._slot_key: bytes | None = None  # site_user laws the cached contact slots belong to
        self._slot_cache: dict[str, list[int]] = {}

    # --- joints ------------------------------------------------------------------------
    def _joint(self, name: str) -> str:
        if name not in self._qadr:
            raise ValueError(f"unknown joint {name!r}; joints: {JOINTS}")
        return name

    def joint_angle(self, name: str) -> float:
        """Joint coordinate [rad, or m for x, y]; plantarflexion, knee flexion, hip extension < 0."""
        return float(self.data.qpos[self._qadr[self._joint(name)]])

    def joint_velocity(self, name: str) -> float:
        return float(self.data.qvel[self._dadr[self._joint(name)]])

    def inner_angle(self, name: str) -> float:
        """Geyer & Herr's inner joint angle phi [rad] of e.g. ``"knee_R"`` (180 deg = straight)."""
        phi0, sign = INNER_ANGLE[self._joint(name).rsplit("_", 1)[0]]
        return phi0 + sign * self.joint_angle(name)

    @property
    def trunk_angle(self) -> float:
        """theta_t [rad] from the vertical; negative leans forward."""
        return self.joint_angle("theta_t")

    @property
    def trunk_angular_velocity(self) -> float:
        return self.joint_velocity("theta_t")

    @property
    def hip_position(self) -> np.ndarray:
        """Hip joint (x, z) [m]."""
        return self.data.qpos[[self._qadr["x"], self._qadr["y"]]].copy()

    @property
    def hip_velocity(self) -> np.ndarray:
        return self.data.qvel[[self._dadr["x"], self._dadr["y"]]].copy()

    @property
    def com(self) -> np.ndarray:
        """Whole-body centre of mass (x, z) [m]."""
        return self.data.subtree_com[0][[0, 2]].copy()

    def passive_joint_moment(self, name: str) -> float:
        """Appendix B passive moment at a leg joint [N m] (last passive evaluation)."""
        v = self._dadr[self._joint(name)]
        return float(self.data.qfrc_spring[v] + self.data.qfrc_damper[v])

    def muscle_joint_moment(self, name: str) -> float:
        """Sum of the muscles' moments at a joint [N m]."""
        return float(self.data.qfrc_actuator[self._dadr[self._joint(name)]])

    # --- muscles -----------------------------------------------------------------------
    def _index(self, muscle: str) -> int:
        if muscle not in self._muscle:
            raise ValueError(f"unknown muscle {muscle!r}; muscles: {self.muscle_names}")
        return self._muscle[muscle]

    def _act(self, muscle: str, k: int) -> float:
        return float(self.data.act[self.model.actuator_actadr[self.params.actuator[self._index(muscle)]] + k])

    def fiber_length(self, muscle: str) -> float:
        """l_CE [m] (activation state 0)."""
        return self._act(muscle, 0)

    def fiber_velocity(self, muscle: str) -> float:
        """dl_CE/dt [m/s], shortening negative (from the last forward evaluation)."""
        return float(self.data.act_dot[self.model.actuator_actadr[self.params.actuator[self._index(muscle)]]])

    def activation(self, muscle: str) -> float:
        return self._act(muscle, 1)

    def muscle_force(self, muscle: str) -> float:
        """Musculotendon (tendon) force F_MT [N], a tension."""
        return float(-self.data.actuator_force[self.model.actuator_outadr[self.params.actuator[self._index(muscle)]]])

    def musculotendon_length(self, muscle: str) -> float:
        return float(hill.musculotendon_length(self.model, self.data, self.params)[self._index(muscle)])

    def optimal_fiber_length(self, muscle: str) -> float:
        return float(self.params.l_opt[self._index(muscle)])

    def max_isometric_force(self, muscle: str) -> float:
        return float(self.params.f_max[self._index(muscle)])

    @property
    def activations(self) -> np.ndarray:
        return self.data.act[self.model.actuator_actadr[self.params.actuator] + 1].copy()

    @property
    def fiber_lengths(self) -> np.ndarray:
        return self.data.act[self.model.actuator_actadr[self.params.actuator]].copy()

    @property
    def muscle_forces(self) -> np.ndarray:
        return -self.data.actuator_force[self.model.actuator_outadr[self.params.actuator]]

    def muscle_state(self) -> np.ndarray:
        """(F_SEE, F_CE, v_CE, f_l, f_v, F_HPE, F_LPE) per muscle (see gait_envs.muscle)."""
        return hill.state(self.model, self.data, self.params)

    # --- contact -----------------------------------------------------------------------
    def _slots(self, side: str) -> list[int]:
        """userdata rows of the side's active contact points, recomputed only when the
        model's contact laws (site_user[:, 0], e.g. via set_contact_points) change."""
        if side not in SIDES:
            raise ValueError(f"side must be one of {SIDES}, got {side!r}")
        key = self.model.site_user[:, 0].tobytes()
        if key != self._slot_key:
            rows = contact_rows(self.model)
            self._slot_cache = {s: [rows[i] for i in self._points[s] if i in rows] for s in SIDES}
            self._slot_key = key
        return self._slot_cache[side]

    def contact_force(self, side: str) -> np.ndarray:
        """Ground reaction force on the foot, summed over its points (x forward, z up) [N]."""
        slots = self._slots(side)
        if not slots:
            return np.zeros(2)
        u = self.data.userdata.reshape(-1, _native.CONTACT_OUT)
        return u[slots, :2].sum(axis=0)

    def foot_points(self, side: str) -> np.ndarray:
        """(x, z) [m] of the foot's active contact points; z is the height above the floor."""
        self._slots(side)
        ids = [i for i in self._points[side] if self.model.site_user[i, 0] > 0]
        return self.data.site_xpos[ids][:, [0, 2]].copy()

    @property
    def body_mass(self) -> float:
        return body_mass(self.model)

    @property
    def body_weight(self) -> float:
        """m_body g [N]."""
        return body_weight(self.model)

    def metabolic_rate(self) -> float:
        """Whole-body metabolic rate [W/kg] (Umberger 2010, basal 1.2 W/kg for non-muscle tissue)."""
        return energy.whole_body_rate(self.model, self.data, self.params)


def static_penetration(model: mujoco.MjModel, points: int) -> float:
    """Depth [m] at which ``points`` equally loaded contact points carry the body weight."""
    load = body_weight(model) / points
    return ContactParameters(model, "contact_R0").static_penetration(load)


def equilibrium_act(model: mujoco.MjModel, qpos: np.ndarray, activation: float) -> np.ndarray:
    """act with every muscle at ``activation`` and the fibre length that balances its
    tendon (zero fibre velocity) in posture ``qpos``."""
    if not 0.01 <= activation <= 1:
        raise ValueError(f"activation must lie in [0.01, 1], got {activation!r}")
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_fwdPosition(model, data)
    p = hill.parameters(model)
    l_mt = hill.musculotendon_length(model, data, p)
    act = np.zeros(model.na)
    for k, i in enumerate(p.actuator):
        adr = model.actuator_actadr[i]
        act[adr] = hill.equilibrium_fiber_length(p.gain[k], p.bias[k], l_mt[k], activation)
        act[adr + 1] = activation
    return act


def standing_state(model: mujoco.MjModel, activation: float = 0.05, trunk_angle: float = 0.0, x: float = 0.0,
                   leg_angles: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(qpos, qvel, act) at rest: leg joints at ``leg_angles`` (hip, knee, ankle for R then L;
    default all zero: straight legs, feet flat), the lowest contact point at the static
    penetration, muscles at ``activation`` and equilibrium fibre lengths."""
    qadr = {n: model.joint(n).qposadr[0] for n in JOINTS}
    leg_angles = np.zeros(6) if leg_angles is None else np.asarray(leg_angles, dtype=float)
    if leg_angles.shape != (6,) or not np.all(np.isfinite(leg_angles)):
        raise ValueError(f"leg_angles must be 6 finite angles [rad], got {leg_angles!r}")
    qpos = model.qpos0.copy()
    for n, angle in zip(JOINTS[3:], leg_angles):
        qpos[qadr[n]] = angle
    qpos[qadr["theta_t"]] = trunk_angle
    qpos[qadr["x"]] = x
    qpos[qadr["y"]] = 0.0
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    points = [model.site(f"contact_{s}{i}").id for s in SIDES for i in range(CONTACT_POINTS)]
    active = [i for i in points if model.site_user[i, 0] > 0] or points
    qpos[qadr["y"]] = -data.site_xpos[active, 2].min() - static_penetration(model, len(active))
    return qpos, np.zeros(model.nv), equilibrium_act(model, qpos, activation)


def start_standing(model: mujoco.MjModel, data: mujoco.MjData, excitation: float, drop: float = 0.0) -> None:
    """Puts ``data`` in the ``standing_state`` at ``excitation`` (held in ``ctrl``), raised by
    ``drop`` [m]: the quiet-stance and drop-landing scenes of the timestep checks."""
    qpos, qvel, act = standing_state(model, excitation)
    qpos[model.joint("y").qposadr[0]] += drop
    data.qpos[:], data.qvel[:], data.act[:], data.ctrl[:] = qpos, qvel, act, excitation
