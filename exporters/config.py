"""``[mission]`` settings: firmware, gimbal, speeds, holds, limits, altitude mode.

Speeds (defaults, justified): ``cruise_speed_m_s = 3.0`` on the transit legs
(takeoff -> path, path -> landing) and ``hover_speed_m_s = 1.5`` along the
inspection path.  Inspection legs run from pose to pose (1 to 7 m) a safety
distance (0.5 m by default) from the surface: at 1.5 m/s the stopping
distance with ArduPilot's default WPNAV_ACCEL (2.5 m/s^2) is v^2 / 2a =
0.45 m, legs shorter than about 4.5 m never reach the speed anyway (WPNAV_JERK
1 m/s^3), and an arrival at 1.5 m/s or less needs no more hold than the
settle (:data:`FAST_ARRIVAL_M_S`). With ``settle_s = 1.0`` the built-in
bridge's 119 photos flew in ArduCopter SITL within 0.094 m (the longest legs
worst: 0.084 to 0.094 m after 5 to 7 m) and 1.09 deg of their poses; transit legs
are longer and usually farther from the structure, so 3 m/s (1.8 m stopping
distance) trades little safety for time.  Both are well below the firmware
defaults (ArduPilot WPNAV_SPEED 10 m/s, PX4 MPC_XY_CRUISE 5 m/s).  Photos are
taken while stopped, so speed causes no motion blur.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Literal

import numpy as np

from exporters.errors import ExportConfigError, ExportError

__all__ = ["MissionConfig", "PITCH_TOLERANCE_DEG", "PITCH_KEYS"]

#: A gimbal pitch within this much of a limit counts as AT the limit, degrees: the angles of a
#: pose pass through a unit vector and back (local frame -> earth frame), which moves a pitch
#: chosen exactly at a limit by ~1e-13 deg; nothing a gimbal or a file can tell apart.
PITCH_TOLERANCE_DEG = 1e-6
#: where the user sets the gimbal's pitch range (the mission copies it from there)
PITCH_KEYS = "camera.pitch_min_deg / camera.pitch_max_deg"

#: ``pointing = 'approach'``: a pose reached faster than this (m/s; the inspection legs between poses peak near
#: 0.8 m/s, a transit at the 3 m/s cruise speed) gets :data:`FAST_ARRIVAL_EXTRA_S` more hold, so the vehicle has
#: stopped within 0.1 m before the photo (ArduCopter SITL, research/ardupilot_sitl.md section 3 item 4: 0.16 m
#: 2 s after a fast arrival, <= 0.08 m after 4 s).
FAST_ARRIVAL_M_S = 1.5
FAST_ARRIVAL_EXTRA_S = 2.0

Firmware = Literal["ardupilot", "px4"]
Gimbal = Literal["tilt", "pan_tilt"]
AltMode = Literal["relative", "amsl"]
Pointing = Literal["stop", "approach"]
Capture = Literal["stop", "fly_through"]


def _bad(key: str, value: object, allowed: str) -> ExportConfigError:
    return ExportConfigError(f"mission.{key} = {value!r} is out of range: allowed {allowed}")


@dataclass(frozen=True, kw_only=True, slots=True)
class MissionConfig:
    """How a plan becomes MAVLink mission items (TOML table ``[mission]``).

    Attributes
    ----------
    firmware : {'ardupilot', 'px4'}
        Firmware profile (exporters.profiles).  ArduPilot Copter 4.x was flown in
        SITL; the PX4 profile is designed from the notes and was not flown.
    gimbal : {'tilt', 'pan_tilt'}
        Gimbal type.  Tilt-only is the common case; the per-pose sequence turns
        the vehicle for the yaw, so it works for both (ardupilot_sitl.md section 1).
    pointing : {'approach', 'stop'} or None
        When the camera is pointed at a pose.  ``'stop'``: after the vehicle
        stops there (arrival, gimbal command, CONDITION_YAW, settle, photo, hold:
        pattern P5).  ``'approach'`` (ArduPilot only): while it flies there: a
        DO_SET_ROI_LOCATION far along the pose's direction is sent when the
        vehicle leaves the previous pose, so the gimbal (and, for a tilt-only
        gimbal, the heading) turns during the leg, and the stop is only the
        settle and the photo (:meth:`approach_hold_s`); 3 items a pose instead
        of 6.  Near-vertical poses (whose yaw an ROI cannot set) fall back to
        ``'stop'``.  None (the default): ``'approach'`` on ArduPilot, ``'stop'``
        on PX4.  Both ArduPilot patterns were flown on the built-in bridge in
        Copter SITL (every photo taken; approach: within 0.082 m and 1.22 deg with
        a tilt-only gimbal, 0.23 deg pan-tilt; stop: 0.062 m and 1.57 deg).
    capture : {'stop', 'fly_through'}
        How a photo is taken. ``'stop'`` (default): at rest at the pose.
        ``'fly_through'`` (ArduPilot with ``pointing = 'approach'``): while the
        vehicle flies through the pose without stopping, at the speed the plan
        gives it (``poses[].speed_m_s``: at most the motion-blur bound
        ``camera.blur_max_px * GSD / camera.exposure_s`` at the pose's distance
        to the structure, and at most ``hover_speed_m_s``); a pose that cannot
        be flown through (several poses at one viewpoint, a near-vertical pose,
        a corner whose rounding is not provably clear, a turn the approach leg
        is too short for) is a stop as with ``'stop'``
        (:mod:`missionplan.planning.fly_through`).
    cruise_speed_m_s : float
        Ground speed on the transit legs, [0.1, 20] m/s (ArduCopter ignores a
        DO_CHANGE_SPEED below 0.1 m/s and keeps flying at the last speed).
    hover_speed_m_s : float
        Ground speed along the inspection path (QGC's multirotor "hoverSpeed"), [0.1, 20] m/s.
    takeoff_alt_m : float or None
        NAV_TAKEOFF climb height above the takeoff point.  None: the top of the
        plan's checked vertical climb.  A lower value adds a waypoint at the climb
        top; a higher one is refused (it would leave the checked climb).
    settle_s : float
        CONDITION_DELAY between pointing and the photo (gimbal settle), [0, 30] s.
        With a tilt-only gimbal it is lengthened after large turns, see
        :meth:`settle_for_turn_s`.
    turn_settle_factor : float
        Tilt-only gimbals: extra settle per second of turn, [0, 10]; the settle
        after a turn of ``dheading`` is ``settle_s + turn_settle_factor *
        |dheading| / yaw_rate_deg_s`` (:meth:`settle_for_turn_s`).  0 keeps the
        plain ``settle_s``.  Ignored for pan-tilt gimbals.
    hold_s : float or None
        Hold at the viewpoint per pose.  None: sized per pose from the expected
        heading change, ``0.5 + |dheading| / yaw_rate_deg_s + settle + 1`` with the
        settle of :meth:`settle_for_turn_s`, rounded up to whole seconds.
    yaw_rate_deg_s : float
        Vehicle turn rate assumed for the hold sizing, (0, 360] deg/s (ArduPilot
        ATC_SLEW_YAW default 60 deg/s).
    merge_collinear : bool
        Drop pose-less connector points on straight runs (the merged legs are
        re-checked).
    max_items : int or None
        Mission capacity in rows the vehicle stores, the ArduPilot home row
        included; None = the firmware profile's (ArduPilot Copter 650 = 649
        mission items + home, measured in SITL; PX4 500).  Raise it only for a
        board that stores more (ArduPilot: missions on the SD card with
        ``BRD_SD_MISSION``).
    battery_time_s : float
        Flight time of one battery, takeoff to touchdown, s, (0, 36000]
        (default 1200 = 20 min, a small inspection quadcopter with a camera).
        The inspection is split into sorties that each fit one battery.
    battery_reserve : float
        Share of ``battery_time_s`` kept in reserve (wind, a go-around, the
        estimate's error), [0, 1); default 0.25.  A sortie's estimated time is at
        most ``battery_time_s * (1 - battery_reserve)``.
    battery_swap_s : float
        Ground time between two sorties (landing checks, battery swap,
        take-off checks), s, [0, 3600]; default 120.  The sortie split minimises
        the flown time plus this per extra sortie, so a plan is not cut into more
        flights to save less flight time than a battery swap costs (0: flown
        time alone).
    relocation_s : float
        Ground time to move the crew from one launch point to another (land,
        pack, drive along the bridge, set up), s, [0, 86400]; default 600.
        Only with several launch points (``[[takeoff]]``): the sortie split
        picks each sortie's launch point so that the flown time plus
        ``battery_swap_s`` per extra sortie plus this per move is least.
    transit_height_m : float
        Height above the takeoff point at which transits fly where the structure
        allows, m, [0, 500]; default 5 (clear of people and vegetation).  The
        climb at the takeoff point goes up to it; a climb into a no-fly zone is
        refused.
    min_height_m : float
        Lowest waypoint altitude above the takeoff point, [0, 500] m.
    pitch_min_deg, pitch_max_deg : float
        Gimbal mechanical pitch range, degrees, within [-90, 90], copied from
        ``camera.pitch_min_deg`` / ``camera.pitch_max_deg`` (the site file sets it
        there once).  The range is inclusive (:meth:`pitch_allowed`): a pose at a
        limit is flown there; poses outside are refused.  The default +90 top
        accepts every planned pose: set it to your gimbal's real limit (and
        ArduPilot MNT1_PITCH_MAX to match).
    alt_mode : {'relative', 'amsl'}
        Altitudes relative to home (frame 3, default) or AMSL (frame 0).
    camera_id : int
        IMAGE_START_CAPTURE p1 target camera (0 = all), [0, 255].
    """

    firmware: Firmware = "ardupilot"
    gimbal: Gimbal = "tilt"
    pointing: Pointing | None = None
    capture: Capture = "stop"
    cruise_speed_m_s: float = 3.0
    hover_speed_m_s: float = 1.5
    takeoff_alt_m: float | None = None
    settle_s: float = 1.0
    turn_settle_factor: float = 1.0
    hold_s: float | None = None
    yaw_rate_deg_s: float = 60.0
    merge_collinear: bool = True
    max_items: int | None = None
    battery_time_s: float = 1200.0
    battery_reserve: float = 0.25
    battery_swap_s: float = 120.0
    relocation_s: float = 600.0
    transit_height_m: float = 5.0
    min_height_m: float = 2.0
    pitch_min_deg: float = -90.0
    pitch_max_deg: float = 90.0
    alt_mode: AltMode = "relative"
    camera_id: int = 0

    def __post_init__(self) -> None:
        for key, choices in (("firmware", ("ardupilot", "px4")), ("gimbal", ("tilt", "pan_tilt")),
                             ("alt_mode", ("relative", "amsl")), ("pointing", ("stop", "approach", None)),
                             ("capture", ("stop", "fly_through"))):
            value = getattr(self, key)
            norm = value.lower() if isinstance(value, str) else value
            if norm not in choices:
                raise _bad(key, value, " | ".join(repr(c) for c in choices if c is not None)
                           + (" (or unset)" if None in choices else ""))
            object.__setattr__(self, key, norm)
        # ArduCopter ignores a speed below 0.1 m/s (AC_WPNav WPNAV_WP_SPEED_MIN_CMS): it would keep the last one
        for key, lo, hi, lo_open in (("cruise_speed_m_s", 0.1, 20.0, False), ("hover_speed_m_s", 0.1, 20.0, False),
                                     ("settle_s", 0.0, 30.0, False), ("turn_settle_factor", 0.0, 10.0, False),
                                     ("yaw_rate_deg_s", 0.0, 360.0, True),
                                     ("min_height_m", 0.0, 500.0, False), ("pitch_min_deg", -90.0, 90.0, False),
                                     ("pitch_max_deg", -90.0, 90.0, False), ("battery_time_s", 0.0, 36000.0, True),
                                     ("transit_height_m", 0.0, 500.0, False), ("battery_swap_s", 0.0, 3600.0, False),
                                     ("relocation_s", 0.0, 86400.0, False)):
            self._check_range(key, getattr(self, key), lo, hi, lo_open)
        r = self.battery_reserve
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or not 0.0 <= r < 1.0:
            raise _bad("battery_reserve", r, "[0, 1): the share of the battery kept in reserve (0.25 = 25 %); "
                                             "1 or more would leave no flight time")
        if self.takeoff_alt_m is not None:
            self._check_range("takeoff_alt_m", self.takeoff_alt_m, 0.5, 500.0, False)
        if self.hold_s is not None:
            self._check_range("hold_s", self.hold_s, 0.0, 120.0, False)
        if self.pointing == "approach" and self.firmware != "ardupilot":
            raise ExportConfigError(f"mission.pointing = 'approach' is ArduPilot only (it relies on how ArduCopter "
                                    f"runs DO_SET_ROI_LOCATION); with mission.firmware = {self.firmware!r} "
                                    f"use mission.pointing = 'stop'")
        if self.capture == "fly_through" and (self.firmware != "ardupilot" or self.pointing == "stop"):
            raise ExportConfigError(
                f"mission.capture = 'fly_through' needs mission.firmware = 'ardupilot' with mission.pointing = "
                f"'approach' (the camera must be pointed while the vehicle flies; fly-through on PX4 is not "
                f"implemented), got firmware {self.firmware!r}, pointing {self.pointing!r}: set "
                f"mission.capture = 'stop' or change those")
        if self.pitch_min_deg > self.pitch_max_deg:
            raise ExportConfigError(f"the gimbal pitch range is empty: camera.pitch_min_deg = {self.pitch_min_deg!r} "
                                    f"is above camera.pitch_max_deg = {self.pitch_max_deg!r}")
        if self.max_items is not None and (isinstance(self.max_items, bool) or not isinstance(self.max_items, int)
                                           or not 10 <= self.max_items <= 65534):
            raise _bad("max_items", self.max_items, "an integer in [10, 65534] or unset")
        if isinstance(self.camera_id, bool) or not isinstance(self.camera_id, int) or not 0 <= self.camera_id <= 255:
            raise _bad("camera_id", self.camera_id, "an integer in [0, 255]")
        for key in ("merge_collinear",):
            if not isinstance(getattr(self, key), bool):
                raise _bad(key, getattr(self, key), "true | false")

    @staticmethod
    def _check_range(key: str, value: object, lo: float, hi: float, lo_open: bool) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise _bad(key, value, f"a number in {'(' if lo_open else '['}{lo}, {hi}]")
        if (value <= lo if lo_open else value < lo) or value > hi:
            raise _bad(key, value, f"{'(' if lo_open else '['}{lo}, {hi}]")

    def pitch_allowed(self, pitch_deg: "float | np.ndarray") -> "bool | np.ndarray":
        """The one gimbal-range rule: ``pitch_min_deg <= pitch <= pitch_max_deg``, inclusive.

        A pitch within :data:`PITCH_TOLERANCE_DEG` outside a limit counts as at the
        limit (the float noise of a direction's round trip through a vector).  Pose
        choice (through the flown-angle map), the mission builder and the validator
        all judge a pitch by this rule, so a pose chosen at a limit is never refused
        later.

        Parameters
        ----------
        pitch_deg : float or (n,) float64
            Gimbal pitch, degrees, + up.

        Returns
        -------
        bool or (n,) bool
            False for NaN.
        """
        p = np.asarray(pitch_deg, dtype=np.float64)
        ok = (p >= self.pitch_min_deg - PITCH_TOLERANCE_DEG) & (p <= self.pitch_max_deg + PITCH_TOLERANCE_DEG)
        return bool(ok) if ok.ndim == 0 else ok

    def pitch_range_text(self) -> str:
        """``[lo, hi] deg (camera.pitch_min_deg / camera.pitch_max_deg)``, for messages."""
        return f"[{self.pitch_min_deg:g}, {self.pitch_max_deg:g}] deg ({PITCH_KEYS})"

    @staticmethod
    def _turn_deg(heading_change_deg: float) -> float:
        """|heading change| wrapped to [0, 180] degrees (the shortest turn)."""
        if isinstance(heading_change_deg, bool) or not isinstance(heading_change_deg, numbers.Real) \
                or not math.isfinite(heading_change_deg):
            raise ExportError(f"heading change {heading_change_deg!r} deg must be a finite number")
        return abs((float(heading_change_deg) + 180.0) % 360.0 - 180.0)

    def settle_for_turn_s(self, heading_change_deg: float) -> float:
        """CONDITION_DELAY (settle) after a turn of ``heading_change_deg`` at a viewpoint.

        Rule: pan-tilt gimbal: ``settle_s``.  Tilt-only gimbal (``gimbal = "tilt"``)::

            settle_s + turn_settle_factor * |dheading| / yaw_rate_deg_s

        rounded up to 0.1 s (default 1.5 s + the turn's own duration: 10 deg ->
        1.7 s, 74 deg -> 2.8 s, 180 deg -> 4.5 s).

        Why: with a tilt-only gimbal the camera yaw IS the vehicle heading, and a
        pose must not be photographed before the heading is within 1 deg of its
        target.  ArduCopter ends CONDITION_YAW as soon as the heading is within
        2 deg (``AutoYaw::reached_fixed_yaw_target``, 200 cdeg), and no mission
        item waits for less, so the only lever is the delay after it.  In the
        202-photo SITL flight of the built-in bridge (research/ardupilot_sitl.md
        section 6, settle 1.5 s) the two photos more than 2 deg off (2.06 and
        2.17 deg) followed 58-74 deg turns: the heading had not closed further
        during the 1.5 s, while the 4-pose runs of section 4 (turns of 31-165 deg,
        1 s settle) ended within 0.9 deg.  The residual is what the turn leaves in
        the yaw controller (it slews at ATC_SLEW_YAW for ``|dheading| / yaw_rate``
        seconds, the rate loop's integrator winds up meanwhile, and unwinds on a
        comparable time scale), so the extra wait is sized from the turn's duration.
        A pan-tilt gimbal's yaw is earth-locked by DO_GIMBAL_MANAGER_PITCHYAW
        (YAW_LOCK) and right at once whatever the heading, so it keeps ``settle_s``.

        NOT FLOWN: this rule could not be flown here (no SITL on this machine).
        It rests on the two photos above and on the assumption that the heading
        keeps converging when given more time; the next SITL flight should
        measure the heading error at each photo against this settle and
        recalibrate ``mission.turn_settle_factor``.

        Parameters
        ----------
        heading_change_deg : float
            Expected vehicle turn at the viewpoint, degrees (sign ignored, wrapped to [0, 180]).

        Returns
        -------
        float
            Seconds.

        Raises
        ------
        ExportError
            ``heading_change_deg`` is not a finite number.
        """
        turn = self._turn_deg(heading_change_deg)
        if self.gimbal != "tilt" or self.turn_settle_factor == 0.0:
            return float(self.settle_s)
        extra = self.turn_settle_factor * turn / self.yaw_rate_deg_s
        return math.ceil((self.settle_s + extra) * 10.0 - 1e-6) / 10.0

    def hold_for_turn_s(self, heading_change_deg: float) -> float:
        """Viewpoint hold for a pose: ``hold_s`` if set, else the measured sizing rule.

        Rule (research/ardupilot_sitl.md section 1, settle of :meth:`settle_for_turn_s`)::

            0.5 + |dheading| / yaw_rate_deg_s + settle_for_turn_s(dheading) + 1

        so the hold covers the turn, the (turn-sized) settle and a 1 s margin.

        Parameters
        ----------
        heading_change_deg : float
            Expected vehicle turn at the viewpoint, degrees (sign ignored, wrapped to [0, 180]).

        Returns
        -------
        float
            Hold in WHOLE seconds, rounded up: ArduPilot Copter stores the
            NAV_WAYPOINT hold (param1) as an integer number of seconds, so a
            fractional hold would be shortened on the vehicle and fail the
            upload read-back comparison.
        """
        if self.hold_s is not None:
            return float(math.ceil(self.hold_s - 1e-9))
        turn = self._turn_deg(heading_change_deg)
        return float(math.ceil(0.5 + turn / self.yaw_rate_deg_s + self.settle_for_turn_s(turn) + 1.0 - 1e-9))

    @property
    def pointing_mode(self) -> str:
        """``pointing`` as flown: the setting, or (unset) ``'approach'`` on ArduPilot and ``'stop'`` on PX4."""
        if self.pointing is not None:
            return self.pointing
        return "approach" if self.firmware == "ardupilot" else "stop"

    def turning_s(self, heading_change_deg: float) -> float:
        """Seconds a turn of ``heading_change_deg`` takes before the camera settles, beyond ``settle_s``.

        ``0.5 + |dheading| / yaw_rate_deg_s + (settle_for_turn_s(dheading) - settle_s)``, 0 without a turn: the
        part of :meth:`approach_hold_s` an approach leg can absorb (and, for a pose flown through, must).
        """
        turn = self._turn_deg(heading_change_deg)
        if turn <= 0.0:
            return 0.0
        return 0.5 + turn / self.yaw_rate_deg_s + (self.settle_for_turn_s(turn) - self.settle_s)

    def approach_hold_s(self, heading_change_deg: float, approach_s: float, arrival_speed_m_s: float = 0.0) -> float:
        """Hold at a pose flown with ``pointing = 'approach'`` (the ROI was set ``approach_s`` before arrival).

        Rule: the pointing starts when the vehicle leaves the previous pose, so the
        turn and the settle after it (:meth:`settle_for_turn_s` less ``settle_s``)
        run during the approach leg; what the leg does not absorb is waited out at
        the pose, on top of the settle of the vehicle at the stop::

            tilt-only:  settle_s + max(0, 0.5 + |dheading| / yaw_rate_deg_s
                                          + (settle_for_turn_s(dheading) - settle_s) - approach_s)
            pan-tilt:   settle_s (the gimbal pans while the vehicle flies)

        plus :data:`FAST_ARRIVAL_EXTRA_S` when the vehicle comes in faster than
        :data:`FAST_ARRIVAL_M_S` (the first pose after a transit: in SITL a 2 s hold
        after a 3 m/s transit left the photo 0.146 m from the pose, against at most
        0.08 m after the short inspection legs), rounded up to whole seconds (Copter
        stores holds as integers) and never below 1 s: a waypoint without a hold is
        flown through, and the photo must be taken at rest.  ``hold_s``, when set,
        overrides the rule (at least 1 s).

        Parameters
        ----------
        heading_change_deg : float
            Vehicle turn from the heading at the previous pose to this pose's yaw, degrees.
        approach_s : float
            Estimated seconds from the previous pose's departure to the arrival here (>= 0).
        arrival_speed_m_s : float
            Highest speed on the leg into the pose, m/s.

        Returns
        -------
        float
            Whole seconds.
        """
        if self.hold_s is not None:
            return float(max(1.0, math.ceil(self.hold_s - 1e-9)))
        turn = self._turn_deg(heading_change_deg)
        need = float(self.settle_s)
        if self.gimbal == "tilt" and turn > 0.0:
            need += max(0.0, self.turning_s(turn) - max(0.0, float(approach_s)))
        if arrival_speed_m_s > FAST_ARRIVAL_M_S:
            need += FAST_ARRIVAL_EXTRA_S
        return float(max(1.0, math.ceil(need - 1e-9)))
