"""sensitivity: maximum sprinting speed under muscle-parameter perturbations (thesis §5.2.7 and Ch. 6).

``--study plantarflexor`` (Ch. 5, eqs. 5.18-5.19): SOL and GAS of both legs together, each of
maximum isometric force, optimal fibre length, tendon stiffness and (ankle) moment arm at
p_nominal + i CoV p_nominal, i = -2, -1, +1, +2.  ``--study fmax`` (Ch. 6): F_max of each of the
eight muscles, both legs, at +-20 %.

Each case is a model edit (``apply_edit``: the parameter in the loaded MJCF, never a code
branch), re-optimised over all states, controls and t_f from the nominal optimum (a
``gait-reproduce max-speed`` output folder, ``--nominal``) on the sweep runner
(``optimizers.sweep``: local processes or Ray), then replayed, measured and audited like the
nominal.  Writes ``cases/NAME.json`` (the runner's records), ``cases/NAME/solution.npz``,
summary.json and figures like Figs. 5-4 to 5-6 (plantarflexor) or 6-1 to 6-6 (fmax).
"""
from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from gait_envs import plotting
from gait_envs.io import atomic_write, read_json, read_solution, write_json, write_solution
from gait_envs.models import SIDES
from gait_envs.models.musculo import MUSCLES, MUSCULO_BIPED
from gait_envs.muscle import musculotendon_length, parameters
from gait_envs.optimizers import (Guess, MultipleShooting, ShootingProblem, StageDriver, solution_guess,
                                  solution_substeps)
from gait_envs.optimizers import sweep
from gait_envs.optimizers.fslp import read_hessian
from gait_envs.optimizers.diagnostics import active_bounds, active_trajectory_constraints
from gait_envs.studies import max_speed
from gait_envs.studies.musculo_step import FIBRE_BOUNDS, loophole_audit, periodicity_violation, replay, step_measures

PLANTARFLEXORS = ("SOL", "GAS")
PARAMETERS = ("f_max", "l_opt", "tendon_stiffness", "moment_arm")
# Coefficients of variation of the plantarflexor parameters in adults not active in sports (the seed
# cites its sources but prints no values; docs/model-notes.md, "Sensitivity studies", says why each).
COV = {
    "f_max": (0.18, "triceps surae muscle volume (PCSA proxy), CoV 17-18 % (literature-parameters.md §6b); "
                    "the cited Albracht et al. 2008 value was not found"),
    "l_opt": (0.126, "Karamanidis & Arampatzis 2005, J Exp Biol 208:3907, Table 3: medial gastrocnemius fascicle "
                     "length of young non-active men, 6.34 +- 0.80 cm; the cited Lee & Piazza 2009 value was not found"),
    "tendon_stiffness": (0.236, "Arampatzis, Karamanidis & Albracht 2007, J Exp Biol 210:2743, Table 1, control "
                                "group: Achilles tendon stiffness 180.2 +- 42.5 N/mm"),
    "moment_arm": (0.052, "Manal et al. 2013, Physiol Rep 1:e00139: Achilles tendon moment arm at rest of 10 healthy "
                          "males, 34.6 +- 1.8 mm; the cited Lee & Piazza 2009 value was not found"),
}
SD_STEPS = (-2, -1, 1, 2)  # eq. 5.19
FMAX_CHANGE = 0.20  # Ch. 6: each muscle's F_max at +-20 %
# Table B-2: phi_ref of the ankle crossings of SOL and GAS [deg, thesis convention phi_a = theta_a + 90 deg], the
# angle at which l_MT = l_opt + l_slack; a moment-arm edit keeps that anchor.
ANKLE_PHI_REF = {"SOL": 80.0, "GAS": 80.0}
THESIS = {  # percent change of maximum speed
    "plantarflexor": {"f_max": {2: 10.7, -2: -14.2}, "tendon_stiffness": {2: 1.28, -2: -2.13}, "l_opt": {2: 4.5},
                      "moment_arm": {2: 3.6}},
    "fmax": {"+20 % range": (0.35, 3.73), "-20 % range": (-3.92, -0.43), "largest": ("SOL", "HFL"),
             "smallest": ("RF", "VAS", "TA")},
}
UNITS = {"speed": "m/s", "change_percent": "% of baseline_speed", "change_percent_vs_control": "% of control_speed",
         "stride_length": "m", "stride_frequency": "Hz",
         "contact_time": "s of one foot's stance per stride", "swing_time": "s", "effective_impulse": "N s per stance",
         "propulsive_work": "J per stance", "peak_ankle_power": "W/kg", "peak_grf_bw": "body weights",
         "wall_time": "s", "cases_wall_time": "s, the cases' own times summed (over every invocation of the sweep)",
         "climb": "start_speed, last_gain: m/s of mean node hip speed (eq. 5.14); wall_time: s; first_order: FSLP's "
                  "relative measure (stops at 1e-6)",
         "perturbation": "fraction of the nominal value (plantarflexor: i CoV)"}
