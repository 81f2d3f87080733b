"""The sensitivity studies' model edits (thesis §5.2.7, Ch. 6) against the Hill model's and
Table B-2's own relations, and their case lists."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from gait_envs.models import load_model
from gait_envs.models.musculo import MUSCLES, MUSCULO_BIPED, MusculoBiped, standing_state
from gait_envs.studies import sensitivity
from gait_envs.studies.sensitivity import Edit, apply_edit

FACTOR = 1.3


def state(model, ankle=0.1):
    """A loaded standing posture (muscles at 0.3, ankle dorsiflexed) evaluated once."""
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.act[:] = standing_state(model, 0.3)
    data.qpos[model.joint("ankle_R").qposadr[0]] = ankle
    mujoco.mj_forward(model, data)
    return MusculoBiped(model, data)


def same_state(model, like: MusculoBiped) -> MusculoBiped:
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.act[:] = like.data.qpos, like.data.qvel, like.data.act
    mujoco.mj_forward(model, data)
    return MusculoBiped(model, data)


def edited(parameter, muscles=sensitivity.PLANTARFLEXORS, factor=FACTOR):
    model = load_model(MUSCULO_BIPED)
    apply_edit(model, Edit(parameter, tuple(muscles), factor))
    return model


def test_fmax_and_tendon_stiffness_scale_the_tendon_force_at_a_state():
    """F_SEE = F_max (eps / eps_ref)^2: both edits scale it by the factor at the same strain,
    only the F_max edit changes the CE's capacity; the other muscles are untouched."""
    nominal = state(load_model(MUSCULO_BIPED))
    for parameter in ("f_max", "tendon_stiffness"):
        model = edited(parameter)
        after = same_state(model, nominal)
        for muscle in ("SOL_R", "GAS_L"):
            assert after.muscle_force(muscle) == pytest.approx(FACTOR * nominal.muscle_force(muscle), rel=1e-9)
        assert after.muscle_force("TA_R") == pytest.approx(nominal.muscle_force("TA_R"), rel=1e-12)
        f_max = after.max_isometric_force("SOL_R") / nominal.max_isometric_force("SOL_R")
        assert f_max == pytest.approx(FACTOR if parameter == "f_max" else 1.0)


def test_optimal_fibre_length_moves_the_anchor_of_table_b2():
    """l_MT = l_opt + l_slack + dl(phi): the edit lengthens l_MT by (factor - 1) l_opt at every angle."""
    model = edited("l_opt")
    for ankle in (-0.3, 0.0, 0.2):
        nominal = state(load_model(MUSCULO_BIPED), ankle)
        after = same_state(model, nominal)
        for muscle in ("SOL_R", "GAS_R"):
            shift = (FACTOR - 1.0) * nominal.optimal_fiber_length(muscle)
            assert after.musculotendon_length(muscle) - nominal.musculotendon_length(muscle) == pytest.approx(shift,
                                                                                                             abs=1e-12)
            assert after.optimal_fiber_length(muscle) == pytest.approx(FACTOR * nominal.optimal_fiber_length(muscle))


def ankle_arm(model, muscle, ankle, h=1e-6):
    """d(actuator length)/d(ankle angle) [m/rad]: the moment arm of the joint moment r F."""
    data = mujoco.MjData(model)
    adr, a = model.joint("ankle_R").qposadr[0], model.actuator(muscle).id
    lengths = []
    for q in (ankle - h, ankle + h):
        data.qpos[:] = model.qpos0
        data.qpos[adr] = q
        mujoco.mj_fwdPosition(model, data)
        lengths.append(data.actuator_length[a])
    return (lengths[1] - lengths[0]) / (2 * h)


