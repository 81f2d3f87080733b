"""RL agents: train/save/reload/evaluate round trips, determinism, resume, the
comparison table, the gait metrics' physics, and bad input."""
from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import mujoco
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from gait_envs.agents import compare, config, evaluate, metrics, train  # noqa: E402
from gait_envs.io import read_json, read_solution, write_json, write_solution  # noqa: E402
from gait_envs.models import SLIP_BIPED, load_model  # noqa: E402

ENV = "Sprint20m-v0"
TINY_STEPS = {"ppo": 1024, "sac": 600}


def tiny_config() -> config.EnvConfig:
    """The Sprint20m-v0 config with small rollouts, early SAC updates and frequent saves."""
    base = config.config_for(ENV)
    return dataclasses.replace(
        base, eval_freq=512, checkpoint_freq=512, eval_episodes=2,
        ppo=dataclasses.replace(base.ppo, rollout_steps=512, batch_size=128, n_epochs=2),
        sac=dataclasses.replace(base.sac, learning_starts=200, batch_size=64, net_arch=(64, 64)),
    )


_TRAINED: dict[str, tuple] = {}


def _trained(algo: str, tmp_path_factory) -> tuple:
    """(algo, folder, run info) of a tiny run, trained once per module."""
    if algo not in _TRAINED:
        out = tmp_path_factory.mktemp(algo) / "run"
        info = train.train(env_id=ENV, algo=algo, timesteps=TINY_STEPS[algo], seed=3, out=out, config=tiny_config())
        _TRAINED[algo] = (algo, out, info)
    return _TRAINED[algo]


@pytest.fixture(scope="module", params=["ppo", "sac"])
def trained(request, tmp_path_factory):
    return _trained(request.param, tmp_path_factory)


def test_train_writes_model_curve_and_checkpoint(trained):
    algo, out, info = trained
    assert info["complete"] and info["env_steps"] == TINY_STEPS[algo]
    assert (out / "model.zip").is_file() and (out / "model_vecnormalize.pkl").is_file()
    curve = read_json(out / "learning_curve.json")["evaluations"]
    assert [e["env_steps"] for e in curve] == sorted(e["env_steps"] for e in curve)
    assert curve[-1]["env_steps"] == TINY_STEPS[algo]
    latest = read_json(out / "checkpoints" / "latest.json")
    assert (out / "checkpoints" / f"{latest['name']}.zip").is_file()
    assert not list(out.rglob(".*tmp*")), "temp files left behind"
    assert list((out / "sb3").glob("from_*/progress.csv"))


def test_evaluation_is_physical_and_reproducible(trained, tmp_path):
    algo, out, _ = trained
    first = evaluate.evaluate(out, episodes=2, seed=5, out=tmp_path / "a")
    again = evaluate.evaluate(out, episodes=2, seed=5, out=tmp_path / "b")
    assert first["per_episode"] == again["per_episode"]
    for ep in first["per_episode"]:
        assert ep["return"] == pytest.approx(sum(ep["reward_terms"].values()), abs=1e-9)
        assert ep["duration"] == pytest.approx(0.025 * ep["env_steps"])
    sol = read_solution(tmp_path / "a" / "solution.npz")
    # the forward reward is the trunk COM advance (weight 1/m): its sum is the COM displacement
    model = load_model(SLIP_BIPED)
    data = mujoco.MjData(model)
    trunk = model.body("trunk").id
    com_x = []
    for i in (0, -1):
        data.qpos[:], data.qvel[:] = sol["qpos"][i], sol["qvel"][i]
        mujoco.mj_forward(model, data)
        com_x.append(data.xipos[trunk][0])
    if np.all(np.isfinite(sol["qpos"][-1])):
        assert first["per_episode"][0]["reward_terms"]["forward"] == pytest.approx(com_x[1] - com_x[0], abs=1e-9)
    # re-simulating one interval with plain mujoco reproduces the next node
    k = min(3, len(sol["ctrl"]) - 1)
    data.qpos[:], data.qvel[:], data.ctrl[:] = sol["qpos"][k], sol["qvel"][k], sol["ctrl"][k]
    mujoco.mj_step(model, data, nstep=int(round((sol["t"][k + 1] - sol["t"][k]) / sol["timestep"][k])))
    np.testing.assert_allclose(data.qpos, sol["qpos"][k + 1], atol=1e-12)


def test_same_seed_same_training(tmp_path):
    cfg = tiny_config()
    results = []
    for name in ("a", "b"):
        train.train(env_id=ENV, algo="ppo", timesteps=512, seed=11, out=tmp_path / name, config=cfg)
        results.append(evaluate.evaluate(tmp_path / name, episodes=1, seed=0)["per_episode"])
    assert results[0] == results[1]


