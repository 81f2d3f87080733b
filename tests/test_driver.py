"""The staged driver (``optimizers.driver``) and the solution read-outs on a point mass with a
known minimum time, independent of the sprint study."""
from __future__ import annotations

import time
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from test_optimizer import FORCE, MASS, POINT_MASS, line_guess

from gait_envs.optimizers import (FinalTime, ShootingProblem, SolverOptions, StageDriver, StageSettings,
                                  solution_arrays, solution_substeps, substeps_for)
from gait_envs.optimizers.checkpoint import finished_stages
from gait_envs.optimizers.diagnostics import active_bounds, active_node_constraints, replay_defects

DISTANCE = 1.5  # m
OPTIMUM = 2.0 * np.sqrt(DISTANCE * MASS / FORCE)  # s: bang-bang, rest to rest
MAX_TIMESTEP = 0.01  # s, the MJCF's
N_NODES = 21


def point_mass_driver() -> StageDriver:
    """Rest to rest past a finish line at ``DISTANCE`` in minimum time, t_f <= ``final_time_max``
    (a sprint in miniature: the finish is an inequality node constraint)."""
    model = mujoco.MjModel.from_xml_string(POINT_MASS)

    def build(*, n_nodes: int, substeps: int, final_time_max: float) -> ShootingProblem:
        p = ShootingProblem(model, n_nodes=n_nodes, substeps=substeps, final_time_bounds=(0.1, final_time_max))
        p.bound_state("qpos.x", -1.0, 3.0)
        p.bound_state("qvel.x", -5.0, 5.0)
        p.fix_state("qpos.x", 0.0, nodes=0)
        p.fix_state("qvel.x", 0.0, nodes=[0, -1])
        p.add_node_constraint("finish", lambda s: s[0], node=-1, lower=DISTANCE, upper=np.inf)
        p.add_objective(FinalTime())
        return p

    return StageDriver(build, max_timestep=MAX_TIMESTEP, projection_tolerance=1e-9)


def settings(max_iterations: int = 80, stage_iterations: int = 10) -> StageSettings:
    options = SolverOptions(max_iterations=max_iterations, tolerance=1e-10, constraint_tolerance=1e-10,
                            progress=False, checkpoint_every=0)
    return StageSettings(options=options, stage_iterations=stage_iterations)


def guess(final_time: float = 3.0):
    driver = point_mass_driver()
    return line_guess(driver.build(n_nodes=N_NODES, substeps=1, final_time_max=final_time), DISTANCE, final_time)


