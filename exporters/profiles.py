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
      16/21/22; DO/CONDITION items in frame 2; item 0 is the home placeholder.
    * capacity: the default mission storage holds 650 rows INCLUDING home, so 649
      mission items (measured in SITL: a larger upload is refused as a whole with
      ``MAV_MISSION_NO_SPACE`` and STATUSTEXT "Only 650 items are supported";
      2422 + 2132 + 5204 - 4 bytes of storage / 15 bytes per command).
      ``BRD_SD_MISSION`` (kB) moves missions to the SD card; with it set, the user
      sets ``mission.max_items`` to the new capacity.
    * DO_GIMBAL_MANAGER_PITCHYAW stores pitch as int8 and yaw as int16 whole
      degrees, truncated toward zero (-1.1048 -> -1, 103.3804 -> 103, -0.855 -> 0;
      ``AP_Mission`` ``gimbal_manager_pitchyaw_Command``) and flies the stored
      value (measured pitch = truncated value within 0.03 deg).  So this profile
      WRITES whole degrees (rounded to nearest, :meth:`FirmwareProfile.flown_pose_angles`),
      and CONDITION_YAW gets the same whole degree (with a tilt-only gimbal the
      camera yaw is the vehicle heading, so both must agree).
PX4 (designed from the notes, **not flown**)
    * CONDITION_YAW (115) is rejected; NAV_WAYPOINT p4 yaw is honoured for
      multicopters; 1000 and 2000 are accepted in frame 2; no home row; capacity
      500 on default NuttX builds.  Gimbal angles are stored as float32: written
      as planned.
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
from typing import Mapping, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pymavlink.dialects.v20 import common as mav

