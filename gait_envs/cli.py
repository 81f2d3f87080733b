"""``gait-reproduce STUDY [--out DIR] [--quick] [--video FILE] [study options]``, and the
entry points of ``gait-train``/``gait-eval``/``gait-compare``.

Bad arguments and unwritable outputs are reported on one line with exit code 2 before
any work starts; a run that fails anyway removes what it had written (a study with
``--resume`` keeps it, to be resumed).  Only the chosen study is imported.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import shutil
import sys
from pathlib import Path

from gait_envs.commandline import (Parser, check_writable_file, check_writable_folder, fail,
                                   non_negative_float, non_negative_int, positive_float, positive_int)
from gait_envs.studies import STUDIES

PROG = "gait-reproduce"
# Study options checked at parse time by name, for studies whose own types are plain numbers.
OPTION_TYPES = {
    "distance": positive_float, "duration": positive_float, "bounds_scale": positive_float,
    "nodes_per_second": positive_float, "max_wall_time": positive_float, "verify_timestep": non_negative_float,
    "noise": non_negative_float, "max_iterations": positive_int, "stage_iterations": non_negative_int,
    "multistart": non_negative_int, "multistart_iterations": positive_int, "threads": positive_int,
}
RL_MODULES = ("stable_baselines3", "torch", "tqdm", "rich")


def _chosen_study(argv: list[str]) -> str | None:
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(study: str | None = None) -> argparse.ArgumentParser:
    """The parser; only ``study``'s module (if any) is imported to add its options."""
    parser = Parser(prog=PROG, description="Reproduce a study of Celik's dissertation.")
    sub = parser.add_subparsers(dest="study", required=True, metavar="STUDY", help="the study to run:")
    for name, entry in STUDIES.items():
        p = sub.add_parser(name, help=entry.description, description=entry.description,
                           formatter_class=parser.formatter_class, version=False)
        p.add_argument("--out", type=Path, default=Path("out") / name, help="output folder")
        p.add_argument("--quick", action="store_true", help="short variant (what CI runs)")
        p.add_argument("--video", type=Path, default=None, help="also write an MP4 of the result here")
        if name != study:
            continue
        module = importlib.import_module(entry.module)
        module.add_arguments(p)
        for action in p._actions:  # argparse exposes no public list of a parser's options
            if action.dest in OPTION_TYPES and action.type in (float, int):
                action.type = OPTION_TYPES[action.dest]
        p.set_defaults(_run=module.run)
    return parser


def check_outputs(args: argparse.Namespace) -> None:
    """``ValueError`` unless ``--out`` (and ``--video``) can be written; creates nothing."""
    check_writable_folder(args.out, "--out")
    if args.video is not None:
        check_writable_file(args.video, "--video")


def _remove_new(path: Path, before: set[str] | None) -> None:
    """Removes ``path`` if it did not exist (``before`` None), else its entries not in ``before``."""
    if before is None:
        targets = [path] if path.exists() or path.is_symlink() else []
    else:
        targets = [p for p in path.iterdir() if p.name not in before] if path.is_dir() else []
    for p in targets:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)


def _listing(path: Path) -> set[str] | None:
    return set(os.listdir(path)) if path.is_dir() else None


def run_study(args: argparse.Namespace) -> dict:
    """Runs the study; on an error removes what it wrote (unless it can ``--resume``) and re-raises."""
    out, video = Path(args.out), args.video
    before, video_existed = _listing(out), video is not None and Path(video).exists()
    try:
        return args._run(args)
    except Exception:
        if not hasattr(args, "resume"):
            _remove_new(out, before)
            if video is not None and not video_existed:
                Path(video).unlink(missing_ok=True)
        raise


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_chosen_study(argv)).parse_args(argv)
    try:
        check_outputs(args)
        summary = run_study(args)
    except (ValueError, RuntimeError, OSError) as err:
        kept = " (partial results kept for --resume)" if hasattr(args, "resume") and Path(args.out).is_dir() else ""
        return fail(f"{PROG} {args.study}", f"{err}{kept}")
    print(json.dumps({k: v for k, v in summary.items() if not isinstance(v, (list, dict))}, indent=2, default=str))
    return 0


# --- RL commands: the rl extra is optional --------------------------------------------
def _rl_main(prog: str, module: str, argv: list[str] | None) -> int:
    try:
        entry = importlib.import_module(module).main
    except ModuleNotFoundError as err:
        if err.name and err.name.split(".")[0] in RL_MODULES:
            return fail(prog, f"needs the rl extra (missing module {err.name!r}): pip install 'gait_envs[rl]'")
        raise
    return entry(argv)


def train_main(argv: list[str] | None = None) -> int:
    """``gait-train``."""
    return _rl_main("gait-train", "gait_envs.agents.train", argv)


def eval_main(argv: list[str] | None = None) -> int:
    """``gait-eval``."""
    return _rl_main("gait-eval", "gait_envs.agents.evaluate", argv)


def compare_main(argv: list[str] | None = None) -> int:
    """``gait-compare``."""
    return _rl_main("gait-compare", "gait_envs.agents.compare", argv)


if __name__ == "__main__":
    sys.exit(main())
