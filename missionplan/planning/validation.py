"""Mission files checked against a site: what ``missionplan validate`` and :mod:`missionplan.testing` run."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from exporters import Mission
    from exporters.validate import ValidationReport

    from missionplan.site import SiteConfig

__all__ = ["validate_mission_file", "validate_mission_against_site", "site_checker"]


def site_checker(site: "SiteConfig"):  # type: ignore[no-untyped-def]
    """(checker, takeoff_m) of a site: its structure loaded from the model file, its zones and safety distance.

    ``takeoff_m`` is (3,), or (k, 3) when the site lists several launch points (``[[takeoff]]``).
    """
    from missionplan.planning.pipeline import default_takeoff_m, prepare_structure_only
    from missionplan.space.safety import SafetyChecker

    structure = prepare_structure_only(site)
    checker = SafetyChecker.from_structure(structure, site.no_fly_zones, site.grid.safety_distance_m)
    takeoff = (np.asarray(site.takeoff.position_m, float) if site.takeoff.position_m
               else default_takeoff_m(structure))
    if site.more_takeoffs:
        takeoff = np.vstack([takeoff, *(np.asarray(t.position_m, float) for t in site.more_takeoffs)])
    return checker, takeoff


def validate_mission_against_site(mission: "Mission", site: "SiteConfig", *, firmware: str | None = None,
                                  checker=None) -> "ValidationReport":  # type: ignore[no-untyped-def]
    """Every check the exporters run before a write, of ``mission`` against ``site`` (see
    :func:`exporters.validate.validate_mission`): firmware rules, capacity, takeoff and landing at the takeoff
    point, and every leg at the positions the vehicle stores (clearance, touching the structure, no-fly zones).

    Returns
    -------
    exporters.validate.ValidationReport
        ``.ok`` and ``.problems`` (item index, reason); ``str()`` lists them.
    """
    from exporters.validate import validate_mission

    from missionplan.planning.run import frame_of

    cfg = site.mission if firmware is None else dataclasses.replace(site.mission, firmware=firmware)
    chk, takeoff = site_checker(site) if checker is None else (checker[0], checker[1])
    frame = frame_of(site)
    points = np.atleast_2d(np.asarray(takeoff, float))
    if len(points) > 1:
        # several launch points: the mission is judged at the one its home is on (the nearest)
        home = frame.from_wgs84([[mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_amsl_m]])[0]
        points = points[[int(np.argmin(np.linalg.norm(points - home, axis=1)))]]
    return validate_mission(mission, frame, chk, cfg, points[0])


def validate_mission_file(path: str | Path, site: "SiteConfig", *, firmware: str | None = None
                          ) -> "ValidationReport":
    """Validate a ``.plan`` or ``.waypoints`` file (e.g. edited in QGroundControl) against ``site``.

    Raises
    ------
    exporters.MissionFileError
        The file cannot be read as a mission.
    """
    from exporters.readers import read_mission_file

    return validate_mission_against_site(read_mission_file(Path(path)), site, firmware=firmware)
