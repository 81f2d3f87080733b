"""The SLIP biped's MJCF against the thesis' equations of motion (Appendix A).

M(p) is derived here from the geometry (the seed omits it, see docs/model-notes.md)
and f(p, v, u) is Appendix A's, with gravity's sign in f2 fixed (y up).  All
constants come from the seed (conftest.APPENDIX_A), so these tests check the
model file, its tendons and actuators, and the native contact callback.
"""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gait_envs.contact import MARHEFKA_ORIN, contact_point
from gait_envs.models.slip import SlipBiped

S_HEIGHT = 0.001  # m, the model's Heaviside smoothing of eqs. 3.10-3.12 (docs/model-notes.md)
S_TENSION = 0.01  # smooth max(0, .) on eq. 3.9's damping factor (no tensile GRF, model-notes)
LEGS = ((2, 5), (3, 6))  # thesis indices (l, theta) of the right and left leg in p (eq. 3.2)


def thesis_mass_matrix(p: np.ndarray, c) -> np.ndarray:
    """M(p) of eq. 3.3 in the thesis order p = [x, y, l_R, l_L, theta_t, theta_R, theta_L].

    Trunk COM at (x - z_t sin th_t, y + z_t cos th_t); upper-leg COM at
    (x + z_leg sin th, y - z_leg cos th); point foot at (x + l sin th, y - l cos th).
    """
    th_t = p[4]
    M = np.zeros((7, 7))
    M[0, 0] = M[1, 1] = c.m_t + 2 * c.m_leg + 2 * c.m_f
    M[0, 4] = -c.m_t * c.z_t * np.cos(th_t)
    M[1, 4] = -c.m_t * c.z_t * np.sin(th_t)
    M[4, 4] = c.I_t + c.m_t * c.z_t**2
    for il, ith in LEGS:
        length, th = p[il], p[ith]
        lever = c.m_leg * c.z_leg + c.m_f * length
        M[0, il] = c.m_f * np.sin(th)
        M[1, il] = -c.m_f * np.cos(th)
        M[il, il] = c.m_f
        M[0, ith] = lever * np.cos(th)
        M[1, ith] = lever * np.sin(th)
        M[ith, ith] = c.I_leg + c.m_leg * c.z_leg**2 + c.m_f * length**2
    return np.triu(M) + np.triu(M, 1).T


def appendix_a_f(p: np.ndarray, v: np.ndarray, u: np.ndarray, grf: np.ndarray, c) -> np.ndarray:
    """f(p, v, u) of Appendix A, returned in the order of p.

    Appendix A lists f5, f6 for theta_R, theta_L and f7 for theta_t.  ``grf`` is
    [[GRF_xR, GRF_yR], [GRF_xL, GRF_yL]] in the thesis' sign (GRF_x = friction
    against forward sliding).  Gravity in f2 is -m_body g (the seed prints +).
    """
    th_t, dth_t = p[4], v[4]
    torques, forces = u[:2], u[2:]
    f = np.zeros(7)
    f[1] = c.m_t * c.z_t * np.cos(th_t) * dth_t**2 - (c.m_t + 2 * c.m_leg + 2 * c.m_f) * c.g
    f[0] = -c.m_t * c.z_t * np.sin(th_t) * dth_t**2
    f[4] = c.m_t * c.g * c.z_t * np.sin(th_t) - torques.sum()  # f7
    for (il, ith), torque, force, (grf_x, grf_y) in zip(LEGS, torques, forces, grf):
        length, th, dl, dth = p[il], p[ith], v[il], v[ith]
        lever = c.m_f * length + c.m_leg * c.z_leg
        f[0] += -2 * c.m_f * np.cos(th) * dth * dl + lever * np.sin(th) * dth**2 - grf_x  # f1
        f[1] += -2 * c.m_f * np.sin(th) * dth * dl - lever * np.cos(th) * dth**2 + grf_y  # f2
        f[il] = (c.m_f * length * dth**2 + c.m_f * c.g * np.cos(th) - c.k_leg * (length - c.l0)
                 - c.b_leg * dl + force - grf_x * np.sin(th) - grf_y * np.cos(th))  # f3, f4
        f[ith] = (-2 * c.m_f * length * dth * dl - lever * c.g * np.sin(th)
                  - grf_x * length * np.cos(th) + grf_y * length * np.sin(th) + torque)  # f5, f6
    return f


