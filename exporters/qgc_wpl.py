"""QGC WPL 110 (``.waypoints``) writer, per research/mavlink.md section 2.

``QGC WPL 110`` header; row 0 = home (current 1, frame 0, command 16, AMSL);
rows 1..N = the mission items, 12 tab-separated columns
``INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT LON ALT AUTOCONTINUE``; params and
lat/lon with 8 decimals (1.1 mm), altitude with 6; ``\\n`` line endings.

NaN is never written as text (Mission Planner parses with ``float.Parse``):
a NaN is written as 0 only in param4 of NAV_WAYPOINT / NAV_TAKEOFF / NAV_LAND
on ArduPilot, where Copter discards that yaw anyway (read back as 0,
research/ardupilot_sitl.md section 3.10).  Any other NaN (e.g. PX4, where 0 in
param4 means "face north") raises :class:`ExportError`; our builder never
emits NaN.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from exporters.errors import ExportError
from exporters.mission import Mission, MissionItem
from exporters.profiles import CMD
from exporters.qgc_plan import atomic_write_text

__all__ = ["to_waypoints_text", "write_waypoints"]

_NAN_AS_ZERO_P4 = frozenset({CMD.NAV_WAYPOINT, CMD.NAV_TAKEOFF, CMD.NAV_LAND})


def _param(seq: int, item: MissionItem, i: int, value: float, firmware: str, fmt: str) -> str:
    if math.isnan(value):
        if i == 4 and item.command in _NAN_AS_ZERO_P4 and firmware == "ardupilot":
            value = 0.0
        else:
            raise ExportError(f"item {seq} ({item.label or item.command}) has NaN in param{i}, which a .waypoints "
                              "file cannot carry (Mission Planner rejects 'nan'); set a number")
    if math.isinf(value):
        raise ExportError(f"item {seq} ({item.label or item.command}) has an infinite param{i}")
    text = fmt % value
    return "0" + text[2:] if text.startswith("-0") and float(text) == 0.0 else text


def to_waypoints_text(mission: Mission) -> str:
    """The ``.waypoints`` file text of ``mission`` (home row 0, items 1..N)."""
    h = mission.home
    for name, v in (("lat_deg", h.lat_deg), ("lon_deg", h.lon_deg), ("alt_amsl_m", h.alt_amsl_m)):
        if not math.isfinite(v):
            raise ExportError(f"home {name} = {v} is not finite")
    lines = ["QGC WPL 110",
             f"0\t1\t0\t16\t0\t0\t0\t0\t{h.lat_deg:.8f}\t{h.lon_deg:.8f}\t{h.alt_amsl_m:.6f}\t1"]
    for seq, it in mission.enumerated():
        cols = [str(seq + 1), "0", str(int(it.frame)), str(int(it.command))]
        cols += [_param(seq, it, i, v, mission.firmware, "%.8f") for i, v in enumerate(it.params[:6], start=1)]
        cols.append(_param(seq, it, 7, it.z_alt_m, mission.firmware, "%.6f"))
        cols.append("1" if it.autocontinue else "0")
        lines.append("\t".join(cols))
    return "\n".join(lines) + "\n"


def write_waypoints(mission: Mission, path: str | os.PathLike[str]) -> Path:
    """Write ``mission`` as a QGC WPL 110 file, atomically (nothing left on failure)."""
    return atomic_write_text(path, to_waypoints_text(mission))
