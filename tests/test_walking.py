"""The walking study (Ch. 4): the node readouts behind its objective terms, eq. 4.3's terms
against direct evaluations of the model and against the physics of standing, the problem's
declaration, its command-line checks, and the quick variant of one criterion end to end."""
from __future__ import annotations

import json

import casadi as ca
import mujoco
import numpy as np
import pytest

from gait_envs import energy
from gait_envs.cli import main
from gait_envs.io import read_solution
from gait_envs.models import body_mass, body_weight, load_model
from gait_envs.models.musculo import MUSCULO_BIPED, MusculoBiped, standing_state
from gait_envs.optimizers import MultipleShooting
from gait_envs.optimizers.readouts import NodeReadout
from gait_envs.studies import max_speed, walking
from gait_envs.studies import walking_terms as terms
from gait_envs.studies.musculo_step import replay, step_measures

N = 6  # nodes of the small problems


@pytest.fixture(scope="module")
def model():
    return load_model(MUSCULO_BIPED)


def nodes_of(model, *, activation=0.05, vx=1.2, swing=0.0, seed=0):
    """n node states: standing (feet flat, muscles at ``activation`` and equilibrium fibre
    lengths), x advancing at ``vx``, leg joints turning at random rates up to ``swing`` rad/s."""
    qpos, qvel, act = standing_state(model, activation)
    rng = np.random.default_rng(seed)
    states = np.tile(np.concatenate([qpos, qvel, act]), (N, 1))
    states[:, 0] = vx * 0.05 * np.arange(N)
    states[:, model.nq] = vx
    states[:, model.nq + 3:2 * model.nq] = swing * rng.uniform(-1, 1, (N, model.nv - 3))
    controls = np.full((N - 1, model.nu), activation) + 0.1 * rng.uniform(0, 1, (N - 1, model.nu))
    return 0.05 * (N - 1), states, controls


def problem_and_point(model, effort="metabolic", weights=(1, 1, 1), **kwargs):
    tf, states, controls = nodes_of(model, **kwargs)
    problem, parts = walking.declare(model, n_nodes=N, substeps=1, step_length=max(float(states[-1, 0]), 0.5),
                                     effort=effort,
                                     weights=weights, final_time_bounds=(0.1, 1.0))
    shooting = MultipleShooting(problem)
    return shooting, parts, shooting.scale(shooting.pack(tf, states, controls)), (tf, states, controls)


def direct(model, states, controls):
    """Per node: the feet's vertical forces, the leg muscle moments, the metabolic rate (the last
    node under the last interval's excitation), by MusculoBiped read-outs."""
    data = mujoco.MjData(model)
    physics = MusculoBiped(model, data)
    dofs = [model.joint(j).dofadr[0] for j in terms.LEG_JOINT_NAMES]
    out = {"grf": [], "moment": [], "omega": [], "rate": []}
    for i, s in enumerate(states):
        data.qpos[:], data.qvel[:], data.act[:] = s[:model.nq], s[model.nq:model.nq + model.nv], s[model.nq + model.nv:]
        data.ctrl[:] = controls[min(i, len(controls) - 1)]
        mujoco.mj_forward(model, data)
        out["grf"].append([physics.contact_force(side)[1] for side in ("R", "L")])
        out["moment"].append(data.qfrc_actuator[dofs].copy())
        out["omega"].append(data.qvel[dofs].copy())
        out["rate"].append(physics.metabolic_rate())
    return {k: np.array(v) for k, v in out.items()}


