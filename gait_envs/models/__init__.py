"""Model files and their loading: every env and optimiser goes through here.

The MJCF files in ``gait_envs.assets`` hold the physics; loading one also
installs the native callbacks that compute its contact (and muscle) forces.
"""
from __future__ import annotations

from importlib.resources import as_file, files

import mujoco

from gait_envs import _native
from gait_envs.contact import check_sites

SLIP_BIPED = "slip_biped.xml"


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
