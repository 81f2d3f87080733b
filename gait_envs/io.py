"""Result files: written atomically (temp file + rename), never half-written.

``solution.npz`` is the common trajectory format of the jog, the optimiser and
RL evaluation, in MuJoCo's own ordering so plain ``mujoco`` can replay it:

- ``t``: node times [s], shape (N,)
- ``qpos``, ``qvel``, ``act``: states at the nodes, shapes (N, nq), (N, nv), (N, na)
- ``ctrl``: controls held between nodes (physical units), shape (N-1, nu)
- ``timestep``: integrator step used in each interval [s], shape (N-1,)
- ``model``: the model file name; optional extra arrays (e.g. ``grf``)
"""
from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: Path, suffix: str | None = None):
    """Yields a temporary path beside ``path`` (with ``path``'s suffix unless ``suffix`` is
    given); renames it into place if the block succeeds.

    Readers see the old file or the complete new one, never a partial write; on an
    error the temporary file is removed.  For writers that need a file name (ffmpeg,
    matplotlib, stable-baselines3); the one atomic writer of the package.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix if suffix is None else suffix)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would make results unreadable to others
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write(path: Path, write) -> Path:
    """Calls ``write(binary_file)`` on a temporary file, then renames it to ``path``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        write(fh)
        fh.flush()
        os.fsync(fh.fileno())
    return Path(path)


def _jsonable(obj: Any):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def write_json(path: Path, data: dict) -> Path:
    """Writes ``data`` as indented JSON atomically (numpy values converted, NaN -> null)."""
    text = json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n"
    return atomic_write(path, lambda fh: fh.write(text.encode()))


def read_json(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def write_npz(path: Path, **arrays) -> Path:
    """Writes arrays to an .npz atomically."""
    return atomic_write(path, lambda fh: np.savez(fh, **arrays))


def write_solution(path: Path, *, t, qpos, qvel, ctrl, timestep, act=None, model: str = "", **extra) -> Path:
    """Writes a trajectory in the ``solution.npz`` format above, checking its shapes."""
    t = np.asarray(t, dtype=float)
    qpos, qvel, ctrl = (np.asarray(a, dtype=float) for a in (qpos, qvel, ctrl))
    n = len(t)
    act = np.zeros((n, 0)) if act is None else np.asarray(act, dtype=float)
    timestep = np.broadcast_to(np.asarray(timestep, dtype=float), (max(n - 1, 0),)).copy()
    for name, arr, rows in (("qpos", qpos, n), ("qvel", qvel, n), ("act", act, n), ("ctrl", ctrl, n - 1)):
        if arr.ndim != 2 or arr.shape[0] != rows:
            raise ValueError(f"solution field {name!r} must have {rows} rows, got shape {arr.shape}")
    return write_npz(path, t=t, qpos=qpos, qvel=qvel, act=act, ctrl=ctrl, timestep=timestep,
                     model=np.array(model), **extra)


def read_solution(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