def test_readout_jacobian_is_exact_for_a_quadratic_and_its_second_derivative_is_dropped(model):
    """read = (qpos_y^2, act_0 * ctrl_0): central differences are exact for quadratics; columns
    outside ``depends`` stay zero; the Hessian of a linear function of the readout is zero
    (Gauss-Newton), although the readout itself is curved."""
    nx = model.nq + model.nv + model.na
    readout = NodeReadout(model, lambda m, d: np.array([d.qpos[1] ** 2, d.act[0] * d.ctrl[0]]), size=2,
                          steps=np.ones(nx + model.nu), depends=("qpos", "act", "ctrl"))
    x = np.zeros(nx + model.nu)
    x[1], x[model.nq + model.nv], x[nx] = 0.9, 0.2, 0.3
    np.testing.assert_allclose(readout.value(x), [0.81, 0.06])
    jac = readout.jacobian_at(x)
    expected = np.zeros_like(jac)
    expected[0, 1], expected[1, model.nq + model.nv], expected[1, nx] = 1.8, 0.3, 0.2
    np.testing.assert_allclose(jac, expected, atol=1e-8)
    sym = ca.MX.sym("x", nx + model.nu)
    q = readout(sym)
    hessian = ca.Function("h", [sym], [ca.hessian(q[0] + q[1], sym)[0]])(x)
    assert np.abs(np.asarray(ca.DM(hessian))).max() == 0.0
    with pytest.raises(ValueError, match="unknown parts"):
        NodeReadout(model, lambda m, d: d.qpos, size=model.nq, steps=np.ones(nx + model.nu), depends=("qacc",))
    with pytest.raises(ValueError, match="returned"):
        NodeReadout(model, lambda m, d: d.qpos, size=2, steps=np.ones(nx + model.nu)).value(x)


def test_terms_equal_the_models_own_readouts(model):
    """Each eq. 4.3 term at a 6-node point, against MusculoBiped read-outs and energy.py's
    integrands with the same quadrature (eps2 within the |p| smoothing)."""
    shooting, parts, w, (tf, states, controls) = problem_and_point(model, swing=2.0)
    parts = {**parts, "mechanical": terms.JointWorkEffort(shooting.problem), "activation": terms.ActivationEffort()}
    values = terms.term_values(parts, shooting, w)
    ref = direct(model, states, controls)
    h, step, weight, mass = tf / (N - 1), float(states[-1, 0] - states[0, 0]), body_weight(model), body_mass(model)
    assert values["grf"] == pytest.approx(np.sum((ref["grf"] / weight) ** 4) / (2 * N), rel=1e-10)
    assert values["effort"] == pytest.approx(h * np.sum(ref["rate"][:-1]) / step, rel=1e-10)  # metabolic
    power = np.array([energy.joint_power(m, o) for m, o in zip(ref["moment"], ref["omega"])])
    exact = np.trapezoid(power, dx=h) / (mass * step)
    assert values["mechanical"] == pytest.approx(exact, abs=6 * terms.POWER_SMOOTHING * tf / (mass * step))
    assert values["mechanical"] <= exact
    theta = np.degrees(states[:, shooting.problem.layout.state("qpos.theta_t")])
    assert values["trunk"] == pytest.approx(np.mean(theta ** 2), rel=1e-12, abs=1e-12)
    shooting.close()


def test_standing_physics_of_the_terms(model):
    """Standing still, feet flat at the static penetration: the floor carries the body weight,
    half on each foot, so the GRF term is 2 (1/2)^4 / 2 = 1/16; equal activations a give
    eps1 = (n - 1) a^2; joints at rest do no work (eps2 = 0)."""
    shooting, parts, w, (tf, states, controls) = problem_and_point(model, effort="activation", activation=0.2, vx=0.0,
                                                                   swing=0.0)
    grf = direct(model, states, controls)["grf"] / body_weight(model)
    np.testing.assert_allclose(grf.sum(axis=1), 1.0, rtol=0.02)
    np.testing.assert_allclose(grf[:, 0], grf[:, 1], rtol=1e-6)
    values = terms.term_values(parts, shooting, w)
    assert values["grf"] == pytest.approx(1 / 16, rel=0.08)
    assert values["effort"] == pytest.approx((N - 1) * 0.2 ** 2, rel=1e-12)
    standing = terms.JointWorkEffort(shooting.problem)
    moving = states.copy()
    moving[:, 0] = np.linspace(0, 0.3, N)  # eps2 divides by the step length
    sym = ca.MX.sym("w", shooting.n_var)
    value = float(ca.Function("e2", [sym], [standing.expression(shooting.variables(sym))])(
        shooting.scale(shooting.pack(tf, moving, controls))))
    assert value == pytest.approx(0.0, abs=1e-12)
    shooting.close()


