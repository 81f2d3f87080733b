"""Plain-numpy reference of the native foot-floor contact laws (tests compare the two).

Both laws give the force *on the foot* in world x (forward) and z (up), and the
penetration depth, from a contact point's height above the floor and its
velocity.  Parameter vectors are ``site_user[1:]`` of the contact sites.
"""
from __future__ import annotations

import numpy as np

MARHEFKA_ORIN = 1  # Ch. 3, eqs. 3.9-3.13
BOGERT = 2  # Ch. 4-6, eqs. 4.1/5.8, 4.2/5.9


def smooth_step(z, s):
    """Approximate Heaviside step, eq. 3.12."""
    return 0.5 + 0.5 * np.tanh(z / s)


def marhefka_orin(params, height, vel_x, vel_z):
    """Eqs. 3.9-3.13; params = (a [N/m^3], b [s/m], c [N s/m], mu, s_height [m], s_vel [m/s])."""
    a, b, c, mu, s_h, s_v = params[:6]
    h = smooth_step(-height, s_h)
    delta = -height * h
    delta_dot = -vel_z * h
    grf_y = a * delta**3 * (1.0 + b * delta_dot)
    grf_x = mu * grf_y * np.tanh(vel_x / s_v) + c * vel_x * h  # opposes sliding
    return np.array([-grf_x, grf_y, delta])


def bogert(params, height, vel_x, vel_z):
    """Eqs. 5.8-5.9; params = (k1 [N/m], k2 [N/m^3], b [s/m], mu, c [s/m], separation)."""
    k1, k2, b, mu, c, separation = params[:6]
    if height >= 0:
        grf_y = -k1 * height * (1.0 - b * vel_z)
    elif separation != 0 and vel_z > 1.0 / b:
        grf_y = 0.0
    else:
        grf_y = (-k1 * height - k2 * height**3) * (1.0 - b * vel_z)
    return np.array([-mu * grf_y * np.tanh(c * vel_x), grf_y, -height if height < 0 else 0.0])


LAWS = {MARHEFKA_ORIN: marhefka_orin, BOGERT: bogert}


def contact_point(kind: int, params, height: float, vel_x: float, vel_z: float) -> np.ndarray:
    """Force on the foot (x, z) [N] and penetration [m] of one contact point."""
    if kind not in LAWS:
        return np.zeros(3)
    return LAWS[kind](np.asarray(params, dtype=float), height, vel_x, vel_z)
