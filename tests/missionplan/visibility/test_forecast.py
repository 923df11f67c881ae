"""The visibility matrix forecast before the grid is built: against the real matrix, the bound, the refusal."""

from __future__ import annotations

import numpy as np
import pytest

from missionplan.errors import ConfigError
from missionplan.space.grid import GridConfig, build_viewpoint_space, sample_free_points
from missionplan.structure.structure import Structure
from missionplan.visibility.forecast import (forecast_sight_lines, refuse_unaffordable_visibility,
                                             sight_lines_upper_bound)
from missionplan.visibility.matrix import VisibilityConfig, compute_visibility

TAKEOFF = np.array([-9.0, 0.0, 0.0])
GRID = GridConfig(interval_m=0.4, safety_distance_m=0.5, min_height_m=1.0)
VIS = VisibilityConfig(visible_distance_m=3.0, backend="exact")


@pytest.fixture(scope="module")
def built(box_bridge: Structure):
    space = build_viewpoint_space(box_bridge, GRID, [], TAKEOFF, VIS.visible_distance_m)
    return space, compute_visibility(box_bridge, space, VIS)


def test_forecast_sight_lines__within_a_few_percent_of_the_matrix(box_bridge: Structure, built) -> None:
    space, vis = built
    smp = sample_free_points(box_bridge, GRID, [], VIS.visible_distance_m)
    assert smp.lattice.n_alloc > 8 * smp.n_sampled         # a real sample, not the whole lattice
    lines = forecast_sight_lines(box_bridge, smp.points_m, smp.n_free_estimate, VIS)
    actual = vis.faces.shape[0]
    assert actual > 100_000
    assert abs(lines / actual - 1.0) < 0.1, (lines, actual)
    assert abs(smp.n_free_estimate / space.stats.n_free_before_reachability - 1.0) < 0.05


def test_sight_lines_upper_bound__is_above_the_matrix(box_bridge: Structure, built) -> None:
    space, vis = built
    n_alloc = space.stats.n_grid - space.stats.rejected_below_min_height
    bound = sight_lines_upper_bound(len(box_bridge.face_centroid_m), n_alloc, GRID.interval_m, VIS.visible_distance_m)
    assert bound >= vis.faces.shape[0]
    assert sight_lines_upper_bound(10, 3, 0.1, 5.0) == 30.0        # never more than every point for every face


def _args(box_bridge: Structure, n: int = 1_000_000):
    lo, hi = box_bridge.target.bounds
    return dict(n_lattice_points=n, interval_m=0.1, box_m=(lo - 3.0, hi + 3.0))


def test_refuse_unaffordable_visibility__refuses_with_the_stage_budget_as_a_forecast(box_bridge: Structure) -> None:
    smp = sample_free_points(box_bridge, GridConfig(interval_m=0.1), [], VIS.visible_distance_m)
    cfg = VisibilityConfig(visible_distance_m=3.0, backend="exact", memory_budget_mb=100.0)
    with pytest.raises(ConfigError, match=r"the visibility stage would need about [\d,]+ MiB \(a forecast of [\d,]+ "
                                          r"visible sight lines .*visibility\.memory_budget_mb allows 100 MiB\..* "
                                          r"\(forecast at grid\.interval_m = 0\.1 m from [\d,]+ sampled grid points"):
        refuse_unaffordable_visibility(box_bridge, cfg, sample=lambda: (smp.points_m, smp.n_free_estimate,
                                                                         smp.n_sampled),
                                       **_args(box_bridge, smp.lattice.n_alloc))


def test_refuse_unaffordable_visibility__no_sample_when_the_bound_fits(box_bridge: Structure) -> None:
    def sample():
        raise AssertionError("sampled although the upper bound fits")

    refuse_unaffordable_visibility(box_bridge, VIS, sample=sample, **_args(box_bridge, 5_000))
    # a budget the forecast fits in: sampled, not refused
    smp = sample_free_points(box_bridge, GRID, [], VIS.visible_distance_m)
    cfg = VisibilityConfig(visible_distance_m=3.0, backend="exact", memory_budget_mb=2000.0)
    called = []

    def sample2():
        called.append(1)
        return smp.points_m, smp.n_free_estimate, smp.n_sampled

    refuse_unaffordable_visibility(box_bridge, cfg, sample=sample2, n_lattice_points=50_000_000, interval_m=0.4,
                                   box_m=tuple(box_bridge.target.bounds))
    assert called
