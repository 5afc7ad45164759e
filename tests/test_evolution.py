"""The generic GA engine: solves known problems, deterministic, validated."""

from __future__ import annotations

import numpy as np
import pytest

from curiosa.errors import ParameterError
from curiosa.evolution import (
    BitStringProblem,
    GAConfig,
    Problem,
    RealVectorProblem,
    blend_crossover,
    evolve,
    gaussian_mutation,
    one_point_crossover,
    roulette_select,
    saturation,
    tournament_select,
)

C = np.array([0.5, -0.25, 0.1, 0.8])


def _sphere():
    return RealVectorProblem(
        lambda x: -float(np.sum((x - C) ** 2)), dim=4, low=-1.0, high=1.0, sigma=0.1
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_real_valued_maximum_found(seed):
    res = evolve(_sphere(), GAConfig(population=40, generations=120), seed=seed)
    assert np.allclose(res.best, C, atol=0.05)
    assert res.best_fitness > -0.005


def test_onemax_solved_reliably():
    prob = BitStringProblem(lambda b: float(b.sum()), n_bits=40)
    for seed in range(3):
        res = evolve(prob, GAConfig(population=40, generations=150, target=40.0), seed=seed)
        assert res.best_fitness == 40.0
        assert res.stopped == "target"


def test_tournament_selection_also_works():
    prob = BitStringProblem(lambda b: float(b.sum()), n_bits=30)
    res = evolve(prob, GAConfig(population=30, generations=100, selection="tournament"), seed=3)
    assert res.best_fitness >= 29


def test_deterministic_given_seed():
    a = evolve(_sphere(), GAConfig(population=20, generations=15), seed=7)
    b = evolve(_sphere(), GAConfig(population=20, generations=15), seed=7)
    c = evolve(_sphere(), GAConfig(population=20, generations=15), seed=8)
    assert np.array_equal(a.best, b.best)
    assert a.curves() == b.curves()
    assert not np.array_equal(a.best, c.best)


def test_elitism_makes_best_monotone_and_history_complete():
    res = evolve(_sphere(), GAConfig(population=20, generations=25), seed=0)
    best = [h.best for h in res.history]
    assert len(best) == 26
    assert all(b2 >= b1 for b1, b2 in zip(best, best[1:], strict=False))
    assert all(h.mean <= h.best for h in res.history)
    assert res.history_dicts()[0]["index"] == 0


def test_patience_and_callback_stop():
    prob = BitStringProblem(lambda b: 1.0, n_bits=8)  # flat: never improves
    res = evolve(prob, GAConfig(population=10, generations=100, patience=3), seed=0)
    assert res.stopped == "patience" and len(res.history) == 4
    calls = []
    res = evolve(
        _sphere(), GAConfig(population=10, generations=100), seed=0,
        callback=lambda g: calls.append(g.index) or g.index >= 2,
    )
    assert calls == [0, 1, 2] and res.stopped == "callback"


class _Counting(Problem[np.ndarray]):
    """A problem whose genomes collapse to few values: saturation control must fire."""

    def __init__(self):
        self.strengths = []

    def random_genome(self, rng):
        return np.array([int(rng.integers(0, 2))])

    def fitness(self, g):
        return float(g[0])

    def crossover(self, a, b, rng):
        return a.copy(), b.copy()

    def mutate(self, g, rng, strength):
        self.strengths.append(strength)
        return np.array([int(rng.integers(0, 100))])


def test_saturation_control_mutates_all_but_best():
    prob = _Counting()
    res = evolve(prob, GAConfig(population=10, generations=3, mutation_rate=0.0,
                                saturation_strength=5.0), seed=0)
    assert 5.0 in prob.strengths  # the hard mutation happened
    assert res.best_fitness >= 1.0
    assert saturation([1, 1, 2, 3]) == 0.25


def test_initial_population_and_cache():
    prob = _sphere()
    res = evolve(prob, GAConfig(population=10, generations=0), seed=0, initial=[C.copy()])
    assert np.array_equal(res.best, C) and res.best_fitness == 0.0
    assert res.evaluations == 10


def test_operators():
    rng = np.random.default_rng(0)
    a, b = np.zeros(6), np.ones(6)
    c1, c2 = one_point_crossover(a, b, rng)
    assert set(np.unique(c1)) <= {0.0, 1.0} and np.all(c1 + c2 == 1.0)
    assert c1[0] == 0.0 and c1[-1] == 1.0
    d1, d2 = blend_crossover(a, b, rng, alpha=0.0)
    assert np.all((d1 >= 0) & (d1 <= 1))
    m = gaussian_mutation(a, rng, sigma=0.5, rate=0.0, low=-0.1, high=0.1)
    assert np.count_nonzero(m) == 1 and np.all(np.abs(m) <= 0.1)
    f = np.array([0.0, 0.0, 1.0])
    assert set(roulette_select(f, 50, rng)) == {2}
    assert set(roulette_select(np.array([-5.0, -5.0]), 10, rng)) <= {0, 1}
    assert set(tournament_select(np.array([0.0, 1.0]), 20, rng, size=5)) <= {0, 1}


def test_bad_config_raises():
    with pytest.raises(ParameterError):
        GAConfig(population=1)
    with pytest.raises(ParameterError):
        GAConfig(selection="rank")
    with pytest.raises(ParameterError):
        GAConfig(population=5, elite=5)
