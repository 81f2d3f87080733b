"""A running step of the musculoskeletal biped made from the Ch. 3 PD jog: the max-speed chain's
``jog`` stage (``gait-reproduce max-speed --run-source jog``, issue 11).

Every continuation from the reflex walk stalls where the walk would have to become a run
(docs/model-notes.md, "Session 20"); this stage starts from a motion that already runs.

1. One steady step of the SLIP biped's PD jog (``controllers.jog.run_jog``), right touchdown to left
   touchdown, replayed finely (``jog_step``).
2. Its hip, trunk and feet mapped onto the thigh-shank-foot legs by inverse kinematics
   (``mapped_motion``): a loaded foot stays where it landed, as deep in the floor as eq. 5.8 needs to
   carry the hip's vertical acceleration; a swing foot clear of the floor.
3. Muscle states and excitations by static optimisation at each node (``static_optimisation``).
4. What the muscles cannot carry, and every other inconsistency of the mapped motion, carried by a
   residual motor at each of the nine joints (``residual_model``); restored at the step's own speed
   and step time.
5. The residual motors' range shrunk in steps (``RESIDUAL_SCHEDULE``), the step moved on the way from
   the jog's speed and step time (3.91 m/s, 0.423 s) to the 3.15 m/s run's (0.362 s) and from
   bounds widened to hold the mapped motion to Appendix B's, the root's motors (forces from outside
   the body) removed before the joints'; each step a restoration at the RK4
   steps the step's stiffness asks for (``max_speed.stable_substeps``).  Then the motors removed
   and the step restored on the sprint model itself.  With the "run" mapping the jog's step is scaled
   to the run's speed and step time first (``JogStep.scaled``), so that every homotopy step is at the
   run within Appendix B's bounds (``RUN_SCHEDULE``).

The end is a periodic step of the sprint model at the run's speed and step time within Appendix B's
bounds, where ``max_speed.periodic_run`` would take the walk; its IPOPT starts there.  Where that end is
not feasible it is restored slower, the step time held (``max_speed.slower_run``, ``max_speed.BACKOFF`` m/s at a
time), until one is: the chain's run stage is then at that speed.  At the jog's
own speed the muscles cannot carry the step: with the motors below 2.5 % of their range the
restorations creep (docs/model-notes.md, "Session 21"); at the run's the step is feasible with them at
2.5 % (``results/max-speed-jog-s22``), and with the root's removed and the joints' at 1.25 %, all at the
stance hip and knee (``results/max-speed-jog-s23``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import least_squares, lsq_linear
from scipy.signal import savgol_filter

from gait_envs import muscle as hill
from gait_envs.contact import ContactParameters
from gait_envs.controllers.jog import run_jog
from gait_envs.gait import REPLAY_SUBSTEPS, resimulate
from gait_envs.io import read_json, read_solution, write_json, write_solution
from gait_envs.models import (RESIDUAL_PREFIX, SIDES, SLIP_BIPED, apply_edits, body_mass, load_model,
                              load_model_with_residuals)
from gait_envs.models.musculo import JOINTS, LEG_JOINTS, MUSCULO_BIPED, set_contact_points
from gait_envs.optimizers import Guess, MultipleShooting, solution_guess
from gait_envs.optimizers.feasibility import reseat
from gait_envs.optimizers.shooting import solution_arrays
from gait_envs.studies import max_speed as ms
from gait_envs.studies.musculo_step import FIBRE_BOUNDS, LEG_ANGLES

JOG_DISTANCE = 20.0  # m: the thesis' jog (results/jog)
LOADED_SHARE = 0.01  # a SLIP foot with a vertical GRF above this share of body weight is on the floor
HIP_RAISE = 0.02  # m: the mapped hip above the SLIP's (at its height the mid-stance knee flexion asks the ankle past 20 deg)
SWING_SCALE = 0.9  # a swing foot's offset from the hip, scaled to this leg (0.954 m to the sole)
FOOT_CLEARANCE = 0.02  # m: a swing foot's heel and ball at least this high
ANGLE_MARGIN = 0.01  # rad: the mapped joint angles stay this far inside Appendix B's bounds
SMOOTHING = (7, 3)  # Savitzky-Golay window [nodes] and order of the mapped leg angles before they are differentiated
MOMENT_WEIGHT = 10.0  # 1/(N m): static optimisation's weight of a joint-moment miss against the squared force shares
FORCE_FLOOR = 0.01  # share of F_max every muscle carries at least (a slack tendon leaves the fibre length undefined)
FIBRE_MARGIN = 0.01  # x l_opt: the fibre lengths kept this far inside FIBRE_BOUNDS
RESIDUAL_MARGIN = 1.5  # a residual motor's gear: this x the largest generalised force it carries in the mapped motion
RESIDUAL_FLOOR = 50.0  # N or N m: the smallest gear
ROOT_JOINTS = JOINTS[:3]  # the root's motors (x, y, trunk pitch): forces from outside the body, not joint moments
# the homotopy's steps (residual range, share, root range; a pair's root range is its range): the residual controls'
# range halved from 0.4 at the jog's speed and step time (the first step at its widest, session 21); then widened
# to 0.025 again while the step moves in two halves to the run's (share 1): the motors at the bound of a small range
# leave it no room, and from range 0.025's end, motors at that bound, the second half stalls ("Session 22"); at the
# run the root's motors removed at once with the joints' widened to 0.05 (a steady 35 N push at x is what the
# motion lacks, and only the legs can give it: session 23), then the joints' halved to 0.0015
RESIDUAL_SCHEDULE = ((1.0, 0.0), (0.4, 0.0), (0.2, 0.0), (0.1, 0.0), (0.05, 0.0), (0.025, 0.0), (0.0125, 0.0),
                     (0.006, 0.0), (0.003, 0.0), (0.0015, 0.0), (0.025, 0.5), (0.025, 1.0), (0.05, 1.0, 0.0),
                     (0.025, 1.0, 0.0), (0.0125, 1.0, 0.0), (0.006, 1.0, 0.0), (0.003, 1.0, 0.0), (0.0015, 1.0, 0.0))
# the "run" mapping (``JogStep.scaled``): the jog's step scaled to the run's speed and step time before it is
# mapped, so that the whole homotopy is at the run and within Appendix B's bounds; the residual range halved from 1,
# the root's motors removed with the joints' widened to 0.1 (at 0.05 the stance hip's motor sat at its bound, 161 N m,
# and the step stalled at 3.8e-3: session 24), then the joints' halved to 0.0015
RUN_SCHEDULE = ((1.0, 1.0), (0.4, 1.0), (0.2, 1.0), (0.1, 1.0), (0.05, 1.0), (0.1, 1.0, 0.0), (0.05, 1.0, 0.0),
                (0.025, 1.0, 0.0), (0.0125, 1.0, 0.0), (0.006, 1.0, 0.0), (0.003, 1.0, 0.0), (0.0015, 1.0, 0.0))
SCHEDULES = {"slip": RESIDUAL_SCHEDULE, "run": RUN_SCHEDULE}  # each mapping's default (ms.JOG_MAPPINGS)
HOMOTOPY_ITERATIONS = 25  # Levenberg-Marquardt iterations per homotopy step (stopped earlier where it creeps)


@dataclass(frozen=True)
class JogStep:
    """One step of the SLIP jog at its replay's samples: ``t`` [s] from the right touchdown, ``hip``
    (samples, 2) and ``feet`` (samples, side, 2) x forward and z up [m], ``lean`` the trunk's pitch
    [rad, + forward], ``loaded`` (samples, side) feet on the floor."""

    t: np.ndarray
    hip: np.ndarray
    feet: np.ndarray
    lean: np.ndarray
    loaded: np.ndarray

    @property
    def speed(self) -> float:
        return float((self.hip[-1, 0] - self.hip[0, 0]) / self.t[-1])

    def scaled(self, speed: float, step_time: float) -> JogStep:
        """The step at ``speed`` [m/s] and ``step_time`` [s]: time scaled by s = step_time / its own, the
        horizontal positions (from the hip's first) by the step lengths' ratio, the heights' excursions (the
        hip's about its mean, the feet's above the floor) by s^2, so that a flight stays ballistic and the
        vertical impulse per step stays body weight x step time; the lean and the loading kept."""
        if not (np.isfinite(speed) and speed > 0 and np.isfinite(step_time) and step_time > 0):
            raise ValueError(f"a scaled jog step needs speed > 0 and step_time > 0, got {speed!r} and {step_time!r}")
        s = step_time / float(self.t[-1])
        k = speed * step_time / float(self.hip[-1, 0] - self.hip[0, 0])
        x0, mean = self.hip[0, 0], float(np.mean(self.hip[:, 1]))
        hip = np.column_stack([x0 + k * (self.hip[:, 0] - x0), mean + s * s * (self.hip[:, 1] - mean)])
        feet = np.stack([x0 + k * (self.feet[..., 0] - x0), s * s * self.feet[..., 1]], axis=-1)
        return JogStep(self.t * s, hip, feet, self.lean.copy(), self.loaded.copy())


def _pitch(xmat: np.ndarray) -> float:
    """A body's pitch: its z axis from vertical, + forward [rad]."""
    m = xmat.reshape(3, 3)
    return float(np.arctan2(m[0, 2], m[2, 2]))


