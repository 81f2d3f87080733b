"""One periodic step of the musculoskeletal biped under bilateral symmetry (thesis Ch. 4-6):
the declaration the max-speed sprint and the walking optimisations share, and the read-outs
of a solved step (a fine replay, gait measures, loophole checks).

n nodes, piecewise-constant excitations, free t_f; the last node is the first one mirrored
(right leg's states onto the left's and back), every state but x; Appendix B's bounds.
A study adds its objective and its own constraints (e.g. an average speed) to the problem.
"""
from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np

from gait_envs import muscle as hill
from gait_envs.contact import ContactParameters
from gait_envs.gait import CONTACT_THRESHOLD
from gait_envs.models import SIDES, body_mass, body_weight
from gait_envs.models.musculo import CONTACT_POINTS, LEG_JOINTS, MUSCLES
from gait_envs.optimizers import ShootingProblem, StateLayout, SymmetryMapping
from gait_envs.optimizers.readouts import NodeReadout, input_scales, node_values

DEG = np.pi / 180.0  # rad per degree (the thesis' d2r)
VELOCITY_BOUND = 25.0  # |generalised velocity| (m/s, rad/s), Appendix B: never active, for scaling
FIBRE_BOUNDS = (0.25, 1.35)  # x l_opt, Appendix B
ACTIVATION_BOUNDS = (0.01, 1.0)  # activations and excitations, Ch. 5 and Appendix B
HIP_HEIGHT = (0.85, 1.0)  # m, Appendix B LB/UB of y
TRUNK_ANGLE = (-120.0 * DEG, 120.0 * DEG)
# Appendix B's LB/UB of the leg angles are printed in Geyer & Herr's convention, as Table B-1 is
# (docs/model-notes.md, "Sign conflict in Appendix B"): ankle -20..40 deg, knee -150..0 deg,
# hip -100..30 deg there; mirrored for ankle and hip into the model's convention:
LEG_ANGLES = {"ankle": (-40.0 * DEG, 20.0 * DEG), "knee": (-150.0 * DEG, 0.0), "hip": (-30.0 * DEG, 100.0 * DEG)}
X_START_BOUND = -0.1  # m, LB of x; its UB is twice the guess' step length


def symmetry(layout: StateLayout) -> SymmetryMapping:
    """Swaps each right joint and muscle with its left twin (qpos, qvel, act); the planar body
    mirrors without sign changes."""
    right, left = SIDES
    pairs = [(f"{j}_{right}", f"{j}_{left}") for j in LEG_ANGLES]
    pairs += [(f"{m}_{right}", f"{m}_{left}") for m in MUSCLES]
    return SymmetryMapping.from_pairs(layout, pairs)


def state_bounds(problem: ShootingProblem, step_length: float) -> None:
    """Appendix B's bounds on every state of every node."""
    if not (np.isfinite(step_length) and step_length > 0):
        raise ValueError(f"step_length must be a positive number of metres, got {step_length!r}")
    model, layout = problem.model, problem.layout
    problem.bound_state("qpos.x", X_START_BOUND, 2.0 * step_length)
    problem.bound_state("qpos.y", *HIP_HEIGHT)
    problem.bound_state("qpos.theta_t", *TRUNK_ANGLE)
    for joint, (lo, hi) in LEG_ANGLES.items():
        for side in SIDES:
            problem.bound_state(f"qpos.{joint}_{side}", lo, hi)
    for name in layout.state_names:
        if name.startswith("qvel."):
            problem.bound_state(name, -VELOCITY_BOUND, VELOCITY_BOUND)
    for a in np.flatnonzero(hill.is_muscle(model)):  # other actuators (reserves) keep their ctrlrange
        muscle = model.actuator(a).name
        l_opt = float(model.actuator_gainprm[a, 1])
        problem.bound_state(f"act.{muscle}[0]", FIBRE_BOUNDS[0] * l_opt, FIBRE_BOUNDS[1] * l_opt)
        problem.bound_state(f"act.{muscle}[1]", *ACTIVATION_BOUNDS)
        problem.bound_control(muscle, *ACTIVATION_BOUNDS)


