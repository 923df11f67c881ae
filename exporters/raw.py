"""Neutral mission <-> raw MISSION_ITEM_INT rows, and read-back comparison.

This is the wire form the upload sends (MAVSDK ``mission_raw.MissionItem`` has the same
fields): ``x`` / ``y`` are int32 (degrees * 1e7 for positional frames, the integer
param5 / param6 for frame 2), params 1-4 and ``z`` travel as float32.

Firmware conventions (research notes mavlink.md §3.2 / §3.3):

* ArduPilot: row 0 is the home placeholder (frame 0 GLOBAL, NAV_WAYPOINT, home lat/lon,
  AMSL altitude); the mission's items follow from seq 1. The vehicle overwrites row 0
  with its real home.
* PX4: no home row; seq 0 is the first item.

``seq`` is always derived from position, never taken from the input; exactly one row
has ``current = 1`` (row 0), which MAVSDK requires (it refuses an upload with no
current item: ``CURRENT_INVALID``).

Read-back: ArduPilot Copter legitimately changes some items when it stores them
(ardupilot_sitl.md §3.10 and §6). :func:`ardupilot_normalised_row` states those changes
and :func:`compare_missions` accepts them when asked
(``expect_ardupilot_normalisation=True``):

* non-location items sent with frame 2 (MISSION) come back with frame 0;
* NAV_WAYPOINT (16) params 2..4 come back 0 (Copter stores only the hold time);
* NAV_LAND (21) param 4 comes back 1;
* DO_MOUNT_CONTROL (205) param 7 (``z``) comes back 2;
* DO_GIMBAL_MANAGER_PITCHYAW (1000) pitch (p1) comes back as an int8 and yaw (p2) as
  an int16 whole degree, truncated toward zero (-1.1048 -> -1, 103.3804 -> 103,
  -0.855 -> 0, measured); its rates p3 / p4 are int8 as well (``AP_Mission.h``
  ``gimbal_manager_pitchyaw_Command``, from the source);
* the altitude ``z`` of a positional item comes back truncated toward zero to whole
  centimetres (``AP_Mission`` stores ``int32(float(z) * 100.0f)``);
* row 0 (home) is the vehicle's real home, so it is not compared.

Anything else that differs is reported (a NAV_WAYPOINT hold p1, which Copter keeps
as whole seconds, too: a fractional hold flies shorter than written).  Each accepted
change is "either the sent value or the stored one", so a vehicle that stores
exactly what it received also passes.

Positions as stored
-------------------
:func:`stored_position` is the one place that says where a vehicle will put a
position it is sent: latitude / longitude as int32 1e-7 degrees (exactly as
:func:`to_raw_items` rounds them), the altitude as float32 and, on ArduPilot,
truncated toward zero to whole centimetres.  :mod:`exporters.validate` checks the
mission at these positions, and :data:`ROUNDING_MARGIN_M` bounds how far they can
be from the planned ones.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields, replace
from typing import Iterable, Literal, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from exporters.errors import ExportError
from exporters.mission import HomePosition, Mission, MissionItem

__all__ = [
    "RawItem",
    "RawMissionError",
    "Difference",
    "to_raw_items",
    "from_raw_items",
    "compare_missions",
    "ardupilot_normalised_row",
    "home_row",
    "latlon_to_e7",
    "stored_altitude_m",
    "stored_position",
    "ROUNDING_MARGIN_M",
    "RAW_FIELDS",
    "COMPARED_FIELDS",
    "POSITIONAL_FRAMES",
    "MISSION_FRAME",
]

logger = logging.getLogger(__name__)

Firmware = Literal["ardupilot", "px4"]

#: MAV_FRAME values whose x / y are latitude / longitude (degE7 on the wire):
#: 0 GLOBAL, 3 GLOBAL_RELATIVE_ALT, 10 GLOBAL_TERRAIN_ALT and their deprecated _INT twins 5, 6, 11.
POSITIONAL_FRAMES: frozenset[int] = frozenset({0, 3, 5, 6, 10, 11})
#: MAV_FRAME_MISSION: x / y are the command's integer param5 / param6.
MISSION_FRAME = 2

_INT32_MIN = -(2**31)
_INT32_MAX = 2**31 - 1
_FIRMWARES = ("ardupilot", "px4")

# MAV_CMD numbers used by the normalisation rules.
_CMD_NAV_WAYPOINT = 16
_CMD_NAV_LAND = 21
_CMD_DO_MOUNT_CONTROL = 205
_CMD_DO_GIMBAL_MANAGER_PITCHYAW = 1000
#: ArduPilot stores DO_GIMBAL_MANAGER_PITCHYAW p1..p4 as these integer types (AP_Mission.h).
_AP_GIMBAL_INT_PARAMS = {"param1": (-128, 127), "param2": (-32768, 32767), "param3": (-128, 127),
                         "param4": (-128, 127)}

#: Largest distance (m) between a planned position and the position a vehicle stores
#: for it, rounded up to a safe value.  A planner that keeps ``safety + ROUNDING_MARGIN_M``
#: from every mesh can never have the storage eat into the safety distance.
#:
#: Derivation (WGS84):
#:
#: * latitude: int32 1e-7 deg; 1e-7 deg of latitude is at most 1.117 cm (meridian
#:   radius at the poles, 6,399,594 m), so rounding to nearest moves a point by at
#:   most 0.559 cm;
#: * longitude: 1e-7 deg is 1.113 cm * cos(latitude) <= 1.113 cm: at most 0.557 cm;
#: * altitude: float32 (half an ulp: 0.003 cm below 1,024 m), then on ArduPilot
#:   ``int32(z * 100.0f)`` truncates toward zero to whole centimetres: < 1 cm, plus
#:   the float32 product's rounding (< 0.005 cm below 1,024 m): < 1.01 cm;
#: * together: sqrt(0.559^2 + 0.557^2 + 1.01^2) = 1.28 cm for what this package
#:   uploads.  A ground station that re-reads the 8-decimal ``.waypoints`` file
#:   (0.056 cm more per horizontal axis) and TRUNCATES to 1e-7 deg instead of
#:   rounding (a full step, 1.117 / 1.113 cm) stays within
#:   sqrt(1.173^2 + 1.169^2 + 1.01^2) = 1.94 cm.
#:
#: Rounded up to 2.5 cm (headroom for float32 altitudes of a few km AMSL).
ROUNDING_MARGIN_M: float = 0.025


class RawMissionError(ExportError):
    """A mission cannot be expressed as MISSION_ITEM_INT rows (or rows not as a mission).

    An :class:`exporters.errors.ExportError` (hence a ``ValueError``).

    The message names the item (seq, command, label), the field, the value and what to do.
    """


@dataclass(frozen=True, slots=True)
class RawItem:
    """One MISSION_ITEM_INT row, exactly as it goes on the wire.

    Attributes
    ----------
    seq : int
        Position in the uploaded list (0-based; on ArduPilot row 0 is home).
    frame : int
        MAV_FRAME.
    command : int
        MAV_CMD.
    current : int
        1 for row 0, else 0.
    autocontinue : int
        0 or 1.
    param1, param2, param3, param4 : float
        Command parameters (float32 on the wire; NaN allowed).
    x, y : int
        int32: latitude / longitude * 1e7 for positional frames, param5 / param6 for frame 2.
    z : float
        Altitude in metres (frame semantics) or param7 (float32 on the wire).
    mission_type : int
        MAV_MISSION_TYPE (0 = mission).
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0


