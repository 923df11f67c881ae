"""Cover-and-tour path solver: set cover of viewpoints, TSP tour, local search on the path.

Public API: :func:`solve_cover_tour`, :func:`plain_greedy_tour` (a baseline),
:class:`CoverTourConfig`, :class:`CoverTourResult`, :class:`LowerBound`.
"""

from missionplan.optimise.solver.bound import LowerBound
from missionplan.optimise.solver.config import CoverTourConfig
from missionplan.optimise.solver.engine import CoverTourResult, plain_greedy_tour, solve_cover_tour

__all__ = ["CoverTourConfig", "CoverTourResult", "LowerBound", "plain_greedy_tour", "solve_cover_tour"]
