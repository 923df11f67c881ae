"""The paper's genetic algorithm over continuous grid paths (see DESIGN.md, "The paper's method").

Public entry point: ``GeneticPlanner(GAConfig(...)).run(problem, rng) -> GAResult``.
Operators follow pymoo's split: one base class per role with a checked
``__call__`` and a small ``_do`` on plain arrays; hot loops are numba kernels
in :mod:`missionplan._kernels.ga`, each with a NumPy twin.
"""

from missionplan.optimise.ga.config import GAConfig
from missionplan.optimise.ga.crossover import Crossover, NeighbourPairCrossover, crossover_pair
from missionplan.optimise.ga.encoding import is_continuous, pack_paths, unpack_paths
from missionplan.optimise.ga.engine import GAResult, GAState, GeneticPlanner, Offspring
from missionplan.optimise.ga.fitness import evaluate, fitness_value, path_coverage
from missionplan.optimise.ga.mutation import ChangeAddDeleteMutation, Mutation, mutate_path
from missionplan.optimise.ga.sampling import RandomWalkSampling, RuleBasedSampling, Sampling
from missionplan.optimise.ga.selection import Selection, TournamentSelection
from missionplan.optimise.ga.termination import AllOf, AnyOf, MaxGenerations, NoImprovement, StopFlag, Termination

__all__ = [
    "GAConfig",
    "GeneticPlanner",
    "GAResult",
    "GAState",
    "Offspring",
    "Sampling",
    "RandomWalkSampling",
    "RuleBasedSampling",
    "Selection",
    "TournamentSelection",
    "Crossover",
    "NeighbourPairCrossover",
    "crossover_pair",
    "Mutation",
    "ChangeAddDeleteMutation",
    "mutate_path",
    "evaluate",
    "fitness_value",
    "path_coverage",
    "is_continuous",
    "pack_paths",
    "unpack_paths",
    "Termination",
    "MaxGenerations",
    "StopFlag",
    "NoImprovement",
    "AnyOf",
    "AllOf",
]