def foot_kinematics(p: np.ndarray, v: np.ndarray, il: int, ith: int) -> tuple[float, float, float]:
    """Foot height y_f and velocity (x_f', y_f') from the thesis' coordinates."""
    length, th, dl, dth = p[il], p[ith], v[il], v[ith]
    y_f = p[1] - length * np.cos(th)
    vx = v[0] + dl * np.sin(th) + length * np.cos(th) * dth
    vy = v[1] - dl * np.cos(th) + length * np.sin(th) * dth
    return y_f, vx, vy


def set_thesis_state(slip: SlipBiped, p: np.ndarray, v: np.ndarray, u: np.ndarray) -> None:
    """Writes thesis-ordered p, v and u = [T_R, T_L, F_R, F_L] into the MjData."""
    slip.data.qpos[slip.thesis_index] = p
    slip.data.qvel[slip.dof_index] = v
    slip.data.ctrl[:] = u
    mujoco.mj_forward(slip.model, slip.data)


def random_state(rng, c, hip_height=None):
    """Random configuration within Appendix A's bounds, speeds of a sprint, random controls."""
    p = np.array([rng.uniform(-0.5, 21), 3.0, *rng.uniform(0.7, 1.3, 2), *rng.uniform(-1.5, 1.5, 3)])
    v = rng.normal(0.0, [8.0, 2.0, 1.0, 1.0, 3.0, 8.0, 8.0])
    u = rng.uniform(-1, 1, 4) * [c.torque_bound, c.torque_bound, c.force_bound, c.force_bound]
    return p, v, u


def test_mass_matrix_matches_geometry(slip, thesis, rng):
    """MuJoCo's joint-space inertia equals the M(p) derived from the thesis' geometry."""
    full = np.zeros((slip.model.nv, slip.model.nv))
    for _ in range(20):
        p, v, u = random_state(rng, thesis)
        set_thesis_state(slip, p, v, u)
        mujoco.mj_fullM(slip.model, slip.data, full)
        mj = full[np.ix_(slip.dof_index, slip.dof_index)]
        # 1e-9 kg placeholders for the massless hip and foot inertia are the only difference
        np.testing.assert_allclose(mj, thesis_mass_matrix(p, thesis), rtol=0, atol=1e-8)


def test_flight_acceleration_is_appendix_a(slip, thesis, rng):
    """Feet in the air: qacc = M^-1 f with springs, dampers, hip torques (+T leg, -T trunk), leg forces."""
    for _ in range(50):
        p, v, u = random_state(rng, thesis)
        set_thesis_state(slip, p, v, u)
        assert np.all(slip.data.userdata == 0.0), "feet 1.7 m up must feel no floor"
        expected = np.linalg.solve(thesis_mass_matrix(p, thesis), appendix_a_f(p, v, u, np.zeros((2, 2)), thesis))
        qacc = slip.data.qacc[slip.dof_index]
        np.testing.assert_allclose(qacc, expected, rtol=1e-8, atol=1e-8)


def test_stance_acceleration_is_appendix_a(slip, thesis, rng):
    """Both feet in the floor: the contact forces enter f as Appendix A's GRF terms.

    The GRFs come from eqs. 3.9-3.13 evaluated at foot positions and velocities
    computed from the thesis' kinematics, so this checks the callback's Jacobian
    mapping and the sign convention force-on-foot_x = -GRF_x.
    """
    params = [thesis.a, thesis.b, thesis.c, thesis.mu, S_HEIGHT, S_TENSION]
    for _ in range(50):
        p, v, u = random_state(rng, thesis)
        penetration = rng.uniform(0.005, 0.02, 2)  # >= 6 N of load on the deeper foot
        p[1] = max(p[il] * np.cos(p[ith]) - d for (il, ith), d in zip(LEGS, penetration))
        v[1] = rng.normal(0.0, 0.3)
        v[[2, 3, 5, 6]] = rng.normal(0.0, 0.3, 4)
        grf = np.zeros((2, 2))
        for k, (il, ith) in enumerate(LEGS):
            force_x, force_y, _ = contact_point(MARHEFKA_ORIN, params, *foot_kinematics(p, v, il, ith))
            grf[k] = -force_x, force_y
        assert np.abs(grf).max() > 1.0
        set_thesis_state(slip, p, v, u)
        expected = np.linalg.solve(thesis_mass_matrix(p, thesis), appendix_a_f(p, v, u, grf, thesis))
        # stance accelerations reach 1e4: compare at 1e-8 of the largest component (the 1e-9
        # placeholder masses of the MJCF shift them by ~1e-9 of it)
        scale = np.abs(expected).max()
        np.testing.assert_allclose(slip.data.qacc[slip.dof_index], expected, rtol=0, atol=1e-8 * scale)


