"""The native stiffness filter (gait_envs/native/stiffness.c): a vector field that differs
from the thesis' by O(h^4) and whose contact-damping and fibre modes stay inside RK4's
stability interval.  Checked against an independent numpy construction (a generalised
eigen-decomposition of the damping matrix, damping coefficients by finite differences of the
numpy contact law) and on the linearised dynamics of the jog."""
from __future__ import annotations

import ctypes

import mujoco
import numpy as np
import pytest
import scipy.linalg

from gait_envs import _native
from gait_envs.contact import BOGERT, MARHEFKA_ORIN, contact_point
from gait_envs.io import read_solution
from gait_envs.models import MUSCULO_BIPED, SLIP_BIPED, contact_rows, load_filtered_model, load_model
from gait_envs.models.musculo import equilibrium_act

Z0 = 2.0
RK4_LIMIT = 2.785  # |h lambda| on the negative real axis


def gain(z: float, z0: float = Z0) -> float:
    lib = _native.library()
    lib.gait_filter_gain.restype = ctypes.c_double
    lib.gait_filter_gain.argtypes = [ctypes.c_double, ctypes.c_double]
    return lib.gait_filter_gain(z, z0)


def test_gain_is_fourth_order_and_bounded():
    assert gain(0.0) == 1.0
    for z in (1e-3, 1e-2, 0.1):  # 1 - g = (z / z0)^4 (1 + O(z^3)): the field is O(h^4) off
        assert 1.0 - gain(z) == pytest.approx((z / Z0) ** 4, rel=1e-3)
    z = np.logspace(-3, 6, 400)
    seen = z * np.array([gain(v) for v in z])
    assert seen.max() < Z0
    assert seen[-1] == pytest.approx(Z0, rel=1e-5)  # a very stiff mode is seen at h lambda -> z0


@pytest.mark.parametrize("kind, params", [
    (MARHEFKA_ORIN, (5e7, 0.75, 50.0, 0.6, 0.001, 0.01)),
    (BOGERT, (1.0, 5e7, 1.0, 1.0, 50.0, 1.0)),
])
def test_native_velocity_derivatives(kind, params, rng):
    """The filter's damping coefficients: dF_x/dv_x and dF_z/dv_z of the native law against
    central differences of the numpy reference, away from eq. 5.8's separation switch."""
    lib = _native.library()
    par = (ctypes.c_double * len(params))(*params)
    out, deriv = (ctypes.c_double * 3)(), (ctypes.c_double * 2)()
    checked = 0
    for _ in range(300):
        height, (vx, vz) = rng.uniform(-0.03, 0.005), rng.uniform(-0.3, 0.3, 2)
        if kind == BOGERT and abs(vz - 1.0 / params[2]) < 1e-3:
            continue
        lib.gait_contact_point_deriv(kind, par, ctypes.c_double(height), ctypes.c_double(vx),
                                     ctypes.c_double(vz), out, deriv)
        law = lambda a, b: contact_point(kind, params, height, a, b)  # noqa: E731
        eps = 1e-7
        dfx = (law(vx + eps, vz)[0] - law(vx - eps, vz)[0]) / (2 * eps)
        dfz = (law(vx, vz + eps)[1] - law(vx, vz - eps)[1]) / (2 * eps)
        scale = 1e-6 * max(1.0, abs(dfx), abs(dfz))
        assert deriv[0] == pytest.approx(dfx, rel=1e-5, abs=scale)
        assert deriv[1] == pytest.approx(dfz, rel=1e-5, abs=scale)
        checked += 1
    assert checked > 250


def test_invalid_limit_is_rejected():
    with pytest.raises(ValueError, match="stiffness_limit"):
        load_filtered_model(SLIP_BIPED, float("nan"))
    with pytest.raises(ValueError, match="-1"):
        load_filtered_model(SLIP_BIPED, -1.0)


def stance_state(model, rng) -> mujoco.MjData:
    """SLIP biped with the right foot 12 mm in the floor, both feet moving."""
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    data.qpos[model.joint("y").qposadr[0]] = 1.0 - 0.012
    data.qpos[model.joint("theta_L").qposadr[0]] = 0.3
    data.qvel[:] = rng.normal(0.0, 0.005, model.nv)  # slow: friction in its steep (viscous) core
    return data


def damping_matrix_reference(model, data) -> tuple[np.ndarray, np.ndarray]:
    """(Q, f_d): -J' diag(dF/dv) J and J' (F(v) - F(0)) from the numpy law, dF/dv by central
    differences."""
    mujoco.mj_forward(model, data)
    q = np.zeros((model.nv, model.nv))
    f_d = np.zeros(model.nv)
    jac = np.zeros((3, model.nv))
    for site in contact_rows(model):
        kind, params = int(model.site_user[site, 0]), model.site_user[site, 1:]
        mujoco.mj_jacSite(model, data, jac, None, site)
        vx, _, vz = jac @ data.qvel
        height = data.site_xpos[site, 2]
        law = lambda a, b: contact_point(kind, params, height, a, b)[:2]  # noqa: E731
        eps = 1e-7
        dfx = (law(vx + eps, vz)[0] - law(vx - eps, vz)[0]) / (2 * eps)
        dfz = (law(vx, vz + eps)[1] - law(vx, vz - eps)[1]) / (2 * eps)
        rows = jac[[0, 2]]
        q += max(-dfx, 0.0) * np.outer(rows[0], rows[0]) + max(-dfz, 0.0) * np.outer(rows[1], rows[1])
        f_d += rows.T @ (law(vx, vz) - law(0.0, 0.0))
    return q, f_d