#: Field names of :class:`RawItem` in wire order.
RAW_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(RawItem))


@dataclass(frozen=True, slots=True)
class Difference:
    """One field of one row that came back different from what was sent.

    ``seq == -1`` and ``field == "count"`` means the number of rows differs.
    """

    seq: int
    field: str
    sent: float | int
    got: float | int

    def __str__(self) -> str:
        if self.field == "count":
            return f"item count: sent {self.sent}, vehicle has {self.got}"
        return f"seq {self.seq} {self.field}: sent {self.sent!r}, got {self.got!r}"


def _check_firmware(firmware: str) -> Firmware:
    if firmware not in _FIRMWARES:
        raise RawMissionError(f"firmware must be one of {_FIRMWARES}, got {firmware!r}")
    return firmware  # type: ignore[return-value]


def _describe(seq: int, item: MissionItem) -> str:
    label = f" ({item.label!r})" if item.label else ""
    return f"item seq {seq} (command {item.command}, frame {item.frame}){label}"


def latlon_to_e7(value_deg: ArrayLike) -> NDArray[np.int64]:
    """Latitude / longitude as MISSION_ITEM_INT carries them: int32 1e-7 degrees.

    ``rint(value * 1e7)`` (round to nearest, half to even).  The single rule used by
    :func:`to_raw_items` (what is uploaded) and :func:`stored_position` (what is checked).

    Parameters
    ----------
    value_deg : float or (n,) float64
        Degrees, finite.

    Returns
    -------
    int64 ndarray, same shape (0-d for a scalar)
        Degrees * 1e7.
    """
    return np.rint(np.asarray(value_deg, dtype=np.float64) * 1e7).astype(np.int64)


