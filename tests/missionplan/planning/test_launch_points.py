"""Several launch points (``[[takeoff]]``): each sortie takes off and lands at one of them (issue 15 item 5)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from e2e_util import describe, run_cli, write_boxes_mesh, TINY_BOXES

import missionplan
from missionplan.errors import ConfigError
from missionplan.site import SiteConfig

SITE = """name = "tiny, {n} launch points"
seed = 3
[model]
source = "tiny.obj"
units = "m"
remesh_max_edge_m = 0.6
segments = 1
{takeoffs}
[grid]
interval_m = 1.0
[coverage]
target = 0.5
[mission]
max_items = 18
relocation_s = {relocation_s}
[optimizer]
method = "cover_tour"
{extra}
"""

#: the first point far from the structure, the second near its other end
FAR, NEAR = (-40.0, 0.0, 0.0), (12.0, 0.0, 0.0)


def _site(folder: Path, points, relocation_s: float = 0.0, extra: str = "") -> Path:  # type: ignore[no-untyped-def]
    folder.mkdir(parents=True, exist_ok=True)
    write_boxes_mesh(folder / "tiny.obj", TINY_BOXES)
    takeoffs = "\n".join(f"[[takeoff]]\nposition_m = {list(p)}" for p in points)
    path = folder / "site.toml"
    path.write_text(SITE.format(n=len(points), takeoffs=takeoffs, relocation_s=relocation_s, extra=extra),
                    encoding="utf-8")
    return path


# ------------------------------------------------------------------ the site file

def test_site__array_of_takeoff_tables_round_trips() -> None:
    site = SiteConfig.from_dict({"takeoff": [{"position_m": list(FAR)}, {"position_m": list(NEAR)}]})
    assert site.takeoff.position_m == FAR and [t.position_m for t in site.more_takeoffs] == [NEAR]
    d = site.to_dict()
    assert d["takeoff"] == [{"position_m": list(FAR)}, {"position_m": list(NEAR)}]
    assert SiteConfig.from_dict(d).more_takeoffs == site.more_takeoffs
    one = SiteConfig.from_dict({"takeoff": [{"position_m": list(FAR)}]})
    assert one.takeoff.position_m == FAR and one.more_takeoffs == () and isinstance(one.to_dict()["takeoff"], dict)


@pytest.mark.parametrize("takeoff, match", [
    ([], r"\[\[takeoff\]\] lists no point"),
    ([{"position_m": [0.0, 0.0, 0.0]}, {}], r"takeoff\[1\]\.position_m: each of several launch points"),
    ([{"position_m": [0.0, 0.0, 0.0]}, {"position_m": [1.0, 2.0]}], r"takeoff\[1\]\.position_m: expected \[x, y, z\]"),
    ([{"position_m": [0.0, 0.0, 0.0]}, {"position": [1.0, 2.0, 0.0]}], r"takeoff\[1\]"),
])
def test_site__bad_launch_points_are_refused(takeoff, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match=match):
        SiteConfig.from_dict({"takeoff": takeoff})


# ------------------------------------------------------------------ plans

@pytest.fixture(scope="module")
def plans(tmp_path_factory):  # type: ignore[no-untyped-def]
    root = tmp_path_factory.mktemp("launch")
    both = missionplan.plan(missionplan.load_site(_site(root / "both", [FAR, NEAR])), progress=None)
    far = missionplan.plan(missionplan.load_site(_site(root / "far", [FAR])), progress=None)
    return root, both, far


def test_plan__each_sortie_flies_from_its_launch_point_and_validates(plans) -> None:  # type: ignore[no-untyped-def]
    _, both, _ = plans
    assert both.launches_m.tolist() == [list(FAR), list(NEAR)]
    assert len(both.sorties) >= 2
    assert {so.launch for so in both.sorties} == {1}            # the near point: shorter transits, free moves
    missions = both.missions()                                  # each validated at its own launch point
    for so, m in zip(both.sorties, missions):
        launch = both.launches_m[so.launch]
        assert np.allclose(so.outbound_m[0], launch) and np.allclose(so.return_m[-1], launch)
        home = both.frame.from_wgs84([[m.home.lat_deg, m.home.lon_deg, m.home.alt_amsl_m]])[0]
        assert np.linalg.norm(home - launch) < 0.01             # altitudes are relative to this launch point
    assert both.summary.relocations == 0


def test_plan__a_second_launch_point_never_costs_time(plans) -> None:  # type: ignore[no-untyped-def]
    _, both, far = plans
    swap = both.site.mission.battery_swap_s

    def total(p) -> float:  # type: ignore[no-untyped-def]
        return (p.summary.estimated_flight_time_s + swap * len(p.sorties)
                + p.site.mission.relocation_s * p.summary.relocations)

    assert np.array_equal(both.path_nodes, far.path_nodes)      # the solver tours from the first point either way
    assert total(both) < total(far)
    assert sum(so.lengths.outbound + so.lengths.return_ for so in both.sorties) < \
        sum(so.lengths.outbound + so.lengths.return_ for so in far.sorties)


def test_plan__files_validate_against_the_site_and_the_plan_round_trips(plans) -> None:  # type: ignore[no-untyped-def]
    root, both, _ = plans
    out = root / "both" / "out"
    both.save(out, missions=True)
    again = missionplan.load_plan(out)
    assert again.launches_m.tolist() == both.launches_m.tolist()
    assert [so.launch for so in again.sorties] == [so.launch for so in both.sorties]
    for f in sorted(out.glob("mission_sortie*.waypoints")):
        proc = run_cli(["validate", str(f), str(root / "both" / "site.toml")], cwd=root)
        assert proc.returncode == 0 and "no problem found" in proc.stdout, describe(proc)


def test_plan__a_large_relocation_time_keeps_one_launch_point(tmp_path: Path) -> None:
    site = missionplan.load_site(_site(tmp_path, [(-6.0, 0.0, 0.0), NEAR], relocation_s=86400.0))
    plan = missionplan.plan(site, progress=None)
    assert plan.summary.relocations == 0 and len({so.launch for so in plan.sorties}) == 1


# ------------------------------------------------------------------ bad input: one error, nothing written

ZONE = """[[no_fly_zones]]
type = "box"
center_m = [12.0, 0.0, 0.0]
size_m = [2.0, 2.0, 4.0]
"""


@pytest.mark.parametrize("points, relocation_s, extra, match", [
    ([FAR, NEAR], 0.0, ZONE, "takeoff[1]: takeoff point [12.0, 0.0, 0.0] is inside a no-fly zone"),
    ([FAR, (1.0, 1.0, 0.0)], 0.0, "", "takeoff[1]: takeoff point [1.0, 1.0, 0.0] is inside the structure"),
    ([FAR, NEAR], -1.0, "", "mission.relocation_s = -1.0 is out of range"),
])
def test_cli__bad_launch_point_or_relocation_is_one_error_and_writes_nothing(
        tmp_path: Path, points, relocation_s: float, extra: str, match: str) -> None:  # type: ignore[no-untyped-def]
    site = _site(tmp_path, points, relocation_s, extra)
    proc = run_cli(["plan", str(site), "--out", str(tmp_path / "out"), "-q", "--no-report"], cwd=tmp_path)
    assert proc.returncode == 2, describe(proc)
    assert match in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()
