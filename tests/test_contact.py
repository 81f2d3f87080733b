"""Foot-floor contact: native C laws vs the numpy reference, vs eqs. 3.9-3.13 by hand,
and their mapping into the full model's generalised forces."""
from __future__ import annotations

import ctypes

import mujoco
import numpy as np
import pytest

from gait_envs import _native
from gait_envs.contact import BOGERT, MARHEFKA_ORIN, contact_point, marhefka_orin
from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.models.slip import SIDES, SlipBiped

SLIP_CONTACT = (5e7, 0.75, 50.0, 0.6, 0.001, 0.01)  # a, b, c [s/m], mu, s_height [m], s_tension
LITERAL = SLIP_CONTACT[:5] + (0.0,)  # eq. 3.9 as printed: the floor pulls a foot lifted faster than 1/b
CH4_CONTACT = (1.0, 5e7, 1.0, 1.0, 50.0)  # k1 [N/m], k2 [N/m^3], b [s/m], mu, c [s/m] (Appendix B)


def native_point(kind: int, params, height: float, vel_x: float, vel_z: float) -> np.ndarray:
    """gait_contact_point of the compiled library."""
    lib = _native.library()
    par = (ctypes.c_double * len(params))(*params)
    out = (ctypes.c_double * _native.CONTACT_OUT)()
    lib.gait_contact_point(kind, par, height, vel_x, vel_z, out)
    return np.array(out[:])


@pytest.mark.parametrize("kind, params", [
    (MARHEFKA_ORIN, SLIP_CONTACT),
    (MARHEFKA_ORIN, LITERAL),
    (MARHEFKA_ORIN, (5e7, 0.75, 50.0, 0.6, 0.05, 0.0)),  # the seed's literal s = 0.05 m
    (BOGERT, CH4_CONTACT + (0.0,)),
    (BOGERT, CH4_CONTACT + (1.0,)),  # with the separation case of eq. 5.8
])
def test_native_matches_numpy_reference(kind, params, rng):
    heights = np.concatenate([rng.uniform(-0.03, 0.03, 400), [0.0, -1e-4, 1e-4]])
    for h in heights:
        vx, vz = rng.uniform(-4.0, 4.0, 2)
        ref = contact_point(kind, params, h, vx, vz)
        np.testing.assert_allclose(native_point(kind, params, h, vx, vz), ref, rtol=1e-12, atol=1e-12)


def test_unknown_law_gives_no_force():
    assert np.array_equal(native_point(0, SLIP_CONTACT, -0.01, 1.0, -1.0), np.zeros(3))
    assert np.array_equal(contact_point(7, SLIP_CONTACT, -0.01, 1.0, -1.0), np.zeros(3))


# Eqs. 3.9-3.13 evaluated by hand (s_height = 0.001 m, c = 50 s/m, s_tension = 0.01;
# smax(z) = (z + sqrt(z^2 + 0.01^2)) / 2 is eq. 3.9's factor (1 + b delta'), kept >= 0):
#   y_f = -0.01 m, y_f' = -0.5 m/s, x_f' = 0.02 m/s; H(0.01/0.001) = 1 - 2.06e-9, taken as 1:
#     smax(1.375) = 1.3750182;  GRF_y = 5e7 * 0.01^3 * 1.3750182 = 68.75091 N
#     GRF_x = 0.6 * 68.75091 * tanh(50 * 0.02) = 41.25055 * 0.76159416 = 31.41617 N
#   y_f = -0.01 m, y_f' = +2 m/s (pulled out faster than 1/b = 1.33 m/s), x_f' = -1 m/s:
#     smax(-0.5) = 4.99950e-5;  GRF_y = 50 * 4.99950e-5 = 2.49975e-3 N (the printed form: -25 N, sticky)
#     GRF_x = 0.6 * 2.49975e-3 * tanh(-50) = -1.49985e-3 N (an unloaded foot gets no traction)
#   y_f = +0.01 m (above the floor), x_f' = 3 m/s, y_f' = -1 m/s: H(-10) = 1/(1 + e^20) = 2.0611536e-9
#     GRF_y = 5e7 * (-0.01 H)^3 * smax(1 + 0.75 H) = -4.3783648e-25 N;  GRF_x = 0.6 GRF_y = -2.6270189e-25 N
@pytest.mark.parametrize("params, height, vel_x, vel_z, force_x, force_z", [
    (SLIP_CONTACT, -0.01, 0.02, -0.5, -31.41617, 68.75091),
    (SLIP_CONTACT, -0.01, -1.0, 2.0, 1.49985e-3, 2.49975e-3),
    (LITERAL, -0.01, -1.0, 2.0, -15.0, -25.0),
    (SLIP_CONTACT, 0.01, 3.0, -1.0, 2.6270189e-25, -4.3783648e-25),
])
def test_marhefka_orin_by_hand(params, height, vel_x, vel_z, force_x, force_z):
    """Force on the foot = (-GRF_x, GRF_y) of eqs. 3.9-3.13."""
    out = native_point(MARHEFKA_ORIN, params, height, vel_x, vel_z)
    np.testing.assert_allclose(out[:2], [force_x, force_z], rtol=2e-6, atol=0)
    assert out[2] == pytest.approx(max(-height, 0.0), abs=1e-10)


