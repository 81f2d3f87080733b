"""The reflex walker's robustness study: its cases and its summary, on short walks."""
from __future__ import annotations

import pytest

from gait_envs.controllers.reflex import load_params
from gait_envs.optimizers.sweep import Case, run_sweep
from gait_envs.studies.reflex_robustness import TASK, cases, summarise
from gait_envs.studies.reflex_tune import TUNED


def test_one_case_per_parameter_and_sign():
    made = cases(0.05, 20.0)
    assert len(made) == 2 * len(TUNED)
    base = load_params()
    for case in made:
        (name, value), = case.params["overrides"].items()
        assert value == pytest.approx(base[name] * (1.05 if case.name.endswith("+5pct") else 0.95))


def test_short_walks_are_summarised(tmp_path):
    """Two 0.3 s walks (no fall that early) and one with the trunk thrown back: the fraction counts
    the walks that last the whole duration."""
    made = cases(0.05, 0.3, names=("G_SOL",))
    made.append(Case("leaning_back", {"overrides": {"init_trunk_lean": -0.95}, "duration": 0.3}))
    records = run_sweep(TASK, made, tmp_path, progress=False)
    summary = summarise(records, 0.05, 0.3)
    assert summary["completed"] == 3
    walked = {r["name"]: r["result"] for r in records}
    assert not walked["G_SOL+5pct"]["fell"] and walked["G_SOL+5pct"]["walked"] == pytest.approx(0.3, abs=2e-3)
    assert walked["leaning_back"]["fell"] and walked["leaning_back"]["walked"] < 0.3
    assert summary["fraction_walking"] == pytest.approx(2 / 3)
    assert summary["falls"][0][0] == "leaning_back"


def test_cases_move_from_a_candidate_walker():
    """With ``params`` each case keeps the candidate's other values and moves one of them from the
    candidate's value; an unknown name is refused before any walk."""
    candidate = {"G_SOL": 1.5, "k_p": 4.0}
    made = {c.name: c.params["overrides"] for c in cases(0.05, 20.0, params=candidate)}
    assert made["G_SOL+5pct"] == {"G_SOL": pytest.approx(1.575), "k_p": 4.0}
    assert made["k_p-5pct"] == {"G_SOL": 1.5, "k_p": pytest.approx(3.8)}
    assert made["G_TA+5pct"]["G_TA"] == pytest.approx(load_params()["G_TA"] * 1.05)
    with pytest.raises(ValueError, match="G_SOLEUS"):
        cases(0.05, 20.0, params={"G_SOLEUS": 1.0})
