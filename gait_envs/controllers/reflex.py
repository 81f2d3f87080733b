"""Geyer & Herr (2010) muscle-reflex walking controller, with a rectus femoris
reflex as in Wang et al. (2012).

The thesis (section 4.2.3) generates its walking initial guess with these
reflex loops.  Each leg is in stance while its vertical ground reaction force
exceeds a threshold (delayed like the knee loop) and in swing otherwise:

stance
    SOL, GAS, VAS: positive force feedback ``S0 + G F/F_max``; TA: length
    feedback minus SOL-force inhibition; VAS inhibited by knee over-extension
    and, on the trailing leg in double support, by the contralateral load;
    HAM, GLU, HFL: trunk-pitch PD scaled by the leg's share of body weight;
    trailing leg in double support: HFL += dS, GLU -= dS.
swing
    SOL, GAS, VAS at prestimulation; TA length feedback; HFL length feedback
    minus HAM-length inhibition plus the trunk lean at take-off; HAM, GLU
    positive force feedback.
all phases
    RF length feedback (Wang et al. 2012; SCONE's GH2010+RF variant).

Every sensory signal reaches its muscles through a delay line sampled at the
controller's rate: 20 ms for the ankle, 10 ms for the knee and the contact
signal, 5 ms for the hip and trunk.  Excitations are clipped to [0.01, 1].
Parameters (values, units, sources) live in ``gait_envs/data/reflex_params.json``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from importlib.resources import files
from typing import Mapping

import numpy as np

from gait_envs._native import CONTACT_OUT
from gait_envs.models import SIDES, body_weight, contact_rows
from gait_envs.models.musculo import MUSCLES

SOL, TA, GAS, VAS, HAM, RF, GLU, HFL = range(len(MUSCLES))
PARAMS_FILE = "reflex_params.json"


def load_params(overrides: Mapping[str, float] | None = None) -> dict[str, float]:
    """Reflex parameters from ``reflex_params.json`` (values only), with overrides.

    An override naming no known parameter, or a non-finite value, raises ``ValueError``.
    """
    table = json.loads((files("gait_envs") / "data" / PARAMS_FILE).read_text())["parameters"]
    params = {name: float(entry["value"]) for name, entry in table.items()}
    for name, value in (overrides or {}).items():
        if name not in params:
            raise ValueError(f"unknown reflex parameter {name!r}; known: {sorted(params)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise ValueError(f"reflex parameter {name!r} must be a finite number, got {value!r}")
        params[name] = float(value)
    return params


@dataclass
class Sensors:
    """One sample of what the reflexes feel, both legs (index 0 = R, 1 = L)."""

    force: np.ndarray  # (2, 8) muscle-tendon force / F_max
    length: np.ndarray  # (2, 8) fibre length / l_opt
    knee_angle: np.ndarray  # (2,) GH knee inner angle [rad], pi = straight
    knee_velocity: np.ndarray  # (2,) its rate [rad/s], > 0 extends
    load: np.ndarray  # (2,) vertical GRF / body weight
    lean: float  # trunk pitch from vertical [rad], forward positive
    lean_rate: float  # [rad/s]
    foot_ahead: np.ndarray = None  # (2,) foot's mean contact point x - hip x [m]; None: unknown (always lands)

    def as_vector(self) -> np.ndarray:
        ahead = np.full(2, np.inf) if self.foot_ahead is None else self.foot_ahead
        return np.concatenate([self.force.ravel(), self.length.ravel(), self.knee_angle,
                               self.knee_velocity, self.load, [self.lean, self.lean_rate], ahead])

    @classmethod
    def from_vector(cls, v: np.ndarray) -> "Sensors":
        return cls(force=v[0:16].reshape(2, 8), length=v[16:32].reshape(2, 8), knee_angle=v[32:34],
                   knee_velocity=v[34:36], load=v[36:38], lean=float(v[38]), lean_rate=float(v[39]),
                   foot_ahead=v[40:42])


# MusculoBiped.trunk_angle is the thesis' theta_t (negative leans forward); GH's lean is forward positive.
TRUNK_LEAN_SIGN = -1.0


class SensorReader:
    """Samples a ``MusculoBiped`` in the controller's conventions: forces per F_max and
    fibre lengths per l_opt in (side, ``MUSCLES``) order, GH knee inner angle
    ``pi + knee`` (its rate > 0 extends), vertical GRF per body weight, forward lean."""

    def __init__(self, biped):
        self.biped = biped
        index = {name: k for k, name in enumerate(biped.muscle_names)}
        missing = [f"{m}_{s}" for s in SIDES for m in MUSCLES if f"{m}_{s}" not in index]
        if missing:
            raise ValueError(f"model lacks the reflex controller's muscles {missing}")
        self.order = np.array([[index[f"{m}_{s}"] for m in MUSCLES] for s in SIDES])
        self.f_max = biped.params.f_max[self.order]
        self.l_opt = biped.params.l_opt[self.order]
        self.body_weight = biped.body_weight
        # userdata rows (one per active contact site) of each foot, found once: MusculoBiped's
        # contact_force searches them on every call.
        model = biped.model
        rows = contact_rows(model)
        self.contact_rows = [np.array([r for i, r in rows.items() if model.site(i).name.startswith(f"contact_{s}")],
                                      dtype=int) for s in SIDES]

    def vertical_grf(self) -> np.ndarray:
        """Vertical GRF of each foot [N] (from the last passive-force evaluation)."""
        rows = self.biped.data.userdata.reshape(-1, CONTACT_OUT)
        return np.array([rows[r, 1].sum() for r in self.contact_rows])

    def __call__(self) -> Sensors:
        b = self.biped
        return Sensors(force=b.muscle_forces[self.order] / self.f_max,
                       length=b.fiber_lengths[self.order] / self.l_opt,
                       knee_angle=np.array([b.inner_angle(f"knee_{s}") for s in SIDES]),
                       knee_velocity=np.array([b.joint_velocity(f"knee_{s}") for s in SIDES]),
                       load=self.vertical_grf() / self.body_weight,
                       lean=TRUNK_LEAN_SIGN * b.trunk_angle,
                       lean_rate=TRUNK_LEAN_SIGN * b.trunk_angular_velocity,
                       foot_ahead=np.array([b.foot_points(s)[:, 0].mean() for s in SIDES]) - b.hip_position[0])


class DelayLine:
    """Ring buffer of sensor vectors; ``get(steps)`` returns the sample ``steps`` calls ago."""

    def __init__(self, size: int, first: np.ndarray):
        self._buf = np.repeat(first[None, :], size + 1, axis=0)
        self._i = 0

    def push(self, v: np.ndarray) -> None:
        self._i = (self._i + 1) % len(self._buf)
        self._buf[self._i] = v

    def get(self, steps: int) -> np.ndarray:
        if not 0 <= steps < len(self._buf):
            raise ValueError(f"delay of {steps} steps exceeds the buffer of {len(self._buf) - 1}")
        return self._buf[(self._i - steps) % len(self._buf)]


class ReflexController:
    """Muscle excitations from delayed reflex loops (Geyer & Herr 2010 + RF).

    Call it once per control period ``dt`` with a ``MusculoBiped`` (or with
    ``Sensors``); it returns the 16 excitations in ``[excitation_min,
    excitation_max]``, ordered as ``actuator_names`` (``SOL_R ... HFL_L``).
    ``order_for(model)`` maps them to a model's actuator order.
    """

    actuator_names = tuple(f"{m}_{s}" for s in SIDES for m in MUSCLES)

    def __init__(self, *, dt: float, params: Mapping[str, float] | None = None):
        if not np.isfinite(dt) or dt <= 0:
            raise ValueError(f"controller period dt must be a positive number of seconds, got {dt!r}")
        self.dt = float(dt)
        self.p = load_params(params)
        self.steps = {k: int(round(self.p[f"delay_{k}"] / self.dt)) for k in ("short", "medium", "long")}
        self._line: DelayLine | None = None
        self._reader: SensorReader | None = None
        self.reset()

    def reset(self) -> None:
        """Forgets the sensory history and the gait phase (call at episode start)."""
        self._line = None
        self.stance = np.zeros(2, dtype=bool)
        self.lean_takeoff = np.zeros(2)
        self.touchdown_time = np.full(2, -np.inf)
        self.time = 0.0

    def order_for(self, model) -> np.ndarray:
        """Index array ``idx`` with ``ctrl[idx] = excitations`` for a model's actuators."""
        return np.array([model.actuator(name).id for name in self.actuator_names])

    def action(self, env) -> np.ndarray:
        """The reflex excitations as an action of a ``MaxSpeed-v0``/``Walk-v0`` env, in
        [-1, 1].  Create the controller with ``dt=env.unwrapped.dt``; the delays round to
        whole control periods, so use a control period of a few ms (1 ms in the study)."""
        base = env.unwrapped
        ctrl = base.data.ctrl.copy()
        ctrl[self.order_for(base.model)] = self(base.biped)
        return base.ctrl_to_action(ctrl)

    # ---------------------------------------------------------------------------------
    def __call__(self, source) -> np.ndarray:
        if isinstance(source, Sensors):
            sensors = source
        else:
            if self._reader is None or self._reader.biped is not source:
                self._reader = SensorReader(source)
            sensors = self._reader()
        vector = sensors.as_vector()
        if self._line is None:
            self._line = DelayLine(max(self.steps.values()), vector)
            self.stance = vector[36:38] > self.p["stance_load_threshold"]
        else:
            self._line.push(vector)
        long, medium, short = (Sensors.from_vector(self._line.get(self.steps[k])) for k in ("long", "medium", "short"))
        self._update_phase(medium, short)
        u = self.excitations(long=long, medium=medium, short=short)
        self.time += self.dt
        return u

    def _update_phase(self, medium: Sensors, short: Sensors) -> None:
        """Stance/swing from the delayed contact signal; records touch-down times and take-off lean."""
        loaded = medium.load > self.p["stance_load_threshold"]
        stance = loaded & (self.stance | (medium.foot_ahead > self.p["landing_threshold"]))
        self.touchdown_time[stance & ~self.stance] = self.time
        took_off = ~stance & self.stance
        self.lean_takeoff[took_off] = short.lean - self.p["theta_ref"]
        self.stance = stance

    def trailing(self) -> np.ndarray:
        """Per leg: in double support and the other leg touched down more recently."""
        both = self.stance.all()
        return np.array([both and self.touchdown_time[1] > self.touchdown_time[0],
                         both and self.touchdown_time[0] > self.touchdown_time[1]])

    def excitations(self, *, long: Sensors, medium: Sensors, short: Sensors) -> np.ndarray:
        """The reflex laws on delayed sensor samples; shape (16,) in ``actuator_names`` order."""
        p = self.p
        pos = lambda x: np.maximum(x, 0.0)  # noqa: E731  [x]^+
        trailing = self.trailing()
        u = np.zeros((2, len(MUSCLES)))
        for leg in range(2):
            other = 1 - leg
            ta_stretch = p["G_TA"] * pos(long.length[leg, TA] - p["l_off_TA"])
            rf_stretch = p["G_RF"] * pos(short.length[leg, RF] - p["l_off_RF"])
            u[leg, RF] = p["S0_RF"] + rf_stretch
            if self.stance[leg]:
                u[leg, SOL] = p["S0_SOL"] + p["G_SOL"] * long.force[leg, SOL]
                u[leg, TA] = p["S0_TA"] + ta_stretch - p["G_SOL_TA"] * long.force[leg, SOL]
                u[leg, GAS] = p["S0_GAS"] + p["G_GAS"] * long.force[leg, GAS]
                over = medium.knee_angle[leg] - p["phi_k_off"]
                over_extension = over if (over > 0 and medium.knee_velocity[leg] > 0) else 0.0
                u[leg, VAS] = (p["S0_VAS"] + p["G_VAS"] * medium.force[leg, VAS] - p["k_phi"] * over_extension
                               - trailing[leg] * p["k_bw"] * pos(medium.load[other]))
                pd = p["k_p"] * (short.lean - p["theta_ref"]) + p["k_d"] * short.lean_rate
                share = np.clip(short.load[leg], 0.0, 1.0) if p["load_sharing"] > 0 else 1.0
                u[leg, HAM] = p["S0_BAL"] + min(share * pos(pd), 1.0)
                u[leg, GLU] = p["glu_stance_factor"] * (p["S0_BAL"] + min(share * pos(pd), 1.0)
                                                        - trailing[leg] * p["delta_S"])
                u[leg, HFL] = p["S0_BAL"] + min(share * pos(-pd), 1.0) + trailing[leg] * p["delta_S"]
            else:
                u[leg, SOL] = p["S0_SOL"]
                u[leg, GAS] = p["S0_GAS"]
                u[leg, VAS] = 0.0
                u[leg, TA] = p["S0_TA"] + ta_stretch
                u[leg, HFL] = (p["S0_HFL"] + p["G_HFL"] * pos(short.length[leg, HFL] - p["l_off_HFL"])
                               - p["G_HAM_HFL"] * pos(short.length[leg, HAM] - p["l_off_HAM"])
                               + p["k_lean"] * self.lean_takeoff[leg])
                u[leg, HAM] = p["S0_HAM"] + p["G_HAM"] * short.force[leg, HAM]
                u[leg, GLU] = p["S0_GLU"] + p["G_GLU"] * short.force[leg, GLU]
        return np.clip(u.ravel(), p["excitation_min"], p["excitation_max"])


