"""Read ``.plan`` and ``.waypoints`` files back into a :class:`Mission` (e.g. after hand edits in QGC).

Only what the writers produce, and what QGroundControl / Mission Planner write
for simple missions, is understood: ``SimpleItem`` items (ComplexItems such as
surveys are refused with a message), QGC WPL 110 with a home row.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from exporters.errors import MissionFileError
from exporters.mission import HomePosition, Mission, MissionItem

__all__ = ["read_mission_file", "read_plan", "read_waypoints"]

_FIRMWARE = {3: "ardupilot", 12: "px4"}


def _f(value: Any, where: str) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionFileError(f"{where} must be a number or null, got {value!r}")
    return float(value)


def read_plan(path: str | os.PathLike[str]) -> Mission:
    """Read a QGroundControl ``.plan`` file.

    Raises
    ------
    MissionFileError
        Not JSON, wrong fileType / version, or an item QGC itself would refuse.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MissionFileError(f"cannot read {p} as a .plan (JSON): {exc}") from exc
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(f"{p}: fileType must be 'Plan'")
    if doc.get("version") != 1:
        raise MissionFileError(f"{p}: plan version {doc.get('version')!r} is not supported (need 1)")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(f"{p}: the 'mission' object is missing")
    home = mission.get("plannedHomePosition")
    if not isinstance(home, list) or len(home) != 3:
        raise MissionFileError(f"{p}: mission.plannedHomePosition must be [lat, lon, alt_amsl]")
    fw = mission.get("firmwareType")
    firmware = _FIRMWARE.get(fw) if isinstance(fw, int) else None
    if firmware is None:
        raise MissionFileError(f"{p}: mission.firmwareType {fw!r} is not ArduPilot (3) or PX4 (12)")
    items = []
    for k, it in enumerate(mission.get("items", [])):
        where = f"{p}: mission.items[{k}]"
        if not isinstance(it, dict) or it.get("type") != "SimpleItem":
            kind = it.get("complexItemType", it.get("type")) if isinstance(it, dict) else it
            raise MissionFileError(f"{where} is {kind!r}; only SimpleItem items can be read (convert complex "
                                   "items to waypoints in QGC first)")
        params = it.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise MissionFileError(f"{where}.params must have exactly 7 values")
        if not isinstance(it.get("autoContinue"), bool):
            raise MissionFileError(f"{where}.autoContinue must be true or false")
        try:
            command, frame = int(it["command"]), int(it["frame"])
        except (KeyError, TypeError, ValueError):
            raise MissionFileError(f"{where} needs numeric command and frame") from None
        v = [_f(x, f"{where}.params[{i}]") for i, x in enumerate(params)]
        items.append(MissionItem(command=command, frame=frame, param1=v[0], param2=v[1], param3=v[2], param4=v[3],
                                 x_lat_deg=v[4], y_lon_deg=v[5], z_alt_m=v[6], autocontinue=it["autoContinue"],
                                 label=f"item {k + 1} (from {p.name})"))
    h = [_f(x, f"{p}: plannedHomePosition") for x in home]
    return Mission(home=HomePosition(lat_deg=h[0], lon_deg=h[1], alt_amsl_m=h[2]), items=tuple(items),
                   firmware=firmware,
                   cruise_speed_m_s=float(mission.get("cruiseSpeed", 5.0)),
                   hover_speed_m_s=float(mission.get("hoverSpeed", 3.0)))


def read_waypoints(path: str | os.PathLike[str], *, firmware: str = "ardupilot") -> Mission:
    """Read a QGC WPL 110 file (row 0 = home, rows 1..N = items; INDEX/CURRENT columns ignored).

    Parameters
    ----------
    path : path
    firmware : {'ardupilot', 'px4'}
        The file does not say; used for the returned mission's profile.

    Raises
    ------
    MissionFileError
        Wrong header, a row without 12 fields or with a non-number, or no home row.
    """
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"cannot read {p}: {exc}") from exc
    if not lines or lines[0].strip() != "QGC WPL 110":
        raise MissionFileError(f"{p}: first line must be 'QGC WPL 110', got {lines[0].strip()[:40]!r}" if lines
                               else f"{p} is empty")
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = line.split()
        if len(fields) != 12:
            raise MissionFileError(f"{p} line {n}: {len(fields)} fields, need 12 (tab-separated)")
        try:
            rows.append((n, [float(x) for x in fields]))
        except ValueError:
            raise MissionFileError(f"{p} line {n}: a field is not a number") from None
    if not rows:
        raise MissionFileError(f"{p}: no home row")
    _, home = rows[0]
    items = []
    for k, (n, r) in enumerate(rows[1:], start=1):
        items.append(MissionItem(command=int(r[3]), frame=int(r[2]), param1=r[4], param2=r[5], param3=r[6],
                                 param4=r[7], x_lat_deg=r[8], y_lon_deg=r[9], z_alt_m=r[10],
                                 autocontinue=bool(int(r[11])), label=f"item {k} (line {n} of {p.name})"))
    return Mission(home=HomePosition(lat_deg=home[8], lon_deg=home[9], alt_amsl_m=home[10]), items=tuple(items),
                   firmware=firmware)


def read_mission_file(path: str | os.PathLike[str], *, firmware: str = "ardupilot") -> Mission:
    """Read a ``.plan`` or ``.waypoints`` / ``.txt`` file by its suffix.

    ``firmware`` is used only for WPL files (a ``.plan`` names its own).

    Raises
    ------
    MissionFileError
        Unknown suffix or unreadable file.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".plan":
        return read_plan(p)
    if suffix in (".waypoints", ".txt"):
        return read_waypoints(p, firmware=firmware)
    raise MissionFileError(f"{p}: unknown mission file type {suffix!r}; use .plan or .waypoints")
