"""Assertions for a drone team's own test suite: is this mission safe, does it photograph enough?

A team that flies missions (planned here, or edited in QGroundControl) can check
every one in its pytest suite::

    import missionplan
    from missionplan.testing import assert_mission_covers, assert_mission_safe

    SITE = missionplan.load_site("bridge.toml")

    def test_sortie_1_is_safe():
        assert_mission_safe("missions/mission_sortie1of3.plan", SITE)

    def test_all_sorties_cover_the_bridge():
        assert_mission_covers(sorted(Path("missions").glob("mission_sortie*.plan")), SITE, target=0.95)

Both take a mission file (``.plan`` / ``.waypoints``), an :class:`exporters.Mission`,
or a list of them (the sorties of one inspection), and raise ``AssertionError``
with a message that names what is wrong: the item (numbered as QGroundControl
numbers it, home = 0), its label, the leg and the clearance, or the coverage
shortfall. They run the planner's own checks, which are tested against
independent brute-force geometry.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Sequence, Union

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from exporters import Mission

    from missionplan.site import SiteConfig

__all__ = ["assert_mission_safe", "assert_mission_covers", "mission_photos", "MissionLike"]

#: a mission file path, a Mission, or a sequence of them
MissionLike = Union[str, Path, "Mission", Sequence[Union[str, Path, "Mission"]]]


def _missions(mission_or_path: MissionLike) -> list[tuple[str, "Mission"]]:
    from exporters import Mission
    from exporters.readers import read_mission_file

    items: Iterable[object]
    if isinstance(mission_or_path, (str, Path, Mission)):
        items = [mission_or_path]
    else:
        items = list(mission_or_path)
    if not items:
        raise ValueError("no mission given: pass a mission file, an exporters.Mission, or a list of them")
    out = []
    for k, m in enumerate(items):
        if isinstance(m, Mission):
            out.append((f"mission {k + 1}", m))
        elif isinstance(m, (str, Path)):
            out.append((str(m), read_mission_file(Path(m))))
        else:
            raise TypeError(f"expected a mission file path or an exporters.Mission, got {type(m).__name__}")
    return out


def assert_mission_safe(mission_or_path: MissionLike, site: "SiteConfig", *, firmware: str | None = None) -> None:
    """Fail unless every mission given is safe to fly at ``site``.

    Runs every check the exporters run before they write a file
    (:func:`exporters.validate.validate_mission`): the firmware's rules and item
    capacity, takeoff and landing at the takeoff point, no RTL, and every leg at
    the positions the vehicle stores keeping the safety distance from the
    structure and the obstacles, touching no mesh, and entering no no-fly zone.

    Parameters
    ----------
    mission_or_path : path, exporters.Mission, or a sequence of them
    site : SiteConfig
        The site the missions fly (its structure, zones, takeoff point, mission settings).
    firmware : {'ardupilot', 'px4'}, optional
        Default: the site's ``mission.firmware``.

    Raises
    ------
    AssertionError
        Naming, for each problem, the mission, the item (home = 0, as in the file), its
        label and the reason (e.g. the clearance in metres against the safety distance).
    """
    from missionplan.planning.validation import site_checker, validate_mission_against_site

    checker = site_checker(site)
    lines = []
    for name, m in _missions(mission_or_path):
        rep = validate_mission_against_site(m, site, firmware=firmware, checker=checker)
        for index, reason in rep.problems:
            if index >= 0:
                label = m.items[index].label if index < len(m.items) and m.items[index].label else ""
                lines.append(f"{name}: item {index + 1}{f' ({label})' if label else ''}: {reason}")
            else:
                lines.append(f"{name}: {reason}")
    if lines:
        raise AssertionError(f"{len(lines)} safety problem(s) (items numbered as in the file, home = 0):\n  "
                             + "\n  ".join(lines))


def mission_photos(mission: "Mission", frame) -> tuple[np.ndarray, np.ndarray, list[int]]:  # type: ignore[no-untyped-def]
    """Where and in which direction each photo of ``mission`` is taken, as the vehicle will fly it.

    A photo (IMAGE_START_CAPTURE) is taken at the last navigation position before
    it, looking along the last DO_GIMBAL_MANAGER_PITCHYAW before it (earth-frame
    yaw, pitch), with the angles as the firmware stores them (ArduPilot: whole
    degrees, truncated toward zero), or, when a DO_SET_ROI_LOCATION came later and
    no DO_SET_ROI_NONE since, towards that location (stored position) from where
    the photo is taken.

    Returns
    -------
    positions_m : (p, 3) float64
        Local frame of ``frame``.
    directions : (p, 3) float64
        Unit view directions, local frame.
    items : list of int
        Index of each photo's IMAGE_START_CAPTURE item in ``mission.items``.
    """
    from exporters.profiles import CMD, NAV_COMMANDS
    from exporters.raw import stored_position

    home = mission.home

    def stored_local(it) -> np.ndarray:  # type: ignore[no-untyped-def]
        lat, lon, alt = stored_position(it.x_lat_deg, it.y_lon_deg, it.z_alt_m, mission.firmware)
        amsl = float(np.asarray(alt)) + (home.alt_amsl_m if it.frame == 3 else 0.0)
        return frame.from_wgs84([[float(np.asarray(lat)), float(np.asarray(lon)), amsl]])[0]

    pos = None
    pitch = yaw = None
    roi = None
    P, D, idx = [], [], []
    for k, it in enumerate(mission.items):
        if it.command in NAV_COMMANDS and it.command != CMD.NAV_TAKEOFF:
            pos = stored_local(it)
        elif it.command == CMD.DO_GIMBAL_MANAGER_PITCHYAW:
            pitch, yaw = float(it.param1), float(it.param2)
            if mission.firmware == "ardupilot":            # int8 / int16 whole degrees, truncated toward zero
                pitch, yaw = float(math.trunc(pitch)), float(math.trunc(yaw))
            roi = None
        elif it.command == CMD.DO_SET_ROI_LOCATION:
            roi = stored_local(it)
        elif it.command == CMD.DO_SET_ROI_NONE:
            roi = None
        elif it.command == CMD.IMAGE_START_CAPTURE and pos is not None and roi is not None:
            d = roi - pos
            P.append(pos)
            D.append(d / np.linalg.norm(d))
            idx.append(k)
        elif it.command == CMD.IMAGE_START_CAPTURE and pos is not None and pitch is not None:
            P.append(pos)
            D.append(frame.yaw_pitch_to_direction([yaw % 360.0], [pitch])[0])
            idx.append(k)
    return (np.asarray(P, float).reshape(-1, 3), np.asarray(D, float).reshape(-1, 3), idx)


def assert_mission_covers(mission_or_path: MissionLike, site: "SiteConfig", target: float | None = None) -> float:
    """Fail unless the photos of the missions given (together) cover ``target`` of the structure's area.

    The coverage is recounted from the geometry in float64 (the planner's exact
    rule: within the visible distance, within the incidence angle, no other face
    in the way, inside the camera's field of view), from where and in which
    direction each photo is taken as the vehicle will fly it
    (:func:`mission_photos`), with the site's focus-zone weights.

    Parameters
    ----------
    mission_or_path : path, exporters.Mission, or a sequence of them
        All the sorties of one inspection, to count them together.
    site : SiteConfig
    target : float, optional
        Share of the TOTAL target area, in (0, 1]. Default: the site's ``coverage.target``
        (which must then be ``absolute``).

    Returns
    -------
    float
        The coverage found (when it meets the target).

    Raises
    ------
    AssertionError
        The coverage falls short, with the shortfall in points and square metres.
    """
    from missionplan.planning.pipeline import visibility_config, prepare_structure_only
    from missionplan.planning.run import frame_of
    from missionplan.poses.coverage import exact_coverage
    from missionplan.visibility.camera import half_vertical_fov_deg

    if target is None:
        if site.coverage.mode != "absolute":
            raise ValueError("site.coverage.mode is 'relative': pass an absolute target (a share of the total area)")
        target = float(site.coverage.target)
    if not 0.0 < float(target) <= 1.0:
        raise ValueError(f"target must be a share of the area in (0, 1], got {target!r}")
    frame = frame_of(site)
    structure = prepare_structure_only(site)
    P, D, names = [], [], []
    for name, m in _missions(mission_or_path):
        p, d, idx = mission_photos(m, frame)
        P.append(p)
        D.append(d)
        names.append(f"{name} ({len(idx)} photos)")
    pts = np.concatenate(P) if P else np.zeros((0, 3))
    dirs = np.concatenate(D) if D else np.zeros((0, 3))
    if len(pts) == 0:
        raise AssertionError(f"no photo in {', '.join(names)}: nothing is covered (target {target * 100:.2f} %)")
    ex = exact_coverage(structure, visibility_config(site), pts,
                        fov_half_vertical_deg=half_vertical_fov_deg(site.camera), pose_points_m=pts,
                        pose_directions=dirs, camera=site.camera)
    cov = float(ex.coverage_by_poses)
    if cov < float(target) - 1e-12:
        area = float(structure.face_area_m2.sum())
        raise AssertionError(
            f"the photos of {', '.join(names)} cover {cov * 100:.2f} % of the target area, "
            f"{(target - cov) * 100:.2f} points ({(target - cov) * area:.2f} m2 of {area:.2f} m2) below the target "
            f"{target * 100:.2f} %")
    return cov
