"""Solver checkpoints: the iterate (scaled), its multipliers and the iteration count,
written atomically so an interrupted solve can ``--resume`` from the last one; and the
ends of a staged solve (``optimizers.driver``): ``stageK/end.npz`` (the stage's feasible
result) and ``stageK/stage.json`` (its log entry), from which the next stage resumes."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gait_envs.io import read_json, write_json, write_npz
from gait_envs.optimizers.shooting import Guess

CHECKPOINT = "checkpoint.npz"
BEST = "best_iterate.npz"
STAGE_END = "end.npz"
STAGE_LOG = "stage.json"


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


def stage_dir(out: Path, k: int) -> Path:
    """Folder of stage ``k`` of a staged solve into ``out``."""
    return Path(out) / f"stage{k}"


def finished_stages(out: Path) -> list[int]:
    """Numbers of the stages in ``out`` that wrote their feasible result (``stageK/end.npz``)."""
    return sorted(int(p.name[5:]) for p in Path(out).glob("stage*") if (p / STAGE_END).is_file())


def save_stage(folder: Path, end: Guess, info: dict) -> None:
    """Writes a finished stage: its feasible result and its log entry."""
    write_npz(folder / STAGE_END, final_time=end.final_time, states=end.states, controls=end.controls)
    write_json(folder / STAGE_LOG, info)


def load_stages(out: Path) -> tuple[list[dict], Guess | None]:
    """Log entries of the finished stages in ``out`` and the last one's result (None: none finished)."""
    finished = finished_stages(out)
    if not finished:
        return [], None
    stages = [read_json(stage_dir(out, k) / STAGE_LOG) for k in finished]
    with np.load(stage_dir(out, finished[-1]) / STAGE_END) as z:
        return stages, Guess(float(z["final_time"]), z["states"], z["controls"])
