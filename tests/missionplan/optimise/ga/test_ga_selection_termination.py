import numpy as np
import pytest

from missionplan.optimise.ga import AllOf, AnyOf, MaxGenerations, NoImprovement, StopFlag, TournamentSelection
from missionplan.optimise.ga.selection import tournament_winners


def test_tournament_winners__hand_example():
    fitness = np.array([-5.0, -1.0, -3.0, -1.0])
    entrants = np.array([[0, 2], [2, 0], [3, 1], [1, 3], [0, 0]])
    # ties go to the entrant listed first
    assert tournament_winners(fitness, entrants).tolist() == [2, 2, 3, 1, 0]


def test_tournament__size_one_is_uniform_and_full_size_is_best(rng):
    f = np.arange(10, dtype=float)
    picks = TournamentSelection(1)(f, 5000, rng)
    assert np.bincount(picks, minlength=10).min() > 350
    assert (TournamentSelection(200)(f, 50, rng) == 9).all()


def test_tournament__bad_input(rng):
    with pytest.raises(ValueError, match="NaN"):
        TournamentSelection(2)(np.array([0.0, np.nan]), 3, rng)
    with pytest.raises(ValueError, match="size"):
        TournamentSelection(0)


class _S:
    def __init__(self, generation, hist=()):
        self.generation = generation
        self.best_fitness_history = list(hist)


def test_termination__progress():
    assert MaxGenerations(10).progress(_S(5)) == 0.5
    assert MaxGenerations(10).has_terminated(_S(12))
    flag = [False]
    stop = StopFlag(lambda: flag[0])
    assert stop.progress(_S(0)) == 0.0
    flag[0] = True
    assert stop.has_terminated(_S(0))
    ni = NoImprovement(4)
    assert ni.progress(_S(3, [-9, -5, -5, -5])) == pytest.approx(0.5)
    assert AnyOf(MaxGenerations(10), ni).progress(_S(3, [-9, -5, -5, -5])) == pytest.approx(0.5)
    assert AllOf(MaxGenerations(10), ni).progress(_S(3, [-9, -5, -5, -5])) == pytest.approx(0.3)
