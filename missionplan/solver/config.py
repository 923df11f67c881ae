"""Configuration of the cover-and-tour solver (site-file table ``[optimizer.cover_tour]``).

Every field name is the TOML key. Limits come in pairs: a *deterministic*
work limit (ILP branch-and-bound nodes, routing solutions, local-search
rounds) that decides when a step stops on an ordinary run, and a wall-clock
safety limit in seconds. A run stopped only by work limits is reproducible bit
for bit (same problem, config and seed give the same plan); a run cut by a
wall-clock limit is flagged in :class:`~missionplan.solver.engine.CoverTourResult`
(``deterministic=False``) because where it stops then depends on the machine.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping

from ..errors import ConfigError

__all__ = ["CoverTourConfig"]

_TABLE = "optimizer.cover_tour"


def _check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{_TABLE}.{name} must be a number, got {value!r}")
    ok = value >= 0 if allow_zero else value > 0
    if not ok or value != value or value == float("inf"):
        rng = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{_TABLE}.{name} = {value!r} is out of range: it must be finite and {rng}")


def _check_int(name: str, value: int, lo: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{_TABLE}.{name} must be an integer, got {value!r}")
    if value < lo:
        raise ConfigError(f"{_TABLE}.{name} = {value!r} is out of range: it must be >= {lo}")


@dataclass(frozen=True, kw_only=True, slots=True)
class CoverTourConfig:
    """Settings of :func:`missionplan.solver.solve_cover_tour`.

    Attributes
    ----------
    time_limit_s : float
        Wall-clock budget of the whole solve, seconds (> 0). The steps below
        get their own limits, each also clipped to what is left of this one.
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
    ilp_time_limit_s : float
        Wall-clock safety limit of the integer program, seconds (> 0).
    ilp_max_nodes : int
        Deterministic branch-and-bound node limit of the integer program (>= 1).
    ilp_max_vars : int
        The integer program is run only when it has at most this many binary
        variables (viewpoint plus face columns; >= 1). Larger ones (the
        built-in bridge has ~13,000) stay at the root node for their whole
        time limit, and an incumbent cut by a clock limit is never used for
        the plan, so they would cost time for the bound alone, which the LP
        row generation gives faster.
    lp_time_limit_s : float
        Wall-clock limit of the LP relaxation (row generation) used for the
        bound when the integer program gives none, seconds (> 0). When it
        stops the row generation the last LP's (weaker, still valid) bound is
        reported as ``lp_partial``.
    tour_time_limit_s : float
        Wall-clock safety limit of one OR-Tools routing solve, seconds (> 0).
    tour_solution_limit : int
        Deterministic limit on the solutions guided local search visits in one
        routing solve (>= 1).
    local_search_rounds : int
        Maximum rounds of drop / move / 2-opt / Or-opt on the expanded path
        (>= 0; 0 disables the local search).
    move_candidates : int
        Replacement nodes tried per viewpoint in the move operator (>= 1),
        the ones with the shortest detour first.
    lns_iterations : int
        Ruin-and-recreate iterations after the local search (>= 0; the
        iteration count is the deterministic stop).
    lns_max_remove : int
        Most viewpoints removed per ruin-and-recreate iteration (>= 1).
    seed_covers : int
        Randomised greedy covers built besides the deterministic one (>= 0);
        each is toured cheaply and the shortest seeds the local search.
    """

    time_limit_s: float = 60.0
    closed_tour: bool = True
    ilp: bool = True
    ilp_time_limit_s: float = 10.0
    ilp_max_nodes: int = 2000
    ilp_max_vars: int = 3000
    lp_time_limit_s: float = 10.0
    tour_time_limit_s: float = 20.0
    tour_solution_limit: int = 100
    local_search_rounds: int = 20
    move_candidates: int = 24
    lns_iterations: int = 150
    lns_max_remove: int = 4
    seed_covers: int = 2

    def __post_init__(self) -> None:
        _check_positive("time_limit_s", self.time_limit_s)
        if not isinstance(self.closed_tour, bool):
            raise ConfigError(f"{_TABLE}.closed_tour must be true or false, got {self.closed_tour!r}")
        if not isinstance(self.ilp, bool):
            raise ConfigError(f"{_TABLE}.ilp must be true or false, got {self.ilp!r}")
        _check_positive("ilp_time_limit_s", self.ilp_time_limit_s)
        _check_int("ilp_max_nodes", self.ilp_max_nodes, 1)
        _check_int("ilp_max_vars", self.ilp_max_vars, 1)
        _check_positive("lp_time_limit_s", self.lp_time_limit_s)
        _check_positive("tour_time_limit_s", self.tour_time_limit_s)
        _check_int("tour_solution_limit", self.tour_solution_limit, 1)
        _check_int("local_search_rounds", self.local_search_rounds, 0)
        _check_int("move_candidates", self.move_candidates, 1)
        _check_int("lns_iterations", self.lns_iterations, 0)
        _check_int("lns_max_remove", self.lns_max_remove, 1)
        _check_int("seed_covers", self.seed_covers, 0)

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

    def to_dict(self) -> dict[str, Any]:
        """The resolved settings, TOML key -> value."""
        return asdict(self)
