"""The musculoskeletal biped MJCF (Appendix B): segments, moment arms and MT lengths
(Table B-2), passive joint moments, power balance, contact, and integration."""
import mujoco
import numpy as np
import pytest

from gait_envs import muscle as hill
from gait_envs.models import load_model
from gait_envs.models.musculo import MUSCULO_BIPED, MusculoBiped, set_contact_points, standing_state, start_standing

D2R = np.pi / 180
# Table B-2 (SOL phi_max read as 110 deg, not the OCR's 20): muscle -> rho, crossings
# (joint, r0 [m], phi_max [deg] or None for the hip's constant arm, phi_ref [deg], sign of dl/dphi).
TABLE_B2 = {
    "SOL": (0.5, [("ankle", 0.05, 110, 80, -1)]),
    "TA": (0.7, [("ankle", 0.04, 80, 110, 1)]),
    "GAS": (0.7, [("ankle", 0.05, 110, 80, -1), ("knee", 0.05, 140, 165, 1)]),
    "VAS": (0.7, [("knee", 0.06, 165, 125, -1)]),
    "HAM": (0.7, [("knee", 0.05, 180, 180, 1), ("hip", 0.08, None, 155, -1)]),
    "RF": (0.7, [("knee", 0.06, 165, 125, -1), ("hip", 0.10, None, 180, 1)]),
    "GLU": (0.5, [("hip", 0.10, None, 150, -1)]),
    "HFL": (0.5, [("hip", 0.10, None, 180, 1)]),
}
L_OPT_SLACK = {"SOL": 0.30, "TA": 0.30, "GAS": 0.45, "VAS": 0.31, "HAM": 0.41, "RF": 0.38, "GLU": 0.24, "HFL": 0.21}
INNER = {"ankle": (90.0, -1), "knee": (180.0, 1), "hip": (180.0, -1)}  # phi = phi0 + sign * angle
TABLE_B1 = {"ankle": (-25, 45), "knee": (-155, 5), "hip": (-105, 35)}  # in phi - phi0 with GH signs


@pytest.fixture(scope="module")
def model():
    return load_model(MUSCULO_BIPED)


def moment_matrix(model, data):
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    return moment


def test_segments_match_table_b4(model):
    assert model.body_subtreemass[0] == pytest.approx(75.0)
    for body, mass, inertia in [("trunk", 50.85, 3.1777), ("thigh_R", 7.5, 0.1522), ("shank_L", 3.4875, 0.0624),
                                ("foot_R", 1.0875, 0.0184)]:
        assert model.body(body).mass[0] == pytest.approx(mass)
        assert model.body(body).inertia[1] == pytest.approx(inertia)
    assert model.body("shank_R").pos[2] == pytest.approx(-0.441) and model.body("foot_R").pos[2] == pytest.approx(-0.4428)
    assert model.nq == model.nv == 9 and model.nu == 16 and model.na == 32


def test_joint_ranges_are_table_b1(model):
    for joint, (lo, hi) in TABLE_B1.items():
        phi0, sign = INNER[joint]
        ours = np.sort(sign * np.array([lo, hi]))  # back into this model's sign convention
        assert model.jnt_range[model.joint(f"{joint}_R").id] == pytest.approx(ours * D2R)
        assert not model.jnt_limited[model.joint(f"{joint}_L").id]


def sweep(model, joint, side, n=41):
    data = mujoco.MjData(model)
    lo, hi = model.jnt_range[model.joint(f"{joint}_{side}").id]
    for theta in np.linspace(lo, hi, n):
        data.qpos[:] = model.qpos0
        data.qpos[model.joint(f"{joint}_{side}").qposadr[0]] = theta
        mujoco.mj_forward(model, data)
        phi = INNER[joint][0] + INNER[joint][1] * theta / D2R
        yield data, theta, phi


