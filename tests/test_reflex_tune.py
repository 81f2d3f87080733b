"""The reflex walker's parameter search: the gait targets' cost, parallel walks, resume checks."""
from __future__ import annotations

import numpy as np
import pytest

from gait_envs.io import read_json
from gait_envs.studies import reflex_tune
from gait_envs.studies.reflex_tune import gait_cost, goal_cost, search


def test_gait_cost_is_zero_on_target_and_one_per_scaled_miss():
    on_target = dict(speed=1.3, stride_frequency=reflex_tune.STRIDE_FREQUENCY, peak_grf_bw=1.2, knee_max=-0.1)
    assert gait_cost(**on_target) == 0.0
    assert gait_cost(**on_target | {"speed": 1.2 - reflex_tune.SPEED_SCALE}) == pytest.approx(1.0)
    assert gait_cost(**on_target | {"speed": 1.4 + 2 * reflex_tune.SPEED_SCALE}) == pytest.approx(4.0)
    assert gait_cost(**on_target | {"stride_frequency": 1.1 * reflex_tune.STRIDE_FREQUENCY}) == pytest.approx(1.0)
    assert gait_cost(**on_target | {"peak_grf_bw": reflex_tune.MAX_PEAK_GRF + reflex_tune.GRF_SCALE}) == pytest.approx(1.0)
    assert gait_cost(**on_target | {"knee_max": reflex_tune.KNEE_SCALE}) == pytest.approx(1.0)
    # the walker as it was (1.10 m/s, 0.68 Hz, 2.83 BW, knee +10.4 deg) misses by a cost of 53.6
    assert gait_cost(1.104, 0.682, 2.831, np.radians(10.4)) == pytest.approx(3.69 + 8.39 + 28.34 + 13.18, rel=1e-3)


def test_clearance_term_costs_each_swing_below_the_target_toe_height():
    on_target = dict(speed=1.3, stride_frequency=reflex_tune.STRIDE_FREQUENCY, peak_grf_bw=1.2, knee_max=-0.1)
    clear = reflex_tune.CLEARANCE
    assert gait_cost(**on_target, swing_clearance=[clear, clear + 0.02]) == 0.0
    # one swing of two a scale short, the other two scales: mean of 1 and 4
    scale = reflex_tune.CLEARANCE_SCALE
    assert gait_cost(**on_target, swing_clearance=[clear - scale, clear - 2 * scale]) == pytest.approx(2.5)
    # the walker of session 8 scuffs 11 mm into the floor in every swing: 4.2**2 = 17.64 each
    assert gait_cost(**on_target, swing_clearance=[-0.011] * 3) == pytest.approx(((clear + 0.011) / scale) ** 2)


def test_goal_cost_is_free_inside_the_bands_and_one_per_scaled_miss_outside():
    """The "goals" objective: issue 13's goals as bands with margins (SF within 8 % of 0.96 Hz,
    peak GRF at most 1.45 BW), so a stride frequency inside its band costs nothing."""
    sf = reflex_tune.STRIDE_FREQUENCY
    inside = dict(speed=1.25, stride_frequency=0.93 * sf, peak_grf_bw=1.44, knee_max=-0.1, swing_clearance=[0.02])
    assert goal_cost(**inside) == 0.0 and gait_cost(**inside) > 0.2  # gait_cost charges the 7 % SF miss
    edge = (1 - reflex_tune.SF_BAND - reflex_tune.SF_BAND_SCALE) * sf
    assert goal_cost(**inside | {"stride_frequency": edge}) == pytest.approx(1.0)
    grf = reflex_tune.GOAL_PEAK_GRF + 2 * reflex_tune.GOAL_GRF_SCALE
    assert goal_cost(**inside | {"peak_grf_bw": grf}) == pytest.approx(4.0)
    assert goal_cost(**inside | {"speed": 1.4 + reflex_tune.SPEED_SCALE}) == pytest.approx(1.0)
    # the packaged walker's 1.71 BW costs (0.26 / 0.05)^2 = 27 here, 0.71 under "gait"
    assert goal_cost(1.247, 0.917, 1.71, -0.1) == pytest.approx(27.04, rel=1e-3)


def test_a_walk_without_two_strides_scores_as_a_fall():
    """0.3 s walks: too short for two strides, scored as a fall (time walked - FALL_PENALTY)."""
    from gait_envs.models import MUSCULO_BIPED, load_model
    from gait_envs.controllers.reflex import load_params

    record = reflex_tune.gait_score(load_model(MUSCULO_BIPED), load_params(), 0.3)
    assert not record["fell"] and record["walked"] == pytest.approx(0.3, abs=2e-3)
    assert record["score"] == pytest.approx(-reflex_tune.FALL_PENALTY + record["walked"])


