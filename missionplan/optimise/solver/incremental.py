"""Incremental coverage of an expanded visiting order (the local search's feasibility test).

The expanded inspection path of a visiting order ``o`` is the concatenation of
the cached shortest graph paths between consecutive viewpoints
(:meth:`DistanceOracle.shortest_path`). As a multiset its nodes are the
viewpoints themselves plus the interior nodes of every consecutive pair, and
coverage (Eq. 2) only asks which nodes occur at all. :class:`IncrementalCoverage`
keeps, for the current order,

* ``mult`` - (n,) how often each node occurs in that multiset,
* ``counts`` - (f,) how many DISTINCT occurring nodes see each face,
* ``covered_m2`` - the area of the faces whose count reaches their weight,

and evaluates a trial order by its difference from the current one: the
common prefix and suffix are skipped, the remaining consecutive pairs are
compared as unordered pairs (a reversed stretch changes nothing inside it),
and only nodes whose multiplicity crosses zero change the face counts. The
cost is proportional to the faces seen by the changed connector nodes, not to
the path. The result equals a full recomputation
(:func:`~missionplan.optimise.solver.cover.view_counts` of
:func:`~missionplan.optimise.solver.expand.expand_order`) exactly; the tests compare
them on random edits.
"""

from __future__ import annotations

from collections import Counter
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from missionplan.visibility.problem import CoverageProblem
from missionplan.optimise.solver.cover import COVERAGE_TOL, covered_area_m2, rows_concat, target_area_m2
from missionplan.optimise.solver.tour import DistanceOracle

__all__ = ["IncrementalCoverage"]


