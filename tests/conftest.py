"""Shared fixtures: the SLIP biped's constants as the seed prints them, and fresh models.

The constants come from Appendix A of the seed (not from the MJCF), so tests that
use them check the model file against the thesis.
"""
from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from gait_envs.models import SLIP_BIPED, load_model
from gait_envs.models.slip import SlipBiped

M_BODY = 11.98  # kg, Appendix A
L0 = 1.00  # m, leg rest length

APPENDIX_A = SimpleNamespace(
    m_body=M_BODY,
    m_t=0.6594 * M_BODY,  # kg, trunk
    m_leg=0.1569 * M_BODY,  # kg, upper leg
    m_f=0.0134 * M_BODY,  # kg, point foot
    l0=L0,
    z_t=0.34 * L0,  # m, trunk COM above the hip
    z_leg=0.38 * L0,  # m, upper-leg COM below the hip, along the leg
    I_t=0.1110 * M_BODY * L0**2,  # kg m^2, trunk about its COM
    I_leg=0.0326 * M_BODY * L0**2,  # kg m^2, upper leg about its COM
    k_leg=1e3,  # N/m, leg spring
    b_leg=1e2,  # N s/m, leg damper (the seed's unit "N/m" is garbled)
    g=9.81,  # m/s^2
    a=5e7,  # N/m^3, contact stiffness (eq. 3.9)
    b=0.75,  # s/m, contact damping (eq. 3.9)
    c=50.0,  # s/m, slope of the cone-bounded friction tanh(c xdot_f) (eq. 3.13, docs/model-notes.md)
    mu=0.6,  # Coulomb friction (eq. 3.13)
    s=0.05,  # smoothing constant of eqs. 3.12-3.13 as printed
    torque_bound=140.0,  # N m, |T_R|, |T_L| (Appendix A LB/UB)
    force_bound=400.0,  # N, |F_R|, |F_L|
)


@pytest.fixture
def thesis() -> SimpleNamespace:
    """Appendix A's constants (kg, m, s)."""
    return APPENDIX_A


@pytest.fixture
def slip_model() -> mujoco.MjModel:
    """A freshly compiled SLIP biped (callbacks installed)."""
    return load_model(SLIP_BIPED)


@pytest.fixture
def slip(slip_model) -> SlipBiped:
    """Named read-outs over a fresh model and data."""
    return SlipBiped(slip_model, mujoco.MjData(slip_model))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)
