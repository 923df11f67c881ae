"""A drone team's own tests of the missions it will fly, with ``missionplan.testing``.

Run it like any test file: ``pytest examples/test_my_missions.py``. In a real
project the mission files are the ones the team will upload (planned with
``missionplan plan``, perhaps edited in QGroundControl) and the site file is the
one they were planned for; here a module fixture plans the small two-box site
once so that the file runs anywhere. The last test shows what a failure says:
a waypoint moved into the structure fails with the item named.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import missionplan
from missionplan.testing import assert_mission_covers, assert_mission_safe

SITE_FILE = Path(__file__).resolve().parent / "two_boxes" / "site.toml"


@pytest.fixture(scope="module")
def site() -> missionplan.SiteConfig:
    return missionplan.load_site(SITE_FILE)


@pytest.fixture(scope="module")
def planned(site: missionplan.SiteConfig, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A planned output folder (a team would keep its mission files in the repository)."""
    out = tmp_path_factory.mktemp("missions")
    missionplan.plan(site).save(out, missions=True, formats=("plan",))
    return out


@pytest.fixture(scope="module")
def mission_files(planned: Path) -> list[Path]:
    """The sorties' .plan files."""
    return sorted(planned.glob("mission_sortie*.plan"))


def test_every_sortie_is_safe(mission_files: list[Path], site: missionplan.SiteConfig) -> None:
    assert mission_files
    for f in mission_files:
        assert_mission_safe(f, site)


def test_the_sorties_together_cover_the_target(mission_files: list[Path], site: missionplan.SiteConfig) -> None:
    coverage = assert_mission_covers(mission_files, site, target=0.5)
    assert coverage >= 0.5


def test_a_waypoint_moved_into_the_block_is_caught(mission_files: list[Path], planned: Path,
                                                    site: missionplan.SiteConfig, tmp_path: Path) -> None:
    doc = json.loads(mission_files[0].read_text())
    items = doc["mission"]["items"]
    # the first inspection waypoint after the takeoff, moved into the middle of the 4 x 2 x 3 m block
    k = next(i for i, it in enumerate(items) if it["command"] == 16 and i > 2)
    frame = missionplan.load_plan(planned).frame          # the site's local frame <-> WGS84
    lat, lon, amsl = frame.to_wgs84([[0.0, 0.0, 1.5]])[0]
    rel = amsl - doc["mission"]["plannedHomePosition"][2]
    items[k]["params"][4:7] = [lat, lon, rel]
    items[k]["Altitude"] = rel
    edited = tmp_path / "edited.plan"
    edited.write_text(json.dumps(doc))
    with pytest.raises(AssertionError, match=rf"item {k + 1} \(.*\): the leg to .* (comes|touches)"):
        assert_mission_safe(edited, site)
