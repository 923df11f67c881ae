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


def test_count_runs__table2_counts_what_resolve_builds(paper_site) -> None:
    from missionplan.sweep.design import count_runs

    assert count_runs(TABLE2, paper_site) == (16, 160) == (len(resolve_settings(TABLE2, paper_site)), 16 * 10)
    d = load_design(str(EXAMPLE))
    assert count_runs(d, paper_site) == (12, 120)
    grid = SweepDesign(name="g", kind="grid", parameters=(("ier", (0.5, 0.5, 1.0)), ("ger", (0.1, 0.2))), seeds=3)
    assert count_runs(grid, paper_site) == (4, 12) == (len(resolve_settings(grid, paper_site)), 12)


def test_design__a_million_settings_refused_before_any_is_built(paper_site, monkeypatch) -> None:
    import time

    import missionplan.sweep.design as design_mod

    def no_build(*a, **k):  # the refusal must come before the first setting is built
        raise AssertionError("a setting was built")

    levels = tuple(round(0.1 * k, 1) for k in range(1, 11))
    d = SweepDesign(name="huge", kind="grid", seeds=1, parameters=(
        ("ier", levels), ("ger", levels), ("rule_based_share", levels), ("coverage", tuple(0.5 + v / 2 for v in levels)),
        ("tournament", tuple(range(2, 12))), ("population", tuple(range(50, 550, 50)))))
    monkeypatch.setattr(design_mod, "Setting", no_build)
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=r"'huge' has 1,000,000 settings \(10 ier x 10 ger .* levels\) x 1 seeds = "
                                          r"1,000,000 runs, above max_runs = 10,000: about [\d,]+ CPU-hours"):
        resolve_settings(d, paper_site)
    assert time.monotonic() - t0 < 5


def test_design__a_million_seeds_refused_with_the_count_and_cpu_time(paper_site) -> None:
    from missionplan.sweep.design import estimated_cpu_s

    d = TABLE2.with_overrides(seeds=1_000_000)
    with pytest.raises(ConfigError, match=r"16 settings \(the baseline \+ 2 ier \+ 3 ger .*\) x 1,000,000 seeds = "
                                          r"16,000,000 runs, above max_runs = 10,000: about [\d,]+ CPU-hours .*"
                                          r"set max_runs = 16000000"):
        resolve_settings(d, paper_site)
    # the estimate: 8.7 s of fixed cost per run plus 5e-5 s per individual and generation (the paper's 250 x 500)
    per_run = estimated_cpu_s(TABLE2, paper_site) / 160
    assert 12 < per_run < 18


def test_design__max_runs_key_raises_the_limit_and_is_checked(tmp_path, paper_site) -> None:
    p = tmp_path / "d.toml"
    p.write_text("kind = 'grid'\nseeds = 2\nmax_runs = 11\n[parameters]\nier = [0.5, 0.75, 1.0]\nger = [0.1, 0.2]\n")
    with pytest.raises(ConfigError, match=r"= 12 runs, above max_runs = 11"):
        resolve_settings(load_design(str(p)), paper_site)
    assert len(resolve_settings(load_design(str(p)).with_overrides(max_runs=12), paper_site)) == 6
    assert load_design(str(p)).to_dict()["max_runs"] == 11
    for bad in ("0", "1.5", "true", "1000000000"):
        p.write_text(f"max_runs = {bad}\n[parameters]\nier = [0.5]\n")
        with pytest.raises(ConfigError, match=r"max_runs = .*expected an integer in \[1, 100000000\]"):
            load_design(str(p))


def test_design__a_byte_order_mark_is_skipped(tmp_path, paper_site) -> None:
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + b'kind = "grid"\n[parameters]\nier = [0.5, 1.0]\n')
    d = load_design(str(p))
    assert d.kind == "grid" and [s.label for s in resolve_settings(d, paper_site)] == ["ier=0.5", "ier=1"]