@pytest.mark.parametrize("side", ["R", "L"])
def test_moment_arms_follow_table_b2(model, side):
    """Sweeping each joint over its range: dl/dphi = s r0 cos(phi - phi_max), or s r0 at the hip."""
    for name, (rho, crossings) in TABLE_B2.items():
        act = model.actuator(f"{name}_{side}").id
        for joint, r0, phi_max, _, s in crossings:
            dof = model.joint(f"{joint}_{side}").dofadr[0]
            for data, _, phi in sweep(model, joint, side):
                want = s * r0 * (1.0 if phi_max is None else np.cos((phi - phi_max) * D2R))
                arm = moment_matrix(model, data)[act, dof] * INNER[joint][1]  # per phi
                assert abs(arm - want) < 0.05 * r0, (name, joint, phi, arm, want)


def test_musculotendon_lengths_follow_table_b2(model):
    """l_MT = l_opt + l_slack + sum rho s r0 [sin(phi - phi_max) - sin(phi_ref - phi_max)] (hip: rho s r0 (phi - phi_ref))."""
    p = hill.parameters(model)
    for joint in ("ankle", "knee", "hip"):
        for data, _, phi_j in sweep(model, joint, "R", 15):
            l_mt = hill.musculotendon_length(model, data, p)
            for name, (rho, crossings) in TABLE_B2.items():
                want = L_OPT_SLACK[name]
                for j, r0, phi_max, phi_ref, s in crossings:
                    phi = phi_j if j == joint else INNER[j][0]
                    if phi_max is None:
                        want += rho * s * r0 * (phi - phi_ref) * D2R
                    else:
                        want += rho * s * r0 * (np.sin((phi - phi_max) * D2R) - np.sin((phi_ref - phi_max) * D2R))
                assert l_mt[p.names.index(f"{name}_R")] == pytest.approx(want, abs=2e-5), (name, joint, phi_j)


def test_passive_joint_moments_match_appendix_b(model):
    data = mujoco.MjData(model)
    biped = MusculoBiped(model, data)
    rng = np.random.default_rng(1)
    for joint in ("hip_R", "knee_L", "ankle_R"):
        j = model.joint(joint)
        k3, b2, k4 = model.jnt_user[j.id]
        lo, hi = model.jnt_range[j.id]
        for theta in np.linspace(lo - 0.3, hi + 0.3, 13):
            omega = rng.uniform(-5, 5)
            data.qpos[:] = model.qpos0
            data.qvel[:] = 0
            data.qpos[j.qposadr[0]], data.qvel[j.dofadr[0]] = theta, omega
            mujoco.mj_forward(model, data)
            want = -k3 * theta - b2 * omega
            want += k4 * (lo - theta) ** 2 if theta < lo else 0.0
            want -= k4 * (theta - hi) ** 2 if theta > hi else 0.0
            assert biped.passive_joint_moment(joint) == pytest.approx(want, rel=1e-12, abs=1e-12)
            assert np.allclose(hill.native_joint_moment(model.jnt_user[j.id], (lo, hi), theta, omega),
                               hill.joint_moment(model.jnt_user[j.id], (lo, hi), theta, omega), rtol=1e-12, atol=1e-12)
    assert (k3, b2, k4) == (1.0, 1.0, 5000.0)


def test_muscle_power_equals_joint_power(model):
    """Sum F_MT v_path = sum tau omega; the fibre-side excursion is rho times the path's."""
    data = mujoco.MjData(model)
    biped = MusculoBiped(model, data)
    qpos, _, act = standing_state(model, 0.3, leg_angles=[0.3, -0.4, 0.1, -0.2, -0.1, -0.2])
    data.qpos[:], data.act[:] = qpos, act
    data.act[0::2] *= 0.97  # stretch the tendons: every muscle pulls
    data.qvel[:] = np.random.default_rng(2).uniform(-3, 3, model.nv)
    mujoco.mj_forward(model, data)
    forces = biped.muscle_forces
    assert np.all(forces > 0)
    path_velocity = data.actuator_velocity
    assert np.sum(-forces * path_velocity) == pytest.approx(data.qfrc_actuator @ data.qvel, rel=1e-12)
    p = biped.params
    assert hill.musculotendon_velocity(model, data, p) == pytest.approx(p.rho * path_velocity, rel=1e-12)