def test_moment_arm_scales_the_ankle_arm_and_keeps_l_mt_at_phi_ref():
    nominal_model, model = load_model(MUSCULO_BIPED), edited("moment_arm")
    for muscle in ("SOL_R", "GAS_R"):
        for ankle in (-0.4, 0.0, 0.3):
            assert ankle_arm(model, muscle, ankle) == pytest.approx(FACTOR * ankle_arm(nominal_model, muscle, ankle),
                                                                     rel=1e-4)
        assert ankle_arm(model, "TA_R", 0.1) == pytest.approx(ankle_arm(nominal_model, "TA_R", 0.1), rel=1e-9)
        theta_ref = np.deg2rad(sensitivity.ANKLE_PHI_REF[muscle[:3]] - 90.0)
        at_ref = [same_state(m, state(nominal_model, theta_ref)).musculotendon_length(muscle)
                  for m in (nominal_model, model)]
        assert at_ref[1] == pytest.approx(at_ref[0], abs=1e-9)
        away = [same_state(m, state(nominal_model, 0.3)).musculotendon_length(muscle) for m in (nominal_model, model)]
        assert abs(away[1] - away[0]) > 1e-3  # the excursion from phi_ref grew by the factor


def test_case_lists_follow_eq_5_19_and_chapter_6():
    pf = sensitivity.cases("plantarflexor")
    assert len(pf) == 16 and len({c.name for c in pf}) == 16
    for case in pf:
        cov = sensitivity.COV[case.params["edit"]["parameter"]][0]
        assert case.params["edit"]["factor"] == pytest.approx(1.0 + case.params["sd"] * cov)
        assert case.params["edit"]["muscles"] == ["SOL", "GAS"]
    fmax = sensitivity.cases("fmax")
    assert len(fmax) == 16 and {c.params["edit"]["muscles"][0] for c in fmax} == set(MUSCLES)
    assert sorted({c.params["edit"]["factor"] for c in fmax}) == pytest.approx([0.8, 1.2])
    assert len(sensitivity.cases("plantarflexor", quick=True)) == 2
    assert sensitivity.cases("plantarflexor", cov={"f_max": 0.1})[0].params["edit"]["factor"] == pytest.approx(0.8)


def test_bad_edits_and_covs_name_the_value():
    with pytest.raises(ValueError, match="stiffness_of_tendon"):
        Edit("stiffness_of_tendon", ("SOL",), 1.1)
    with pytest.raises(ValueError, match="moment-arm"):
        Edit("moment_arm", ("VAS",), 1.1)
    with pytest.raises(ValueError, match="-0.2"):
        Edit("f_max", ("SOL",), -0.2)
    with pytest.raises(ValueError, match="f_max=0.7"):
        sensitivity._parse_cov(["f_max=0.7"])
    with pytest.raises(ValueError, match="study"):
        sensitivity.cases("hamstrings")


MEASURES = ("speed", "stride_length", "stride_frequency", "contact_time", "swing_time", "effective_impulse",
            "propulsive_work", "peak_ankle_power", "peak_grf_bw", "feasible", "converged", "iterations",
            "periodicity_violation", "max_defect", "verified")


def finished_record(case, speed, status="ok", stage=None):
    """A sweep record of ``case`` as ``sweep.run_sweep`` writes it: every measure 1.0 but ``speed``, and a stage
    whose FSQP climb started at 0.9 ``speed`` (or ``stage``); failed ones with their error."""
    stage = stage or {"fslp": {"start_objective": -0.9 * speed, "wall_time": 2.0, "last_step_change": -1e-3,
                               "last_first_order": 0.05}}
    result = {k: 1.0 for k in MEASURES} | {"speed": speed, "feasible": True, "audit": {}, "active_bounds": {},
                                           "stage": stage}
    return {"name": case.name, "params": case.params, "status": status, "wall_time": 1.0,
            "result": result if status == "ok" else None, "error": None if status == "ok" else "ValueError: x"}