def stored_altitude_m(alt_m: ArrayLike, firmware: str) -> NDArray[np.float64]:
    """The altitude a vehicle stores, and flies, for a positional item sent with ``z = alt_m``.

    ``z`` travels as float32; ArduPilot then keeps ``int32(z * 100.0f)`` centimetres
    (``AP_Mission::mavlink_int_to_mission_cmd``; C's float -> int conversion
    truncates toward zero), PX4 keeps the float32.

    Parameters
    ----------
    alt_m : float or (n,) float64
        Metres, in the item's frame (above home for frame 3, AMSL for frame 0).
    firmware : {"ardupilot", "px4"}

    Returns
    -------
    (n,) float64 (0-d for a scalar)
        Metres (NaN stays NaN).
    """
    fw = _check_firmware(firmware)
    with np.errstate(invalid="ignore", over="ignore"):
        z32 = np.asarray(alt_m, dtype=np.float64).astype(np.float32)
        if fw == "ardupilot":
            cm = np.trunc(z32 * np.float32(100.0))
            return cm.astype(np.float64) / 100.0
    return z32.astype(np.float64)


def stored_position(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike,
                    firmware: str) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Where a vehicle will put positions it is sent (the positions to check).

    Latitude / longitude are quantised exactly as :func:`to_raw_items` sends them
    (:func:`latlon_to_e7`), the altitude as :func:`stored_altitude_m`.  The distance
    to the planned position is at most :data:`ROUNDING_MARGIN_M`.

    Parameters
    ----------
    lat_deg, lon_deg : float or (n,) float64
        Degrees, finite, within [-90, 90] / [-180, 180].
    alt_m : float or (n,) float64
        Metres, in the item's frame.
    firmware : {"ardupilot", "px4"}

    Returns
    -------
    lat_deg, lon_deg, alt_m : (n,) float64 (0-d for scalars)
    """
    return (latlon_to_e7(lat_deg) / 1e7, latlon_to_e7(lon_deg) / 1e7, stored_altitude_m(alt_m, firmware))


def _degrees_to_e7(value_deg: float, what: str, limit_deg: float, where: str) -> int:
    if not math.isfinite(value_deg):
        raise RawMissionError(f"{where}: {what} = {value_deg!r} is not a finite number; "
                              "a positional item needs a real coordinate")
    if abs(value_deg) > limit_deg:
        raise RawMissionError(f"{where}: {what} = {value_deg!r} deg is outside "
                              f"[-{limit_deg:g}, {limit_deg:g}]")
    return int(latlon_to_e7(value_deg))


def _integral_param(value: float, name: str, where: str) -> int:
    if not math.isfinite(value) or value != math.floor(value):
        raise RawMissionError(
            f"{where}: {name} = {value!r} is not an integer; frame-2 (MISSION) items carry "
            f"param5/param6 as int32 on the wire (e.g. GIMBAL_MANAGER_FLAGS 16), so use a "
            f"whole number (0 when unused, never NaN)")
    as_int = int(value)
    if not _INT32_MIN <= as_int <= _INT32_MAX:
        raise RawMissionError(f"{where}: {name} = {value!r} does not fit in int32")
    return as_int


def _row(seq: int, item: MissionItem) -> RawItem:
    where = _describe(seq, item)
    if item.frame in POSITIONAL_FRAMES:
        x = _degrees_to_e7(item.x_lat_deg, "x_lat_deg", 90.0, where)
        y = _degrees_to_e7(item.y_lon_deg, "y_lon_deg", 180.0, where)
    elif item.frame == MISSION_FRAME:
        x = _integral_param(item.x_lat_deg, "param5 (x_lat_deg)", where)
        y = _integral_param(item.y_lon_deg, "param6 (y_lon_deg)", where)
    else:
        raise RawMissionError(
            f"{where}: frame {item.frame} is not supported; use a global frame "
            f"{sorted(POSITIONAL_FRAMES)} for positions or 2 (MISSION) for DO/CONDITION items")
    return RawItem(seq=seq, frame=int(item.frame), command=int(item.command),
                   current=1 if seq == 0 else 0, autocontinue=1 if item.autocontinue else 0,
                   param1=float(item.param1), param2=float(item.param2),
                   param3=float(item.param3), param4=float(item.param4),
                   x=x, y=y, z=float(item.z_alt_m), mission_type=0)


def home_row(home: HomePosition) -> RawItem:
    """The ArduPilot home placeholder row (seq 0, frame 0 GLOBAL, NAV_WAYPOINT, AMSL altitude)."""
    where = "home position"
    return RawItem(seq=0, frame=0, command=_CMD_NAV_WAYPOINT, current=1, autocontinue=1,
                   param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                   x=_degrees_to_e7(home.lat_deg, "lat_deg", 90.0, where),
                   y=_degrees_to_e7(home.lon_deg, "lon_deg", 180.0, where),
                   z=float(home.alt_amsl_m), mission_type=0)


def to_raw_items(mission: Mission) -> list[RawItem]:
    """Convert a neutral mission into the MISSION_ITEM_INT rows to upload.

    Parameters
    ----------
    mission : Mission
        The neutral mission; ``mission.firmware`` selects the convention.

    Returns
    -------
    list of RawItem
        ``len(mission) + 1`` rows for ArduPilot (row 0 = home placeholder), ``len(mission)``
        for PX4. ``seq`` is the list position; row 0 has ``current = 1``.

    Raises
    ------
    RawMissionError
        Unknown firmware, an unsupported frame, a non-finite or out-of-range latitude /
        longitude, or a non-integral / NaN param5/param6 on a frame-2 item.
    """
    firmware = _check_firmware(mission.firmware)
    rows: list[RawItem] = []
    offset = 0
    if firmware == "ardupilot":
        rows.append(home_row(mission.home))
        offset = 1
    for i, item in mission.enumerated():
        rows.append(_row(i + offset, item))
    return rows


def from_raw_items(items: Sequence[RawItem] | Iterable[RawItem], firmware: str,
                   home: HomePosition | None = None) -> Mission:
    """Inverse of :func:`to_raw_items`: rows (e.g. a download) back into a neutral mission.

    Parameters
    ----------
    items : sequence of RawItem (or anything with the same attributes, e.g. MAVSDK
        ``mission_raw.MissionItem``)
        Rows in seq order; their ``seq`` must be 0..n-1.
    firmware : {"ardupilot", "px4"}
        On ArduPilot row 0 is home and is not a mission item.
    home : HomePosition, optional
        The mission's home. Default: row 0 on ArduPilot; required for PX4.

    Returns
    -------
    Mission
        Items with lat/lon in degrees (x / 1e7) for positional frames and float param5/6
        for frame 2; labels are empty.

    Raises
    ------
    RawMissionError
        Out-of-order seq, a missing home row on ArduPilot, or PX4 without ``home``.
    """
    fw = _check_firmware(firmware)
    rows = list(items)
    for i, r in enumerate(rows):
        if int(r.seq) != i:
            raise RawMissionError(f"row {i} has seq {r.seq}; rows must be in seq order 0..{len(rows) - 1}")
    if fw == "ardupilot":
        if not rows:
            raise RawMissionError("an ArduPilot mission needs row 0 (home); got no rows")
        if home is None:
            h = rows[0]
            home = HomePosition(lat_deg=h.x / 1e7, lon_deg=h.y / 1e7, alt_amsl_m=float(h.z))
        rows = rows[1:]
    elif home is None:
        raise RawMissionError("a PX4 mission has no home row: pass home=HomePosition(...)")
    out = []
    for r in rows:
        frame = int(r.frame)
        if frame in POSITIONAL_FRAMES:
            x, y = r.x / 1e7, r.y / 1e7
        else:
            x, y = float(r.x), float(r.y)
        out.append(MissionItem(command=int(r.command), frame=frame,
                               param1=float(r.param1), param2=float(r.param2),
                               param3=float(r.param3), param4=float(r.param4),
                               x_lat_deg=x, y_lon_deg=y, z_alt_m=float(r.z),
                               autocontinue=bool(r.autocontinue)))
    return Mission(home=home, items=tuple(out), firmware=fw)


def _same_f32(a: float, b: float) -> bool:
    fa, fb = np.float32(a), np.float32(b)
    if np.isnan(fa) or np.isnan(fb):
        return bool(np.isnan(fa) and np.isnan(fb))
    return bool(fa == fb)


def _trunc_int(value: float, limits: tuple[int, int]) -> float:
    """float32 ``value`` converted to a C integer type: truncated toward zero (NaN kept)."""
    v = float(np.float32(value))
    if not math.isfinite(v):
        return v
    return float(min(max(math.trunc(v), limits[0]), limits[1]))


def ardupilot_normalised_row(row: RawItem) -> RawItem:
    """``row`` with the storage normalisations ArduPilot Copter is known to apply, as read back.

    The changes of the module docstring, the ones :func:`compare_missions` accepts:
    frame 2 -> 0 for non-location items, NAV_WAYPOINT p2..p4 -> 0, NAV_LAND p4 -> 1,
    DO_MOUNT_CONTROL z -> 2, DO_GIMBAL_MANAGER_PITCHYAW p1 / p2 (and rates p3 / p4)
    -> whole degrees truncated toward zero, positional altitudes truncated toward
    zero to whole centimetres (:func:`stored_altitude_m`).  Row 0 (home) is returned
    unchanged: the vehicle replaces it with its real home.  Copter also keeps the
    NAV_WAYPOINT hold (p1) as whole seconds; that is deliberately NOT applied here,
    so a fractional hold, which would fly shorter than written, is reported.

    Parameters
    ----------
    row : RawItem
        As uploaded (:func:`to_raw_items`).

    Returns
    -------
    RawItem
    """
    if row.seq == 0:
        return row
    changes: dict[str, float | int] = {}
    if row.frame == MISSION_FRAME:
        changes["frame"] = 0
    elif row.frame in POSITIONAL_FRAMES:
        changes["z"] = float(stored_altitude_m(row.z, "ardupilot"))
    if row.command == _CMD_NAV_WAYPOINT:
        changes.update(param2=0.0, param3=0.0, param4=0.0)
    elif row.command == _CMD_NAV_LAND:
        changes["param4"] = 1.0
    elif row.command == _CMD_DO_MOUNT_CONTROL:
        changes["z"] = 2.0
    elif row.command == _CMD_DO_GIMBAL_MANAGER_PITCHYAW:
        for name, limits in _AP_GIMBAL_INT_PARAMS.items():
            changes[name] = _trunc_int(getattr(row, name), limits)
    return replace(row, **changes)  # type: ignore[arg-type]


def _same_stored_alt(stored: float, got: float) -> bool:
    """A read-back altitude equals a whole-centimetre value up to float32 rounding (4 ulps)."""
    a, b = float(stored), float(got)
    if not (math.isfinite(a) and math.isfinite(b)):
        return False
    return abs(a - b) <= 4.0 * float(np.spacing(np.float32(max(abs(a), 1.0))))


#: Fields compared on read-back. ``current`` is the vehicle's execution state, not part of
#: the stored mission, and ``seq`` is the row index, so neither is compared.
COMPARED_FIELDS: tuple[str, ...] = ("frame", "command", "autocontinue", "param1", "param2",
                                    "param3", "param4", "x", "y", "z", "mission_type")
_FLOAT_FIELDS = frozenset({"param1", "param2", "param3", "param4", "z"})


def compare_missions(sent_raw: Sequence[RawItem], received_raw: Sequence[object], firmware: str, *,
                     expect_ardupilot_normalisation: bool = False) -> list[Difference]:
    """Compare what was uploaded with what the vehicle reports, field by field.

    Parameters
    ----------
    sent_raw : sequence of RawItem
        Rows as uploaded (:func:`to_raw_items`).
    received_raw : sequence of RawItem-like
        Rows downloaded back (``RawItem`` or MAVSDK ``mission_raw.MissionItem``; any object
        with the RawItem attribute names).
    firmware : {"ardupilot", "px4"}
        Selects whether row 0 is home.
    expect_ardupilot_normalisation : bool
        Accept the changes ArduPilot makes on storage (:func:`ardupilot_normalised_row`)
        and skip row 0. Only meaningful with ``firmware="ardupilot"``. Default False:
        every field must come back as sent.

    Returns
    -------
    list of Difference
        Empty when the vehicle holds the mission that was sent. Floats are compared after
        float32 rounding (their wire type); NaN equals NaN; int fields exactly.
    """
    fw = _check_firmware(firmware)
    normalise = expect_ardupilot_normalisation and fw == "ardupilot"
    diffs: list[Difference] = []
    if len(sent_raw) != len(received_raw):
        diffs.append(Difference(seq=-1, field="count", sent=len(sent_raw), got=len(received_raw)))
    for seq, (s, g) in enumerate(zip(sent_raw, received_raw)):
        if normalise and seq == 0:
            continue  # the vehicle's real home replaces the placeholder
        stored = ardupilot_normalised_row(s) if normalise else s
        for name in COMPARED_FIELDS:
            got = getattr(g, name)
            allowed = [getattr(s, name), getattr(stored, name)]
            if name in _FLOAT_FIELDS:
                ok = any(_same_f32(a, got) for a in allowed)
                if not ok and normalise and name == "z" and s.frame in POSITIONAL_FRAMES:
                    ok = _same_stored_alt(stored.z, got)
            else:
                ok = int(got) in [int(a) for a in allowed]
            if not ok:
                diffs.append(Difference(seq=seq, field=name, sent=getattr(s, name), got=got))
    return diffs