TASK = "gait_envs.studies.sensitivity:sensitivity_case"
# The unedited model, re-optimised from the nominal with the cases' settings: where the nominal is not an optimum,
# a case's speed holds what its own re-optimisation gains on top of the edit's effect, and this case measures that
# gain alone (``change_percent_vs_control``)
CONTROL = "control"
FIBRE_STARTS = ("nominal", "tendon")  # a case's start fibres: the start's own, or moved with its tendons kept
HESSIAN_STARTS = ("fresh", "nominal")  # a case's first FSQP Hessian: afresh, or the nominal sprint's last


@dataclass(frozen=True)
class Edit:
    """A perturbation: ``parameter`` of ``muscles`` (both legs) times ``factor``."""

    parameter: str
    muscles: tuple[str, ...]
    factor: float

    def __post_init__(self):
        if self.parameter not in PARAMETERS:
            raise ValueError(f"unknown parameter {self.parameter!r}; choose from {PARAMETERS}")
        unknown = [m for m in self.muscles if m not in MUSCLES]
        if unknown or not self.muscles:
            raise ValueError(f"muscles must be some of {MUSCLES}, got {self.muscles!r}")
        if self.parameter == "moment_arm" and not set(self.muscles) <= set(ANKLE_PHI_REF):
            raise ValueError(f"moment-arm edits cover the ankle crossings of {tuple(ANKLE_PHI_REF)}, "
                             f"got {self.muscles!r}")
        if not (np.isfinite(self.factor) and self.factor > 0):
            raise ValueError(f"factor must be a positive number, got {self.factor!r}")

    def as_dict(self) -> dict:
        return {"parameter": self.parameter, "muscles": list(self.muscles), "factor": float(self.factor)}


def apply_edit(model: mujoco.MjModel, edit: Edit) -> None:
    """Edits the loaded model in place (actuator gainprm/biasprm, insertion sites):

    - ``f_max``: gainprm[0] x factor;
    - ``l_opt``: gainprm[1] x factor, and l_MT0 (biasprm[3]) + (factor - 1) l_opt, since Table B-2
      anchors l_MT = l_opt + l_slack at phi_ref;
    - ``tendon_stiffness``: the quadratic tendon F = F_max (eps / eps_ref)^2 scaled by factor at
      every strain, i.e. eps_ref / sqrt(factor);
    - ``moment_arm``: the ankle insertion site's radius x factor (r0 -> factor r0), l_MT0 moved so
      that l_MT(phi_ref) is unchanged, then ``mj_setConst`` for the actuator lengths at qpos0."""
    for side in SIDES:
        for muscle in edit.muscles:
            a = model.actuator(f"{muscle}_{side}").id
            if edit.parameter == "f_max":
                model.actuator_gainprm[a, 0] *= edit.factor
            elif edit.parameter == "l_opt":
                model.actuator_biasprm[a, 3] += (edit.factor - 1.0) * model.actuator_gainprm[a, 1]
                model.actuator_gainprm[a, 1] *= edit.factor
            elif edit.parameter == "tendon_stiffness":
                model.actuator_biasprm[a, 1] /= np.sqrt(edit.factor)
            else:
                _scale_ankle_arm(model, muscle, side, edit.factor)


def _scale_ankle_arm(model: mujoco.MjModel, muscle: str, side: str, factor: float) -> None:
    a = model.actuator(f"{muscle}_{side}").id
    ankle = model.joint(f"ankle_{side}").qposadr[0]
    theta_ref = np.deg2rad(ANKLE_PHI_REF[muscle] - 90.0)
    data = mujoco.MjData(model)

    def ankle_excursion() -> float:  # actuator length at phi_ref minus at qpos0, other joints at qpos0
        data.qpos[:] = model.qpos0
        data.qpos[ankle] = theta_ref
        mujoco.mj_fwdPosition(model, data)
        return float(data.actuator_length[a] - model.actuator_length0[a])

    before = ankle_excursion()
    model.site_pos[model.site(f"{muscle}_{side}_ankle_insertion").id] *= factor
    mujoco.mj_setConst(model, data)
    after = ankle_excursion()
    model.actuator_biasprm[a, 3] += model.actuator_biasprm[a, 2] * (before - after)