def test_control_case_is_the_unedited_model_and_each_change_is_also_given_against_it():
    """``--control`` adds the unedited model (an F_max edit by 1, a no-op) first; the summary keeps it out of the
    cases and gives each case's speed change against it, or None where it failed."""
    todo = sensitivity.cases("plantarflexor", quick=True, control=True)
    assert [c.name for c in todo] == [sensitivity.CONTROL, "f_max_-2sd", "f_max_+2sd"]
    model = load_model(MUSCULO_BIPED)
    before = model.actuator_gainprm.copy()
    apply_edit(model, Edit(**{k: tuple(v) if k == "muscles" else v for k, v in todo[0].params["edit"].items()}))
    np.testing.assert_array_equal(model.actuator_gainprm, before)

    nominal = {"speed": 4.0, "feasible": True}
    kwargs = dict(cov={}, quick=True, wall_time=3.0, backend="local", workers=1)
    records = [finished_record(todo[0], 5.0), finished_record(todo[1], 4.5), finished_record(todo[2], 5.5)]
    summary = sensitivity._summary("plantarflexor", nominal, records, **kwargs)
    assert summary["control_speed"] == 5.0 and summary["control"]["name"] == sensitivity.CONTROL
    assert [r["name"] for r in summary["cases"]] == ["f_max_-2sd", "f_max_+2sd"]
    assert [r["change_percent_vs_control"] for r in summary["cases"]] == pytest.approx([-10.0, 10.0])
    assert [r["change_percent"] for r in summary["cases"]] == pytest.approx([12.5, 37.5])  # against the nominal
    assert summary["cases"][0]["climb"] == {"start_speed": pytest.approx(0.9 * 4.5), "wall_time": 2.0,
                                            "last_gain": 1e-3, "first_order": 0.05}
    assert sensitivity.climb({"fslp": None})["start_speed"] is None  # an IPOPT stage, or an older record
    assert summary["cases_wall_time"] == 3.0  # the three cases' own times; wall_time is this invocation's
    rows = [line for line in sensitivity.table(summary).splitlines() if line.startswith("| ")][1:]
    assert [line.split(" | ")[0] for line in rows] == ["| control", "| f_max_-2sd", "| f_max_+2sd"]
    assert [line.split(" | ")[2] for line in rows] == ["+0.00 %", "-10.00 %", "+10.00 %"]  # against the control
    assert rows[1].split(" | ")[8:10] == ["4.050", "2"]  # the climb's start speed and time
    failed = sensitivity._summary("plantarflexor", nominal,
                                  [finished_record(todo[0], 5.0, "failed"), finished_record(todo[1], 4.5)],
                                  **kwargs)
    assert failed["control_speed"] is None and failed["cases"][0]["change_percent_vs_control"] is None
    text = sensitivity.table(failed)
    assert "against the nominal (4.0000 m/s)" in text and "| control | failed: ValueError: x |" in text
    assert "| f_max_-2sd | 4.5000 m/s | +12.50 % |" in text
    infeasible = finished_record(todo[1], 4.5)
    infeasible["result"]["feasible"] = False  # its speed is no finding: the table says so instead of a change
    text = sensitivity.table(sensitivity._summary("plantarflexor", nominal, [infeasible], **kwargs))
    assert "| f_max_-2sd | 4.5000 m/s | not feasible (max defect 1.0e+00) |" in text


def quick_args(tmp_path, *argv):
    """``gait-reproduce sensitivity --quick ARGV`` into tmp_path/out, from a stand-in nominal in tmp_path/nominal
    (a summary and an empty solution: for what ``run`` checks before any case starts)."""
    import argparse

    from gait_envs.io import write_json

    nominal = tmp_path / "nominal"
    nominal.mkdir(exist_ok=True)
    (nominal / "solution.npz").write_bytes(b"")
    write_json(nominal / "summary.json", {"speed": 6.0, "feasible": True, "step_length": 1.3})
    parser = argparse.ArgumentParser()
    sensitivity.add_arguments(parser)
    args = parser.parse_args([*argv, "--nominal", str(nominal)])
    args.out, args.quick = tmp_path / "out", True
    return args


