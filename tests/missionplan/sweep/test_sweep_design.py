"""Sweep designs: Table 2, sweep TOML files, validation of levels, seeds."""

from __future__ import annotations


import pytest

from paths import EXAMPLES

from missionplan.errors import ConfigError
from missionplan.site import load_site
from missionplan.sweep.design import (
    TABLE2,
    SweepDesign,
    load_design,
    parameter,
    repetition_seeds,
    resolve_settings,
)

EXAMPLE = EXAMPLES / "sweeps" / "ga_rates.toml"


@pytest.fixture(scope="module")
def paper_site():
    return load_site(None, {"preset": "paper"})


def test_table2__baseline_once_and_one_level_at_a_time(paper_site) -> None:
    settings = resolve_settings(TABLE2, paper_site)
    labels = [s.label for s in settings]
    # 1 baseline + IER 2 + GER 3 + tournament 2 + rule share 2 + population 2 + coverage 2 + FOV 2
    assert len(settings) == 16
    assert labels[0] == "baseline" and labels.count("baseline") == 1
    assert "ier=0.5" in labels and "ger=0.05" in labels and "fov=120" in labels and "coverage=0.99" in labels
    base = settings[0]
    assert base.values == {"ier": 0.75, "ger": 0.1, "tournament": 25, "rule_based_share": 0.5, "population": 250,
                           "coverage": 0.95, "fov": 90.0}
    assert base.ga.generations == 500            # from the paper preset
    for s in settings[1:]:
        assert len(s.varied) == 1
        (name,) = s.varied
        assert all(s.values[k] == base.values[k] for k in base.values if k != name)


def test_table2__generations_override_and_seeds(paper_site) -> None:
    d = TABLE2.with_overrides(seeds=2, generations=50)
    assert d.seeds == 2
    assert all(s.ga.generations == 50 for s in resolve_settings(d, paper_site))
    assert repetition_seeds(7, 3) == [7, 8, 9]


def test_site_values_win_over_the_preset(tiny_site) -> None:
    site = load_site(tiny_site, {"preset": "paper"})      # the tiny site file sets coverage.target = 0.5
    base = resolve_settings(TABLE2, site)[0]
    assert base.values["coverage"] == 0.5
    assert [s.label for s in resolve_settings(TABLE2, site)].count("coverage=0.95") == 1


def test_grid_example_file__product_of_levels(paper_site) -> None:
    d = load_design(str(EXAMPLE))
    assert d.kind == "grid" and d.name == "ga-rates"
    settings = resolve_settings(d, paper_site)
    assert len(settings) == 12
    assert settings[0].label == "ier=0.5 ger=0.05"
    assert {(s.values["ier"], s.values["ger"]) for s in settings} == {
        (i, g) for i in (0.5, 0.75, 1.0) for g in (0.05, 0.1, 0.2, 0.5)}


def test_design__dotted_keys_and_unquoted_tables(tmp_path, paper_site) -> None:
    p = tmp_path / "d.toml"
    p.write_text('[parameters]\noptimizer.ga.ier = [0.5]\n"camera.fov_deg" = [60]\n')
    d = load_design(str(p))
    assert d.parameter_names == ("ier", "fov")
    assert [s.label for s in resolve_settings(d, paper_site)] == ["baseline", "ier=0.5", "fov=60"]


def test_design__level_out_of_range__the_ga_config_message(tmp_path, paper_site) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("[parameters]\nier = [0.5, 1.5]\n")
    with pytest.raises(ConfigError, match=r"optimizer\.ga\.ier = 1\.5 is out of range: expected a number in \[0, 1\]"):
        resolve_settings(load_design(str(p)), paper_site)
    p.write_text("[parameters]\ntournament = [300]\n")
    with pytest.raises(ConfigError, match=r"optimizer\.ga\.tournament = 300 is out of range"):
        resolve_settings(load_design(str(p)), paper_site)
    p.write_text("[parameters]\ncoverage = [1.2]\n")
    with pytest.raises(ConfigError, match=r"coverage\.target: 1\.2 must be in \(0, 1\]"):
        resolve_settings(load_design(str(p)), paper_site)


def test_design__geometry_and_unknown_parameters_refused() -> None:
    with pytest.raises(ConfigError, match="changes the coverage problem itself"):
        parameter("grid.interval_m")
    with pytest.raises(ConfigError, match="changes the coverage problem itself"):
        parameter("visibility.visible_distance_m")
    with pytest.raises(ConfigError, match=r"unknown sweep parameter 'iers' \(did you mean 'ier'\?\)"):
        parameter("iers")


def test_design__unknown_name_and_bad_files(tmp_path) -> None:
    with pytest.raises(ConfigError, match=r"--design 'table3': unknown design; give one of table2"):
        load_design("table3")
    with pytest.raises(ConfigError, match="no such sweep file"):
        load_design(str(tmp_path / "missing.toml"))
    p = tmp_path / "x.toml"
    p.write_text("kind = 'grid'\n")
    with pytest.raises(ConfigError, match=r"needs a \[parameters\] table"):
        load_design(str(p))
    p.write_text("kind = 'zigzag'\n[parameters]\nier = [0.5]\n")
    with pytest.raises(ConfigError, match="kind = 'zigzag'"):
        load_design(str(p))
    p.write_text("seed = 3\n[parameters]\nier = [0.5]\n")
    with pytest.raises(ConfigError, match="unknown key"):
        load_design(str(p))


def test_design__generations_override_conflicts_with_a_generations_level() -> None:
    d = SweepDesign(name="g", kind="one_at_a_time", parameters=(("generations", (100, 200)),))
    with pytest.raises(ConfigError, match="varies generations itself"):
        d.with_overrides(generations=50)


def test_fov_levels_with_narrow_gimbal_limits_refused() -> None:
    site = load_site(None, {"preset": "paper", "camera.pitch_max_deg": 20.0})
    with pytest.raises(ConfigError, match="field of view changes which faces the visibility stage counts"):
        resolve_settings(TABLE2, site)
