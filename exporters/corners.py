"""Where ArduCopter rounds a corner, and whether the rounded corner provably keeps the safety distance.

ArduCopter flies a waypoint without a hold, followed by another waypoint at a
different position, as a *fast waypoint*: it does not stop there but blends the
end of one leg into the start of the next (``ModeAuto::set_next_wp``,
research/ardupilot_sitl.md section 3).  The flown corner is then not the
checked polyline.  How far it can stray follows from the firmware's S-curves
(``libraries/AP_Math/SCurve.cpp``, ``SCurve::advance_target_along_track``, 4.7):

* every leg is planned rest to rest with a symmetric jerk-limited profile, so
  its deceleration phase covers at most half of it;
* the next leg starts only while the current one is decelerating and has at
  most the next leg's acceleration time left, and runs alone once the current
  one has ended, so during the blend the target is
  ``C - r * d_in + q * d_out`` with ``0 <= r <= L_in / 2`` and
  ``0 <= q <= L_out / 2`` (``C`` the corner, ``d_in`` / ``d_out`` the unit leg
  directions, ``L`` the leg lengths); at most two legs blend at once (a short
  leg's blend into it has ended before its own deceleration starts).

That set is a parallelogram with ``C`` as a vertex, so every blended target
lies within :func:`corner_radius_m` ``= max(r0, q1, |q1 d_out - r0 d_in|)`` of
``C`` (a convex function is largest at a vertex), and within
``h = r0 q1 sin(turn) / |D|`` of its diagonal ``D`` from ``C - r0 d_in`` to
``C + q1 d_out`` (:func:`corner_diagonal`).  A corner is **provably clear**
(:func:`corners_clear`) when the exact distance from ``C`` to the structure is
at least the safety distance plus that radius, or the exact distance from the
diagonal is at least the safety distance plus ``h``, and the exact distance to
every no-fly zone exceeds the radius: the whole parallelogram, and so the
rounded corner, keeps the safety distance.  The bound uses only the geometry (no speed, jerk or wind), so it
holds for any WPNAV_SPEED / ACCEL / JERK.  It bounds the *target*; the
vehicle's tracking error from its target is the same on a corner as on the
straight legs, which the safety distance already covers.

Corners that are not provably clear get a hold (a stop: the corner is flown
as checked) in :func:`exporters.build.build_missions`, and
:func:`exporters.validate.validate_mission` rejects any that remain.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from exporters.mission import MissionItem
from exporters.profiles import CMD

__all__ = ["SAME_POSITION_M", "corner_diagonal", "corner_radius_m", "corners_clear", "pass_through_corners",
           "unclear_corners"]

#: consecutive waypoints closer than this are the same position (a hold pair, coordinate rounding), metres
SAME_POSITION_M = 0.05


def corner_radius_m(a_m: NDArray[np.float64], c_m: NDArray[np.float64], b_m: NDArray[np.float64]) -> float:
    """Largest distance from corner ``c`` of the blended S-curve target between legs ``a -> c -> b``, metres.

    Parameters
    ----------
    a_m, c_m, b_m : (3,) float64
        The previous position, the corner (a fast waypoint) and the next position, local metres.

    Returns
    -------
    float
        ``max(r0, q1, |q1 d_out - r0 d_in|)`` with ``r0 = |c - a| / 2``, ``q1 = |b - c| / 2``
        (module docstring).
    """
    a, c, b = (np.asarray(x, np.float64).reshape(3) for x in (a_m, c_m, b_m))
    vin, vout = c - a, b - c
    r0, q1 = 0.5 * float(np.linalg.norm(vin)), 0.5 * float(np.linalg.norm(vout))
    far = 0.5 * float(np.linalg.norm(vout - vin))        # |q1 d_out - r0 d_in|
    return max(r0, q1, far)


def corner_diagonal(a_m: NDArray[np.float64], c_m: NDArray[np.float64], b_m: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """The blend parallelogram's diagonal ``C - r0 d_in -> C + q1 d_out`` and its half-width ``h``, metres.

    Every point of the parallelogram lies within ``h = r0 q1 sin(turn) / |diagonal|`` of that diagonal (its
    other two vertices, ``C`` and ``C - r0 d_in + q1 d_out``, are that far from it), so a diagonal whose exact
    clearance is at least ``safety + h`` proves the rounded corner clear too: a tighter test than the ball
    around ``C`` for gentle turns (``h`` -> 0 when the legs are collinear).

    Returns
    -------
    start, end : (3,) float64
    half_width_m : float
    """
    a, c, b = (np.asarray(x, np.float64).reshape(3) for x in (a_m, c_m, b_m))
    vin, vout = 0.5 * (c - a), 0.5 * (b - c)                 # r0 d_in, q1 d_out
    start, end = c - vin, c + vout
    diag = float(np.linalg.norm(end - start))
    area = float(np.linalg.norm(np.cross(vin, vout)))        # r0 q1 sin(turn)
    return start, end, (area / diag if diag > 0.0 else 0.0)


def pass_through_corners(items: Sequence[MissionItem], positions_m: NDArray[np.float64],
                         start_m: NDArray[np.float64]) -> list[int]:
    """The navigation items ArduCopter flies through without stopping.

    Parameters
    ----------
    items : sequence of MissionItem
        The navigation items of a mission, in order (NAV_TAKEOFF, NAV_WAYPOINT, NAV_LAND).
    positions_m : (n, 3) float64
        Their positions, local metres (as the vehicle stores them).
    start_m : (3,) float64
        Where the vehicle is before the first of them (the takeoff point).

    Returns
    -------
    list of int
        The index into ``items`` of every NAV_WAYPOINT with no hold whose
        next navigation item is a NAV_WAYPOINT at a different position and whose own leg is not of zero
        length: ``ModeAuto::set_next_wp`` blends those, whatever the turn (the firmware may still stop at a
        sharp one, which only makes the flight safer).
    """
    out: list[int] = []
    pts = np.vstack([np.asarray(start_m, np.float64).reshape(1, 3), np.asarray(positions_m, np.float64)])
    for k, it in enumerate(items[:-1]):
        if it.command != CMD.NAV_WAYPOINT or items[k + 1].command != CMD.NAV_WAYPOINT:
            continue
        if math.isfinite(it.param1) and it.param1 > 0:
            continue
        if (np.linalg.norm(pts[k + 2] - pts[k + 1]) < SAME_POSITION_M
                or np.linalg.norm(pts[k + 1] - pts[k]) < SAME_POSITION_M):
            continue
        out.append(k)
    return out


def unclear_corners(items: Sequence[MissionItem], positions_m: NDArray[np.float64], start_m: NDArray[np.float64],
                    checker: Any) -> list[tuple[int, float, float]]:
    """The pass-through corners whose rounding is not provably clear of the structure and the zones.

    Parameters
    ----------
    items, positions_m, start_m
        As for :func:`pass_through_corners`.
    checker : object
        ``segment_clearance_m(a (n, 3), b (n, 3)) -> (n,)``, ``zone_distance_m(p (n, 3)) -> (n,)`` and
        ``safety_distance_m`` (:class:`missionplan.space.safety.SafetyChecker`).

    Returns
    -------
    list of (int, float, float)
        ``(index into items, corner radius m, clearance of the corner m)`` of each corner that fails
        ``clearance >= safety + radius`` or ``zone distance > radius``.
    """
    corners = pass_through_corners(items, positions_m, start_m)
    if not corners:
        return []
    pts = np.vstack([np.asarray(start_m, np.float64).reshape(1, 3), np.asarray(positions_m, np.float64)])
    ok, radius, clear = corners_clear(pts[corners], pts[[k + 1 for k in corners]], pts[[k + 2 for k in corners]],
                                      checker)
    return [(k, float(r), float(c)) for k, r, c, good in zip(corners, radius, clear, ok) if not good]


def corners_clear(a_m: NDArray[np.float64], c_m: NDArray[np.float64], b_m: NDArray[np.float64], checker: Any,
                  margin_m: float = 0.0) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Whether each corner ``c`` between legs ``a -> c -> b`` is provably clear when flown through.

    Proved by either test (module docstring): the ball of :func:`corner_radius_m` around ``c`` keeps the
    safety distance (exact point clearance), or the blend's diagonal keeps safety plus its half-width
    (:func:`corner_diagonal`, exact segment clearance); and the zones are farther from ``c`` than the ball's
    radius.  ``margin_m`` is added to every requirement (the builder's allowance for coordinate rounding).

    Parameters
    ----------
    a_m, c_m, b_m : (n, 3) float64
    checker : object
        ``segment_clearance_m``, ``zone_distance_m``, ``safety_distance_m``.
    margin_m : float

    Returns
    -------
    ok : (n,) bool
    radius_m : (n,) float64
        The ball's radius.
    clearance_m : (n,) float64
        The corner's exact clearance.
    """
    A, C, B = (np.asarray(x, np.float64).reshape(-1, 3) for x in (a_m, c_m, b_m))
    n = C.shape[0]
    if n == 0:
        return np.zeros(0, bool), np.zeros(0), np.zeros(0)
    radius = np.array([corner_radius_m(A[i], C[i], B[i]) for i in range(n)])
    diag = [corner_diagonal(A[i], C[i], B[i]) for i in range(n)]
    S0 = np.array([d[0] for d in diag])
    S1 = np.array([d[1] for d in diag])
    half = np.array([d[2] for d in diag])
    clear = np.asarray(checker.segment_clearance_m(C, C), np.float64)
    clear_diag = np.asarray(checker.segment_clearance_m(S0, S1), np.float64)
    zone = np.asarray(checker.zone_distance_m(C), np.float64)
    safety = float(checker.safety_distance_m) + float(margin_m)
    ok = ((clear >= safety + radius) | (clear_diag >= safety + half)) & (zone > radius + float(margin_m))
    return ok, radius, clear