def test_bounds_are_appendix_a(slip_model, thesis):
    """ctrlrange and jnt_range hold Appendix A's LB/UB (controls, then coordinates)."""
    t, f = thesis.torque_bound, thesis.force_bound
    np.testing.assert_array_equal(slip_model.actuator_ctrlrange, [[-t, t], [-t, t], [-f, f], [-f, f]])
    for name, bound in (("l_R", (0.7, 1.3)), ("l_L", (0.7, 1.3)), ("theta_t", (-np.pi / 2, np.pi / 2)),
                        ("theta_R", (-np.pi / 2, np.pi / 2)), ("theta_L", (-np.pi / 2, np.pi / 2))):
        np.testing.assert_allclose(slip_model.jnt_range[slip_model.joint(name).id], bound, rtol=1e-15)


def thesis_energy(p: np.ndarray, v: np.ndarray, c) -> float:
    """Kinetic + gravitational + leg-spring energy [J] from the thesis' coordinates."""
    th_t = p[4]
    potential = c.m_t * c.g * (p[1] + c.z_t * np.cos(th_t))
    for il, ith in LEGS:
        length, th = p[il], p[ith]
        potential += c.g * (c.m_leg * (p[1] - c.z_leg * np.cos(th)) + c.m_f * (p[1] - length * np.cos(th)))
        potential += 0.5 * c.k_leg * (length - c.l0) ** 2
    return 0.5 * v @ thesis_mass_matrix(p, c) @ v + potential


def mujoco_energy(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """MuJoCo's potential (gravity + joint springs) + kinetic energy [J] at the forwarded state.

    Computed explicitly, so it does not depend on the model's energy flag.
    """
    mujoco.mj_energyPos(model, data)
    mujoco.mj_energyVel(model, data)
    return float(data.energy.sum())


def test_free_flight_conserves_energy(slip, thesis, rng):
    """Unactuated, undamped, no floor: kinetic + potential energy is constant for 1 s.

    Checked both with MuJoCo's data.energy and with the thesis-coordinate formula.
    """
    model, data = slip.model, slip.data
    model.dof_damping[:] = 0.0
    model.site_user[:, 0] = 0  # contact law off
    p, v, _ = random_state(rng, thesis)
    p[1] = 10.0
    set_thesis_state(slip, p, v, np.zeros(4))
    mj0 = mujoco_energy(model, data)
    thesis0 = thesis_energy(p, v, thesis)
    # MuJoCo's gravity potential is m g z of every body, the thesis' too: equal, not only up to a constant
    assert mj0 == pytest.approx(thesis0, rel=1e-9)
    kinetic0 = data.energy[1]  # J
    assert kinetic0 > 20.0  # a motion worth conserving
    drift = []
    for _ in range(round(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        drift.append(mujoco_energy(model, data) - mj0)
    p_end, v_end = slip.p, slip.v
    assert data.time == pytest.approx(1.0)
    print(f"max |energy drift| over 1 s: {np.max(np.abs(drift)):.3e} J of {kinetic0:.1f} J kinetic")
    assert np.max(np.abs(drift)) < 1e-6 * kinetic0
    assert thesis_energy(p_end, v_end, thesis) == pytest.approx(thesis0, abs=1e-6 * kinetic0)
    assert slip.hip_height < 10.0 - 3.0  # it did fall freely (g/2 t^2 = 4.9 m, less the thrown-up speed)


def test_leg_damper_dissipates(slip, thesis, rng):
    """With b_leg on, the energy decreases at the damper's power -b_leg (dl_R^2 + dl_L^2)."""
    model, data = slip.model, slip.data
    model.site_user[:, 0] = 0
    p, v, _ = random_state(rng, thesis)
    p[1] = 10.0
    set_thesis_state(slip, p, v, np.zeros(4))
    energies, powers = [], []
    for _ in range(round(0.2 / model.opt.timestep)):
        energies.append(thesis_energy(slip.p, slip.v, thesis))
        powers.append(-thesis.b_leg * np.sum(slip.v[[2, 3]] ** 2))
        mujoco.mj_step(model, data)
    energies.append(thesis_energy(slip.p, slip.v, thesis))
    dissipated = energies[-1] - energies[0]
    predicted = np.trapezoid(powers + [-thesis.b_leg * np.sum(slip.v[[2, 3]] ** 2)], dx=model.opt.timestep)
    assert dissipated < -1.0
    assert dissipated == pytest.approx(predicted, rel=1e-3)
