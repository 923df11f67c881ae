"""The set-cover lower bound k*: no valid plan has fewer distinct viewpoints.

Any path that meets the target contains a set of distinct nodes that is a
cover (every path node sees what it sees), so the minimum cover size k* is a
lower bound on the number of distinct path nodes, and ``(k* - 1) * min_edge``
on the open inspection path length. Which value we report:

* ``"exact"`` - the integer program was solved to optimality: k* is the minimum;
* ``"best_bound"`` - the integer program stopped early: ceil of HiGHS's dual bound;
* ``"lp_bound"`` - no usable integer-program bound: ceil of the LP relaxation
  optimum (solved by row generation, :func:`~missionplan.optimise.solver.cover.lp_bound_rowgen`);
* ``"lp_partial"`` - the row generation was stopped by one of its limits
  (rounds, simplex iterations, or an opt-in wall-clock limit) before it
  reached the full LP optimum: ceil of the Lagrangian bound of the last duals,
  which relaxes the LP relaxation (still a valid bound, possibly weaker);
* ``"counting"`` - no LP finished: the fewest viewpoints whose summed credits
  could reach the target (:func:`~missionplan.optimise.solver.cover.counting_bound`);
* ``"none"`` - the solve was stopped before any bound (k* = 1, the trivial bound).

Whichever valid bounds were computed, the largest is reported.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np
from numpy.typing import NDArray

from missionplan.visibility.problem import CoverageProblem
from missionplan.optimise.solver.cover import IlpCoverResult, LpBoundResult, counting_bound, lp_bound_rowgen

__all__ = ["BoundKind", "LowerBound", "lower_bound"]

BoundKind = Literal["exact", "best_bound", "lp_bound", "lp_partial", "counting", "none"]

_INT_TOL = 1e-6


@dataclass(frozen=True, slots=True)
class LowerBound:
    """The set-cover lower bound, for plan.json.

    Attributes
    ----------
    k : int
        Lower bound on the number of distinct viewpoints of any plan (>= 1).
    kind : {"exact", "best_bound", "lp_bound", "lp_partial", "counting", "none"}
        How ``k`` was obtained (see the module docstring).
    value : float
        The unrounded bound (LP optimum or MIP dual bound; ``k`` for "exact").
    """

    k: int
    kind: BoundKind
    value: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form: ``{"k": .., "kind": .., "value": ..}``."""
        return {"k": self.k, "kind": self.kind, "value": float(self.value)}


def _ceil(x: float) -> int:
    return max(1, int(math.ceil(x - _INT_TOL)))


def lower_bound(
    problem: CoverageProblem,
    candidates: NDArray[np.bool_],
    ilp: IlpCoverResult | None,
    *,
    lp_max_rounds: int,
    lp_max_iterations: int,
    lp_time_limit_s: float | None = None,
    clock: Callable[[], float] = time.monotonic,
    should_stop: Callable[[], bool] | None = None,
) -> tuple[LowerBound, LpBoundResult | None]:
    """The best available lower bound k* (see the module docstring).

    Parameters
    ----------
    problem : CoverageProblem
    candidates : (n,) bool
        The nodes the cover may use (the same set the ILP had).
    ilp : IlpCoverResult or None
        The integer program's outcome, when it was run.
    lp_max_rounds, lp_max_iterations : int
        Work limits of the LP row generation (:func:`~missionplan.optimise.solver.cover.lp_bound_rowgen`),
        run when the ILP gave no bound.
    lp_time_limit_s : float or None
        Its opt-in wall-clock limit, seconds; None for none.
    clock : callable() -> float
        Passed to the row generation (seconds).
    should_stop : callable() -> bool, optional
        The user's interruption, passed to the row generation.

    Returns
    -------
    bound : LowerBound
        Never ``"none"``: at worst the counting bound.
    lp : LpBoundResult or None
        The row generation's outcome, None when the ILP's bound made it unnecessary.
    """
    if ilp is not None:
        if ilp.optimal and ilp.chosen is not None:
            return LowerBound(k=int(ilp.chosen.size), kind="exact", value=float(ilp.chosen.size)), None
        if np.isfinite(ilp.dual_bound) and ilp.dual_bound > 0:
            # the MIP dual bound is at least its root LP: no separate LP needed
            found = [LowerBound(k=_ceil(ilp.dual_bound), kind="best_bound", value=float(ilp.dual_bound))]
            c = counting_bound(problem, candidates)
            found.append(LowerBound(k=_ceil(c), kind="counting", value=c))
            return max(found, key=lambda b: b.value), None
    c = counting_bound(problem, candidates)
    found = [LowerBound(k=_ceil(c), kind="counting", value=c)]
    lp = lp_bound_rowgen(problem, candidates, max_rounds=lp_max_rounds, max_iterations=lp_max_iterations,
                         time_limit_s=lp_time_limit_s, clock=clock, should_stop=should_stop)
    if np.isfinite(lp.value):
        found.append(LowerBound(k=_ceil(lp.value), kind="lp_bound" if lp.optimal else "lp_partial", value=lp.value))
    # the largest valid bound; on equal values the LP's kind (listed last) says more
    return max(reversed(found), key=lambda b: b.value), lp
