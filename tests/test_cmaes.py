"""CMA-ES (optimizers.cmaes): it finds known minima, its samples are reproducible, its state resumes."""
from __future__ import annotations

import numpy as np
import pytest

from gait_envs.optimizers.cmaes import CMAES


def run(es: CMAES, f, generations: int) -> CMAES:
    for _ in range(generations):
        x = es.ask()
        es.tell(x, [f(row) for row in x])
    return es


def run_to(es: CMAES, f, tolerance: float, budget: int) -> tuple[CMAES, int]:
    """Generations until f(mean) < tolerance (or the budget): the count, not one generation's
    value, is what a rounding difference between numpy builds cannot move across a threshold."""
    for generation in range(1, budget + 1):
        x = es.ask()
        es.tell(x, [f(row) for row in x])
        if f(es.mean) < tolerance:
            return es, generation
    return es, budget + 1


def test_minimises_an_ill_conditioned_ellipsoid():
    """f = sum (10^(2i/(n-1)) (x_i - 1))^2 in 8-D: condition 1e4, minimum 0 at x = 1; CMA-ES
    learns the axes' scales and reaches it from x = 0 (seeds 0-7 take 299-336 generations to
    1e-10; a fixed-step ES would not in this budget)."""
    n = 8
    scale = 10.0 ** (2 * np.arange(n) / (n - 1))
    f = lambda x: float(np.sum((scale * (x - 1)) ** 2))  # noqa: E731
    es, generations = run_to(CMAES(np.zeros(n), 0.5, seed=3), f, 1e-10, 450)
    assert generations <= 450 and f(es.mean) < 1e-10
    assert np.allclose(es.mean, 1.0, atol=1e-5)
    # the learnt covariance's axes follow the inverse scales: the longest is the first coordinate's
    values, vectors = np.linalg.eigh(es.cov)
    assert abs(vectors[0, -1]) > 0.99


def test_rosenbrock_is_solved():
    f = lambda x: float(np.sum(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2))  # noqa: E731
    es, generations = run_to(CMAES(np.zeros(5), 0.3, seed=0), f, 1e-10, 450)  # seeds 0-7: 242-300
    assert generations <= 450 and f(es.mean) < 1e-10


def test_state_round_trip_gives_the_same_generations():
    f = lambda x: float(np.sum(x ** 2))  # noqa: E731
    es = run(CMAES(np.full(4, 2.0), 1.0, seed=5), f, 3)
    copy = CMAES.from_state(es.state())
    np.testing.assert_array_equal(copy.ask(), es.ask())
    run(es, f, 2), run(copy, f, 2)
    assert copy.state() == es.state()


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="sigma"):
        CMAES(np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="finite vector"):
        CMAES([np.nan, 1.0], 0.1)
    es = CMAES(np.zeros(3), 0.1, popsize=4)
    with pytest.raises(ValueError, match="tell needs"):
        es.tell(es.ask()[:3], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="finite"):
        es.tell(es.ask(), [1.0, np.nan, 0.0, 1.0])
