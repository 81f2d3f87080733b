"""Solver checkpoints: the iterate (scaled), its multipliers and the iteration count,
written atomically so an interrupted solve can ``--resume`` from the last one."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gait_envs.io import write_npz

CHECKPOINT = "checkpoint.npz"
BEST = "best_iterate.npz"


@dataclass
class Checkpoint:
    w: np.ndarray  # scaled NLP variables
    lam_x: np.ndarray  # bound multipliers
    lam_g: np.ndarray  # constraint multipliers
    iteration: int  # iterations done so far (over all resumed runs)
    objective: float
    violation: float  # max constraint violation [physical units]

    def save(self, path: Path) -> Path:
        return write_npz(path, w=self.w, lam_x=self.lam_x, lam_g=self.lam_g, iteration=np.array(self.iteration),
                         objective=np.array(self.objective), violation=np.array(self.violation))

    @classmethod
    def load(cls, path: Path, *, n_var: int, n_con: int) -> "Checkpoint":
        """Reads a checkpoint; ValueError if it belongs to a problem of another size."""
        with np.load(path, allow_pickle=False) as z:
            cp = cls(w=z["w"], lam_x=z["lam_x"], lam_g=z["lam_g"], iteration=int(z["iteration"]),
                     objective=float(z["objective"]), violation=float(z["violation"]))
        if cp.w.shape != (n_var,) or cp.lam_g.shape != (n_con,):
            raise ValueError(f"checkpoint {path} has {cp.w.shape[0]} variables and {cp.lam_g.shape[0]} constraints; "
                             f"this problem has {n_var} and {n_con} (different nodes or constraints?)")
        return cp
