"""Loads the compiled callbacks and installs them in MuJoCo.

The callbacks are plain C (gait_envs/native/*.c), compiled by the package build
and handed to MuJoCo as raw function pointers through ``ctypes``, so MuJoCo calls
them without the GIL: ``mujoco.rollout`` threads stay parallel and
``mujoco.batch`` accepts them.  Every parameter is read from the model, so one
installation serves every model in the process.
"""
from __future__ import annotations

import ctypes
import importlib.util
import threading

import mujoco

_lock = threading.Lock()
_lib: ctypes.CDLL | None = None

_GENERIC = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
_ACT = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)

CONTACT_OUT = 3  # userdata entries per contact site: force x, force z, penetration


def library() -> ctypes.CDLL:
    """The native library, loaded once (after ``mujoco``, whose libmujoco it links)."""
    global _lib
    with _lock:
        if _lib is None:
            spec = importlib.util.find_spec("gait_envs._gait_native")
            if spec is None or spec.origin is None:
                raise ImportError(
                    "gait_envs' native library is not built; reinstall the package "
                    "(pip install .) so that its C callbacks are compiled"
                )
            lib = ctypes.CDLL(spec.origin)
            lib.gait_contact_point.argtypes = [
                ctypes.c_int,
                ctypes.POINTER(ctypes.c_double),
                ctypes.c_double,
                ctypes.c_double,
                ctypes.c_double,
                ctypes.POINTER(ctypes.c_double),
            ]
            lib.gait_contact_point.restype = None
            _lib = lib
        return _lib


def install() -> None:
    """Installs gait_envs' passive-force and actuator callbacks (idempotent)."""
    lib = library()
    mujoco.set_mjcb_passive(ctypes.cast(lib.gait_passive, _GENERIC))
    mujoco.set_mjcb_act_dyn(ctypes.cast(lib.gait_act_dyn, _ACT))
    mujoco.set_mjcb_act_gain(ctypes.cast(lib.gait_act_gain, _ACT))
    mujoco.set_mjcb_act_bias(ctypes.cast(lib.gait_act_bias, _ACT))