def test_grf_term_gradient_matches_its_differences(model):
    """The GRF term's gradient (readout Jacobians through CasADi) against central differences
    of the term's value along a random direction."""
    shooting, parts, w, _ = problem_and_point(model, swing=1.0)
    sym = ca.MX.sym("w", shooting.n_var)
    term = parts["grf"].expression(shooting.variables(sym))
    f = ca.Function("f", [sym], [term, ca.gradient(term, sym)])
    direction = np.random.default_rng(1).standard_normal(shooting.n_var) * 1e-5
    direction[0] = 0.0
    gradient = np.asarray(f(w)[1]).ravel()
    difference = (float(f(w + direction)[0]) - float(f(w - direction)[0])) / 2
    assert gradient @ direction == pytest.approx(difference, rel=1e-4)
    shooting.close()


def test_declaration_speed_bounds_and_weights(model):
    problem, parts = walking.declare(model, n_nodes=N, substeps=1, step_length=0.7, effort="activation",
                                     weights=(1, 0, 1))
    assert problem.final_time_bounds == walking.STEP_TIME
    (speed,) = problem.trajectory_constraints
    assert speed.lower == pytest.approx([walking.SPEED]) and speed.upper == pytest.approx([walking.SPEED])
    assert [type(t).__name__ for _, t in problem.objectives] == ["ActivationEffort", "VerticalGrfTerm"]
    assert set(parts) == {"effort", "trunk", "grf"}
    assert problem.periodicity and problem.state_upper[0, 0] == problem.state_lower[0, 0] == 0.0
    with pytest.raises(ValueError, match="weights"):
        walking.declare(model, n_nodes=N, substeps=1, step_length=0.7, effort="activation", weights=(0, 0, 0))
    with pytest.raises(ValueError, match="unknown effort"):
        walking.declare(model, n_nodes=N, substeps=1, step_length=0.7, effort="fatigue", weights=(1, 0, 0))


def test_weights_and_cases_parsing():
    assert walking.parse_weights("1,0,1") == (1.0, 0.0, 1.0)
    for bad in ("1,0", "1,nan,0", "0,0,0", "a,b,c", "1,-1,0"):
        with pytest.raises(ValueError, match="--weights"):
            walking.parse_weights(bad)
    assert len(walking.chosen_cases(None)) == 12
    assert walking.chosen_cases("metabolic_111,activation_100") == [("activation", (1.0, 0.0, 0.0)),
                                                                    ("metabolic", (1.0, 1.0, 1.0))]
    with pytest.raises(ValueError, match="walking_101"):
        walking.chosen_cases("walking_101")


