"""The model family's shared constants and read-outs: one definition each, named contact
parameters, the userdata row of each contact site, and the contact default class."""
from __future__ import annotations

import os
import re
import tempfile

import mujoco
import numpy as np
import pytest

from gait_envs.contact import BOGERT, MARHEFKA_ORIN, ContactParameters, contact_point
from gait_envs.models import MUSCULO_BIPED, SIDES, SLIP_BIPED, asset_text, contact_rows, load_model


def _mjb(model: mujoco.MjModel) -> bytes:
    fd, path = tempfile.mkstemp(suffix=".mjb")
    os.close(fd)
    try:
        mujoco.mj_saveModel(model, path, None)
        with open(path, "rb") as fh:
            return fh.read()
    finally:
        os.unlink(path)


def test_contact_default_class_compiles_like_the_rows_written_out():
    """The 22 contact sites take their site_user row from the "contact" default class; writing
    the row into every site instead compiles to the very same model, byte for byte."""
    text = asset_text(MUSCULO_BIPED)
    row = re.search(r'<default class="contact">.*?user="([^"]+)"', text, re.S).group(1)
    sites = re.findall(r'<site name="contact_[RL]\d+" class="contact" pos="[^"]+"/>', text)
    assert len(sites) == 22
    written_out = re.sub(r'(<site name="contact_[RL]\d+" class="contact" pos="[^"]+")/>', rf'\1 user="{row}"/>', text)
    ours, expanded = mujoco.MjModel.from_xml_string(text), mujoco.MjModel.from_xml_string(written_out)
    assert np.array_equal(ours.site_user, expanded.site_user)
    assert _mjb(ours) == _mjb(expanded)
    contact = [ours.site(f"contact_{s}{i}").id for s in SIDES for i in range(11)]
    assert np.all(ours.site_user[contact, 0] == BOGERT)


def test_contact_parameters_by_name():
    slip, musculo = load_model(SLIP_BIPED), load_model(MUSCULO_BIPED)
    foot = ContactParameters(slip, "foot_R")
    assert foot.law == MARHEFKA_ORIN and foot.names[:4] == ("a", "b", "c", "mu")
    assert (foot.a, foot.b, foot.mu) == (5e7, 0.75, 0.6)  # Appendix A
    heel = ContactParameters(musculo, "contact_L0")
    assert heel.law == BOGERT and (heel.k1, heel.k2, heel.mu, heel.c) == (1.0, 5e7, 1.0, 50.0)
    assert set(heel.as_dict()) == {"k1", "k2", "b", "mu", "c", "separation"}
    with pytest.raises(AttributeError, match="k1"):
        foot.k1
    with pytest.raises(ValueError, match="no contact law"):
        ContactParameters(slip, next(i for i in range(slip.nsite) if slip.site_user[i, 0] == 0))


@pytest.mark.parametrize("model_file, site", [(SLIP_BIPED, "foot_R"), (MUSCULO_BIPED, "contact_R5")])
def test_static_penetration_carries_the_load(model_file, site):
    """At the static penetration the law's vertical force (numpy reference, at rest) is the load."""
    params = ContactParameters(load_model(model_file), site)
    load = 100.0  # N
    depth = params.static_penetration(load)
    assert 0 < depth < 0.05
    fz = contact_point(params.law, params.values, -depth, 0.0, 0.0)[1]
    assert fz == pytest.approx(load, rel=2e-3)  # the smoothing factors of eqs. 3.12/3.9 are ~1 at rest


def test_contact_rows_match_what_the_callback_writes():
    model = load_model(MUSCULO_BIPED)
    from gait_envs.models.musculo import set_contact_points

    set_contact_points(model, "sprint")
    rows = contact_rows(model)
    assert sorted(model.site(i).name for i in rows) == ["contact_L0", "contact_L10", "contact_R0", "contact_R10"]
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    data.qpos[model.joint("y").qposadr[0]] = -data.site_xpos[model.site("contact_L10").id, 2] - 0.001  # ball L 1 mm in
    mujoco.mj_forward(model, data)
    penetration = data.userdata.reshape(-1, 3)[:, 2]
    deepest = max(rows, key=lambda i: -data.site_xpos[i, 2])
    assert np.argmax(penetration) == rows[deepest]


def test_constants_have_one_definition():
    import gait_envs.controllers.reflex as reflex
    import gait_envs.models as models
    import gait_envs.models.musculo as musculo
    import gait_envs.models.slip as slip

    assert slip.SIDES is models.SIDES and musculo.SIDES is models.SIDES and reflex.SIDES is models.SIDES
    assert reflex.MUSCLES is musculo.MUSCLES and musculo.MUSCULO_BIPED is models.MUSCULO_BIPED
    for module in (slip, musculo):
        assert not hasattr(module, "GRAVITY")  # gravity is model.opt.gravity