def cases(study: str, *, quick: bool = False, cov: dict[str, float] | None = None,
          control: bool = False) -> list[sweep.Case]:
    """The study's cases (plain data for the sweep runner).  ``quick``: the two extreme cases of
    the first parameter (plantarflexor F_max at +-2 SD; SOL's F_max at +-20 %).  ``control``: first, the
    unedited model re-optimised like every case (``CONTROL``)."""
    cov = {name: value for name, (value, _) in COV.items()} | (cov or {})
    out = [sweep.Case(CONTROL, {"edit": Edit("f_max", PLANTARFLEXORS, 1.0).as_dict(), "perturbation": 0.0,
                                "sd": 0})] if control else []
    if study == "plantarflexor":
        for parameter in PARAMETERS[:1] if quick else PARAMETERS:
            for i in (SD_STEPS[0], SD_STEPS[-1]) if quick else SD_STEPS:
                edit = Edit(parameter, PLANTARFLEXORS, 1.0 + i * cov[parameter])
                out.append(sweep.Case(f"{parameter}_{i:+d}sd", {"edit": edit.as_dict(), "perturbation": i * cov[parameter],
                                                              "sd": i}))
    elif study == "fmax":
        for muscle in MUSCLES[:1] if quick else MUSCLES:
            for sign in (1, -1):
                edit = Edit("f_max", (muscle,), 1.0 + sign * FMAX_CHANGE)
                out.append(sweep.Case(f"{muscle}_{sign * 20:+d}pct", {"edit": edit.as_dict(),
                                                                     "perturbation": sign * FMAX_CHANGE}))
    else:
        raise ValueError(f"unknown study {study!r}; choose 'plantarflexor' or 'fmax'")
    return out