def test_two_models_with_different_fmax_in_one_process():
    strong, weak = load_model(MUSCULO_BIPED), load_model(MUSCULO_BIPED)
    sol = weak.actuator("SOL_R").id
    weak.actuator_gainprm[sol, 0] *= 0.8
    forces = []
    for m in (strong, weak):
        d = mujoco.MjData(m)
        qpos, qvel, act = standing_state(m, 0.5)
        d.qpos[:], d.act[:] = qpos, act
        d.act[m.actuator_actadr[sol]] = 0.04  # l_CE = l_opt
        mujoco.mj_forward(m, d)
        p = hill.parameters(m)
        k = p.names.index("SOL_R")
        want = hill.muscle_state(p.gain[k], p.bias[k], hill.musculotendon_length(m, d, p)[k], 0.04, 0.5)[0]
        forces.append(-d.actuator_force[sol])
        assert forces[-1] == pytest.approx(want, rel=1e-12)
    assert forces[1] == pytest.approx(0.8 * forces[0], rel=1e-12)  # F_SEE scales with F_max at fixed l_CE


@pytest.mark.parametrize("variant,points", [("walk", 22), ("sprint", 4)])
def test_standing_state_carries_body_weight(variant, points):
    model = load_model(MUSCULO_BIPED)
    set_contact_points(model, variant)
    data = mujoco.MjData(model)
    biped = MusculoBiped(model, data)
    qpos, qvel, act = standing_state(model, 0.05)
    data.qpos[:], data.qvel[:], data.act[:] = qpos, qvel, act
    mujoco.mj_forward(model, data)
    assert len(biped.foot_points("R")) + len(biped.foot_points("L")) == points
    grf = biped.contact_force("R") + biped.contact_force("L")
    assert grf == pytest.approx([0.0, biped.body_weight], rel=1e-9, abs=1e-9)
    assert np.abs(data.act_dot[0::2]).max() < 1e-8  # fibres at equilibrium
    with pytest.raises(ValueError, match="walk"):
        set_contact_points(model, "run")


def simulate(model, drop, excitation, duration, timestep=None):
    if timestep:
        model.opt.timestep = timestep
    data = mujoco.MjData(model)
    biped = MusculoBiped(model, data)
    start_standing(model, data, excitation, drop)
    rows = []
    for _ in range(int(round(duration / model.opt.timestep))):
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        rows.append(np.concatenate([[biped.contact_force("R")[1] + biped.contact_force("L")[1]], data.qpos]))
    return np.array(rows), biped


def test_quiet_stance_bounded_and_smooth():
    rows, biped = simulate(load_model(MUSCULO_BIPED), 0.0, 0.05, 0.5)
    grf, hip = rows[:, 0] / biped.body_weight, rows[:, 2]
    assert np.all(np.isfinite(rows))
    assert 0.8 < grf.min() and grf.max() < 1.25  # no bouncing
    assert np.abs(np.diff(grf)).max() < 0.01  # per model step
    assert hip[0] - hip.min() < 0.03


def test_drop_landing_bounded_and_smooth():
    rows, biped = simulate(load_model(MUSCULO_BIPED), 0.05, 0.2, 0.4)
    grf = rows[:, 0] / biped.body_weight
    assert np.all(np.isfinite(rows))
    assert 1.2 < grf.max() < 3.0  # an impact, of a plausible size for a 5 cm drop
    assert np.abs(np.diff(grf)).max() < 0.05
    assert rows[:, 2].min() > 0.8


def test_timestep_converges():
    """RK4 at the model's timestep stays within 0.005 rad of RK4 at a quarter of it over a landing."""
    model = load_model(MUSCULO_BIPED)
    coarse, _ = simulate(model, 0.05, 0.2, 0.2)
    fine, _ = simulate(load_model(MUSCULO_BIPED), 0.05, 0.2, 0.2, timestep=model.opt.timestep / 4)
    assert np.abs(coarse[-1, 3:] - fine[-1, 3:]).max() < 0.005