def test_resume_continues_to_the_target(tmp_path):
    cfg = tiny_config()
    out = tmp_path / "run"
    train.train(env_id=ENV, algo="ppo", timesteps=1024, seed=2, out=out, config=cfg)
    info = train.train(env_id=ENV, algo="ppo", timesteps=2048, seed=2, out=out, resume=True, config=cfg)
    assert info["env_steps"] == 2048
    steps = [e["env_steps"] for e in read_json(out / "learning_curve.json")["evaluations"]]
    assert steps == [512, 1024, 1536, 2048]
    with pytest.raises(ValueError, match="sac run|ppo run"):
        train.train(env_id=ENV, algo="sac", timesteps=4096, seed=2, out=out, resume=True, config=cfg)


def test_gait_metrics_obey_impulse_momentum(trained, tmp_path):
    """Net GRF impulses equal the whole body's momentum change (gravity included)."""
    _, out, _ = trained
    evaluate.evaluate(out, episodes=1, seed=1, out=tmp_path)
    sol = read_solution(tmp_path / "solution.npz")
    samples = metrics.replay(sol)
    last = len(sol["t"]) - 1
    while not np.all(np.isfinite(sol["qvel"][last])):
        last -= 1
    sol = {k: (v[: last + 1] if k in ("t", "qpos", "qvel", "act") else v[:last] if k in ("ctrl", "timestep") else v)
           for k, v in sol.items()}
    gait = metrics.gait_metrics(sol, distance=100.0)
    model = load_model(SLIP_BIPED)
    data = mujoco.MjData(model)
    momentum = []
    for i in (0, -1):
        data.qpos[:], data.qvel[:] = sol["qpos"][i], sol["qvel"][i]
        mujoco.mj_forward(model, data)
        mujoco.mj_subtreeVel(model, data)
        momentum.append(data.subtree_linvel[0].copy())
    mass, weight = model.body_subtreemass[0], float(samples["body_weight"])
    dp = (momentum[1] - momentum[0]) * mass / weight  # BW s
    duration = sol["t"][-1] - sol["t"][0]
    assert gait["net_horizontal_impulse_bw_s"] == pytest.approx(dp[0], abs=2e-3)
    assert gait["vertical_impulse_bw_s"] - duration == pytest.approx(dp[2], abs=2e-3)


def test_standing_feet_carry_body_weight():
    """Zero actuation at rest: two stances from t = 0 and a vertical impulse of ~1 BW per second."""
    env = gym.make(ENV)
    env.reset(seed=0)
    base = env.unwrapped
    data = base.data
    rows = {"t": [data.time], "qpos": [data.qpos.copy()], "qvel": [data.qvel.copy()], "ctrl": []}
    zero = base.ctrl_to_action(np.zeros(base.model.nu))
    for _ in range(80):
        env.step(zero)
        rows["ctrl"].append(data.ctrl.copy())
        for key in ("qpos", "qvel"):
            rows[key].append(getattr(data, key).copy())
        rows["t"].append(data.time)
    sol = {k: np.array(v) for k, v in rows.items()}
    sol["timestep"] = np.full(len(sol["ctrl"]), base.model.opt.timestep)
    gait = metrics.gait_metrics(sol)
    assert gait["foot_contacts"] == 2 and all(not c["touchdown"] for c in gait["contacts"])
    assert gait["vertical_impulse_bw_s"] == pytest.approx(sol["t"][-1], rel=0.05)
    assert gait["finish_time"] is None


def _jog_like_folder(path, solution, summary):
    write_json(path / "summary.json", summary)
    write_solution(path / "solution.npz", **solution)


def test_compare_table_from_saved_results(trained, tmp_path):
    algo, out, _ = trained
    evaluate.evaluate(out, episodes=2, seed=0)
    sol = read_solution(out / "solution.npz")
    fake = {k: sol[k] for k in ("t", "qpos", "qvel", "ctrl", "timestep", "act")}
    fake["model"] = SLIP_BIPED
    _jog_like_folder(tmp_path / "jog", fake, {"finish_time": 6.5, "wall_time": 1.0})
    result = compare.compare({"jog": tmp_path / "jog", "optimum": tmp_path / "nope", algo: out}, tmp_path / "cmp")
    rows = {r["source"]: r for r in result["rows"]}
    assert rows["jog"]["finish_time"] == 6.5 and rows["jog"]["foot_contacts"] >= 2
    assert any("missing" in n for n in rows["optimum"]["notes"])
    other = "sac" if algo == "ppo" else "ppo"
    assert any("missing" in n for n in rows[other]["notes"])
    assert rows[algo]["env_steps"] == TINY_STEPS[algo]
    table = (tmp_path / "cmp" / "compare.md").read_text()
    assert "| PPO |" in table and "missing" in table
    assert json.loads((tmp_path / "cmp" / "compare.json").read_text())["learning_curves"][algo]
    for png in ("compare.png", "learning_curve.png"):
        assert (tmp_path / "cmp" / png).stat().st_size > 1000


