"""Firmware profiles: which items each autopilot accepts and how a pose is expressed.

Facts used (research/mavlink.md section 3, research/ardupilot_sitl.md):

ArduPilot Copter 4.x (flown in SITL, pattern P5)
    * per pose: ``WP(viewpoint, hold 0) -> DO_GIMBAL_MANAGER_PITCHYAW(pitch, earth yaw
      +-180, 0, 0, flags 16 YAW_LOCK) -> CONDITION_YAW(yaw 0..360, rate 0, dir 0,
      absolute) -> CONDITION_DELAY(settle) -> IMAGE_START_CAPTURE(0, 0, 1, 0) ->
      WP(same position, hold H)``; works for tilt-only and pan-tilt gimbals (the
      CONDITION_YAW turns the vehicle, which is the only camera yaw of a tilt-only
      gimbal; it holds back delay and photo until the heading is within 2 deg).
    * NAV_WAYPOINT p2..p4 are discarded by Copter (we write 0); NaN only in p4 of
      16/21/22; DO/CONDITION items in frame 2; item 0 is the home placeholder
      (counted in the capacity of ~700 items on common boards).
PX4 (designed from the notes, **not flown**)
    * CONDITION_YAW (115) is rejected; NAV_WAYPOINT p4 yaw is honoured for
      multicopters; 1000 and 2000 are accepted in frame 2; no home row; capacity
      500 on default NuttX builds.
    * per pose: ``WP(viewpoint, hold 0, yaw) -> DO_GIMBAL_MANAGER_PITCHYAW(pitch,
      earth yaw, 0, 0, 16) -> WP(same, hold H, yaw) -> IMAGE_START_CAPTURE(0, 0, 1, 0)``:
      the hold H covers the turn and the gimbal settle, and the photo item runs when
      the hold ends, before the vehicle leaves (assumed by analogy with ArduPilot;
      CONDITION_DELAY is accepted by PX4's parser, but we found no evidence that its
      navigator executes it, so it is not emitted).  Transit waypoints get the leg
      direction as p4 (what PX4's default yaw mode would do), so no NaN is written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

from pymavlink.dialects.v20 import common as mav

from exporters.config import MissionConfig
from exporters.errors import ExportError
from exporters.mission import MissionItem

__all__ = ["FirmwareProfile", "ARDUPILOT", "PX4", "PROFILES", "get_profile", "POSITIONAL_COMMANDS",
           "NAV_COMMANDS", "CMD", "FRAME"]


class CMD:
    """MAV_CMD numbers used here (pymavlink constants)."""

    NAV_WAYPOINT = mav.MAV_CMD_NAV_WAYPOINT                      # 16
    NAV_RETURN_TO_LAUNCH = mav.MAV_CMD_NAV_RETURN_TO_LAUNCH      # 20
    NAV_LAND = mav.MAV_CMD_NAV_LAND                              # 21
    NAV_TAKEOFF = mav.MAV_CMD_NAV_TAKEOFF                        # 22
    NAV_DELAY = mav.MAV_CMD_NAV_DELAY                            # 93
    CONDITION_DELAY = mav.MAV_CMD_CONDITION_DELAY                # 112
    CONDITION_YAW = mav.MAV_CMD_CONDITION_YAW                    # 115
    DO_CHANGE_SPEED = mav.MAV_CMD_DO_CHANGE_SPEED                # 178
    DO_SET_ROI_LOCATION = mav.MAV_CMD_DO_SET_ROI_LOCATION        # 195
    DO_SET_ROI_NONE = mav.MAV_CMD_DO_SET_ROI_NONE                # 197
    DO_SET_ROI = mav.MAV_CMD_DO_SET_ROI                          # 201
    DO_DIGICAM_CONTROL = mav.MAV_CMD_DO_DIGICAM_CONTROL          # 203
    DO_MOUNT_CONTROL = mav.MAV_CMD_DO_MOUNT_CONTROL              # 205
    DO_SET_CAM_TRIGG_DIST = mav.MAV_CMD_DO_SET_CAM_TRIGG_DIST    # 206
    DO_GIMBAL_MANAGER_PITCHYAW = mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW  # 1000
    IMAGE_START_CAPTURE = mav.MAV_CMD_IMAGE_START_CAPTURE        # 2000
    IMAGE_STOP_CAPTURE = mav.MAV_CMD_IMAGE_STOP_CAPTURE          # 2001


class FRAME:
    """MAV_FRAME numbers used here."""

    GLOBAL = mav.MAV_FRAME_GLOBAL                                # 0, altitude AMSL
    MISSION = mav.MAV_FRAME_MISSION                              # 2, DO / CONDITION items
    GLOBAL_RELATIVE_ALT = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT      # 3, altitude above home


#: commands whose x / y / z are a position (lat, lon, alt).
POSITIONAL_COMMANDS = frozenset({CMD.NAV_WAYPOINT, CMD.NAV_LAND, CMD.NAV_TAKEOFF, CMD.DO_SET_ROI_LOCATION,
                                 CMD.DO_SET_ROI})
#: commands the vehicle flies to (the legs between them are checked).
NAV_COMMANDS = frozenset({CMD.NAV_WAYPOINT, CMD.NAV_LAND, CMD.NAV_TAKEOFF})

_POS_FRAMES = frozenset({FRAME.GLOBAL, FRAME.GLOBAL_RELATIVE_ALT})
_DO_FRAME = frozenset({FRAME.MISSION})
_NAN_P4 = frozenset({4})


@dataclass(frozen=True, kw_only=True)
class FirmwareProfile:
    """What one firmware accepts and executes, and how it expresses a pose.

    Attributes
    ----------
    name : str
        ``'ardupilot'`` or ``'px4'``.
    firmware_type : int
        MAV_AUTOPILOT number (QGC ``firmwareType``): 3 ArduPilot, 12 PX4.
    capacity_items : int
        Items the vehicle stores, including the home item where ``home_item``.
    home_item : bool
        The vehicle keeps item 0 as home (ArduPilot): uploads carry one more item.
    allowed_frames : Mapping[int, frozenset[int]]
        Accepted command -> frames accepted for it.
    nan_params : Mapping[int, frozenset[int]]
        Command -> 1-based param indices (1..4) that may be NaN.  x / y / z never.
    """

    name: str
    firmware_type: int
    capacity_items: int
    home_item: bool
    allowed_frames: Mapping[int, frozenset[int]] = field(default_factory=dict)
    nan_params: Mapping[int, frozenset[int]] = field(default_factory=dict)

    # ------------------------------------------------------------------ checks
    def max_mission_items(self, cfg: MissionConfig | None = None) -> int:
        """Mission items (home excluded) that fit: ``cfg.max_items`` or the profile capacity."""
        cap = self.capacity_items if cfg is None or cfg.max_items is None else cfg.max_items
        return cap - (1 if self.home_item else 0)

    def check_item(self, item: MissionItem) -> list[str]:
        """Reasons this firmware would reject or ignore ``item`` (empty = fine)."""
        problems: list[str] = []
        frames = self.allowed_frames.get(item.command)
        if frames is None:
            return [f"command {item.command} is not accepted/executed by {self.name} "
                    f"(accepted: {sorted(self.allowed_frames)})"]
        if item.frame not in frames:
            problems.append(f"command {item.command} in frame {item.frame}: {self.name} needs frame "
                            f"{' or '.join(str(f) for f in sorted(frames))}")
        ok_nan = self.nan_params.get(item.command, frozenset())
        for i, value in enumerate(item.params, start=1):
            if math.isinf(value):
                problems.append(f"param{i} of command {item.command} is infinite")
            elif math.isnan(value) and i not in ok_nan:
                problems.append(f"param{i} of command {item.command} is NaN; {self.name} allows NaN only in "
                                "param4 of NAV_WAYPOINT / NAV_LAND / NAV_TAKEOFF")
        return problems

    # ------------------------------------------------------------- item makers
    def waypoint(self, *, lat_deg: float, lon_deg: float, alt_m: float, frame: int, hold_s: float = 0.0,
                 yaw_deg: float = 0.0, label: str) -> MissionItem:
        """A NAV_WAYPOINT.  ``yaw_deg`` goes to p4 on PX4 (honoured); ArduPilot gets 0 (discarded)."""
        p4 = _yaw360(yaw_deg) if self.name == "px4" else 0.0
        return MissionItem(command=CMD.NAV_WAYPOINT, frame=frame, param1=float(hold_s), param4=p4,
                           x_lat_deg=lat_deg, y_lon_deg=lon_deg, z_alt_m=alt_m, label=label)

    def takeoff(self, *, lat_deg: float, lon_deg: float, alt_m: float, frame: int, yaw_deg: float = 0.0,
                label: str = "takeoff") -> MissionItem:
        """NAV_TAKEOFF (vertical climb at the takeoff point to ``alt_m``)."""
        p4 = _yaw360(yaw_deg) if self.name == "px4" else 0.0
        return MissionItem(command=CMD.NAV_TAKEOFF, frame=frame, param4=p4, x_lat_deg=lat_deg,
                           y_lon_deg=lon_deg, z_alt_m=alt_m, label=label)

    def land(self, *, lat_deg: float, lon_deg: float, alt_m: float, frame: int, yaw_deg: float = 0.0,
             label: str = "land at the takeoff point") -> MissionItem:
        """NAV_LAND at a position (p1 abort alt 0, p2 precision land off)."""
        p4 = _yaw360(yaw_deg) if self.name == "px4" else 0.0
        return MissionItem(command=CMD.NAV_LAND, frame=frame, param4=p4, x_lat_deg=lat_deg,
                           y_lon_deg=lon_deg, z_alt_m=alt_m, label=label)

    def change_speed(self, speed_m_s: float, *, label: str) -> MissionItem:
        """DO_CHANGE_SPEED: p1 1 (ground speed), p2 m/s, p3 -1 (throttle unchanged), frame 2."""
        return MissionItem(command=CMD.DO_CHANGE_SPEED, frame=FRAME.MISSION, param1=1.0,
                           param2=float(speed_m_s), param3=-1.0, label=label)

    def pose_items(self, *, lat_deg: float, lon_deg: float, alt_m: float, frame: int, pitch_deg: float,
                   yaw_north_deg: float, hold_s: float, cfg: MissionConfig, label: str) -> list[MissionItem]:
        """Items that stop at a viewpoint, point vehicle and gimbal, and take one photo.

        Parameters
        ----------
        lat_deg, lon_deg : float
            Viewpoint, degrees.
        alt_m : float
            Viewpoint altitude in ``frame`` (m above home for 3, AMSL for 0).
        frame : int
            Positional frame (3 or 0).
        pitch_deg : float
            Gimbal pitch, degrees, + up, within [-90, 90].
        yaw_north_deg : float
            Camera earth yaw, degrees clockwise from north.
        hold_s : float
            Hold at the viewpoint while pointing and shooting (H), seconds.
        cfg : MissionConfig
            For ``settle_s`` and ``camera_id``.
        label : str
            Prefix of the items' labels, e.g. ``"pose 3"``.

        Returns
        -------
        list of MissionItem
            The first item is the arrival waypoint (hold 0) at the viewpoint.
        """
        if not (math.isfinite(pitch_deg) and -90.0 <= pitch_deg <= 90.0):
            raise ExportError(f"{label}: gimbal pitch {pitch_deg} deg is outside [-90, 90]")
        yaw360 = _yaw360(yaw_north_deg)
        yaw180 = (yaw360 + 180.0) % 360.0 - 180.0
        pos = dict(lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m, frame=frame)
        gimbal = MissionItem(command=CMD.DO_GIMBAL_MANAGER_PITCHYAW, frame=FRAME.MISSION, param1=float(pitch_deg),
                             param2=yaw180, param3=0.0, param4=0.0,
                             x_lat_deg=float(mav.GIMBAL_MANAGER_FLAGS_YAW_LOCK), y_lon_deg=0.0, z_alt_m=0.0,
                             label=f"{label} gimbal pitch {pitch_deg:.1f} yaw {yaw360:.1f} (earth)")
        photo = MissionItem(command=CMD.IMAGE_START_CAPTURE, frame=FRAME.MISSION, param1=float(cfg.camera_id),
                            param2=0.0, param3=1.0, param4=0.0, label=f"{label} photo")
        if self.name == "ardupilot":
            return [
                self.waypoint(**pos, hold_s=0.0, label=f"{label} arrive"),
                gimbal,
                MissionItem(command=CMD.CONDITION_YAW, frame=FRAME.MISSION, param1=yaw360, param2=0.0,
                            param3=0.0, param4=0.0, label=f"{label} vehicle yaw {yaw360:.1f}"),
                MissionItem(command=CMD.CONDITION_DELAY, frame=FRAME.MISSION, param1=float(cfg.settle_s),
                            label=f"{label} settle {cfg.settle_s:g} s"),
                photo,
                self.waypoint(**pos, hold_s=hold_s, label=f"{label} hold {hold_s:g} s"),
            ]
        return [
            self.waypoint(**pos, hold_s=0.0, yaw_deg=yaw360, label=f"{label} arrive"),
            gimbal,
            self.waypoint(**pos, hold_s=hold_s, yaw_deg=yaw360, label=f"{label} hold {hold_s:g} s (turn + settle)"),
            photo,
        ]


def _yaw360(yaw_deg: float) -> float:
    y = float(yaw_deg) % 360.0
    return 0.0 if y >= 360.0 else y + 0.0


ARDUPILOT = FirmwareProfile(
    name="ardupilot",
    firmware_type=mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
    capacity_items=700,
    home_item=True,
    allowed_frames={
        CMD.NAV_WAYPOINT: _POS_FRAMES, CMD.NAV_LAND: _POS_FRAMES, CMD.NAV_TAKEOFF: _POS_FRAMES,
        CMD.NAV_RETURN_TO_LAUNCH: _DO_FRAME,
        CMD.CONDITION_DELAY: _DO_FRAME, CMD.CONDITION_YAW: _DO_FRAME, CMD.DO_CHANGE_SPEED: _DO_FRAME,
        CMD.DO_SET_ROI_LOCATION: _POS_FRAMES, CMD.DO_SET_ROI_NONE: _DO_FRAME, CMD.DO_SET_ROI: _POS_FRAMES,
        CMD.DO_DIGICAM_CONTROL: _DO_FRAME, CMD.DO_MOUNT_CONTROL: _DO_FRAME, CMD.DO_SET_CAM_TRIGG_DIST: _DO_FRAME,
        CMD.DO_GIMBAL_MANAGER_PITCHYAW: _DO_FRAME, CMD.IMAGE_START_CAPTURE: _DO_FRAME,
        CMD.IMAGE_STOP_CAPTURE: _DO_FRAME,
    },
    nan_params={CMD.NAV_WAYPOINT: _NAN_P4, CMD.NAV_LAND: _NAN_P4, CMD.NAV_TAKEOFF: _NAN_P4},
)

PX4 = FirmwareProfile(
    name="px4",
    firmware_type=mav.MAV_AUTOPILOT_PX4,
    capacity_items=500,
    home_item=False,
    allowed_frames={
        CMD.NAV_WAYPOINT: _POS_FRAMES, CMD.NAV_LAND: _POS_FRAMES, CMD.NAV_TAKEOFF: _POS_FRAMES,
        CMD.NAV_RETURN_TO_LAUNCH: _DO_FRAME, CMD.NAV_DELAY: _DO_FRAME,
        CMD.DO_CHANGE_SPEED: _DO_FRAME, CMD.DO_SET_ROI_LOCATION: _POS_FRAMES, CMD.DO_SET_ROI_NONE: _DO_FRAME,
        CMD.DO_DIGICAM_CONTROL: _DO_FRAME, CMD.DO_MOUNT_CONTROL: _DO_FRAME, CMD.DO_SET_CAM_TRIGG_DIST: _DO_FRAME,
        CMD.DO_GIMBAL_MANAGER_PITCHYAW: _DO_FRAME, CMD.IMAGE_START_CAPTURE: _DO_FRAME,
        CMD.IMAGE_STOP_CAPTURE: _DO_FRAME,
    },
    nan_params={CMD.NAV_WAYPOINT: _NAN_P4, CMD.NAV_LAND: _NAN_P4, CMD.NAV_TAKEOFF: _NAN_P4},
)

PROFILES: Mapping[str, FirmwareProfile] = {"ardupilot": ARDUPILOT, "px4": PX4}


def get_profile(firmware: str) -> FirmwareProfile:
    """The profile for ``firmware`` (``'ardupilot'`` | ``'px4'``).

    Raises
    ------
    ExportError
        Unknown firmware name.
    """
    try:
        return PROFILES[str(firmware).lower()]
    except KeyError:
        raise ExportError(f"unknown firmware {firmware!r}; valid: {', '.join(PROFILES)}") from None
