"""Build a realistic synthetic planner output folder (plan.json + scene.npz, docs/outputs.md).

The scene is a box-girder bridge made of trimesh boxes (top slab, box girder,
pier columns with caps, abutments) subdivided to small faces, a ground
rectangle and a tree as obstacles, a focused zone (weight 2) around the first
pier, a yawed no-fly box and a non-convex no-fly prism. The path is a
lawn-mower on a 1 m grid around the bridge; visibility follows the design's
three conditions (range, incidence, first ray hit); the poses come from a
greedy set cover along the path; the GA history has 500 generations.

Used by the report tests and benchmarks/bench_report.py; it runs no planner.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import cKDTree

__all__ = ["build_bridge", "build_output_folder"]

CLEARANCE_M = 4.0
DECK_WIDTH_M = 10.0
VISIBLE_DISTANCE_M = 8.0
MAX_INCIDENCE_DEG = 45.0
FOV_DEG = 90.0


def _box(center: tuple[float, float, float], extents: tuple[float, float, float], cell_m: float,
         drop: tuple[str, ...] = ()) -> trimesh.Trimesh:
    """Axis-aligned box whose sides are grids of right triangles of legs <= ``cell_m``.

    ``drop`` names sides ("+z", "-x"...) that are left out (hidden contacts).
    """
    ctr = np.asarray(center, dtype=np.float64)
    ext = np.asarray(extents, dtype=np.float64)
    verts, faces = [], []
    n_v = 0
    for axis, (u, v) in enumerate(((1, 2), (2, 0), (0, 1))):
        for sign in (1.0, -1.0):
            if f"{'+' if sign > 0 else '-'}{'xyz'[axis]}" in drop:
                continue
            uu, vv = (u, v) if sign > 0 else (v, u)  # uu x vv = sign * e_axis
            nu = max(1, math.ceil(ext[uu] / cell_m))
            nv = max(1, math.ceil(ext[vv] / cell_m))
            gu, gv = np.meshgrid(np.linspace(-0.5, 0.5, nu + 1), np.linspace(-0.5, 0.5, nv + 1),
                                 indexing="ij")
            p = np.zeros((gu.size, 3))
            p[:, axis] = 0.5 * sign
            p[:, uu] = gu.ravel()
            p[:, vv] = gv.ravel()
            idx = np.arange(gu.size).reshape(nu + 1, nv + 1) + n_v
            a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
            c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
            faces.append(np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]))
            verts.append(ctr + p * ext)
            n_v += len(p)
    return trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)


def build_bridge(length_m: float = 30.0, n_spans: int = 3, cell_m: float = 0.55,
                 deck_width_m: float = DECK_WIDTH_M) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Box-girder bridge target mesh and its focused-zone weights.

    Returns
    -------
    mesh : trimesh.Trimesh
        Box sides gridded into right triangles with legs <= ``cell_m`` (0.55 m: ~0.15 m2
        faces); x is the main axis, z up, ground at z = 0. Hidden contact sides are left out.
    face_weight : (f,) int32
        2 on the first pier and the girder soffit around it, else 1.
    """
    h = CLEARANCE_M
    w = deck_width_m
    cm = cell_m
    parts = [
        _box((length_m / 2, 0, h + 1.6 + 0.15), (length_m, w, 0.3), cm, drop=("-x", "+x")),  # slab
        _box((length_m / 2, 0, h + 0.8), (length_m, 0.6 * w, 1.6), cm, drop=("+z", "-x", "+x")),  # girder
    ]
    for k in range(1, n_spans):
        x = length_m * k / n_spans
        parts.append(_box((x, 0, h - 0.4), (1.4, 0.7 * w, 0.8), cm, drop=("+z",)))  # pier cap
        for y in (-0.25 * w, 0.25 * w):
            parts.append(_box((x, y, (h - 0.8) / 2), (1.0, 1.0, h - 0.8), cm, drop=("+z", "-z")))
    for x0 in (-1.0, length_m + 1.0):
        parts.append(_box((x0, 0, (h + 1.9) / 2), (2.0, w + 1.0, h + 1.9), cm, drop=("-z",)))
    mesh = trimesh.util.concatenate(parts)
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)
    c = mesh.triangles_center
    x1 = length_m / n_spans
    focus = (np.abs(c[:, 0] - x1) < 3.0) & (c[:, 2] < h + 1.7)
    weight = np.where(focus, 2, 1).astype(np.int32)
    return mesh, weight