def _sole_pitch(xmat: np.ndarray) -> float:
    """A foot's pitch: its x axis from horizontal, + toes up [rad]."""
    m = xmat.reshape(3, 3)
    return float(np.arctan2(m[2, 0], m[0, 0]))


def jog_step(distance: float = JOG_DISTANCE) -> JogStep:
    """The last right-to-left step of the PD jog over ``distance`` m that ends before its finish,
    from its replay at ``REPLAY_SUBSTEPS`` (the jog's own study, ``studies.jog``)."""
    result = run_jog(distance=distance)
    if result.finish_time is None:
        raise RuntimeError(f"the PD jog did not finish {distance:g} m (fell: {result.fell})")
    slip = load_model(SLIP_BIPED)
    fine = resimulate(slip, result.solution(), substeps=REPLAY_SUBSTEPS)
    loaded = fine["grf"][:, [1, 3]] > LOADED_SHARE * fine["body_weight"]
    landing = [np.flatnonzero(loaded[1:, k] & ~loaded[:-1, k]) + 1 for k in range(2)]
    before = fine["t"] <= result.finish_time
    pairs = [(r, int(landing[1][landing[1] > r][0])) for r in landing[0]
             if np.any(landing[1] > r) and before[landing[1][landing[1] > r][0]]]
    if not pairs:
        raise RuntimeError(f"the PD jog over {distance:g} m has no right-then-left step before its finish")
    first, last = pairs[-1]
    data = mujoco.MjData(slip)
    hip, feet, lean = [], [], []
    trunk, hip_body = slip.body("trunk").id, slip.body("hip").id
    sites = [slip.site(f"foot_{side}").id for side in SIDES]
    for q in fine["qpos"][first:last + 1]:
        data.qpos[:] = q
        mujoco.mj_kinematics(slip, data)
        hip.append(data.xpos[hip_body][[0, 2]].copy())
        feet.append([data.site_xpos[s][[0, 2]].copy() for s in sites])
        lean.append(_pitch(data.xmat[trunk]))
    t = fine["t"][first:last + 1]
    return JogStep(t - t[0], np.array(hip), np.array(feet), np.array(lean), loaded[first:last + 1].copy())