def test_floor_never_pulls(rng):
    """With s_tension the vertical force on a penetrating foot stays positive however fast it
    is pulled out; eq. 3.9 as printed pulls it back."""
    pulled = 0
    for _ in range(500):
        h, vz = rng.uniform(-0.03, -0.002), rng.uniform(-3.0, 5.0)
        assert native_point(MARHEFKA_ORIN, SLIP_CONTACT, h, 0.0, vz)[1] > 0
        pulled += native_point(MARHEFKA_ORIN, LITERAL, h, 0.0, vz)[1] < 0
    assert pulled > 100


def test_model_rejects_short_contact_parameters():
    from gait_envs.contact import check_sites

    model = load_model(SLIP_BIPED)
    check_sites(model)
    short = mujoco.MjModel.from_xml_string(
        '<mujoco><size nuser_site="6"/><worldbody><site name="foot" user="1 5e7 0.75 50 0.6 0.001"/>'
        '</worldbody></mujoco>')
    with pytest.raises(ValueError, match="'foot'.*6 parameters"):
        check_sites(short)


def test_friction_opposes_sliding(rng):
    """With the foot loaded, the horizontal force on it always points against its sliding."""
    for _ in range(500):
        h = rng.uniform(-0.03, 0.0)
        vx = rng.uniform(-5.0, 5.0)
        vz = rng.uniform(-3.0, 3.0)
        fx, fz, _ = native_point(MARHEFKA_ORIN, SLIP_CONTACT, h, vx, vz)
        assert fz > 0
        assert np.sign(fx) == -np.sign(vx)


@pytest.mark.parametrize("kind, params", [(MARHEFKA_ORIN, SLIP_CONTACT), (BOGERT, CH4_CONTACT + (1.0,))])
def test_friction_within_cone(kind, params, rng):
    """Feet at any depth (or above the floor) sliding at any speed: the floor never pushes a foot
    sideways by more than mu times that foot's vertical force (|tanh| <= 1 is the smoothing)."""
    mu = params[3]
    heights = np.concatenate([-rng.exponential(0.01, 3000), rng.uniform(0.0, 0.05, 500), [0.0]])
    for h in heights:
        vx = rng.standard_cauchy()  # mostly slow, some very fast slides
        vz = rng.uniform(-5.0, 5.0)
        fx, fz, _ = native_point(kind, params, h, vx, vz)
        if kind == MARHEFKA_ORIN:  # (eq. 5.8's k1 term pulls up to k1 y (1 - b y') above the floor)
            assert fz > -1e-3  # the height smoothing's residual pull (test_height_smoothing_attraction), damped
        assert abs(fx) <= mu * abs(fz) * (1 + 1e-12) + 1e-300


def slip_state(slip: SlipBiped, rng) -> None:
    """Hip over both feet pressed 5-15 mm into the floor, sliding, with vertical foot speeds."""
    m, d = slip.model, slip.data
    y = rng.uniform(0.85, 1.0)
    d.qpos[m.joint("y").qposadr[0]] = y
    d.qpos[m.joint("theta_t").qposadr[0]] = rng.uniform(-0.5, 0.5)
    for side in SIDES:
        angle = rng.uniform(-0.4, 0.4)
        d.qpos[m.joint(f"theta_{side}").qposadr[0]] = angle
        d.qpos[m.joint(f"l_{side}").qposadr[0]] = (y + rng.uniform(0.005, 0.015)) / np.cos(angle)
    d.qvel[:] = rng.normal(0.0, 0.3, m.nv)
    d.qvel[m.joint("x").dofadr[0]] = rng.uniform(-3.0, 3.0)
    mujoco.mj_forward(m, d)


