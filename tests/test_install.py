"""The project builds as a wheel that works outside the source tree.

Builds a wheel from a copy of the source (so that the build cannot disturb the
working tree's build/), installs it into a private target directory and, from an
unrelated working directory, imports gait_envs from there, finds the MJCF through
importlib.resources, loads the native callbacks and steps Sprint20m-v0.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]  # the project root: pyproject.toml lives here

CHECK = textwrap.dedent("""
    import json, sys
    from importlib.resources import files
    from pathlib import Path
    import gymnasium as gym
    import numpy as np
    import gait_envs
    import gait_envs.optimizers
    from gait_envs.models import SLIP_BIPED, load_model
    target = Path(sys.argv[1]).resolve()
    package = Path(gait_envs.__file__).resolve()
    assert target in package.parents, f"gait_envs imported from {package}, not from {target}"
    mjcf = files("gait_envs.assets") / SLIP_BIPED
    assert mjcf.is_file() and target in Path(str(mjcf)).resolve().parents, str(mjcf)
    assert "slip_biped" in mjcf.read_text()
    model = load_model(SLIP_BIPED)
    env = gym.make("Sprint20m-v0")
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
    print(json.dumps({"package": str(package), "nu": model.nu, "vertical_grf_bw": float(obs[16] + obs[18]),
                      "time": info["time"]}))
""")


def _ignore(directory: str, names: list[str]) -> set[str]:
    skip = {".git", "build", "dist", "runs", "out", "__pycache__", ".pytest_cache", ".venv", ".venv-ci", ".venv-test"}
    return {n for n in names if n in skip or n.endswith((".egg-info", ".so", ".pyc"))}


def run(command: list[str], **kwargs) -> subprocess.CompletedProcess:
    """Runs a command; on failure, fails the test with its stderr."""
    proc = subprocess.run(command, capture_output=True, text=True, timeout=300, **kwargs)
    if proc.returncode != 0:
        pytest.fail(f"{' '.join(command[:6])} ... exited {proc.returncode}:\n{proc.stderr[-4000:]}")
    return proc


def test_wheel_installs_and_runs_outside_the_tree(tmp_path):
    source = tmp_path / "src"
    shutil.copytree(ROOT, source, ignore=_ignore)
    wheels, target, elsewhere = tmp_path / "wheels", tmp_path / "target", tmp_path / "elsewhere"
    elsewhere.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    run(pip + ["wheel", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(source)], cwd=tmp_path)
    (wheel,) = wheels.glob("gait_envs-*.whl")
    run(pip + ["install", "--no-deps", "--target", str(target), str(wheel)], cwd=tmp_path)
    assert list(target.glob("gait_envs/_gait_native*.so")), "the wheel lacks the compiled callbacks"
    assert (target / "gait_envs" / "assets" / "slip_biped.xml").is_file()
    assert (target / "gait_envs" / "py.typed").is_file()
    # agents and optimizers live under gait_envs, not as clashing top-level packages
    assert (target / "gait_envs" / "agents" / "train.py").is_file()
    assert (target / "gait_envs" / "optimizers" / "shooting.py").is_file()
    assert not (target / "agents").exists() and not (target / "optimizers").exists()
    assert list(target.glob("gait_envs-*.dist-info/licenses/LICENSE"))

    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(target)
    proc = run([sys.executable, "-c", CHECK, str(target)], cwd=elsewhere, env=env)
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["nu"] == 4
    assert result["time"] == pytest.approx(0.5)
    # half a second after release from rest the stance is still settling, but the feet carry weight
    assert 0.5 < result["vertical_grf_bw"] < 2.0