def _foot_points(model: mujoco.MjModel, side: str) -> list[int]:
    """The active contact sites of a foot (heel and ball on the sprint model)."""
    return [i for i in range(model.nsite)
            if model.site(i).name.startswith(f"contact_{side}") and model.site_user[i, 0] > 0]


def mapped_motion(model: mujoco.MjModel, step: JogStep, n_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], qpos) of ``step`` at ``n_nodes`` nodes on ``model`` (the sprint model): the hip at the
    SLIP's height + ``HIP_RAISE`` (unscaled, so that a flight stays ballistic), the trunk at its lean;
    a loaded foot's sole middle where the SLIP foot is, its ball as deep in the floor as carries
    body mass x (the hip's vertical acceleration + g) on the foot's points at rest (eq. 5.8's static
    part), its heel no deeper, the sole near flat; a swing foot's ankle at the SLIP foot's offset from
    the hip x ``SWING_SCALE``, its points ``FOOT_CLEARANCE`` above the floor.  The leg angles are
    smoothed (``SMOOTHING``) and x starts at 0."""
    if n_nodes < max(SMOOTHING[0], 4):
        raise ValueError(f"mapped_motion needs n_nodes >= {max(SMOOTHING[0], 4)}, got {n_nodes!r}")
    t = np.linspace(0.0, float(step.t[-1]), n_nodes)
    hip = np.column_stack([np.interp(t, step.t, step.hip[:, k]) for k in range(2)])
    lean = np.interp(t, step.t, step.lean)
    feet = np.stack([np.column_stack([np.interp(t, step.t, step.feet[:, s, k]) for k in range(2)])
                     for s in range(2)], axis=1)
    nearest = np.searchsorted(step.t, t).clip(0, len(step.t) - 1)
    loaded = step.loaded[nearest]
    height = hip[:, 1] + HIP_RAISE
    h = t[1] - t[0]
    load = np.maximum(body_mass(model) * (np.gradient(np.gradient(height, h), h) - model.opt.gravity[2]), 0.0)
    index = {name: model.joint(name).qposadr[0] for name in JOINTS}
    data = mujoco.MjData(model)
    points = {side: _foot_points(model, side) for side in SIDES}
    contact = ContactParameters(model, points["R"][0])
    sole_middle = float(np.mean(model.site_pos[points["R"], 0]))  # m ahead of the ankle
    sole_depth = float(-np.mean(model.site_pos[points["R"], 2]))  # m below the ankle
    lo = [LEG_ANGLES[j][0] + ANGLE_MARGIN for j in LEG_JOINTS]
    hi = [LEG_ANGLES[j][1] - ANGLE_MARGIN for j in LEG_JOINTS]
    qpos = np.zeros((n_nodes, model.nq))
    previous = {side: np.clip([0.3, -0.5, 0.0], lo, hi) for side in SIDES}

    def place(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)

    for i in range(n_nodes):
        q = model.qpos0.copy()
        q[index["x"]] = hip[i, 0]
        place(q)
        q[index["y"]] += height[i] - data.xpos[model.body("thigh_R").id][2]

        def trunk_miss(a):
            q[index["theta_t"]] = a[0]
            place(q)
            return [_pitch(data.xmat[model.body("trunk").id]) - lean[i]]

        least_squares(trunk_miss, [0.0])
        for k, side in enumerate(SIDES):
            columns = [index[f"{j}_{side}"] for j in LEG_JOINTS]
            foot, heel, ball = model.body(f"foot_{side}").id, points[side][0], points[side][-1]
            stance = bool(loaded[i, k]) and loaded[:, k].sum() > 1
            depth = contact.static_penetration(load[i] / len(points[side])) if stance else 0.0
            place(q)
            hip_x = data.xpos[model.body(f"thigh_{side}").id][0]
            ankle_x = feet[i, k, 0] - sole_middle if stance else hip_x + SWING_SCALE * (feet[i, k, 0] - hip[i, 0])
            ankle_z = sole_depth + SWING_SCALE * max(feet[i, k, 1], 0.0)

            def miss(a):
                q[columns] = a
                place(q)
                r = [data.xpos[foot][0] - ankle_x]
                z_heel, z_ball = data.site_xpos[heel][2], data.site_xpos[ball][2]
                if stance:
                    r += [z_ball + depth, 3.0 * min(z_heel + depth, 0.0), 0.05 * _sole_pitch(data.xmat[foot])]
                else:
                    r += [data.xpos[foot][2] - ankle_z, 3.0 * min(z_heel - FOOT_CLEARANCE, 0.0),
                          3.0 * min(z_ball - FOOT_CLEARANCE, 0.0), 0.05 * a[2]]
                r.append(0.01 * a[1] if a[1] < -0.05 else 0.0)  # a flexed knee, not a hyperextended one
                return r

            solution = least_squares(miss, np.clip(previous[side], lo, hi), bounds=(lo, hi))
            q[columns] = previous[side] = solution.x
        qpos[i] = q
    legs = [index[f"{j}_{s}"] for s in SIDES for j in LEG_JOINTS]
    qpos[:, legs] = savgol_filter(qpos[:, legs], SMOOTHING[0], SMOOTHING[1], axis=0, mode="interp")
    qpos[:, index["x"]] -= qpos[0, index["x"]]
    return t, qpos


def moment_arms(model: mujoco.MjModel, data: mujoco.MjData, p: hill.MuscleParameters, qpos: np.ndarray) -> np.ndarray:
    """(muscles, nv): the generalised force per newton of each muscle's tendon force at ``qpos``, minus
    MuJoCo's actuator moment of its path (a muscle's actuator force is -F_SEE: the tendon force acts
    on the path; only l_MT moves rho of it, ``gait_envs.muscle``)."""
    data.qpos[:] = qpos
    mujoco.mj_fwdPosition(model, data)
    dense = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(dense, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    return -dense[p.actuator]


@dataclass(frozen=True)
class StaticOptimisation:
    """Muscle states of a prescribed motion: ``act`` (nodes, na) fibre lengths and activations,
    ``excitation`` (intervals, muscles), ``tendon_force`` (nodes, muscles) [N], ``needed_activation``
    (nodes, muscles) before its clip to [a_min, 1], ``residual`` (nodes, nv) the generalised forces the
    muscles leave to others [N, N m] (all of the root's)."""

    act: np.ndarray
    excitation: np.ndarray
    tendon_force: np.ndarray
    needed_activation: np.ndarray
    residual: np.ndarray


def static_optimisation(model: mujoco.MjModel, t: np.ndarray, qpos: np.ndarray) -> StaticOptimisation:
    """At each node the tendon forces in [FORCE_FLOOR, 1] F_max that meet the leg joints' moments of the
    motion's inverse dynamics (``mj_inverse``: contact and passive moments included) with the least
    sum of squared force shares; each fibre then at the length its tendon's stretch leaves (eq. 5.1's
    series element), the activation that carries the force at the fibre's velocity (its lengths
    differenced), and the excitation that moves the activation from node to node (He et al.'s
    activation dynamics, inverted per interval)."""
    p = hill.parameters(model)
    data = mujoco.MjData(model)
    qvel = np.gradient(qpos, t, axis=0)
    qacc = np.gradient(qvel, t, axis=0)
    dofs = [model.joint(f"{j}_{s}").dofadr[0] for s in SIDES for j in LEG_JOINTS]
    n, muscles = len(t), len(p.actuator)
    force, l_mt, residual = np.zeros((n, muscles)), np.zeros((n, muscles)), np.zeros((n, model.nv))
    for i in range(n):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[i], qvel[i], qacc[i]
        mujoco.mj_inverse(model, data)
        needed = data.qfrc_inverse.copy()
        arms = moment_arms(model, data, p, qpos[i])  # leaves data's positions at node i
        l_mt[i] = hill.musculotendon_length(model, data, p)
        system = np.vstack([MOMENT_WEIGHT * arms[:, dofs].T, np.diag(1.0 / p.f_max)])
        target = np.concatenate([MOMENT_WEIGHT * needed[dofs], np.zeros(muscles)])
        force[i] = lsq_linear(system, target, bounds=(FORCE_FLOOR * p.f_max, p.f_max)).x
        residual[i] = needed - arms.T @ force[i]
    strain = p.eps_ref * np.sqrt(force / p.f_max)
    fibre = np.clip(l_mt - p.l_slack * (1.0 + strain), (FIBRE_BOUNDS[0] + FIBRE_MARGIN) * p.l_opt,
                    (FIBRE_BOUNDS[1] - FIBRE_MARGIN) * p.l_opt)
    lbar = fibre / p.l_opt
    vbar = np.clip(np.gradient(fibre, t, axis=0) / (p.v_max * p.l_opt), hill.VBAR_MIN, hill.VBAR_MAX)
    f_hpe, f_lpe = hill.parallel_forces(lbar, p.w, p.f_max)
    active = p.f_max * np.maximum(hill.force_length(lbar, p.w, p.c) * hill.force_velocity(vbar, p.K, p.N), 1e-6)
    needed_activation = (force - f_hpe + f_lpe) / active
    a = np.clip(needed_activation, p.a_min, 1.0)
    act = np.zeros((n, model.na))
    for k, actuator in enumerate(p.actuator):
        adr = model.actuator_actadr[actuator]
        act[:, adr], act[:, adr + 1] = fibre[:, k], a[:, k]
    # (u - a)(u / t_act + (1 - u) / t_deact) = da/dt, solved for u on each interval
    rate = np.diff(a, axis=0) / np.diff(t)[:, None]
    curvature, slope = 1.0 / p.t_act - 1.0 / p.t_deact, 1.0 / p.t_deact
    b, c = slope - a[:-1] * curvature, -a[:-1] * slope - rate
    root = (-b + np.sqrt(np.maximum(b * b - 4.0 * curvature * c, 0.0))) / (2.0 * curvature)
    fastest_fall = (p.a_min - a[:-1]) * (p.a_min / p.t_act + (1.0 - p.a_min) / p.t_deact)
    excitation = np.where(rate <= fastest_fall, p.a_min, np.clip(root, p.a_min, 1.0))  # beyond it: as fast as it can
    return StaticOptimisation(act, excitation, force, needed_activation, residual)


def residual_model(gears: np.ndarray, edits=()) -> mujoco.MjModel:
    """The sprint model (``max_speed.sprint_model``) with ``edits`` and a residual motor of gear
    ``gears[j]`` at each joint j of ``JOINTS``, after the 16 muscles."""
    model = load_model_with_residuals(MUSCULO_BIPED, dict(zip(JOINTS, map(float, gears))))
    set_contact_points(model, "sprint")
    return apply_edits(model, list(edits))


def residual_columns(model: mujoco.MjModel) -> np.ndarray:
    """The controls of a model's residual motors."""
    return np.array([i for i in range(model.nu) if model.actuator(i).name.startswith(RESIDUAL_PREFIX)])


def mapped_guess(model: mujoco.MjModel, step: JogStep, n_nodes: int) -> tuple[Guess, np.ndarray]:
    """(guess on ``residual_model(gears)``, gears): ``step`` mapped (``mapped_motion``), its muscle
    states by ``static_optimisation``, its residual motors' controls the generalised forces the
    muscles leave (node means per interval) over gears of ``RESIDUAL_MARGIN`` x their largest."""
    t, qpos = mapped_motion(model, step, n_nodes)
    muscles = static_optimisation(model, t, qpos)
    gears = np.maximum(RESIDUAL_MARGIN * np.abs(muscles.residual).max(axis=0), RESIDUAL_FLOOR)
    shares = muscles.residual / gears
    controls = np.hstack([muscles.excitation, 0.5 * (shares[:-1] + shares[1:])])
    states = np.hstack([qpos, np.gradient(qpos, t, axis=0), muscles.act])
    return Guess(float(t[-1]), states, controls), gears


def _speed(guess: Guess) -> float:
    return float((guess.states[-1, 0] - guess.states[0, 0]) / guess.final_time)


def _restored(model: mujoco.MjModel, guess: Guess, bounds, *, speed: float, n_nodes: int, threads: int,
              iterations: int, scale: float | None = None, root_scale: float | None = None,
              reseat_muscles: bool = False):
    """(end, shooting, its step record) of ``guess`` restored on ``run_problem`` of ``model`` at ``speed``
    and its own step time within the state ``bounds``, at the RK4 steps its stiffness asks for; with
    ``scale`` the residual controls limited to [-scale, scale] (and ``guess``' clipped there), the root's
    (``ROOT_JOINTS``) to [-root_scale, root_scale] where that is given (0: removed); with
    ``reseat_muscles`` its muscle states first re-made by integration (``feasibility.reseat``: the static
    optimisation's fibre lengths and activations leave defects that no derivative is needed for)."""
    controls = guess.controls.copy()
    columns = residual_columns(model)
    roots = {model.actuator(RESIDUAL_PREFIX + joint).id for joint in ROOT_JOINTS} if columns.size else set()
    ranges = np.array([scale if root_scale is None or c not in roots else root_scale for c in columns])
    if scale is not None:
        controls[:, columns] = np.clip(controls[:, columns], -ranges, ranges)
    guess = Guess(guess.final_time, guess.states, controls)
    problem = ms.run_problem(model, n_nodes=n_nodes, substeps=ms.stable_substeps(model, guess, n_nodes),
                             speed=speed, stride_frequency=0.5 / guess.final_time)
    for c, limit in zip(columns, ranges):
        problem.bound_control(model.actuator(c).name, -limit, limit)
    shooting = MultipleShooting(problem, threads=threads)
    try:
        if reseat_muscles:
            lo, hi = bounds
            margin = ms.GUESS_MARGIN * (hi - lo)
            w = shooting.scale(shooting.pack(guess.final_time, np.clip(guess.states, lo + margin, hi - margin),
                                             guess.controls))
            guess = Guess(*shooting.unpack(shooting.unscale(reseat(shooting, w, ms.muscle_state_columns(problem)))))
        end = ms.restore_within(shooting, guess, bounds, max_iterations=iterations, stall=ms.RESTORATION_STALL)
        end, _ = ms.finish_step(shooting, end, bounds)
        return end, shooting, ms.step_record(shooting, Guess(*shooting.unpack(shooting.unscale(end.w))))
    except BaseException:
        shooting.close()
        raise


def backoff_file(folder: Path, speed: float | None = None) -> Path:
    """A jog stage's motor-free end at the run (``speed`` None: motor_free.npz) or a back-off's end at
    ``speed`` [m/s] (backoff/speed_V.npz), in the solution format."""
    return Path(folder) / ("motor_free.npz" if speed is None else f"backoff/speed_{speed:g}.npz")


def checked_schedule(schedule) -> tuple[tuple[float, float, float], ...]:
    """``schedule`` as (residual range, share, root range) steps (a (range, share) pair's root range is its
    range), or a ValueError naming what is wrong: ranges in (0, 1], root ranges in [0, 1] (0: the root's
    motors removed), shares in [0, 1] that never fall; a step that keeps the share shrinks the root's range,
    or the range with the root's held.  The ranges may rise again where the share moves (motors at the bound
    of a small range leave the step no room to move), the joints' also where the root's falls (the legs
    take over what the root's motors gave)."""
    def triple(step) -> tuple[float, float, float]:
        if len(step) not in (2, 3):
            raise ValueError
        return float(step[0]), float(step[1]), float(step[2] if len(step) == 3 else step[0])

    try:
        steps = tuple(triple(step) for step in schedule)
    except (TypeError, ValueError):
        raise ValueError(f"schedule must be (residual range, share[, root range]) steps, got {schedule!r}") from None
    ranges, shares, roots = (np.array([step[k] for step in steps]) for k in range(3))
    kept = np.diff(shares) == 0
    moves = (np.diff(roots) < 0) | ((np.diff(ranges) < 0) & (np.diff(roots) == 0))
    if (not steps or np.any(~(ranges > 0) | (ranges > 1)) or np.any(~(roots >= 0) | (roots > 1))
            or np.any(~(shares >= 0) | (shares > 1)) or np.any(np.diff(shares) < 0) or np.any(kept & ~moves)):
        raise ValueError(f"schedule must be (residual range in (0, 1], share in [0, 1][, root range in [0, 1]]) "
                         f"steps, the shares never falling, each step that keeps the share shrinking the root's "
                         f"range or the range with the root's held; got {schedule!r}")
    return steps


def recorded_mapping(record: dict) -> str:
    """The mapping a jog stage's homotopy.json or stage.json ``record`` was made with (one written before
    mappings existed: the jog's own step, "slip")."""
    return record.get("mapping", "slip")


def homotopy_step(folder: Path, k: int) -> Path:
    """The file of homotopy step k's end (1-based) in a jog stage's folder: final_time, states, controls
    (on ``residual_model(gears)``) and gears."""
    return Path(folder) / "homotopy_steps" / f"step_{k:02d}.npz"


def jog_stage(model: mujoco.MjModel, *, n_nodes: int, threads: int, folder: Path, iterations: int = HOMOTOPY_ITERATIONS,
              edits=(), resume: bool = False, distance: float = JOG_DISTANCE, schedule=None, mapping: str = "slip",
              speed: float = ms.RUN_SPEED, stride_frequency: float = ms.RUN_STRIDE_FREQUENCY,
              backoff: float = ms.BACKOFF, backoff_steps: int = ms.BACKOFF_STEPS) -> tuple[dict, dict]:
    """The max-speed chain's ``jog`` stage on the sprint model ``model`` (with ``edits``): the jog's step
    mapped (``mapped_guess``; with ``mapping`` "run" scaled to ``speed`` and 1 / (2 ``stride_frequency``)
    first, ``JogStep.scaled``), restored with residual motors at each (range, share, root range) of
    ``schedule`` (``checked_schedule``; None: ``SCHEDULES[mapping]``; ``iterations`` Levenberg-Marquardt
    iterations each, stopped where they creep, then ``max_speed.finish_step``), the step stretched
    (``max_speed.run_guess``) ``share`` of the way from the jog's speed and step time to ``speed`` and
    1 / (2 ``stride_frequency``), its bounds from those widened to hold the mapped step to Appendix B's;
    then without the motors on ``model``; where that end is not feasible, restored ``backoff`` m/s slower
    (``max_speed.slower_run``, the step time held) at each of at most ``backoff_steps`` back-offs until one is.
    Each homotopy step's end and the log go to ``folder`` (homotopy.npz, the last, and ``homotopy_step``'s
    file of each; homotopy.json), the motor-free end and each back-off's to ``backoff_file``'s, their log
    to backoff.json; with ``resume`` the homotopy goes on after the last step written that ``schedule``
    shares (from its kept end, where the written homotopy goes on differently) and was mapped alike, and
    where it was all read back the back-off goes on after its last end (a stage.json written before
    back-offs: its infeasible solution.npz is the motor-free end).  (solution, info): the last end's,
    its ``speed`` and ``step_time`` those it reached."""
    if mapping not in ms.JOG_MAPPINGS:
        raise ValueError(f"mapping must be one of {ms.JOG_MAPPINGS}, got {mapping!r}")
    if not (np.isfinite(backoff) and backoff >= 0 and float(backoff_steps).is_integer() and backoff_steps >= 0):
        raise ValueError(f"a jog stage needs backoff >= 0 m/s and backoff_steps a count >= 0, got {backoff!r} and "
                         f"{backoff_steps!r}")
    schedule = checked_schedule(SCHEDULES[mapping] if schedule is None else schedule)
    begun = time.perf_counter()
    step = jog_step(distance)
    if mapping == "run":
        step = step.scaled(speed, 0.5 / stride_frequency)
    mapped, gears = mapped_guess(model, step, n_nodes)
    jog_speed, jog_time = _speed(mapped), mapped.final_time

    def target(share: float) -> tuple[float, float, tuple[np.ndarray, np.ndarray]]:
        """(speed, step time, state bounds) ``share`` of the way from the jog to the run."""
        v, tf = ms.continuation_target(mapped, share, speed=speed, stride_frequency=stride_frequency)
        probe = ms.run_problem(model, n_nodes=n_nodes, substeps=1, speed=v, stride_frequency=0.5 / tf)
        return v, tf, ms.relaxed_bounds(probe, mapped.states, 1.0 - share)

    guess, share = mapped, 0.0
    checkpoint, record = folder / "homotopy.npz", folder / "homotopy.json"
    log, read_back = [], False
    if resume and record.is_file() and checkpoint.is_file():
        saved_record = read_json(record)
        if recorded_mapping(saved_record) != mapping:
            raise ValueError(f"{record} holds a homotopy of the {recorded_mapping(saved_record)!r} mapping, this "
                             f"stage asks for {mapping!r}: use another folder")
        log = saved_record["homotopy"]
        done = [(entry["range"], entry.get("share", 0.0), entry.get("root_range", entry["range"]))
                for entry in log]  # session 21's logs: all at the jog's; session 22's: the root with the joints
        common = next((k for k, (a, b) in enumerate(zip(done, schedule)) if a != b), min(len(done), len(schedule)))
        kept = checkpoint if common == len(done) else homotopy_step(folder, common)
        if common == 0 or not kept.is_file():
            raise ValueError(f"{record} holds a homotopy over the (range, share, root range) steps {done}, this "
                             f"stage asks for {list(schedule)}" + ("" if common == 0 else f": step {common}'s end, "
                             f"after which they part, is not kept ({kept.name})") + ": use another folder")
        saved = np.load(kept)
        guess, gears = Guess(float(saved["final_time"]), saved["states"], saved["controls"]), saved["gears"]
        if common < len(done):
            print(f"jog: the homotopy in {record} parts from this schedule after step {common}: "
                  f"going on from {kept} (steps {common + 1}-{len(done)} re-made)", flush=True)
        log = log[:common]
        share = schedule[common - 1][1]
        read_back = common == len(schedule)
        print(f"jog: {len(log)} of {len(schedule)} homotopy steps read from {folder}", flush=True)
    residual = residual_model(gears, edits)
    print(f"jog: step of {step.t[-1]:.3f} s at {step.speed:.2f} m/s ({mapping} mapping); residual gears "
          f"{np.round(gears).astype(int).tolist()} [N, N m]", flush=True)
    for k in range(len(log), len(schedule)):
        scale, next_share, root_scale = schedule[k]
        v, tf, bounds = target(next_share)
        if next_share != share:
            guess = ms.run_guess((np.linspace(0.0, guess.final_time, n_nodes), guess.states, guess.controls),
                                 n_nodes=n_nodes, nq=model.nq, speed=v, step_time=tf)
        share = next_share
        started = time.perf_counter()
        end, shooting, record_k = _restored(residual, guess, bounds, speed=v, n_nodes=n_nodes, threads=threads,
                                            iterations=iterations, scale=scale, root_scale=root_scale,
                                            reseat_muscles=k == 0)
        final_time, states, controls = shooting.unpack(shooting.unscale(end.w))
        shooting.close()
        guess = Guess(final_time, states, controls)
        peak = np.abs(controls[:, residual_columns(residual)]).max(axis=0) * gears
        log.append({"range": scale, "share": share, "root_range": root_scale, "speed": v, "step_time": tf,
                    "feasible": bool(end.converged), "max_violation": end.worst,
                    "iterations": end.iterations, "residual_peak": peak.tolist(),
                    "wall_time": time.perf_counter() - started, **record_k})
        print(f"jog homotopy {k + 1}/{len(schedule)}: residual range x{scale:g} (root x{root_scale:g}) at "
              f"{v:.3f} m/s, step {tf:.4f} s: {'feasible' if end.converged else 'not feasible'} "
              f"(max violation {log[-1]['max_violation']:.1e}), largest residual {peak.max():.0f}", flush=True)
        for path in (homotopy_step(folder, k + 1), checkpoint):  # every step's end kept; the last read on resume
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez(path.with_suffix(".tmp.npz"), final_time=final_time, states=states, controls=controls, gears=gears)
            path.with_suffix(".tmp.npz").replace(path)
        write_json(record, {"homotopy": log, "gears": gears.tolist(), "mapping": mapping})
    v, tf, bounds = target(share)
    saved = _saved_backoff(folder, v, backoff) if read_back else None
    if saved is None:
        muscles = np.setdiff1d(np.arange(residual.nu), residual_columns(residual))
        end, shooting, record_end = _restored(model, Guess(guess.final_time, guess.states, guess.controls[:, muscles]),
                                              bounds, speed=v, n_nodes=n_nodes, threads=threads, iterations=iterations)
        sol = solution_arrays(shooting, end.w)
        shooting.close()
        motor_free = {"speed": v, "step_time": guess.final_time, "feasible": bool(end.converged),
                      "max_defect": end.max_defect, "max_violation": end.max_violation, "iterations": end.iterations,
                      **record_end}
        backoffs = []
        print(f"jog: without the residual motors: {'feasible' if end.converged else 'not feasible'} "
              f"(max violation {end.worst:.1e})", flush=True)
        write_solution(backoff_file(folder), model=MUSCULO_BIPED, **sol)
        write_json(folder / "backoff.json", {"backoff_step": backoff, "motor_free": motor_free, "backoff": backoffs})
    else:
        motor_free, backoffs = saved["motor_free"], saved["backoff"]
        sol = read_solution(backoff_file(folder, backoffs[-1]["speed"] if backoffs else None))
        sol.pop("model", None)  # solution arrays, as a restoration's
        print(f"jog: the motor-free end and {len(backoffs)} back-offs read from {folder}", flush=True)
    last = backoffs[-1] if backoffs else motor_free
    for slower in [] if last["feasible"] else ms.backoff_speeds(v, backoff, backoff_steps, len(backoffs)):
        sol, _, last = ms.slower_run(model, solution_guess(sol), slower, threads=threads, iterations=iterations)
        backoffs.append(last)
        write_solution(backoff_file(folder, slower), model=MUSCULO_BIPED, **sol)
        write_json(folder / "backoff.json", {"backoff_step": backoff, "motor_free": motor_free, "backoff": backoffs})
        if last["feasible"]:
            break
    info = {"source": "PD jog of the SLIP biped (studies.jog), one step mapped (studies.jog_run)",
            "jog_distance": distance, "mapping": mapping, "jog_speed": jog_speed, "jog_step_time": jog_time,
            "share": share, "gears": gears.tolist(), "homotopy": log, **last, "run_speed": v, "motor_free": motor_free,
            "backoff_step": backoff, "backoff": backoffs, "wall_time": time.perf_counter() - begun}
    return sol, info


def _saved_backoff(folder: Path, speed: float, backoff: float) -> dict | None:
    """The motor-free end's and back-offs' log of a jog stage in ``folder`` whose homotopy was read back
    whole, ending at ``speed``: backoff.json (refused if made with another ``backoff`` step or at another
    speed), else a stage.json written before back-offs existed, whose solution.npz is the motor-free end
    (kept as ``backoff_file``'s); None if neither."""
    record, stage_record = folder / "backoff.json", folder / "stage.json"
    if record.is_file():
        saved = read_json(record)
        if saved["motor_free"]["speed"] != speed or (saved["backoff"] and saved["backoff_step"] != backoff):
            raise ValueError(f"{record} holds back-offs of {saved['backoff_step']!r} m/s from "
                             f"{saved['motor_free']['speed']!r} m/s, this stage asks for {backoff!r} m/s from "
                             f"{speed!r} m/s: use the same --backoff, or another folder")
        return saved
    if not (stage_record.is_file() and (folder / "solution.npz").is_file()):
        return None
    old = read_json(stage_record)
    if "motor_free" in old or old["speed"] != speed:
        return None
    keys = ("speed", "step_time", "feasible", "max_defect", "max_violation", "iterations", "timestep", "timestep_max",
            "stiffest_rate_nodes", "stiffest_rate", "rk4_stability_ratio", "eccentric_cap_nodes", "eccentric_excess_max")
    motor_free = {k: old[k] for k in keys if k in old}
    write_solution(backoff_file(folder), **read_solution(folder / "solution.npz"))
    return {"backoff_step": backoff, "motor_free": motor_free, "backoff": []}
