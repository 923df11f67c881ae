"""The geographic anchor of the local structure frame.

The local frame is metres, right-handed, z up.  Its origin sits at
(``lat_deg``, ``lon_deg``, ``alt_amsl_m``) and its +x axis points along the
compass heading ``heading_deg`` (clockwise from true north); +y is 90 deg
counter-clockwise from +x seen from above.

>>> a = GeoAnchor(lat_deg=40.0, lon_deg=-88.0, alt_amsl_m=230.0, heading_deg=-90.0)
>>> a.heading_deg
270.0
>>> GeoAnchor(lat_deg=0.0, lon_deg=190.0, alt_amsl_m=0.0).lon_deg
-170.0
>>> GeoAnchor(lat_deg=91.0, lon_deg=0.0, alt_amsl_m=0.0)
Traceback (most recent call last):
...
geo.errors.GeoreferenceError: geo.lat_deg = 91.0 is off the globe: latitude must be within [-90, 90] degrees
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from geo.errors import GeoreferenceError

__all__ = ["GeoAnchor"]


def _finite(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise GeoreferenceError(f"geo.{name} = {value!r} is not a number; give it in degrees / metres") from None
    if not math.isfinite(v):
        raise GeoreferenceError(f"geo.{name} = {v} is not finite; give a real number")
    return v


@dataclass(frozen=True, slots=True)
class GeoAnchor:
    """WGS84 position and heading of the local frame's origin and +x axis.

    Parameters
    ----------
    lat_deg : float
        Latitude of the local origin, degrees, within [-90, 90].
    lon_deg : float
        Longitude of the local origin, degrees; any finite value, normalised
        to [-180, 180).
    alt_amsl_m : float
        Altitude of the local origin above mean sea level, metres (finite,
        within [-1000, 10000]).
    heading_deg : float
        Compass heading of local +x, degrees clockwise from true north; any
        finite angle, normalised to [0, 360).  90 (the default) makes the local
        frame East-North-Up.

    Raises
    ------
    GeoreferenceError
        A field is not finite or the latitude / altitude is off the globe.
    """

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    heading_deg: float = 90.0

    def __post_init__(self) -> None:
        lat = _finite("lat_deg", self.lat_deg)
        lon = _finite("lon_deg", self.lon_deg)
        alt = _finite("alt_amsl_m", self.alt_amsl_m)
        heading = _finite("heading_deg", self.heading_deg)
        if not -90.0 <= lat <= 90.0:
            raise GeoreferenceError(
                f"geo.lat_deg = {lat} is off the globe: latitude must be within [-90, 90] degrees")
        if not -1000.0 <= alt <= 10000.0:
            raise GeoreferenceError(
                f"geo.alt_amsl_m = {alt} is off the globe: altitude must be within [-1000, 10000] m AMSL")
        lon = ((lon + 180.0) % 360.0) - 180.0
        heading = heading % 360.0
        object.__setattr__(self, "lat_deg", lat)
        object.__setattr__(self, "lon_deg", lon)
        object.__setattr__(self, "alt_amsl_m", alt)
        object.__setattr__(self, "heading_deg", heading + 0.0)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "GeoAnchor":
        """Build from a mapping with the keys of plan.json's ``anchor`` object.

        Raises
        ------
        GeoreferenceError
            A key is missing or a value is bad.
        """
        missing = [k for k in ("lat_deg", "lon_deg", "alt_amsl_m") if k not in d]
        if missing:
            raise GeoreferenceError(f"geo anchor is missing {', '.join('geo.' + k for k in missing)}")
        return cls(lat_deg=d["lat_deg"], lon_deg=d["lon_deg"], alt_amsl_m=d["alt_amsl_m"],
                   heading_deg=d.get("heading_deg", 90.0))

    def to_dict(self) -> dict[str, float]:
        """The four fields as a plain dict (plan.json ``anchor``)."""
        return {"lat_deg": self.lat_deg, "lon_deg": self.lon_deg,
                "alt_amsl_m": self.alt_amsl_m, "heading_deg": self.heading_deg}