from exporters.config import PITCH_TOLERANCE_DEG, MissionConfig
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
        Rows the vehicle stores, including the home row where ``home_item``
        (ArduPilot Copter 650, measured; PX4 500).
    home_item : bool
        The vehicle keeps item 0 as home (ArduPilot): uploads carry one more item.
    gimbal_whole_degrees : bool
        The vehicle stores DO_GIMBAL_MANAGER_PITCHYAW pitch / yaw as whole
        degrees (ArduPilot: int8 / int16, truncated toward zero); the profile
        then writes whole degrees so that what is stored is what was sent.
    allowed_frames : Mapping[int, frozenset[int]]
        Accepted command -> frames accepted for it.
    nan_params : Mapping[int, frozenset[int]]
        Command -> 1-based param indices (1..4) that may be NaN.  x / y / z never.
    """

    name: str
    firmware_type: int
    capacity_items: int
    home_item: bool
    gimbal_whole_degrees: bool = False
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

    def roi(self, *, lat_deg: float, lon_deg: float, alt_m: float, frame: int, label: str) -> MissionItem:
        """DO_SET_ROI_LOCATION (195): the gimbal (and, without a pan axis, the vehicle) looks at a location.

        p1 = 0 (all gimbals).  ArduCopter keeps the ROI over later waypoints until
        :meth:`roi_none`; with a pan servo only the gimbal turns, without one the
        vehicle yaws to face it and the gimbal pitches (research/ardupilot_sitl.md
        section 3, item 8).
        """
        return MissionItem(command=CMD.DO_SET_ROI_LOCATION, frame=frame, param1=0.0, x_lat_deg=lat_deg,
                           y_lon_deg=lon_deg, z_alt_m=alt_m, label=label)

    def roi_none(self, *, label: str = "ROI off") -> MissionItem:
        """DO_SET_ROI_NONE (197): the heading and the gimbal return to their defaults."""
        return MissionItem(command=CMD.DO_SET_ROI_NONE, frame=FRAME.MISSION, param1=0.0, label=label)

    def approach_pose_items(self, *, lat_deg: float, lon_deg: float, alt_m: float, frame: int, hold_s: float,
                            cfg: MissionConfig, label: str) -> list[MissionItem]:
        """A pose pointed while approaching (``mission.pointing = 'approach'``): ``WP(hold) -> IMAGE_START_CAPTURE``.

        The DO_SET_ROI_LOCATION that points the camera precedes these items (it is
        sent when the vehicle leaves the previous pose); the hold (at least 1 s, so
        the vehicle stops rather than flies through) covers the settle and what is
        left of the turn, and the photo is taken when the hold ends, before the
        vehicle moves off (research/ardupilot_sitl.md section 3, item 4).
        """
        hold = float(max(1.0, math.ceil(float(hold_s) - 1e-9)))
        return [
            self.waypoint(lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m, frame=frame, hold_s=hold,
                          label=f"{label} arrive, hold {hold:g} s"),
            MissionItem(command=CMD.IMAGE_START_CAPTURE, frame=FRAME.MISSION, param1=float(cfg.camera_id),
                        param2=0.0, param3=1.0, param4=0.0, label=f"{label} photo"),
        ]

    def fly_through_pose_items(self, *, lat_deg: float, lon_deg: float, alt_m: float, frame: int,
                               speed_m_s: float, cfg: MissionConfig, label: str) -> list[MissionItem]:
        """A pose photographed in motion (``mission.capture = 'fly_through'``): ``WP(hold 0) -> IMAGE_START_CAPTURE``.

        Without a hold and with a waypoint after it, ArduCopter flies through the
        waypoint (a fast waypoint) and runs the photo item when it counts the
        waypoint reached, half way through the blend into the next leg
        (``SCurve::advance_target_along_track``); the ROI set on the leg into it
        has pointed the camera (:mod:`missionplan.planning.fly_through`).
        """
        return [
            self.waypoint(lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m, frame=frame, hold_s=0.0,
                          label=f"{label} fly through at {speed_m_s:.2f} m/s"),
            MissionItem(command=CMD.IMAGE_START_CAPTURE, frame=FRAME.MISSION, param1=float(cfg.camera_id),
                        param2=0.0, param3=1.0, param4=0.0, label=f"{label} photo"),
        ]

    def change_speed(self, speed_m_s: float, *, label: str) -> MissionItem:
        """DO_CHANGE_SPEED: p1 1 (ground speed), p2 m/s, p3 -1 (throttle unchanged), frame 2."""
        return MissionItem(command=CMD.DO_CHANGE_SPEED, frame=FRAME.MISSION, param1=1.0,
                           param2=float(speed_m_s), param3=-1.0, label=label)

    @overload
    def flown_pose_angles(self, pitch_deg: float, yaw_north_deg: float,
                          cfg: MissionConfig) -> tuple[float, float]: ...

    @overload
    def flown_pose_angles(self, pitch_deg: ArrayLike, yaw_north_deg: ArrayLike,
                          cfg: MissionConfig) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...

    def flown_pose_angles(self, pitch_deg: ArrayLike, yaw_north_deg: ArrayLike,
                          cfg: MissionConfig) -> tuple[float, float] | tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The gimbal pitch and camera yaw the vehicle will actually fly for planned poses.

        The one rule for pose angles: :meth:`pose_items` writes exactly these, so a
        planner that re-checks coverage with them checks what will fly.

        * ArduPilot (``gimbal_whole_degrees``): the firmware stores and flies
          DO_GIMBAL_MANAGER_PITCHYAW pitch / yaw as whole degrees truncated toward
          zero, so whole degrees are written, rounded to the NEAREST degree (so the
          stored value equals the sent one; half a degree rounds up); a pitch is
          never rounded out of ``[cfg.pitch_min_deg, cfg.pitch_max_deg]``: where
          the nearest degree lies outside, the next whole degree inside is taken.
        * The range is inclusive, by :meth:`MissionConfig.pitch_allowed` (a pitch
          within :data:`~exporters.config.PITCH_TOLERANCE_DEG` outside a limit is
          taken as the limit): the same rule as the builder's and the validator's.
          CONDITION_YAW gets the same whole-degree yaw (with a tilt-only gimbal
          the camera yaw is the vehicle heading, so both must agree).
        * PX4: float32 angles, flown as planned (the float32 rounding, < 1e-5 deg,
          is ignored).

        Parameters
        ----------
        pitch_deg : float or (n,) float64
            Planned gimbal pitch, degrees, + up, within ``[cfg.pitch_min_deg, cfg.pitch_max_deg]``.
        yaw_north_deg : float or (n,) float64
            Planned camera earth yaw, degrees clockwise from north (any range).
        cfg : MissionConfig
            For the gimbal's pitch range.

        Returns
        -------
        pitch_deg : float or (n,) float64
            Flown pitch, degrees, within the gimbal range.
        yaw_north_deg : float or (n,) float64
            Flown earth yaw, degrees in [0, 360).
            Floats for scalar inputs, arrays (broadcast shape) otherwise.

        Raises
        ------
        ExportError
            A non-finite angle, a pitch outside the gimbal range, or (ArduPilot)
            a gimbal range that holds no whole degree.
        """
        pitch = np.asarray(pitch_deg, dtype=np.float64)
        yaw = np.asarray(yaw_north_deg, dtype=np.float64)
        scalar = pitch.ndim == 0 and yaw.ndim == 0
        pitch, yaw = np.broadcast_arrays(pitch, yaw)
        lo, hi = float(cfg.pitch_min_deg), float(cfg.pitch_max_deg)
        if not (np.all(np.isfinite(pitch)) and np.all(np.isfinite(yaw))):
            raise ExportError("gimbal pitch and yaw must be finite numbers of degrees, got NaN or infinity")
        outside = ~np.asarray(cfg.pitch_allowed(pitch), dtype=bool)
        if np.any(outside):
            bad = float(pitch[outside].flat[0])
            raise ExportError(f"gimbal pitch {bad:.6g} deg is outside the gimbal range {cfg.pitch_range_text()}")
        pitch = np.clip(pitch, lo, hi)                  # a pitch within the tolerance of a limit is at it
        if self.gimbal_whole_degrees:
            inside_lo, inside_hi = math.ceil(lo - PITCH_TOLERANCE_DEG), math.floor(hi + PITCH_TOLERANCE_DEG)
            if inside_lo > inside_hi:
                raise ExportError(f"the gimbal range {cfg.pitch_range_text()} holds no whole degree, and "
                                  f"{self.name} stores gimbal angles as whole degrees: widen it to include one")
            flown_pitch = np.clip(np.floor(pitch + 0.5), inside_lo, inside_hi)
            flown_yaw = np.mod(np.floor(yaw + 0.5), 360.0)
        else:
            flown_pitch = pitch
            flown_yaw = np.mod(yaw, 360.0)
            flown_yaw = np.where(flown_yaw >= 360.0, 0.0, flown_yaw)     # -1e-20 % 360 == 360.0
        flown_pitch = np.asarray(flown_pitch, dtype=np.float64) + 0.0   # no negative zero in the files
        flown_yaw = np.asarray(flown_yaw, dtype=np.float64) + 0.0
        if scalar:
            return float(flown_pitch), float(flown_yaw)
        return flown_pitch, flown_yaw

    def pose_items(self, *, lat_deg: float, lon_deg: float, alt_m: float, frame: int, pitch_deg: float,
                   yaw_north_deg: float, hold_s: float, cfg: MissionConfig, label: str,
                   heading_change_deg: float | None = None) -> list[MissionItem]:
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
            Planned gimbal pitch, degrees, + up, within the gimbal range of ``cfg``.
        yaw_north_deg : float
            Planned camera earth yaw, degrees clockwise from north.
        hold_s : float
            Hold at the viewpoint while pointing and shooting (H), seconds
            (``cfg.hold_for_turn_s(turn)``).
        cfg : MissionConfig
            For the settle, ``camera_id`` and the gimbal range.
        label : str
            Prefix of the items' labels, e.g. ``"pose 3"``.
        heading_change_deg : float, optional
            The vehicle turn at this pose, degrees: sizes the ArduPilot settle
            (CONDITION_DELAY p1) by ``cfg.settle_for_turn_s``.  None: with a
            sized hold (``cfg.hold_s`` unset) the turn is taken as the largest
            that ``hold_s`` covers by ``cfg.hold_for_turn_s``, so the settle is
            never shorter than the actual turn needs and always fits in the
            hold; with a fixed ``cfg.hold_s``, the plain ``cfg.settle_s``.

        Returns
        -------
        list of MissionItem
            The first item is the arrival waypoint (hold 0) at the viewpoint.
            Angles are those of :meth:`flown_pose_angles`.

        Raises
        ------
        ExportError
            The pitch is outside the gimbal range (the message starts with ``label``).
        """
        try:
            pitch, yaw360 = self.flown_pose_angles(float(pitch_deg), float(yaw_north_deg), cfg)
        except ExportError as exc:
            raise ExportError(f"{label}: {exc}") from None
        yaw180 = (yaw360 + 180.0) % 360.0 - 180.0
        pos = dict(lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m, frame=frame)
        gimbal = MissionItem(command=CMD.DO_GIMBAL_MANAGER_PITCHYAW, frame=FRAME.MISSION, param1=pitch,
                             param2=yaw180, param3=0.0, param4=0.0,
                             x_lat_deg=float(mav.GIMBAL_MANAGER_FLAGS_YAW_LOCK), y_lon_deg=0.0, z_alt_m=0.0,
                             label=f"{label} gimbal pitch {pitch:g} yaw {yaw360:g} (earth)")
        photo = MissionItem(command=CMD.IMAGE_START_CAPTURE, frame=FRAME.MISSION, param1=float(cfg.camera_id),
                            param2=0.0, param3=1.0, param4=0.0, label=f"{label} photo")
        if self.name == "ardupilot":
            settle = _settle_s(cfg, hold_s, heading_change_deg)
            return [
                self.waypoint(**pos, hold_s=0.0, label=f"{label} arrive"),
                gimbal,
                MissionItem(command=CMD.CONDITION_YAW, frame=FRAME.MISSION, param1=yaw360, param2=0.0,
                            param3=0.0, param4=0.0, label=f"{label} vehicle yaw {yaw360:g}"),
                MissionItem(command=CMD.CONDITION_DELAY, frame=FRAME.MISSION, param1=settle,
                            label=f"{label} settle {settle:g} s"),
                photo,
                self.waypoint(**pos, hold_s=hold_s, label=f"{label} hold {hold_s:g} s"),
            ]
        return [
            self.waypoint(**pos, hold_s=0.0, yaw_deg=yaw360, label=f"{label} arrive"),
            gimbal,
            self.waypoint(**pos, hold_s=hold_s, yaw_deg=yaw360, label=f"{label} hold {hold_s:g} s (turn + settle)"),
            photo,
        ]


def _settle_s(cfg: MissionConfig, hold_s: float, heading_change_deg: float | None) -> float:
    """CONDITION_DELAY of one pose (see :meth:`FirmwareProfile.pose_items`, ``heading_change_deg``)."""
    if heading_change_deg is not None:
        return cfg.settle_for_turn_s(heading_change_deg)
    if cfg.hold_s is not None:
        return float(cfg.settle_s)
    # the largest turn (whole degrees, 0..180) whose sized hold is still within hold_s;
    # hold_for_turn_s is non-decreasing in the turn
    lo, hi = 0, 180
    if cfg.hold_for_turn_s(0.0) > hold_s + 1e-9:
        return cfg.settle_for_turn_s(0.0)
    while lo < hi:                       # invariant: hold_for_turn_s(lo) <= hold_s
        mid = (lo + hi + 1) // 2
        if cfg.hold_for_turn_s(float(mid)) <= hold_s + 1e-9:
            lo = mid
        else:
            hi = mid - 1
    return cfg.settle_for_turn_s(float(lo))


def _yaw360(yaw_deg: float) -> float:
    y = float(yaw_deg) % 360.0
    return 0.0 if y >= 360.0 else y + 0.0


ARDUPILOT = FirmwareProfile(
    name="ardupilot",
    firmware_type=mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
    capacity_items=650,
    home_item=True,
    gimbal_whole_degrees=True,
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