def test_generalised_force_is_jacobian_transpose(slip, rng):
    """The callback's share of qfrc_passive equals sum_feet J^T F, F from the numpy reference."""
    m, d = slip.model, slip.data
    for _ in range(20):
        slip_state(slip, rng)
        expected = np.zeros(m.nv)
        for side in SIDES:
            site = slip.foot_site[side]
            jac = np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jac, None, site)
            vel = jac @ d.qvel
            fx, fz, delta = contact_point(int(m.site_user[site, 0]), m.site_user[site, 1:], d.site_xpos[site, 2],
                                          vel[0], vel[2])
            assert fz > 1.0
            expected += jac[0] * fx + jac[2] * fz
            np.testing.assert_allclose(slip.contact_force(side), [fx, fz], rtol=1e-12)
            assert slip.penetration(side) == pytest.approx(delta, rel=1e-12)
        contact = d.qfrc_passive - d.qfrc_spring - d.qfrc_damper
        np.testing.assert_allclose(contact, expected, rtol=1e-10, atol=1e-9)


def test_models_with_different_parameters_side_by_side(slip_model, rng):
    """Callbacks are process-global but read site_user: two models, two different, correct forces."""
    stiff = load_model(SLIP_BIPED)
    feet = [slip_model.site(f"foot_{s}").id for s in SIDES]
    stiff.site_user[feet, 1] *= 3.0  # a
    stiff.site_user[feet, 4] = 1.0  # mu
    a, b = SlipBiped(slip_model, mujoco.MjData(slip_model)), SlipBiped(stiff, mujoco.MjData(stiff))
    slip_state(a, rng)
    b.data.qpos[:], b.data.qvel[:] = a.data.qpos, a.data.qvel
    mujoco.mj_forward(stiff, b.data)
    mujoco.mj_forward(slip_model, a.data)  # interleaved: the second model must not leak into the first
    for side in SIDES:
        height, (vx, vz) = a.foot_position(side)[1], a.foot_velocity(side)
        for biped in (a, b):
            site = biped.foot_site[side]
            ref = marhefka_orin(biped.model.site_user[site, 1:], height, vx, vz)
            np.testing.assert_allclose(biped.contact_force(side), ref[:2], rtol=1e-12)
        assert b.contact_force(side)[1] == pytest.approx(3.0 * a.contact_force(side)[1], rel=1e-12)
        assert not np.allclose(a.contact_force(side), b.contact_force(side))


@pytest.mark.parametrize("s_height, strongest_pull", [(0.001, (1e-4, 2e-4)), (0.05, (16.0, 18.0))])
def test_height_smoothing_attraction(s_height, strongest_pull):
    """Above the floor, delta = -y_f H(-y_f) < 0 makes a delta^3 attractive.  With the seed's
    s = 0.05 read as metres the pull peaks near 17 N (14 % of body weight, at 3.2 cm);
    with the model's 0.001 m it stays below 2e-4 N (benchmarks/contact_smoothing.py)."""
    params = SLIP_CONTACT[:4] + (s_height,) + SLIP_CONTACT[5:]
    heights = np.geomspace(1e-6, 0.2, 4001)
    pull = -min(marhefka_orin(params, h, 0.0, 0.0)[1] for h in heights)
    assert strongest_pull[0] < pull < strongest_pull[1]
    if s_height == 0.05:  # the errata's figure: about -12 N with the foot 2 cm up
        assert marhefka_orin(params, 0.02, 0.0, 0.0)[1] == pytest.approx(-5e7 * (0.02 * 0.5 * (1 - np.tanh(0.4))) ** 3,
                                                                        rel=1e-4)


def test_standing_static_penetration(slip):
    """Unactuated standing settles where both feet carry the body weight: sum GRF_y = m_body g
    at the depth (m_body g / 2a)^(1/3) = 10.55 mm of eq. 3.9 (the seed's s = 0.05 m would give 16.1 mm)."""
    m, d = slip.model, slip.data
    d.qpos[m.joint("y").qposadr[0]] = 1.0 - 0.0106 - 117.52 / 1000.0 / 2  # legs already compressed
    for side in SIDES:
        d.qpos[m.joint(f"l_{side}").qposadr[0]] = 1.0 - 117.52 / 1000.0 / 2
    for _ in range(round(3.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    weight = slip.body_weight
    assert weight == pytest.approx(11.98 * 9.81)
    total = sum(slip.contact_force(side)[1] for side in SIDES)
    assert total == pytest.approx(weight, rel=1e-4)
    for side in SIDES:
        assert slip.penetration(side) == pytest.approx((weight / 2 / SLIP_CONTACT[0]) ** (1 / 3), rel=1e-4)
        assert abs(slip.contact_force(side)[0]) < 1e-3