def test_a_sweep_refuses_case_folders_it_would_go_on_from_without_resume(tmp_path):
    """A case goes on from the checkpoints in its folder, so a sweep without --resume refuses a folder that holds
    one (naming it) before any case runs; --cases names among the study's own cases."""
    (tmp_path / "out" / "cases" / "f_max_-2sd").mkdir(parents=True)
    args = quick_args(tmp_path, "--study", "plantarflexor")
    with pytest.raises(ValueError, match=r"f_max_-2sd exists: pass --resume"):
        sensitivity.run(args)
    args.cases = "f_max_+2sd,SOL_+20pct"  # SOL_+20pct is the fmax study's, not this one's
    with pytest.raises(ValueError, match=r"unknown \['SOL_\+20pct'\]"):
        sensitivity.run(args)


def test_cases_start_from_the_nominal_hessian_only_where_it_exists(tmp_path, monkeypatch):
    """``--hessian-start nominal`` hands each case the nominal sprint's last FSLP checkpoint (plain data, its
    path); it refuses cases not solved by fsqp and a nominal without a checkpoint or without a Hessian in it,
    naming what is missing.  A case starts its rounds from the checkpoint's blocks, scale and multipliers, not
    the previous iterate's Jacobians (the case's RK4 steps are its own)."""
    from gait_envs.io import write_npz
    from gait_envs.optimizers.fslp import CHECKPOINT as FSLP_CHECKPOINT
    from gait_envs.studies import max_speed

    assert sensitivity.nominal_hessian(tmp_path, "fresh", "ipopt") is None
    with pytest.raises(ValueError, match="needs --optimiser fsqp, not 'fslp'"):
        sensitivity.nominal_hessian(tmp_path, "nominal", "fslp")
    with pytest.raises(ValueError, match="holds no FSLP checkpoint"):
        sensitivity.nominal_hessian(tmp_path, "nominal", "fsqp")
    with pytest.raises(ValueError, match="--hessian-start 'warm'"):
        sensitivity.nominal_hessian(tmp_path, "warm", "fsqp")
    folder = tmp_path / "sprint" / "round3"
    folder.mkdir(parents=True)
    write_npz(folder / FSLP_CHECKPOINT, w=np.zeros(1))
    with pytest.raises(ValueError, match="holds no quasi-Newton Hessian"):
        sensitivity.nominal_hessian(tmp_path, "nominal", "fsqp")
    write_npz(folder / FSLP_CHECKPOINT, w=np.zeros(1), hessian_blocks=np.ones((2, 3, 3)),
              hessian_scale=np.array(0.5), hessian_multipliers=np.ones(4), hessian_previous_w=np.zeros(1))
    checkpoint = sensitivity.nominal_hessian(tmp_path, "nominal", "fsqp")
    assert checkpoint == str((folder / FSLP_CHECKPOINT).resolve())

    class Seen(Exception):
        pass

    def rounds(*_, hessian_start, **__):  # what the case would start its rounds from
        raise Seen(hessian_start)

    monkeypatch.setattr(max_speed, "sprint_rounds", rounds)
    params = {"edit": Edit("f_max", ("SOL",), 1.2).as_dict(), "settings": {"sprint_optimiser": "fsqp"},
              "folder": str(tmp_path / "case"), "nominal": "results/max-speed-jog-s28-fslp-resumed2/solution.npz",
              "final_time_max": 0.3, "step_length": 1.3, "threads": 1, "name": "SOL_+20pct",
              "hessian_checkpoint": checkpoint}
    with pytest.raises(Seen) as seen:
        sensitivity.sensitivity_case(params)
    assert set(seen.value.args[0]) == {"hessian_blocks", "hessian_scale", "hessian_multipliers"}
    for other in ({"hessian_checkpoint": None}, {"settings": {"sprint_optimiser": "fslp"}}):  # afresh
        with pytest.raises(Seen) as seen:
            sensitivity.sensitivity_case(params | other)
        assert seen.value.args == (None,)


