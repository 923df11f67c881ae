"""The site file: unknown keys, out-of-range values, overrides and unreadable files are refused clearly.

Every refusal is a :class:`~missionplan.errors.ConfigError` whose message names the
key as ``table.key``. Nothing here plans: loading a site file only builds and
checks the settings.
"""

from __future__ import annotations

from paths import EXAMPLES

import dataclasses
import importlib
from pathlib import Path
from typing import Any

import pytest



from missionplan.errors import ConfigError
from missionplan.site import SiteConfig, apply_overrides, load_site
from missionplan.space.zones import BoxZone, PrismZone



def _write(tmp_path: Path, text: str, name: str = "site.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------
# unknown keys


@pytest.mark.parametrize(
    "text, pattern",
    [
        ("sed = 3\n", r"unknown key 'sed' \(did you mean 'seed'\?\)"),
        ("[gird]\ninterval_m = 1.0\n", r"unknown key 'gird' \(did you mean 'grid'\?\)"),
        ("[[obstacle]]\nsource = 'a.obj'\n", r"unknown key 'obstacle' \(did you mean 'obstacles'\?\)"),
        ("[grid]\nintervl_m = 1.0\n", r"unknown key 'grid.intervl_m' \(did you mean 'grid.interval_m'\?\)"),
        ("[camera]\nfov = 60.0\n", r"unknown key 'camera.fov' \(did you mean 'camera.fov_deg'\?\)"),
        ("[mission]\nfirmwre = 'px4'\n", r"unknown key 'mission.firmwre' \(did you mean 'mission.firmware'\?\)"),
        ("[optimizer.ga]\npopulaton = 10\n",
         r"unknown key 'optimizer.ga.populaton' \(did you mean 'optimizer.ga.population'\?\)"),
        ("[optimizer.cover_tour]\ntime_limit = 5.0\n",
         r"unknown key 'optimizer.cover_tour.time_limit' \(did you mean 'optimizer.cover_tour.time_limit_s'\?\)"),
        ("[model.bridge]\ndeck_widht_m = 10.0\n",
         r"unknown key 'model.bridge.deck_widht_m' \(did you mean 'model.bridge.deck_width_m'\?\)"),
        ("[optimizer.gaa]\npopulation = 10\n", r"unknown key 'optimizer.gaa' \(did you mean 'optimizer.ga'\?\)"),
        ("[[obstacles]]\nsource = 'a.obj'\nscal = 2.0\n",
         r"unknown key 'obstacles\[0\].scal' \(did you mean 'obstacles\[0\].scale'\?\)"),
        ("[[focus_zones]]\nmin_m = [0, 0, 0]\nmax_m = [1, 1, 1]\nwieght = 2\n",
         r"unknown key 'focus_zones\[0\].wieght' \(did you mean 'focus_zones\[0\].weight'\?\)"),
    ],
)
def test_load_site__unknown_key_named_with_hint(tmp_path: Path, text: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        load_site(_write(tmp_path, text))


def test_load_site__unknown_key_lists_the_valid_ones(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"valid keys of \[grid\]: interval_m, margin_m, max_points, "
                                          r"memory_budget_mb, min_height_m, safety_distance_m"):
        load_site(_write(tmp_path, "[grid]\nspacing = 1.0\n"))


def test_load_site__unknown_no_fly_zone_key_named(tmp_path: Path) -> None:
    text = "[[no_fly_zones]]\ntype = 'box'\ncenter_m = [0, 0, 0]\nsize_m = [1, 1, 1]\nyaw = 10.0\n"
    with pytest.raises(ConfigError, match=r"no_fly_zones\[0\]: unknown key\(s\) \['yaw'\] for a box zone"):
        load_site(_write(tmp_path, text))


def test_load_site__prism_keys_refused_on_a_box(tmp_path: Path) -> None:
    text = "[[no_fly_zones]]\ntype = 'box'\ncenter_m = [0, 0, 0]\nsize_m = [1, 1, 1]\nz_max_m = 3.0\n"
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['z_max_m'\] for a box zone"):
        load_site(_write(tmp_path, text))


# ---------------------------------------------------------------------------------------------
# out-of-range and badly typed values, a sample from every table

BAD_VALUES: list[tuple[str, Any, str]] = [
    # (dotted key, value, pattern the message must match)
    ("seed", -1, r"^seed: expected a non-negative integer"),
    ("seed", 1.5, r"^seed: expected a non-negative integer"),
    ("name", 3, r"^name: expected a string"),
    ("preset", "papr", r"^preset: unknown preset 'papr'; known: paper"),
    ("model.segments", 0, r"model.segments = 0 is out of range; allowed an integer in \[1, 100\]"),
    ("model.max_extent_m", 0.5, r"model.max_extent_m = 0.5 is out of range"),
    ("model.units", "furlong", r"model.units: 'furlong' is not one of"),
    ("model.ground", 1, r"model.ground: expected true or false"),
    ("model.scale", 2.0, r"model.scale = 2.0 applies to mesh files only"),
    ("model.bridge.skew_deg", 60.0, r"model.bridge.skew_deg = 60.0 is out of range; allowed \[-45.0, 45.0\]"),
    ("model.bridge.girder_count", 0, r"model.bridge.girder_count = 0 is out of range"),
    ("model.bridge.span_lengths_m", [], r"model.bridge.span_lengths_m must have 1 to 10 spans"),
    ("model.bridge.cap_depth_m", 5.0, r"model.bridge.cap_depth_m = 5.0 must be less than clearance_m"),
    ("takeoff.position_m", [1.0, 2.0], r"takeoff.position_m: expected \[x, y, z\] in metres"),
    ("geo.lat_deg", 91.0, r"geo.lat_deg: 91.0 is off the globe; latitude must be in \[-90, 90\]"),
    ("geo.lon_deg", -181.0, r"geo.lon_deg: -181.0 is off the globe"),
    ("geo.alt_amsl_m", 10000.0, r"geo.alt_amsl_m: 10000.0 m is not a ground altitude"),
    ("geo.heading_deg", "north", r"geo.heading_deg: expected a number"),
    ("grid.interval_m", 0, r"grid.interval_m = 0.0 is out of range; allowed \(0.0, 100.0\]"),
    ("grid.interval_m", "fine", r"grid.interval_m: expected a number, got 'fine'"),
    ("grid.safety_distance_m", -0.5, r"grid.safety_distance_m = -0.5 is out of range"),
    ("grid.margin_m", -1.0, r"grid.margin_m = -1.0 is out of range"),
    ("grid.max_points", 0, r"grid.max_points = 0 is out of range"),
    ("visibility.visible_distance_m", 0.0, r"visibility.visible_distance_m = 0.0 is out of range"),
    ("visibility.max_incidence_deg", 91.0, r"visibility.max_incidence_deg = 91.0 is out of range; allowed \[0.0, 90.0\]"),
    ("visibility.backend", "cuda", r"visibility.backend: 'cuda' is not one of 'auto', 'embree', 'exact'"),
    ("coverage.target", 1.5, r"coverage.target: 1.5 must be in \(0, 1\]"),
    ("coverage.target", 0.0, r"coverage.target: 0.0 must be in \(0, 1\]"),
    ("coverage.mode", "most", r"coverage.mode: 'most' is not one of 'absolute', 'relative'"),
    ("camera.fov_deg", 0.0, r"camera.fov_deg = 0.0 is out of range: .* \(0, 180\] degrees"),
    ("camera.fov_deg", 181.0, r"camera.fov_deg = 181.0 is out of range"),
    ("camera.fov_v_deg", -10.0, r"camera.fov_v_deg = -10.0 is out of range"),
    ("camera.pitch_max_deg", 95.0, r"camera.pitch_max_deg = 95.0 is out of range"),
    ("camera.model", "fisheye", r"camera.model: 'fisheye' is not one of 'cone', 'rect'"),
    ("optimizer.method", "annealing", r"optimizer.method: 'annealing' is not one of 'ga', 'cover_tour'"),
    ("optimizer.ga.population", 0, r"optimizer.ga.population = 0 is out of range: expected an integer >= 2"),
    ("optimizer.ga.generations", 0, r"optimizer.ga.generations = 0 is out of range"),
    ("optimizer.ga.ger", 1.5, r"optimizer.ga.ger = 1.5 is out of range: expected a number in \[0, 1\]"),
    ("optimizer.ga.ier", -0.1, r"optimizer.ga.ier = -0.1 is out of range"),
    ("optimizer.ga.tournament", 251, r"optimizer.ga.tournament = 251 is out of range: .*population = 250"),
    ("optimizer.ga.initial_length", "long", r"optimizer.ga.initial_length = 'long' is out of range"),
    ("optimizer.ga.alpha", 0.0, r"optimizer.ga.alpha = 0.0 is out of range"),
    ("optimizer.cover_tour.time_limit_s", 0.0, r"optimizer.cover_tour.time_limit_s = 0.0 is out of range"),
    ("optimizer.cover_tour.ilp_max_nodes", 0, r"optimizer.cover_tour.ilp_max_nodes = 0 is out of range"),
    ("optimizer.cover_tour.ilp", "yes", r"optimizer.cover_tour.ilp: expected true or false"),
    ("mission.cruise_speed_m_s", -1.0, r"mission.cruise_speed_m_s = -1.0 is out of range: allowed \[0.1, 20.0\]"),
    ("mission.hover_speed_m_s", 25.0, r"mission.hover_speed_m_s = 25.0 is out of range"),
    ("mission.hover_speed_m_s", 0.05, r"mission.hover_speed_m_s = 0.05 is out of range: allowed \[0.1, 20.0\]"),
    ("mission.capture", "glide", r"mission.capture: 'glide' is not one of 'stop', 'fly_through'"),
    ("camera.exposure_s", 0.0, r"camera.exposure_s = 0.0 is out of range"),
    ("mission.takeoff_alt_m", 0.1, r"mission.takeoff_alt_m = 0.1 is out of range"),
    ("mission.hold_s", 200.0, r"mission.hold_s = 200.0 is out of range"),
    ("mission.max_items", 5, r"mission.max_items = 5 is out of range"),
    ("mission.camera_id", 256, r"mission.camera_id = 256 is out of range"),
    ("mission.firmware", "inav", r"mission.firmware: 'inav' is not one of 'ardupilot', 'px4'"),
    ("output.formats", ["kml"], r"output.formats: unknown format\(s\) \['kml'\]"),
    ("output.report", "no", r"output.report: expected true or false"),
]


@pytest.mark.parametrize("key, value, pattern", BAD_VALUES, ids=[f"{k}={v!r}" for k, v, _ in BAD_VALUES])
def test_load_site__out_of_range_value_named(key: str, value: Any, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        load_site(None, {key: value})


def test_load_site__every_table_sampled() -> None:
    sampled = {k.split(".")[0] for k, _, _ in BAD_VALUES} | {"obstacles", "focus_zones", "no_fly_zones"}
    # more_takeoffs: the later [[takeoff]] tables (their bad values: tests/missionplan/planning/test_launch_points.py)
    keys = {f.name for f in dataclasses.fields(SiteConfig) if f.init} - {"base_dir", "source_path", "more_takeoffs"}
    assert sampled >= keys, f"no out-of-range sample for: {sorted(keys - sampled)}"


@pytest.mark.parametrize(
    "text, pattern",
    [
        ("[[obstacles]]\nsource = 'a.obj'\nscale = 0.0\n", r"obstacles.scale = 0.0 is out of range"),
        ("[[obstacles]]\nsource = 'builtin'\n", r"obstacles.source = 'builtin' is not allowed"),
        ("[[obstacles]]\nunits = 'm'\n", r"obstacles\[0\].source: required but missing"),
        ("[[focus_zones]]\nweight = 2\n", r"focus_zones\[0\].min_m, focus_zones\[0\].max_m: required but missing"),
        ("[[focus_zones]]\nmin_m = [0, 0, 0]\nmax_m = [1, 1, 1]\nweight = 0\n",
         r"focus_zones.weight = 0 is out of range; allowed an integer in \[1, 100\]"),
        ("[[focus_zones]]\nmin_m = [0, 0, 2]\nmax_m = [1, 1, 1]\n", r"focus_zones.min_m = .* must be below focus_zones.max_m"),
        ("[[no_fly_zones]]\ntype = 'sphere'\n", r"no_fly_zones\[0\].type must be 'box' or 'prism', got 'sphere'"),
        ("[[no_fly_zones]]\ntype = 'box'\ncenter_m = [0, 0, 0]\nsize_m = [1, 0, 1]\n",
         r"no_fly_zones\[0\].size_m must be > 0 on every axis"),
        ("[[no_fly_zones]]\ntype = 'box'\nsize_m = [1, 1, 1]\n", r"no_fly_zones\[0\].center_m is missing"),
        ("[[no_fly_zones]]\ntype = 'prism'\npolygon_m = [[0, 0], [1, 0], [1, 1]]\nz_min_m = 5.0\nz_max_m = 1.0\n",
         r"no_fly_zones\[0\].z_min_m \(5.0\) must be below z_max_m \(1.0\)"),
        ("[[no_fly_zones]]\ntype = 'prism'\npolygon_m = [[0, 0], [1, 1], [1, 0], [0, 1]]\nz_min_m = 0.0\nz_max_m = 1.0\n",
         r"no_fly_zones\[0\].polygon_m is self-intersecting"),
        ("obstacles = 3\n", r"obstacles: expected an array of tables"),
        ("grid = 3\n", r"grid: expected a table, got 3"),
    ],
)
def test_load_site__bad_array_entry_named(tmp_path: Path, text: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        load_site(_write(tmp_path, text))


def test_load_site__valid_arrays_build_their_objects(tmp_path: Path) -> None:
    text = """
[[obstacles]]
source = "pylon.obj"
units = "CM"
[[focus_zones]]
min_m = [6, -4.6, 0]
max_m = [10, 4.6, 3.95]
[[no_fly_zones]]
type = "Box"
center_m = [12, 14, 10]
size_m = [4, 4, 20]
[[no_fly_zones]]
type = "prism"
polygon_m = [[30, -12], [40, -12], [40, 12], [30, 12]]
z_min_m = 0
z_max_m = 50
"""
    site = load_site(_write(tmp_path, text))
    assert site.obstacles[0].units == "cm"  # choices are case-insensitive
    assert site.focus_zones[0].weight == 2 and site.focus_zones[0].min_m == (6.0, -4.6, 0.0)
    box, prism = site.no_fly_zones
    assert isinstance(box, BoxZone) and box.yaw_deg == 0.0
    assert isinstance(prism, PrismZone) and prism.z_max_m == 50.0
    assert site.base_dir == tmp_path.resolve()


# ---------------------------------------------------------------------------------------------
# keys that are set once, elsewhere


@pytest.mark.parametrize(
    "text, pattern",
    [
        ("[visibility]\npitch_min_deg = -30.0\n", r"visibility.pitch_min_deg: gimbal limits are set once, as camera.pitch_min_deg"),
        ("[visibility]\npitch_max_deg = 20.0\n", r"visibility.pitch_max_deg: gimbal limits are set once, as camera.pitch_max_deg"),
        ("[mission]\nmin_height_m = 3.0\n", r"mission.min_height_m: set it once, as grid.min_height_m"),
        ("[mission]\npitch_min_deg = -90.0\n", r"mission.pitch_min_deg: set it once, as camera.pitch_min_deg"),
        ("[mission]\npitch_max_deg = 20.0\n", r"mission.pitch_max_deg: set it once, as camera.pitch_max_deg"),
    ],
)
def test_load_site__derived_keys_point_to_their_table(tmp_path: Path, text: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        load_site(_write(tmp_path, text))


def test_load_site__derived_keys_refused_as_overrides_too() -> None:
    with pytest.raises(ConfigError, match=r"as camera.pitch_min_deg"):
        load_site(None, ["visibility.pitch_min_deg=-30"])
    with pytest.raises(ConfigError, match=r"as grid.min_height_m"):
        load_site(None, {"mission.min_height_m": 3.0})


def test_load_site__mission_takes_the_grid_and_camera_values() -> None:
    site = load_site(None, ["grid.min_height_m=3.5", "camera.pitch_min_deg=-60", "camera.pitch_max_deg=20"])
    assert site.mission.min_height_m == 3.5
    assert (site.mission.pitch_min_deg, site.mission.pitch_max_deg) == (-60.0, 20.0)
    assert "min_height_m" not in site.to_dict()["mission"]


# ---------------------------------------------------------------------------------------------
# --set overrides


def test_load_site__set_strings_override_the_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "seed = 4\n[grid]\ninterval_m = 2.0\nsafety_distance_m = 1.0\n")
    site = load_site(path, ["grid.interval_m=0.5", "optimizer.method=cover_tour", "mission.battery_reserve=0.3",
                            "takeoff.position_m=[-10, 0, 0]", 'mission.firmware="px4"', "seed = 9"])
    assert site.grid.interval_m == 0.5 and isinstance(site.grid.interval_m, float)
    assert site.grid.safety_distance_m == 1.0  # untouched keys of the file stay
    assert site.optimizer.method == "cover_tour"  # a bare word is a string
    assert site.mission.battery_reserve == 0.3
    assert site.takeoff.position_m == (-10.0, 0.0, 0.0)
    assert site.mission.firmware == "px4"
    assert site.seed == 9


def test_load_site__set_dict_overrides_nested_tables() -> None:
    site = load_site(None, {"optimizer.ga.population": 40, "optimizer.ga.tournament": 4,
                            "model.bridge.deck_width_m": 10.0, "output.formats": ["plan"]})
    assert site.optimizer.ga.population == 40 and site.optimizer.ga.tournament == 4
    assert site.model.bridge.deck_width_m == 10.0
    assert site.output.formats == ("plan",)
    assert site.optimizer.ga.generations == 500  # the rest keeps its defaults


def test_load_site__set_into_an_array_entry(tmp_path: Path) -> None:
    path = _write(tmp_path, "[[obstacles]]\nsource = 'a.obj'\n[[obstacles]]\nsource = 'b.obj'\n")
    site = load_site(path, ["obstacles[1].scale=0.01"])
    assert site.obstacles[0].scale == 1.0 and site.obstacles[1].scale == 0.01
    with pytest.raises(ConfigError, match=r"--set obstacles\[2\].scale: there is no obstacles\[2\]"):
        load_site(path, ["obstacles[2].scale=0.01"])


def test_load_site__set_checked_like_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"grid.interval_m = 0.0 is out of range"):
        load_site(None, ["grid.interval_m=0"])
    with pytest.raises(ConfigError, match=r"unknown key 'grid.intervl_m' \(did you mean 'grid.interval_m'\?\)"):
        load_site(None, ["grid.intervl_m=0.5"])
    with pytest.raises(ConfigError, match=r"optimizer.ga.tournament = 30 is out of range: .*population = 20"):
        load_site(None, ["optimizer.ga.population=20", "optimizer.ga.tournament=30"])


@pytest.mark.parametrize(
    "override, pattern",
    [
        ("grid.interval_m", r"expected table.key=value, e.g. --set grid.interval_m=0.5"),
        ("=1", r"--set: empty key"),
        ("grid.interval_m.x=1", r"--set grid.interval_m.x: 'grid.interval_m' is a value, not a table"),
    ],
)
def test_load_site__malformed_set_refused(override: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        load_site(None, ["grid.interval_m=1.0", override])


def test_apply_overrides__leaves_the_input_alone() -> None:
    data = {"grid": {"interval_m": 2.0}, "obstacles": [{"source": "a.obj"}]}
    out = apply_overrides(data, ["grid.interval_m=0.5", "obstacles[0].scale=2"])
    assert data == {"grid": {"interval_m": 2.0}, "obstacles": [{"source": "a.obj"}]}
    assert out == {"grid": {"interval_m": 0.5}, "obstacles": [{"source": "a.obj", "scale": 2}]}


# ---------------------------------------------------------------------------------------------
# unreadable site files


def test_load_site__not_toml_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, "[grid\ninterval_m = \n")
    with pytest.raises(ConfigError, match=r"site file .*site.toml is not valid TOML"):
        load_site(path)


def test_load_site__not_utf8_refused(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "Br\xfccke"\n'.encode("latin-1"))
    with pytest.raises(ConfigError, match=r"site file .*latin1.toml cannot be read"):
        load_site(path)


def test_load_site__a_byte_order_mark_is_skipped(tmp_path: Path) -> None:
    # Windows editors save UTF-8 with a byte-order mark; tomllib called that "not valid TOML"
    text = 'name = "Brücke"\n[grid]\ninterval_m = 0.8\n'
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    site = load_site(path)
    assert site.name == "Brücke" and site.grid.interval_m == 0.8
    assert site.to_dict() == load_site(_write(tmp_path, text)).to_dict()


def test_load_site__missing_file_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"site file .*nowhere.toml does not exist"):
        load_site(tmp_path / "nowhere.toml")


def test_load_site__folder_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"is a folder; give the path of a .toml file"):
        load_site(tmp_path)


def test_load_site__empty_file_is_the_default(tmp_path: Path) -> None:
    site = load_site(_write(tmp_path, "# nothing set\n"))
    default = load_site(None)
    assert site.to_dict() == default.to_dict()
    assert site.source_path == (tmp_path / "site.toml").resolve()
    assert site.output_dir() == tmp_path.resolve() / "out"


def test_site_config__to_dict_round_trips() -> None:
    site = load_site(EXAMPLES / "beamslab.toml", {"grid.margin_m": 2.0, "mission.hold_s": 3.0})
    data = site.to_dict()
    assert "pitch_min_deg" not in data["visibility"] and "min_height_m" not in data["mission"]
    again = SiteConfig.from_dict(data, base_dir=site.base_dir, source_path=site.source_path)
    assert again.to_dict() == site.to_dict()
    assert again == site


def test_preset__paper_sets_table_1_and_the_table_2_baseline_under_the_file(tmp_path: Path) -> None:
    site = load_site(None, {"preset": "paper"})
    assert site.preset == "paper"
    assert (site.grid.interval_m, site.grid.safety_distance_m) == (1.0, 0.5)
    assert (site.visibility.visible_distance_m, site.visibility.max_incidence_deg) == (10.0, 45.0)
    ga = site.optimizer.ga
    assert site.optimizer.method == "ga"
    assert (ga.ier, ga.ger, ga.tournament, ga.rule_based_share, ga.population, ga.generations) == (
        0.75, 0.1, 25, 0.5, 250, 500)
    assert (site.coverage.target, site.camera.model, site.camera.fov_deg) == (0.95, "cone", 90.0)
    # the file's own values win over the preset, --set over both
    path = _write(tmp_path, 'preset = "paper"\n[visibility]\nvisible_distance_m = 7.0\n')
    assert load_site(path).visibility.visible_distance_m == 7.0
    assert load_site(path, ["visibility.visible_distance_m=8"]).visibility.visible_distance_m == 8.0
    # the resolved settings round-trip (plan.json stores them with the preset's name)
    again = SiteConfig.from_dict(load_site(path).to_dict())
    assert again.visibility.visible_distance_m == 7.0 and again.preset == "paper"
    with pytest.raises(ConfigError, match=r"preset: unknown preset 'papr'; known: paper"):
        load_site(None, {"preset": "papr"})
