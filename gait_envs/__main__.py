"""``python -m gait_envs``: what the package provides (environments, studies, commands)."""
from __future__ import annotations

import sys
from importlib.metadata import PackageNotFoundError, entry_points

import gymnasium as gym

import gait_envs
from gait_envs.studies import STUDIES


def _commands() -> list[tuple[str, str]]:
    try:
        scripts = entry_points(group="console_scripts")
    except PackageNotFoundError:  # pragma: no cover - metadata missing in a bare source tree
        return []
    return sorted((e.name, e.value) for e in scripts if e.value.startswith("gait_envs."))


def describe() -> str:
    """The text ``python -m gait_envs`` prints."""
    lines = [f"gait_envs {gait_envs.__version__}: planar bipeds of Celik's dissertation in MuJoCo", "",
             "environments (gymnasium.make(id), after `import gait_envs`):"]
    for env_id, spec in sorted(gym.registry.items()):
        if str(spec.entry_point).startswith("gait_envs."):
            lines.append(f"  {env_id:<14} {spec.entry_point}, max_episode_steps={spec.max_episode_steps}")
    lines += ["", "studies (gait-reproduce STUDY --help):"]
    lines += [f"  {name:<14} {study.description}" for name, study in STUDIES.items()]
    lines += ["", "commands:"]
    lines += [f"  {name:<14} {value}" for name, value in _commands()] or ["  (none: the package is not installed)"]
    return "\n".join(lines)


def main() -> int:
    print(describe())
    return 0


if __name__ == "__main__":
    sys.exit(main())