def test_optimiser_wall_time_reaches_every_case_and_a_bad_one_is_refused(tmp_path, monkeypatch):
    """--optimiser-wall-time goes into each case's settings (absent without it, so a sweep begun before the
    option resumes with the same params); a value that is not a positive number of seconds is refused before
    any case runs, naming the setting."""
    class Seen(Exception):
        pass

    def run_sweep(task, todo, out, **kwargs):
        raise Seen([case.params["settings"] for case in todo])

    monkeypatch.setattr(sensitivity.sweep, "run_sweep", run_sweep)
    for extra, expected in (([], None), (["--optimiser-wall-time", "120"], 120.0)):
        args = quick_args(tmp_path, "--study", "fmax", *extra)
        with pytest.raises(Seen) as seen:
            sensitivity.run(args)
        assert [s.get("optimiser_wall_time", None) for s in seen.value.args[0]] == [expected, expected]
        assert ("optimiser_wall_time" in seen.value.args[0][0]) == (expected is not None)
    args = quick_args(tmp_path, "--study", "fmax", "--optimiser-wall-time", "0")
    with pytest.raises(ValueError, match="optimiser_wall_time must be a positive number of seconds"):
        sensitivity.run(args)


def test_two_sd_cases_continue_from_their_one_sd_optimum_with_start_from(tmp_path, monkeypatch):
    """--start-from DIR: a +-2 SD case starts from DIR's feasible +-1 SD case of its parameter and side (its
    solution, plain data in the params, and its name in the row and summary.md); the +-1 SD cases and the
    control keep the nominal's start and their params as before; an inner case that is missing, failed or
    not feasible, and a study without SD steps, are refused before any case runs, naming the case."""
    import shutil

    from gait_envs.io import read_solution, write_json
    from gait_envs.optimizers import sweep
    from gait_envs.studies import max_speed

    inner = tmp_path / "inner"
    solution = Path("results/sensitivity-plantarflexor-s34/cases/f_max_+2sd/solution.npz")

    todo = {case.name: case for case in sensitivity.cases("plantarflexor", control=True)}

    def finished(name, **result):
        folder = inner / "cases" / name
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copy(solution, folder / "solution.npz")
        write_json(sweep.case_path(inner, name), {"name": name, "status": "ok",
                                                   "params": {"folder": str(folder), "edit": todo[name].params["edit"]},
                                                   "result": {"feasible": True, **result}})

    finished("f_max_+1sd")
    starts = sensitivity.continuation_starts(inner, [todo[n] for n in ("control", "f_max_+1sd", "f_max_+2sd")])
    assert starts == {"f_max_+2sd": {"start": str((inner / "cases" / "f_max_+1sd" / "solution.npz").resolve()),
                                     "start_case": "f_max_+1sd", "start_edit": todo["f_max_+1sd"].params["edit"]}}
    with pytest.raises(ValueError, match=r"f_max_-2sd starts from f_max_-1sd, which is missing"):
        sensitivity.continuation_starts(inner, [todo["f_max_-2sd"]])
    finished("f_max_-1sd", feasible=False)
    with pytest.raises(ValueError, match=r"f_max_-2sd starts from f_max_-1sd, which is not feasible"):
        sensitivity.continuation_starts(inner, [todo["f_max_-2sd"]])
    with pytest.raises(ValueError, match=r"case 'SOL_\+20pct' has no SD step"):
        sensitivity.continuation_starts(inner, sensitivity.cases("fmax", quick=True))

    class Seen(Exception):
        pass

    def run_sweep(task, cases, out, **kwargs):
        raise Seen({case.name: case.params for case in cases})

    monkeypatch.setattr(sensitivity.sweep, "run_sweep", run_sweep)
    args = quick_args(tmp_path, "--study", "plantarflexor", "--cases", "f_max_+2sd", "--start-from", str(inner))
    with pytest.raises(Seen) as seen:
        sensitivity.run(args)
    assert seen.value.args[0]["f_max_+2sd"]["start_case"] == "f_max_+1sd"
    with pytest.raises(Seen) as seen:
        sensitivity.run(quick_args(tmp_path, "--study", "plantarflexor", "--cases", "f_max_+2sd"))
    assert "start" not in seen.value.args[0]["f_max_+2sd"]  # without it: the params a sweep began with
    assert "fibre_start" not in seen.value.args[0]["f_max_+2sd"]  # likewise at --fibre-start's default
    with pytest.raises(Seen) as seen:
        sensitivity.run(quick_args(tmp_path, "--study", "plantarflexor", "--fibre-start", "tendon"))
    assert {params["fibre_start"] for params in seen.value.args[0].values()} == {"tendon"}

    def rounds(model, guess, *_, **__):  # what the case would start its rounds from
        raise Seen(guess)

    monkeypatch.setattr(max_speed, "sprint_rounds", rounds)
    params = {"edit": Edit("f_max", sensitivity.PLANTARFLEXORS, 1.36).as_dict(), "settings": {},
              "folder": str(tmp_path / "case"), "nominal": "results/max-speed-jog-s32-round6/solution.npz",
              "final_time_max": 0.3, "step_length": 1.3, "threads": 1, "name": "f_max_+2sd", **starts["f_max_+2sd"]}
    with pytest.raises(Seen) as seen:
        sensitivity.sensitivity_case(params)
    assert seen.value.args[0].final_time == pytest.approx(float(read_solution(solution)["t"][-1]))
    nominal_tf = float(read_solution(Path(params["nominal"]))["t"][-1])
    assert abs(nominal_tf - seen.value.args[0].final_time) > 1e-6  # the start, not the nominal

    continued = sweep.Case("f_max_+2sd", {**todo["f_max_+2sd"].params, **starts["f_max_+2sd"]})
    record = finished_record(continued, 1.0, stage={"fslp": None, "restoration": {"iterations": 3, "converged": True}})
    summary = sensitivity._summary("plantarflexor", {"speed": 1.0}, [record], {}, quick=True, wall_time=1.0,
                                   backend="local", workers=1)
    assert summary["cases"][0]["start"] == "f_max_+1sd" and summary["cases"][0]["fibre_start"] == "nominal"
    assert "| from f_max_+1sd: 3 |" in sensitivity.table(summary)
    record["params"]["fibre_start"] = "tendon"
    summary = sensitivity._summary("plantarflexor", {"speed": 1.0}, [record], {}, quick=True, wall_time=1.0,
                                   backend="local", workers=1)
    assert summary["cases"][0]["fibre_start"] == "tendon"
    assert "| from f_max_+1sd: tendon-kept start: 3 |" in sensitivity.table(summary)


