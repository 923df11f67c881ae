"""Local structure frame <-> WGS84, exactly, with one pyproj pipeline.

The pipeline (research/mavlink.md section 4) is::

    affine (heading rotation: local x, y -> East, North)
    -> inverse topocentric (ENU about the anchor -> ECEF, WGS84 ellipsoid)
    -> inverse cart (ECEF -> geodetic radians)
    -> unitconvert (radians -> degrees)

so ``E = x sin(h) - y cos(h)``, ``N = x cos(h) + y sin(h)`` with ``h`` the
compass heading of local +x.  Its input axis order is (x, y, z) and output
(lon, lat, h): the traditional GIS order that ``always_xy=True`` gives for
CRS-based transformers; this module always returns ``[lat, lon, alt]``
columns.  Every call uses ``errcheck=True`` so a PROJ failure raises instead of
returning ``inf``.

Heights: the anchor's AMSL altitude is used as the ellipsoidal ``h_0`` and
outputs are read as AMSL (error ~ h / R, about 1e-5 relative; a geoid model
would need PROJ grid files the wheel does not ship).  Earth curvature is
handled: a point 700 m away at local z = 0 comes out 0.039 m above the anchor.

>>> frame = LocalFrame.from_anchor(GeoAnchor(lat_deg=0.0, lon_deg=0.0, alt_amsl_m=0.0, heading_deg=0.0))
>>> lat, lon, alt = frame.to_wgs84([[1000.0, 0.0, 0.0]])[0]   # 1 km along +x = north
>>> round(float(lat), 6), round(float(lon), 6), round(float(alt), 3)   # curvature: d**2 / 2R
(0.009044, 0.0, 0.079)
>>> yaw, pitch = frame.direction_to_yaw_pitch([[0.0, -1.0, -1.0]])  # +y is west here, -y is east
>>> float(yaw[0]), round(float(pitch[0]), 6)
(90.0, -45.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import Transformer
from pyproj.enums import TransformDirection
from pyproj.exceptions import ProjError

from geo.anchor import GeoAnchor
from geo.errors import GeoreferenceError

__all__ = ["LocalFrame", "pipeline_string"]


def pipeline_string(anchor: GeoAnchor) -> str:
    """The PROJ pipeline string for ``anchor`` (local x, y, z -> lon, lat, h).

    Parameters
    ----------
    anchor : GeoAnchor
        Origin and heading of the local frame.

    Returns
    -------
    str
        A ``+proj=pipeline`` definition usable with ``Transformer.from_pipeline``.
    """
    a = math.radians(anchor.heading_deg)
    s, c = math.sin(a), math.cos(a)
    return (
        "+proj=pipeline "
        f"+step +proj=affine +s11={s!r} +s12={-c!r} +s21={c!r} +s22={s!r} "
        f"+step +inv +proj=topocentric +ellps=WGS84 +lat_0={anchor.lat_deg!r} "
        f"+lon_0={anchor.lon_deg!r} +h_0={anchor.alt_amsl_m!r} "
        "+step +inv +proj=cart +ellps=WGS84 "
        "+step +proj=unitconvert +xy_in=rad +xy_out=deg"
    )


def _as_points(values: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == 3:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise GeoreferenceError(f"{name} must have shape (n, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise GeoreferenceError(f"{name} row {bad} is not finite: {arr[bad].tolist()}")
    return arr


@dataclass(frozen=True, slots=True, eq=False)
class LocalFrame:
    """A georeferenced local frame: converts points and directions to WGS84.

    Build it with :meth:`from_anchor`; the pyproj transformer is built once.

    Attributes
    ----------
    anchor : GeoAnchor
        Origin (WGS84, AMSL) and compass heading of local +x.
    """

    anchor: GeoAnchor
    _transformer: Any
    _rot_local_to_en: NDArray[np.float64]

    @classmethod
    def from_anchor(cls, anchor: GeoAnchor) -> "LocalFrame":
        """Build the frame of ``anchor`` (one pyproj pipeline).

        Raises
        ------
        GeoreferenceError
            ``anchor`` is not a :class:`GeoAnchor` or PROJ cannot build the pipeline.
        """
        if not isinstance(anchor, GeoAnchor):
            raise GeoreferenceError(f"LocalFrame.from_anchor needs a GeoAnchor, got {type(anchor).__name__}")
        try:
            transformer = Transformer.from_pipeline(pipeline_string(anchor))
        except ProjError as exc:  # pragma: no cover - PROJ < 8 has no topocentric
            raise GeoreferenceError(f"PROJ cannot build the local-frame pipeline ({exc}); needs PROJ >= 8") from exc
        a = math.radians(anchor.heading_deg)
        rot = np.array([[math.sin(a), -math.cos(a)], [math.cos(a), math.sin(a)]], dtype=np.float64)
        rot.setflags(write=False)
        return cls(anchor=anchor, _transformer=transformer, _rot_local_to_en=rot)

    def to_wgs84(self, points_m: ArrayLike) -> NDArray[np.float64]:
        """Local points to WGS84.

        Parameters
        ----------
        points_m : (n, 3) float64, metres, local frame
            A single point of shape (3,) is accepted too.

        Returns
        -------
        (n, 3) float64
            Columns latitude (deg), longitude (deg), altitude (m AMSL).

        Raises
        ------
        GeoreferenceError
            Wrong shape, non-finite input, or PROJ fails.
        """
        p = _as_points(points_m, "points_m")
        if p.shape[0] == 0:
            return np.empty((0, 3), dtype=np.float64)
        try:
            lon, lat, h = self._transformer.transform(p[:, 0], p[:, 1], p[:, 2], errcheck=True)
        except ProjError as exc:
            raise GeoreferenceError(f"cannot georeference the points: {exc}") from exc
        out = np.column_stack([np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64),
                               np.asarray(h, dtype=np.float64)])
        out[:, 1] = ((out[:, 1] + 180.0) % 360.0) - 180.0
        return out

    def from_wgs84(self, latlonalt: ArrayLike) -> NDArray[np.float64]:
        """WGS84 points to the local frame (inverse of :meth:`to_wgs84`).

        Parameters
        ----------
        latlonalt : (n, 3) float64
            Columns latitude (deg, [-90, 90]), longitude (deg), altitude (m AMSL).

        Returns
        -------
        (n, 3) float64, metres, local frame

        Raises
        ------
        GeoreferenceError
            Wrong shape, non-finite input, latitude off the globe, or PROJ fails.
        """
        q = _as_points(latlonalt, "latlonalt")
        if q.shape[0] == 0:
            return np.empty((0, 3), dtype=np.float64)
        bad = np.flatnonzero(np.abs(q[:, 0]) > 90.0)
        if bad.size:
            raise GeoreferenceError(f"latlonalt row {int(bad[0])} has latitude {q[bad[0], 0]} outside [-90, 90]")
        try:
            x, y, z = self._transformer.transform(q[:, 1], q[:, 0], q[:, 2],
                                                  direction=TransformDirection.INVERSE, errcheck=True)
        except ProjError as exc:
            raise GeoreferenceError(f"cannot convert WGS84 points to the local frame: {exc}") from exc
        return np.column_stack([np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64),
                                np.asarray(z, dtype=np.float64)])

    def local_to_enu_directions(self, directions: ArrayLike) -> NDArray[np.float64]:
        """Rotate local direction vectors to East-North-Up at the anchor.

        Parameters
        ----------
        directions : (n, 3) float64, local frame (any length)

        Returns
        -------
        (n, 3) float64, East, North, Up components (same length as the input)
        """
        d = _as_points(directions, "directions")
        en = d[:, :2] @ self._rot_local_to_en.T
        return np.column_stack([en, d[:, 2]])

    def direction_to_yaw_pitch(self, directions: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Compass yaw and pitch of local view directions.

        The tangent plane at the anchor is used (meridian convergence over a
        few hundred metres is < 0.01 deg).

        Parameters
        ----------
        directions : (n, 3) float64, local frame, non-zero (need not be unit)

        Returns
        -------
        yaw_north_deg : (n,) float64
            Degrees clockwise from true north, in [0, 360) (MAVLink "positive to
            the right"); 0 for a vertical direction.
        pitch_deg : (n,) float64
            Degrees above the horizon, in [-90, 90] (negative = down).

        Raises
        ------
        GeoreferenceError
            A direction is zero or not finite.
        """
        enu = self.local_to_enu_directions(directions)
        norm = np.linalg.norm(enu, axis=1)
        zero = np.flatnonzero(norm <= 1e-12)
        if zero.size:
            raise GeoreferenceError(f"directions row {int(zero[0])} is the zero vector; a view direction needs a length")
        horiz = np.hypot(enu[:, 0], enu[:, 1])
        yaw = np.degrees(np.arctan2(enu[:, 0], enu[:, 1])) % 360.0
        yaw = np.where(horiz <= 1e-12 * norm, 0.0, yaw)
        yaw = np.where(yaw >= 360.0, 0.0, yaw) + 0.0
        pitch = np.degrees(np.arctan2(enu[:, 2], horiz))
        return yaw, pitch

    def yaw_pitch_to_direction(self, yaw_north_deg: ArrayLike, pitch_deg: ArrayLike) -> NDArray[np.float64]:
        """Unit local directions for compass yaws and pitches (inverse of :meth:`direction_to_yaw_pitch`).

        Parameters
        ----------
        yaw_north_deg, pitch_deg : (n,) float64, degrees

        Returns
        -------
        (n, 3) float64, unit vectors in the local frame
        """
        yaw = np.radians(np.atleast_1d(np.asarray(yaw_north_deg, dtype=np.float64)))
        pitch = np.radians(np.atleast_1d(np.asarray(pitch_deg, dtype=np.float64)))
        if yaw.shape != pitch.shape or yaw.ndim != 1:
            raise GeoreferenceError(f"yaw_north_deg and pitch_deg must be (n,) of equal length, got {yaw.shape}, {pitch.shape}")
        en = np.column_stack([np.sin(yaw) * np.cos(pitch), np.cos(yaw) * np.cos(pitch)])
        xy = en @ self._rot_local_to_en  # inverse of a rotation = transpose
        return np.column_stack([xy, np.sin(pitch)])
