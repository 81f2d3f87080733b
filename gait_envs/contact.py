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


def tension_free(z, eps):
    """Smooth max(0, z) = (z + sqrt(z^2 + eps^2)) / 2; ``eps`` = 0 returns z."""
    return 0.5 * (z + np.sqrt(z * z + eps * eps)) if eps > 0 else z


def marhefka_orin(params, height, vel_x, vel_z):
    """Eqs. 3.9-3.13; params = (a [N/m^3], b [s/m], c [s/m], mu, s_height [m], s_tension [-]).
    Friction is cone-bounded, GRF_x = mu GRF_y tanh(c xdot_f) (docs/model-notes.md); with
    s_tension > 0 eq. 3.9's factor (1 + b delta_dot) is smoothly kept >= 0, so the floor never
    pulls the foot."""
    a, b, c, mu, s_h, s_t = params[:6]
    h = smooth_step(-height, s_h)
    delta = -height * h
    delta_dot = -vel_z * h
    grf_y = a * delta**3 * tension_free(1.0 + b * delta_dot, s_t)
    grf_x = mu * grf_y * np.tanh(c * vel_x)  # opposes sliding, |GRF_x| <= mu GRF_y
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
N_PARAMS = {MARHEFKA_ORIN: 6, BOGERT: 6}  # site_user entries after the law id


def check_sites(model) -> None:
    """ValueError naming a contact site whose site_user row is too short for its law (the
    native callback reads the parameters without bounds)."""
    for i in range(model.nsite):
        kind = int(model.site_user[i, 0]) if model.nuser_site else 0
        if kind in N_PARAMS and model.nuser_site < 1 + N_PARAMS[kind]:
            raise ValueError(f"site {model.site(i).name!r} uses contact law {kind}, which needs "
                             f"{N_PARAMS[kind]} parameters, but nuser_site = {model.nuser_site}")


def contact_point(kind: int, params, height: float, vel_x: float, vel_z: float) -> np.ndarray:
    """Force on the foot (x, z) [N] and penetration [m] of one contact point."""
    if kind not in LAWS:
        return np.zeros(3)
    return LAWS[kind](np.asarray(params, dtype=float), height, vel_x, vel_z)


PARAMETER_NAMES = {  # site_user[1:] of each law, in order
    MARHEFKA_ORIN: ("a", "b", "c", "mu", "s_height", "s_tension"),  # N/m^3, s/m, s/m, -, m, -
    BOGERT: ("k1", "k2", "b", "mu", "c", "separation"),  # N/m, N/m^3, s/m, -, s/m, flag
}


class ContactParameters:
    """Named read-out of a contact site's ``site_user`` row: ``law`` and the law's
    parameters by the names of ``PARAMETER_NAMES`` (e.g. ``params.a``, ``params.mu``)."""

    def __init__(self, model, site: int | str):
        self.site = model.site(site).id
        self.law = int(model.site_user[self.site, 0]) if model.nuser_site else 0
        if self.law not in PARAMETER_NAMES:
            raise ValueError(f"site {model.site(self.site).name!r} has no contact law (site_user[0] = {self.law})")
        self.names = PARAMETER_NAMES[self.law]
        self.values = model.site_user[self.site, 1:1 + len(self.names)].astype(float).copy()

    def __getattr__(self, name: str) -> float:
        names = self.__dict__.get("names", ())
        if name in names:
            return float(self.values[names.index(name)])
        raise AttributeError(f"{type(self).__name__} of law {self.__dict__.get('law')} has no parameter {name!r}; "
                             f"parameters: {names}")

    def as_dict(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, self.values)}

    def static_penetration(self, load: float) -> float:
        """Depth [m] at which the point carries ``load`` newtons at rest, from the law's
        unsmoothed static part: a delta^3 (eq. 3.9) or k1 delta + k2 delta^3 (eq. 5.8)."""
        if self.law == MARHEFKA_ORIN:
            return float((load / self.a) ** (1.0 / 3.0))
        return float(np.roots([self.k2, 0.0, self.k1, -load]).real.max())
