"""The sweep runner (optimizers/sweep.py) on minimum-time point-mass problems with closed-form
optima, t* = 2 sqrt(D m / F_max), each case a model edit; and the model edits themselves."""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest

from gait_envs.io import read_json
from gait_envs.models import SLIP_BIPED, apply_edits, load_model
from gait_envs.optimizers.examples import POINT_MASS
from gait_envs.optimizers.sweep import Case, case_path, run_sweep

TASK = "gait_envs.optimizers.examples:point_mass_min_time"


def mass_case(mass: float, force: float = 1.0, distance: float = 1.0) -> Case:
    edits = [{"element": "body", "name": "mass", "field": "mass", "value": mass},
             {"element": "actuator", "name": "F", "field": "ctrlrange", "index": 0, "value": -force},
             {"element": "actuator", "name": "F", "field": "ctrlrange", "index": 1, "value": force}]
    return Case(f"m{mass:g}_f{force:g}", {"edits": edits, "distance": distance, "n_nodes": 11})


CASES = [mass_case(1.0), mass_case(2.0, 3.0, 1.5), mass_case(0.5, 2.0)]


def table(records: list[dict]) -> list[tuple]:
    return [(r["name"], r["status"], r.get("result", {}).get("final_time")) for r in records]


def test_local_sweep_reaches_each_closed_form(tmp_path, capsys):
    records = run_sweep(TASK, CASES, tmp_path, workers=2)
    for record in records:
        assert record["status"] == "ok", record
        result = record["result"]
        assert result["converged"] and result["max_defect"] < 1e-9
        assert result["final_time"] == pytest.approx(result["closed_form"], rel=1e-6)
    assert [r["result"]["closed_form"] for r in records] == pytest.approx([2.0, 2.0, 1.0])
    err = capsys.readouterr().err
    assert "3/3" in err and "iterations" in err  # one bar across the cases, iterations per case


