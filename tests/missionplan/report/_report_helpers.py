"""Helpers of the report tests (imported by name: this folder is on sys.path under pytest)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def edit_plan(out_dir: Path, **changes: Any) -> dict[str, Any]:
    """Rewrite keys of ``out_dir/plan.json``; returns the new plan."""
    plan = json.loads((out_dir / "plan.json").read_text())
    plan.update(changes)
    (out_dir / "plan.json").write_text(json.dumps(plan, allow_nan=False))
    return plan


def write_tiny_folder(out_dir: Path, poses: list[dict[str, Any]], *, weight: list[int] | None = None,
                      path: list[list[float]] | None = None, area_m2: list[float] | None = None) -> Path:
    """A hand-made 4-face folder (two unit squares side by side, 0.5 m2 per face)."""
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], dtype=np.float64)
    f = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]], dtype=np.int32)
    w = np.asarray(weight or [1, 1, 1, 1], dtype=np.int32)
    path = path or [[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [2.0, 0.0, 2.0], [2.0, 1.0, 2.0]]
    area = area_m2 or [0.5, 0.5, 0.5, 0.5]
    pose_count = np.zeros(4, dtype=int)
    for p in poses:
        for j in p["faces"]:
            if 0 <= j < 4:
                pose_count[j] += 1
    plan = {
        "format": "missionplan.plan", "format_version": 2, "site_name": "tiny", "seed": 1, "method": "ga",
        "interrupted": False, "settings": {}, "no_fly_zones": [],
        "anchor": {"lat_deg": 40.0718, "lon_deg": -88.2244, "alt_amsl_m": 230.0, "heading_deg": 90.0},
        "takeoff": {"local_m": [0.0, -1.0, 0.0], "lat_deg": 40.0718, "lon_deg": -88.2244, "alt_amsl_m": 230.0},
        "path": {"nodes": list(range(len(path))), "local_m": path},
        "sorties": [{"index": 1, "of": 1, "path_start": 0, "path_end": len(path) - 1,
                     "outbound_local_m": [[0.0, -1.0, 0.0], path[0]], "return_local_m": [path[-1], [0.0, -1.0, 0.0]]}],
        "poses": poses,
        "lengths_m": {"inspection": 3.0, "outbound": 3.0, "return": 3.0, "total": 9.0},
        "coverage": {"target": 0.5, "target_mode": "absolute", "target_absolute": 0.5, "achieved": 1.0,
                     "achieved_by_poses": 1.0, "achievable": 1.0},
        "faces": {"count": 4, "area_m2": area, "weight": w.tolist(), "view_count": [1, 1, 1, 1],
                  "pose_count": pose_count.tolist(), "never_visible": []},
        "history": {"generation": [0, 1], "best_length_m": [5.0, 3.0], "best_coverage": [0.4, 1.0],
                    "best_fitness": [-2.5e6, -3.0]},
        "summary": {"n_viewpoints": len({p["path_index"] for p in poses}), "n_poses": len(poses)},
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    np.savez(out_dir / "scene.npz", target_vertices_m=v, target_faces=f,
             obstacle_vertices_m=np.zeros((0, 3)), obstacle_faces=np.zeros((0, 3), dtype=np.int32),
             face_weight=w)
    from missionplan.planning.result import Scene

    plan["scene_sha256"] = Scene.read(out_dir / "scene.npz").digest()      # readers refuse a plan without it
    (out_dir / "plan.json").write_text(json.dumps(plan))
    return out_dir


def pose(path_index: int, faces: list[int], direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
         ) -> dict[str, Any]:
    return {"path_index": path_index, "node": path_index, "local_m": [0.0, 0.0, 2.0], "direction": list(direction),
            "pitch_deg": -90.0, "yaw_local_deg": 0.0, "yaw_north_deg": 90.0, "faces": faces}