# --- closed-loop walking on the musculoskeletal biped -----------------------------------
FALL_HIP_HEIGHT = 0.6  # m: below this the hip has collapsed
FALL_TRUNK_ANGLE = 1.0  # rad from vertical
CONTROL_DT = 0.001  # s, controller period (2 model steps of 0.5 ms); delays are whole periods
INITIAL_ACTIVATION = 0.05  # muscle activation of the start posture


def walking_posture(model, params: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(qpos, qvel, act) of GH2010's start: right leg in early stance, left swung forward,
    forward speed ``init_speed``; the lowest contact point on the floor, each muscle
    at ``INITIAL_ACTIVATION`` and its equilibrium fibre length."""
    import mujoco

    from gait_envs.models.musculo import MusculoBiped, equilibrium_act

    data = mujoco.MjData(model)
    biped = MusculoBiped(model, data)
    qpos = model.qpos0.copy()
    angles = {"theta_t": TRUNK_LEAN_SIGN * params["init_trunk_lean"], "y": 0.0}
    for side, role in (("R", "stance"), ("L", "swing")):
        for joint in ("hip", "knee", "ankle"):
            angles[f"{joint}_{side}"] = params[f"init_{role}_{joint}"]
    for name, value in angles.items():
        qpos[model.joint(name).qposadr[0]] = value
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    lowest = min(biped.foot_points(s)[:, 1].min() for s in SIDES)
    qpos[model.joint("y").qposadr[0]] = -lowest
    qvel = np.zeros(model.nv)
    qvel[model.joint("x").dofadr[0]] = params["init_speed"]
    return qpos, qvel, equilibrium_act(model, qpos, INITIAL_ACTIVATION)


def fell(biped) -> bool:
    """A fall: non-finite state, hip below ``FALL_HIP_HEIGHT`` or trunk beyond ``FALL_TRUNK_ANGLE``."""
    data = biped.data
    if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
        return True
    return bool(biped.joint_angle("y") < FALL_HIP_HEIGHT or abs(biped.trunk_angle) > FALL_TRUNK_ANGLE)


def control_substeps(timestep: float) -> int:
    """Model steps of ``timestep`` s per controller period ``CONTROL_DT``; ValueError unless
    they divide it exactly."""
    substeps = int(round(CONTROL_DT / timestep)) if np.isfinite(timestep) and timestep > 0 else 0
    if substeps < 1 or abs(substeps * timestep - CONTROL_DT) > 1e-9:
        raise ValueError(f"model timestep {timestep} s does not divide the control period {CONTROL_DT} s")
    return substeps


def walk(model, *, duration: float, params: Mapping[str, float] | None = None, stop_on_fall: bool = True,
         record: bool = True, metabolic: bool = True, progress=None) -> dict[str, np.ndarray]:
    """Simulates reflex walking from ``walking_posture`` for ``duration`` seconds.

    The controller runs every ``CONTROL_DT``; its excitations are held in between.
    Returns records at each control instant (nodes): ``t``, ``qpos``, ``qvel``,
    ``act`` (plus the final state), and per interval ``ctrl`` (excitations in the
    model's actuator order), ``grf`` (R/L, x/z, N), ``metabolic`` (W/kg),
    ``activation`` (``actuator_names`` order), ``moment`` (muscle generalised
    forces), ``com_velocity`` (whole-body COM (x, z) at the nodes, m/s); ``fell``
    and ``duration`` (time walked).  ``grf`` samples the contact law at the
    nodes; ``impulse_grf`` gives the interval-mean total GRF from the momentum change.  ``progress(t)`` is called
    every simulated second.  ``record=False`` keeps only ``t``, ``qpos`` (fast, for searches);
    ``metabolic=False`` leaves ``metabolic`` empty (its Python read-out is a third of a recorded walk's time).
    """
    import mujoco

    from gait_envs.models.musculo import MusculoBiped

    if not np.isfinite(duration) or duration <= 0:
        raise ValueError(f"walk duration must be a positive number of seconds, got {duration!r}")
    data = mujoco.MjData(model)
    biped = MusculoBiped(model, data)
    controller = ReflexController(dt=CONTROL_DT, params=params)
    substeps = control_substeps(model.opt.timestep)
    data.qpos[:], data.qvel[:], data.act[:] = walking_posture(model, controller.p)
    order = controller.order_for(model)
    activation_order = [biped.muscle_names.index(n) for n in controller.actuator_names]
    periods = int(round(duration / CONTROL_DT))
    per_second = int(round(1.0 / CONTROL_DT))
    rec = {k: [] for k in ("t", "qpos", "qvel", "act", "ctrl", "grf", "metabolic", "activation", "moment",
                           "com_velocity")}
    has_fallen = False
    for k in range(periods):
        mujoco.mj_forward(model, data)  # derived quantities (GRF, muscle forces) of this state
        data.ctrl[order] = controller(biped)
        rec["t"].append(data.time)
        rec["qpos"].append(data.qpos.copy())
        if record:
            rec["qvel"].append(data.qvel.copy())
            rec["act"].append(data.act.copy())
            rec["ctrl"].append(data.ctrl.copy())
            rec["grf"].append([biped.contact_force(s) for s in SIDES])
            if metabolic:
                rec["metabolic"].append(biped.metabolic_rate())
            rec["activation"].append(biped.activations[activation_order])
            rec["moment"].append(data.qfrc_actuator.copy())
            mujoco.mj_subtreeVel(model, data)
            rec["com_velocity"].append(data.subtree_linvel[0][[0, 2]].copy())
        mujoco.mj_step(model, data, nstep=substeps)
        if progress is not None and (k + 1) % per_second == 0:
            progress(data.time)
        if fell(biped):
            has_fallen = True
            if stop_on_fall:
                break
    rec["t"].append(data.time)
    rec["qpos"].append(data.qpos.copy())
    if record:
        rec["qvel"].append(data.qvel.copy())
        rec["act"].append(data.act.copy())
        mujoco.mj_forward(model, data)
        mujoco.mj_subtreeVel(model, data)
        rec["com_velocity"].append(data.subtree_linvel[0][[0, 2]].copy())
    out = {k: np.asarray(v, dtype=float) for k, v in rec.items()}
    out["fell"] = np.array(has_fallen)
    out["duration"] = np.array(data.time)
    return out


def impulse_grf(traj: Mapping[str, np.ndarray], *, body_mass: float, gravity: float) -> np.ndarray:
    """Total ground reaction force (x, z) [N] averaged over each control interval, from the
    whole body's momentum change: M dv_com/dt + (0, M g).  Only the floor pushes the body
    from outside, so this is the force the integrator actually applied, whatever the
    contact law's value at the nodes (see docs/model-notes.md, Reflex controller)."""
    dv = np.diff(traj["com_velocity"], axis=0) / np.diff(traj["t"])[:, None]
    return body_mass * (dv + np.array([0.0, gravity]))


def walking_state(model, *, settle: float = 4.0, params: Mapping[str, float] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(qpos, qvel, act) of the reflex walk at the first right heel strike after ``settle``
    seconds: an initial state of walking for ``MaxSpeed-v0``/``Walk-v0``
    (``reset(options={"initial_state": ...})``).  Raises ``RuntimeError`` if the walk falls first."""
    traj = walk(model, duration=settle + 2.0, params=params)
    t, fz = traj["t"][:-1], traj["grf"][:, 0, 1]
    loaded = fz > load_params(params)["stance_load_threshold"] * body_weight(model)
    strikes = np.flatnonzero(loaded[1:] & ~loaded[:-1] & (t[1:] >= settle)) + 1
    if bool(traj["fell"]) or len(strikes) == 0:
        raise RuntimeError(f"the reflex walk fell or took no step after {settle} s (walked {float(traj['duration']):.2f} s)")
    k = strikes[0]
    return traj["qpos"][k].copy(), traj["qvel"][k].copy(), traj["act"][k].copy()