def _obstacles(length_m: float, deck_width_m: float) -> trimesh.Trimesh:
    e = deck_width_m / 2 + 17.0
    ground_v = np.array([[-15.0, -e, 0.0], [length_m + 15.0, -e, 0.0],
                         [length_m + 15.0, e, 0.0], [-15.0, e, 0.0]])
    ground = trimesh.Trimesh(ground_v, np.array([[0, 1, 2], [0, 2, 3]]), process=False)
    tree = _box((length_m * 0.3, deck_width_m / 2 + 8.0, 3.0), (2.0, 2.0, 6.0), 2.0, drop=("-z",))
    return trimesh.util.concatenate([ground, tree])


def _lawnmower(length_m: float, deck_width_m: float) -> np.ndarray:
    """Serpentine rows around the bridge, densified to 1 m grid steps (26-neighbour moves)."""
    h = CLEARANCE_M
    side = deck_width_m / 2 + 3.0
    low = deck_width_m / 2 + 1.0
    rows = [(-low, 2.0), (-side, 5.0), (-side, h + 4.5), (-3.0, h + 5.0), (3.0, h + 5.0),
            (side, h + 4.5), (side, 5.0), (low, 2.0)]
    x_lo, x_hi = -6.0, length_m + 6.0
    corners = []
    for r, (y, z) in enumerate(rows):
        xs = (x_lo, x_hi) if r % 2 == 0 else (x_hi, x_lo)
        corners += [(xs[0], y, z), (xs[1], y, z)]
    # the last two rows run under the deck between the pier columns; the abutments close
    # the ends, so they are entered from the side.
    a = 0.25 * deck_width_m - 1.5  # inside the pier columns
    under = np.linspace(a, -a, max(2, math.ceil(2 * a / 3) + 1))
    corners += [(x_lo, low, 2.0), (1.0, low, 2.0)]
    for r, y in enumerate(under):
        xs = (1.0, length_m - 1.0) if r % 2 == 0 else (length_m - 1.0, 1.0)
        corners += [(xs[0], y, 2.0), (xs[1], y, 2.0)]
    corners = np.round(np.asarray(corners))
    pts = [corners[0]]
    for a, b in zip(corners[:-1], corners[1:]):
        n = int(np.max(np.abs(b - a)))
        for t in range(1, n + 1):
            pts.append(np.round(a + (b - a) * t / n))
    pts = np.asarray(pts)
    keep = np.concatenate([[True], np.any(np.diff(pts, axis=0) != 0, axis=1)])
    return pts[keep]


def _visible(mesh: trimesh.Trimesh, points: np.ndarray) -> list[np.ndarray]:
    """Faces visible from each point: range, incidence <= 45 deg, first ray hit (embree if present)."""
    c = mesh.triangles_center
    n = mesh.face_normals
    tree = cKDTree(c)
    cos_max = math.cos(math.radians(MAX_INCIDENCE_DEG))
    cand: list[np.ndarray] = []
    for p, near in zip(points, tree.query_ball_point(points, VISIBLE_DISTANCE_M)):
        near = np.asarray(near, dtype=np.int64)
        d = p - c[near]
        dist = np.linalg.norm(d, axis=1)
        ok = np.einsum("ij,ij->i", d, n[near]) >= cos_max * dist
        cand.append(near[ok])
    counts = np.array([len(a) for a in cand])
    if counts.sum() == 0:
        return cand
    origins = np.repeat(points, counts, axis=0)
    faces = np.concatenate(cand)
    dirs = c[faces] - origins
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    hit = mesh.ray.intersects_first(origins, dirs)
    vis = hit == faces
    out = []
    start = 0
    for k in counts:
        out.append(faces[start:start + k][vis[start:start + k]])
        start += k
    return out