class IncrementalCoverage:
    """Coverage of the expanded path of a visiting order, updated by differences.

    Parameters
    ----------
    problem : CoverageProblem
    oracle : DistanceOracle
        Supplies (and caches) the connector between two viewpoints; the same
        oracle must expand the final plan so that connectors agree.
    order : sequence of int
        The starting visiting order (viewpoint node ids; no takeoff node).

    Attributes
    ----------
    order : list of int
        The current order (do not modify; use :meth:`commit` / :meth:`reset`).
    mult : (n,) int32
        Occurrences of each node in the expanded path's node multiset.
    counts : (f,) int32
        Distinct occurring nodes that see each face.
    covered_m2 : float
        Covered area of the current order (exactly ``covered_area_m2(counts)``).
    """

    def __init__(self, problem: CoverageProblem, oracle: DistanceOracle, order: Sequence[int]) -> None:
        self.problem = problem
        self.oracle = oracle
        self.target_m2 = target_area_m2(problem)
        self._tol_m2 = COVERAGE_TOL * problem.total_area_m2
        self._area = problem.face_area_m2
        self._w = problem.face_weight
        self._indptr = problem.vis_indptr
        self._faces = problem.vis_faces
        self._interior: dict[tuple[int, int], NDArray[np.int64]] = {}
        self._viewers: tuple[NDArray[np.int64], NDArray[np.int32]] | None = None
        self._last: tuple[list[int], tuple[NDArray[np.int64], NDArray[np.int64], float]] | None = None
        self.reset(order)

    # ------------------------------------------------------------------ helpers

    def _inner(self, a: int, b: int) -> NDArray[np.int64]:
        """Interior nodes (ends excluded) of the connector between ``a`` and ``b``."""
        key = (a, b) if a < b else (b, a)
        got = self._interior.get(key)
        if got is None:
            got = np.asarray(self.oracle.shortest_path(key[0], key[1])[1:-1], dtype=np.int64)
            self._interior[key] = got
        return got

    def _multiset(self, order: Sequence[int]) -> NDArray[np.int64]:
        parts = [np.asarray(order, dtype=np.int64)]
        parts += [self._inner(int(a), int(b)) for a, b in zip(order[:-1], order[1:]) if a != b]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def reset(self, order: Sequence[int]) -> None:
        """Recompute everything for ``order`` from scratch."""
        self.order = [int(v) for v in order]
        nodes = self._multiset(self.order)
        self.mult = np.bincount(nodes, minlength=self.problem.n_nodes).astype(np.int32)
        present = np.flatnonzero(self.mult > 0)
        faces = rows_concat(self._indptr, self._faces, present)
        self.counts = np.bincount(faces, minlength=self.problem.n_faces).astype(np.int32)
        self.covered_m2 = covered_area_m2(self.problem, self.counts)
        self._last = None

    def sync(self, order: Sequence[int]) -> None:
        """Make ``order`` the current order (cheap when it already is)."""
        if len(order) != len(self.order) or any(a != b for a, b in zip(order, self.order)):
            self.reset(order)

    def _diff(self, new: Sequence[int]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(removed, added) node multisets turning the current order into ``new``."""
        old = self.order
        lo, ln = len(old), len(new)
        p = 0
        lim = min(lo, ln)
        while p < lim and old[p] == new[p]:
            p += 1
        s = 0
        while s < lim - p and old[lo - 1 - s] == new[ln - 1 - s]:
            s += 1
        # changed viewpoints
        rm_v = old[p : lo - s]
        ad_v = new[p : ln - s]
        # changed consecutive pairs: those touching the changed windows
        def pairs(seq: Sequence[int], n_: int) -> Counter[tuple[int, int]]:
            k0, k1 = max(p - 1, 0), min(n_ - s, n_ - 1)
            c: Counter[tuple[int, int]] = Counter()
            for k in range(k0, k1):
                a, b = seq[k], seq[k + 1]
                if a != b:
                    c[(a, b) if a < b else (b, a)] += 1
            return c

        po, pn = pairs(old, lo), pairs(new, ln)
        rm_p, ad_p = po - pn, pn - po
        rm = [np.asarray(rm_v, dtype=np.int64)] + [self._inner(a, b) for (a, b), c in rm_p.items() for _ in range(c)]
        ad = [np.asarray(ad_v, dtype=np.int64)] + [self._inner(a, b) for (a, b), c in ad_p.items() for _ in range(c)]
        return np.concatenate(rm), np.concatenate(ad)

    def _effect(
        self, removed: NDArray[np.int64], added: NDArray[np.int64]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], float]:
        """Nodes, their multiplicity change, touched faces, their count change, covered-area change."""
        empty = np.zeros(0, dtype=np.int64)
        if removed.size == 0 and added.size == 0:
            return empty, empty, empty, empty, 0.0
        n = self.problem.n_nodes
        dm_all = np.bincount(added, minlength=n) - np.bincount(removed, minlength=n)
        u = np.flatnonzero(dm_all)
        dm = dm_all[u]
        before = self.mult[u]
        after = before + dm
        lost = u[(before > 0) & (after <= 0)]
        gained = u[(before <= 0) & (after > 0)]
        if lost.size == 0 and gained.size == 0:
            return u, dm, empty, empty, 0.0
        f = self.problem.n_faces
        fl = rows_concat(self._indptr, self._faces, lost)
        fg = rows_concat(self._indptr, self._faces, gained)
        df_all = np.bincount(fg, minlength=f) - np.bincount(fl, minlength=f)
        ff = np.flatnonzero(df_all)
        df = df_all[ff]
        old_c = self.counts[ff]
        w = self._w[ff]
        gain = (old_c + df >= w).astype(np.float64) - (old_c >= w).astype(np.float64)
        return u, dm, ff, df, float(self._area[ff] @ gain)

    # ------------------------------------------------------------------ public

    def incomplete_gain(self) -> NDArray[np.float64]:
        """(n,) float64 credit ``sum(area_j / w_j)`` of each node over the faces still below their weight.

        Equal to ``vis @ credit`` with ``credit_j = area_j / w_j`` on incomplete
        faces (0 elsewhere), computed from the incomplete faces' viewers only.
        """
        p = self.problem
        if self._viewers is None:
            owner = np.repeat(np.arange(p.n_nodes, dtype=np.int32), np.diff(p.vis_indptr))
            order = np.argsort(p.vis_faces, kind="stable")
            indptr = np.concatenate(([0], np.cumsum(np.bincount(p.vis_faces, minlength=p.n_faces)))).astype(np.int64)
            self._viewers = (indptr, owner[order])
        indptr, viewers = self._viewers
        inc = np.flatnonzero((self._w > 0) & (self.counts < self._w))
        if inc.size == 0:
            return np.zeros(p.n_nodes)
        credit = self._area[inc] / self._w[inc]
        lens = indptr[inc + 1] - indptr[inc]
        who = rows_concat(indptr, viewers, inc)
        return np.bincount(who, weights=np.repeat(credit, lens), minlength=p.n_nodes)

    def covered_if(self, trial: Sequence[int]) -> float:
        """Covered area (m^2) of the expanded path of ``trial`` (the state is unchanged)."""
        trial = [int(v) for v in trial]
        rm, ad = self._diff(trial)
        eff = self._effect(rm, ad)
        self._last = (trial, eff)  # type: ignore[assignment]
        return self.covered_m2 + eff[4]

    def feasible_if(self, trial: Sequence[int]) -> bool:
        """True when the expanded path of ``trial`` meets the coverage target."""
        if len(trial) == 0:
            return False
        c = self.covered_if(trial)
        if abs(c - self.target_m2) <= self._tol_m2:
            # within float noise of the threshold: decide with the exact sum, as a full recomputation would
            _, _, ff, df, _ = self._last[1]  # type: ignore[index]
            counts = self.counts.copy()
            counts[ff] += df.astype(np.int32)
            c = covered_area_m2(self.problem, counts)
        return c >= self.target_m2

    def commit(self, trial: Sequence[int]) -> None:
        """Make ``trial`` the current order, updating the counts incrementally."""
        trial = [int(v) for v in trial]
        if self._last is not None and self._last[0] == trial:
            u, dm, ff, df, _ = self._last[1]  # type: ignore[misc]
        else:
            u, dm, ff, df, _ = self._effect(*self._diff(trial))
        self.mult[u] += dm.astype(np.int32)
        self.counts[ff] += df.astype(np.int32)
        self.covered_m2 = covered_area_m2(self.problem, self.counts)
        self.order = trial
        self._last = None
