"""Model files and their loading: every env and optimiser goes through here, plus the
constants and index maps the model family shares.

The MJCF files in ``gait_envs.assets`` hold the physics; loading one also
installs the native callbacks that compute its contact (and muscle) forces.
Gravity is ``model.opt.gravity``; no module keeps its own copy.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from importlib.resources import as_file, files

import mujoco
import numpy as np

from gait_envs import _native
from gait_envs.contact import check_sites

SLIP_BIPED = "slip_biped.xml"  # Ch. 3, App. A
MUSCULO_BIPED = "musculo_biped.xml"  # Ch. 4-6, App. B
SIDES = ("R", "L")  # right, left: every per-leg name ends in _R / _L


def body_mass(model: mujoco.MjModel) -> float:
    """Whole-body mass m_body [kg] (the world body's subtree)."""
    return float(model.body_subtreemass[0])


def body_weight(model: mujoco.MjModel) -> float:
    """m_body g [N], with g from ``model.opt.gravity``."""
    return body_mass(model) * -float(model.opt.gravity[2])


def contact_rows(model: mujoco.MjModel) -> dict[int, int]:
    """Row of each active contact site (site_user[0] > 0) in ``data.userdata`` seen as
    (rows, ``CONTACT_OUT``): the native callback writes the active sites in site order."""
    laws = model.site_user[:, 0] if model.nuser_site else np.zeros(model.nsite)
    return {int(site): row for row, site in enumerate(np.flatnonzero(laws > 0))}


def asset_text(name: str) -> str:
    """The MJCF text of an asset shipped with the package."""
    resource = files("gait_envs.assets") / name
    if not resource.is_file():
        available = sorted(p.name for p in files("gait_envs.assets").iterdir() if p.name.endswith(".xml"))
        raise FileNotFoundError(f"unknown model file {name!r}; available: {available}")
    return resource.read_text()


def load_model(name: str) -> mujoco.MjModel:
    """Compiles a packaged MJCF model and installs gait_envs' native callbacks."""
    _native.install()
    resource = files("gait_envs.assets") / name
    if not resource.is_file():
        asset_text(name)  # raises with the list of available models
    with as_file(resource) as path:
        model = mujoco.MjModel.from_xml_path(str(path))
    check_sites(model)
    return model


STIFFNESS_LIMIT = "gait_stiffness_limit"  # custom numeric read by the native callbacks


def load_filtered_model(name: str, stiffness_limit: float) -> mujoco.MjModel:
    """A packaged model with the native stiffness filter on: its contact-damping and
    fibre-length modes are seen by the integrator with h*lambda below ``stiffness_limit``
    (gait_envs/native/stiffness.c; docs/model-notes.md).  No model file sets it by default."""
    if not np.isfinite(stiffness_limit) or stiffness_limit <= 0:
        raise ValueError(f"stiffness_limit must be a positive number, got {stiffness_limit!r}")
    _native.install()
    spec = mujoco.MjSpec.from_string(asset_text(name))
    spec.add_numeric(name=STIFFNESS_LIMIT, data=[float(stiffness_limit)])
    model = spec.compile()
    check_sites(model)
    return model


RESIDUAL_PREFIX = "residual_"  # name of the residual motor of joint j: residual_<j>


def load_model_with_residuals(name: str, gears: Mapping[str, float]) -> mujoco.MjModel:
    """A packaged model with a residual motor on each joint of ``gears`` (joint name -> gear [N or
    N m per unit control], controls in [-1, 1]), appended after the model's own actuators: a solver's
    device (OpenSim's "residual actuators"), not physics.  A motion the model's own actuators
    cannot carry is dynamically consistent with them; shrinking their range to zero recovers the
    model (``gait_envs.studies.jog_run``)."""
    _native.install()
    spec = mujoco.MjSpec.from_string(asset_text(name))
    joints = {j.name for j in spec.joints}
    for joint, gear in gears.items():
        if joint not in joints:
            raise ValueError(f"{name} has no joint {joint!r} for a residual motor; joints: {sorted(joints)}")
        if not (np.isfinite(gear) and gear > 0):
            raise ValueError(f"the residual gear of {joint!r} must be a positive number, got {gear!r}")
        motor = spec.add_actuator()
        motor.name, motor.target, motor.trntype = RESIDUAL_PREFIX + joint, joint, mujoco.mjtTrn.mjTRN_JOINT
        motor.gear[0] = float(gear)
        motor.ctrlrange, motor.ctrllimited = [-1.0, 1.0], mujoco.mjtLimited.mjLIMITED_TRUE
    model = spec.compile()
    check_sites(model)
    return model


EDIT_ELEMENTS = ("actuator", "body", "joint", "site", "tendon", "geom")


def apply_edits(model: mujoco.MjModel, edits: Sequence[Mapping]) -> mujoco.MjModel:
    """Applies plain-data model edits in place, e.g. ``{"element": "actuator", "name": "SOL_R",
    "field": "gainprm", "index": 0, "scale": 1.2}`` (or ``"value"`` instead of ``"scale"``):
    how a sweep case changes a muscle or a segment without a code branch.  ValueError names
    the bad entry; nothing is changed unless every edit is valid."""
    targets = []
    for k, edit in enumerate(edits):
        where = f"edit {k} {dict(edit)}"
        unknown = set(edit) - {"element", "name", "field", "index", "scale", "value"}
        if unknown:
            raise ValueError(f"{where}: unknown keys {sorted(unknown)}")
        if edit.get("element") not in EDIT_ELEMENTS:
            raise ValueError(f"{where}: element must be one of {EDIT_ELEMENTS}")
        try:
            view = getattr(model, edit["element"])(edit.get("name"))
        except (KeyError, TypeError) as err:
            raise ValueError(f"{where}: the model has no {edit['element']} named {edit.get('name')!r}") from err
        array = getattr(view, str(edit.get("field")), None)
        if not isinstance(array, np.ndarray):
            raise ValueError(f"{where}: {edit['element']} has no numeric field {edit.get('field')!r}")
        index = edit.get("index", 0)
        if not isinstance(index, int) or not -array.size <= index < array.size:
            raise ValueError(f"{where}: index {index!r} is outside {edit['field']} (size {array.size})")
        if ("scale" in edit) == ("value" in edit):
            raise ValueError(f"{where}: give exactly one of 'scale' and 'value'")
        number = float(edit.get("scale", edit.get("value")))
        if not np.isfinite(number):
            raise ValueError(f"{where}: {number!r} is not a finite number")
        targets.append((array.reshape(-1), index, number, "scale" in edit))
    for flat, index, number, is_scale in targets:
        flat[index] = flat[index] * number if is_scale else number
    if targets:  # derived constants (the mass matrix's, qpos0 lengths) follow the edited values
        mujoco.mj_setConst(model, mujoco.MjData(model))
    return model