def test_ray_backend_gives_the_local_results(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    # Ray workers import from the driver's working directory first: outside the source tree
    # they get the installed package (with its compiled callbacks), as a user's would.
    monkeypatch.chdir(tmp_path)
    local = run_sweep(TASK, CASES, tmp_path / "local", workers=2, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = run_sweep(TASK, CASES, tmp_path / "ray", backend="ray", workers=2, progress=False)
    finally:
        ray.shutdown()
    assert table(remote) == table(local)  # bit for bit: the same deterministic solve per case


INTERRUPTED = f"""
import sys
from gait_envs.optimizers.sweep import Case, run_sweep
sys.path.insert(0, {os.path.dirname(__file__)!r})
from test_sweep import CASES, TASK
run_sweep(TASK, CASES, sys.argv[1], workers=1, resume=True, progress=False)
"""


def test_interrupted_sweep_resumes_to_the_same_table(tmp_path):
    """Kill a sweep after its first case is written; --resume skips it and finishes the rest."""
    folder = tmp_path / "interrupted"
    # run outside the source tree, whose uninstalled gait_envs would shadow the installed one
    proc = subprocess.Popen([sys.executable, "-c", INTERRUPTED, str(folder)], start_new_session=True,
                            cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    first = case_path(folder, CASES[0].name)
    deadline = time.monotonic() + 300
    while not first.is_file() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    _, err = proc.communicate()
    assert first.is_file(), err
    recorded = read_json(first)
    unfinished = [c for c in CASES if not case_path(folder, c.name).is_file()]
    assert unfinished  # it really was interrupted
    resumed = run_sweep(TASK, CASES, folder, resume=True, progress=False)
    assert read_json(first) == recorded  # skipped, not re-run
    fresh = run_sweep(TASK, CASES, tmp_path / "fresh", progress=False)
    assert table(resumed) == table(fresh)


ORPHANED = """
import os, time
from gait_envs.optimizers.sweep import worker_pool
with worker_pool(1) as pool:
    print(pool.submit(os.getpid).result(), flush=True)
    pool.submit(time.sleep, 120)
    time.sleep(120)
"""


def _running(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie, exited but not yet reaped, is not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads process states from /proc")
def test_workers_end_with_a_killed_parent(tmp_path):
    """A pool's parent killed alone (``kill PID``, not its process group) while a worker runs a
    2-minute task: the worker ends within seconds instead of running it, and the next queued one,
    into the sweep's folders."""
    proc = subprocess.Popen([sys.executable, "-c", ORPHANED], cwd=tmp_path, stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        worker = int(proc.stdout.readline())
        assert _running(worker)
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 30
        while _running(worker) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _running(worker)
    finally:
        if proc.poll() is None:
            proc.kill()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def test_failing_case_is_recorded_and_the_rest_run(tmp_path):
    bad = Case("no_such_body", {"edits": [{"element": "body", "name": "cart", "field": "mass", "value": 2.0}]})
    records = run_sweep(TASK, [CASES[0], bad, CASES[1]], tmp_path, progress=False)
    assert [r["status"] for r in records] == ["ok", "failed", "ok"]
    assert "ValueError" in records[1]["error"] and "'cart'" in records[1]["error"]
    again = run_sweep(TASK, [CASES[0], bad, CASES[1]], tmp_path, resume=True, progress=False)
    assert again == records  # resume skips failed cases too ...
    retried = run_sweep(TASK, [CASES[0], bad], tmp_path, resume=True, retry_failed=True, progress=False)
    assert retried[1]["status"] == "failed" and retried[1]["wall_time"] != records[1]["wall_time"]  # ... unless asked


def test_resume_refuses_a_case_made_with_other_params(tmp_path):
    run_sweep(TASK, [CASES[0]], tmp_path, progress=False)
    changed = Case(CASES[0].name, {**CASES[0].params, "distance": 2.0})
    with pytest.raises(ValueError, match="other folder"):
        run_sweep(TASK, [changed], tmp_path, resume=True, progress=False)
    with pytest.raises(ValueError, match="resume"):
        run_sweep(TASK, [CASES[0]], tmp_path, progress=False)


@pytest.mark.parametrize("kwargs, message", [
    ({"backend": "slurm"}, "slurm"),
    ({"workers": 0}, "workers"),
    ({"address": "ray://head:10001"}, "only for backend 'ray'"),
])
def test_bad_settings_fail_before_any_case(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message):
        run_sweep(TASK, CASES, tmp_path, **kwargs)
    assert not (tmp_path / "cases").exists()


def test_bad_cases_and_tasks_are_named(tmp_path):
    with pytest.raises(ValueError, match="repeat"):
        run_sweep(TASK, [CASES[0], CASES[0]], tmp_path)
    with pytest.raises(ValueError, match="no_module"):
        run_sweep("no_module:f", CASES, tmp_path)
    with pytest.raises(ValueError, match="names a file"):
        Case("a/b", {})


def test_edits_change_the_dynamics():
    """A mass edit halves the acceleration (the derived constants follow); a scale edit multiplies."""
    model = mujoco.MjModel.from_xml_string(POINT_MASS)
    apply_edits(model, [{"element": "body", "name": "mass", "field": "mass", "value": 2.0},
                        {"element": "actuator", "name": "F", "field": "gear", "index": 0, "scale": 3.0}])
    data = mujoco.MjData(model)
    data.ctrl[:] = 1.0
    mujoco.mj_forward(model, data)
    assert data.qacc[0] == pytest.approx(1.5)


def test_a_bad_edit_changes_nothing():
    model = load_model(SLIP_BIPED)
    before = model.body_mass.copy()
    good = {"element": "body", "name": "trunk", "field": "mass", "scale": 2.0}
    for bad, message in [({"element": "body", "name": "trunk", "field": "mass", "index": 5, "scale": 2.0}, "index 5"),
                         ({"element": "muscle", "name": "SOL", "field": "mass", "value": 1.0}, "element"),
                         ({"element": "body", "name": "trunk", "field": "massive", "value": 1.0}, "massive"),
                         ({"element": "body", "name": "trunk", "field": "mass", "value": 1.0, "scale": 2.0}, "one of"),
                         ({"element": "body", "name": "trunk", "field": "mass", "value": float("nan")}, "nan"),
                         ({"element": "body", "name": "trunk", "field": "mass", "valeu": 1.0}, "valeu")]:
        with pytest.raises(ValueError, match=message):
            apply_edits(model, [good, bad])
        np.testing.assert_array_equal(model.body_mass, before)
