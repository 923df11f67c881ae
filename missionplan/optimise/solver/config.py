"""Configuration of the cover-and-tour solver (site-file table ``[optimizer.cover_tour]``).

Every field name is the TOML key. Every step stops on a *work* limit that
counts what was done, never how long it took: ILP branch-and-bound nodes, LP
row-generation rounds and simplex iterations, routing solutions, local-search
rounds and move evaluations, ruin-and-recreate iterations. With the defaults
the plan is therefore a function of the problem, the settings and the seed
alone, the same on an idle laptop and on a loaded server.

Wall-clock limits (``time_limit_s`` for the whole solve, ``ilp_time_limit_s``,
``lp_time_limit_s``, ``tour_time_limit_s`` per step) are opt-in: unset (None)
by default, which means no clock is consulted. When one is set and stops or
cuts a step, the result says ``deterministic=False``
(:class:`~missionplan.optimise.solver.engine.CoverTourResult`), because where it stopped
then depends on the machine's speed and load.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping

from missionplan.errors import ConfigError

__all__ = ["CoverTourConfig", "OBJECTIVES"]

#: what the cover-and-tour solver minimises (``objective``)
OBJECTIVES = ("flight_time", "length")

_TABLE = "optimizer.cover_tour"


def _check_optional_positive(name: str, value: float | None) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(
            f"{_TABLE}.{name} must be a number of seconds (or left unset for no wall-clock limit), got {value!r}"
        )
    if not value > 0 or value == float("inf"):
        raise ConfigError(
            f"{_TABLE}.{name} = {value!r} is out of range: it must be finite and > 0 seconds; "
            f"leave it unset for no wall-clock limit (the default: work limits alone decide)"
        )


def _check_int(name: str, value: int, lo: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{_TABLE}.{name} must be an integer, got {value!r}")
    if value < lo:
        raise ConfigError(f"{_TABLE}.{name} = {value!r} is out of range: it must be >= {lo}")


@dataclass(frozen=True, kw_only=True, slots=True)
class CoverTourConfig:
    """Settings of :func:`missionplan.optimise.solver.solve_cover_tour`.

    Attributes
    ----------
    time_limit_s : float or None
        Opt-in wall-clock budget of the whole solve, seconds (> 0); None (the
        default) for none. When set, the steps below are also clipped to what
        is left of it, and a run it cuts is flagged ``deterministic=False``.
    closed_tour : bool
        True: the tour starts and ends at the takeoff node and the tour
        objective includes the transit legs takeoff -> first viewpoint and
        last viewpoint -> takeoff. False: an open path through the viewpoints
        with free ends (a zero-cost dummy depot), minimising the inspection
        path alone (the paper's metric).
    ilp : bool
        Improve the greedy cover with the HiGHS integer program (and obtain
        the exact / best-bound k*). False keeps the greedy cover and reports
        only the LP-relaxation bound.
    ilp_time_limit_s : float or None
        Opt-in wall-clock limit of the integer program, seconds (> 0); None
        for none. An incumbent it cuts is used for the bound only, never for
        the plan.
    ilp_max_nodes : int
        Work limit: branch-and-bound nodes of the integer program (>= 1).
    ilp_max_vars : int
        The integer program is run only when it has at most this many binary
        variables (viewpoint plus face columns; >= 1). Larger ones (the
        built-in bridge has ~13,000) stay at the root node for a long time and
        give the bound alone, which the LP row generation gives faster.
    lp_max_rounds : int
        Work limit: LP solves of the row generation that gives the bound when
        the integer program gives none (>= 1). When a work limit stops the
        row generation, the bound of the last LP is reported as ``lp_partial``
        (valid, possibly weaker).
    lp_max_iterations : int
        Work limit: dual simplex iterations of the row generation, summed over
        its rounds (>= 1).
    lp_time_limit_s : float or None
        Opt-in wall-clock limit of the LP row generation, seconds (> 0); None
        for none.
    tour_solution_limit : int
        Work limit: solutions guided local search visits in one OR-Tools
        routing solve (>= 1).
    tour_time_limit_s : float or None
        Opt-in wall-clock limit of one OR-Tools routing solve, seconds (> 0);
        None for none.
    local_search_rounds : int
        Maximum rounds of drop / move / 2-opt / Or-opt on the expanded path
        (>= 0; 0 disables the local search).
    local_search_max_evaluations : int
        Work limit of the whole path improvement (local search and
        ruin-and-recreate together): trial orders whose coverage is evaluated
        plus insertion steps of repairs (>= 1). When it runs out, the best
        path so far is kept.
    move_candidates : int
        Replacement nodes tried per viewpoint in the move operator (>= 1),
        the ones with the shortest detour first.
    lns_iterations : int
        Work limit: ruin-and-recreate iterations after the local search (>= 0).
    lns_max_remove : int
        Most viewpoints removed per ruin-and-recreate iteration (>= 1).
    seed_covers : int
        Randomised greedy covers built besides the deterministic one (>= 0);
        each is toured cheaply and the shortest seeds the local search.
    objective : {"flight_time", "length"}
        ``"flight_time"`` (the default): the viewpoints are the nodes of a
        camera-pose cover (:func:`missionplan.poses.cover.pose_cover`: the
        fewest poses, each a stop of the mission, that see the target share
        through the camera's field of view), toured and polished by length;
        the poses along the path then stop at the target. A stop costs
        several times what a metre of leg costs in the calibrated time model,
        so fewer poses is most of the flight time. ``"length"``: the
        viewpoints cover the target as points (any direction, the paper's
        Eq. 2) with the shortest path, and the poses see everything the path
        sees (the paper's rule).
    pose_cover_max_view_tests : int
        Work limit of the pose cover (>= 1): (candidate, face) view tests of
        its scan over every reachable node. A larger problem (fine meshes at
        long visible distances) is planned with the ``"length"`` objective,
        with a warning that says so.
    """

    time_limit_s: float | None = None
    closed_tour: bool = True
    ilp: bool = True
    ilp_time_limit_s: float | None = None
    ilp_max_nodes: int = 2000
    ilp_max_vars: int = 3000
    lp_max_rounds: int = 50
    lp_max_iterations: int = 20000
    lp_time_limit_s: float | None = None
    tour_solution_limit: int = 100
    tour_time_limit_s: float | None = None
    local_search_rounds: int = 20
    local_search_max_evaluations: int = 100000
    move_candidates: int = 24
    lns_iterations: int = 150
    lns_max_remove: int = 4
    seed_covers: int = 2
    objective: str = "flight_time"
    pose_cover_max_view_tests: int = 2_000_000_000

    def __post_init__(self) -> None:
        _check_optional_positive("time_limit_s", self.time_limit_s)
        if not isinstance(self.closed_tour, bool):
            raise ConfigError(f"{_TABLE}.closed_tour must be true or false, got {self.closed_tour!r}")
        if not isinstance(self.ilp, bool):
            raise ConfigError(f"{_TABLE}.ilp must be true or false, got {self.ilp!r}")
        _check_optional_positive("ilp_time_limit_s", self.ilp_time_limit_s)
        _check_int("ilp_max_nodes", self.ilp_max_nodes, 1)
        _check_int("ilp_max_vars", self.ilp_max_vars, 1)
        _check_int("lp_max_rounds", self.lp_max_rounds, 1)
        _check_int("lp_max_iterations", self.lp_max_iterations, 1)
        _check_optional_positive("lp_time_limit_s", self.lp_time_limit_s)
        _check_int("tour_solution_limit", self.tour_solution_limit, 1)
        _check_optional_positive("tour_time_limit_s", self.tour_time_limit_s)
        _check_int("local_search_rounds", self.local_search_rounds, 0)
        _check_int("local_search_max_evaluations", self.local_search_max_evaluations, 1)
        _check_int("move_candidates", self.move_candidates, 1)
        _check_int("lns_iterations", self.lns_iterations, 0)
        _check_int("lns_max_remove", self.lns_max_remove, 1)
        _check_int("seed_covers", self.seed_covers, 0)
        if self.objective not in OBJECTIVES:
            raise ConfigError(f"{_TABLE}.objective must be one of {', '.join(map(repr, OBJECTIVES))}, "
                              f"got {self.objective!r}")
        _check_int("pose_cover_max_view_tests", self.pose_cover_max_view_tests, 1)

    @classmethod
    def from_dict(cls, table: Mapping[str, Any]) -> "CoverTourConfig":
        """Build from the ``[optimizer.cover_tour]`` table; unknown keys raise ConfigError."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ConfigError(
                f"unknown key(s) in [{_TABLE}]: {', '.join(unknown)}; allowed: {', '.join(sorted(known))}"
            )
        return cls(**dict(table))

    def wall_clock_limits(self) -> dict[str, float]:
        """The opt-in wall-clock limits that are set, TOML key -> seconds (empty by default)."""
        names = ("time_limit_s", "ilp_time_limit_s", "lp_time_limit_s", "tour_time_limit_s")
        return {n: float(getattr(self, n)) for n in names if getattr(self, n) is not None}

    def to_dict(self) -> dict[str, Any]:
        """The resolved settings, TOML key -> value."""
        return asdict(self)
