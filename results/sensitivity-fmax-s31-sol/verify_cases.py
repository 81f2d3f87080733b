"""Verify each case of a sensitivity output at half its RK4 step, as sensitivity_case does since c580551 (the sweep here ran on cfa410c, before it did):
    python results/sensitivity-fmax-s31-sol/verify_cases.py results/sensitivity-fmax-s31-sol"""
import sys
from functools import partial
from pathlib import Path
from gait_envs.io import read_json, read_solution
from gait_envs.optimizers import StageDriver
from gait_envs.studies import max_speed
from gait_envs.studies.sensitivity import Edit, apply_edit

out = Path(sys.argv[1])
for record in sorted(out.glob("cases/*.json")):
    rec = read_json(record)
    p = rec["params"]
    e = p["edit"]
    model = max_speed.sprint_model()
    apply_edit(model, Edit(e["parameter"], tuple(e["muscles"]), float(e["factor"])))
    sol = read_solution(out / "cases" / rec["name"] / "solution.npz")
    sol.pop("model", None)
    build = partial(max_speed._sprint_factory, model, step_length=float(p["step_length"]))
    driver = StageDriver(build, max_timestep=max_speed.MAX_TIMESTEP, threads=2,
                         projection_tolerance=max_speed.PROJECTION_TOLERANCE)
    v = driver.verify(sol, **max_speed.verify_steps(sol, None)).report
    print(rec["name"], {k: v[k] for k in ("initial_max_defect", "max_defect", "converged", "iterations")}, flush=True)