def sensitivity_case(params: dict) -> dict:
    """Sweep task: the nominal optimum re-optimised on the edited model as the nominal sprint is
    (``max_speed.sprint_rounds``: a restoration, then the settings' optimiser maximising eq. 5.14 for
    their rounds, each on RK4 steps re-derived from the last end; with ``params["hessian_checkpoint"]``
    and fsqp the first round's quasi-Newton Hessian is the nominal's end's (its blocks, scale and
    multipliers); an unfinished case goes on from its
    checkpoints in ``folder``, which ``run`` refuses to reuse without --resume), replayed, measured and
    audited; writes ``folder/solution.npz``.  With ``params["start"]`` (--start-from) the case starts from
    that solution instead of the nominal; with ``params["fibre_start"] == "tendon"`` the start's fibre
    lengths are first moved onto the edited model, its tendon lengths kept (``tendon_kept_start``)."""
    start = time.perf_counter()
    settings = max_speed.ChainSettings(**params["settings"])
    folder = Path(params["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    start_solution = read_solution(Path(params.get("start", params["nominal"])))  # --start-from's case, or the nominal
    model, build = _edited_sprint(params)
    guess = solution_guess(start_solution)
    if params.get("fibre_start", FIBRE_STARTS[0]) == "tendon":  # the start's fibres moved onto the edited model
        guess = tendon_kept_start(edited_model(params.get("start_edit")), model, guess)
    n_nodes = len(start_solution["t"])
    settings = replace(settings, nodes=n_nodes)  # the nominal's node count
    final_time_max = float(params["final_time_max"])
    checkpoint = params.get("hessian_checkpoint")  # the nominal's end (--hessian-start nominal), else fresh
    hessian = (read_hessian(Path(checkpoint), same_discretisation=False)
               if checkpoint and settings.sprint_optimiser == "fsqp" else None)
    sol, info = max_speed.sprint_rounds(model, guess, build, settings=settings, folder=folder,
                                        threads=int(params["threads"]), final_time_max=final_time_max,
                                        first_wall_time=settings.max_wall_time, resume=True,
                                        label=str(params["name"]), hessian_start=hessian)
    active, periodicity = activity(solved_on(build, sol, final_time_max), sol)
    write_solution(folder / "solution.npz", model=MUSCULO_BIPED, **sol)
    verification = None  # as the nominal's: at a finer RK4 step, t_f held
    if settings.verify_timestep != 0 and info["feasible"]:
        driver = StageDriver(build, max_timestep=max_speed.MAX_TIMESTEP, threads=int(params["threads"]),
                             projection_tolerance=max_speed.PROJECTION_TOLERANCE)
        verification = driver.verify(sol, **max_speed.verify_steps(sol, settings.verify_timestep)).report
    fine = replay(model, sol, max_speed.REPLAY_SUBSTEPS)
    measures = step_measures(model, sol, fine)
    return {**{k: measures[k] for k in ("speed", "stride_length", "stride_frequency", "contact_time", "swing_time",
                                         "effective_impulse", "propulsive_work", "peak_ankle_power", "peak_grf_bw")},
            "feasible": bool(info["feasible"]), "converged": bool(info["ipopt_converged"]),
            "periodicity_violation": periodicity, "iterations": int(info["iterations"]),
            "max_defect": float(info["max_defect"]), "audit": loophole_audit(model, fine), **active, "stage": info,
            "verified": bool(verification and verification["converged"]), "verification": verification,
            "case_wall_time": time.perf_counter() - start}


def kept_tendon_fibres(model: mujoco.MjModel, edited: mujoco.MjModel, qpos: np.ndarray, act: np.ndarray) -> np.ndarray:
    """Fibre lengths l_CE' [m] (nodes x muscles, in ``parameters(edited)``' order) that states (``qpos``,
    ``act``) solved on ``model`` leave on ``edited`` with each tendon length l_MT - l_CE kept:
    l_CE' = l_MT'(q) - (l_MT(q) - l_CE)."""
    data, edited_data = mujoco.MjData(model), mujoco.MjData(edited)
    params, edited_params = parameters(model), parameters(edited)
    fibre_adr = model.actuator_actadr[params.actuator]
    out = np.empty((len(qpos), len(params.names)))
    for j, (q, a) in enumerate(zip(qpos, act)):
        for d, m in ((data, model), (edited_data, edited)):
            d.qpos[:] = q
            mujoco.mj_fwdPosition(m, d)
        tendon = musculotendon_length(model, data, params) - a[fibre_adr]
        out[j] = musculotendon_length(edited, edited_data, edited_params) - tendon
    return out


def start_fibre_lengths(model: mujoco.MjModel, edited: mujoco.MjModel, sol: dict, muscles: tuple[str, ...]) -> dict:
    """The normalised fibre lengths l_CE' / l_opt' that ``sol`` (solved on ``model``) leaves on ``edited`` at
    each node, its tendon lengths kept (``kept_tendon_fibres``): {muscle_side: array over nodes}, for
    ``muscles`` of both legs.  Where they leave Appendix B's bounds (``musculo_step.FIBRE_BOUNDS``), a case
    starting from ``sol`` must change the step's motion, not only its muscle states
    (benchmarks/edit_fibre_range.py)."""
    params = parameters(edited)
    fibres = kept_tendon_fibres(model, edited, sol["qpos"], sol["act"]) / params.l_opt
    return {f"{m}_{side}": fibres[:, params.names.index(f"{m}_{side}")] for m in muscles for side in SIDES}


def tendon_kept_start(model: mujoco.MjModel, edited: mujoco.MjModel, guess: Guess) -> Guess:
    """``guess`` (solved on ``model``) with each node's fibre lengths moved onto ``edited`` so that every
    tendon keeps its length (``kept_tendon_fibres``), clipped to Appendix B's 0.25-1.35 l_opt': the start
    of --fibre-start tendon.  Without it a shorter l_opt (or a moment arm that shortens l_MT) leaves the
    nominal's fibres too long for the edited MT, so tendons go slack where they carried little force; a
    fibre behind a slack tendon shortens at v_max whatever its length, so the restoration's linearisation
    cannot see that a shorter fibre would take the slack up (docs/model-notes.md)."""
    nq, nv = model.nq, model.nv
    params = parameters(edited)
    fibre_adr = nq + nv + edited.actuator_actadr[params.actuator]
    states = guess.states.copy()
    fibres = kept_tendon_fibres(model, edited, states[:, :nq], states[:, nq + nv:])
    states[:, fibre_adr] = np.clip(fibres, FIBRE_BOUNDS[0] * params.l_opt, FIBRE_BOUNDS[1] * params.l_opt)
    return Guess(guess.final_time, states, guess.controls)


def edited_model(edit: dict | None) -> mujoco.MjModel:
    """The sprint model with ``edit`` (an ``Edit.as_dict()``; None: unedited)."""
    model = max_speed.sprint_model()
    if edit is not None:
        apply_edit(model, Edit(edit["parameter"], tuple(edit["muscles"]), float(edit["factor"])))
    return model


def _edited_sprint(params: dict):
    """A case's edited sprint model and its problem factory (``max_speed._sprint_factory`` at the
    nominal's step length)."""
    model = edited_model(params["edit"])
    return model, partial(max_speed._sprint_factory, model, step_length=float(params["step_length"]))


def solved_on(build, sol: dict, final_time_max: float) -> ShootingProblem:
    """The problem ``sol`` was solved on: ``build``'s at the solution's node count and RK4 steps, with
    t_f <= ``final_time_max``."""
    return build(n_nodes=len(sol["t"]), substeps=solution_substeps(sol), final_time_max=final_time_max)


def case_problem(params: dict, sol: dict) -> ShootingProblem:
    """A case's problem (its edited sprint, ``params``' step length and t_f bound) at ``sol``'s nodes and steps."""
    return solved_on(_edited_sprint(params)[1], sol, float(params["final_time_max"]))


def activity(problem: ShootingProblem, sol: dict) -> tuple[dict, float]:
    """The bounds and trajectory constraints active at a case's end (as the nominal's summary lists
    them) and its periodicity violation, on the problem it was solved on (``solved_on``)."""
    shooting = MultipleShooting(problem)
    try:
        w = shooting.check_guess(solution_guess(sol), tolerance=1e-6)
        tf, states, controls = shooting.unpack(shooting.unscale(w))
        return ({"active_bounds": active_bounds(shooting, w),
                 "active_constraints": active_trajectory_constraints(problem, tf, states, controls)},
                periodicity_violation(problem, states))
    finally:
        shooting.close()


def recorded_activity(params: dict) -> dict:
    """``activity`` of a finished case from its params and ``folder/solution.npz``: for records made
    before the cases listed their active bounds (read back on --resume)."""
    sol = read_solution(Path(params["folder"]) / "solution.npz")
    return activity(case_problem(params, sol), sol)[0]


# --- the study ---------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    # dest "sweep": args.study is the CLI's own (the study's name)
    parser.add_argument("--study", dest="sweep", choices=("plantarflexor", "fmax"), required=True,
                        help="plantarflexor: Ch. 5 (SOL+GAS, 4 parameters x +-1, +-2 SD); fmax: Ch. 6 (each muscle's "
                             "F_max at +-20 %%)")
    parser.add_argument("--nominal", type=Path, default=Path("results") / "max-speed",
                        help="a gait-reproduce max-speed output folder (its solution.npz and summary.json)")
    d = max_speed.ChainSettings()
    parser.add_argument("--iterations", type=int, default=None,
                        help=f"optimiser iterations (IPOPT's, or LPs) per case ({d.sprint_iterations}; --quick: 1)")
    parser.add_argument("--max-wall-time", type=float, default=None,
                        help=f"seconds of the optimiser per case and round ({d.max_wall_time:g}), the "
                             f"restoration's included")
    parser.add_argument("--optimiser-wall-time", type=float, default=None,
                        help="seconds of the optimiser per case and round from its feasible start, on top of what "
                             "the restoration took (default: none; --max-wall-time covers both)")
    parser.add_argument("--optimiser", choices=max_speed.OPTIMISERS, default=None,
                        help=f"what re-optimises each case, as max-speed's --sprint-optimiser ({d.sprint_optimiser})")
    parser.add_argument("--rounds", type=int, default=None,
                        help=f"optimiser runs per case, as max-speed's --sprint-rounds ({d.sprint_rounds})")
    parser.add_argument("--cov", action="append", default=[], metavar="PARAMETER=VALUE",
                        help=f"replace a coefficient of variation (plantarflexor study), e.g. f_max=0.33; "
                             f"defaults {', '.join(f'{k}={v[0]}' for k, v in COV.items())}")
    parser.add_argument("--control", action="store_true",
                        help="also re-optimise the unedited model with the same settings (case 'control'), and give "
                             "each case's change against it: for a nominal that is not an optimum")
    parser.add_argument("--cases", default=None,
                        help="only these cases, comma-separated (e.g. control,SOL_+20pct; names as in cases/)")
    parser.add_argument("--start-from", type=Path, default=None, metavar="DIR",
                        help="continuation: each +-2 SD case starts from DIR's finished +-1 SD case of the same "
                             "parameter and side (a sensitivity output folder), not from the nominal; +-1 SD cases "
                             "start from the nominal (plantarflexor study)")
    parser.add_argument("--fibre-start", choices=FIBRE_STARTS, default=FIBRE_STARTS[0],
                        help="each case's start fibre lengths: the nominal's (or --start-from's) own, or moved onto "
                             "the edited model with every tendon's length kept (for l_opt and moment-arm edits, "
                             "whose shorter MT lengths otherwise start tendons slack)")
    parser.add_argument("--hessian-start", choices=HESSIAN_STARTS, default="fresh",
                        help="each case's first quasi-Newton Hessian (--optimiser fsqp): fresh, or the one the "
                             "nominal's sprint ended with (its last round's FSLP checkpoint in --nominal)")
    sweep.add_arguments(parser)


def continuation_starts(folder: Path, todo: list[sweep.Case]) -> dict[str, dict]:
    """--start-from: each case at +-2 SD starts from ``folder``'s finished, feasible case of the same
    parameter at +-1 SD on the same side (a continuation along eq. 5.19: the edit's second half from an
    optimum of its first, where the nominal's start is far from feasible for the full edit); the +-1 SD
    cases and the control start from the nominal as before.  Returns {case name: {"start": solution path,
    "start_case": name, "start_edit": its edit}} (plain data); ValueError naming the case whose inner case
    is missing, failed or not feasible, or a study without such steps."""
    starts = {}
    for case in todo:
        sd = case.params.get("sd")
        if sd is None:
            raise ValueError(f"--start-from: case {case.name!r} has no SD step to continue from (the "
                             f"plantarflexor study's cases have; the fmax study's have not)")
        if abs(sd) < 2:
            continue
        inner = case.name.replace(f"{sd:+d}sd", f"{sd // 2:+d}sd")
        record_path = sweep.case_path(folder, inner)
        record = read_json(record_path) if record_path.is_file() else None
        if record is None or record.get("status") != "ok" or not record["result"].get("feasible"):
            state = ("missing" if record is None else "failed" if record.get("status") != "ok" else "not feasible")
            raise ValueError(f"--start-from {folder}: {case.name} starts from {inner}, which is {state} there "
                             f"({record_path}); run {inner} first (gait-reproduce sensitivity --cases {inner})")
        solution = record_path.with_suffix("") / "solution.npz"  # the sweep's layout: cases/NAME/solution.npz
        if not solution.is_file():
            raise ValueError(f"--start-from {folder}: {inner}'s solution {solution} is missing")
        starts[case.name] = {"start": str(solution.resolve()), "start_case": inner,
                             "start_edit": record["params"]["edit"]}
    return starts


def nominal_hessian(nominal_dir: Path, start: str, optimiser: str) -> str | None:
    """The FSLP checkpoint whose quasi-Newton Hessian the cases start from (plain data): None for
    ``fresh``; for ``nominal`` the nominal sprint's last (``max_speed.sprint_checkpoint``).  ValueError
    where that cannot be: cases not solved by fsqp, or a nominal folder without the checkpoint or
    without a Hessian in it (an FSLP run's)."""
    if start not in HESSIAN_STARTS:
        raise ValueError(f"--hessian-start {start!r}: choose one of {HESSIAN_STARTS}")
    if start == "fresh":
        return None
    if optimiser != "fsqp":
        raise ValueError(f"--hessian-start nominal needs --optimiser fsqp, not {optimiser!r}")
    checkpoint = max_speed.sprint_checkpoint(nominal_dir)
    if checkpoint is None:
        raise ValueError(f"--hessian-start nominal: {nominal_dir}/sprint holds no FSLP checkpoint of its last "
                         f"round (an IPOPT sprint, or its checkpoints were not kept); use --hessian-start fresh")
    if read_hessian(checkpoint) is None:
        raise ValueError(f"--hessian-start nominal: {checkpoint} holds no quasi-Newton Hessian (an FSLP run's); "
                         f"use --hessian-start fresh")
    return str(checkpoint.resolve())


def _parse_cov(items: list[str]) -> dict[str, float]:
    cov = {}
    for item in items:
        name, _, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = float("nan")
        if name not in COV or not (np.isfinite(number) and 0 < number < 0.5):
            raise ValueError(f"--cov {item!r}: needs PARAMETER=VALUE with PARAMETER one of {tuple(COV)} and "
                             f"0 < VALUE < 0.5 (at -2 SD the parameter must stay positive)")
        cov[name] = number
    return cov


def run(args: argparse.Namespace) -> dict:
    cov = _parse_cov(args.cov)
    nominal_dir = Path(args.nominal)
    if not (nominal_dir / "solution.npz").is_file() or not (nominal_dir / "summary.json").is_file():
        raise ValueError(f"--nominal {nominal_dir} holds no max-speed result (solution.npz and summary.json): "
                         f"run gait-reproduce max-speed --out {nominal_dir} first")
    nominal = read_json(nominal_dir / "summary.json")
    if not nominal.get("feasible") and not args.quick:
        raise ValueError(f"the nominal in {nominal_dir} is not feasible (summary.json): re-optimising from it would "
                         f"compare against no optimum")
    base = max_speed.QUICK if args.quick else max_speed.ChainSettings()
    given = {k: v for k, v in (("sprint_iterations", args.iterations), ("max_wall_time", args.max_wall_time),
                               ("optimiser_wall_time", args.optimiser_wall_time),
                               ("sprint_optimiser", args.optimiser), ("sprint_rounds", args.rounds))
             if v is not None}
    settings = {"restoration_iterations": base.restoration_iterations, "sprint_iterations": base.sprint_iterations,
                "max_wall_time": base.max_wall_time, "burst": base.burst, "timestep": base.timestep,
                "verify_timestep": base.verify_timestep,
                "sprint_optimiser": base.sprint_optimiser, "sprint_rounds": base.sprint_rounds, **given}
    max_speed.ChainSettings(**settings)  # bad values fail here, not in every worker
    hessian_checkpoint = nominal_hessian(nominal_dir, args.hessian_start, settings["sprint_optimiser"])
    out = Path(args.out)
    run_solution = nominal_dir / "run" / "solution.npz"  # the nominal sprint's t_f was bounded by its run's
    final_time_max = (float(read_solution(run_solution)["t"][-1]) if run_solution.is_file()
                      else max_speed.SPRINT_FINAL_TIME[1])
    threads = max(1, (os.cpu_count() or 1) // args.workers) if args.backend == "local" else 1
    todo = cases(args.sweep, quick=bool(args.quick), cov=cov, control=bool(args.control))
    chosen = set(sweep.pick_names(args.cases, [case.name for case in todo]))
    todo = [case for case in todo if case.name in chosen]
    for case in todo:
        case.params.update(nominal=str((nominal_dir / "solution.npz").resolve()), settings=settings,
                           folder=str((out / "cases" / case.name).resolve()), name=case.name, threads=threads,
                           step_length=float(nominal["step_length"]), final_time_max=final_time_max,
                           hessian_checkpoint=hessian_checkpoint)
    starts = continuation_starts(Path(args.start_from), todo) if args.start_from is not None else {}
    for case in todo:
        case.params.update(starts.get(case.name, {}))  # absent without --start-from: older sweeps resume as they were
        if args.fibre_start != FIBRE_STARTS[0]:  # likewise absent at the default
            case.params["fibre_start"] = args.fibre_start
        if not args.resume and Path(case.params["folder"]).exists():  # a case goes on from its checkpoints there
            raise ValueError(f"{case.params['folder']} exists: pass --resume to continue the sweep in {out}, or "
                             f"choose an empty folder")
    start = time.perf_counter()
    records = sweep.run_sweep(TASK, todo, out, backend=args.backend, workers=args.workers, address=args.address,
                              resume=args.resume, retry_failed=args.retry_failed)
    for record in records:
        if record["status"] == "ok" and "active_bounds" not in record["result"]:
            record["result"].update(recorded_activity(record["params"]))
    summary = _summary(args.sweep, nominal, records, cov, quick=bool(args.quick),
                       wall_time=time.perf_counter() - start, backend=args.backend, workers=args.workers)
    summary["hessian_start"] = args.hessian_start
    summary["figures"] = [p.name for p in _figures(out, args.sweep, summary)]
    write_json(out / "summary.json", summary)
    atomic_write(out / "summary.md", lambda fh: fh.write(table(summary).encode()))
    return summary


def _summary(study: str, nominal: dict, records: list[dict], cov: dict, *, quick: bool, wall_time: float,
             backend: str, workers: int) -> dict:
    """summary.json: the baseline, one row per case (failed ones with their reason), the CoVs
    and their sources, the thesis' numbers and units."""
    baseline = float(nominal["speed"])
    rows, control = [], None
    for record in records:
        edit, result = record["params"]["edit"], record.get("result") or {}
        row = {"name": record["name"], "parameter": edit["parameter"], "muscles": edit["muscles"],
               "perturbation": record["params"]["perturbation"], "sd": record["params"].get("sd"),
               "factor": edit["factor"], "status": record["status"], "wall_time": record["wall_time"],
               "start": record["params"].get("start_case", "nominal"),
               "fibre_start": record["params"].get("fibre_start", FIBRE_STARTS[0])}
        if record["status"] == "ok":
            row |= {k: result[k] for k in ("speed", "stride_length", "stride_frequency", "contact_time", "swing_time",
                                           "effective_impulse", "propulsive_work", "peak_ankle_power", "peak_grf_bw",
                                           "feasible", "converged", "iterations", "periodicity_violation", "max_defect",
                                           "verified")}
            row["change_percent"] = 100.0 * (result["speed"] / baseline - 1.0)
            row["audit"] = result["audit"]
            row["active_bounds"] = result["active_bounds"]
            row["climb"] = climb(result["stage"])
            row["restoration"] = {**(result["stage"].get("restoration") or {}),
                                  "bursts": len(result["stage"].get("bursts") or [])}
        else:
            row |= {"feasible": False, "error": record["error"]}
        if record["name"] == CONTROL:
            control = row
        else:
            rows.append(row)
    reference = control["speed"] if control and control["status"] == "ok" and control["feasible"] else None
    for row in rows:
        if "speed" in row:
            row["change_percent_vs_control"] = None if reference is None else 100.0 * (row["speed"] / reference - 1.0)
    used = {name: (cov.get(name, value), source if name not in cov else "given with --cov")
            for name, (value, source) in COV.items()}
    return {"study": f"sensitivity-{study}", "quick": quick, "baseline_speed": baseline,
            "baseline": {k: nominal.get(k) for k in ("speed", "stride_length", "stride_frequency", "contact_time",
                                                     "swing_time", "effective_impulse", "propulsive_work",
                                                     "peak_ankle_power", "peak_grf_bw", "feasible")},
            "cases": rows, "control": control, "control_speed": reference, "cov": {k: {"value": v, "source": src} for k, (v, src) in used.items()} if study ==
            "plantarflexor" else None, "thesis": None if quick else THESIS[study], "backend": backend,
            "workers": workers, "wall_time": wall_time,
            "cases_wall_time": sum(float(record["wall_time"]) for record in records), "units": UNITS}


def table(summary: dict) -> str:
    """summary.md: one Markdown row per case from ``summary`` alone (speed, its change against the control
    where there is one, else against the nominal, the stride, the restoration and where the climb stopped)."""
    reference = summary["control_speed"] or summary["baseline_speed"]
    against = "control" if summary["control_speed"] else "nominal"

    def number(value, form):
        return "" if value is None else format(value, form)

    lines = [f"Speed change against the {against} ({reference:.4f} m/s). climb: FSLP/FSQP's start speed, time, last "
             f"taken step's gain and last first-order measure; restoration: the start where it is not the nominal's own, "
             f"Levenberg-Marquardt iterations, converged or not, IPOPT bursts.", "",
             f"| case | speed | vs {against} | stride length, frequency | contact time | peak ankle power | verified | "
             f"restoration | climb start [m/s] | climb time [s] | last gain [m/s] | first-order |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in ([summary["control"]] if summary["control"] else []) + summary["cases"]:
        if row["status"] != "ok":
            lines.append(f"| {row['name']} | {row['status']}: {row.get('error', '')} | | | | | | | | | | |")
            continue
        climbed, restored = row.get("climb") or {}, row.get("restoration") or {}
        change = (f"{100.0 * (row['speed'] / reference - 1.0):+.2f} %" if row["feasible"]
                  else f"not feasible (max defect {row['max_defect']:.1e})")
        restoration = (f"{restored['iterations']}{'' if restored.get('converged') else ' (not converged)'}"
                       f"{', IPOPT bursts: %d' % restored['bursts'] if restored.get('bursts') else ''}"
                       if "iterations" in restored else "")
        if row.get("fibre_start", FIBRE_STARTS[0]) != FIBRE_STARTS[0]:  # --fibre-start tendon
            restoration = f"tendon-kept start: {restoration}"
        if row.get("start", "nominal") != "nominal":  # --start-from's continuation
            restoration = f"from {row['start']}: {restoration}"
        lines.append(
            f"| {row['name']} | {row['speed']:.4f} m/s | {change} | {row['stride_length']:.2f} m, "
            f"{row['stride_frequency']:.2f} Hz | {row['contact_time']:.3f} s | {row['peak_ankle_power']:.2f} W/kg | "
            f"{'yes' if row['verified'] else 'no'} | {restoration} | {number(climbed.get('start_speed'), '.3f')} | "
            f"{number(climbed.get('wall_time'), '.0f')} | {number(climbed.get('last_gain'), '.1e')} | "
            f"{number(climbed.get('first_order'), '.1e')} |")
    return "\n".join(lines) + "\n"


def climb(stage: dict) -> dict:
    """How far a case's FSLP/FSQP climb got (its last round's, from the case's stage record): the
    mean node hip speed where it started (after the restoration), its time, the last taken step's
    gain and the last LP's first-order measure; None where the stage ran no FSLP or its record
    predates these entries."""
    fslp = stage.get("fslp") or {}
    start, change = fslp.get("start_objective"), fslp.get("last_step_change")
    return {"start_speed": None if start is None else -start, "wall_time": fslp.get("wall_time"),
            "last_gain": None if change is None else -change, "first_order": fslp.get("last_first_order")}


FIGURE_MEASURES = (("speed", "speed"), ("stride_length", "stride length"), ("stride_frequency", "stride frequency"),
                   ("swing_time", "swing time"), ("contact_time", "contact time"),
                   ("effective_impulse", "effective vertical impulse"), ("propulsive_work", "propulsive work"),
                   ("peak_ankle_power", "peak ankle power"))


def _change(row: dict, baseline: dict, key: str) -> float:
    base = baseline.get(key)
    if row["status"] != "ok" or not row.get("feasible") or not base:
        return float("nan")
    return 100.0 * (row[key] / base - 1.0)


def _figures(out: Path, study: str, summary: dict) -> list[Path]:
    """Percent change of each measure against the perturbation: per parameter over -2..+2 SD
    (cf. Figs. 5-4 to 5-6), or per muscle at +-20 % (cf. Figs. 6-1 to 6-6).  Infeasible or
    failed cases are left out (gaps)."""
    from matplotlib.figure import Figure

    rows, baseline = summary["cases"], summary["baseline"]
    fig = Figure(figsize=(12, 6), layout="constrained")
    axes = fig.subplots(2, 4)
    for ax, (key, label) in zip(axes.flat, FIGURE_MEASURES):
        if study == "plantarflexor":
            for parameter, marker in zip(PARAMETERS, "osD^"):
                mine = sorted((r for r in rows if r["parameter"] == parameter), key=lambda r: r["sd"])
                sds = [0] + [r["sd"] for r in mine]
                changes = [0.0] + [_change(r, baseline, key) for r in mine]
                order = np.argsort(sds)
                ax.plot(np.array(sds)[order], np.array(changes)[order], marker=marker, color="black", lw=0.8,
                        label=parameter.replace("_", " "))
            ax.set_xlabel("perturbation [SD]")
        else:
            x = np.arange(len(MUSCLES))
            for sign, shade in ((1, "black"), (-1, "0.6")):
                values = [next((_change(r, baseline, key) for r in rows if r["muscles"] == [m] and
                                np.sign(r["perturbation"]) == sign), float("nan")) for m in MUSCLES]
                ax.bar(x + 0.2 * sign, values, width=0.4, color=shade, label=f"{sign * 20:+d} % F_max")
            ax.set_xticks(x, MUSCLES, fontsize=7)
        ax.axhline(0.0, color="0.7", lw=0.6)
        ax.set_title(label, fontsize=9)
        ax.set_ylabel("change [%]")
    axes.flat[0].legend(frameon=False, fontsize=7)
    what = "plantarflexor parameters (cf. thesis Figs. 5-4 to 5-6)" if study == "plantarflexor" else \
        "each muscle's F_max (cf. thesis Figs. 6-1 to 6-6)"
    fig.suptitle(f"Maximum-speed sprint: change against the nominal ({summary['baseline_speed']:.2f} m/s) under {what}")
    name = "fig5-4_5-6_plantarflexor.png" if study == "plantarflexor" else "fig6-1_6-6_fmax.png"
    return [plotting.save_figure(fig, out / name, dpi=110)]
