"""What the command-line tools share: one-line errors with exit code 2, help with the
defaults, argument types that reject bad values at parse time, and output-path checks
that run before any work starts."""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

from gait_envs import __version__

USAGE_ERROR = 2  # exit code of every bad argument or failed run, as argparse uses


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends "(default: ...)" to an option's help, except for flags and unset defaults."""

    def _get_help_string(self, action):
        if action.default is None or isinstance(action.default, bool) or action.nargs == 0:
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (``prog: error: ...``) and that has ``--version``."""

    def __init__(self, *args, version: bool = True, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        if version:
            self.add_argument("--version", action="version", version=f"%(prog)s {__version__}")

    def error(self, message):
        self.exit(USAGE_ERROR, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def fail(prog: str, error: BaseException | str) -> int:
    """Prints ``prog: error: ...`` on one line to stderr and returns the usage exit code."""
    text = " ".join(str(error).split()) or type(error).__name__
    print(f"{prog}: error: {text}", file=sys.stderr)
    return USAGE_ERROR


# --- argument types --------------------------------------------------------------------
def _number(kind, text: str, ok, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if not ok(value):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A number > 0 (``inf`` allowed: "no limit")."""
    return _number(float, text, lambda v: v > 0 and not math.isnan(v), "a positive number")


def non_negative_float(text: str) -> float:
    return _number(float, text, lambda v: math.isfinite(v) and v >= 0, "a finite number >= 0")


def positive_int(text: str) -> int:
    return _number(int, text, lambda v: v >= 1, "an integer >= 1")


def non_negative_int(text: str) -> int:
    return _number(int, text, lambda v: v >= 0, "an integer >= 0")


def _json(text: str, kind: type, opening: str, name: str, shape: str):
    """``text`` parsed as JSON of type ``kind`` (``name`` in messages, e.g. "object"; ``shape`` its
    form), inline when it starts with ``opening``, else from the file it names if there is one."""
    source = text
    if not text.lstrip().startswith(opening) and Path(text).is_file():
        source = Path(text).read_text()
    try:
        value = json.loads(source)
    except json.JSONDecodeError as err:
        where = "" if source is not text else " (and no such file)"
        raise argparse.ArgumentTypeError(f"must be a JSON {name} or a JSON file{where}: {err}") from None
    if not isinstance(value, kind):
        raise argparse.ArgumentTypeError(f"must be a JSON {name} {shape}, got {type(value).__name__}")
    return value


def json_object(text: str) -> dict:
    """A JSON object given inline (``'{"name": 1.0}'``) or as the path of a file holding one."""
    return _json(text, dict, "{", "object", "{name: value}")


def json_list(text: str) -> list:
    """A JSON list given inline (``'[{"name": "SOL_R"}]'``) or as the path of a file holding one."""
    return _json(text, list, "[", "list", "[...]")


# --- output paths ----------------------------------------------------------------------
def _existing_parent(path: Path) -> Path:
    path = Path(path).absolute()
    while not path.exists():
        path = path.parent
    return path


def check_writable_folder(path: Path, option: str = "--out") -> None:
    """``ValueError`` unless ``path`` is a folder (or can become one) in which files can be
    created.  Probes by creating and removing a temporary file; creates nothing else."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option} {path} exists and is not a folder")
    parent = _existing_parent(path)
    if not parent.is_dir():
        raise ValueError(f"{option} {path}: {parent} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as err:
        raise ValueError(f"{option} {path}: cannot write in {parent} ({err.strerror or err})") from None


def check_writable_file(path: Path, option: str) -> None:
    """``ValueError`` unless a file can be written at ``path`` (its folder may be new)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} {path} is a folder, not a file")
    check_writable_folder(path.parent, option=f"{option} folder")
