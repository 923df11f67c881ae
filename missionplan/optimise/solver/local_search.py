"""Local search on the expanded path: exploit what the connecting points see.

The cover guarantees the target with the chosen viewpoints alone, but the
expanded path also passes through connecting nodes, which see faces too.
Operators (each accepted only when the expanded path still meets the target,
counted with DISTINCT path nodes and face weights, and the objective drops):

* **drop** - remove a viewpoint (largest detour saving first);
* **move** - replace a viewpoint by another node with a shorter detour
  ``d(prev, u) + d(u, next)`` that still sees the faces only it covers;
* **2-opt** and **Or-opt** (segments of 1-3 viewpoints, either direction) on
  the visiting order, with shortest graph distances.

Objective: closed tour - graph length takeoff -> first viewpoint -> ... ->
last viewpoint -> takeoff; open path - graph length first -> ... -> last
(equal to the Euclidean length of the expanded path). Every operator is
deterministic; rounds repeat while one improves, up to a round limit.

Stop rules (:class:`SearchLimits`, one object shared by every step of a
solve): a work limit on move evaluations (trial orders whose coverage is
checked, plus insertion steps of repairs), the user's interruption
(``should_stop``), and an opt-in deadline on an injected clock. Only the last
depends on the machine; a search it stops says so (``stopped_by == "time"``).

Feasibility tests are incremental (:class:`~missionplan.optimise.solver.incremental.IncrementalCoverage`):
a trial order is judged by the nodes its changed connectors add or remove,
which gives exactly the full recomputation's answer at a fraction of its cost.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from missionplan.visibility.problem import CoverageProblem
from missionplan.optimise.solver.cover import covered_area_m2, target_area_m2, view_counts
from missionplan.optimise.solver.expand import expand_order
from missionplan.optimise.solver.incremental import IncrementalCoverage
from missionplan.optimise.solver.tour import DistanceOracle

__all__ = [
    "LocalSearchResult",
    "PathEvaluator",
    "SearchLimits",
    "StopReason",
    "improve_order",
    "repair_order",
    "ruin_and_recreate",
    "visibility_matrix",
]

logger = logging.getLogger(__name__)

_EPS_M = 1e-7
#: repair_order prices insertions only for this many nodes, those with the most new credit
_REPAIR_CANDIDATES = 256


class PathEvaluator:
    """Objective and coverage of a visiting order (viewpoints only, no takeoff).

    Parameters
    ----------
    problem : CoverageProblem
    oracle : DistanceOracle
    closed : bool
        Include the transit legs from and back to the takeoff node in the objective.
    """

    def __init__(self, problem: CoverageProblem, oracle: DistanceOracle, *, closed: bool) -> None:
        self.problem = problem
        self.oracle = oracle
        self.closed = closed
        self.takeoff = int(problem.takeoff_node)
        self.target_m2 = target_area_m2(problem)

    def d(self, u: int, v: int) -> float:
        """Shortest graph distance (m) between two nodes, one of which has cached rows."""
        if self.oracle.has(u):
            return float(self.oracle.dist(u)[v])
        return float(self.oracle.dist(v)[u])

    def objective(self, order: list[int]) -> float:
        """Objective (m) of ``order`` (see the module docstring)."""
        if not order:
            return 0.0
        total = sum(self.d(a, b) for a, b in zip(order[:-1], order[1:]))
        if self.closed:
            total += self.d(self.takeoff, order[0]) + self.d(order[-1], self.takeoff)
        return float(total)

    def path(self, order: list[int]) -> NDArray[np.int32]:
        """(k,) int32 expanded inspection path from ``order[0]`` to ``order[-1]``."""
        return expand_order(self.oracle, order)

    def counts(self, order: list[int]) -> NDArray[np.int32]:
        """(f,) int32 distinct-path-node view counts of the expanded path."""
        return view_counts(self.problem, self.path(order))

    def covered_m2(self, order: list[int]) -> float:
        """Covered area (m^2) of the expanded path."""
        return covered_area_m2(self.problem, self.counts(order))

    def feasible(self, order: list[int]) -> bool:
        """True when the expanded path meets the coverage target."""
        return bool(order) and self.covered_m2(order) >= self.target_m2


@dataclass(frozen=True, slots=True)
class LocalSearchResult:
    """Outcome of :func:`improve_order`.

    Attributes
    ----------
    order : (m,) int32
        Improved visiting order of the viewpoints (node ids).
    objective_m : float
        Its objective (metres).
    rounds : int
        Rounds run.
    stopped_by : {"evaluations", "time", "interrupt"} or None
        The :class:`SearchLimits` rule that stopped the search, None when it
        ended by convergence or its round / iteration limit.
    history : tuple of (str, float)
        (operator name, objective after that pass) for every improving pass.
    """

    order: NDArray[np.int32]
    objective_m: float
    rounds: int
    stopped_by: "StopReason | None"
    history: tuple[tuple[str, float], ...] = field(default=())

    @property
    def hit_time_limit(self) -> bool:
        """True when the opt-in deadline stopped the search (the result then depends on the machine)."""
        return self.stopped_by == "time"


class _Stop(Exception):
    pass


#: Why :class:`SearchLimits` stopped a search.
StopReason = Literal["evaluations", "time", "interrupt"]


class SearchLimits:
    """Stop rules shared by the path-improvement steps of one solve.

    Parameters
    ----------
    max_evaluations : int or None
        Work limit: move evaluations (each trial order whose coverage is
        checked, and each insertion step of a repair, counts one) summed over
        every search given this object. None: no limit.
    deadline : float or None
        Opt-in wall-clock stop: the value of ``clock()`` at which to stop.
        None (the default): the clock is never read.
    clock : callable() -> float, optional
        Seconds; read only when ``deadline`` is set.
    should_stop : callable() -> bool, optional
        The user's interruption (Ctrl-C), polled at every step.

    Attributes
    ----------
    evaluations : int
        Move evaluations spent so far.
    stopped_by : {"evaluations", "time", "interrupt"} or None
        The first rule that fired; once set, every later poll stops at once.
    """

    def __init__(
        self,
        max_evaluations: int | None = None,
        *,
        deadline: float | None = None,
        clock: Callable[[], float] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> None:
        if deadline is not None and clock is None:
            raise ValueError("SearchLimits: a deadline needs the clock it is measured on")
        self.max_evaluations = max_evaluations
        self.deadline = deadline
        self.clock = clock
        self.should_stop = should_stop
        self.evaluations = 0
        self.stopped_by: StopReason | None = None

    def _fire(self, reason: StopReason) -> None:
        self.stopped_by = reason
        raise _Stop

    def poll(self) -> None:
        """Stop (raise the internal stop signal) when a rule has fired or fires now."""
        if self.stopped_by is not None:
            raise _Stop
        if self.should_stop is not None and self.should_stop():
            self._fire("interrupt")
        if self.deadline is not None and self.clock is not None and self.clock() >= self.deadline:
            self._fire("time")

    def spend(self, n: int = 1) -> None:
        """Count ``n`` move evaluations, then :meth:`poll`; stop when the work limit would be passed."""
        if self.stopped_by is None and self.max_evaluations is not None and self.evaluations + n > self.max_evaluations:
            self._fire("evaluations")
        self.evaluations += n
        self.poll()


def visibility_matrix(problem: CoverageProblem) -> sp.csr_matrix:
    """(n, f) float64 0/1 CSR visibility matrix of the problem."""
    n, f = problem.n_nodes, problem.n_faces
    return sp.csr_matrix((np.ones(problem.vis_faces.size), problem.vis_faces, problem.vis_indptr), shape=(n, f))


def _seq_nodes(ev: PathEvaluator, order: list[int]) -> tuple[list[int], NDArray[np.float64]]:
    """The sequence depot + order + depot and its distance matrix (depot arcs 0 when open)."""
    seq = [ev.takeoff] + order + [ev.takeoff]
    nodes = np.asarray([ev.takeoff] + order, dtype=np.int64)
    dm = ev.oracle.matrix(nodes)
    if not ev.closed:
        dm[0, :] = 0.0
        dm[:, 0] = 0.0
    return seq, dm


def _drop(
    ev: PathEvaluator, st: IncrementalCoverage, order: list[int], lim: SearchLimits
) -> tuple[list[int], bool]:
    st.sync(order)
    improved = False
    tried: set[int] = set()
    while len(order) > 1:
        lim.poll()
        seq, dm = _seq_nodes(ev, order)
        idx = np.arange(1, len(order) + 1)
        a, b = np.r_[0, idx[:-1]], np.r_[idx[1:], 0]
        saving = dm[a, idx] + dm[idx, b] - dm[a, b]
        cand = [k for k in np.argsort(-saving, kind="stable") if saving[k] > _EPS_M and order[k] not in tried]
        done = False
        for k in cand:
            lim.spend()
            v = order[k]
            tried.add(v)
            trial = order[:k] + order[k + 1 :]
            if st.feasible_if(trial):
                st.commit(trial)
                order = trial
                improved = done = True
                break
        if not done:
            break
    return order, improved


def _move(
    ev: PathEvaluator,
    st: IncrementalCoverage,
    order: list[int],
    n_candidates: int,
    vis: sp.csr_matrix,
    lim: SearchLimits,
) -> tuple[list[int], bool]:
    problem = ev.problem
    st.sync(order)
    improved = False
    w = problem.face_weight
    area = problem.face_area_m2
    k = 0
    while k < len(order):
        lim.poll()
        v = order[k]
        prev = order[k - 1] if k > 0 else (ev.takeoff if ev.closed else None)
        nxt = order[k + 1] if k + 1 < len(order) else (ev.takeoff if ev.closed else None)
        if prev is None and nxt is None:
            break
        cur = (ev.d(prev, v) if prev is not None else 0.0) + (ev.d(v, nxt) if nxt is not None else 0.0)
        det = np.zeros(problem.n_nodes)
        if prev is not None:
            det += ev.oracle.dist(prev)
        if nxt is not None:
            det += ev.oracle.dist(nxt)
        in_order = np.asarray(order, dtype=np.int64)
        det[in_order] = np.inf
        cand = np.flatnonzero(det < cur - 1e-6)
        if cand.size == 0:
            k += 1
            continue
        counts = st.counts
        slack = st.covered_m2 - ev.target_m2
        fv = problem.visible_faces(v)
        crit = fv[counts[fv] == w[fv]]
        need = float(area[crit].sum()) - slack
        if need > 0:
            c = np.zeros(problem.n_faces)
            c[crit] = area[crit]
            seen = vis[cand] @ c
            cand = cand[seen >= need - 1e-12]
        cand = cand[np.lexsort((cand, det[cand]))][:n_candidates]
        moved = False
        for u in cand:
            lim.spend()
            trial = order[:k] + [int(u)] + order[k + 1 :]
            if st.feasible_if(trial):
                st.commit(trial)
                ev.oracle.ensure([int(u)])
                order = trial
                improved = moved = True
                break
        if not moved:
            k += 1
    return order, improved


def _feasible_or_repaired(
    ev: PathEvaluator,
    st: IncrementalCoverage,
    trial: list[int],
    current: list[int],
    vis: sp.csr_matrix,
    lim: SearchLimits,
) -> list[int] | None:
    """``trial`` if feasible; else its repair if that still beats ``current``; else None.

    On return ``st`` holds the returned order, or ``current`` when None is returned.
    """
    st.sync(current)
    lim.spend()
    if st.feasible_if(trial):
        st.commit(trial)
        return trial
    rep = repair_order(ev, trial, vis, lim, state=st)
    if rep is not None and ev.objective(rep) < ev.objective(current) - _EPS_M:
        return rep
    st.commit(current)
    return None


def _two_opt(
    ev: PathEvaluator, st: IncrementalCoverage, order: list[int], vis: sp.csr_matrix, lim: SearchLimits
) -> tuple[list[int], bool]:
    improved = False
    rejected: set[tuple[int, int]] = set()
    while len(order) > 2:
        lim.poll()
        seq, dm = _seq_nodes(ev, order)
        m = len(order)
        # positions in seq: 0 = depot, 1..m = order, m+1 = depot (matrix index 0)
        pos = np.r_[np.arange(m + 1), 0]
        found = False
        best = (-_EPS_M, -1, -1)
        for i in range(1, m):
            js = np.arange(i + 1, m + 1)
            a, b = pos[i - 1], pos[i]
            c, e = pos[js], pos[js + 1]
            delta = dm[a, c] + dm[b, e] - dm[a, b] - dm[c, e]
            for j in np.flatnonzero(delta < best[0]):
                if (seq[i], seq[js[j]]) not in rejected:
                    best = (float(delta[j]), i, int(js[j]))
        if best[1] < 0:
            break
        _, i, j = best
        trial = order[: i - 1] + order[i - 1 : j][::-1] + order[j:]
        trial = _feasible_or_repaired(ev, st, trial, order, vis, lim)
        if trial is not None:
            order = trial
            improved = found = True
        else:
            rejected.add((seq[i], seq[j]))
        if not found and len(rejected) > 4 * m:
            break
    return order, improved


def _or_opt(
    ev: PathEvaluator, st: IncrementalCoverage, order: list[int], vis: sp.csr_matrix, lim: SearchLimits
) -> tuple[list[int], bool]:
    improved = False
    rejected: set[tuple[int, int, int, bool]] = set()
    while len(order) > 2:
        lim.poll()
        seq, dm = _seq_nodes(ev, order)
        m = len(order)
        pos = np.r_[np.arange(m + 1), 0]
        best = (-_EPS_M, 0, 0, 0, False)
        for seg_len in (1, 2, 3):
            if seg_len >= m:
                break
            for i in range(1, m - seg_len + 2):
                s0, s1 = pos[i], pos[i + seg_len - 1]
                a, b = pos[i - 1], pos[i + seg_len]
                remove_gain = dm[a, s0] + dm[s1, b] - dm[a, b]
                # insertion edges (x, y) = (pos[t], pos[t+1]) outside the segment
                t = np.r_[np.arange(0, i - 1), np.arange(i + seg_len, m + 1)]
                x, y = pos[t], pos[t + 1]
                fwd = dm[x, s0] + dm[s1, y] - dm[x, y]
                rev = dm[x, s1] + dm[s0, y] - dm[x, y]
                for add, reverse in ((fwd, False), (rev, True)):
                    delta = add - remove_gain
                    for q in np.flatnonzero(delta < best[0]):
                        key = (seq[i], seg_len, int(t[q]), reverse)
                        if key not in rejected:
                            best = (float(delta[q]), i, seg_len, int(t[q]), reverse)
        if best[0] >= -_EPS_M or best[2] == 0:
            break
        _, i, seg_len, tpos, reverse = best
        seg = order[i - 1 : i - 1 + seg_len]
        if reverse:
            seg = seg[::-1]
        rest_before = order[: i - 1]
        rest_after = order[i - 1 + seg_len :]
        rest = rest_before + rest_after
        # insertion after sequence position tpos (0 = depot): index in `rest`
        ins = tpos if tpos < i else tpos - seg_len
        trial = _feasible_or_repaired(ev, st, rest[:ins] + seg + rest[ins:], order, vis, lim)
        if trial is not None:
            order = trial
            improved = True
        else:
            rejected.add((seq[i], seg_len, tpos, reverse))
            if len(rejected) > 8 * m:
                break
    return order, improved



def repair_order(
    ev: PathEvaluator,
    order: list[int],
    vis: sp.csr_matrix,
    limits: SearchLimits | None = None,
    forbidden: list[int] | None = None,
    state: IncrementalCoverage | None = None,
) -> list[int] | None:
    """Insert viewpoints into ``order`` until its expanded path meets the target.

    Each step inserts, among the 256 nodes with the most new credit
    ``sum(area_j / w_j)`` over still-incomplete faces, the one with the best
    ratio of that credit to its cheapest insertion detour (over every gap of the sequence, the takeoff legs included when
    closed, the free ends when open). Deterministic (ties: lowest node id,
    then the first gap).

    ``forbidden`` nodes are not inserted (the ones a ruin step just removed).
    ``state``, when given, is synchronised to ``order`` and left holding the
    last order built (the returned one on success). ``limits``, when given, is
    charged one move evaluation per insertion step and may stop the repair
    (the internal stop signal propagates to the search that called it).

    Returns
    -------
    list of int or None
        The repaired order, or None when no allowed node adds credit.
    """
    problem = ev.problem
    order = list(order)
    st = IncrementalCoverage(problem, ev.oracle, order) if state is None else state
    st.sync(order)
    while True:
        if order and st.covered_m2 >= ev.target_m2:
            return order
        if limits is not None:
            limits.spend()  # one insertion step
        gain = st.incomplete_gain()  # == vis @ (area / w on incomplete faces)
        gain[st.mult > 0] = 0.0
        if forbidden:
            gain[np.asarray(forbidden, dtype=np.int64)] = 0.0
        cand = np.flatnonzero(gain > 0)
        if cand.size == 0:
            return None
        if cand.size > _REPAIR_CANDIDATES:
            # the nodes with the most new credit (ties: lowest id), ascending ids
            top = np.lexsort((cand, -gain[cand]))[:_REPAIR_CANDIDATES]
            cand = np.sort(cand[top])
        m = len(order)
        if m == 0:
            cost = ev.oracle.rows([ev.takeoff], cand)[0] * 2.0 if ev.closed else np.zeros(cand.size)
            gap = np.zeros(cand.size, dtype=np.int64)
        else:
            # rows: 0 = takeoff, 1..m = order; gaps g = (seq[g], seq[g + 1]) of [t, *order, t]
            # (c, m + 1): distance of each candidate to takeoff (column 0) and to order[g - 1] (column g)
            rows = ev.oracle.rows([ev.takeoff] + order, cand).T.copy()
            seq = [ev.takeoff] + order + [ev.takeoff]
            dab = np.array([ev.d(seq[g], seq[g + 1]) for g in range(m + 1)])
            c = np.roll(rows, -1, axis=1)
            c += rows
            c -= dab
            if not ev.closed:
                c[:, 0] = rows[:, 1]  # free start: just reach the first viewpoint
                c[:, m] = rows[:, m]  # free end
            gap = np.argmin(c, axis=1)
            cost = c[np.arange(cand.size), gap]
        ok = np.isfinite(cost)
        score = np.where(ok, gain[cand] / (np.maximum(cost, 0.0) + 1e-3), -np.inf)
        k = int(np.argmax(score))
        if not np.isfinite(score[k]):
            return None
        u = int(cand[k])
        ev.oracle.ensure([u])
        order.insert(int(gap[k]), u)
        st.commit(order)


def improve_order(
    problem: CoverageProblem,
    oracle: DistanceOracle,
    order: NDArray[np.integer],
    *,
    closed: bool,
    max_rounds: int,
    move_candidates: int,
    limits: SearchLimits | None = None,
    on_pass: Callable[[str, float], None] | None = None,
) -> LocalSearchResult:
    """Improve a feasible visiting order by drop / move / 2-opt / Or-opt.

    Parameters
    ----------
    problem : CoverageProblem
    oracle : DistanceOracle
        Must hold the Dijkstra rows of the takeoff node and of every node of ``order``.
    order : (m,) int
        Feasible visiting order (node ids of viewpoints; no takeoff node).
    closed : bool
        Objective with (True) or without (False) the takeoff transit legs.
    max_rounds : int
        Round limit (deterministic stop).
    move_candidates : int
        Replacement nodes fully evaluated per viewpoint in the move operator.
    limits : SearchLimits, optional
        Work limit, interruption and opt-in deadline, shared with the other
        searches of the solve (default: none). When one fires, the best order
        of the rounds finished so far is returned (``stopped_by`` says which).
    on_pass : callable(name, objective_m), optional
        Called after every improving pass.

    Returns
    -------
    LocalSearchResult
    """
    ev = PathEvaluator(problem, oracle, closed=closed)
    cur = [int(v) for v in np.asarray(order).ravel()]
    oracle.ensure(cur + [ev.takeoff])
    vis = visibility_matrix(problem)
    st = IncrementalCoverage(problem, oracle, cur)
    history: list[tuple[str, float]] = []
    best = ev.objective(cur)
    lim = SearchLimits() if limits is None else limits
    rounds = 0
    ops: list[tuple[str, Callable[[list[int]], tuple[list[int], bool]]]] = [
        ("drop", lambda o: _drop(ev, st, o, lim)),
        ("move", lambda o: _move(ev, st, o, move_candidates, vis, lim)),
        ("2-opt", lambda o: _two_opt(ev, st, o, vis, lim)),
        ("or-opt", lambda o: _or_opt(ev, st, o, vis, lim)),
    ]
    try:
        for rounds in range(1, max_rounds + 1):
            any_imp = False
            for name, op in ops:
                new, imp = op(list(cur))
                if imp:
                    val = ev.objective(new)
                    if val < best - _EPS_M:
                        cur, best = new, val
                        any_imp = True
                        history.append((name, best))
                        if on_pass is not None:
                            on_pass(name, best)
            if not any_imp:
                break
    except _Stop:
        pass
    if max_rounds == 0:
        rounds = 0
    logger.info("local search: %d rounds, objective %.2f m, %d viewpoints, %d evaluations so far%s", rounds, best,
                len(cur), lim.evaluations, f" (stopped: {lim.stopped_by})" if lim.stopped_by else "")
    return LocalSearchResult(
        order=np.asarray(cur, dtype=np.int32),
        objective_m=float(best),
        rounds=int(rounds),
        stopped_by=lim.stopped_by,
        history=tuple(history),
    )


def ruin_and_recreate(
    problem: CoverageProblem,
    oracle: DistanceOracle,
    order: NDArray[np.integer],
    rng: np.random.Generator,
    *,
    closed: bool,
    iterations: int,
    max_remove: int,
    limits: SearchLimits | None = None,
    on_pass: Callable[[str, float], None] | None = None,
    on_iteration: Callable[[int], None] | None = None,
) -> LocalSearchResult:
    """Large-neighbourhood search: remove viewpoints, re-insert greedily, keep improvements.

    Each iteration removes 1..``max_remove`` viewpoints (a run of consecutive
    ones or a random set, drawn with ``rng``), repairs the order with
    :func:`repair_order` (the removed nodes forbidden), then applies drop and
    2-opt; the result replaces the current order when its objective is lower.

    Parameters
    ----------
    order : (m,) int
        Feasible visiting order.
    rng : numpy.random.Generator
        The only source of randomness (same state, same result).
    iterations : int
        Iteration limit (deterministic stop).
    max_remove : int
        Largest number of viewpoints removed per iteration (>= 1).
    limits : SearchLimits, optional
        As for :func:`improve_order`; when one fires, the best order so far is returned.
    on_pass : callable(name, objective_m), optional
        Called after every improving iteration.
    on_iteration : callable(iterations_done), optional
        Called after every iteration (progress).

    Returns
    -------
    LocalSearchResult
        ``rounds`` is the number of iterations run.
    """
    ev = PathEvaluator(problem, oracle, closed=closed)
    vis = visibility_matrix(problem)
    cur = [int(v) for v in np.asarray(order).ravel()]
    oracle.ensure(cur + [ev.takeoff])
    st = IncrementalCoverage(problem, oracle, cur)
    best = ev.objective(cur)
    history: list[tuple[str, float]] = []
    lim = SearchLimits() if limits is None else limits
    it = 0
    try:
        for it in range(1, iterations + 1):
            lim.poll()
            m = len(cur)
            k = int(rng.integers(1, min(max_remove, m) + 1))
            if rng.random() < 0.5:
                s0 = int(rng.integers(0, m - k + 1))
                pos = list(range(s0, s0 + k))
            else:
                pos = sorted(int(x) for x in rng.choice(m, size=k, replace=False))
            removed = [cur[q] for q in pos]
            gone = set(pos)
            trial = [v for q, v in enumerate(cur) if q not in gone]
            st.sync(cur)
            rep = repair_order(ev, trial, vis, lim, forbidden=removed, state=st)
            if rep is not None:
                rep, _ = _drop(ev, st, rep, lim)
                rep, _ = _two_opt(ev, st, rep, vis, lim)
                val = ev.objective(rep)
                if val < best - _EPS_M:
                    cur, best = rep, val
                    history.append(("ruin-recreate", best))
                    if on_pass is not None:
                        on_pass("ruin-recreate", best)
            if on_iteration is not None:
                on_iteration(it)
    except _Stop:
        pass
    logger.info("ruin-and-recreate: %d iterations, objective %.2f m, %d viewpoints, %d evaluations so far%s", it,
                best, len(cur), lim.evaluations, f" (stopped: {lim.stopped_by})" if lim.stopped_by else "")
    return LocalSearchResult(
        order=np.asarray(cur, dtype=np.int32), objective_m=float(best), rounds=int(it), stopped_by=lim.stopped_by,
        history=tuple(history),
    )