def test_parallel_search_gives_the_serial_records_and_refuses_other_settings(tmp_path):
    serial = search(budget=3, out=tmp_path / "one", eval_time=0.2, seed=1, objective="distance", workers=1)
    parallel = search(budget=3, out=tmp_path / "two", eval_time=0.2, seed=1, objective="distance", workers=2)
    assert read_json(tmp_path / "one" / "search.json")["evaluations"] == \
        read_json(tmp_path / "two" / "search.json")["evaluations"]
    assert serial == parallel
    with pytest.raises(ValueError, match="objective"):
        search(budget=4, out=tmp_path / "one", eval_time=0.2, seed=1, objective="gait")
    with pytest.raises(ValueError, match="unknown objective"):
        search(budget=4, out=tmp_path / "three", eval_time=0.2, seed=1, objective="beauty")
    with pytest.raises(ValueError, match="method"):
        search(budget=4, out=tmp_path / "one", eval_time=0.2, seed=1, objective="distance", method="cma")


def test_cma_search_resumes_with_the_same_samples(tmp_path):
    """A CMA-ES search stopped after one generation and resumed writes the walks of an
    uninterrupted one (its distribution is saved after each generation)."""
    popsize = 4 + int(3 * np.log(len(reflex_tune.TUNED)))
    whole = search(budget=1 + 2 * popsize, out=tmp_path / "whole", eval_time=0.1, seed=2, objective="distance",
                   method="cma", sigma=0.3)
    search(budget=1 + popsize, out=tmp_path / "parts", eval_time=0.1, seed=2, objective="distance",
           method="cma", sigma=0.3)
    resumed = search(budget=1 + 2 * popsize, out=tmp_path / "parts", eval_time=0.1, seed=2, objective="distance",
                     method="cma", sigma=0.3)
    a, b = (read_json(tmp_path / d / "search.json") for d in ("whole", "parts"))
    assert len(a["evaluations"]) == 1 + 2 * popsize and a["evaluations"] == b["evaluations"]
    assert a["cma"] == b["cma"] and a["cma"]["generation"] == 2
    assert whole == resumed


def test_cma_search_killed_mid_generation_resumes_without_logging_a_walk_twice(tmp_path, monkeypatch):
    """A generation's walks and the distribution they update are written together: a search
    stopped after a generation's walks but before its update resumes with that generation's
    samples and logs each walk once, as an uninterrupted search does."""
    from gait_envs.optimizers import cmaes

    popsize = 4 + int(3 * np.log(len(reflex_tune.TUNED)))
    kwargs = dict(eval_time=0.1, seed=3, objective="distance", method="cma", sigma=0.3)
    search(budget=1 + popsize, out=tmp_path / "whole", **kwargs)
    tell = cmaes.CMAES.tell

    def killed(self, *args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(cmaes.CMAES, "tell", killed)
    with pytest.raises(KeyboardInterrupt):
        search(budget=1 + popsize, out=tmp_path / "killed", **kwargs)
    assert len(read_json(tmp_path / "killed" / "search.json")["evaluations"]) == 1  # only the start walk
    monkeypatch.setattr(cmaes.CMAES, "tell", tell)
    search(budget=1 + popsize, out=tmp_path / "killed", **kwargs)
    a, b = (read_json(tmp_path / d / "search.json") for d in ("whole", "killed"))
    assert len(b["evaluations"]) == 1 + popsize and a["evaluations"] == b["evaluations"]
    assert a["cma"] == b["cma"]


def test_walk_steps_must_divide_the_control_period():
    from gait_envs.controllers.reflex import control_substeps

    assert control_substeps(1e-4) == 10 and control_substeps(2.5e-4) == 4
    for bad in (0.0015, 0.002, 0.0, float("nan")):
        with pytest.raises(ValueError, match="does not divide the control period"):
            control_substeps(bad)


def test_search_records_its_start_and_refuses_to_resume_from_another(tmp_path):
    """The log keeps the start values its deltas are from: the first walk is the start itself,
    and resuming without the same ``start`` names the parameter that differs."""
    search(budget=1, out=tmp_path, eval_time=0.1, seed=0, objective="distance", start={"G_SOL": 1.3})
    log = read_json(tmp_path / "search.json")
    assert log["start"]["G_SOL"] == 1.3 and set(log["start"]) == set(reflex_tune.TUNED)
    assert log["best"]["params"]["G_SOL"] == 1.3
    with pytest.raises(ValueError, match="G_SOL"):
        search(budget=2, out=tmp_path, eval_time=0.1, seed=0, objective="distance")