def step_problem(model, *, n_nodes: int, substeps: int, step_length: float,
                 final_time_bounds: tuple[float, float]) -> ShootingProblem:
    """The periodic symmetric step with Appendix B's bounds; x starts at 0 (the step is
    translation-invariant otherwise).  No objective yet."""
    problem = ShootingProblem(model, n_nodes=n_nodes, substeps=substeps, final_time_bounds=final_time_bounds)
    state_bounds(problem, step_length)
    problem.fix_state("qpos.x", 0.0, nodes=0)
    problem.add_periodicity(symmetry(problem.layout), exclude=("qpos.x",))
    return problem


class ContactPointHeights:
    """Heights above the floor [m] of the feet's active contact points (those whose site_user
    names a contact law; heel and ball in the sprint model): the right foot's, then the left's."""

    def __init__(self, model: mujoco.MjModel):
        sites = [[model.site(f"contact_{side}{i}").id for i in range(CONTACT_POINTS)] for side in SIDES]
        self.sites = [[i for i in foot if model.site_user[i, 0] != 0] for foot in sites]
        self.order = np.array(self.sites[0] + self.sites[1])

    def __call__(self, model, data) -> np.ndarray:
        return data.site_xpos[self.order, 2]


class FlightClearance:
    """The contact-point heights [m] a running step keeps off the floor, as one constraint
    vector: the swing (left) foot's at every node but the last (it lands at t_f, the next
    step's heel strike, mirrored), and the stance (right) foot's from node round(``liftoff``
    (n - 1)) to the last but one (the last is the left's first, mirrored; ``liftoff`` 1: the
    stance foot is held only there).  Bounded below by 0
    (``run_problem(liftoff=)``) they give a step with one landing per foot and stride and a
    flight phase: the chain's stretched walking step lands three times (docs/model-notes.md,
    "A run guess that lands once").  The heights are read at the nodes only."""

    def __init__(self, problem: ShootingProblem, liftoff: float):
        if not 0.0 < liftoff <= 1.0:
            raise ValueError(f"liftoff must be a share of the step in (0, 1], got {liftoff!r}")
        heights = ContactPointHeights(problem.model)
        self.n_right, self.n_left = len(heights.sites[0]), len(heights.sites[1])
        self.liftoff, self.heights = liftoff, heights
        self.readout = NodeReadout(problem.model, heights, size=len(heights.order), steps=input_scales(problem),
                                   depends=("qpos",), name="contact_point_heights")

    def nodes(self, n_nodes: int) -> tuple[range, range]:
        """The nodes at which the (right, left) foot is held off the floor."""
        return range(int(round(self.liftoff * (n_nodes - 1))), n_nodes - 1), range(0, n_nodes - 1)

    def size(self, n_nodes: int) -> int:
        right, left = self.nodes(n_nodes)
        return len(right) * self.n_right + len(left) * self.n_left

    def expression(self, v) -> ca.MX:
        h = node_values(v, self.readout)  # (n, points)
        right, left = self.nodes(v.problem.n_nodes)
        parts = [h[k, :self.n_right].T for k in right] + [h[k, self.n_right:].T for k in left]
        return ca.vertcat(*parts)

    def values(self, model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
        """The rows [m] at the nodes' positions ``qpos`` (n, nq), in ``expression``'s order
        (``mj_kinematics``): where a guess' feet stand in the floor, e.g. for relaxed bounds."""
        data = mujoco.MjData(model)
        h = np.empty((len(qpos), len(self.heights.order)))
        for k, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            h[k] = self.heights(model, data)
        right, left = self.nodes(len(qpos))
        return np.concatenate([h[k, :self.n_right] for k in right] + [h[k, self.n_right:] for k in left])


class EccentricLimit:
    """Each muscle's demanded force-velocity factor over its cap, f_v(demand) - f_v(VBAR_MAX), at
    every node (node-major, muscles in actuator order), bounded above by 0: the tendon never pulls
    harder than the fibre resists at its fastest tabulated lengthening, so the eccentric damper is
    never engaged at a node.  Before the damper (beta = 0) the fibre rate stopped changing with the
    state there; Levenberg-Marquardt parked node fibre lengths at the cap, 3-8 mm short of
    equilibrium with tendon forces of up to 6 F_max, and stalled; as a constraint of the run's
    continuation it stalled that earlier (docs/model-notes.md, "The eccentric cap"), so no study
    adds it: each stage's record counts its nodes past the cap (``at_nodes``), and between the nodes
    the audit counts the damper's samples."""

    def __init__(self, problem: ShootingProblem):
        model = problem.model
        self.muscles = hill.parameters(model)
        self.cap = hill.force_velocity(hill.VBAR_MAX, self.muscles.K, self.muscles.N)
        self.readout = NodeReadout(model, self._excess, size=len(self.muscles.names), steps=input_scales(problem),
                                   depends=("qpos", "act"), name="eccentric_excess")

    def _excess(self, model, data) -> np.ndarray:
        p = self.muscles
        adr = model.actuator_actadr[p.actuator]
        a = np.clip(data.act[adr + 1], p.a_min, 1.0)  # as the native force uses it
        demand = hill.force_velocity_demand(p.gain, p.bias, hill.musculotendon_length(model, data, p), data.act[adr], a)
        return demand - self.cap

    def at_nodes(self, states: np.ndarray) -> np.ndarray:
        """The rows at each of ``states``' nodes, (n, muscles): a stage's read-out (the excess
        does not depend on the controls)."""
        controls = np.zeros(self.readout.nu)
        return np.array([self.readout.value(np.concatenate([s, controls])) for s in np.atleast_2d(states)])

    def size(self, n_nodes: int) -> int:
        return n_nodes * len(self.muscles.names)

    def expression(self, v) -> ca.MX:
        return ca.vec(node_values(v, self.readout).T)


ECCENTRIC_LIMIT = "eccentric limit [f_v]"  # the constraint's name in a problem and its reports


def add_eccentric_limit(problem: ShootingProblem) -> None:
    """``EccentricLimit`` <= 0 at every node, as a trajectory constraint of ``problem``."""
    limit = EccentricLimit(problem)
    problem.add_constraint(ECCENTRIC_LIMIT, limit, lower=np.full(limit.size(problem.n_nodes), -np.inf),
                           upper=np.zeros(limit.size(problem.n_nodes)))


def swing_landing(model: mujoco.MjModel, qpos: np.ndarray) -> int:
    """The node from which the swing (left) foot stays on the floor to the step's end (a contact point
    below it at every node from there; the last node if only there, or if it is not down at the end):
    where a step that should end at the left heel strike lands early."""
    heights, data = ContactPointHeights(model), mujoco.MjData(model)
    n_right = len(heights.sites[0])
    down = np.zeros(len(qpos), dtype=bool)
    for k, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        down[k] = bool(np.any(heights(model, data)[n_right:] < 0.0))
    node = len(qpos) - 1
    while down[-1] and node > 0 and down[node - 1]:
        node -= 1
    return node


def rephased(model: mujoco.MjModel, solution: dict, node: int) -> dict[str, np.ndarray]:
    """The same periodic step cut at another node: one step from ``node`` of ``solution`` (solution
    arrays of a symmetric step, s_n = mirror(s_1) but for x) into the next, mirrored step, itself
    mirrored so that the foot which leads at ``node`` is the right one, x from 0.  Nodes, excitations and
    RK4 steps are those of the same intervals, so the defects are the step's own; e.g. a step whose left
    foot lands before t_f (``swing_landing``) cut at that landing, heel strike to heel strike as the
    thesis' step is and as ``FlightClearance`` holds it."""
    n = len(solution["t"])
    if not (isinstance(node, (int, np.integer)) and 0 < node < n - 1):
        raise ValueError(f"node must be an inner node 1..{n - 2} of the {n}-node step, got {node!r}")
    layout = StateLayout(model)
    mirror = symmetry(layout)
    states = np.hstack([solution["qpos"], solution["qvel"], solution["act"]])
    shift = np.zeros(layout.nx)
    shift[layout.state("qpos.x")] = states[-1, layout.state("qpos.x")] - states[0, layout.state("qpos.x")]
    right, left = SIDES
    swap = {model.actuator(f"{m}_{a}").id: model.actuator(f"{m}_{b}").id for m in MUSCLES for a, b in ((right, left),
                                                                                                    (left, right))}
    columns = np.array([swap.get(u, u) for u in range(model.nu)])
    # nodes node..n-1 of this step, mirrored, then 1..node of the next step (this one's mirror, moved on by
    # the step length), mirrored back: the leading foot of ``node`` is now the right
    cut = np.vstack([mirror(states[node:]), states[1:node + 1] + shift])
    cut[:, layout.state("qpos.x")] -= cut[0, layout.state("qpos.x")]
    ctrl = np.vstack([solution["ctrl"][node:][:, columns], solution["ctrl"][:node]])
    timestep = np.concatenate([solution["timestep"][node:], solution["timestep"][:node]])
    nq, nv = model.nq, model.nv
    return {"t": solution["t"].copy(), "qpos": cut[:, :nq], "qvel": cut[:, nq:nq + nv], "act": cut[:, nq + nv:],
            "ctrl": ctrl, "timestep": timestep}


def periodicity_violation(problem: ShootingProblem, states: np.ndarray) -> float:
    """max |s_n - mirror(s_1)| over the states the problem's (first) periodicity constrains."""
    periodic = problem.periodicity[0]
    keep = [k for k in range(problem.layout.nx) if k not in periodic.exclude]
    return float(np.max(np.abs(states[-1, keep] - periodic.mapping(states[0])[keep])))


# --- read-outs of a solved step ------------------------------------------------------------
VBAR_MARGIN = 1e-9  # normalised fibre velocity this close to a clamp counts as at it
SLIDING_SHARE = 0.95  # friction at this share of mu x load or more: the point slides (tanh(c v) >= 0.95: v >= 3.7 cm/s)
SLIDING_LOAD = 1.0  # N: points carrying less are not counted as sliding


def replay(model: mujoco.MjModel, solution: dict, substeps: int = 4) -> dict[str, np.ndarray]:
    """Each interval replayed from its node with ``mj_step`` at timestep / ``substeps``, control
    held, sampled at every step (the last sample is the final node): ``t``, ``qpos``, ``qvel``,
    ``act``; ``point_grf`` (samples, points, 2) [N] at every active contact point and ``points``
    their site names; ``grf`` (samples, side, 2) summed per foot (x forward, z up) [N];
    ``moment`` (samples, 6) muscle + passive moments of the leg joints (``leg_joints`` order)
    [N m], ``muscle_moment`` the muscles' part of them; ``leg_velocity`` their angular velocities
    [rad/s]; ``stop_moment`` the part of the
    passive moments beyond each joint's range [N m]; ``force_velocity_argument`` the ratio
    F_SEE - F_HPE + F_LPE over a F_max f_l that muscle.c inverts, and ``vbar`` the normalised
    fibre velocities (samples, muscles)."""
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    data = mujoco.MjData(model)
    params = hill.parameters(model)
    points = [model.site(i).name for i in np.flatnonzero(model.site_user[:, 0] > 0)]
    leg_joints = [f"{j}_{side}" for side in SIDES for j in LEG_JOINTS]
    dofs = np.array([model.joint(j).dofadr[0] for j in leg_joints])
    qadr = np.array([model.joint(j).qposadr[0] for j in leg_joints])
    ranges = model.jnt_range[[model.joint(j).id for j in leg_joints]]
    stiff = model.jnt_user[[model.joint(j).id for j in leg_joints], 2]
    rec = {k: [] for k in ("t", "qpos", "qvel", "act", "point_grf", "moment", "muscle_moment", "stop_moment", "fv_arg",
                           "vbar")}

    def record():
        mujoco.mj_forward(model, data)
        rec["t"].append(data.time)
        rec["qpos"].append(data.qpos.copy())
        rec["qvel"].append(data.qvel.copy())
        rec["act"].append(data.act.copy())
        rec["point_grf"].append(data.userdata.reshape(-1, 3)[:len(points), :2].copy())
        muscle = data.qfrc_actuator[dofs]  # a copy (fancy indexing)
        rec["muscle_moment"].append(muscle)
        rec["moment"].append(muscle + data.qfrc_spring[dofs] + data.qfrc_damper[dofs])
        theta = data.qpos[qadr]
        rec["stop_moment"].append(stiff * (np.maximum(ranges[:, 0] - theta, 0) ** 2
                                           - np.maximum(theta - ranges[:, 1], 0) ** 2))
        st = hill.state(model, data, params)
        adr = model.actuator_actadr[params.actuator]
        a = np.clip(data.act[adr + 1], params.a_min, 1.0)
        rec["fv_arg"].append(hill.force_velocity_demand(params.gain, params.bias,
                                                        hill.musculotendon_length(model, data, params), data.act[adr], a))
        rec["vbar"].append(st[:, 2] / (params.gain[:, 2] * params.l_opt))

    t_nodes, timestep = solution["t"], solution["timestep"]
    saved = model.opt.timestep
    try:
        for j in range(len(t_nodes) - 1):
            data.qpos[:], data.qvel[:], data.act[:] = solution["qpos"][j], solution["qvel"][j], solution["act"][j]
            data.time = float(t_nodes[j])
            data.ctrl[:] = solution["ctrl"][j]
            model.opt.timestep = float(timestep[j]) / substeps
            for _ in range(int(round((t_nodes[j + 1] - t_nodes[j]) / model.opt.timestep))):
                record()
                mujoco.mj_step(model, data)
        data.qpos[:], data.qvel[:], data.act[:] = solution["qpos"][-1], solution["qvel"][-1], solution["act"][-1]
        data.time = float(t_nodes[-1])
        record()
    finally:
        model.opt.timestep = saved
    out = {k: np.asarray(v) for k, v in rec.items()}
    side_of = np.array([SIDES.index(name.removeprefix("contact_")[0]) for name in points])
    out["grf"] = np.stack([out["point_grf"][:, side_of == k].sum(axis=1) for k in range(len(SIDES))], axis=1)
    out["points"] = np.array(points)
    out["leg_joints"] = np.array(leg_joints)
    out["leg_velocity"] = out["qvel"][:, dofs]
    out["force_velocity_argument"] = out.pop("fv_arg")
    return out


def loophole_audit(model: mujoco.MjModel, fine: dict) -> dict:
    """What an optimum must not lean on (issue 11): friction beyond the Coulomb cone at any
    contact point, a floor that pulls, the ends of muscle.c's f_v inverse (its argument outside
    [f_v(-1), f_v(2)]: shortening at the v_max clamp, or lengthening past 2 v_max on the eccentric
    damper, ``fibre_velocity_clamp_samples``) and the passive joint stops (moments beyond the range),
    each against the largest muscle moment at that joint; the samples of fibres with a slack
    tendon (vbar -1 exactly, legal, at the clamp's edge but not beyond it).  Also the friction impulse of points
    that slide (load above ``SLIDING_LOAD``, friction at ``SLIDING_SHARE`` of the cone or more):
    legal Coulomb friction, but a gait that pushes on sliding feet is a warning sign.  Forces in
    N, moments in N m."""
    t, grf = fine["t"], fine["point_grf"]
    mu = np.array([ContactParameters(model, name).mu for name in fine["points"]])
    excess = np.abs(grf[..., 0]) - mu * np.maximum(grf[..., 1], 0.0)
    params = hill.parameters(model)
    low = hill.force_velocity(hill.VBAR_MIN, params.gain[:, 5], params.gain[:, 6])
    high = hill.force_velocity(hill.VBAR_MAX, params.gain[:, 5], params.gain[:, 6])
    arg = fine["force_velocity_argument"]
    below, above = arg < low - VBAR_MARGIN, arg > high + VBAR_MARGIN
    slack = arg == 0.0  # no tendon and no passive force: vbar -1 by the Hill relation, not the clamp
    stop = np.abs(fine["stop_moment"]).max(axis=0)
    muscle_peak = np.abs(fine["moment"]).max(axis=0)
    weight = body_weight(model)
    friction = np.abs(grf[..., 0])
    sliding = (grf[..., 1] > SLIDING_LOAD) & (friction >= SLIDING_SHARE * mu * grf[..., 1])
    sliding_impulse = float(np.trapezoid(np.where(sliding, friction, 0.0).sum(axis=1), t))
    friction_impulse = float(np.trapezoid(friction.sum(axis=1), t))
    return {
        "max_friction_cone_excess_n": float(excess.max()),
        "impulse_beyond_friction_cone_bw_s": float(np.trapezoid(np.maximum(excess, 0.0).sum(axis=1), t) / weight),
        "sliding_friction_impulse_bw_s": sliding_impulse / weight,
        "sliding_share_of_friction_impulse": sliding_impulse / friction_impulse if friction_impulse > 0 else 0.0,
        "min_vertical_grf_n": float(grf[..., 1].min()),
        "fibre_velocity_clamp_samples": {"shortening": int(below.sum()), "lengthening": int(above.sum()),
                                         "of": int(arg.size)},
        "fibre_velocity_clamp_muscles": sorted({str(params.names[k]) for k in np.flatnonzero((below | above).any(axis=0))}),
        "vbar_range": [float(fine["vbar"].min()), float(fine["vbar"].max())],
        "slack_tendon_samples": int(slack.sum()),
        "slack_tendon_muscles": sorted({str(params.names[k]) for k in np.flatnonzero(slack.any(axis=0))}),
        "max_joint_stop_moment_nm": {str(j): float(v) for j, v in zip(fine["leg_joints"], stop)},
        "max_joint_moment_nm": {str(j): float(v) for j, v in zip(fine["leg_joints"], muscle_peak)},
    }


def touchdowns(right: np.ndarray, left: np.ndarray) -> int:
    """Landings of one foot per stride (two symmetric steps): the right foot's loaded samples
    over the step, then the left's (its mirror in the next step), read cyclically; a run or a
    walk has 1, a foot that lifts and lands again within its stance 2, one never unloaded 0."""
    cycle = np.concatenate([np.asarray(right, bool), np.asarray(left, bool)[1:]])
    return int(np.sum(cycle & ~np.roll(cycle, 1)))


def swing_brush(t: np.ndarray, right: np.ndarray, left: np.ndarray, weight: float) -> dict:
    """A foot's loadings per stride outside its stance (its longest loading): a swinging toe
    that brushes the floor.  ``right``/``left``: (samples, 2) GRF (x, y) [N] of each foot over
    one step at times ``t``; the stride is the right foot's step, then the left's (its mirror in
    the next step), read cyclically as in ``touchdowns``.  Gives the time loaded [s], the peak
    vertical GRF [BW] and the horizontal impulse [N s] (negative: it brakes) of those loadings."""
    dt = np.tile(np.diff(np.asarray(t, float)), 2)  # each sample holds until the next
    force = np.concatenate([np.asarray(right, float)[:-1], np.asarray(left, float)[:-1]])
    loaded = force[:, 1] > CONTACT_THRESHOLD * weight
    brush = {"brush_time": 0.0, "brush_peak_grf_bw": 0.0, "brush_horizontal_impulse": 0.0}
    if loaded.all() or not loaded.any():
        return brush
    shift = int(np.flatnonzero(~loaded)[0])  # start on an unloaded sample, so that no loading wraps round
    dt, force, loaded = np.roll(dt, -shift), np.roll(force, -shift, axis=0), np.roll(loaded, -shift)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], loaded.astype(int), [0]])))
    runs = [slice(a, b) for a, b in zip(edges[::2], edges[1::2])]
    stance = int(np.argmax([dt[r].sum() for r in runs]))
    brushes = [r for k, r in enumerate(runs) if k != stance]
    if brushes:
        brush = {"brush_time": float(sum(dt[r].sum() for r in brushes)),
                 "brush_peak_grf_bw": float(max(force[r, 1].max() for r in brushes) / weight),
                 "brush_horizontal_impulse": float(sum(np.dot(force[r, 0], dt[r]) for r in brushes))}
    return brush