def test_a_fibre_length_edit_moves_the_starts_fibres_as_table_b2_says():
    """``start_fibre_lengths``: with the tendon lengths kept, l_opt x f lengthens l_MT by (f - 1) l_opt, so a
    fibre at L l_opt sits at (L + f - 1) / f of the new l_opt; an F_max edit leaves the fibres where they were;
    only the edited muscles are read.  At f = 1 - 2 CoV (l_opt -2 SD) a fibre below (0.25 + 1.5 CoV) l_opt, 0.439
    l_opt at CoV 0.126, falls under Appendix B's 0.25 l_opt bound."""
    from gait_envs.studies.musculo_step import FIBRE_BOUNDS

    model = load_model(MUSCULO_BIPED)
    posture = state(model, 0.2)
    sol = {"qpos": posture.data.qpos[None].copy(), "act": posture.data.act[None].copy()}
    nominal = {m: posture.fiber_length(m) / posture.optimal_fiber_length(m) for m in ("SOL_R", "GAS_L")}
    factor = 1.0 - 2 * sensitivity.COV["l_opt"][0]
    shifted = sensitivity.start_fibre_lengths(model, edited("l_opt", factor=factor), sol, sensitivity.PLANTARFLEXORS)
    assert set(shifted) == {"SOL_R", "SOL_L", "GAS_R", "GAS_L"}
    for muscle, lbar in nominal.items():
        assert shifted[muscle][0] == pytest.approx((lbar + factor - 1.0) / factor, rel=1e-9)
    edge = FIBRE_BOUNDS[0] * factor + 1.0 - factor  # the nominal fibre length that lands on the bound
    assert edge == pytest.approx(0.25 + 2 * 0.75 * sensitivity.COV["l_opt"][0])
    same = sensitivity.start_fibre_lengths(model, edited("f_max"), sol, ("SOL",))
    assert same["SOL_R"][0] == pytest.approx(nominal["SOL_R"], rel=1e-12)