@pytest.mark.parametrize("argv, message", [
    (["--all", "--effort", "activation"], "drop --effort"),
    (["--effort", "activation"], "give --effort and --weights"),
    (["--effort", "activation", "--weights", "1,0"], "--weights"),
    (["--effort", "activation", "--weights", "1,0,0", "--workers", "2"], "are for --all"),
    (["--effort", "activation", "--weights", "1,0,0", "--cases", "activation_100"], "--cases"),
    (["--effort", "activation", "--weights", "1,0,0", "--rounds", "0"], "rounds >= 1 (--rounds), got 0"),
])
def test_bad_command_lines_fail_before_any_work(tmp_path, capsys, argv, message):
    assert main(["walking", "--quick", "--out", str(tmp_path / "w"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "w" / "walk").exists()


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("walking")
    assert main(["walking", "--quick", "--effort", "metabolic", "--weights", "1,1,1", "--out", str(out)]) == 0
    return out, json.loads((out / "summary.json").read_text())


def test_quick_run_meets_the_linear_constraints_and_reports(quick_run, model):
    """The quick variant (12 nodes, one iteration: not an optimum) of the metabolic criterion:
    its end meets the prescribed speed and the periodicity (the projection's linear constraints),
    the replay's floor never pulls and friction stays in the cone, the rate is physiological, and
    the summary has every field the issue names, with units."""
    out, s = quick_run
    assert s["speed"] == pytest.approx(walking.SPEED, abs=1e-6)
    assert s["periodicity_violation"] < 1e-6
    assert s["stride_frequency"] == pytest.approx(0.5 / s["step_time"])
    assert walking.STEP_TIME[0] <= s["step_time"] <= walking.STEP_TIME[1]
    # the floor pulls only through eq. 5.8's 1 N/m term (a foot just above it), and friction leaves
    # the cone only there (the cone of a pulling floor is empty)
    audit = s["audit"]
    assert audit["min_vertical_grf_n"] > -1.0 and audit["max_friction_cone_excess_n"] < 1.0
    assert audit["impulse_beyond_friction_cone_bw_s"] < 1e-3  # 0.7 N s over the step, from that term alone
    assert energy.BASAL_RATE * 0.5 < s["metabolic_rate"] < 20.0
    assert s["trunk_excursion"] == pytest.approx(s["trunk_angle_range"][1] - s["trunk_angle_range"][0])
    for key in ("stride_length", "stride_frequency", "peak_grf_bw", "metabolic_rate", "trunk_excursion", "feasible",
                "periodicity_violation", "iterations", "wall_time", "max_continuity_violation", "active_bounds"):
        assert key in s
    assert {"effort", "trunk", "grf"} <= set(s["objective_terms"]["end"]) and s["units"]["metabolic_rate"]
    assert set(walking.MEASURES) <= set(s["units"])  # every gait measure says its unit
    sol = read_solution(out / "solution.npz")
    assert len(sol["t"]) == walking.QUICK.nodes
    assert all((out / f).is_file() for f in ("fig4-6_kinematics_kinetics.png", "fig4-7_activations.png",
                                             "stick_figure.png"))


def test_quick_sweep_resumes_the_chain_and_tabulates(quick_run, capsys):
    """--all on the same folder with --resume reads the walk stage back (and the start's
    restorations) and runs the chosen case on the sweep runner; the table has its row, the overview
    figures are drawn.  No restoration or IPOPT iteration (each costs a Jacobian, 40-60 s here):
    the sweep's path and records are tested, the quick run above tests a solve's."""
    out, single = quick_run
    argv = ["walking", "--quick", "--all", "--cases", "activation_101", "--resume", "--iterations", "0",
            "--restoration-iterations", "0", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "walking: walk stage read from" in printed
    # the quick start ends infeasible, so it is continued from its end (its restorations read back)
    assert "start continuation: 1 of 1 steps read from" in printed
    summary = json.loads((out / "summary.json").read_text())
    (row,) = summary["runs"]
    assert row["name"] == "activation_101" and row["status"] == "ok", row
    assert row["weights"] == [1.0, 0.0, 1.0] and row["stride_frequency"] > 0
    case = json.loads((out / "runs" / "activation_101" / "summary.json").read_text())
    assert case["speed"] == pytest.approx(walking.SPEED, abs=1e-6) and case["iterations"] == 0
    # the figures are named as files in their folder, so a results folder can move
    assert {"fig4-1_stride.png", "fig4-2_kinematics_kinetics.png", "fig4-8_metabolic_rate.png"} <= set(summary["figures"])
    assert case["figures"] and all((out / "runs" / "activation_101" / f).is_file() for f in case["figures"])
    assert all((out / f).is_file() for f in summary["figures"])
    start = read_solution(out / "start" / "solution.npz")  # the case started from the start stage as continued
    assert case["objective_terms"]["start"]["trunk"] == pytest.approx(
        np.mean(np.degrees(start["qpos"][:, 2]) ** 2), rel=1e-9)
    assert single["effort"] == "metabolic" and case["effort"] == "activation"
    # --tabulate reads the recorded case back, whatever its settings, and runs nothing
    argv = ["walking", "--all", "--tabulate", "--cases", "activation_101", "--max-wall-time", "5", "--out", str(out)]
    assert main(argv) == 0
    tabulated = json.loads((out / "summary.json").read_text())
    assert "stage read from" not in capsys.readouterr().out and tabulated["tabulated"] is True
    assert tabulated["runs"] == summary["runs"] and row["max_wall_time"] == walking.QUICK.max_wall_time
    assert row["projection_time"] == walking.QUICK.projection_time and row["optimiser"] == "ipopt"
    assert row["rounds"] == 1
    with pytest.raises(ValueError, match="no record of \\['metabolic_111'\\]"):
        walking.recorded_cases(out, walking.chosen_cases("activation_101,metabolic_111"))


def walking_start_transcription(*, threads: int):
    """(start, guess, shooting): the feasible 50-node start of ``results/walking`` and the activation-effort
    (1,0,0) problem transcribed at the start's own RK4 steps."""
    from gait_envs.optimizers import solution_guess, solution_substeps

    start = read_solution("results/walking/start/solution.npz")
    guess = solution_guess(start)
    shooting = MultipleShooting(walking._factory(
        walking.walking_model(), effort="activation", weights=(1.0, 0.0, 0.0),
        step_length=float(start["qpos"][-1, 0] - start["qpos"][0, 0]), n_nodes=len(guess.states),
        substeps=solution_substeps(start), final_time_max=walking.STEP_TIME[1]), threads=threads)
    return start, guess, shooting


def test_the_projection_after_ipopt_keeps_its_deadline(tmp_path, monkeypatch):
    """With ``projection_time`` spent, no Newton or restoration iteration runs on IPOPT's last iterate
    (the feasible 50-node start of ``results/walking`` with one node moved by 1 mm, handed back by a
    stand-in for IPOPT): the run ends at its feasible start, says so, and the time after IPOPT stays
    bounded."""
    from dataclasses import replace

    from gait_envs.optimizers import SolveResult

    start, guess, shooting = walking_start_transcription(threads=1)
    z = shooting.unscale(shooting.check_guess(guess))
    z[1 + 3 * shooting.nx:1 + 3 * shooting.nx + 2] += 1e-3  # node 3's x and y
    last = shooting.scale(z)
    handed, linearised = [], []

    def ipopt_stand_in(shooting_, guess_, options, **kwargs):
        handed.append(options.max_iterations)
        return SolveResult(w=last, status="Maximum_Iterations_Exceeded", success=False, iterations=1, objective=0.0,
                           max_defect=1e-3, max_violation=1e-3, wall_time=0.0, history=[], last_w=last, candidates=[])

    def jacobian_matrix(w):
        linearised.append(1)
        return MultipleShooting.jacobian_matrix(shooting, w)

    monkeypatch.setattr(max_speed, "solve", ipopt_stand_in)
    monkeypatch.setattr(shooting, "jacobian_matrix", jacobian_matrix)
    settings = replace(walking.WalkingSettings(), projection_time=1e-9).chain()
    sol, info = max_speed.optimise_stage(shooting, guess, settings=settings, iterations=1, folder=tmp_path, label="t",
                                         solver=walking.SOLVER)
    shooting.close()
    assert handed == [1] and not linearised  # IPOPT was asked for its iteration; nothing was linearised after it
    assert info["end"] == "restoration" and info["feasible"] and info["projection_deadline_passed"]
    assert np.allclose(sol["qpos"], start["qpos"], rtol=0, atol=1e-12) and info["max_defect"] <= max_speed.PROJECTION_TOLERANCE
    with pytest.raises(ValueError, match="projection_time"):
        replace(walking.QUICK, projection_time=0.0)


def test_feasible_slp_lowers_the_effort_of_the_start_and_stays_on_the_constraints(tmp_path):
    """``optimiser="fslp"`` on the real 50-node start of ``results/walking`` (activation effort, eq. 4.4): one
    LP step, projected, lowers the objective by most of what the LP predicted, and the end meets the continuity,
    speed and periodicity constraints to the projection tolerance with nothing projected after it.  A bad
    optimiser is refused by name, in the settings and on the command line."""
    from dataclasses import replace

    start, guess, shooting = walking_start_transcription(threads=2)
    before = max_speed._objective(shooting, shooting.check_guess(guess))
    settings = replace(walking.WalkingSettings(), optimiser="fslp")
    sol, info = max_speed.optimise_stage(shooting, guess, settings=settings.chain(), iterations=1, folder=tmp_path,
                                         label="t", solver=walking.SOLVER, optimiser=settings.optimiser,
                                         ascent=walking.FSLP)
    shooting.close()
    assert info["end"] == "fslp" and info["feasible"] and info["fslp"]["steps"] == 1
    assert info["max_defect"] <= max_speed.PROJECTION_TOLERANCE and info["max_violation"] <= max_speed.PROJECTION_TOLERANCE
    fall = before - info["objective"]
    assert fall > 0 and fall >= 0.5 * -info["fslp"]["predicted"], (fall, info["fslp"])
    assert (sol["qpos"][-1, 0] - sol["qpos"][0, 0]) / sol["t"][-1] == pytest.approx(walking.SPEED, abs=1e-6)
    with pytest.raises(ValueError, match="WalkingSettings.optimiser"):
        replace(walking.QUICK, optimiser="snopt")


def test_an_unknown_optimiser_is_refused_on_the_command_line(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["walking", "--quick", "--effort", "activation", "--weights", "1,0,0", "--optimiser", "snopt",
              "--out", str(tmp_path / "w")])
    assert "invalid choice: 'snopt'" in capsys.readouterr().err
    assert not (tmp_path / "w").exists()


def test_rounds_go_on_from_each_end_with_walkings_own_solver(tmp_path, monkeypatch):
    """``--rounds``: each run starts from the last one's end with walking's IPOPT options and FSLP radius
    (not the sprint's) and ``max_wall_time`` each, records its J as ``objective`` (no ``speed``: J is not
    one), and a resume with more rounds reads the recorded ones back and goes on from the last.  The
    optimiser is replaced by one that lowers t_f by 1 % (the ascent itself is tested above)."""
    from dataclasses import replace
    from functools import partial

    from gait_envs.optimizers import Guess, solution_arrays, solution_guess

    start = read_solution("results/walking/start/solution.npz")
    model = walking.walking_model()
    build = partial(walking._factory, model, effort="activation", weights=(1.0, 0.0, 0.0),
                    step_length=float(start["qpos"][-1, 0] - start["qpos"][0, 0]))
    seen = []

    def optimiser(shooting, guess, *, settings, iterations, folder, label, wall_time, solver, optimiser, ascent,
                  objectives=None, infeasible=(), **_):
        seen.append((label, folder.name, guess.final_time, wall_time, solver, ascent, iterations, optimiser))
        shorter = Guess(0.99 * guess.final_time, guess.states, guess.controls)
        k = int(folder.name[5:])  # the round
        objective = 1.0 - 0.1 * k if objectives is None else objectives[k - 1]
        info = {"objective": objective, "status": "wall time", "iterations": 3, "feasible": k not in infeasible,
                "ipopt_converged": False, "fslp": None, **max_speed.step_record(shooting, shorter),
                "wall_time": 10.0}
        return solution_arrays(shooting, shooting.scale(shooting.pack(shorter.final_time, shorter.states,
                                                                       shorter.controls))), info

    monkeypatch.setattr(max_speed, "optimise_stage", optimiser)
    settings = replace(walking.WalkingSettings(), rounds=2, max_wall_time=120.0, iterations=7)
    guess = solution_guess(start)
    sol, info = walking.run_rounds(model, guess, build, settings=settings, folder=tmp_path, threads=1, resume=False,
                                   label="activation_100")
    assert [s[:2] for s in seen] == [("activation_100 round 1", "round1"), ("activation_100 round 2", "round2")]
    assert all(s[3:] == (120.0, walking.SOLVER, walking.FSLP, 7, "ipopt") for s in seen)
    assert walking.SOLVER.hessian == "limited-memory" and walking.FSLP.radius != max_speed.FSLP.radius
    assert seen[1][2] == pytest.approx(0.99 * guess.final_time)
    assert [r["objective"] for r in info["rounds"]] == [pytest.approx(0.9), pytest.approx(0.8)]
    assert all("speed" not in r for r in info["rounds"]) and info["iterations"] == 6
    assert sol["t"][-1] == pytest.approx(0.99 ** 2 * guess.final_time)

    seen.clear()
    _, info3 = walking.run_rounds(model, guess, build, settings=replace(settings, rounds=3), folder=tmp_path,
                                  threads=1, resume=True, label="activation_100")
    assert [s[1] for s in seen] == ["round3"] and seen[0][2] == pytest.approx(sol["t"][-1])
    assert len(info3["rounds"]) == 3
    assert max_speed.rounds_finished(info3, 3) and not max_speed.rounds_finished(info3, 4)
    assert info3["end_round"] == 3

    seen.clear()  # a round worse than an earlier one (its re-seat cost more than it gained): the end is the best
    monkeypatch.setattr(max_speed, "optimise_stage", partial(optimiser, objectives=[0.9, 0.95, 0.97]))
    best, worse = walking.run_rounds(model, guess, build, settings=replace(settings, rounds=3),
                                     folder=tmp_path / "worse", threads=1, resume=False, label="activation_100")
    assert worse["end_round"] == 1 and worse["objective"] == 0.9 and len(worse["rounds"]) == 3
    assert best["t"][-1] == pytest.approx(0.99 * guess.final_time)  # round 1's end ...
    assert seen[2][2] == pytest.approx(0.99 ** 2 * guess.final_time)  # ... though round 3 went on from round 2's

    seen.clear()  # an infeasible round stops the rounds, and the end is the best feasible one before it
    monkeypatch.setattr(max_speed, "optimise_stage", partial(optimiser, infeasible=(2,)))
    _, stopped = walking.run_rounds(model, guess, build, settings=replace(settings, rounds=3),
                                    folder=tmp_path / "infeasible", threads=1, resume=False, label="activation_100")
    assert len(seen) == 2 and stopped["feasible"] and stopped["end_round"] == 1
    with pytest.raises(ValueError, match="rounds >= 1"):
        replace(walking.QUICK, rounds=0)


def test_mechanical_rate_of_the_fine_replay_is_eq_4_5s_effort_times_the_speed():
    """The summaries' mechanical rate (``step_measures``: the fine replay, every sample) and the objective's eps2
    (eq. 4.5: the nodes, the trapezoid rule, |p| smoothed) measure the same joint work: rate = eps2 x speed on a
    committed mechanical-effort run, within 1 % (its start's eps2 is 25 % higher, so a rate of the wrong step fails)."""
    run = "results/walking-s20/runs/mechanical_100"
    sol = read_solution(f"{run}/solution.npz")
    with open(f"{run}/summary.json") as f:
        eps2 = json.load(f)["objective_terms"]["end"]["effort"]  # J/(kg m)
    walk_model = walking.walking_model()
    measures = step_measures(walk_model, sol, replay(walk_model, sol, max_speed.REPLAY_SUBSTEPS))
    assert measures["speed"] == pytest.approx(walking.SPEED, rel=1e-6)
    assert measures["mechanical_rate"] == pytest.approx(eps2 * measures["speed"], rel=1e-2)