def step_measures(model: mujoco.MjModel, solution: dict, fine: dict) -> dict:
    """Gait measures of one symmetric step (a stride is it and its mirror): speed, stride
    length and frequency, peak vertical GRF, contact fraction of the cycle, positive joint work
    in the propulsive phase of support, peak joint powers, swing time and the effective vertical
    impulse (Weyand et al. 2000: the vertical GRF impulse above body weight while a foot is loaded),
    the mechanical rate (eq. 4.5's integrand: the muscles' |moment x angular velocity| summed over
    the six leg joints, per body mass, mean over the step [W/kg]), the ``touchdowns`` of a foot per
    stride and its ``swing_brush``."""
    t, x = solution["t"], solution["qpos"][:, 0]
    tf = float(t[-1] - t[0])
    weight, mass = body_weight(model), body_mass(model)
    ft, grf = fine["t"], fine["grf"]
    loaded = grf[..., 1] > CONTACT_THRESHOLD * weight  # (samples, side)
    dt = np.diff(ft)
    contact_time = [float(np.sum(dt * loaded[:-1, k])) for k in range(len(SIDES))]
    power = fine["moment"] * fine["leg_velocity"]  # (samples, joints) [W]
    total_power = power.sum(axis=1)
    propulsive = (loaded & (grf[..., 0] > 0)).any(axis=1)
    above_weight = np.where(loaded.any(axis=1), grf[..., 1].sum(axis=1) - weight, 0.0)
    joints = list(fine["leg_joints"])
    peak = {j: float(max(power[:, joints.index(f"{j}_{s}")].max() for s in SIDES) / mass) for j in LEG_JOINTS}
    return {
        "touchdowns_per_stride": touchdowns(loaded[:, 0], loaded[:, 1]),
        **swing_brush(ft, grf[:, 0], grf[:, 1], weight),
        "speed": float((x[-1] - x[0]) / tf),
        "mean_node_hip_speed": float(np.mean(solution["qvel"][:, 0])),
        "step_length": float(x[-1] - x[0]),
        "stride_length": float(2 * (x[-1] - x[0])),
        "stride_frequency": float(0.5 / tf),
        "step_time": tf,
        "peak_grf_bw": float(grf[..., 1].max() / weight),
        "contact_time": float(sum(contact_time)),
        "contact_fraction": float(sum(contact_time) / (2 * tf)),
        "swing_time": float(2 * tf - sum(contact_time)),
        "effective_impulse": float(np.trapezoid(above_weight, ft)),
        "mechanical_rate": float(np.trapezoid(np.abs(fine["muscle_moment"] * fine["leg_velocity"]).sum(axis=1), ft)
                                 / (mass * tf)),
        "propulsive_work": float(np.trapezoid(np.where(propulsive, np.maximum(total_power, 0.0), 0.0), ft)),
        "peak_ankle_power": peak["ankle"],
        "peak_joint_power": peak,
    }
