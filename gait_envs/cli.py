"""``gait-reproduce STUDY [--out DIR] [--quick] [--video FILE] [study options]``."""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

from gait_envs.studies import STUDIES


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gait-reproduce", description="Reproduce a study of Celik's dissertation.")
    sub = parser.add_subparsers(dest="study", required=True, metavar="STUDY", help=", ".join(STUDIES))
    for name, module_name in STUDIES.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=(module.__doc__ or "").strip().splitlines()[0] if module.__doc__ else None)
        p.add_argument("--out", type=Path, default=Path("out") / name, help="output folder (default: out/STUDY)")
        p.add_argument("--quick", action="store_true", help="short variant (CI)")
        p.add_argument("--video", type=Path, default=None, help="write an MP4 of the result")
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    summary = args._run(args)
    print(json.dumps({k: v for k, v in summary.items() if not isinstance(v, (list, dict))}, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