def _poses(mesh: trimesh.Trimesh, points: np.ndarray, vis: list[np.ndarray], every: int
           ) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """Greedy poses along the path: at every ``every``-th point, directions that see the most unseen area."""
    c = mesh.triangles_center
    area = mesh.area_faces
    unseen = np.ones(len(area), dtype=bool)
    cos_half = math.cos(math.radians(FOV_DEG / 2))
    poses = []
    for i in range(0, len(points), every):
        faces = vis[i]
        if len(faces) == 0:
            continue
        to = c[faces] - points[i]
        to /= np.linalg.norm(to, axis=1)[:, None]
        cand = to[:: max(1, len(faces) // 48)]
        for _ in range(3):
            inside = cand @ to.T >= cos_half  # (cand, faces)
            gain = inside @ (area[faces] * unseen[faces])
            best = int(np.argmax(gain))
            if gain[best] < 0.5:
                break
            seen = faces[inside[best]]
            unseen[seen] = False
            poses.append((i, cand[best].copy(), np.sort(seen)))
    return poses


def _wgs84(local: np.ndarray, anchor: dict[str, float]) -> list[list[float]]:
    """Flat-earth stand-in for geo (fine at bridge scale; the report reads only local_m)."""
    local = np.asarray(local, dtype=np.float64).reshape(-1, 3)
    h = math.radians(anchor["heading_deg"])
    east = local[:, 0] * math.sin(h) - local[:, 1] * math.cos(h)
    north = local[:, 0] * math.cos(h) + local[:, 1] * math.sin(h)
    lat = anchor["lat_deg"] + north / 111_320.0
    lon = anchor["lon_deg"] + east / (111_320.0 * math.cos(math.radians(anchor["lat_deg"])))
    alt = anchor["alt_amsl_m"] + local[:, 2]
    return np.stack([lat, lon, alt], axis=1).round(8).tolist()


def _eq2(face_sets_by_point: list[tuple[int, np.ndarray]], weight: np.ndarray, area: np.ndarray) -> float:
    """Eq. 2: area share of faces seen from >= weight distinct points."""
    pairs = {(int(i), int(j)) for i, js in face_sets_by_point for j in js}
    cnt = np.zeros(len(weight), dtype=np.int64)
    for _, j in pairs:
        cnt[j] += 1
    return float(area[cnt >= weight].sum() / area.sum())


def _history(n_gen: int, final_length_m: float, target: float, achieved: float,
             rng: np.random.Generator) -> dict[str, list[float]]:
    alpha = 1.0e6
    gen = np.arange(n_gen)
    reach = 45
    cov = np.where(gen < reach, target * (0.7 + 0.3 * gen / reach), 0.0)
    cov = np.maximum.accumulate(np.minimum(cov + rng.uniform(0, 0.01, n_gen), target - 1e-3))
    cov[gen >= reach] = np.maximum.accumulate(
        np.clip(achieved - 0.01 * np.exp(-(gen[gen >= reach] - reach) / 40.0), target, achieved))
    length = final_length_m * (1.0 + 0.6 * np.exp(-(gen - reach) / 80.0))
    length = length * (1 + rng.normal(0, 0.01, n_gen))
    length[gen < reach] = final_length_m * 1.9 * (1 + rng.normal(0, 0.03, reach))
    length[gen >= reach] = np.minimum.accumulate(length[gen >= reach])
    length[-30:] = final_length_m
    length[gen >= reach] = np.maximum(length[gen >= reach], final_length_m)
    fit = np.where(cov < target, -alpha / cov, -length)
    return {"generation": gen.tolist(), "best_length_m": length.round(3).tolist(),
            "best_coverage": cov.round(5).tolist(), "best_fitness": fit.round(3).tolist()}


def build_output_folder(out_dir: Path, *, length_m: float = 30.0, n_spans: int = 3,
                        cell_m: float = 0.55, deck_width_m: float = DECK_WIDTH_M, pose_every: int = 3, n_generations: int = 500,
                        seed: int = 0, with_flight_time: bool = True,
                        site_name: str = "synthetic box-girder bridge") -> Path:
    """Write ``plan.json`` and ``scene.npz`` for a synthetic box-girder bridge into ``out_dir``.

    ``cell_m`` 0.55 gives faces of about 0.15 m2 (the design's size): 30 m / 3 spans gives
    ~9.5k faces, ``cell_m`` 0.8 ~4.7k; 130 m / 5 spans, 24 m wide, ``cell_m`` 0.45 (0.1 m2) ~90k.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    mesh, weight = build_bridge(length_m, n_spans, cell_m, deck_width_m)
    obstacles = _obstacles(length_m, deck_width_m)
    area = mesh.area_faces
    f = len(mesh.faces)

    path = _lawnmower(length_m, deck_width_m)
    vis = _visible(mesh, path)
    view_count = np.zeros(f, dtype=np.int64)
    for js in vis:
        view_count[js] += 1
    poses = _poses(mesh, path, vis, pose_every)
    pose_count = np.zeros(f, dtype=np.int64)
    for _, _, js in poses:
        pose_count[js] += 1

    c = mesh.triangles_center
    never = np.flatnonzero((view_count == 0) & (c[:, 2] < 1.0))
    total_area = float(area.sum())
    achieved = _eq2(list(enumerate(vis)), weight, area)
    achieved_poses = _eq2([(i, js) for i, _, js in poses], weight, area)
    achievable = 1.0 - float(area[never].sum()) / total_area
    target = math.floor(achieved * 100) / 100.0

    x0, y0 = length_m * 0.5, deck_width_m / 2 + 10.0  # L-shaped no-fly prism corner
    anchor = {"lat_deg": 47.3769, "lon_deg": 8.5417, "alt_amsl_m": 408.0, "heading_deg": 90.0}
    takeoff = np.array([-8.0, -12.0, 0.0])
    climb = takeoff + [0.0, 0.0, 2.0]
    outbound = np.array([takeoff, climb, path[0]])
    ret = np.array([path[-1], [path[-1][0], -deck_width_m / 2 - 1.0, 2.0], [takeoff[0], takeoff[1], 2.0], takeoff])
    steps = lambda p: float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())  # noqa: E731
    lengths = {"inspection": steps(path), "outbound": steps(outbound), "return": steps(ret)}
    lengths["total"] = lengths["inspection"] + lengths["outbound"] + lengths["return"]

    speed, hold = 3.0, 2.0
    pose_rows: list[dict[str, Any]] = []
    for i, d, js in poses:
        d = d / np.linalg.norm(d)
        yaw_local = math.degrees(math.atan2(d[1], d[0]))
        pose_rows.append({
            "path_index": int(i), "node": int(1000 + i), "local_m": path[i].tolist(),
            "wgs84": _wgs84(path[i], anchor)[0], "direction": d.round(6).tolist(),
            "pitch_deg": round(math.degrees(math.asin(max(-1.0, min(1.0, d[2])))), 4),
            "yaw_local_deg": round(yaw_local, 4),
            "yaw_north_deg": round((anchor["heading_deg"] - yaw_local) % 360.0, 4),
            "faces": js.tolist(),
        })
    n_vp = len({r["path_index"] for r in pose_rows})
    settings = {
        "name": site_name, "seed": seed,
        "model": {"source": "synthetic"},
        "grid": {"interval_m": 1.0, "safety_distance_m": 0.5, "min_height_m": 1.0},
        "visibility": {"visible_distance_m": VISIBLE_DISTANCE_M, "max_incidence_deg": MAX_INCIDENCE_DEG},
        "coverage": {"target": target, "mode": "absolute"},
        "camera": {"fov_deg": FOV_DEG},
        "optimizer": {"method": "ga", "ga": {"population": 250, "generations": n_generations}},
        "mission": {"cruise_speed_m_s": speed, "hover_speed_m_s": 2.0, "settle_s": 1.5, "hold_s": hold},
        "output": {},
    }
    zones = [
            {"type": "box", "center_m": [length_m * 0.7, -deck_width_m / 2 - 10.0, 5.0], "size_m": [6.0, 4.0, 10.0],
             "yaw_deg": 30.0},
            {"type": "prism", "polygon_m": [[x0 + dx, y0 + dy] for dx, dy in
                                            ((0, 0), (8, 0), (8, 5), (4, 5), (4, 2.5), (0, 2.5))],
             "z_min_m": 0.0, "z_max_m": 12.0},
        ]
    settings["no_fly_zones"] = zones
    plan = {
        "format": "missionplan.plan", "format_version": 2, "package_version": "0.1.0",
        "site_name": site_name, "site_file": None, "interrupted": False, "seed": seed, "method": "ga",
        "settings": settings, "anchor": anchor,
        "takeoff": {"local_m": takeoff.tolist(), **dict(zip(("lat_deg", "lon_deg", "alt_amsl_m"),
                                                           _wgs84(takeoff, anchor)[0]))},
        "no_fly_zones": zones,
        "path": {"nodes": list(range(1000, 1000 + len(path))), "local_m": path.tolist(),
                 "wgs84": _wgs84(path, anchor)},
        "sorties": [{"index": 1, "of": 1, "path_start": 0, "path_end": len(path) - 1,
                     "outbound_local_m": outbound.tolist(), "return_local_m": ret.tolist(),
                     "outbound_wgs84": _wgs84(outbound, anchor), "return_wgs84": _wgs84(ret, anchor),
                     "lengths_m": lengths, "items": 0, "photos": len(pose_rows)}],
        "poses": pose_rows,
        "lengths_m": lengths,
        "coverage": {
            "target": target, "target_mode": "absolute", "target_absolute": target,
            "achieved": achieved, "achieved_by_poses": achieved_poses, "achievable": achievable,
            "total_area_m2": total_area, "never_visible_area_m2": float(area[never].sum()),
            "unreachable_area_m2_by_reason": {"too_far": 0.0, "too_oblique": 0.0,
                                              "occluded": float(area[never].sum()), "no_fly_zone": 0.0},
        },
        "faces": {"count": f, "area_m2": area.round(6).tolist(), "weight": weight.tolist(),
                  "view_count": view_count.tolist(), "pose_count": pose_count.tolist(),
                  "never_visible": never.tolist()},
        "history": _history(n_generations, lengths["inspection"], target, achieved, rng),
        "timings_s": {"load": 0.1, "grid": 1.2, "visibility": 3.4, "optimise": 60.0, "poses": 0.5,
                      "total": 65.2},
        "summary": {"n_viewpoints": n_vp, "n_poses": len(pose_rows)},
    }
    if with_flight_time:
        plan["summary"]["estimated_flight_time_s"] = (
            lengths["inspection"] / 2.0 + (lengths["outbound"] + lengths["return"]) / speed
            + hold * len(pose_rows))
    np.savez_compressed(
        out_dir / "scene.npz",
        target_vertices_m=np.asarray(mesh.vertices, dtype=np.float64),
        target_faces=np.asarray(mesh.faces, dtype=np.int32),
        obstacle_vertices_m=np.asarray(obstacles.vertices, dtype=np.float64),
        obstacle_faces=np.asarray(obstacles.faces, dtype=np.int32),
        face_weight=weight,
    )
    # the digest a real plan records (readers refuse a plan.json without one)
    from missionplan.planning.result import Scene

    plan["scene_sha256"] = Scene.read(out_dir / "scene.npz").digest()
    (out_dir / "plan.json").write_text(json.dumps(plan, allow_nan=False), encoding="utf-8")
    return out_dir