@pytest.mark.parametrize("kwargs, match", [
    ({"env_id": "NoSuchEnv-v0"}, "unknown environment id"),
    ({"env_id": "CartPole-v1"}, "unknown environment id"),
    ({"algo": "dqn"}, "unknown algorithm"),
    ({"timesteps": 0}, "timesteps"),
    ({"timesteps": -5}, "timesteps"),
    ({"n_envs": 0}, "n_envs"),
])
def test_bad_training_input_raises_and_writes_nothing(tmp_path, kwargs, match):
    args = {"env_id": ENV, "algo": "ppo", "timesteps": 100, "seed": 0, "out": tmp_path / "run", **kwargs}
    with pytest.raises(ValueError, match=match):
        train.train(**args)
    assert not (tmp_path / "run").exists()


def test_bad_folders_raise(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("x")
    with pytest.raises(ValueError, match="not empty"):
        train.train(env_id=ENV, algo="ppo", timesteps=100, seed=0, out=tmp_path / "full")
    with pytest.raises(ValueError, match="cannot resume"):
        train.train(env_id=ENV, algo="ppo", timesteps=100, seed=0, out=tmp_path / "empty", resume=True)
    with pytest.raises(ValueError, match="run.json"):
        evaluate.evaluate(tmp_path / "missing")
    assert evaluate.main(["--model", str(tmp_path / "missing")]) == 2
    assert train.main(["--env", ENV, "--algo", "a2c", "--timesteps", "10", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_unknown_gait_envs_id_gets_the_default_config():
    gym.register(id="SprintShort-v0", entry_point="gait_envs.envs.sprint:SprintEnv", kwargs={"distance": 5.0})
    try:
        cfg = config.config_for("SprintShort-v0")
    finally:
        gym.registry.pop("SprintShort-v0")
    assert cfg.env_id == "SprintShort-v0" and cfg.metric == config.DEFAULT.metric
    assert cfg.ppo.kwargs(n_envs=4)["n_steps"] == cfg.ppo.rollout_steps // 4


@pytest.mark.parametrize("env_id", ["MaxSpeed-v0", "Walk-v0"])
def test_musculo_envs_train_and_evaluate_with_their_config(env_id, tmp_path):
    if env_id not in gym.registry:
        pytest.skip(f"{env_id} not registered")
    base = config.config_for(env_id)
    cfg = dataclasses.replace(base, env_kwargs={**base.env_kwargs, "time_limit": 0.3}, eval_freq=256,
                              eval_episodes=1, ppo=dataclasses.replace(base.ppo, rollout_steps=256, n_epochs=1))
    train.train(env_id=env_id, algo="ppo", timesteps=256, seed=0, out=tmp_path / "run", config=cfg)
    result = evaluate.evaluate(tmp_path / "run", episodes=1)
    ep = result["per_episode"][0]
    assert ep["duration"] <= 0.3 + 1e-9 and ep["return"] == pytest.approx(sum(ep["reward_terms"].values()))
    assert np.isfinite(result["summary"]["mean_speed"]) and "mean_reward_terms" in result["summary"]
    sol = read_solution(tmp_path / "run" / "solution.npz")
    assert sol["act"].shape[1] > 0  # muscle states travel with the trajectory


def test_video_of_the_first_episode(tmp_path_factory, tmp_path):
    import os

    if not os.environ.get("MUJOCO_GL"):
        pytest.skip("headless rendering needs MUJOCO_GL=egl or osmesa")
    try:
        mujoco.Renderer(load_model(SLIP_BIPED), 64, 64).close()
    except Exception as exc:  # no GL context on this machine
        pytest.skip(f"rendering unavailable: {exc}")
    _, out, _ = _trained("ppo", tmp_path_factory)
    evaluate.evaluate(out, episodes=1, out=tmp_path, video=tmp_path / "ep.mp4")
    assert (tmp_path / "ep.mp4").stat().st_size > 1000