def test_stages_shrink_final_time_to_the_optimum(tmp_path):
    """Ten-iteration stages from a 3 s guess: each starts at the last one's feasible t_f with the
    fewest substeps for dt <= 10 ms there and ends feasible; t_f falls to t* = 2 s, where no
    stage gains (its IPOPT end is below t* and does not project) and, halved down to 2
    iterations, the solve stops."""
    solved = point_mass_driver().solve(guess(), settings(), out=tmp_path)
    stages = solved.stages
    tf = solved.shooting.unscale(solved.w)[0]
    assert tf == pytest.approx(OPTIMUM, rel=1e-8) and stages[-1]["final_time"] == tf
    assert np.max(np.abs(solved.shooting.defects(solved.w))) <= 1e-9
    assert stages[0]["start_final_time"] == pytest.approx(3.0) and stages[0]["projected"]
    for before, after in zip(stages, stages[1:]):
        assert after["start_final_time"] == before["final_time"] <= before["start_final_time"]
        assert after["iterations"] == (10 if before["projected"] else max(2, before["iterations"] // 2))
    for st in stages:
        assert st["max_defect"] <= 1e-9
        assert st["substeps"] == substeps_for(st["start_final_time"], N_NODES, MAX_TIMESTEP)
        assert st["projected"] == (st["final_time"] < (1 - 1e-3) * st["start_final_time"])
    assert (stages[0]["substeps"], stages[-1]["substeps"]) == (15, 10)  # dt <= 10 ms at 3 s, then at 2 s
    assert not stages[-1]["projected"] and stages[-1]["iterations"] == 2 and not solved.converged
    assert finished_stages(tmp_path) == list(range(len(stages)))
    solved.shooting.close()


def test_one_stage_ends_when_ipopt_converges(tmp_path):
    """``stage_iterations=0``: IPOPT (limited-memory: block-BFGS cycles here at 1e-9 of t*) gets
    the whole budget, converges to t*, and its end projects: one stage."""
    one = settings(stage_iterations=0)
    one = replace(one, options=replace(one.options, hessian="limited-memory"))
    solved = point_mass_driver().solve(guess(), one, out=tmp_path)
    (stage,) = solved.stages
    assert solved.converged and stage["ipopt_converged"] and stage["method"] == "ipopt"
    assert stage["final_time"] == pytest.approx(OPTIMUM, rel=1e-8) and stage["max_defect"] <= 1e-9
    solved.shooting.close()


def test_resume_continues_as_if_never_stopped(tmp_path):
    """A solve stopped by its iteration budget after stage 0 and resumed from ``stage0/end.npz``
    ends where an uninterrupted solve does; with the budget spent, resume re-solves nothing."""
    driver = point_mass_driver()
    whole = driver.solve(guess(), settings(), out=tmp_path / "whole")
    first = driver.solve(guess(), settings(max_iterations=10), out=tmp_path / "parts")
    assert len(first.stages) == 1 and first.result.iterations == 10
    resumed = driver.solve(guess(), settings(), out=tmp_path / "parts", resume=True)
    assert resumed.resumed_stages == 1 and len(resumed.stages) == len(whole.stages) > 2
    np.testing.assert_allclose(resumed.w, whole.w, rtol=0, atol=1e-12)
    untimed = [{k: v for k, v in st.items() if "wall_time" not in k} for st in resumed.stages]
    assert untimed == [{k: v for k, v in st.items() if "wall_time" not in k} for st in whole.stages]
    done = sum(st["iterations"] for st in whole.stages)
    again = driver.solve(guess(), settings(max_iterations=done), out=tmp_path / "parts", resume=True)
    assert again.result is None and again.stages == resumed.stages
    np.testing.assert_allclose(again.w, whole.w, rtol=0, atol=1e-12)
    for s in (whole, first, resumed, again):
        s.shooting.close()


def test_start_is_retried_slower_when_it_cannot_project():
    """At 1.8 s < t* no control within 3 N reaches the line; run 1.2 times slower (2.16 s) it
    projects.  Without the slow-down, RuntimeError."""
    driver = point_mass_driver()
    fast = guess(1.8)
    with pytest.raises(RuntimeError, match="does not project"):
        driver.start(fast)
    start = driver.start(fast, slow_down=(1.0, 1.2))
    assert start.projection.converged and start.projection.max_defect <= 1e-9
    assert start.shooting.unscale(start.projection.w)[0] == pytest.approx(1.2 * 1.8)
    assert start.substeps == substeps_for(2.16, N_NODES, MAX_TIMESTEP)
    start.shooting.close()


def test_verification_and_read_outs_of_the_optimum(tmp_path):
    """The optimum verifies at half the step (RK4 is exact for constant force), replays with
    plain mj_step, and its active limits are the bang-bang force and the finish line."""
    driver = point_mass_driver()
    solved = driver.solve(guess(), settings(), out=tmp_path)
    sol = solution_arrays(solved.shooting, solved.w)
    check = driver.verify(sol, max_timestep=MAX_TIMESTEP / 2)
    assert check.report["converged"] and check.report["substeps"] == 2 * solved.stages[-1]["substeps"]
    assert check.report["initial_max_defect"] < 1e-9 and check.report["timestep"] <= MAX_TIMESTEP / 2
    assert check.solution["t"][-1] == pytest.approx(OPTIMUM, rel=1e-6)
    counts = 2 * solution_substeps(sol)  # the same refinement, given per interval
    counts[0] += 1
    per_interval = driver.verify(sol, substeps=counts)
    assert per_interval.report["converged"] and per_interval.report["substeps"].tolist() == counts.tolist()
    np.testing.assert_allclose(per_interval.solution["timestep"], np.diff(sol["t"]) / counts)
    with pytest.raises(ValueError, match="exactly one"):
        driver.verify(sol, max_timestep=MAX_TIMESTEP, substeps=counts)
    assert np.max(replay_defects(driver.build(n_nodes=2, substeps=1, final_time_max=1.0).model, sol)) < 1e-9
    half = (N_NODES - 1) // 2  # t_f is at its bound too: the last stage started at t*
    assert active_bounds(solved.shooting, solved.w) == {"control F lower": half, "control F upper": half,
                                                        "t_f upper": 1}
    assert active_node_constraints(solved.shooting.problem, np.hstack([sol["qpos"], sol["qvel"]])) == [
        "finish[0] lower"]
    solved.shooting.close()


def test_a_verification_newton_cannot_finish_goes_on_by_levenberg_marquardt(tmp_path, monkeypatch):
    """Where the verification's Newton projection stalls (as at walking's activation (1,0,0) end:
    1.6e-7 against 1e-7), Levenberg-Marquardt goes on from Newton's best point and reaches the
    finer step's constraints; the report says so and how far the node states moved, which is
    about the size of the bump (node 10's speed off by 1e-3 m/s) and zero where Newton finishes."""
    import gait_envs.optimizers.driver as driver_module
    from gait_envs.optimizers.feasibility import Projection

    driver = point_mass_driver()
    solved = driver.solve(guess(), settings(), out=tmp_path)
    sol = solution_arrays(solved.shooting, solved.w)
    solved.shooting.close()
    plain = driver.verify(sol, max_timestep=MAX_TIMESTEP / 2).report
    assert plain["converged"] and not plain["restored"] and plain["max_state_change"] < 1e-9
    sol["qvel"][10] += 1e-3
    stalls = []

    def newton_stalls(shooting_, w, **kwargs):
        stalls.append(1)
        return Projection(w, float(np.max(np.abs(shooting_.defects(w)))), 0.0, 2, False)

    monkeypatch.setattr(driver_module, "project", newton_stalls)
    check = driver.verify(sol, max_timestep=MAX_TIMESTEP / 2)
    report = check.report
    assert stalls == [1] and report["restored"] and report["converged"] and report["max_defect"] <= 1e-9
    assert report["initial_max_defect"] > 1e-5 and 1e-5 < report["max_state_change"] <= 2e-3
    assert report["iterations"] >= 3  # Newton's 2, then at least one Levenberg-Marquardt step
    assert np.max(replay_defects(driver.build(n_nodes=2, substeps=1, final_time_max=1.0).model, check.solution)) < 1e-8
    monkeypatch.setattr(driver_module, "restore_then_project",
                        lambda shooting_, w, **kwargs: Projection(w, 1e-4, 0.0, 5, False))
    failed = driver.verify(sol, max_timestep=MAX_TIMESTEP / 2)
    assert failed.solution is None and failed.report["restored"] and not failed.report["converged"]


def test_a_last_iterate_newton_cannot_project_is_restored_before_the_candidates(monkeypatch):
    """When Newton's projection fails from IPOPT's last iterate (as on the walking problem, whose
    iterates stay 1e-2 off the constraints), ``restoration_iterations`` restore that iterate by
    Levenberg-Marquardt, before any candidate is tried; without them the candidate is the end."""
    import gait_envs.optimizers.driver as driver_module
    from gait_envs.optimizers import SolveResult, project_result
    from gait_envs.optimizers.feasibility import Projection

    driver = point_mass_driver()
    shooting = driver.transcribe(n_nodes=N_NODES, substeps=1, final_time_max=3.0)
    last = shooting.check_guess(guess())
    bumped = shooting.unscale(last)
    bumped[1 + shooting.nx:1 + 2 * shooting.nx] += 0.2  # node 1 off: defects of 0.2 m
    last = shooting.scale(bumped)
    candidate = shooting.check_guess(guess(2.9))
    tried = []

    def newton_fails(shooting_, w, **kwargs):
        tried.append(w.copy())
        return Projection(w, 1.0, 0.0, 0, False) if len(tried) == 1 else Projection(w, 0.0, 0.0, 0, True)

    monkeypatch.setattr(driver_module, "project", newton_fails)
    Candidate = type("Candidate", (), {})
    c = Candidate()
    c.w = candidate
    result = SolveResult(w=last, status="", success=False, iterations=1, objective=0.0, max_defect=0.2,
                         max_violation=0.2, wall_time=0.0, history=[], last_w=last, candidates=[c])
    restored = project_result(shooting, result, tolerance=1e-9, restoration_iterations=20)
    assert restored.converged and restored.max_defect <= 1e-9 and len(tried) == 1
    assert shooting.unscale(restored.w)[0] == pytest.approx(3.0)  # the last iterate's t_f, not the candidate's
    tried.clear()
    plain = project_result(shooting, result, tolerance=1e-9)
    assert len(tried) == 2 and np.array_equal(plain.w, candidate)
    # With a deadline the candidate's Newton projection comes first, then the last iterate's restoration,
    # which is the end if it converges in time; else the candidate is.
    tried.clear()
    ahead = time.perf_counter() + 600.0
    late = project_result(shooting, result, tolerance=1e-9, restoration_iterations=20, deadline=ahead)
    assert len(tried) == 2 and late.converged and shooting.unscale(late.w)[0] == pytest.approx(3.0)
    tried.clear()
    monkeypatch.setattr(driver_module, "restore_then_project",
                        lambda shooting_, w, **kwargs: Projection(w, 1e-3, 0.0, 5, False))  # creeps past the deadline
    kept = project_result(shooting, result, tolerance=1e-9, restoration_iterations=20, deadline=ahead)
    assert len(tried) == 2 and np.array_equal(kept.w, candidate)
    shooting.close()


def test_the_last_iterate_is_restored_from_its_newton_projections_best_point(monkeypatch):
    """Where Newton's projection of IPOPT's last iterate fails, the restoration starts from
    Newton's best point, not the iterate again (a metabolic round's Newton reached 8.9e-7 from
    9.5e-3, and its restoration would have redone that).  Under a deadline each Newton projection
    also stops on a poor contraction, and a candidate equal to one tried is not tried again."""
    import gait_envs.optimizers.driver as driver_module
    from gait_envs.optimizers import SolveResult, project_result
    from gait_envs.optimizers.feasibility import Projection

    driver = point_mass_driver()
    shooting = driver.transcribe(n_nodes=N_NODES, substeps=1, final_time_max=3.0)
    feasible = shooting.unscale(shooting.check_guess(guess()))
    off, halfway = feasible.copy(), feasible.copy()
    off[1 + shooting.nx:1 + 2 * shooting.nx] += 0.2
    halfway[1 + shooting.nx:1 + 2 * shooting.nx] += 0.1
    last, halfway = shooting.scale(off), shooting.scale(halfway)
    newton_calls, restored_from = [], []

    def newton_stalls(shooting_, w, **kwargs):
        newton_calls.append((w.copy(), kwargs))
        return Projection(halfway if np.array_equal(w, last) else w, 0.1, 0.0, 3, False)

    def restoration(shooting_, w, **kwargs):
        restored_from.append(w.copy())
        return Projection(w, 0.0, 0.0, 1, True)

    monkeypatch.setattr(driver_module, "project", newton_stalls)
    monkeypatch.setattr(driver_module, "restore_then_project", restoration)
    Candidate = type("Candidate", (), {})
    same, other = Candidate(), Candidate()
    same.w, other.w = last.copy(), shooting.check_guess(guess(2.9))
    result = SolveResult(w=last, status="", success=False, iterations=1, objective=0.0, max_defect=0.2,
                         max_violation=0.2, wall_time=0.0, history=[], last_w=last, candidates=[same, other])
    end = project_result(shooting, result, tolerance=1e-9, restoration_iterations=20,
                         deadline=time.perf_counter() + 600.0)
    assert end.converged and len(newton_calls) == 2  # the last iterate and the other candidate, not its copy
    assert np.array_equal(newton_calls[1][0], other.w)
    assert all(kw["contraction"] == driver_module.DEADLINE_CONTRACTION
               and kw["min_iterations"] == driver_module.DEADLINE_MIN_NEWTON for _, kw in newton_calls)
    assert len(restored_from) == 1 and np.array_equal(restored_from[0], halfway)
    newton_calls.clear(), restored_from.clear()
    end = project_result(shooting, result, tolerance=1e-9, restoration_iterations=20)
    assert end.converged and len(newton_calls) == 1 and "contraction" not in newton_calls[0][1]
    assert np.array_equal(restored_from[0], halfway)
    shooting.close()


def test_a_passed_deadline_stops_the_projection_and_the_candidates():
    """After its ``deadline`` no Newton or Levenberg-Marquardt iteration starts and no further
    candidate is tried: a bumped iterate (node 1 moved) that both reach the constraints from comes
    back unprojected, so the time after IPOPT is bounded; a deadline still ahead changes nothing."""
    from gait_envs.optimizers import SolveResult, project_result
    from gait_envs.optimizers.feasibility import project, restore

    driver = point_mass_driver()
    shooting = driver.transcribe(n_nodes=N_NODES, substeps=1, final_time_max=3.0)
    bumped = shooting.unscale(shooting.check_guess(guess()))
    bumped[1 + shooting.nx:1 + 2 * shooting.nx] += 0.2
    last = shooting.scale(bumped)
    gone, ahead = time.perf_counter() - 1.0, time.perf_counter() + 600.0
    for method in (project, restore):
        stopped = method(shooting, last, tolerance=1e-9, verbose=False, deadline=gone)
        assert not stopped.converged and stopped.iterations == 0
        assert stopped.max_defect == pytest.approx(np.max(np.abs(shooting.defects(last)))) and stopped.max_defect > 0.1
        assert np.array_equal(stopped.w, last)
        assert method(shooting, last, tolerance=1e-9, verbose=False, deadline=ahead).converged
    Candidate = type("Candidate", (), {})
    c = Candidate()
    c.w = shooting.check_guess(guess(2.9))  # feasible: projects at once if it is tried
    result = SolveResult(w=last, status="", success=False, iterations=1, objective=0.0, max_defect=0.2,
                         max_violation=0.2, wall_time=0.0, history=[], last_w=last, candidates=[c])
    assert project_result(shooting, result, tolerance=1e-9, restoration_iterations=20, deadline=gone) is None
    assert project_result(shooting, result, tolerance=1e-9, restoration_iterations=20, deadline=ahead).converged
    shooting.close()


def test_where_newton_stalls_after_the_restoration_levenberg_marquardt_finishes(monkeypatch):
    """``restore_then_project``: a restoration cut short (here it stops at once), then a Newton
    projection that stalls (as from a walking round's re-seat at 2.5e-7, activations on their
    floor), is finished by at most min(``FINISH_ITERATIONS``, ``iterations``) more
    Levenberg-Marquardt iterations from the better end; without them (none asked, or past the
    deadline) the better unfinished end comes back."""
    from gait_envs.optimizers import feasibility

    driver = point_mass_driver()
    shooting = driver.transcribe(n_nodes=N_NODES, substeps=1, final_time_max=3.0)
    bumped = shooting.unscale(shooting.check_guess(guess()))
    bumped[1 + shooting.nx:1 + 2 * shooting.nx] += 0.2  # node 1 off
    last = shooting.scale(bumped)
    bump = float(np.max(np.abs(shooting.defects(last))))
    calls, real_restore = [], feasibility.restore

    def stalls(shooting_, w, **kwargs):
        calls.append("newton")
        return feasibility.Projection(w, float(np.max(np.abs(shooting_.defects(w)))), 0.0, 3, False)

    def cut_short_first(shooting_, w, **kwargs):
        calls.append(f"restore {kwargs['max_iterations']}")
        if len(calls) == 1:
            return feasibility.Projection(w, float(np.max(np.abs(shooting_.defects(w)))), 0.0, 0, False)
        return real_restore(shooting_, w, **kwargs)

    monkeypatch.setattr(feasibility, "project", stalls)
    monkeypatch.setattr(feasibility, "restore", cut_short_first)
    finished = feasibility.restore_then_project(shooting, last, tolerance=1e-9, iterations=8, verbose=False)
    assert calls == ["restore 8", "newton", f"restore {feasibility.FINISH_ITERATIONS}"]
    assert finished.converged and finished.max_defect <= 1e-9
    assert 3 < finished.iterations <= 3 + feasibility.FINISH_ITERATIONS
    calls.clear()
    fewer = feasibility.restore_then_project(shooting, last, tolerance=1e-9, iterations=2, verbose=False)
    assert calls == ["restore 2", "newton", "restore 2"] and fewer.iterations == 3 + 2
    assert not fewer.converged and fewer.worst < 1e-5 * bump  # two steps, not five
    calls.clear()
    monkeypatch.setattr(feasibility, "restore", real_restore)
    none = feasibility.restore_then_project(shooting, last, tolerance=1e-9, iterations=0, verbose=False)
    assert calls == ["newton"] and not none.converged and none.max_defect == pytest.approx(bump) and bump > 0.1
    assert np.array_equal(none.w, last)
    calls.clear()
    gone = time.perf_counter() - 1.0
    late = feasibility.restore_then_project(shooting, last, tolerance=1e-9, iterations=5, verbose=False, deadline=gone)
    assert calls == ["newton"] and not late.converged and late.iterations == 3 and np.array_equal(late.w, last)
    shooting.close()
