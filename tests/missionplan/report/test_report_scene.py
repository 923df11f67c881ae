"""Reading the output folder (docs/outputs.md) and the quantities the pictures show."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from _report_helpers import edit_plan, pose, write_tiny_folder
from missionplan.errors import PlanFileError
from missionplan.report.scene import (
    cumulative_coverage,
    estimated_flight_time,
    history_arrays,
    load_output,
    path_distance_m,
    viewpoint_coverage,
)


def test_load_output__reads_fixture(small_output_src: Path) -> None:
    o = load_output(small_output_src)
    plan = json.loads((small_output_src / "plan.json").read_text())
    assert o.n_faces == plan["faces"]["count"] == len(o.face_weight) == len(o.pose_count)
    assert o.target_faces.dtype == np.int32 and o.target_vertices_m.shape[1] == 3
    assert o.n_poses == len(plan["poses"]) > 0
    assert o.pose_face_indptr[-1] == sum(len(p["faces"]) for p in plan["poses"])
    np.testing.assert_array_equal(o.pose_count, np.bincount(o.pose_face_indices, minlength=o.n_faces))
    assert not o.pose_count.flags.writeable and not o.path_m.flags.writeable
    assert len(o.obstacle_faces) > 0 and (o.face_weight == 2).any()
    assert o.site_name == "synthetic box-girder bridge"
    assert len(o.history()["generation"]) == 500


def test_load_output__missing_plan(tmp_path: Path) -> None:
    with pytest.raises(PlanFileError, match=r"plan\.json does not exist; run `missionplan plan"):
        load_output(tmp_path)


def test_load_output__missing_scene(small_output: Path) -> None:
    (small_output / "scene.npz").unlink()
    with pytest.raises(PlanFileError, match=r"scene\.npz is missing or not a readable \.npz"):
        load_output(small_output)


def test_load_output__wrong_version(small_output: Path) -> None:
    edit_plan(small_output, format_version=1)
    with pytest.raises(PlanFileError, match="format_version 1"):
        load_output(small_output)


def test_load_output__not_a_plan(small_output: Path) -> None:
    (small_output / "plan.json").write_text("{not json")
    with pytest.raises(PlanFileError, match="is not a readable plan.json"):
        load_output(small_output)


def test_load_output__face_count_mismatch(small_output: Path) -> None:
    plan = json.loads((small_output / "plan.json").read_text())
    plan["faces"]["view_count"] = plan["faces"]["view_count"][:-1]
    edit_plan(small_output, faces=plan["faces"])
    with pytest.raises(PlanFileError, match="faces.view_count has .* different runs"):
        load_output(small_output)


def test_load_output__pose_face_out_of_range(tmp_path: Path) -> None:
    write_tiny_folder(tmp_path, [pose(0, [0, 7])])
    with pytest.raises(PlanFileError, match="outside the mesh"):
        load_output(tmp_path)


def test_load_output__pose_count_derived_when_absent(tmp_path: Path) -> None:
    write_tiny_folder(tmp_path, [pose(0, [0, 1]), pose(1, [1])])
    plan = json.loads((tmp_path / "plan.json").read_text())
    del plan["faces"]["pose_count"]
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    np.testing.assert_array_equal(load_output(tmp_path).pose_count, [1, 2, 0, 0])


def test_path_distance__hand_example() -> None:
    d = path_distance_m(np.array([[0, 0, 0], [3, 4, 0], [3, 4, 2]], dtype=float))
    np.testing.assert_allclose(d, [0, 5, 7])
    assert path_distance_m(np.zeros((0, 3))).shape == (0,)


def test_cumulative_coverage__hand_example(tmp_path: Path) -> None:
    # faces 0..3 of 0.5 m2 each (2 m2 total); face 1 has weight 2 (needs two DISTINCT points)
    poses = [pose(0, [0, 1]), pose(0, [1]), pose(2, [1, 2]), pose(3, [3])]
    o = load_output(write_tiny_folder(tmp_path, poses, weight=[1, 2, 1, 1]))
    d, c = cumulative_coverage(o)
    np.testing.assert_allclose(d, [0, 0, 0, 2, 3])  # path points 0,0,2,3 at 0, 0, 2, 3 m
    # after pose 0: face 0; pose 1 is the same point again (face 1 still once);
    # pose 2: faces 1 (second point) and 2; pose 3: face 3
    np.testing.assert_allclose(c, [0, 0.25, 0.25, 0.75, 1.0])


def test_cumulative_coverage__fixture_matches_achieved_by_poses(small_output_src: Path) -> None:
    o = load_output(small_output_src)
    d, c = cumulative_coverage(o)
    assert np.all(np.diff(c) >= 0) and np.all(np.diff(d) >= 0)
    # the fixture computes achieved_by_poses independently (set of distinct (point, face) pairs)
    assert c[-1] == pytest.approx(o.plan["coverage"]["achieved_by_poses"], abs=1e-6)  # areas rounded in plan.json


def test_viewpoint_coverage__hand_example(tmp_path: Path) -> None:
    poses = [pose(0, [0, 1]), pose(0, [1]), pose(2, [1, 2]), pose(3, [3])]
    o = load_output(write_tiny_folder(tmp_path, poses))
    vps, own, excl = viewpoint_coverage(o)
    np.testing.assert_array_equal(vps, [0, 2, 3])
    np.testing.assert_allclose(own, [0.5, 0.5, 0.25])  # point 0 sees faces 0, 1 (face 1 counted once)
    np.testing.assert_allclose(excl, [0.25, 0.25, 0.25])  # face 1 is shared by points 0 and 2


def test_viewpoint_coverage__no_poses(tmp_path: Path) -> None:
    vps, own, excl = viewpoint_coverage(load_output(write_tiny_folder(tmp_path, [])))
    assert vps.shape == own.shape == excl.shape == (0,)


def test_flight_time__from_summary() -> None:
    ft = estimated_flight_time({"summary": {"estimated_flight_time_s": 321.0}})
    assert ft.seconds == 321.0 and "summary" in ft.source


def test_flight_time__computed_with_hover_and_hold() -> None:
    plan = {"settings": {"mission": {"cruise_speed_m_s": 3.0, "hover_speed_m_s": 2.0, "hold_s": 4.0}},
            "lengths_m": {"inspection": 100.0, "total": 130.0}, "poses": [{}] * 5}
    ft = estimated_flight_time(plan)
    assert ft.seconds == pytest.approx(100 / 2 + 30 / 3 + 5 * 4)
    assert ft.source.startswith("computed") and "hold_s" in ft.source


def test_flight_time__computed_total_over_cruise_with_settle() -> None:
    plan = {"settings": {"mission": {"cruise_speed_m_s": 4.0, "settle_s": 1.5}},
            "lengths_m": {"total": 80.0}, "poses": [{}] * 2}
    ft = estimated_flight_time(plan)
    assert ft.seconds == pytest.approx(80 / 4 + 2 * 3.0)
    assert "settle_s" in ft.source


def test_flight_time__unknown_without_speed() -> None:
    ft = estimated_flight_time({"lengths_m": {"total": 10.0}})
    assert ft.seconds is None and "unknown" in ft.source


def test_history_arrays__none_and_missing_columns() -> None:
    h = history_arrays({"best_length_m": [3.0, None]})
    np.testing.assert_array_equal(h["generation"], [0, 1])
    assert math.isnan(h["best_length_m"][1]) and np.isnan(h["best_coverage"]).all()


def test_history_arrays__different_lengths() -> None:
    with pytest.raises(PlanFileError, match="different lengths"):
        history_arrays({"generation": [0, 1], "best_length_m": [1.0]})
