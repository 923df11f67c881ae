"""Stage 4, the path: optimisers over a :class:`~missionplan.visibility.CoverageProblem`.

:mod:`missionplan.optimise.solver` (cover-and-tour, the default) and
:mod:`missionplan.optimise.ga` (the paper's genetic algorithm) return an ordered
continuous path of viewpoints; :mod:`missionplan.optimise.graph` holds the safe
shortest paths they share; :mod:`missionplan.optimise.baselines` the comparison
methods.
"""

__all__: list[str] = []
