"""The neutral mission model: every file format and the upload convert from it.

Field names carry units (MAVSDK / mavwp habit). ``seq`` is never stored: it is
the item's position in :class:`Mission`, derived every time it is needed.

Conventions
-----------
* ``frame`` and ``command`` are MAVLink numbers (pymavlink ``mavutil.mavlink``
  constants); positional items use frame 3 (GLOBAL_RELATIVE_ALT) with
  ``x_lat_deg`` / ``y_lon_deg`` in degrees and ``z_alt_m`` in metres above home;
  non-positional DO / CONDITION items use frame 2 (MISSION).
* ``param1`` .. ``param4`` keep their MAVLink meaning per command; NaN means
  "unset" and is only allowed where the firmware accepts it (checked by the
  builder and the validator, never by this container).
* Item 0 of an ArduPilot upload is the home placeholder; that is added by the
  converters that need it (ArduPilot upload, WPL home row), never stored here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Iterable, Iterator

__all__ = ["MissionItem", "Mission", "HomePosition"]


@dataclass(frozen=True, kw_only=True, slots=True)
class MissionItem:
    """One MAVLink mission item (MISSION_ITEM_INT semantics, floats for x/y).

    Attributes
    ----------
    command : int
        MAV_CMD number (16 NAV_WAYPOINT, 115 CONDITION_YAW, 1000 DO_GIMBAL_MANAGER_PITCHYAW...).
    frame : int
        MAV_FRAME number (3 relative to home for positions, 2 MISSION for DO/CONDITION).
    param1, param2, param3, param4 : float
        Command parameters (NaN = unset where allowed).
    x_lat_deg, y_lon_deg : float
        Latitude / longitude in degrees for positional items, else param5 / param6.
    z_alt_m : float
        Altitude in metres (relative to home in frame 3, AMSL in frame 0), else param7.
    autocontinue : bool
        Continue to the next item automatically (always True for our missions).
    label : str
        Human-readable purpose ("viewpoint 12", "pose 3 photo"...); not sent to the vehicle.
    """

    command: int
    frame: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x_lat_deg: float = 0.0
    y_lon_deg: float = 0.0
    z_alt_m: float = 0.0
    autocontinue: bool = True
    label: str = ""

    @property
    def params(self) -> tuple[float, float, float, float, float, float, float]:
        """The seven MAVLink parameters in order (param5..7 = x, y, z)."""
        return (self.param1, self.param2, self.param3, self.param4,
                self.x_lat_deg, self.y_lon_deg, self.z_alt_m)

    def same_as(self, other: "MissionItem", *, latlon_tol_deg: float = 1.5e-7, tol: float = 1e-4) -> bool:
        """Item equality as a vehicle stores it (NaN equals NaN, int32 lat/lon rounding allowed)."""
        if self.command != other.command or self.frame != other.frame:
            return False
        if bool(self.autocontinue) != bool(other.autocontinue):
            return False
        for i, (a, b) in enumerate(zip(self.params, other.params)):
            if math.isnan(a) or math.isnan(b):
                if not (math.isnan(a) and math.isnan(b)):
                    return False
                continue
            t = latlon_tol_deg if (i in (4, 5) and self.frame not in (2,)) else tol * max(1.0, abs(a))
            if abs(a - b) > t:
                return False
        return True


@dataclass(frozen=True, kw_only=True, slots=True)
class HomePosition:
    """Planned home (the takeoff point): WGS84 degrees and AMSL metres."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


@dataclass(frozen=True, kw_only=True)
class Mission:
    """An ordered, immutable list of items plus the planned home and speeds.

    ``seq`` of an item is its index in :attr:`items` (0-based, home excluded).
    """

    home: HomePosition
    items: tuple[MissionItem, ...] = field(default_factory=tuple)
    firmware: str = "ardupilot"
    cruise_speed_m_s: float = 5.0
    hover_speed_m_s: float = 3.0

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self) -> Iterator[MissionItem]:
        return iter(self.items)

    def __getitem__(self, seq: int) -> MissionItem:
        return self.items[seq]

    def with_items(self, items: Iterable[MissionItem]) -> "Mission":
        """A copy holding ``items`` instead (seq re-derived from the new order)."""
        return replace(self, items=tuple(items))

    def enumerated(self) -> Iterator[tuple[int, MissionItem]]:
        """``(seq, item)`` pairs, seq derived from position."""
        return enumerate(self.items)