def test_a_tendon_kept_start_keeps_every_tendon_force_and_stays_within_appendix_b(tmp_path, monkeypatch):
    """--fibre-start tendon (``tendon_kept_start``): each node's fibres move onto the edited model with the
    tendon lengths kept, so at the same posture every tendon carries the nominal's force (an l_opt or moment-arm
    edit leaves l_slack and the tendon law alone); fibres the move would carry below 0.25 l_opt' are set on that
    bound; an F_max edit moves nothing.  A case given it starts from that guess."""
    from gait_envs.optimizers import Guess
    from gait_envs.studies import max_speed
    from gait_envs.studies.musculo_step import FIBRE_BOUNDS

    model = load_model(MUSCULO_BIPED)
    posture = state(model, 0.2)
    guess = Guess(0.3, np.hstack([posture.data.qpos, posture.data.qvel, posture.data.act])[None], np.zeros((0, 16)))
    nq, nv = model.nq, model.nv
    for parameter, factor in (("l_opt", 0.9), ("moment_arm", 1.1)):
        target = edited(parameter, factor=factor)
        mapped = sensitivity.tendon_kept_start(model, target, guess)
        data = mujoco.MjData(target)
        data.qpos[:], data.qvel[:], data.act[:] = (mapped.states[0, :nq], mapped.states[0, nq:nq + nv],
                                                   mapped.states[0, nq + nv:])
        mujoco.mj_forward(target, data)
        after = MusculoBiped(target, data)
        for muscle in ("SOL_R", "GAS_L", "TA_R"):
            assert after.muscle_force(muscle) == pytest.approx(posture.muscle_force(muscle), rel=1e-9, abs=1e-9)
        assert np.array_equal(mapped.states[0, :nq + nv], guess.states[0, :nq + nv])
    factor = 0.1  # GAS's fibre at L l_opt lands at (L + f - 1) / f of the new l_opt: below 0.25 where L < 1 - 0.75 f
    assert posture.fiber_length("GAS_R") / posture.optimal_fiber_length("GAS_R") < 1 - 0.75 * factor
    short = edited("l_opt", factor=factor)
    mapped = sensitivity.tendon_kept_start(model, short, guess)
    gas = nq + nv + model.actuator_actadr[model.actuator("GAS_R").id]
    assert mapped.states[0, gas] == pytest.approx(FIBRE_BOUNDS[0] * short.actuator_gainprm[
        short.actuator("GAS_R").id, 1])
    assert np.allclose(sensitivity.tendon_kept_start(model, edited("f_max"), guess).states, guess.states, rtol=0,
                       atol=1e-15)

    class Seen(Exception):
        pass

    def rounds(model, guess, *_, **__):
        raise Seen(guess)

    monkeypatch.setattr(max_speed, "sprint_rounds", rounds)
    params = {"edit": Edit("l_opt", sensitivity.PLANTARFLEXORS, 0.8).as_dict(), "settings": {},
              "folder": str(tmp_path / "case"), "nominal": "results/max-speed-jog-s32-round6/solution.npz",
              "final_time_max": 0.3, "step_length": 1.3, "threads": 1, "name": "l_opt_-2sd"}
    seen = {}
    for fibre_start in ("nominal", "tendon"):
        with pytest.raises(Seen) as caught:
            sensitivity.sensitivity_case(params | {"fibre_start": fibre_start})
        seen[fibre_start] = caught.value.args[0]
    nominal = sensitivity.solution_guess(sensitivity.read_solution(Path(params["nominal"])))
    assert np.array_equal(seen["nominal"].states, nominal.states)
    expected = sensitivity.tendon_kept_start(sensitivity.edited_model(None), sensitivity.edited_model(params["edit"]),
                                             nominal)
    assert np.array_equal(seen["tendon"].states, expected.states)