@pytest.mark.parametrize("timestep", [2.5e-4, 1e-3])
def test_each_damping_mode_is_scaled_by_its_gain(timestep, rng):
    """qfrc_passive(filtered) - qfrc_passive(plain) = -M W diag(1 - g(lambda)) W' f_d, with
    (h Q) W = M W Lambda, W' M W = I."""
    plain, filtered = load_model(SLIP_BIPED), load_filtered_model(SLIP_BIPED, Z0)
    for model in (plain, filtered):
        model.opt.timestep = timestep
    for _ in range(5):
        data = stance_state(plain, rng)
        q, f_d = damping_matrix_reference(plain, data)
        mass = np.zeros((plain.nv, plain.nv))
        mujoco.mj_fullM(plain, data, mass)
        lam, modes = scipy.linalg.eigh(timestep * q, mass)
        shrink = np.array([1.0 - gain(max(v, 0.0)) for v in lam])
        expected = -mass @ modes @ np.diag(shrink) @ modes.T @ f_d
        assert np.abs(expected).max() > 1e-3  # the state is stiff enough to matter
        passive = []
        for model in (plain, filtered):
            d = mujoco.MjData(model)
            d.qpos[:], d.qvel[:] = data.qpos, data.qvel
            mujoco.mj_forward(model, d)
            passive.append(d.qfrc_passive.copy())
        np.testing.assert_allclose(passive[1] - passive[0], expected, rtol=1e-5, atol=1e-6 * np.abs(f_d).max())


def test_filtered_force_readout_is_the_applied_force(rng):
    """userdata holds the per-point forces that act: J' F sums to the contact part of qfrc_passive."""
    model = load_filtered_model(SLIP_BIPED, Z0)
    data = stance_state(model, rng)
    mujoco.mj_forward(model, data)
    jac = np.zeros((3, model.nv))
    total = np.zeros(model.nv)
    for site, row in contact_rows(model).items():
        mujoco.mj_jacSite(model, data, jac, None, site)
        total += jac[[0, 2]].T @ data.userdata[3 * row:3 * row + 2]
    springs = data.qfrc_spring + data.qfrc_damper
    np.testing.assert_allclose(total, data.qfrc_passive - springs, rtol=1e-10, atol=1e-9)


def linearised_rates(model, data, x_state, ctrl) -> np.ndarray:
    """Eigenvalues of d(qvel, qacc)/d(qpos, qvel) by central differences of mj_forward."""
    nv = model.nv

    def field(x):
        data.qpos[:], data.qvel[:] = x[:nv], x[nv:]
        data.ctrl[:] = ctrl
        mujoco.mj_forward(model, data)
        return np.concatenate([data.qvel, data.qacc])

    jac = np.empty((2 * nv, 2 * nv))
    for k in range(2 * nv):
        step = np.zeros(2 * nv)
        step[k] = 1e-7
        jac[:, k] = (field(x_state + step) - field(x_state - step)) / 2e-7
    return np.linalg.eigvals(jac)


def test_filter_keeps_stiffest_jog_mode_inside_rk4_interval():
    """At the jog's stiffest node RK4 at 1 ms sees h|lambda| far past 2.785 without the filter
    and at most z0 (plus the leg dampers, which it leaves alone) with it."""
    sol = read_solution("results/jog/solution.npz")
    h = 1e-3
    plain, filtered = load_model(SLIP_BIPED), load_filtered_model(SLIP_BIPED, Z0)
    plain.opt.timestep = filtered.opt.timestep = h
    nodes = np.arange(0, len(sol["t"]) - 1, 2)
    d_plain, d_filt = mujoco.MjData(plain), mujoco.MjData(filtered)
    stiffest = max(nodes, key=lambda i: np.abs(linearised_rates(
        plain, d_plain, np.concatenate([sol["qpos"][i], sol["qvel"][i]]), sol["ctrl"][i])).max())
    x = np.concatenate([sol["qpos"][stiffest], sol["qvel"][stiffest]])
    before = h * np.abs(linearised_rates(plain, d_plain, x, sol["ctrl"][stiffest])).max()
    after = h * np.abs(linearised_rates(filtered, d_filt, x, sol["ctrl"][stiffest])).max()
    assert before > 3 * RK4_LIMIT
    assert after < RK4_LIMIT


def test_fibre_rate_is_filtered_only_where_stiff():
    """Fibre rates are only ever slowed (g <= 1), and at 1 ms the weakly activated muscles of
    a body at rest are slowed."""
    plain, filtered = load_model(MUSCULO_BIPED), load_filtered_model(MUSCULO_BIPED, Z0)
    d_plain, d_filt = mujoco.MjData(plain), mujoco.MjData(filtered)
    for model, data in ((plain, d_plain), (filtered, d_filt)):
        mujoco.mj_resetData(model, data)
        data.qpos[model.joint("y").qposadr[0]] = 1.2  # in the air: no contact, only muscles
        data.act[:] = equilibrium_act(model, data.qpos, 0.01)
        data.act[0::2] *= 1.001  # off the isometric fibre length: the fibres move
        mujoco.mj_forward(model, data)
    fibres = slice(0, plain.na, 2)
    rate, rate_f = d_plain.act_dot[fibres], d_filt.act_dot[fibres]
    assert np.all(np.abs(rate_f) <= np.abs(rate) + 1e-15)
    for model in (plain, filtered):
        model.opt.timestep = 1e-3
    mujoco.mj_forward(plain, d_plain)
    mujoco.mj_forward(filtered, d_filt)
    assert np.any(np.abs(d_filt.act_dot[fibres]) < 0.99 * np.abs(d_plain.act_dot[fibres]))
